//! The exit codes of `gps-cli` (README, "Exit codes"): 2 for a command line that does not
//! parse, 1 for bad input named in the message, 3 for a failure while running on valid input.

mod common;

use common::*;

/// Runs gps-cli and returns its exit code and stderr.
fn code_and_stderr(args: &[&str]) -> (Option<i32>, String) {
    let run = gps_cli(args.iter().copied());
    (run.status.code(), run.stderr)
}

#[test]
fn a_command_line_that_does_not_parse_exits_2_naming_the_valid_values() {
    let (code, stderr) = code_and_stderr(&["train", "--task", "kettle", "--print-config"]);
    assert_eq!(code, Some(2), "{stderr}");
    assert!(
        stderr.contains("kettle") && stderr.contains("valve, abacus, bottle"),
        "{stderr}"
    );
    let (code, stderr) = code_and_stderr(&["eval", "--task", "valve", "--method", "our"]);
    assert_eq!(code, Some(2), "{stderr}");
    assert!(stderr.contains("unknown method `our`"), "{stderr}");
    let (code, _) = code_and_stderr(&["--version"]);
    assert_eq!(code, Some(0));
}

#[test]
fn bad_input_exits_1_and_a_key_that_is_gone_is_unknown() {
    let dir = tempfile::tempdir().unwrap();
    let config = write_file(dir.path(), "prior.toml", "[dynamics]\nprior = \"gmm\"\n");
    let (code, stderr) = code_and_stderr(&[
        "train",
        "--task",
        "valve",
        "--config",
        &config,
        "--print-config",
    ]);
    assert_eq!(code, Some(1), "{stderr}");
    assert!(
        stderr.contains("prior.toml") && stderr.contains("unknown field `prior`"),
        "{stderr}"
    );
    let config = write_file(
        dir.path(),
        "single.toml",
        "[demos]\nselection = \"mixture_kl\"\nsingle_demo = 1\n",
    );
    let (code, stderr) = code_and_stderr(&[
        "train",
        "--task",
        "valve",
        "--config",
        &config,
        "--print-config",
    ]);
    assert_eq!(code, Some(1), "{stderr}");
    assert!(
        stderr.contains("key `demos.single_demo`: only with selection = \"single\""),
        "{stderr}"
    );
}

#[test]
fn a_failure_of_the_policy_network_exits_3() {
    let dir = tempfile::tempdir().unwrap();
    let config = write_file(
        dir.path(),
        "cuda.toml",
        &format!("{SHORT_CONFIG}trainer = \"libtorch\"\ndevice = \"cuda\"\n"),
    );
    let out = dir.path().join("run");
    let run = train_valve(&out, &["--config", &config, "--iterations", "1"]);
    if run.status.success() {
        // A machine with CUDA trains; the failure this test needs cannot happen there.
        return;
    }
    assert_eq!(run.status.code(), Some(3), "{}", run.stderr);
    assert!(
        run.stderr.contains("policy network") && run.stderr.contains("cuda"),
        "{}",
        run.stderr
    );
}
