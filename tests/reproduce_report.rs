//! `gps-cli reproduce --quick`: the complete report of every method on every task at two
//! training seeds, in a few minutes. Checks that the valve figure is a real box plot (one filled
//! box per method and placement, a legend entry per method, the placement names), that
//! the Markdown has every table, that every JSON has the documented shape and agrees with the
//! CSV, that the claims name the seeds at which they hold, that `--jobs 2` writes what
//! `--jobs 1` writes, that a killed reproduce resumes to the same report and retries a
//! failed job while keeping the finished ones, and that a report names the commit the binary
//! was built from, whatever the working folder.

mod common;

use common::*;
use serde_json::Value;
use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

const VALVE_METHODS: [&str; 7] = [
    "ours",
    "ours_mdgps",
    "single_demo_1",
    "single_demo_2",
    "oracle",
    "ours_dense",
    "hand_designed",
];
const ABACUS_METHODS: [&str; 7] = [
    "ours",
    "ours_mdgps",
    "single_demo_1",
    "single_demo_2",
    "oracle",
    "hand_designed_1",
    "hand_designed_2",
];
const BOTTLE_METHODS: [&str; 3] = ["ours", "ours_mdgps", "hand_designed"];
const VALVE_TEST: [&str; 4] = ["test_a", "test_b", "test_c", "test_d"];
/// The valve is evaluated at every placement: training (the paper's likely protocol),
/// test (the claims), validation and extra training (ours_dense's), in the scene's order.
const VALVE_PLACEMENTS: [&str; 19] = [
    "train_cw",
    "train_ccw",
    "train_elsewhere",
    "test_a",
    "test_b",
    "test_c",
    "test_d",
    "val_a",
    "val_b",
    "val_c",
    "val_d",
    "val_e",
    "val_f",
    "extra_a",
    "extra_b",
    "extra_c",
    "extra_d",
    "extra_e",
    "extra_f",
];
const ABACUS_PLACEMENTS: [&str; 3] = ["yellow_at_index", "yellow_at_middle", "yellow_at_ring"];
/// The bottle is evaluated at its training and validation placements too; its claims use
/// the test ones.
const BOTTLE_PLACEMENTS: [&str; 11] = [
    "train_centre",
    "train_left",
    "train_right",
    "train_offset",
    "test_a",
    "test_b",
    "val_a",
    "val_b",
    "val_c",
    "val_d",
    "val_e",
];
/// The palette of the report's series, in method order (gps-cli src/plots.rs).
const PALETTE: [&str; 7] = [
    "#1F77B4", "#FF7F0E", "#2CA02C", "#9467BD", "#8C564B", "#D62728", "#17BECF",
];
const SAMPLES: usize = 2;
const SEEDS: [u64; 2] = [1, 2];
/// Jobs per seed: 7 valve, 7 abacus and 3 bottle methods.
const JOBS_PER_SEED: usize = 17;

