//! Benchmark of the solver steps the reference times, on reference case files:
//! `cargo run --release -p lfd-core --example solver_bench -- [--python PY --gps-src DIR] [FILE...]`.
//! Without files it times the two cases issue 17 tracks, `lqr_dgd_realistic.json` and
//! `dynamics_fit_realistic.json` of the reference folder (`LFD_REFERENCE_DIR`, by default
//! `../shared/reference/gps` next to the repository, as for the reference tests).
//!
//! For each file, `main` dispatches on `config.kind` to one `bench_*` function that runs the
//! operation on the file's inputs repeatedly and prints one JSON line
//! `{"file": ..., "kind": ..., "reps": ..., "median_s": ..., "median_cpu_s": ...,
//! "reference_s": ..., "speedup": ...}`; files of other kinds are skipped with a note on
//! stderr. Single-threaded.
//!
//! `median_s` is the median wall time of one call, `median_cpu_s` the median CPU time of the
//! calling thread over the same calls (null where the platform gives none; on a shared,
//! loaded machine it is the steadier figure), `reference_s` the Python reference's time for
//! the same operation on the project's 2-core development machine and
//! `speedup = reference_s / median_s`.
//!
//! For the η search the line also holds `products_cpu_s`, the CPU time its dense matrix
//! products (faer's matmul) take alone, each timed by itself on hot buffers and multiplied
//! by the number of times the search runs it: the part of the search that only faster
//! products or fewer of them could shorten. With `--python`, `python_speedup_cpu_products_only`
//! is the Python reference's CPU time over it: the ratio the search would reach if nothing
//! but its products cost time.
//!
//! With `--python PY --gps-src DIR` (an interpreter with numpy and scipy, and cbfinn/gps's
//! `python/` folder) each case is also timed in the Python reference right after the Rust
//! side, in the same run, by `scripts/time_gps_reference.py` (single-threaded BLAS); the
//! line then also holds `python_median_s` and `python_median_cpu_s` and the ratios of the
//! same-run timings, `python_speedup = python_median_s / median_s` and `python_speedup_cpu
//! = python_median_cpu_s / median_cpu_s` (the CPU ratio is the steadier one under load).

use std::path::Path;
use std::time::Instant;

use faer::linalg::matmul::matmul;
use faer::{Accum, MatMut, MatRef, Par};
use lfd_core::lqg::{dual_gradient_descent, DualSettings, TrajOptAugmentation};
use lfd_core::{LinearDynamics, LinearGaussianController, QuadraticCost};
use serde_json::Value;

/// The Python reference's time (seconds) for the full η search (`TrajOptLQRPython.update`)
/// on `lqr_dgd_realistic.json`, measured on the project's 2-core machine.
const REFERENCE_S_LQR_DGD: f64 = 0.065;
/// The Python reference's time (seconds) for `DynamicsLRPrior.fit` given the fitted prior on
/// `dynamics_fit_realistic.json`, measured on the same machine.
const REFERENCE_S_DYNAMICS_FIT: f64 = 0.019;

/// Repetitions and median wall and CPU times of one timed operation.
struct Timing {
    reps: usize,
    median_s: f64,
    median_cpu_s: Option<f64>,
    /// For the η search: the CPU seconds its dense matrix products alone take
    /// ([`eta_search_products_cpu_s`]).
    products_cpu_s: Option<f64>,
}

/// CPU time consumed so far by the calling thread, in seconds
/// (`clock_gettime(CLOCK_THREAD_CPUTIME_ID)`), on 64-bit Linux.
#[cfg(all(target_os = "linux", target_pointer_width = "64"))]
fn thread_cpu_seconds() -> Option<f64> {
    /// `struct timespec` of 64-bit Linux.
    #[repr(C)]
    struct Timespec {
        seconds: i64,
        nanoseconds: i64,
    }
    const CLOCK_THREAD_CPUTIME_ID: i32 = 3;
    extern "C" {
        fn clock_gettime(clock: i32, time: *mut Timespec) -> i32;
    }
    let mut time = Timespec {
        seconds: 0,
        nanoseconds: 0,
    };
    // SAFETY: `time` is a valid, writable `struct timespec` for the duration of the call.
    let status = unsafe { clock_gettime(CLOCK_THREAD_CPUTIME_ID, &mut time) };
    (status == 0).then_some(time.seconds as f64 + time.nanoseconds as f64 * 1e-9)
}

