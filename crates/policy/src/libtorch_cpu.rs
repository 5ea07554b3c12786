//! libtorch's CPU kernels pinned to one instruction set, so that a run's numbers should not
//! depend on which x86-64 CPU with AVX2 it runs on (MKL's guarantee; checked on one machine
//! only, see "The CPU" in `docs/experiments.md`).
//!
//! libtorch picks its kernels by the CPU: MKL's matrix products (the policy network's layers)
//! and ATen's vectorised element-wise and reduction kernels take an AVX-512, AVX2 or SSE
//! branch, and the branches sum in different orders. The rest of the project does not: faer
//! goes no wider than AVX2 without its `nightly` feature, and lfd-core's kernels and rapier fix
//! their order of operations. Capping ATen and MKL below AVX2 (`ATEN_CPU_CAPABILITY=default`,
//! `MKL_ENABLE_INSTRUCTIONS=SSE4_2`) on an AVX2 machine changed a valve
//! `policy.json`. On a CPU with AVX2 and FMA, [`pin`] therefore sets MKL's conditional
//! numerical reproducibility branch (`MKL_CBWR=AVX2`, which MKL documents as giving the same
//! results on every processor that supports it) and `ATEN_CPU_CAPABILITY=avx2`, unless the
//! user has set them.

/// The environment variables that select libtorch's CPU kernels, and the AVX2 values.
const PINS: [(&str, &str); 2] = [("MKL_CBWR", "AVX2"), ("ATEN_CPU_CAPABILITY", "avx2")];

/// Sets the AVX2 pins where the CPU has AVX2 and FMA and the variable is unset. Must run
/// before libtorch's first computation and before any other thread starts (the start of
/// `main`), since libtorch reads the variables once and `set_var` is not thread-safe.
pub fn pin() {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma") {
        for (key, value) in PINS {
            if std::env::var_os(key).is_none() {
                std::env::set_var(key, value);
            }
        }
    }
}

/// Runs libtorch's operations on the calling thread only (`tch::set_num_threads(1)`), so that
/// the policy update does not start a thread pool of its own beside the program's. Call it
/// after [`pin`].
pub fn single_threaded() {
    tch::set_num_threads(1);
}

/// The kernel selection in effect, for reports: `MKL_CBWR=AVX2, ATEN_CPU_CAPABILITY=avx2`, or
/// `libtorch's own choice` where neither is set.
pub fn selection() -> String {
    let set: Vec<String> = PINS
        .iter()
        .filter_map(|(key, _)| std::env::var(key).ok().map(|v| format!("{key}={v}")))
        .collect();
    if set.is_empty() {
        "libtorch's own choice".into()
    } else {
        set.join(", ")
    }
}