fn read_json(path: &Path) -> Value {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

fn sorted_keys(v: &Value) -> Vec<String> {
    let mut k: Vec<String> = v.as_object().expect("an object").keys().cloned().collect();
    k.sort();
    k
}

fn reproduce(out: &Path, extra: &[&str]) -> Run {
    let mut args = vec![
        "reproduce",
        "--quick",
        "--quiet",
        "--out",
        out.to_str().unwrap(),
    ];
    args.extend_from_slice(extra);
    gps_cli(args)
}

/// Checks one eval report's shape and returns its number of (placement, sample, measure) values.
fn check_report(
    report: &Value,
    task: &str,
    method: &str,
    measures: &[&str],
    placements: &[&str],
) -> usize {
    assert_eq!(sorted_keys(report), ["method", "placements", "run", "task"]);
    assert_eq!(report["task"], task);
    assert_eq!(report["method"], method);
    assert!(report["run"].is_string());
    let ps = report["placements"].as_array().unwrap();
    let names: Vec<&str> = ps.iter().map(|p| p["name"].as_str().unwrap()).collect();
    assert_eq!(names, placements, "{task} {method}");
    let mut values = 0;
    for p in ps {
        assert_eq!(sorted_keys(p), ["mean", "name", "samples", "split", "std"]);
        assert!(matches!(
            p["split"].as_str(),
            Some("train" | "extra_train" | "validation" | "test")
        ));
        let samples = p["samples"].as_array().unwrap();
        assert_eq!(samples.len(), SAMPLES);
        let seeds: BTreeSet<u64> = samples
            .iter()
            .map(|s| s["seed"].as_u64().unwrap())
            .collect();
        assert_eq!(seeds.len(), SAMPLES, "every sample has its own seed");
        for s in samples {
            assert_eq!(sorted_keys(s), ["measures", "seed"]);
            let mut want: Vec<&str> = measures.to_vec();
            want.sort();
            assert_eq!(sorted_keys(&s["measures"]), want);
            for m in measures {
                let v = s["measures"][m].as_f64().unwrap();
                assert!(v.is_finite());
                if *m == "success" {
                    assert!(v == 0.0 || v == 1.0);
                } else if *m != "height_m" {
                    assert!(v >= 0.0, "{m} is an absolute value");
                }
                values += 1;
            }
        }
        for m in measures {
            let mean = p["mean"][m].as_f64().unwrap();
            let xs: Vec<f64> = samples
                .iter()
                .map(|s| s["measures"][m].as_f64().unwrap())
                .collect();
            let expected = xs.iter().sum::<f64>() / xs.len() as f64;
            assert!(
                (mean - expected).abs() <= 1e-9 * (1.0 + expected.abs()),
                "{task} {method} {m}"
            );
            assert!(p["std"][m].as_f64().unwrap() >= 0.0);
        }
    }
    values
}

type Experiment<'a> = (&'a str, &'a [&'a str], &'a [&'a str], &'a [&'a str]);

fn experiments() -> [Experiment<'static>; 3] {
    [
        (
            "valve",
            &VALVE_METHODS,
            &["rotation_deg"],
            &VALVE_PLACEMENTS,
        ),
        (
            "abacus",
            &ABACUS_METHODS,
            &["yellow_cm", "orange_cm", "red_cm"],
            &ABACUS_PLACEMENTS,
        ),
        (
            "bottle",
            &BOTTLE_METHODS,
            &["success", "height_m"],
            &BOTTLE_PLACEMENTS,
        ),
    ]
}

/// The parts of a reproduce's output that must not depend on how it was run (`--jobs`,
/// interruptions): the raw measurements, every eval report, and the claims with their seeds.
fn outcome(out: &Path) -> (String, Vec<(String, Vec<u8>)>, Value) {
    let csv = std::fs::read_to_string(out.join("measurements.csv")).unwrap();
    let mut evals: Vec<(String, Vec<u8>)> = std::fs::read_dir(out.join("eval"))
        .unwrap()
        .map(|e| {
            let e = e.unwrap();
            (
                e.file_name().to_string_lossy().into_owned(),
                std::fs::read(e.path()).unwrap(),
            )
        })
        .collect();
    evals.sort();
    let results = read_json(&out.join("results.json"));
    (csv, evals, results["claims"].clone())
}