#[cfg(not(all(target_os = "linux", target_pointer_width = "64")))]
fn thread_cpu_seconds() -> Option<f64> {
    None
}

/// The middle element of `values` after sorting.
fn median(values: &mut [f64]) -> f64 {
    values.sort_by(f64::total_cmp);
    values[values.len() / 2]
}

/// Runs `op` at least 20 times and for at least one second (at most 10 000 times); the
/// medians of the per-call wall and thread-CPU times.
fn time_repeatedly(mut op: impl FnMut() -> Result<(), String>) -> Result<Timing, String> {
    op()?; // warm-up
    let mut wall = Vec::new();
    let mut cpu = Vec::new();
    let start = Instant::now();
    while wall.len() < 20 || (start.elapsed().as_secs_f64() < 1.0 && wall.len() < 10_000) {
        let c0 = thread_cpu_seconds();
        let t0 = Instant::now();
        op()?;
        wall.push(t0.elapsed().as_secs_f64());
        if let (Some(c0), Some(c1)) = (c0, thread_cpu_seconds()) {
            cpu.push(c1 - c0);
        }
    }
    Ok(Timing {
        reps: wall.len(),
        median_s: median(&mut wall),
        median_cpu_s: (cpu.len() == wall.len()).then(|| median(&mut cpu)),
        products_cpu_s: None,
    })
}

/// A nested JSON array of numbers, flattened row-major.
fn flat(v: &Value, key: &str) -> Result<Vec<f64>, String> {
    fn walk(v: &Value, out: &mut Vec<f64>) -> bool {
        match v {
            Value::Array(items) => items.iter().all(|i| walk(i, out)),
            Value::Number(n) => n.as_f64().map(|x| out.push(x)).is_some(),
            _ => false,
        }
    }
    let mut out = Vec::new();
    if walk(&v[key], &mut out) {
        Ok(out)
    } else {
        Err(format!("inputs.{key}: not a numeric array"))
    }
}

fn number(v: &Value, key: &str) -> Result<f64, String> {
    v[key]
        .as_f64()
        .ok_or_else(|| format!("{key}: not a number"))
}

fn size(config: &Value, key: &str) -> Result<usize, String> {
    config[key]
        .as_u64()
        .map(|v| v as usize)
        .ok_or_else(|| format!("config.{key}: not an integer"))
}

/// The full η search (`TrajOptLQRPython.update`) on an `lqr_dgd` case.
fn bench_lqr_dgd(config: &Value, inputs: &Value) -> Result<Timing, String> {
    let (t, dx, du) = (size(config, "T")?, size(config, "dX")?, size(config, "dU")?);
    let e = |e: lfd_core::LfdError| e.to_string();
    let prev = LinearGaussianController::new(
        t,
        dx,
        du,
        flat(inputs, "prev_K")?,
        flat(inputs, "prev_k")?,
        flat(inputs, "prev_pol_covar")?,
    )
    .map_err(e)?;
    let dynamics = LinearDynamics::new(
        t,
        dx,
        du,
        flat(inputs, "Fm")?,
        flat(inputs, "fv")?,
        flat(inputs, "dyn_covar")?,
    )
    .map_err(e)?;
    let cost = QuadraticCost::new(
        t,
        dx,
        du,
        flat(inputs, "Cm")?,
        flat(inputs, "cv")?,
        vec![0.0; t],
    )
    .map_err(e)?;
    let max_ent = config["max_ent_traj"].as_f64().unwrap_or(0.0);
    let settings = DualSettings {
        initial_kl_multiplier: number(inputs, "eta")?,
        base_kl_step: number(inputs, "base_kl_step")?,
        step_mult: number(inputs, "step_mult")?,
        ..DualSettings::default()
    };
    let (x0_mean, x0_cov) = (flat(inputs, "x0mu")?, flat(inputs, "x0sigma")?);
    let search = || {
        let aug = TrajOptAugmentation::new(&cost, &prev, max_ent).map_err(e)?;
        dual_gradient_descent(&dynamics, &x0_mean, &x0_cov, &aug, &prev, &settings, 0).map_err(e)
    };
    let trace = search()?.trace;
    // As in the reference, the timed call includes the cost augmentation set-up.
    let mut timing = time_repeatedly(|| search().map(|_| ()))?;
    let sweeps = trace.iter().map(|i| i.backward_attempts).sum();
    timing.products_cpu_s = eta_search_products_cpu_s(t, dx, du, sweeps, trace.len())?;
    Ok(timing)
}

