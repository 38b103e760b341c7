//! The sampling study both estimator measurements share: a fixed baseline fitted on its own
//! batch, every estimator evaluated on the same batches, and the summary of each estimator's
//! sampling distribution (mean, standard errors, total variance) with its table and histogram.

use nalgebra::DVector;
use rand::SeedableRng;
use rand_xoshiro::Xoshiro256PlusPlus;

use super::COMPARED;
use crate::env::Env;
use crate::error::Result;
use crate::optim::OptimizerKind;
use crate::pg::estimators::{policy_gradient, reward_to_go, Estimator};
use crate::plot::{histograms, Figure};
use crate::policy::MlpPolicy;
use crate::rollout::{collect_episodes, EpisodeBatch};
use crate::stats::mean_se;
use crate::value::ValueFunction;

/// The sampling distribution of one estimator at a fixed θ.
#[derive(Debug, Clone, PartialEq)]
pub struct EstimatorStats {
    /// Which estimator.
    pub estimator: Estimator,
    /// The mean of ĝ over the batches.
    pub mean: DVector<f64>,
    /// The standard error of each coordinate of the mean.
    pub std_error: DVector<f64>,
    /// Total variance `E‖ĝ − E ĝ‖²` (trace of the covariance).
    pub total_variance: f64,
    /// The standard error of `total_variance` (from the spread of `‖ĝ − mean‖²`).
    pub total_variance_se: f64,
    /// `ĝ · u` for each batch, `u` the unit exact gradient (or the mean direction): a 1-D view of
    /// the sampling distribution.
    pub projections: Vec<f64>,
    /// `‖ĝ_b − mean‖²` for each batch `b` (what `total_variance` averages).
    pub squared_deviations: Vec<f64>,
}

impl EstimatorStats {
    /// `total_variance(self) − total_variance(other)` and its standard error, from the batchwise
    /// differences of squared deviations: the estimators were evaluated on the same batches, so
    /// the paired error is much smaller than the two errors combined.
    pub fn variance_gap(&self, other: &EstimatorStats) -> (f64, f64) {
        let d: Vec<f64> = self
            .squared_deviations
            .iter()
            .zip(&other.squared_deviations)
            .map(|(a, b)| a - b)
            .collect();
        let m = d.len() as f64;
        // Each total divides its sum of squared deviations by m − 1, so the gap of the totals is
        // the mean of the differences times m/(m − 1).
        let (gap, se) = mean_se(&d);
        (gap * m / (m - 1.0), se * m / (m - 1.0))
    }

    /// The largest `|mean_k − g_k| / se_k` over coordinates with a positive standard error.
    pub fn max_z(&self, exact: &DVector<f64>) -> f64 {
        (0..exact.len())
            .filter(|&k| self.std_error[k] > 0.0)
            .map(|k| ((self.mean[k] - exact[k]) / self.std_error[k]).abs())
            .fold(0.0, f64::max)
    }
}

/// Summarizes the sampled estimates `samples` (one per batch); `direction` is projected on.
pub fn summarize(
    estimator: Estimator,
    samples: &[DVector<f64>],
    direction: &DVector<f64>,
) -> EstimatorStats {
    let m = samples.len() as f64;
    let d = samples[0].len();
    let mean = samples.iter().fold(DVector::zeros(d), |acc, g| acc + g) / m;
    let var_k = samples.iter().fold(DVector::zeros(d), |acc, g| {
        let e = g - &mean;
        acc + e.component_mul(&e)
    }) / (m - 1.0);
    let std_error = var_k.map(|v| (v / m).sqrt());
    let sq: Vec<f64> = samples.iter().map(|g| (g - &mean).norm_squared()).collect();
    let total_variance = sq.iter().sum::<f64>() / (m - 1.0);
    let spread = sq.iter().map(|x| (x - total_variance).powi(2)).sum::<f64>() / (m - 1.0);
    let unit = direction.normalize();
    EstimatorStats {
        estimator,
        mean,
        std_error,
        total_variance,
        total_variance_se: (spread / m).sqrt(),
        projections: samples.iter().map(|g| g.dot(&unit)).collect(),
        squared_deviations: sq,
    }
}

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
