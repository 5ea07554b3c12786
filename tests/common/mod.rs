//! Helpers shared by the end-to-end tests: run the `gps-cli` binary as a user does, make
//! short training runs, snapshot folders, and read run logs.
#![allow(dead_code)] // each test binary uses a different subset of the helpers

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// The binary under test.
pub const BIN: &str = env!("CARGO_BIN_EXE_gps-cli");

/// The project root (the workspace folder).
pub fn project_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// The real C3D fixtures: `$MOCAP_FIXTURE_DIR`, else `../shared/mocap/` from the project root.
pub fn mocap_fixture_dir() -> PathBuf {
    match std::env::var_os("MOCAP_FIXTURE_DIR") {
        Some(dir) => PathBuf::from(dir),
        None => project_root().join("../shared/mocap"),
    }
}

/// The valve task's training conditions, in scene order.
pub const VALVE_TRAIN: [&str; 3] = ["train_cw", "train_ccw", "train_elsewhere"];

/// A config override for short test runs: fewer samples and a smaller network than the
/// preset, everything else as shipped.
pub const SHORT_CONFIG: &str = "\
[samples]
per_condition = 3

[policy]
hidden = [16, 16]
epochs = 10
";

/// The captured result of one `gps-cli` invocation.
pub struct Run {
    pub status: std::process::ExitStatus,
    pub stdout: String,
    pub stderr: String,
}

impl Run {
    fn from_output(o: Output) -> Run {
        Run {
            status: o.status,
            stdout: String::from_utf8_lossy(&o.stdout).into_owned(),
            stderr: String::from_utf8_lossy(&o.stderr).into_owned(),
        }
    }

    /// Panics with the command's output unless it succeeded.
    pub fn expect_success(self, what: &str) -> Run {
        assert!(
            self.status.success(),
            "{what} failed ({}):\nstdout:\n{}\nstderr:\n{}",
            self.status,
            self.stdout,
            self.stderr
        );
        self
    }

    /// Asserts a non-zero exit whose error message contains every one of `needles`, without
    /// a panic, and returns the message.
    pub fn expect_error(self, what: &str, needles: &[&str]) -> String {
        assert!(
            !self.status.success(),
            "{what}: expected a failure, got success:\nstdout:\n{}\nstderr:\n{}",
            self.stdout,
            self.stderr
        );
        assert_eq!(
            self.status.code(),
            Some(1),
            "{what}: exit status {}",
            self.status
        );
        assert!(
            !self.stderr.contains("panicked"),
            "{what}: the binary panicked:\n{}",
            self.stderr
        );
        assert!(
            self.stderr.contains("gps-cli: error:"),
            "{what}: no error line:\n{}",
            self.stderr
        );
        for needle in needles {
            assert!(
                self.stderr.contains(needle),
                "{what}: the error message does not mention `{needle}`:\n{}",
                self.stderr
            );
        }
        self.stderr
    }
}

/// Runs `gps-cli ARGS` from the project root and waits for it.
pub fn gps_cli<I, S>(args: I) -> Run
where
    I: IntoIterator<Item = S>,
    S: AsRef<std::ffi::OsStr>,
{
    gps_cli_with_env(args, &[])
}

/// [`gps_cli`] with the environment variables `env` set.
pub fn gps_cli_with_env<I, S>(args: I, env: &[(&str, &str)]) -> Run
where
    I: IntoIterator<Item = S>,
    S: AsRef<std::ffi::OsStr>,
{
    let output = Command::new(BIN)
        .args(args)
        .envs(env.iter().copied())
        .current_dir(project_root())
        .output()
        .expect("gps-cli runs");
    Run::from_output(output)
}

/// `gps-cli train --task valve --quiet --out OUT` with `extra` arguments.
pub fn train_valve(out: &Path, extra: &[&str]) -> Run {
    train_valve_with_env(out, extra, &[])
}

/// [`train_valve`] with the environment variables `env` set.
pub fn train_valve_with_env(out: &Path, extra: &[&str], env: &[(&str, &str)]) -> Run {
    let mut args: Vec<String> = ["train", "--task", "valve", "--quiet", "--out"]
        .iter()
        .map(|s| s.to_string())
        .collect();
    args.push(out.display().to_string());
    args.extend(extra.iter().map(|s| s.to_string()));
    gps_cli_with_env(args, env)
}

/// Writes `text` to `dir/name` and returns the path as a string.
pub fn write_file(dir: &Path, name: &str, text: &str) -> String {
    let path = dir.join(name);
    std::fs::write(&path, text).expect("write test file");
    path.display().to_string()
}

/// Every file under `dir` with its bytes, by path relative to `dir`.
pub fn snapshot(dir: &Path) -> BTreeMap<PathBuf, Vec<u8>> {
    fn walk(root: &Path, dir: &Path, out: &mut BTreeMap<PathBuf, Vec<u8>>) {
        for entry in std::fs::read_dir(dir).expect("read dir") {
            let path = entry.expect("dir entry").path();
            if path.is_dir() {
                walk(root, &path, out);
            } else {
                let bytes = std::fs::read(&path).expect("read file");
                out.insert(path.strip_prefix(root).unwrap().to_path_buf(), bytes);
            }
        }
    }
    let mut out = BTreeMap::new();
    walk(dir, dir, &mut out);
    out
}

/// Copies the folder tree `from` to `to`.
pub fn copy_tree(from: &Path, to: &Path) {
    for (rel, bytes) in snapshot(from) {
        let dst = to.join(rel);
        std::fs::create_dir_all(dst.parent().unwrap()).unwrap();
        std::fs::write(dst, bytes).unwrap();
    }
}

/// One message of a run log, as read with the Rust `mcap` crate.
#[derive(Debug, Clone, PartialEq)]
pub struct LogMessage {
    pub topic: String,
    pub schema_name: String,
    pub sequence: u32,
    pub log_time: u64,
    pub publish_time: u64,
    pub body: serde_json::Value,
}

/// Every message of `run.mcap` in file order.
pub fn read_log(mcap_path: &Path) -> Vec<LogMessage> {
    let bytes = std::fs::read(mcap_path).unwrap_or_else(|e| panic!("{}: {e}", mcap_path.display()));
    mcap::MessageStream::new(&bytes)
        .expect("an MCAP file")
        .map(|m| {
            let m = m.expect("a readable message");
            LogMessage {
                topic: m.channel.topic.clone(),
                schema_name: m
                    .channel
                    .schema
                    .as_ref()
                    .map(|s| s.name.clone())
                    .unwrap_or_default(),
                sequence: m.sequence,
                log_time: m.log_time,
                publish_time: m.publish_time,
                body: serde_json::from_slice(&m.data).expect("a JSON message"),
            }
        })
        .collect()
}

/// The bodies of the messages on `topic`, in order.
pub fn bodies<'a>(log: &'a [LogMessage], topic: &str) -> Vec<&'a serde_json::Value> {
    log.iter()
        .filter(|m| m.topic == topic)
        .map(|m| &m.body)
        .collect()
}
