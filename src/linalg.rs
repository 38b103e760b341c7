//! Linear algebra the algorithms share: the matrix-free conjugate-gradient solver, the one
//! matrix-product routine the networks use, and a vectorized finiteness test.

use nalgebra::{DMatrix, DVector};

use crate::nn::Real;

/// What [`conjugate_gradient`] returns.
#[derive(Debug, Clone, PartialEq)]
pub struct CgResult {
    /// The approximate solution `x ≈ A⁻¹ b`.
    pub x: DVector<f64>,
    /// Iterations (matrix-vector products) used.
    pub iterations: usize,
    /// Final residual norm `‖b − A x‖₂` (as tracked by the recurrence).
    pub residual_norm: f64,
}

/// Solves `A x = b` for a symmetric positive-definite `A` given only `v ↦ A v`.
///
/// CG minimizes `½ xᵀAx − bᵀx` along directions that are A-orthogonal (`d_iᵀ A d_j = 0`), so in
/// exact arithmetic it finishes in at most `d = dim(b)` steps:
///
/// ```text
/// x₀ = 0, r₀ = b, d₀ = r₀
/// αₖ = rₖᵀrₖ / dₖᵀAdₖ,  xₖ₊₁ = xₖ + αₖdₖ,  rₖ₊₁ = rₖ − αₖAdₖ
/// βₖ = rₖ₊₁ᵀrₖ₊₁ / rₖᵀrₖ,  dₖ₊₁ = rₖ₊₁ + βₖdₖ
/// ```
///
/// Stops when `‖r‖ ≤ tol`, after `max_iters` products, or if a direction has non-positive
/// curvature (then `A` is not positive definite along it and the current `x` is returned).
pub fn conjugate_gradient<F>(mut apply: F, b: &DVector<f64>, tol: f64, max_iters: usize) -> CgResult
where
    F: FnMut(&DVector<f64>) -> DVector<f64>,
{
    let mut x = DVector::zeros(b.len());
    let mut r = b.clone();
    let mut d = r.clone();
    let mut rr = r.dot(&r);
    let mut iterations = 0;
    while iterations < max_iters && rr.sqrt() > tol {
        let ad = apply(&d);
        let curvature = d.dot(&ad);
        if curvature <= 0.0 {
            break;
        }
        let alpha = rr / curvature;
        x.axpy(alpha, &d, 1.0);
        r.axpy(-alpha, &ad, 1.0);
        let rr_next = r.dot(&r);
        d = &r + &d * (rr_next / rr);
        rr = rr_next;
        iterations += 1;
    }
    CgResult {
        x,
        iterations,
        residual_norm: rr.sqrt(),
    }
}

/// `C ← α op(A) op(B) + β C` for column-major matrices, where `op(M)` is `M` or `Mᵀ`
/// (`transpose_a`, `transpose_b`): every product of the networks goes through here, in `f64` or
/// `f32` ([`Real`]).
///
/// It hands the strided operands to the type's kernel ([`Real::gemm_raw`]: `matrixmultiply`'s
/// `dgemm`, or for `f32` a kernel without packing for small products), so small products (the
/// 4-column acting batches of a rollout) skip nalgebra's generic loop. The kernels are
/// single-threaded and each output column depends on its own input column alone, so the result
/// is the same bits on every run and however a batch is split.
pub fn gemm<T: Real>(
    alpha: T,
    a: &DMatrix<T>,
    transpose_a: bool,
    b: &DMatrix<T>,
    transpose_b: bool,
    beta: T,
    c: &mut DMatrix<T>,
) {
    // A column-major r × c matrix has row stride 1 and column stride r; its transpose swaps them.
    let strides = |m: &DMatrix<T>, t: bool| {
        let (rs, cs) = (1isize, m.nrows() as isize);
        if t {
            (m.ncols(), m.nrows(), cs, rs)
        } else {
            (m.nrows(), m.ncols(), rs, cs)
        }
    };
    let (m, k, rsa, csa) = strides(a, transpose_a);
    let (kb, n, rsb, csb) = strides(b, transpose_b);
    assert_eq!(k, kb, "gemm: inner dimensions {k} and {kb} differ");
    assert_eq!(c.shape(), (m, n), "gemm: output shape");
    if m == 0 || n == 0 {
        return;
    }
    let (rsc, csc) = (1isize, m as isize);
    // SAFETY: the pointers and strides describe exactly the three matrices' column-major
    // storage (checked shapes above), and `c` does not alias `a` or `b` (it is `&mut`).
    unsafe {
        T::gemm_raw(
            m,
            k,
            n,
            alpha,
            (a.as_ptr(), rsa, csa),
            (b.as_ptr(), rsb, csb),
            beta,
            (c.as_mut_ptr(), rsc, csc),
        );
    }
}

/// `op(A) op(B)` as a new matrix (see [`gemm`]).
pub fn matmul<T: Real>(
    a: &DMatrix<T>,
    transpose_a: bool,
    b: &DMatrix<T>,
    transpose_b: bool,
) -> DMatrix<T> {
    let m = if transpose_a { a.ncols() } else { a.nrows() };
    let n = if transpose_b { b.nrows() } else { b.ncols() };
    let mut c = DMatrix::zeros(m, n);
    gemm(T::one(), a, transpose_a, b, transpose_b, T::zero(), &mut c);
    c
}

/// Whether every entry of `xs` is finite. `x · 0` is `±0` for a finite `x` and NaN for an
/// infinite or NaN one, so eight running sums of `x · 0` stay zero exactly when every entry is
/// finite: a loop with no early exit, which vectorizes, where `iter().all(is_finite)` tests one
/// entry at a time (a tenth of a PPO minibatch step on its 9000 parameters).
pub fn all_finite(xs: &[f64]) -> bool {
    let (chunks, rest) = xs.as_chunks::<8>();
    let mut lanes = [0.0f64; 8];
    for chunk in chunks {
        for (lane, x) in lanes.iter_mut().zip(chunk) {
            *lane += x * 0.0;
        }
    }
    lanes.iter().all(|l| *l == 0.0) && rest.iter().all(|x| x.is_finite())
}
