//! The sampling study both estimator measurements share: a fixed baseline fitted on its own
//! batch, every estimator evaluated on the same batches, and the table and histogram of each
//! estimator's sampling distribution ([`EstimatorStats`]).

use nalgebra::DVector;
use rand::SeedableRng;
use rand_xoshiro::Xoshiro256PlusPlus;

use super::COMPARED;
use crate::env::Env;
use crate::error::Result;
use crate::experiments::common::EstimatorStats;
use crate::optim::OptimizerKind;
use crate::pg::estimators::{policy_gradient, reward_to_go, Estimator};
use crate::plot::{histograms, Figure};
use crate::policy::MlpPolicy;
use crate::rollout::{collect_episodes, EpisodeBatch};
use crate::value::ValueFunction;

/// A value baseline fitted (on an independent batch) to the reward-to-go of `policy`, then held
/// fixed: a learned baseline that does not depend on the batches it is used on.
pub fn fitted_baseline(
    env: &mut dyn Env,
    policy: &MlpPolicy,
    hidden: &[usize],
    gamma: f64,
    episodes: usize,
    (lr, iterations): (f64, usize),
    seed: u64,
) -> Result<ValueFunction> {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
    let mut seeds = Xoshiro256PlusPlus::seed_from_u64(seed ^ 0x5eed);
    let batch = collect_episodes(env, policy, episodes, &mut seeds, &mut rng)?;
    let targets: Vec<f64> = batch
        .trajectories
        .iter()
        .flat_map(|t| reward_to_go(&t.rewards, gamma))
        .collect();
    let mut v = ValueFunction::new(
        env.observation_space().dim(),
        hidden,
        OptimizerKind::Adam,
        lr,
        &mut rng,
    )?;
    v.fit(&batch.obs_matrix(), &targets, iterations)?;
    Ok(v)
}

/// Draws `batches` independent batches of `episodes_per_batch` episodes at the fixed policy and
/// returns the estimates of every estimator **on the same batches** (common random numbers, so
/// differences between estimators are not sampling luck).
pub fn sample_estimates(
    env: &mut dyn Env,
    policy: &MlpPolicy,
    value: &ValueFunction,
    gamma: f64,
    batches: usize,
    episodes_per_batch: usize,
    seed: u64,
) -> Result<Vec<Vec<DVector<f64>>>> {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
    let mut seeds = Xoshiro256PlusPlus::seed_from_u64(seed.wrapping_add(1));
    let mut per_estimator = vec![Vec::with_capacity(batches); COMPARED.len()];
    for _ in 0..batches {
        let batch: EpisodeBatch =
            collect_episodes(env, policy, episodes_per_batch, &mut seeds, &mut rng)?;
        for (k, est) in COMPARED.iter().enumerate() {
            per_estimator[k].push(policy_gradient(*est, policy, &batch, gamma, Some(value))?);
        }
    }
    Ok(per_estimator)
}

/// The markdown table of a measurement: bias (largest z-score against the exact gradient, when
/// known) and total variance ± its standard error, per estimator.
pub fn stats_table(stats: &[EstimatorStats], exact: Option<&DVector<f64>>) -> String {
    let mut t = String::from("| estimator | ‖E ĝ − ∇J‖ | max \\|z\\| | total variance E‖ĝ − E ĝ‖² |\n|---|---:|---:|---:|\n");
    for s in stats {
        let (bias, z) = match exact {
            Some(g) => (
                format!("{:.4}", (&s.mean - g).norm()),
                format!("{:.2}", s.max_z(g)),
            ),
            None => ("—".into(), "—".into()),
        };
        t.push_str(&format!(
            "| `{}` | {bias} | {z} | {:.4} ± {:.4} |\n",
            s.estimator.name(),
            s.total_variance,
            s.total_variance_se
        ));
    }
    t
}

/// Histograms of `ĝ · u` per estimator (`u` the unit exact gradient): all centred on `‖∇J‖`,
/// narrower with each variance-reduction step.
pub fn projection_figure(title: &str, stats: &[EstimatorStats]) -> Result<Figure> {
    let samples: Vec<(String, Vec<f64>)> = stats
        .iter()
        .filter(|s| {
            matches!(
                s.estimator,
                Estimator::TotalReturn | Estimator::RewardToGo | Estimator::ValueBaseline
            )
        })
        .map(|s| (s.estimator.name().to_string(), s.projections.clone()))
        .collect();
    histograms(title, "ĝ · ∇J/‖∇J‖", &samples, 60)
}