/// The CPU seconds that the dense products of one η search with `sweeps` backward sweeps
/// and `trials` forward passes and KLs take alone: each product of the passes (faer's
/// matmul, with the shapes, transposes and strides `lqg::dense` gives it) timed by itself
/// and multiplied by the number of times the search runs it ([`Products`]). None where the
/// platform has no thread CPU clock. What the search spends beyond this is its own loops
/// and allocation.
fn eta_search_products_cpu_s(
    t: usize,
    dx: usize,
    du: usize,
    sweeps: usize,
    trials: usize,
) -> Result<Option<f64>, String> {
    let mut buffers = Products::new(dx, du);
    let schedule: [(usize, Product); 10] = [
        ((t - 1) * sweeps, Products::value_times_dynamics),
        ((t - 1) * sweeps, Products::q_upper),
        (t * sweeps, Products::value_from_gain),
        (t * trials, Products::state_action_covariance),
        (t * trials, Products::action_covariance),
        ((t - 1) * trials, Products::dynamics_times_marginal),
        ((t - 1) * trials, Products::next_state_upper),
        (t * trials, Products::kl_gain_difference),
        (t, Products::precision_times_gain),
        (t, Products::gain_form),
    ];
    let mut total = Some(0.0);
    for (count, product) in schedule {
        let seconds = per_call(&mut || product(&mut buffers))?;
        total = total.zip(seconds).map(|(sum, s)| sum + count as f64 * s);
    }
    Ok(total)
}

/// The median CPU seconds of one call of `product`, timed over batches of 100.
fn per_call(product: &mut dyn FnMut()) -> Result<Option<f64>, String> {
    const REPS: usize = 100;
    let timing = time_repeatedly(|| {
        (0..REPS).for_each(|_| product());
        Ok(())
    })?;
    Ok(timing.median_cpu_s.map(|s| s / REPS as f64))
}

/// One of the η search's products, on [`Products`]' buffers.
type Product = fn(&mut Products);

/// Operands of the η search's products (filled with arbitrary finite numbers), laid out as
/// the passes lay theirs out: row-major, the d x d blocks (d = dX + dU) of Q, Σ̂ and the
/// next marginal taken as sub-matrices.
struct Products {
    dx: usize,
    du: usize,
    f: Vec<f64>,
    value: Vec<f64>,
    gain: Vec<f64>,
    precision: Vec<f64>,
    q: Vec<f64>,
    sigma: Vec<f64>,
    next: Vec<f64>,
    wide: Vec<f64>,
    narrow: Vec<f64>,
}

impl Products {
    fn new(dx: usize, du: usize) -> Self {
        let d = dx + du;
        let fill = |n: usize, k: f64| (0..n).map(|i| (i as f64 * k).sin()).collect();
        Products {
            dx,
            du,
            f: fill(dx * d, 0.37),
            value: fill(dx * dx, 0.11),
            gain: fill(du * dx, 0.23),
            precision: fill(du * du, 0.5),
            q: fill(d * d, 0.7),
            sigma: fill(d * d, 0.3),
            next: fill(d * d, 0.9),
            wide: fill(dx * d, 0.13),
            narrow: fill(du * dx, 0.29),
        }
    }

    fn d(&self) -> usize {
        self.dx + self.du
    }

    /// Backward, T-1 steps a sweep: V_{t+1} F_t.
    fn value_times_dynamics(&mut self) {
        let (dx, d) = (self.dx, self.d());
        let dst = MatMut::from_row_major_slice_mut(&mut self.wide, dx, d);
        matmul(
            dst,
            Accum::Replace,
            rm(&self.value, dx, dx),
            rm(&self.f, dx, d),
            1.0,
            Par::Seq,
        );
    }

