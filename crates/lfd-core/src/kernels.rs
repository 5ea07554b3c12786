//! Inner-loop kernels on slices: the dot product Σ_i a_i b_i summed with four independent
//! accumulators, so that the additions pipeline instead of waiting on one another (the
//! mixture's E-step and the Gaussians' Cholesky factors are made of these), and the sums
//! v += Σ_r α_r x_r of the joint Gaussian fit's eliminations, applied up to eight terms per
//! pass over v so that v is loaded and stored once per eight terms instead of once per term;
//! and the SIMD dispatch that these are compiled in.

use faer::traits::pulp::{Arch, Simd, WithSimd};

/// Runs `op` inside a SIMD dispatch of `arch`: compiled for the widest vector instructions
/// the CPU has, with `op` (an `#[inline(always)]` closure) inlined into the dispatched
/// function. `Arch::dispatch(closure)` itself calls a `Fn`/`FnMut` closure through its
/// `FnOnce::call_once` shim, which is not `#[inline(always)]`, and LLVM then compiles the
/// closure outside the dispatch, at the baseline SIMD level; here it is called through
/// `FnMut::call_mut`, the closure's own body.
#[inline(always)]
pub(crate) fn dispatch<R>(arch: Arch, op: impl FnMut() -> R) -> R {
    arch.dispatch(CallMut(op))
}

/// A closure as a [`WithSimd`] operation, called through `FnMut::call_mut`.
struct CallMut<F>(F);

impl<R, F: FnMut() -> R> WithSimd for CallMut<F> {
    type Output = R;

    #[inline(always)]
    fn with_simd<S: Simd>(mut self, _simd: S) -> R {
        (self.0)()
    }
}

/// Σ_i a_i b_i over the common length of `a` and `b`.
#[inline]
pub(crate) fn dot(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len().min(b.len());
    let (a, b) = (&a[..n], &b[..n]);
    let mut acc = [0.0f64; 4];
    let (a4, b4) = (a.chunks_exact(4), b.chunks_exact(4));
    let (ra, rb) = (a4.remainder(), b4.remainder());
    for (x, y) in a4.zip(b4) {
        acc[0] += x[0] * y[0];
        acc[1] += x[1] * y[1];
        acc[2] += x[2] * y[2];
        acc[3] += x[3] * y[3];
    }
    let mut s = (acc[0] + acc[2]) + (acc[1] + acc[3]);
    for (x, y) in ra.iter().zip(rb) {
        s += x * y;
    }
    s
}

/// v += α x over the common length.
#[inline(always)] // so that it is compiled for the caller's SIMD level
pub(crate) fn axpy(v: &mut [f64], alpha: f64, x: &[f64]) {
    for (v, &x) in v.iter_mut().zip(x) {
        *v += alpha * x;
    }
}

/// v_c = (((v_c + α_1 x_1,c) + α_2 x_2,c) + ...) + α_R x_R,c for every c < v.len(): the
/// terms in the order given, each rounded as by its own [`axpy`], in one pass over v. Every
/// x_r holds at least v.len() numbers.
#[inline(always)] // so that it is compiled for the caller's SIMD level
fn axpy_terms<const R: usize>(v: &mut [f64], alpha: [f64; R], x: [&[f64]; R]) {
    let n = v.len();
    for x in x {
        assert!(x.len() >= n, "axpy term shorter than its target");
    }
    for (c, v) in v.iter_mut().enumerate() {
        let mut acc = *v;
        for r in 0..R {
            acc += alpha[r] * x[r][c];
        }
        *v = acc;
    }
}

/// One [`axpy_terms`] pass over `$v` with the terms `$term($r + i)` for the listed offsets
/// i, gathered at constant indices so that they stay in registers (`std::array::from_fn`
/// would call its closure out of line, once per term).
macro_rules! axpy_pass {
    ($v:expr, $term:expr, $r:expr; $($i:literal)+) => {{
        let t = [$($term($r + $i)),+];
        axpy_terms($v, [$(t[$i].0),+], [$(t[$i].1),+]);
    }};
}

/// v += Σ_r α_r x_r over the terms (α_r, x_r) = `term(r)`, r < `count`, in their order,
/// rounded as the [`axpy`] of each term in turn, eight terms per pass over v (the last pass
/// takes the one to seven left). Every x_r holds at least v.len() numbers.
#[inline(always)] // so that it is compiled for the caller's SIMD level
pub(crate) fn axpy_sum<'a>(v: &mut [f64], count: usize, term: impl Fn(usize) -> (f64, &'a [f64])) {
    let mut r = 0;
    while r + 8 <= count {
        axpy_pass!(v, term, r; 0 1 2 3 4 5 6 7);
        r += 8;
    }
    match count - r {
        1 => axpy_pass!(v, term, r; 0),
        2 => axpy_pass!(v, term, r; 0 1),
        3 => axpy_pass!(v, term, r; 0 1 2),
        4 => axpy_pass!(v, term, r; 0 1 2 3),
        5 => axpy_pass!(v, term, r; 0 1 2 3 4),
        6 => axpy_pass!(v, term, r; 0 1 2 3 4 5),
        7 => axpy_pass!(v, term, r; 0 1 2 3 4 5 6),
        _ => {}
    }
}

#[cfg(test)]
mod tests {
    use super::{axpy, axpy_sum, dot};

    #[test]
    fn axpy_sum_equals_one_axpy_per_term_bit_for_bit() {
        let v0: Vec<f64> = (0..13).map(|i| (i as f64 * 0.37).sin()).collect();
        let xs: Vec<Vec<f64>> = (0..20)
            .map(|r| (0..15).map(|i| ((r * 15 + i) as f64 * 1.3).cos()).collect())
            .collect();
        let alphas: Vec<f64> = (0..20).map(|r| 0.1 + r as f64 / 3.0).collect();
        for terms in 0..=20 {
            let mut one_by_one = v0.clone();
            for r in 0..terms {
                axpy(&mut one_by_one, alphas[r], &xs[r]);
            }
            let mut summed = v0.clone();
            axpy_sum(&mut summed, terms, |r| (alphas[r], xs[r].as_slice()));
            assert_eq!(summed, one_by_one, "{terms} terms");
        }
    }

    #[test]
    fn dot_matches_the_plain_sum_for_every_remainder() {
        for n in 0..11 {
            let a: Vec<f64> = (0..n).map(|i| i as f64 + 0.5).collect();
            let b: Vec<f64> = (0..n).map(|i| 2.0 - i as f64).collect();
            let plain: f64 = a.iter().zip(&b).map(|(x, y)| x * y).sum();
            assert!((dot(&a, &b) - plain).abs() < 1e-12, "n = {n}");
        }
    }
}
