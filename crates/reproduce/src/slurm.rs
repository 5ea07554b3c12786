//! Running a reproduce's jobs as a Slurm array job: the batch script, its submission with
//! `sbatch`, and what each array task leaves behind.
//!
//! Array task K runs `gps-cli reproduce --job K --out OUT`, exactly what a local pool worker
//! runs, so a job's results are the same wherever it ran. The output folder is assumed to be
//! on a filesystem the submitting machine and the compute nodes share. Accounting (`sacct`) is
//! often not set up on small clusters, so nothing here relies on it: a task's end is read
//! from the queue (`squeue`, see [`crate::queue`]) together with the exit marker the batch
//! script writes into `OUT/slurm/exit/K` after the job.

use serde::{Deserialize, Serialize};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::Command;

use crate::error::ReproduceError;
use crate::plan::{to_json, Layout, Plan};
use gps_run::atomic::write_atomic;

/// The resources asked for each array task (`--partition`, `--cpus-per-task`, `--mem`,
/// `--time`); what is not given is left to the cluster's defaults.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Resources {
    pub partition: Option<String>,
    pub cpus_per_task: Option<u32>,
    pub mem: Option<String>,
    pub time: Option<String>,
}

/// The files of `OUT/slurm/`.
pub struct SlurmLayout {
    pub dir: PathBuf,
}

impl SlurmLayout {
    pub fn new(layout: &Layout) -> SlurmLayout {
        SlurmLayout {
            dir: layout.out.join("slurm"),
        }
    }
    pub fn script(&self) -> PathBuf {
        self.dir.join("reproduce.sbatch")
    }
    /// The job table: array index, job name, one line each.
    pub fn table(&self) -> PathBuf {
        self.dir.join("jobs.tsv")
    }
    pub fn submissions(&self) -> PathBuf {
        self.dir.join("submissions.json")
    }
    /// Array task K's stdout and stderr (Slurm's `--output`).
    pub fn log(&self, index: usize) -> PathBuf {
        self.dir.join("logs").join(format!("task_{index}.log"))
    }
    /// The log relative to the output folder, as the report names it.
    pub fn log_name(index: usize) -> String {
        format!("slurm/logs/task_{index}.log")
    }
    /// The exit status array task K's job ended with, written by the batch script.
    pub fn exit_marker(&self, index: usize) -> PathBuf {
        self.dir.join("exit").join(index.to_string())
    }
}

/// One `sbatch` of some of the plan's jobs.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Submission {
    /// Slurm's job id of the array.
    pub job_id: String,
    /// The array indices submitted (indices into the plan's jobs).
    pub tasks: Vec<usize>,
    /// Seconds since the Unix epoch at submission.
    pub submitted_at: u64,
}

/// Quotes `s` for the shell (single quotes, with embedded ones escaped).
fn shell_quote(s: &str) -> String {
    format!("'{}'", s.replace('\'', r"'\''"))
}

/// The batch script: one array task per job of the plan, each running the job alone and then
/// recording its exit status (written to a temporary file and renamed, like every output).
pub fn script(plan: &Plan, out: &Path, binary: &Path, resources: &Resources) -> String {
    let out_q = shell_quote(&out.display().to_string());
    let slurm = out.join("slurm");
    let mut s = String::from("#!/bin/bash\n");
    let _ = writeln!(
        s,
        "# Written by gps-cli reproduce --slurm: job K of {}/plan.json per array task K.",
        out.display()
    );
    let _ = writeln!(s, "#SBATCH --job-name=gps-reproduce");
    let _ = writeln!(s, "#SBATCH --array=0-{}", plan.jobs.len().saturating_sub(1));
    let _ = writeln!(
        s,
        "#SBATCH --output={}",
        slurm.join("logs/task_%a.log").display()
    );
    if let Some(p) = &resources.partition {
        let _ = writeln!(s, "#SBATCH --partition={p}");
    }
    if let Some(c) = resources.cpus_per_task {
        let _ = writeln!(s, "#SBATCH --cpus-per-task={c}");
    }
    if let Some(m) = &resources.mem {
        let _ = writeln!(s, "#SBATCH --mem={m}");
    }
    if let Some(t) = &resources.time {
        let _ = writeln!(s, "#SBATCH --time={t}");
    }
    let _ = writeln!(s, "set -u");
    let _ = writeln!(s, "k=\"$SLURM_ARRAY_TASK_ID\"");
    let _ = writeln!(
        s,
        "exit_dir={}",
        shell_quote(&slurm.join("exit").display().to_string())
    );
    let _ = writeln!(s, "rm -f \"$exit_dir/$k\"");
    let _ = writeln!(
        s,
        "{} reproduce --job \"$k\" --out {out_q}",
        shell_quote(&binary.display().to_string())
    );
    let _ = writeln!(s, "status=$?");
    let _ = writeln!(
        s,
        "echo \"$status\" > \"$exit_dir/.$k.tmp\" && mv \"$exit_dir/.$k.tmp\" \"$exit_dir/$k\""
    );
    let _ = writeln!(s, "exit \"$status\"");
    s
}