    /// Backward, T-1 steps a sweep: the upper triangle of Q += Fᵀ (V F).
    fn q_upper(&mut self) {
        let (dx, d) = (self.dx, self.d());
        let dst = MatMut::from_row_major_slice_mut(&mut self.q, d, d);
        let (lhs, rhs) = (rm(&self.f, dx, d).transpose(), rm(&self.wide, dx, d));
        upper_product(dst, lhs, rhs);
    }

    /// Backward, T steps a sweep: V_t += Q_xu K_t.
    fn value_from_gain(&mut self) {
        let (dx, du, d) = (self.dx, self.du, self.d());
        let q_xu = rm(&self.q, d, d).submatrix(0, dx, dx, du);
        let dst = MatMut::from_row_major_slice_mut(&mut self.next, d, d);
        let dst = dst.submatrix_mut(0, 0, dx, dx);
        matmul(dst, Accum::Add, q_xu, rm(&self.gain, du, dx), 1.0, Par::Seq);
    }

    /// Forward, T steps a pass: Σxu = Σxx Kᵀ.
    fn state_action_covariance(&mut self) {
        let (dx, du, d) = (self.dx, self.du, self.d());
        let mut full = MatMut::from_row_major_slice_mut(&mut self.sigma, d, d);
        let (top, _) = full.as_mut().split_at_row_mut(dx);
        let (sxx, sxu) = top.split_at_col_mut(dx);
        let k_t = rm(&self.gain, du, dx).transpose();
        matmul(sxu, Accum::Replace, sxx.as_ref(), k_t, 1.0, Par::Seq);
    }

    /// Forward, T steps a pass: Σuu = K Σxu (before Σ_t is added).
    fn action_covariance(&mut self) {
        let (dx, du, d) = (self.dx, self.du, self.d());
        let mut full = MatMut::from_row_major_slice_mut(&mut self.sigma, d, d);
        let (top, bottom) = full.as_mut().split_at_row_mut(dx);
        let (_, sxu) = top.split_at_col_mut(dx);
        let (_, suu) = bottom.split_at_col_mut(dx);
        matmul(
            suu,
            Accum::Replace,
            rm(&self.gain, du, dx),
            sxu.as_ref(),
            1.0,
            Par::Seq,
        );
    }

    /// Forward, T-1 steps a pass: F_t Σ̂_t.
    fn dynamics_times_marginal(&mut self) {
        let (dx, d) = (self.dx, self.d());
        let dst = MatMut::from_row_major_slice_mut(&mut self.wide, dx, d);
        matmul(
            dst,
            Accum::Replace,
            rm(&self.f, dx, d),
            rm(&self.sigma, d, d),
            1.0,
            Par::Seq,
        );
    }

    /// Forward, T-1 steps a pass: the upper triangle of S_{t+1} += (F Σ̂) Fᵀ.
    fn next_state_upper(&mut self) {
        let (dx, d) = (self.dx, self.d());
        let dst = MatMut::from_row_major_slice_mut(&mut self.next, d, d);
        let dst = dst.submatrix_mut(0, 0, dx, dx);
        let (lhs, rhs) = (rm(&self.wide, dx, d), rm(&self.f, dx, d).transpose());
        upper_product(dst, lhs, rhs);
    }

    /// KL, T steps a trial: ΔK Σxx.
    fn kl_gain_difference(&mut self) {
        let (dx, du, d) = (self.dx, self.du, self.d());
        let sxx = rm(&self.sigma, d, d).submatrix(0, 0, dx, dx);
        let dst = MatMut::from_row_major_slice_mut(&mut self.narrow, du, dx);
        matmul(
            dst,
            Accum::Replace,
            rm(&self.gain, du, dx),
            sxx,
            1.0,
            Par::Seq,
        );
    }

    /// The anchor's forms, T steps a search: P K.
    fn precision_times_gain(&mut self) {
        let (dx, du) = (self.dx, self.du);
        let dst = MatMut::from_row_major_slice_mut(&mut self.narrow, du, dx);
        let (lhs, rhs) = (rm(&self.precision, du, du), rm(&self.gain, du, dx));
        matmul(dst, Accum::Replace, lhs, rhs, 1.0, Par::Seq);
    }

