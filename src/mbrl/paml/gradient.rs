//! The PAML loss's analytic gradient in the model's logits, through the evaluation's linear
//! system `M = I − γ P̂_π`: the adjoint terms, the per-block gradient and the softmax's chain
//! rule (the derivation is in the module doc of [`super`]).

use nalgebra::{DMatrix, DVector};

use super::{check_target, check_task, SoftmaxBlockModel};
use crate::env::tabular::FiniteMdp;
use crate::error::{Error, Result};
use crate::exact::{policy_evaluation, policy_matrix_and_reward, q_from_v};

// ANCHOR: paml_gradient
/// Everything the PAML gradient is made of, in the model: the evaluation `V`, the visitation `η`
/// and the loss, the coefficients `α, β, ρ` of `dη`, `dQ` and `dV` in `dL`, and the matrix
/// `M = I − γ P̂_π` of the evaluation.
pub(crate) struct PamlAdjoint {
    pub(crate) loss: f64,
    pub(crate) v: DVector<f64>,
    pub(crate) eta: DVector<f64>,
    pub(crate) alpha: DVector<f64>,
    pub(crate) beta: DMatrix<f64>,
    pub(crate) rho: DVector<f64>,
    pub(crate) m: DMatrix<f64>,
}

impl PamlAdjoint {
    /// The terms for `model` on `mdp`'s task, policy `pi` and target gradient `target` (both
    /// checked by the caller).
    pub(crate) fn new(
        model: &SoftmaxBlockModel,
        mdp: &FiniteMdp,
        pi: &DMatrix<f64>,
        target: &DMatrix<f64>,
    ) -> Result<Self> {
        let model_mdp = model.to_mdp(mdp)?;
        let (n, na, gamma) = (mdp.n_states(), mdp.n_actions(), mdp.gamma());
        // Everything the model's gradient g = η π (Q − V) is made of, in the model.
        let v = policy_evaluation(&model_mdp, pi)?;
        let q = q_from_v(&model_mdp, &v)?;
        let eta = crate::exact::state_visitation(&model_mdp, pi)?;
        let g = DMatrix::from_fn(n, na, |x, a| eta[x] * pi[(x, a)] * (q[(x, a)] - v[x]));
        let loss = (&g - target).norm_squared();
        let c = (&g - target) * 2.0;

        // The coefficients of dη, dQ and dV in dL.
        let alpha = DVector::from_fn(n, |x, _| {
            (0..na)
                .map(|a| c[(x, a)] * pi[(x, a)] * (q[(x, a)] - v[x]))
                .sum()
        });
        let beta = DMatrix::from_fn(n, na, |x, a| c[(x, a)] * pi[(x, a)] * eta[x]);
        let mut rho = DVector::from_fn(n, |y, _| -beta.row(y).sum());
        for x in 0..n {
            for a in 0..na {
                for y in 0..n {
                    rho[y] += gamma * beta[(x, a)] * model_mdp.p(x, a, y);
                }
            }
        }
        // The matrix M = I − γ P̂_π of the evaluation, for the solves u = M⁻¹ α and v = M⁻ᵀ ρ.
        let (p_pi, _) = policy_matrix_and_reward(&model_mdp, pi)?;
        let m = DMatrix::identity(n, n) - gamma * p_pi;
        Ok(Self {
            loss,
            v,
            eta,
            alpha,
            beta,
            rho,
            m,
        })
    }
    // ANCHOR_END: paml_gradient
    // ANCHOR: paml_gradient_adjoint

    /// `h = ∂L/∂q_{x,a}` for every pair `i = x · A + a` of `mdp`, given the solves `u = M⁻¹ α`
    /// and `w_adj = M⁻ᵀ ρ`: `h_k = Σ_{y ∈ k} ∂L/∂P̂(y|x,a) / |k|`.
    pub(crate) fn block_gradient(
        &self,
        model: &SoftmaxBlockModel,
        mdp: &FiniteMdp,
        pi: &DMatrix<f64>,
        u: &DVector<f64>,
        w_adj: &DVector<f64>,
    ) -> Vec<DVector<f64>> {
        let (n, na, gamma) = (mdp.n_states(), mdp.n_actions(), mdp.gamma());
        let (beta, v, eta) = (&self.beta, &self.v, &self.eta);
        (0..n * na)
            .map(|i| {
                let (x, a) = (i / na, i % na);
                let mut h = DVector::zeros(model.class.n_blocks());
                let mut size = vec![0.0; model.class.n_blocks()];
                for y in 0..n {
                    let d_p = gamma
                        * (beta[(x, a)] * v[y] + pi[(x, a)] * (eta[x] * u[y] + w_adj[x] * v[y]));
                    let k = model.class.block_of(y);
                    h[k] += d_p;
                    size[k] += 1.0;
                }
                for (hk, s) in h.iter_mut().zip(&size) {
                    *hk /= s;
                }
                h
            })
            .collect()
    }
}
// ANCHOR_END: paml_gradient_adjoint

// ANCHOR: paml_gradient_softmax
/// `∂L/∂w_{x,a,k} = q_k (h_k − qᵀh)` for every pair, from `h = ∂L/∂q` (the softmax's Jacobian).
pub(crate) fn through_softmax(
    model: &SoftmaxBlockModel,
    h: Vec<DVector<f64>>,
) -> Vec<DVector<f64>> {
    let na = model.n_actions();
    h.into_iter()
        .enumerate()
        .map(|(i, h)| {
            let qx = model.q(i / na, i % na);
            let mean = qx.dot(&h);
            qx.zip_map(&h, |qk, hk| qk * (hk - mean))
        })
        .collect()
}

/// The PAML loss and its analytic gradient with respect to the logits `w` (laid out like
/// [`SoftmaxBlockModel::logits`]), through `(I − γ P̂_π)⁻¹` as the module doc derives:
///
/// ```text
/// ∂L/∂P̂(y|x,a) = γ [ β(x,a) V(y) + π(a|x) ( η(x) u(y) + v(x) V(y) ) ],   u = M⁻¹α,  v = M⁻ᵀρ
/// ∂L/∂w_{x,a,k} = q_k (h_k − qᵀh),   h_k = Σ_{y ∈ k} ∂L/∂P̂(y|x,a) / |k|
/// ```
pub fn paml_loss_and_gradient(
    model: &SoftmaxBlockModel,
    mdp: &FiniteMdp,
    pi: &DMatrix<f64>,
    target: &DMatrix<f64>,
) -> Result<(f64, Vec<DVector<f64>>)> {
    check_target(target, mdp)?;
    check_task(mdp, model)?;
    let terms = PamlAdjoint::new(model, mdp, pi, target)?;
    // u = M⁻¹ α and v = M⁻ᵀ ρ, with the matrix M = I − γ P̂_π of the evaluation.
    let singular = || {
        Error::invalid(
            "model",
            "singular I − γ P̂_π",
            "must give an invertible evaluation system",
        )
    };
    let u = terms
        .m
        .clone()
        .lu()
        .solve(&terms.alpha)
        .ok_or_else(singular)?;
    let w_adj = terms
        .m
        .transpose()
        .lu()
        .solve(&terms.rho)
        .ok_or_else(singular)?;
    let h = terms.block_gradient(model, mdp, pi, &u, &w_adj);
    Ok((terms.loss, through_softmax(model, h)))
}
// ANCHOR_END: paml_gradient_softmax
