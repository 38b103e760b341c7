//! The model class: one scaled rotation shared by every pair of coordinates, fitted by maximum
//! likelihood or by VAML.

use nalgebra::{DMatrix, DVector};

use super::{Rollouts, ACT_DIM, RELEVANT};
use crate::error::{Error, Result};

// ANCHOR: model_class
/// The model class: `x' ~ N(s x + w J x + B̂ a, diag(σ²))`, where `J` turns every pair of
/// coordinates `(x_{2p}, x_{2p+1})` by 90° (`(Jx)_{2p} = −x_{2p+1}`, `(Jx)_{2p+1} = x_{2p}`).
///
/// So every pair gets the same 2×2 block `[[s, −w], [w, s]]` — a scaled rotation — with a free
/// input matrix `B̂` (`D × m`) and free noise scales `σ` (`D`). The parameters are
/// `φ = (s, w, vec B̂, σ)`, `p = 2 + Dm + D`. It holds the true system only when `D = 2`: the
/// relevant pair rotates, the irrelevant pairs only decay, and one block cannot do both.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SharedRotationClass {
    /// `D` (even).
    pub dim: usize,
}
// ANCHOR_END: model_class

/// A model of [`SharedRotationClass`]: its parameters `φ`.
#[derive(Debug, Clone, PartialEq)]
pub struct RotationModel {
    /// The class.
    pub class: SharedRotationClass,
    /// `φ = (s, w, vec B̂, σ)`.
    pub phi: DVector<f64>,
}

impl SharedRotationClass {
    /// `p = 2 + D m + D`.
    pub fn n_params(&self) -> usize {
        2 + self.dim * ACT_DIM + self.dim
    }

    /// Where `B̂[i, j]` sits in `φ`.
    pub fn b_index(&self, i: usize, j: usize) -> usize {
        2 + j * self.dim + i
    }

    /// Where `σ_i` sits in `φ`.
    pub fn sigma_index(&self, i: usize) -> usize {
        2 + self.dim * ACT_DIM + i
    }

    /// `J x`.
    pub fn turn(x: &DVector<f64>) -> DVector<f64> {
        DVector::from_fn(
            x.len(),
            |i, _| if i % 2 == 0 { -x[i + 1] } else { x[i - 1] },
        )
    }

    /// `∂x'/∂φ` at fixed `(x, a, ε)` for `x' = s x + w J x + B̂ a + σ ⊙ ε`: the `D × p` matrix
    /// `[x, Jx, a₁ I, …, a_m I, diag(ε)]` (the mean's columns are `Ψ(x, a)`, the mean being
    /// linear in them).
    fn jacobian(&self, x: &DVector<f64>, a: &DVector<f64>, eps: &DVector<f64>) -> DMatrix<f64> {
        let d = self.dim;
        let mut psi = DMatrix::zeros(d, self.n_params());
        psi.set_column(0, x);
        psi.set_column(1, &Self::turn(x));
        for i in 0..d {
            for j in 0..ACT_DIM {
                psi[(i, self.b_index(i, j))] = a[j];
            }
            psi[(i, self.sigma_index(i))] = eps[i];
        }
        psi
    }

    // ANCHOR: fit_mle
    /// Maximum likelihood on every coordinate: `(s, w, B̂)` by least squares of `x'` on
    /// `Ψ(x, a) = [x, Jx, a₁I, …, a_mI]` over all transitions, then `σ_i²` = the mean squared
    /// residual of coordinate `i`. With the irrelevant pairs `D/2 − 1` times as many and far
    /// louder, `(s, w)` is pulled to their decay and no rotation.
    pub fn fit_mle(&self, data: &Rollouts) -> Result<RotationModel> {
        self.fit_least_squares(data, self.dim)
    }

