//! `gps-cli reproduce --slurm` against a real Slurm: the test starts its own one-node cluster
//! (munged, slurmctld and slurmd from Debian's `slurm-wlm` and `munge`, with a key, sockets,
//! state, spool and logs in a temporary folder, on free loopback ports), runs a quick
//! reproduce of one task on it, and checks that its measurements, eval reports and claims
//! equal those of the same reproduce run locally; that a failed array task is listed with its
//! Slurm log and can be resubmitted alone; that `--no-wait` and `--collect` write the same
//! report later; that `--dry-run` submits nothing; and that a missing or failing `sbatch` is
//! a clear error. The daemons it started are stopped by their process ids when it ends, also
//! when it fails. Without Slurm installed it fails, unless `SKIP_SLURM_TESTS=1`, when it says
//! so loudly and passes.

mod common;

use common::*;
use serde_json::Value;
use std::net::TcpListener;
use std::os::unix::fs::PermissionsExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// The task of the comparison: the bottle plans three jobs (its trained `ours` and
/// `ours_mdgps`, and the hand-designed grasp), the fewest of any task, and still trains a
/// method, evaluates each and checks the bottle's claims.
const TASK: &str = "bottle";
const JOBS: usize = 3;

/// The programs the cluster needs, looked up on PATH and in the sbin folders.
const PROGRAMS: [&str; 7] = [
    "munged",
    "mungekey",
    "slurmctld",
    "slurmd",
    "sbatch",
    "squeue",
    "sinfo",
];

fn find_program(name: &str) -> Option<PathBuf> {
    let path = std::env::var_os("PATH").unwrap_or_default();
    std::env::split_paths(&path)
        .chain(["/usr/sbin", "/sbin", "/usr/local/sbin"].map(PathBuf::from))
        .map(|d| d.join(name))
        .find(|p| p.is_file())
}

/// True when Slurm and munge are installed; false (after a loud message) only when
/// `SKIP_SLURM_TESTS=1`; otherwise the test fails, saying what to install.
fn slurm_available() -> bool {
    let missing: Vec<&str> = PROGRAMS
        .into_iter()
        .filter(|p| find_program(p).is_none())
        .collect();
    // The test's cluster runs its daemons and jobs as root (SlurmUser=root).
    // SAFETY: geteuid has no preconditions and cannot fail.
    let root = unsafe { libc::geteuid() } == 0;
    let problem = match (missing.is_empty(), root) {
        (true, true) => return true,
        (false, _) => format!(
            "{} not found: install Slurm (`apt-get install slurm-wlm munge`, as .ci/run does)",
            missing.join(", ")
        ),
        (true, false) => {
            "the test's one-node Slurm cluster runs slurmd as root, and this is not root".into()
        }
    };
    if std::env::var("SKIP_SLURM_TESTS").as_deref() == Ok("1") {
        eprintln!(
            "\n!!!!! SKIP_SLURM_TESTS=1: {problem}; reproduce --slurm was NOT tested against a Slurm cluster !!!!!\n"
        );
        return false;
    }
    panic!("{problem}; or set SKIP_SLURM_TESTS=1 to skip the Slurm tests");
}

/// A free TCP port on the loopback interface (bound, then released for the daemon).
fn free_port() -> u16 {
    TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .expect("a free port")
        .port()
}

/// The host's name up to its first dot: the node name slurmd finds for itself.
fn short_hostname() -> String {
    let full = std::fs::read_to_string("/proc/sys/kernel/hostname").expect("the host name");
    let name = full.trim().split('.').next().unwrap_or("").to_string();
    assert!(!name.is_empty(), "the host has no name");
    name
}