#[test]
fn quick_reproduce_at_two_seeds_writes_the_complete_report_whatever_the_jobs() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("reproduce");
    let run = reproduce(&out, &["--seeds", "1,2", "--jobs", "2"]).expect_success("reproduce");
    assert!(run.stdout.contains("claims hold"), "{}", run.stdout);

    // One eval JSON per task, method and seed, with the documented shape.
    let mut total_values = 0;
    for (task, methods, measures, placements) in experiments() {
        for method in methods {
            for seed in SEEDS {
                let path = out.join(format!("eval/{task}_{method}_seed{seed}.json"));
                total_values += check_report(&read_json(&path), task, method, measures, placements);
                if !method.starts_with("hand_designed") {
                    let run_dir = out.join(format!("runs/{task}_{method}_seed{seed}"));
                    assert!(
                        run_dir.join("policy.json").is_file(),
                        "{}",
                        run_dir.display()
                    );
                }
            }
        }
    }
    let entries = std::fs::read_dir(out.join("eval")).unwrap().count();
    assert_eq!(
        entries,
        2 * JOBS_PER_SEED,
        "one report per job, nothing else"
    );

    // results.json holds the same reports with their seeds, the claims per seed, the intervals.
    let results = read_json(&out.join("results.json"));
    assert!(results["wall_seconds"].as_f64().unwrap() > 0.0);
    assert_eq!(results["quick"], true);
    assert_eq!(results["seeds"], serde_json::json!([1, 2]));
    let reports = results["reports"].as_array().unwrap();
    assert_eq!(reports.len(), 2 * JOBS_PER_SEED);
    assert_eq!(reports[0]["seed"], 1);
    assert_eq!(reports[1]["seed"], 2);
    let mut first = reports[0].clone();
    first.as_object_mut().unwrap().remove("seed");
    assert_eq!(first, read_json(&out.join("eval/valve_ours_seed1.json")));
    let claims = results["claims"].as_array().unwrap();
    assert_eq!(claims.len(), 12, "5 valve, 5 abacus and 2 bottle claims");
    for c in claims {
        assert!(c["claim"].is_string() && !c["evidence"].as_str().unwrap().is_empty());
        let at: Vec<u64> = c["holds_at_seeds"]
            .as_array()
            .unwrap()
            .iter()
            .map(|s| s.as_u64().unwrap())
            .collect();
        let per_seed = c["per_seed"].as_array().unwrap();
        assert_eq!(per_seed.len(), 2);
        let held: Vec<u64> = per_seed
            .iter()
            .filter(|v| v["holds"] == true)
            .map(|v| v["seed"].as_u64().unwrap())
            .collect();
        assert_eq!(
            at, held,
            "holds_at_seeds lists the seeds whose verdict holds"
        );
        assert_eq!(c["holds"], at == SEEDS, "holds means: at every seed");
    }
    for iv in results["intervals"].as_array().unwrap() {
        let (m, lo, hi) = (
            iv["mean"].as_f64().unwrap(),
            iv["low"].as_f64().unwrap(),
            iv["high"].as_f64().unwrap(),
        );
        assert!(lo <= m + 1e-12 && m <= hi + 1e-12, "{iv}");
        assert_eq!(iv["seeds"], serde_json::json!([1, 2]));
    }
    assert_eq!(results["failed_jobs"], serde_json::json!([]));

    // The CSV has one row per raw measurement, each with its training seed.
    let csv = std::fs::read_to_string(out.join("measurements.csv")).unwrap();
    let mut lines = csv.lines();
    assert_eq!(
        lines.next(),
        Some("task,method,train_seed,placement,split,sample,seed,measure,value")
    );
    let rows: Vec<&str> = lines.collect();
    assert_eq!(rows.len(), total_values);
    assert!(rows.iter().all(|r| {
        let cols: Vec<&str> = r.split(',').collect();
        cols.len() == 9 && matches!(cols[2], "1" | "2") && cols[8].parse::<f64>().is_ok()
    }));

    // The valve figure: a box per method and placement, a legend swatch per method.
    let svg = std::fs::read_to_string(out.join("valve_rotation.svg")).unwrap();
    assert!(
        svg.len() > 10_000,
        "valve figure is only {} bytes",
        svg.len()
    );
    assert!(svg.starts_with("<svg") && svg.trim_end().ends_with("</svg>"));
    for (method, colour) in VALVE_METHODS.iter().zip(PALETTE) {
        let filled = svg.matches(&format!("fill=\"{colour}\"")).count();
        assert_eq!(
            filled,
            VALVE_PLACEMENTS.len() + 1,
            "{method}: boxes + legend swatch"
        );
        assert!(
            svg.contains(&format!("\n{method}\n")),
            "legend names {method}"
        );
    }
    for p in VALVE_PLACEMENTS {
        assert!(svg.contains(&format!("\n{p}\n")), "axis names {p}");
    }

    // The Markdown report: provenance, claims over seeds, intervals, each seed's tables.
    let md = std::fs::read_to_string(out.join("report.md")).unwrap();
    // It embeds every trained method's learning curves, written by each training.
    assert!(
        md.contains("## Learning curves"),
        "no learning curves section"
    );
    let trained = [
        "ours",
        "ours_mdgps",
        "single_demo_1",
        "single_demo_2",
        "oracle",
    ];
    let valve_trained = [
        "ours",
        "ours_mdgps",
        "single_demo_1",
        "single_demo_2",
        "oracle",
        "ours_dense",
    ];
    for (task, methods) in [
        ("valve", &valve_trained[..]),
        ("abacus", &trained[..]),
        ("bottle", &["ours", "ours_mdgps"][..]),
    ] {
        for method in methods {
            for seed in SEEDS {
                let link = format!("runs/{task}_{method}_seed{seed}/plots/learning_curves.svg");
                assert!(md.contains(&format!("({link})")), "report links {link}");
                assert!(out.join(&link).exists(), "{link} exists");
            }
        }
    }
    assert!(
        !md.contains("runs/valve_hand_designed_seed1/plots"),
        "no learning curves of an untrained method"
    );
    for needle in [
        "total wall time",
        "training seeds: 1, 2",
        "## Claims",
        "| task | claim | holds at every seed | holds at seeds |",
        "## Across seeds: mean [95% interval]",
        "two-level percentile bootstrap",
        "![valve rotation box plot](valve_rotation.svg)",
        "## Seed 1",
        "## Seed 2",
        "| placement | split | ours | ours_mdgps | single_demo_1 | single_demo_2 | oracle | ours_dense | hand_designed |",
        "| extra_a | extra_train |",
        "| val_a | validation |",
        "![valve generalization curve](generalization_valve.svg)",
        "![bottle generalization curve](generalization_bottle.svg)",
        "| offset (cm) | ours | ours_mdgps | single_demo_1 | single_demo_2 | oracle | ours_dense | hand_designed |",
        "beyond the paper: `ours_mdgps`",
        "| target | 8.4 | 0.0 | 0.0 | |",
        "train_left (train)",
        "test_b (test)",
        "## Time per job",
        "quick mode",
    ] {
        assert!(md.contains(needle), "report.md lacks `{needle}`:\n{md}");
    }
    assert!(md.contains("- CPU: "), "report.md lacks the CPU:\n{md}");
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2")
        && std::arch::is_x86_feature_detected!("fma")
        && std::env::var_os("MKL_CBWR").is_none()
        && std::env::var_os("ATEN_CPU_CAPABILITY").is_none()
    {
        assert!(
            md.contains("libtorch kernels: MKL_CBWR=AVX2, ATEN_CPU_CAPABILITY=avx2"),
            "report.md lacks the pinned kernels:\n{md}"
        );
    }
    for p in VALVE_TEST {
        assert_eq!(
            md.matches(&format!("\n| {p} | ")).count(),
            3,
            "valve row {p}: all seeds, seed 1, seed 2"
        );
    }
    for p in ABACUS_PLACEMENTS {
        assert_eq!(
            md.matches(&format!("### Abacus at {p}")).count(),
            2,
            "abacus table {p} per seed"
        );
    }
    assert_eq!(
        md.matches(" | yes | ").count() + md.matches(" | **no** | ").count(),
        12 * 3,
        "one row per claim over the seeds and at each seed"
    );

    // The same experiment one job at a time writes the same measurements, reports and claims.
    let serial = dir.path().join("serial");
    reproduce(&serial, &["--seeds", "1,2", "--jobs", "1"]).expect_success("reproduce --jobs 1");
    let (a, b) = (outcome(&out), outcome(&serial));
    assert_eq!(
        a.0.replace("serial", "reproduce"),
        b.0.replace("serial", "reproduce")
    );
    assert_eq!(a.2, b.2, "claims");
    let strip = |evals: Vec<(String, Vec<u8>)>, from: &str| -> Vec<(String, String)> {
        evals
            .into_iter()
            .map(|(n, bytes)| (n, String::from_utf8(bytes).unwrap().replace(from, "OUT")))
            .collect()
    };
    assert_eq!(
        strip(a.1, out.to_str().unwrap()),
        strip(b.1, serial.to_str().unwrap()),
        "eval reports (apart from the run folder's path)"
    );

    // Other settings into the same folder are refused rather than mixed in.
    reproduce(&out, &["--seeds", "1,3"]).expect_error(
        "reproduce with other seeds into a reproduce folder",
        &["plan.json", "other settings", "--force"],
    );
    let other = dir.path().join("other");
    std::fs::create_dir_all(&other).unwrap();
    std::fs::write(other.join("notes.txt"), "mine").unwrap();
    reproduce(&other, &["--seeds", "1"]).expect_error(
        "reproduce into a folder that is not a reproduce",
        &["not empty", "--force"],
    );
    reproduce(&out, &["--seeds", "1,1"]).expect_error("a seed twice", &["--seeds", "twice"]);
    reproduce(&out, &["--seeds", "1,2", "--tasks", "valve"]).expect_error(
        "reproduce of fewer tasks into a reproduce folder",
        &["plan.json", "other settings", "--force"],
    );
}