    /// The anchor's forms, T steps a search: Kᵀ (P K).
    fn gain_form(&mut self) {
        let (dx, du, d) = (self.dx, self.du, self.d());
        let dst = MatMut::from_row_major_slice_mut(&mut self.q, d, d);
        let dst = dst.submatrix_mut(0, 0, dx, dx);
        let (lhs, rhs) = (rm(&self.gain, du, dx).transpose(), rm(&self.narrow, du, dx));
        matmul(dst, Accum::Replace, lhs, rhs, 1.0, Par::Seq);
    }
}

/// A row-major `rows x cols` view of the start of `v`.
fn rm(v: &[f64], rows: usize, cols: usize) -> MatRef<'_, f64> {
    MatRef::from_row_major_slice(&v[..rows * cols], rows, cols)
}

/// The upper triangle of dst += lhs · rhs, as `lqg::dense::gemm_upper` computes it.
fn upper_product(dst: MatMut<'_, f64>, lhs: MatRef<'_, f64>, rhs: MatRef<'_, f64>) {
    use faer::linalg::matmul::triangular::{matmul, BlockStructure};
    let (upper, rect) = (BlockStructure::TriangularUpper, BlockStructure::Rectangular);
    matmul(dst, upper, Accum::Add, lhs, rect, rhs, rect, 1.0, Par::Seq);
}

/// The dynamics fit given the already-fitted GMM prior (`DynamicsLRPrior.fit`) on a
/// `dynamics_fit_gmm_prior` case; the prior's EM (replayed from `gmm_init_cidx`) is not
/// timed.
fn bench_dynamics_fit(config: &Value, inputs: &Value) -> Result<Timing, String> {
    use lfd_core::dynamics_fit::{fit_dynamics_with_prior, DynamicsPriorGmm, GmmPriorConfig};
    use lfd_core::gmm::GmmInit;
    use lfd_core::trajectory_batch::TrajectoryBatch;
    let (t, dx, du) = (size(config, "T")?, size(config, "dX")?, size(config, "dU")?);
    let e = |e: lfd_core::LfdError| e.to_string();
    let (x, u) = (flat(inputs, "X")?, flat(inputs, "U")?);
    let n = x.len() / (t * dx);
    let batch = TrajectoryBatch::new(n, t, dx, du, x, u).map_err(e)?;
    let cidx: Vec<usize> = flat(inputs, "gmm_init_cidx")?
        .iter()
        .map(|&c| c as usize)
        .collect();
    let mut prior = DynamicsPriorGmm::new(GmmPriorConfig::default()).map_err(e)?;
    prior
        .update(&batch, GmmInit::Assignment(&cidx))
        .map_err(e)?;
    let regularization = number(inputs, "regularization")?;
    time_repeatedly(|| {
        fit_dynamics_with_prior(&batch, &prior, regularization)
            .map(|_| ())
            .map_err(e)
    })
}

fn run(path: &Path) -> Result<Option<(String, Timing, f64)>, String> {
    if path.extension().is_none_or(|e| e != "json") {
        return Ok(None);
    }
    let text = std::fs::read_to_string(path).map_err(|e| e.to_string())?;
    let case: Value = serde_json::from_str(&text).map_err(|e| e.to_string())?;
    let kind = case["config"]["kind"]
        .as_str()
        .ok_or("no config.kind")?
        .to_string();
    let (timing, reference_s) = match kind.as_str() {
        "lqr_dgd" => (
            bench_lqr_dgd(&case["config"], &case["inputs"])?,
            REFERENCE_S_LQR_DGD,
        ),
        "dynamics_fit_gmm_prior" => (
            bench_dynamics_fit(&case["config"], &case["inputs"])?,
            REFERENCE_S_DYNAMICS_FIT,
        ),
        _ => return Ok(None),
    };
    Ok(Some((kind, timing, reference_s)))
}

/// The Python reference to time in the same run: the interpreter and cbfinn/gps's `python/`.
struct PythonReference {
    python: String,
    gps_src: String,
}

