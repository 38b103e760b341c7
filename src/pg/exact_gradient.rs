//! The exact policy gradient of a network policy on a finite MDP: the policy gradient theorem's
//! `∂J/∂z` from exact dynamic programming ([`crate::exact::logit_gradient`]), chained through the
//! network by one backward pass. The ground truth that chapter 2 measures the sampled estimators
//! against.

use nalgebra::{DMatrix, DVector};

use crate::env::tabular::Featurized;
use crate::error::{Error, Result};
use crate::exact::{expected_return, logit_gradient};
use crate::policy::{ActionDist, MlpPolicy};

/// The policy table `π(a|s)` of a categorical policy on a featurized finite MDP: row `s` is
/// `π(·|φ(s))`.
pub fn policy_table(policy: &MlpPolicy, env: &Featurized) -> Result<DMatrix<f64>> {
    let phi = env.features().transpose();
    let dists = policy.dists(&phi);
    let n_actions = env.mdp().n_actions();
    let mut pi = DMatrix::zeros(env.mdp().n_states(), n_actions);
    for (s, d) in dists.iter().enumerate() {
        match d {
            ActionDist::Categorical(c) if c.n() == n_actions => {
                pi.row_mut(s).copy_from_slice(&c.probs);
            }
            _ => {
                return Err(Error::invalid(
                    "policy",
                    "not a categorical policy over the MDP's actions",
                    format!("must output {n_actions} logits"),
                ))
            }
        }
    }
    Ok(pi)
}

// ANCHOR: policy_gradient_exact
/// The exact objective and gradient of a categorical [`MlpPolicy`] on a featurized finite MDP:
/// `J(θ) = Σ_s ν(s) V_π(s)` and
///
/// ```text
/// ∇_θ J = Σ_s Σ_a (∂J/∂z_{s,a}) ∇_θ z_{s,a}(θ),   z_s = network(φ(s)),
/// ```
///
/// the chain rule through the network — one backward pass with the upstream gradient
/// [`logit_gradient`] (the same mechanism the sampled estimators use).
pub fn policy_gradient_exact(policy: &MlpPolicy, env: &Featurized) -> Result<(f64, DVector<f64>)> {
    let pi = policy_table(policy, env)?;
    let j = expected_return(env.mdp(), &pi)?;
    let dz = logit_gradient(env.mdp(), &pi)?;
    let phi = env.features().transpose();
    let grad = policy.backprop_dist_grads(&phi, |s, _| dz.row(s).iter().copied().collect());
    Ok((j, grad))
}
// ANCHOR_END: policy_gradient_exact