/// A one-node Slurm cluster of this test's own; its daemons are killed by pid on drop.
struct Cluster {
    dir: tempfile::TempDir,
    conf: PathBuf,
    daemons: Vec<(&'static str, Child)>,
}

impl Cluster {
    fn start() -> Cluster {
        let dir = tempfile::tempdir().unwrap();
        // munged wants every folder above its socket searchable by all.
        std::fs::set_permissions(dir.path(), std::fs::Permissions::from_mode(0o711)).unwrap();
        let d = dir.path().to_path_buf();
        for sub in ["munge", "state", "spool", "log"] {
            std::fs::create_dir(d.join(sub)).unwrap();
        }
        let mut cluster = Cluster {
            conf: d.join("slurm.conf"),
            dir,
            daemons: Vec::new(),
        };
        // A key of the test's own (a fresh Debian install makes /etc/munge/munge.key in
        // munge's postinst; this test uses neither that key nor the system's socket).
        let key = d.join("munge/munge.key");
        let status = Command::new(find_program("mungekey").unwrap())
            .args(["--create", "--keyfile"])
            .arg(&key)
            .status()
            .unwrap();
        assert!(status.success(), "mungekey --create failed");
        let socket = d.join("munge/socket");
        let mut munged = Command::new(find_program("munged").unwrap());
        munged
            .arg("--foreground")
            .arg(format!("--key-file={}", key.display()))
            .arg(format!("--socket={}", socket.display()))
            .arg(format!(
                "--pid-file={}",
                d.join("munge/munged.pid").display()
            ))
            .arg(format!("--log-file={}", d.join("log/munged.log").display()))
            .arg(format!("--seed-file={}", d.join("munge/seed").display()));
        cluster.spawn("munged", &mut munged);
        cluster.wait_for("munged's socket", || socket.exists());
        std::fs::write(&cluster.conf, slurm_conf(&d, &socket)).unwrap();
        let conf = cluster.conf.clone();
        let mut ctld = Command::new(find_program("slurmctld").unwrap());
        ctld.arg("-D").arg("-f").arg(&conf);
        cluster.spawn("slurmctld", &mut ctld);
        let mut slurmd = Command::new(find_program("slurmd").unwrap());
        slurmd.arg("-D").arg("-f").arg(&conf);
        cluster.spawn("slurmd", &mut slurmd);
        let sinfo = find_program("sinfo").unwrap();
        cluster.wait_for("the node to be idle", || {
            let out = Command::new(&sinfo)
                .env("SLURM_CONF", &conf)
                .args(["-h", "-o", "%T"])
                .output();
            out.is_ok_and(|o| String::from_utf8_lossy(&o.stdout).trim() == "idle")
        });
        cluster
    }

    fn spawn(&mut self, name: &'static str, command: &mut Command) {
        let log = std::fs::File::create(self.dir.path().join(format!("log/{name}.out"))).unwrap();
        let child = command
            .stdin(Stdio::null())
            .stdout(log.try_clone().unwrap())
            .stderr(log)
            .spawn()
            .unwrap_or_else(|e| panic!("cannot start {name}: {e}"));
        self.daemons.push((name, child));
    }

    /// Waits up to 60 s for `ready`, failing with the daemons' logs.
    fn wait_for(&mut self, what: &str, ready: impl Fn() -> bool) {
        let deadline = Instant::now() + Duration::from_secs(60);
        while !ready() {
            let exited = self
                .daemons
                .iter_mut()
                .find_map(|(name, child)| Some((*name, child.try_wait().ok()??)));
            if let Some((name, status)) = exited {
                panic!(
                    "{name} exited ({status}) while waiting for {what}:\n{}",
                    self.logs()
                );
            }
            assert!(
                Instant::now() < deadline,
                "no {what} after 60 s:\n{}",
                self.logs()
            );
            std::thread::sleep(Duration::from_millis(200));
        }
    }

    fn logs(&self) -> String {
        let mut s = String::new();
        for entry in std::fs::read_dir(self.dir.path().join("log"))
            .unwrap()
            .flatten()
        {
            let text = std::fs::read_to_string(entry.path()).unwrap_or_default();
            s.push_str(&format!("--- {}\n{text}\n", entry.path().display()));
        }
        s
    }

    /// A Slurm client command talking to this cluster.
    fn command(&self, program: &str) -> Command {
        let mut c = Command::new(find_program(program).unwrap());
        c.env("SLURM_CONF", &self.conf);
        c
    }

    fn env(&self) -> Vec<(&'static str, String)> {
        vec![("SLURM_CONF", self.conf.display().to_string())]
    }