/// Median wall and CPU seconds of the Python reference on `file`, from
/// `scripts/time_gps_reference.py`'s JSON line.
fn time_python(py: &PythonReference, file: &str) -> Result<(f64, f64), String> {
    let script = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../scripts/time_gps_reference.py"
    );
    let output = std::process::Command::new(&py.python)
        .args([script, "--gps-src", &py.gps_src, file])
        .output()
        .map_err(|e| format!("{}: {e}", py.python))?;
    if !output.status.success() {
        return Err(format!(
            "python reference failed: {}",
            String::from_utf8_lossy(&output.stderr)
        ));
    }
    let line: Value = serde_json::from_slice(&output.stdout).map_err(|e| e.to_string())?;
    Ok((number(&line, "median_s")?, number(&line, "median_cpu_s")?))
}

/// The reference folder's cases timed when no file is given (see the module doc).
fn default_files() -> Vec<String> {
    let dir = match std::env::var_os("LFD_REFERENCE_DIR") {
        Some(dir) => std::path::PathBuf::from(dir),
        None => Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/reference/gps"),
    };
    ["lqr_dgd_realistic.json", "dynamics_fit_realistic.json"]
        .iter()
        .map(|name| dir.join(name).to_string_lossy().into_owned())
        .collect()
}

/// The case files (by default [`default_files`]) and the optional `--python PY --gps-src
/// DIR` pair.
fn parse_args() -> Result<(Vec<String>, Option<PythonReference>), String> {
    let (mut files, mut python, mut gps_src) = (Vec::new(), None, None);
    let mut args = std::env::args().skip(1);
    while let Some(arg) = args.next() {
        match arg.as_str() {
            "--python" => python = Some(args.next().ok_or("--python needs a value")?),
            "--gps-src" => gps_src = Some(args.next().ok_or("--gps-src needs a value")?),
            _ => files.push(arg),
        }
    }
    let reference = match (python, gps_src) {
        (Some(python), Some(gps_src)) => Some(PythonReference { python, gps_src }),
        (None, None) => None,
        _ => return Err("--python and --gps-src go together".into()),
    };
    if files.is_empty() {
        files = default_files();
    }
    Ok((files, reference))
}

/// The JSON line of one timed case, with the same-run Python timing when there is one.
fn report(file: &str, kind: &str, timing: &Timing, reference_s: f64, python: Option<(f64, f64)>) {
    let mut line = serde_json::json!({
        "file": file,
        "kind": kind,
        "reps": timing.reps,
        "median_s": timing.median_s,
        "median_cpu_s": timing.median_cpu_s,
        "reference_s": reference_s,
        "speedup": reference_s / timing.median_s,
    });
    if let Some(products) = timing.products_cpu_s {
        line["products_cpu_s"] = products.into();
    }
    if let Some((wall, cpu)) = python {
        line["python_median_s"] = wall.into();
        line["python_median_cpu_s"] = cpu.into();
        line["python_speedup"] = (wall / timing.median_s).into();
        line["python_speedup_cpu"] = timing.median_cpu_s.map(|c| cpu / c).into();
        if let Some(products) = timing.products_cpu_s {
            line["python_speedup_cpu_products_only"] = (cpu / products).into();
        }
    }
    println!("{line}");
}

fn main() {
    let (files, python) = parse_args().unwrap_or_else(|e| {
        eprintln!("solver_bench: {e}\nusage: solver_bench [--python PY --gps-src DIR] [FILE...]");
        std::process::exit(2);
    });
    let mut failed = false;
    for file in &files {
        let timed = run(Path::new(file)).and_then(|t| match (t, &python) {
            (Some((kind, timing, reference_s)), Some(py)) => {
                let measured = time_python(py, file)?;
                Ok(Some((kind, timing, reference_s, Some(measured))))
            }
            (t, _) => Ok(t.map(|(kind, timing, reference_s)| (kind, timing, reference_s, None))),
        });
        match timed {
            Ok(Some((kind, timing, reference_s, measured))) => {
                report(file, &kind, &timing, reference_s, measured)
            }
            Ok(None) => eprintln!("{file}: not a case of a benchmarked kind, skipped"),
            Err(e) => {
                eprintln!("{file}: {e}");
                failed = true;
            }
        }
    }
    if failed {
        std::process::exit(1);
    }
}
