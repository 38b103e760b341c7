//! The finite-MDP estimator study: on [`random_layered_mdp`] every episode has the same length
//! and the exact gradient is known, so bias and variance are measured against the truth.

use std::path::{Path, PathBuf};

use nalgebra::DVector;

use super::{fitted_baseline, projection_figure, sample_estimates, stats_table, COMPARED};
use crate::env::tabular::Featurized;
use crate::env::TimeLimit;
use crate::error::Result;
use crate::experiments::common::{
    random_layered_mdp, random_tabular_policy, save_figure, save_text, summarize, EstimatorStats,
};
use crate::pg::exact_gradient::policy_gradient_exact;

/// The bias/variance measurement on a finite MDP, where the exact gradient is known.
pub struct FiniteMdpMeasurement {
    /// The exact `∇J(θ)`.
    pub exact_gradient: DVector<f64>,
    /// The exact `J(θ)`.
    pub exact_return: f64,
    /// One entry per estimator of [`COMPARED`].
    pub stats: Vec<EstimatorStats>,
}

/// Measures every estimator at a fixed random θ on [`random_layered_mdp`] (with rewards shifted
/// by `reward_shift`): `batches` batches of `episodes_per_batch` episodes each.
pub fn measure_finite_mdp(
    reward_shift: f64,
    batches: usize,
    episodes_per_batch: usize,
) -> Result<FiniteMdpMeasurement> {
    let env = Featurized::one_hot(random_layered_mdp(5, 3, 3, reward_shift, 7));
    let policy = random_tabular_policy(&env, 8)?;
    let (exact_return, exact_gradient) = policy_gradient_exact(&policy, &env)?;
    let gamma = env.mdp().gamma();
    let mut limited = TimeLimit::new(env, 400)?;
    // A linear value on one-hot features is a table: a large step converges fast.
    let value = fitted_baseline(&mut limited, &policy, &[], gamma, 1000, (0.5, 800), 9)?;
    let samples = sample_estimates(
        &mut limited,
        &policy,
        &value,
        gamma,
        batches,
        episodes_per_batch,
        10,
    )?;
    let stats = COMPARED
        .iter()
        .zip(&samples)
        .map(|(e, s)| summarize(*e, s, &exact_gradient))
        .collect();
    Ok(FiniteMdpMeasurement {
        exact_gradient,
        exact_return,
        stats,
    })
}

/// The book's `variance_finite_mdp` figure: the histogram of `ĝ · ∇J/‖∇J‖`
/// (`variance_finite_mdp.svg`) and the tables with rewards as drawn (`variance_finite_mdp.md`) and
/// shifted by 10 (`variance_finite_mdp_shifted.md`), 2000 batches of 10 episodes each.
pub fn make_variance_finite_mdp(out: &Path) -> Result<Vec<PathBuf>> {
    let plain = measure_finite_mdp(0.0, 2000, 10)?;
    let shifted = measure_finite_mdp(10.0, 2000, 10)?;
    let summary = format!(
        "Exact values at the fixed θ: J(θ) = {:.4}, ‖∇J(θ)‖ = {:.4} ({} parameters); 2000 batches of \
         10 episodes.\n",
        plain.exact_return,
        plain.exact_gradient.norm(),
        plain.exact_gradient.len()
    );
    Ok(vec![
        save_figure(
            out,
            "variance_finite_mdp.svg",
            &projection_figure(
                "Sampling distribution of ĝ along ∇J (finite MDP)",
                &plain.stats,
            )?,
        )?,
        save_text(
            out,
            "variance_finite_mdp.md",
            &format!(
                "{summary}\n{}",
                stats_table(&plain.stats, Some(&plain.exact_gradient))
            ),
        )?,
        save_text(
            out,
            "variance_finite_mdp_shifted.md",
            &stats_table(&shifted.stats, Some(&shifted.exact_gradient)),
        )?,
    ])
}