    /// Least squares of the first `rows` coordinates of `x'` on their rows of `Ψ(x, a)`, then
    /// `σ_i²` = the mean squared residual of every coordinate `i`.
    fn fit_least_squares(&self, data: &Rollouts, rows: usize) -> Result<RotationModel> {
        let mean_params = 2 + self.dim * ACT_DIM;
        let mut gram = DMatrix::zeros(mean_params, mean_params);
        let mut rhs = DVector::zeros(mean_params);
        let mut n = 0usize;
        let zero = DVector::zeros(self.dim);
        for (x, a, next) in data.transitions() {
            if x.len() != self.dim {
                return Err(Error::invalid(
                    "data",
                    format!("{} dimensions", x.len()),
                    format!("must have the class's dimension {}", self.dim),
                ));
            }
            let psi = self
                .jacobian(x, a, &zero)
                .view((0, 0), (rows, mean_params))
                .into_owned();
            gram += psi.transpose() * &psi;
            rhs += psi.transpose() * next.rows(0, rows);
            n += 1;
        }
        if n == 0 {
            return Err(Error::invalid(
                "data",
                0,
                "must hold at least one transition",
            ));
        }
        let theta = gram
            .pseudo_inverse(1e-12)
            .map_err(|e| Error::invalid("normal equations", e, "must have a pseudo-inverse"))?
            * rhs;
        let mut phi = DVector::zeros(self.n_params());
        phi.rows_mut(0, mean_params).copy_from(&theta);
        let mut model = RotationModel { class: *self, phi };
        let mut sse = DVector::zeros(self.dim);
        for (x, a, next) in data.transitions() {
            sse += (next - model.mean(x, a)).map(|e| e * e);
        }
        for i in 0..self.dim {
            model.phi[self.sigma_index(i)] = (sse[i] / n as f64).sqrt();
        }
        Ok(model)
    }
    // ANCHOR_END: fit_mle

    // ANCHOR: fit_value_aware
    /// VAML with the value class spanned by the coordinates the reward reads,
    /// `F = {x ↦ vᵀ x_rel : ‖v‖ ≤ B}`: chapter 6's closed form makes the loss
    /// `Σ_i sup_{V ∈ F} |V(X'_i) − (P̂V)(X_i, A_i)|² = B² Σ_i ‖X'_{i,rel} − μ̂_rel(X_i, A_i)‖²`,
    /// least squares on the relevant pair alone. The irrelevant rows of `B̂` then have no data
    /// and stay 0; their `σ_i` are the residuals of the fitted block. With the value class
    /// `{vᵀx}` over *every* coordinate the same closed form gives back the MLE, so this fit is
    /// only as good as the planner's knowledge of which coordinates its values depend on.
    pub fn fit_value_aware(&self, data: &Rollouts) -> Result<RotationModel> {
        self.fit_least_squares(data, RELEVANT)
    }
    // ANCHOR_END: fit_value_aware
}

impl RotationModel {
    /// `s`, the shared block's scale `ρ̂ cos ω̂`.
    pub fn scale(&self) -> f64 {
        self.phi[0]
    }

    /// `w`, the shared block's rotation part `ρ̂ sin ω̂`.
    pub fn rotation(&self) -> f64 {
        self.phi[1]
    }

    /// `B̂`, `D × m`.
    pub fn input(&self) -> DMatrix<f64> {
        let c = self.class;
        DMatrix::from_fn(c.dim, ACT_DIM, |i, j| self.phi[c.b_index(i, j)])
    }

    /// The predicted mean `s x + w J x + B̂ a`.
    pub fn mean(&self, x: &DVector<f64>, a: &DVector<f64>) -> DVector<f64> {
        x * self.scale() + SharedRotationClass::turn(x) * self.rotation() + self.input() * a
    }

    /// The one-step mean squared error `(1/n|I|) Σ_t Σ_{i∈I} (x'_{t,i} − μ̂_i(x_t, a_t))²` of
    /// the mean over the coordinates `I` (all of them, or only the relevant pair) of `data`.
    pub fn one_step_mse(&self, data: &Rollouts, relevant_only: bool) -> f64 {
        let dims = if relevant_only {
            RELEVANT
        } else {
            self.class.dim
        };
        let (mut sse, mut n) = (0.0, 0usize);
        for (x, a, next) in data.transitions() {
            sse += (next - self.mean(x, a)).rows(0, dims).norm_squared();
            n += dims;
        }
        sse / n.max(1) as f64
    }
}