#[test]
fn a_reproduce_of_one_task_plans_reports_and_claims_that_task_only() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("abacus");
    reproduce(&out, &["--seeds", "1", "--tasks", "kettle"]).expect_error(
        "an unknown task",
        &["--tasks", "kettle", "valve, abacus, bottle"],
    );
    reproduce(&out, &["--seeds", "1", "--tasks", "abacus,abacus"])
        .expect_error("a task twice", &["--tasks", "twice"]);
    // From a working folder outside the checkout: the report names the build's commit all
    // the same.
    let output = Command::new(env!("CARGO_BIN_EXE_gps-cli"))
        .args(["reproduce", "--quick", "--quiet", "--out"])
        .arg(&out)
        .args(["--seeds", "1", "--tasks", "abacus", "--samples", "1"])
        .current_dir(dir.path())
        .output()
        .unwrap();
    assert!(
        output.status.success(),
        "reproduce --tasks abacus: {}",
        String::from_utf8_lossy(&output.stderr)
    );
    let plan = read_json(&out.join("plan.json"));
    assert_eq!(plan["tasks"], serde_json::json!(["abacus"]));
    let jobs: Vec<&str> = plan["jobs"]
        .as_array()
        .unwrap()
        .iter()
        .map(|j| j["task"].as_str().unwrap())
        .collect();
    assert_eq!(jobs, vec!["abacus"; ABACUS_METHODS.len()]);
    let results = read_json(&out.join("results.json"));
    let claim_tasks: BTreeSet<&str> = results["claims"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| c["task"].as_str().unwrap())
        .collect();
    assert_eq!(claim_tasks, BTreeSet::from(["abacus"]));
    assert!(
        !out.join("valve_rotation.svg").exists(),
        "no valve figure without the valve"
    );
    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(
        report.contains("--tasks abacus"),
        "the command names the task subset"
    );
    assert_names_the_build_commit(&results, &report);
}

