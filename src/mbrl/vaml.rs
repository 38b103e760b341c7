//! Value-aware model learning (VAML; Farahmand, Barreto & Nikovski, AISTATS 2017) — the
//! lecture's "VAML" slide.
//!
//! A planner built on the Bellman operator `T*_P Q = r + γ P max_a' Q` only needs the model to
//! get `(P V)(x, a) = ∫ P(dx'|x,a) V(x')` right for the value functions `V` it will meet, not the
//! whole distribution. VAML asks for that, for every `V` in a class `F`, from samples:
//!
//! ```text
//! P̂_VAML = argmin_{P̂ ∈ M}  (1/n) Σ_i  sup_{V ∈ F} | V(X'_i) − ∫ P̂(dx'|X_i,A_i) V(x') |²
//! ```
//!
//! (the expectation `∫ P*(dx'|x,a) V(x')`, unknown, is replaced by the sample `V(X'_i)` — the
//! lecture's pointwise-to-expectation step). For the linear class `F = {wᵀφ : ‖w‖₂ ≤ B}` the
//! inner supremum has a closed form: with `φ̂_i = E_{P̂}[φ(X') | X_i, A_i]`,
//!
//! ```text
//! sup_{‖w‖ ≤ B} | wᵀ(φ(X'_i) − φ̂_i) |²  =  B² ‖φ(X'_i) − φ̂_i‖²        (Cauchy–Schwarz,
//!                                                                  w* = B (φ(X'_i) − φ̂_i)/‖·‖)
//! ```
//!
//! so the loss depends on `P̂` only through its predicted feature mean `φ̂`, and `B` only scales
//! it. Minimizing it over a model class is then least squares on the features: over the finite
//! [`BlockClass`] a least-squares problem on the simplex per pair
//! ([`BlockClass::fit_feature_mean`]), over the Gaussian [`LinearGaussianClass`] with
//! `φ(x') = C x'` ordinary least squares on `C x'` ([`LinearGaussianClass::fit_projected`]).

use nalgebra::{DMatrix, DVector};

use crate::error::Result;
use crate::mbrl::model_class::{
    BlockClass, BlockModel, ContinuousData, LinearGaussianClass, LinearGaussianModel,
    TransitionCounts,
};

// ANCHOR: closed_form
/// The inner supremum of one sample in closed form:
/// `sup_{‖w‖₂ ≤ B} |wᵀ(φ(x') − φ̂)|² = B² ‖φ(x') − φ̂‖²`, `phi_next = φ(x')`, `phi_pred = φ̂`.
pub fn sup_closed_form(phi_next: &DVector<f64>, phi_pred: &DVector<f64>, b: f64) -> f64 {
    b * b * (phi_next - phi_pred).norm_squared()
}

/// The `w` that attains [`sup_closed_form`]: `B (φ(x') − φ̂) / ‖φ(x') − φ̂‖` (any `w` of norm `B`
/// when the two are equal).
pub fn worst_case_w(phi_next: &DVector<f64>, phi_pred: &DVector<f64>, b: f64) -> DVector<f64> {
    let diff = phi_next - phi_pred;
    let norm = diff.norm();
    if norm > 0.0 {
        diff * (b / norm)
    } else {
        let mut w = DVector::zeros(diff.len());
        if !w.is_empty() {
            w[0] = b;
        }
        w
    }
}
// ANCHOR_END: closed_form

// ANCHOR: vaml_loss
/// The VAML loss of a finite model on the data, with `F = {wᵀφ : ‖w‖ ≤ B}` and `phi` the
/// `N × d` feature table:
///
/// ```text
/// L(P̂) = (1/n) Σ_{x,a,x'} n(x, a, x') B² ‖φ(x') − E_{P̂}[φ(X')|x,a]‖²
/// ```
pub fn vaml_loss(
    model: &BlockModel,
    data: &TransitionCounts,
    phi: &DMatrix<f64>,
    b: f64,
) -> Result<f64> {
    check_bound(b)?;
    let n = data.checked_total()?;
    let mut loss = 0.0;
    for x in 0..data.n_states() {
        for a in 0..data.n_actions() {
            let pred = model.feature_mean(x, a, phi);
            for (next, &c) in data.row(x, a).iter().enumerate() {
                if c > 0.0 {
                    loss += c * sup_closed_form(&phi.row(next).transpose(), &pred, b);
                }
            }
        }
    }
    Ok(loss / n)
}
// ANCHOR_END: vaml_loss

/// The VAML model in a finite class: the minimizer of [`vaml_loss`] over `class` (the bound `B`
/// scales the loss and does not move its minimizer, so it is not an argument). See
/// [`BlockClass::fit_feature_mean`] for which minimizer when there are several.
pub fn fit_vaml(
    class: &BlockClass,
    data: &TransitionCounts,
    phi: &DMatrix<f64>,
) -> Result<BlockModel> {
    class.fit_feature_mean(data, phi)
}

/// The VAML loss of a Gaussian model with the linear value class `F = {wᵀ C x' : ‖w‖ ≤ B}`
/// (`C` is `m × D`): `(1/n) Σ_i B² ‖C (X'_i − μ_θ(X_i))‖²`, since `E_{P̂}[C X'] = C μ_θ(X)`.
pub fn vaml_loss_gaussian(
    model: &LinearGaussianModel,
    data: &ContinuousData,
    c: &DMatrix<f64>,
    b: f64,
) -> Result<f64> {
    check_bound(b)?;
    let n = data.x.nrows();
    let mut loss = 0.0;
    for i in 0..n {
        let x: Vec<f64> = data.x.row(i).iter().copied().collect();
        let phi_next = c * data.next.row(i).transpose();
        loss += sup_closed_form(&phi_next, &(c * model.mean(&x)), b);
    }
    Ok(loss / n as f64)
}

/// The VAML model in a Gaussian class with `F = {wᵀ C x'}`: least squares on `C x'`
/// ([`LinearGaussianClass::fit_projected`] with `L = C`).
pub fn fit_vaml_gaussian(
    class: &LinearGaussianClass,
    data: &ContinuousData,
    c: &DMatrix<f64>,
) -> Result<LinearGaussianModel> {
    class.fit_projected(data, c)
}

fn check_bound(b: f64) -> Result<()> {
    crate::error::check_positive("B", b)
}