/// The job table: `index<TAB>name`, so that a user can tell which array task ran which job.
pub fn table(plan: &Plan) -> String {
    let mut s = String::from("index\tjob\n");
    for (k, job) in plan.jobs.iter().enumerate() {
        let _ = writeln!(s, "{k}\t{}", job.name());
    }
    s
}

/// Writes the batch script and the job table into `OUT/slurm/` (with its `logs/` and `exit/`
/// folders) and returns the script's path.
pub fn write_files(
    plan: &Plan,
    layout: &Layout,
    binary: &Path,
    resources: &Resources,
) -> Result<PathBuf, ReproduceError> {
    let sl = SlurmLayout::new(layout);
    for dir in [sl.dir.join("logs"), sl.dir.join("exit")] {
        std::fs::create_dir_all(&dir).map_err(ReproduceError::io(&dir, "cannot create"))?;
    }
    let out = absolute(&layout.out)?;
    let path = sl.script();
    write_atomic(&path, script(plan, &out, binary, resources).as_bytes())?;
    write_atomic(&sl.table(), table(plan).as_bytes())?;
    Ok(path)
}

/// `path` made absolute (the array tasks may start in another folder).
pub fn absolute(path: &Path) -> Result<PathBuf, ReproduceError> {
    std::path::absolute(path).map_err(ReproduceError::io(path, "cannot make absolute"))
}

/// The binary the array tasks run: this one, by its absolute path, which must be on the
/// shared filesystem too.
pub fn binary() -> Result<PathBuf, ReproduceError> {
    std::env::current_exe().map_err(|source| ReproduceError::SlurmBinary { source })
}

/// Array indices as `sbatch --array` takes them: `0-3,7,9-10`.
pub fn array_spec(tasks: &[usize]) -> String {
    let mut sorted = tasks.to_vec();
    sorted.sort_unstable();
    sorted.dedup();
    let mut parts = Vec::new();
    let mut i = 0;
    while i < sorted.len() {
        let start = sorted[i];
        while i + 1 < sorted.len() && sorted[i + 1] == sorted[i] + 1 {
            i += 1;
        }
        parts.push(if sorted[i] == start {
            start.to_string()
        } else {
            format!("{start}-{}", sorted[i])
        });
        i += 1;
    }
    parts.join(",")
}

/// Submits array tasks `tasks` of the script with `sbatch --parsable --array=...` and
/// records the submission in `OUT/slurm/submissions.json`.
pub fn submit(layout: &Layout, tasks: &[usize]) -> Result<Submission, ReproduceError> {
    let sl = SlurmLayout::new(layout);
    for &k in tasks {
        let marker = sl.exit_marker(k);
        if marker.exists() {
            std::fs::remove_file(&marker).map_err(ReproduceError::io(&marker, "cannot remove"))?;
        }
    }
    let output = Command::new("sbatch")
        .arg("--parsable")
        .arg(format!("--array={}", array_spec(tasks)))
        .arg(sl.script())
        .output()
        .map_err(|source| ReproduceError::SlurmCommand {
            program: "sbatch",
            needs: format!(
                "--slurm needs Slurm's sbatch and squeue on PATH (the script is at {})",
                sl.script().display()
            ),
            source,
        })?;
    let stdout = String::from_utf8_lossy(&output.stdout);
    if !output.status.success() {
        return Err(ReproduceError::Slurm(format!(
            "sbatch {} failed ({}): {}",
            sl.script().display(),
            output.status,
            String::from_utf8_lossy(&output.stderr).trim()
        )));
    }
    // `--parsable` prints `jobid` or `jobid;cluster`.
    let job_id = stdout.trim().split(';').next().unwrap_or("").to_string();
    if job_id.is_empty() || !job_id.chars().all(|c| c.is_ascii_digit()) {
        return Err(ReproduceError::Slurm(format!(
            "sbatch {}: expected a job id on its output, got `{}`",
            sl.script().display(),
            stdout.trim()
        )));
    }
    let submission = Submission {
        job_id,
        tasks: tasks.to_vec(),
        submitted_at: unix_now(),
    };
    let mut all = submissions(layout)?;
    all.push(submission.clone());
    write_atomic(&sl.submissions(), &to_json(&all, "the Slurm submissions")?)?;
    Ok(submission)
}