    /// Waits until the queue is empty.
    fn wait_idle(&self, limit: Duration) {
        let deadline = Instant::now() + limit;
        loop {
            let out = self
                .command("squeue")
                .args(["-h", "-o", "%i"])
                .output()
                .unwrap();
            if out.status.success() && out.stdout.is_empty() {
                return;
            }
            assert!(
                Instant::now() < deadline,
                "the queue did not empty:\n{}",
                self.logs()
            );
            std::thread::sleep(Duration::from_millis(500));
        }
    }
}

impl Drop for Cluster {
    fn drop(&mut self) {
        // Cancel what may still run (a failed assertion mid-job), then stop the daemons this
        // test started, by their process ids, the controller's clients first.
        if let Ok(ids) = self.command("squeue").args(["-h", "-o", "%A"]).output() {
            let ids = String::from_utf8_lossy(&ids.stdout).into_owned();
            let ids: Vec<&str> = ids.split_whitespace().collect();
            if !ids.is_empty() {
                let _ = self.command("scancel").args(&ids).status();
            }
        }
        for (_, child) in self.daemons.iter_mut().rev() {
            let _ = child.kill();
            let _ = child.wait();
        }
    }
}

/// A minimal slurm.conf: root runs everything, no cgroups, no accounting database, state and
/// spool in `dir`, one node (this host, at 127.0.0.1) with this machine's CPUs.
fn slurm_conf(dir: &Path, munge_socket: &Path) -> String {
    let host = short_hostname();
    let cpus = std::thread::available_parallelism().map_or(1, |n| n.get());
    let d = dir.display();
    format!(
        "ClusterName=gpstest
SlurmctldHost={host}(127.0.0.1)
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
CredType=cred/munge
AuthInfo=socket={socket}
SlurmctldPort={ctld}
SlurmdPort={slurmd}
StateSaveLocation={d}/state
SlurmdSpoolDir={d}/spool
SlurmctldPidFile={d}/slurmctld.pid
SlurmdPidFile={d}/slurmd.pid
SlurmctldLogFile={d}/log/slurmctld.log
SlurmdLogFile={d}/log/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
JobCompType=jobcomp/none
MpiDefault=none
ReturnToService=2
NodeName={host} NodeAddr=127.0.0.1 CPUs={cpus} State=UNKNOWN
PartitionName=debug Nodes={host} Default=YES MaxTime=INFINITE State=UP
",
        socket = munge_socket.display(),
        ctld = free_port(),
        slurmd = free_port(),
    )
}

/// `gps-cli <leading> --out OUT <extra>` with the environment `env`.
fn gps_cli_out(
    leading: &[&str],
    out: &Path,
    extra: &[&str],
    env: &[(&'static str, String)],
) -> Run {
    let mut args: Vec<String> = leading.iter().map(|s| s.to_string()).collect();
    args.push("--out".into());
    args.push(out.display().to_string());
    args.extend(extra.iter().map(|s| s.to_string()));
    let env: Vec<(&str, &str)> = env.iter().map(|(k, v)| (*k, v.as_str())).collect();
    gps_cli_with_env(args, &env)
}

fn reproduce(out: &Path, extra: &[&str], env: &[(&'static str, String)]) -> Run {
    let leading = ["reproduce", "--quick", "--seeds", "1", "--tasks", TASK];
    gps_cli_out(&leading, out, extra, env)
}

fn read_json(path: &Path) -> Value {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// What must not depend on where the jobs ran: the raw measurements, every eval report
/// (with the output folder's path replaced) and the claims.
fn results(out: &Path) -> (String, Vec<(String, String)>, Value) {
    let strip = |s: String| s.replace(out.to_str().unwrap(), "OUT");
    let csv = strip(std::fs::read_to_string(out.join("measurements.csv")).unwrap());
    let mut evals: Vec<(String, String)> = std::fs::read_dir(out.join("eval"))
        .unwrap()
        .map(|e| {
            let e = e.unwrap();
            let name = e.file_name().to_string_lossy().into_owned();
            (name, strip(std::fs::read_to_string(e.path()).unwrap()))
        })
        .collect();
    evals.sort();
    (
        csv,
        evals,
        read_json(&out.join("results.json"))["claims"].clone(),
    )
}

fn timed<T>(what: &str, f: impl FnOnce() -> T) -> T {
    let started = Instant::now();
    let value = f();
    eprintln!("{what}: {:.1} s", started.elapsed().as_secs_f64());
    value
}

#[test]
fn a_slurm_reproduce_equals_the_local_one_and_resubmits_its_failed_tasks() {
    if !slurm_available() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let local = dir.path().join("local");
    timed("local reproduce --quick", || {
        reproduce(&local, &["--quiet", "--jobs", "2"], &[]).expect_success("local reproduce")
    });
    let reference = results(&local);
    assert_eq!(reference.1.len(), JOBS);
    // --collect is for Slurm runs: a local reproduce has no submission to time it from.
    let before = std::fs::read(local.join("report.md")).unwrap();
    reproduce(&local, &["--collect"], &[]).expect_error(
        "--collect of a local reproduce",
        &["submissions.json", "no Slurm submission"],
    );
    assert_eq!(std::fs::read(local.join("report.md")).unwrap(), before);

    // sbatch missing from PATH: a clear error, and nothing submitted.
    let slurm = dir.path().join("slurm");
    let no_sbatch = reproduce(&slurm, &["--slurm"], &[("PATH", "/nonexistent".into())]);
    no_sbatch.expect_error("--slurm without sbatch", &["sbatch", "PATH"]);
    assert!(!slurm.join("slurm/submissions.json").exists());

    let cluster = timed("starting the cluster", Cluster::start);
    let env = cluster.env();

    // --dry-run writes the script and the job table and submits nothing.
    let dry = reproduce(
        &slurm,
        &[
            "--slurm",
            "--dry-run",
            "--cpus-per-task",
            "1",
            "--time",
            "00:30:00",
        ],
        &env,
    )
    .expect_success("--slurm --dry-run");
    assert!(dry.stdout.contains("nothing submitted"), "{}", dry.stdout);
    let script = std::fs::read_to_string(slurm.join("slurm/reproduce.sbatch")).unwrap();
    for line in [
        format!("#SBATCH --array=0-{}", JOBS - 1),
        "#SBATCH --cpus-per-task=1".into(),
        "#SBATCH --time=00:30:00".into(),
    ] {
        assert!(
            script.lines().any(|l| l == line),
            "no `{line}` in\n{script}"
        );
    }
    let table = std::fs::read_to_string(slurm.join("slurm/jobs.tsv")).unwrap();
    assert_eq!(table.lines().count(), JOBS + 1, "{table}");
    assert!(
        !slurm.join("slurm/submissions.json").exists(),
        "dry run submitted"
    );
    cluster.wait_idle(Duration::from_secs(1));

    // sbatch refusing the job (an unknown partition): its message, exit 1, nothing recorded.
    reproduce(
        &slurm,
        &["--slurm", "--partition", "nosuch", "--quiet"],
        &env,
    )
    .expect_error(
        "--slurm into an unknown partition",
        &["sbatch", "failed", "partition"],
    );
    assert!(!slurm.join("slurm/submissions.json").exists());

    // The real thing: submitted, waited for, reported; equal to the local run.
    let run = timed("reproduce --quick --slurm", || {
        reproduce(&slurm, &["--slurm", "--poll-seconds", "1"], &env)
            .expect_success("reproduce --slurm")
    });
    assert!(run.stdout.contains("claims hold"), "{}", run.stdout);
    assert!(
        run.stderr
            .contains(&format!("submitted {JOBS} array tasks as Slurm job")),
        "{}",
        run.stderr
    );
    assert_eq!(results(&slurm), reference, "Slurm and local results differ");
    let summary = read_json(&slurm.join("results.json"));
    assert_eq!(summary["failed_jobs"], serde_json::json!([]));
    assert!(summary["command"].as_str().unwrap().contains("--slurm"));
    assert_eq!(summary["ran_on"], "slurm_array");
    let md = std::fs::read_to_string(slurm.join("report.md")).unwrap();
    assert!(
        md.contains(&format!("as a Slurm array of {JOBS} tasks")),
        "{md}"
    );
    assert_eq!(
        read_json(&local.join("results.json"))["ran_on"],
        "local_pool"
    );
    for k in 0..JOBS {
        let marker = slurm.join(format!("slurm/exit/{k}"));
        assert_eq!(
            std::fs::read_to_string(&marker).unwrap().trim(),
            "0",
            "{}",
            marker.display()
        );
    }

    // A job made to fail (its eval report's path is a folder) is listed with its Slurm log.
    let plan = read_json(&slurm.join("plan.json"));
    let (k, job) = plan["jobs"]
        .as_array()
        .unwrap()
        .iter()
        .enumerate()
        .find(|(_, j)| j["method"] == "hand_designed")
        .map(|(k, j)| {
            (
                k,
                format!(
                    "{}_{}_seed{}",
                    j["task"].as_str().unwrap(),
                    j["method"].as_str().unwrap(),
                    j["seed"]
                ),
            )
        })
        .unwrap();
    std::fs::remove_file(slurm.join(format!("jobs/{job}.json"))).unwrap();
    std::fs::remove_file(slurm.join(format!("eval/{job}.json"))).unwrap();
    std::fs::create_dir(slurm.join(format!("eval/{job}.json"))).unwrap();
    let log = format!("slurm/logs/task_{k}.log");
    reproduce(
        &slurm,
        &["--resubmit-failed", "--poll-seconds", "1", "--quiet"],
        &env,
    )
    .expect_error(
        "a failing array task",
        &[&format!("1 of {JOBS} jobs failed"), &job, &log],
    );
    let failed = &read_json(&slurm.join("results.json"))["failed_jobs"];
    assert_eq!(failed.as_array().unwrap().len(), 1, "{failed}");
    assert_eq!(failed[0]["job"], job.as_str());
    assert_eq!(failed[0]["log"], log.as_str());
    let error = failed[0]["error"].as_str().unwrap();
    assert!(
        error.contains("cannot write") && error.contains(&job),
        "{error}"
    );
    assert!(std::fs::read_to_string(slurm.join(&log))
        .unwrap()
        .contains("gps-cli: error:"));
    assert_ne!(
        std::fs::read_to_string(slurm.join(format!("slurm/exit/{k}")))
            .unwrap()
            .trim(),
        "0"
    );
    let md = std::fs::read_to_string(slurm.join("report.md")).unwrap();
    assert!(md.contains("## Failed jobs") && md.contains(&log), "{md}");
    let submissions = read_json(&slurm.join("slurm/submissions.json"));
    assert_eq!(submissions.as_array().unwrap().len(), 2);
    assert_eq!(
        submissions[1]["tasks"],
        serde_json::json!([k]),
        "only the failed job resubmitted"
    );

    // Fixed, resubmitted without waiting, then collected: the same results as locally.
    std::fs::remove_dir(slurm.join(format!("eval/{job}.json"))).unwrap();
    let submitted = reproduce(&slurm, &["--resubmit-failed", "--no-wait"], &env)
        .expect_success("--resubmit-failed --no-wait");
    assert!(
        submitted.stdout.contains("submitted 1 jobs as Slurm job"),
        "{}",
        submitted.stdout
    );
    assert!(
        submitted.stdout.contains("--collect"),
        "{}",
        submitted.stdout
    );
    // While that task runs (a hand-designed evaluation takes seconds), nothing is submitted
    // again into the folder.
    reproduce(&slurm, &["--resubmit-failed", "--no-wait"], &env).expect_error(
        "a resubmission while the last one runs",
        &["still has 1 array tasks queued or running", "scancel"],
    );
    cluster.wait_idle(Duration::from_secs(300));
    reproduce(&slurm, &["--collect"], &env).expect_success("--collect");
    assert_eq!(
        results(&slurm),
        reference,
        "collected and local results differ"
    );
    drop(cluster);
}

#[test]
fn slurm_options_need_a_slurm_mode_and_collect_needs_a_reproduce() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("none");
    reproduce(&out, &["--partition", "cpu"], &[])
        .expect_error("--partition without --slurm", &["--partition", "--slurm"]);
    reproduce(&out, &["--no-wait"], &[]).expect_error("--no-wait alone", &["--no-wait", "--slurm"]);
    reproduce(&out, &["--slurm", "--time", "1:00\n#SBATCH --x"], &[]).expect_error(
        "a resource of two lines",
        &["--time", "one word", "02:00:00"],
    );
    reproduce(&out, &["--slurm", "--cpus-per-task", "0"], &[])
        .expect_error("no CPUs", &["--cpus-per-task", "at least 1"]);
    reproduce(&out, &["--collect"], &[]).expect_error("--collect of nothing", &["plan.json"]);
    reproduce(&out, &["--resubmit-failed"], &[])
        .expect_error("--resubmit-failed of nothing", &["plan.json"]);
    assert!(!out.exists(), "nothing written");
}

/// A two-point sweep of the bottle (one seed, one iteration, two policy epoch counts).
const SWEEP: &str = "\
tasks = [\"bottle\"]
seeds = [1]
samples = 1
iterations = 1
[config]
samples.per_condition = 2
[grid]
\"policy.epochs\" = [5, 10]
";

fn sweep(file: &str, out: &Path, extra: &[&str], env: &[(&'static str, String)]) -> Run {
    gps_cli_out(&["reproduce", "--quiet", "--sweep", file], out, extra, env)
}

#[test]
fn a_sweep_on_slurm_gives_the_local_sweep_s_table_per_grid_point() {
    if !slurm_available() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let file = write_file(dir.path(), "sweep.toml", SWEEP);
    let local = dir.path().join("local");
    timed("local sweep", || {
        sweep(&file, &local, &["--jobs", "2"], &[]).expect_success("local sweep")
    });
    let cluster = Cluster::start();
    let slurm = dir.path().join("slurm");
    let run = timed("Slurm sweep", || {
        sweep(
            &file,
            &slurm,
            &["--slurm", "--poll-seconds", "1"],
            &cluster.env(),
        )
        .expect_success("Slurm sweep")
    });
    assert!(
        run.stdout.contains("swept 2 grid points at 1 seeds"),
        "{}",
        run.stdout
    );
    drop(cluster);

    let (a, b) = (results(&local), results(&slurm));
    assert_eq!(a.0, b.0, "measurements");
    assert_eq!(a.1, b.1, "eval reports");
    let points = |out: &Path| read_json(&out.join("results.json"))["points"].clone();
    assert_eq!(points(&local), points(&slurm), "results per grid point");
    let p = points(&slurm);
    assert_eq!(p.as_array().unwrap().len(), 2);
    assert_eq!(p[1]["point"], "bottle_ours_g1");
    assert_eq!(p[1]["settings"]["policy.epochs"], "10");
    assert_eq!(p[1]["seeds"], serde_json::json!([1]));
    let success = &p[1]["measures"]["success"];
    let (mean, low, high) = (
        success["mean"].as_f64().unwrap(),
        success["low"].as_f64().unwrap(),
        success["high"].as_f64().unwrap(),
    );
    assert!(
        (0.0..=1.0).contains(&mean) && low <= mean && mean <= high,
        "{success}"
    );
    // Each point trained with its own grid value.
    for (point, epochs) in [("bottle_ours_g0", 5), ("bottle_ours_g1", 10)] {
        let config =
            std::fs::read_to_string(slurm.join(format!("runs/{point}_seed1/config.toml"))).unwrap();
        let table: toml::Table = config.parse().unwrap();
        assert_eq!(
            table["policy"]["epochs"].as_integer(),
            Some(epochs),
            "{point}"
        );
        assert_eq!(table["iterations"].as_integer(), Some(1), "{point}");
    }
    let md = std::fs::read_to_string(slurm.join("sweep.md")).unwrap();
    for needle in [
        "## bottle",
        "| point | method | `policy.epochs` | seeds | height_m | success |",
        "| bottle_ours_g0 | ours | 5 | 1 | ",
        "| bottle_ours_g1 | ours | 10 | 1 | ",
    ] {
        assert!(md.contains(needle), "sweep.md lacks `{needle}`:\n{md}");
    }
    assert_eq!(
        std::fs::read_to_string(slurm.join("sweep.toml")).unwrap(),
        SWEEP
    );
}

#[test]
fn a_bad_sweep_file_names_the_file_and_key_and_writes_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    for (text, needles) in [
        (
            "tasks = [\"bottle\"]\nseeds = [1]\nseed = 3\n",
            &["bad.toml", "seed"][..],
        ),
        (
            "tasks = [\"bottle\"]\nseeds = [1]\n[grid]\n\"policy.epochz\" = [3]\n",
            &["bad.toml", "epochz"][..],
        ),
        (
            "tasks = [\"bottle\"]\nmethods = [\"oracle\"]\nseeds = [1]\n",
            &["bad.toml", "methods", "oracle"][..],
        ),
        (
            "tasks = \"bottle\"\nseeds = [1]\n",
            &["bad.toml", "tasks"][..],
        ),
        ("tasks = [\"bottle\"\n", &["bad.toml"][..]),
    ] {
        let file = write_file(dir.path(), "bad.toml", text);
        sweep(&file, &out, &[], &[]).expect_error(text, needles);
        assert!(!out.exists(), "{text}: nothing written");
    }
    sweep(
        &dir.path().join("missing.toml").display().to_string(),
        &out,
        &[],
        &[],
    )
    .expect_error("a missing sweep file", &["missing.toml", "cannot read"]);
    assert!(!out.exists());
}
