//! The finite-MDP estimator study: a random layered MDP where every episode has the same length
//! and the exact gradient is known, so bias and variance are measured against the truth.

use std::path::{Path, PathBuf};

use nalgebra::DVector;
use rand::{RngExt, SeedableRng};
use rand_distr::{Distribution, StandardNormal};
use rand_xoshiro::Xoshiro256PlusPlus;

use super::{fitted_baseline, projection_figure, sample_estimates, stats_table, summarize};
use super::{EstimatorStats, COMPARED};
use crate::env::tabular::{Featurized, FiniteMdp, FiniteMdpSpec};
use crate::env::TimeLimit;
use crate::error::Result;
use crate::experiments::common::{save_figure, save_text};
use crate::pg::exact_gradient::policy_gradient_exact;
use crate::policy::MlpPolicy;

/// A random finite-horizon MDP for measuring estimators: `layers` layers of `width` states,
/// every episode starting in state 0 of layer 0 and moving one layer per step (random transitions
/// within the next layer) until it leaves the last layer for the terminal state — so every episode
/// has exactly `layers` steps. Rewards are uniform in `[0, 2]` plus `reward_shift`; `γ = 0.9`.
///
/// The fixed length makes the lecture's "scale" sentence exact: shifting every reward by `c`
/// adds the same `c Σ_{t' ≥ t} γ^{t'}` to every trajectory's reward-to-go at `t`, which a
/// baseline removes and the vanilla estimator cannot.
pub fn random_layered_mdp(
    layers: usize,
    width: usize,
    n_actions: usize,
    reward_shift: f64,
    seed: u64,
) -> FiniteMdp {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
    let total = layers * width + 1;
    let terminal = total - 1;
    let transitions = (0..total)
        .map(|s| {
            (0..n_actions)
                .map(|_| {
                    let mut row = vec![0.0; total];
                    let layer = s / width;
                    if s == terminal || layer + 1 == layers {
                        row[terminal] = 1.0;
                    } else {
                        let w: Vec<f64> = (0..width)
                            .map(|_| rng.random::<f64>().powi(2) + 0.02)
                            .collect();
                        let sum: f64 = w.iter().sum();
                        for (k, x) in w.iter().enumerate() {
                            row[(layer + 1) * width + k] = x / sum;
                        }
                    }
                    row
                })
                .collect()
        })
        .collect();
    let rewards = (0..total)
        .map(|s| {
            (0..n_actions)
                .map(|_| {
                    if s == terminal {
                        0.0
                    } else {
                        rng.random_range(0.0..2.0) + reward_shift
                    }
                })
                .collect()
        })
        .collect();
    let mut initial = vec![0.0; total];
    initial[0] = 1.0;
    FiniteMdp::new(FiniteMdpSpec {
        name: format!("RandomLayered{layers}x{width}"),
        description: Some(
            "rlbook's own random finite-horizon MDP for estimator measurements".into(),
        ),
        n_states: total,
        n_actions,
        gamma: 0.9,
        initial,
        transitions,
        rewards,
        terminal: vec![terminal],
    })
    .expect("the random layered MDP is valid by construction")
}

/// The bias/variance measurement on a finite MDP, where the exact gradient is known.
pub struct FiniteMdpMeasurement {
    /// The exact `∇J(θ)`.
    pub exact_gradient: DVector<f64>,
    /// The exact `J(θ)`.
    pub exact_return: f64,
    /// One entry per estimator of [`COMPARED`].
    pub stats: Vec<EstimatorStats>,
}

/// The fixed policy of the finite-MDP measurement: a tabular softmax policy with `θ ~ N(0, 1)`.
pub fn random_tabular_policy(env: &Featurized, seed: u64) -> Result<MlpPolicy> {
    let mut policy = MlpPolicy::linear_softmax(env.features().ncols(), env.mdp().n_actions())?;
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
    let theta = DVector::from_fn(policy.n_params(), |_, _| StandardNormal.sample(&mut rng));
    policy.set_params(&theta)?;
    Ok(policy)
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