/// The report's commit is the one compiled into the binary (`gps_reproduce::BUILD_COMMIT`),
/// which, built from a git checkout as here, is that checkout's HEAD (with `-dirty` when
/// its sources differed).
fn assert_names_the_build_commit(results: &Value, report: &str) {
    let built = gps_reproduce::BUILD_COMMIT;
    assert_eq!(
        results["commit"], built,
        "results.json names the build's commit"
    );
    assert!(
        report.contains(&format!("- commit: `{built}`")),
        "report.md names the build's commit {built}"
    );
    let head = Command::new("git")
        .args(["rev-parse", "HEAD"])
        .current_dir(project_root())
        .output()
        .ok()
        .filter(|o| o.status.success() && project_root().join(".git").exists())
        .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string());
    if let Some(head) = head {
        let hash = built.strip_suffix("-dirty").unwrap_or(built);
        assert!(
            hash.len() >= 7 && head.starts_with(hash),
            "BUILD_COMMIT {built} is not the checkout's HEAD {head}"
        );
    }
}

/// Waits until `n` jobs of the reproduce in `out` have finished.
fn wait_for_jobs(out: &Path, n: usize, child: &mut std::process::Child) {
    let deadline = Instant::now() + Duration::from_secs(900);
    loop {
        let done = std::fs::read_dir(out.join("jobs"))
            .map(|d| {
                d.filter(|e| {
                    e.as_ref().is_ok_and(|e| {
                        e.file_name().to_string_lossy().ends_with(".json")
                            && !e.file_name().to_string_lossy().starts_with('.')
                    })
                })
                .count()
            })
            .unwrap_or(0);
        if done >= n {
            return;
        }
        assert!(
            child.try_wait().unwrap().is_none(),
            "reproduce ended before it was killed"
        );
        assert!(Instant::now() < deadline, "{n} jobs did not finish in time");
        std::thread::sleep(Duration::from_millis(200));
    }
}