pub fn unix_now() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs())
}

/// Every submission recorded in `OUT/slurm/submissions.json`, oldest first (none if absent).
pub fn submissions(layout: &Layout) -> Result<Vec<Submission>, ReproduceError> {
    let path = SlurmLayout::new(layout).submissions();
    if !path.exists() {
        return Ok(Vec::new());
    }
    let text = std::fs::read_to_string(&path).map_err(|e| ReproduceError::file(&path, e))?;
    serde_json::from_str(&text).map_err(ReproduceError::corrupt(
        &path,
        "a list of Slurm submissions",
    ))
}

/// Why array task `index` has no outcome: its job's exit status and last error line, or that
/// it ended without one (killed by Slurm: time or memory limit, cancelled, node failure).
pub fn failure_message(layout: &Layout, index: usize) -> String {
    let sl = SlurmLayout::new(layout);
    let error_line = std::fs::read_to_string(sl.log(index)).ok().and_then(|log| {
        log.lines()
            .rev()
            .find_map(|l| l.strip_prefix("gps-cli: error: ").map(str::to_string))
    });
    let status = std::fs::read_to_string(sl.exit_marker(index))
        .ok()
        .map(|s| s.trim().to_string());
    match (status, error_line) {
        (_, Some(line)) => line,
        (Some(status), None) => format!("the job exited with status {status}"),
        (None, None) => "the array task ended without an exit status (killed by Slurm: time or memory limit, cancelled, node failure; or never ran)".into(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_failed_task_is_described_by_its_error_line_else_its_status_else_as_killed() {
        let dir = tempfile::tempdir().unwrap();
        let layout = Layout {
            out: dir.path().into(),
        };
        let sl = SlurmLayout::new(&layout);
        std::fs::create_dir_all(sl.dir.join("logs")).unwrap();
        std::fs::create_dir_all(sl.dir.join("exit")).unwrap();
        assert!(failure_message(&layout, 3).contains("killed by Slurm"));
        std::fs::write(sl.exit_marker(3), "137\n").unwrap();
        assert_eq!(
            failure_message(&layout, 3),
            "the job exited with status 137"
        );
        std::fs::write(
            sl.log(3),
            "gps-cli: error: first\nnoise\ngps-cli: error: runs/x: cannot write\n",
        )
        .unwrap();
        assert_eq!(failure_message(&layout, 3), "runs/x: cannot write");
    }

    #[test]
    fn array_specs_join_runs_of_indices() {
        assert_eq!(array_spec(&[0, 1, 2, 3]), "0-3");
        assert_eq!(array_spec(&[7, 0, 1, 9, 10, 3]), "0-1,3,7,9-10");
        assert_eq!(array_spec(&[5]), "5");
    }

    #[test]
    fn the_script_runs_the_array_task_s_job_and_records_its_status() {
        let plan = Plan::new(&[hand_sim::Task::Bottle], &[1, 2], 2, 1000, Some(1));
        let resources = Resources {
            partition: Some("cpu".into()),
            cpus_per_task: Some(2),
            mem: Some("4G".into()),
            time: Some("01:00:00".into()),
        };
        let s = script(
            &plan,
            Path::new("/shared/o'ut"),
            Path::new("/opt/gps-cli"),
            &resources,
        );
        assert!(s.starts_with("#!/bin/bash\n"));
        // The bottle's three methods (ours, ours_mdgps, hand_designed) at two seeds.
        for line in [
            "#SBATCH --array=0-5",
            "#SBATCH --output=/shared/o'ut/slurm/logs/task_%a.log",
            "#SBATCH --partition=cpu",
            "#SBATCH --cpus-per-task=2",
            "#SBATCH --mem=4G",
            "#SBATCH --time=01:00:00",
            "'/opt/gps-cli' reproduce --job \"$k\" --out '/shared/o'\\''ut'",
        ] {
            assert!(s.lines().any(|l| l == line), "no line `{line}` in\n{s}");
        }
        let bare = script(
            &plan,
            Path::new("/o"),
            Path::new("/b"),
            &Resources::default(),
        );
        assert!(!bare.contains("--partition") && !bare.contains("--mem"));
        assert_eq!(table(&plan).lines().nth(1), Some("0\tbottle_ours_seed1"));
    }
}
