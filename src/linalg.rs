//! Linear algebra the algorithms share: the matrix-free conjugate-gradient solver.

use nalgebra::DVector;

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