#[test]
fn a_killed_reproduce_resumes_to_the_same_report_and_retries_only_failed_jobs() {
    let dir = tempfile::tempdir().unwrap();
    let reference = dir.path().join("reference");
    reproduce(&reference, &["--seeds", "1", "--jobs", "2"]).expect_success("uninterrupted");

    // Kill the pool (and with it its workers) after a few jobs, then start it again.
    let out = dir.path().join("resumed");
    let mut child = Command::new(env!("CARGO_BIN_EXE_gps-cli"))
        .args([
            "reproduce",
            "--quick",
            "--quiet",
            "--seeds",
            "1",
            "--jobs",
            "2",
            "--out",
        ])
        .arg(&out)
        .current_dir(project_root())
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    wait_for_jobs(&out, 3, &mut child);
    child.kill().unwrap();
    child.wait().unwrap();
    assert!(!out.join("report.md").exists(), "killed before the report");
    let kept: Vec<PathBuf> = std::fs::read_dir(out.join("jobs"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "json"))
        .collect();
    let mtimes: Vec<_> = kept
        .iter()
        .map(|p| std::fs::metadata(p).unwrap().modified().unwrap())
        .collect();
    let run = reproduce(&out, &["--seeds", "1", "--jobs", "2"]).expect_success("resumed");
    assert!(run.stdout.contains("claims hold"), "{}", run.stdout);
    for (p, t) in kept.iter().zip(&mtimes) {
        assert_eq!(
            std::fs::metadata(p).unwrap().modified().unwrap(),
            *t,
            "{} was kept, not run again",
            p.display()
        );
    }
    let (a, b) = (outcome(&reference), outcome(&out));
    assert_eq!(a.0, b.0.replace("resumed", "reference"), "measurements");
    assert_eq!(a.2, b.2, "claims");

    // A job that fails is reported, leaves the others alone, and is retried on the next start.
    let job = "valve_ours_seed1";
    std::fs::remove_file(out.join(format!("jobs/{job}.json"))).unwrap();
    std::fs::remove_dir_all(out.join(format!("runs/{job}"))).unwrap();
    std::fs::write(out.join(format!("runs/{job}")), "not a folder").unwrap();
    let message = reproduce(&out, &["--seeds", "1", "--jobs", "2"])
        .expect_error("a failing job", &["1 of 17 jobs failed", job]);
    assert!(message.contains("report.md"), "{message}");
    let md = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(md.contains("## Failed jobs") && md.contains(job), "{md}");
    let results = read_json(&out.join("results.json"));
    assert_eq!(results["failed_jobs"][0]["job"], job);
    assert_eq!(
        results["reports"].as_array().unwrap().len(),
        JOBS_PER_SEED - 1
    );
    std::fs::remove_file(out.join(format!("runs/{job}"))).unwrap();
    reproduce(&out, &["--seeds", "1", "--jobs", "2"]).expect_success("retried");
    let (a, b) = (outcome(&reference), outcome(&out));
    assert_eq!(
        a.0,
        b.0.replace("resumed", "reference"),
        "measurements after the retry"
    );
    assert_eq!(a.2, b.2, "claims after the retry");
}

