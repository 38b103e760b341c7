//! The CartPole estimator studies: the sampling distribution of every estimator at a fixed,
//! partly trained policy, and learning curves of the estimators at an equal step budget.

use std::path::{Path, PathBuf};

use nalgebra::DVector;
use rayon::prelude::*;

use super::{fitted_baseline, projection_figure, sample_estimates, stats_table, summarize};
use super::{EstimatorStats, COMPARED};
use crate::env::{make, Env, RewardShift};
use crate::error::Result;
use crate::experiments::common::{reinforce_curve, save_figure, save_text};
use crate::pg::estimators::Estimator;
use crate::pg::reinforce::{Reinforce, ReinforceConfig};
use crate::plot::{learning_curves, Curve, Figure};

/// The CartPole variance measurement at a fixed θ: the policy after `warmup` REINFORCE updates
/// (so that episodes are long enough for the estimators to differ), one entry per estimator.
pub fn measure_cartpole(
    reward_shift: f64,
    warmup: usize,
    batches: usize,
    episodes_per_batch: usize,
) -> Result<Vec<EstimatorStats>> {
    let config = ReinforceConfig {
        iterations: warmup.max(1),
        ..ReinforceConfig::default()
    };
    let mut agent = Reinforce::new(&config)?;
    for _ in 0..warmup {
        agent.update()?;
    }
    let policy = agent.state.policy.clone();
    let mut env: Box<dyn Env> = Box::new(RewardShift::new(make("cartpole")?, reward_shift)?);
    let value = fitted_baseline(env.as_mut(), &policy, &[32], 1.0, 100, (0.02, 400), 11)?;
    let samples = sample_estimates(
        env.as_mut(),
        &policy,
        &value,
        1.0,
        batches,
        episodes_per_batch,
        12,
    )?;
    let m = samples[0].len() as f64;
    let direction = samples[0]
        .iter()
        .fold(DVector::zeros(policy.n_params()), |a, g| a + g)
        / m;
    Ok(COMPARED
        .iter()
        .zip(&samples)
        .map(|(e, s)| summarize(*e, s, &direction))
        .collect())
}

/// CartPole learning curves of several estimators at the same budget of environment steps,
/// resampled onto shared step counts, mean ± standard error over `seeds`.
pub fn cartpole_estimators(
    estimators: &[Estimator],
    seeds: &[u64],
    env_steps: usize,
) -> Result<Figure> {
    let curves = estimators
        .iter()
        .map(|&estimator| {
            let runs = seeds
                .par_iter()
                .map(|&seed| {
                    reinforce_curve(&ReinforceConfig {
                        seed,
                        estimator,
                        iterations: usize::MAX,
                        max_env_steps: Some(env_steps),
                        ..ReinforceConfig::default()
                    })
                })
                .collect::<Result<Vec<(Vec<f64>, Vec<f64>)>>>()?;
            Curve::resampled(estimator.name(), &runs, 100)
        })
        .collect::<Result<Vec<_>>>()?;
    learning_curves(
        "REINFORCE estimators on CartPole-v1 (equal step budget)",
        "environment steps",
        "mean episode return",
        &curves,
    )
}

/// The book's `variance_cartpole` figure: the histogram of `ĝ · u` along the mean direction
/// (`variance_cartpole.svg`) and its table (`variance_cartpole.md`), after 10 warm-up updates,
/// 500 batches of 10 episodes.
pub fn make_variance_cartpole(out: &Path) -> Result<Vec<PathBuf>> {
    let stats = measure_cartpole(0.0, 10, 500, 10)?;
    Ok(vec![
        save_figure(
            out,
            "variance_cartpole.svg",
            &projection_figure(
                "Sampling distribution of ĝ along E[ĝ] (CartPole-v1)",
                &stats,
            )?,
        )?,
        save_text(out, "variance_cartpole.md", &stats_table(&stats, None))?,
    ])
}

/// The book's `cartpole_estimators` figure: total return vs reward-to-go vs learned baseline,
/// seeds 1–5, 300k environment steps each (`cartpole_estimators.svg`).
pub fn make_cartpole_estimators(out: &Path) -> Result<Vec<PathBuf>> {
    let figure = cartpole_estimators(
        &[
            Estimator::TotalReturn,
            Estimator::RewardToGo,
            Estimator::ValueBaseline,
        ],
        &[1, 2, 3, 4, 5],
        300_000,
    )?;
    Ok(vec![save_figure(out, "cartpole_estimators.svg", &figure)?])
}
