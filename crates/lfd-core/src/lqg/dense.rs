//! Row-major dense products for the LQG passes, on preallocated slices. The larger products
//! (dX x (dX+dU) and up) go through faer's single-threaded matmul; nothing here allocates.

use faer::linalg::matmul::matmul;
use faer::linalg::matmul::triangular::{self, BlockStructure};
use faer::{Accum, MatMut, MatRef, Par};

/// A row-major `rows x cols` view of `data`.
pub(crate) fn view(data: &[f64], rows: usize, cols: usize) -> MatRef<'_, f64> {
    MatRef::from_row_major_slice(&data[..rows * cols], rows, cols)
}

/// A mutable row-major `rows x cols` view of `data`.
pub(crate) fn view_mut(data: &mut [f64], rows: usize, cols: usize) -> MatMut<'_, f64> {
    MatMut::from_row_major_slice_mut(&mut data[..rows * cols], rows, cols)
}

/// dst = alpha · lhs · rhs (`accumulate` false) or dst += alpha · lhs · rhs (true).
pub(crate) fn gemm(
    dst: MatMut<'_, f64>,
    accumulate: bool,
    lhs: MatRef<'_, f64>,
    rhs: MatRef<'_, f64>,
    alpha: f64,
) {
    let beta = if accumulate {
        Accum::Add
    } else {
        Accum::Replace
    };
    matmul(dst, beta, lhs, rhs, alpha, Par::Seq);
}

/// y = alpha · A x (+ y when `accumulate`), A row-major `rows x cols`.
#[inline(always)] // compiled at the SIMD level of the dispatching caller
pub(crate) fn gemv(y: &mut [f64], accumulate: bool, a: &[f64], x: &[f64], alpha: f64) {
    let cols = x.len();
    for (i, yi) in y.iter_mut().enumerate() {
        let row = &a[i * cols..(i + 1) * cols];
        let s: f64 = row.iter().zip(x).map(|(p, q)| p * q).sum();
        *yi = if accumulate {
            *yi + alpha * s
        } else {
            alpha * s
        };
    }
}

/// y = alpha · Aᵀ x (+ y when `accumulate`), A row-major `x.len() x y.len()`.
#[inline(always)] // compiled at the SIMD level of the dispatching caller
pub(crate) fn gemv_t(y: &mut [f64], accumulate: bool, a: &[f64], x: &[f64], alpha: f64) {
    let cols = y.len();
    if !accumulate {
        y.fill(0.0);
    }
    for (i, xi) in x.iter().enumerate() {
        let row = &a[i * cols..(i + 1) * cols];
        let s = alpha * xi;
        for (yj, aij) in y.iter_mut().zip(row) {
            *yj += s * aij;
        }
    }
}

/// A ← (A + Aᵀ)/2 for a square row-major `n x n` matrix.
#[inline(always)] // compiled at the SIMD level of the dispatching caller
pub(crate) fn symmetrize(a: &mut [f64], n: usize) {
    for i in 0..n {
        for j in i + 1..n {
            let s = 0.5 * (a[i * n + j] + a[j * n + i]);
            a[i * n + j] = s;
            a[j * n + i] = s;
        }
    }
}

/// The upper triangle of (A + Aᵀ)/2 into the upper triangle of the square row-major `n x n`
/// A; the strict lower triangle is left as it is (for a matrix whose lower triangle is
/// mirrored from the upper one afterwards, so that [`symmetrize`]'s column-wise stores
/// would be overwritten anyway).
#[inline(always)] // compiled at the SIMD level of the dispatching caller
pub(crate) fn symmetrize_upper(a: &mut [f64], n: usize) {
    for i in 0..n {
        for j in i + 1..n {
            a[i * n + j] = 0.5 * (a[i * n + j] + a[j * n + i]);
        }
    }
}

/// The upper triangle (with the diagonal) of dst += alpha · lhs · rhs, for a product known
/// to be symmetric; the strict lower triangle of dst is left as it is.
pub(crate) fn gemm_upper(
    dst: MatMut<'_, f64>,
    lhs: MatRef<'_, f64>,
    rhs: MatRef<'_, f64>,
    alpha: f64,
) {
    triangular::matmul(
        dst,
        BlockStructure::TriangularUpper,
        Accum::Add,
        lhs,
        BlockStructure::Rectangular,
        rhs,
        BlockStructure::Rectangular,
        alpha,
        Par::Seq,
    );
}

/// Copies the strict upper triangle of the `n x n` row-major `a` into its lower triangle.
#[inline(always)] // compiled at the SIMD level of the dispatching caller
pub(crate) fn mirror_upper(a: &mut [f64], n: usize) {
    for i in 0..n {
        for j in i + 1..n {
            a[j * n + i] = a[i * n + j];
        }
    }
}