/// `reproduce --local-bound`: one job per held-out placement, each trained at that placement
/// alone and evaluated there only, its noise-free controller as the bound and its policy
/// beside it, at the evaluation seeds every method shares; the abacus, which has no held-out
/// placement, is refused.
#[test]
fn a_local_bound_trains_and_evaluates_each_held_out_placement_alone() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("bound");
    reproduce(
        &out,
        &["--local-bound", "--tasks", "abacus", "--seeds", "1"],
    )
    .expect_error(
        "a local bound of the abacus",
        &["--local-bound", "abacus", "valve or bottle"],
    );
    reproduce(
        &out,
        &[
            "--local-bound",
            "--tasks",
            "valve",
            "--seeds",
            "1",
            "--samples",
            "1",
        ],
    )
    .expect_success("reproduce --local-bound --tasks valve");
    let held_out: Vec<&str> = VALVE_PLACEMENTS
        .iter()
        .copied()
        .filter(|p| p.starts_with("val_") || p.starts_with("test_"))
        .collect();
    let results = read_json(&out.join("results.json"));
    let rows = results["local_bound"].as_array().expect("local_bound rows");
    let placements: BTreeSet<&str> = rows
        .iter()
        .map(|r| r["placement"].as_str().unwrap())
        .collect();
    assert_eq!(placements, held_out.iter().copied().collect());
    assert!(results["claims"].as_array().unwrap().is_empty(), "no claim");
    for placement in &held_out {
        let name = format!("valve_local_bound_{placement}_seed1");
        let outcome = read_json(&out.join("jobs").join(format!("{name}.json")));
        for key in ["report", "bound_policy"] {
            let evaluated: Vec<&str> = outcome[key]["placements"]
                .as_array()
                .unwrap()
                .iter()
                .map(|p| p["name"].as_str().unwrap())
                .collect();
            assert_eq!(evaluated, [*placement], "{name}: {key}");
        }
        assert!(
            outcome["report"]["run"]
                .as_str()
                .unwrap()
                .contains("noise-free controller"),
            "{name}: the bound is the controller's"
        );
        let config =
            std::fs::read_to_string(out.join("runs").join(&name).join("config.toml")).unwrap();
        assert!(
            config.contains(&format!("conditions = [\"{placement}\"]")),
            "{name} trains at its placement alone: {config}"
        );
        // The policy's sample at its placement has the seed an eval of every placement gives it.
        let seed = &outcome["bound_policy"]["placements"][0]["samples"][0]["seed"];
        let eval = dir.path().join(format!("eval_{placement}"));
        gps_cli([
            "eval",
            "--task",
            "valve",
            "--run",
            out.join("runs").join(&name).to_str().unwrap(),
            "--placements",
            "validation,test",
            "--samples",
            "1",
            "--out",
            eval.to_str().unwrap(),
        ])
        .expect_success("eval of a local-bound run");
        let report = read_json(&eval.join("report.json"));
        let same = report["placements"]
            .as_array()
            .unwrap()
            .iter()
            .find(|p| p["name"] == *placement)
            .unwrap();
        assert_eq!(&same["samples"][0]["seed"], seed, "{name}");
        assert_eq!(
            same["samples"][0]["measures"],
            outcome["bound_policy"]["placements"][0]["samples"][0]["measures"],
            "{name}: the policy's evaluation is eval's"
        );
    }
    let md = std::fs::read_to_string(out.join("local_bound.md")).unwrap();
    assert!(md.contains("--local-bound --tasks valve"), "{md}");
    for placement in &held_out {
        assert!(
            md.contains(&format!("| {placement} |")),
            "{placement}: {md}"
        );
    }
}
