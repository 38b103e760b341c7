//! What the chapters' experiments share: the seed of a run and runs in parallel over those seeds,
//! a REINFORCE-family learning curve, writing a figure's files, the finite-MDP test bed of the
//! gradient-estimator studies of chapters 2 and 4 (a random layered MDP, a random tabular policy,
//! the summary of an estimator's sampling distribution), and the value-based model learners of
//! chapters 6 and 7 on the chain ([`crate::env::tabular::chain`]) with its two model classes.

use std::path::{Path, PathBuf};

use nalgebra::{DMatrix, DVector};
use rand::{RngExt, SeedableRng};
use rand_distr::{Distribution, StandardNormal};
use rand_xoshiro::Xoshiro256PlusPlus;
use rayon::prelude::*;

use crate::env::tabular::{Featurized, FiniteMdp, FiniteMdpSpec, CHAIN_BLOCKS, CHAIN_STATES};
use crate::error::Result;
use crate::exact::{q_from_v, value_iteration};
use crate::io::write_atomic;
use crate::mbrl::itervaml::{greedy_value, itervaml, CHAIN_ITERATIONS};
use crate::mbrl::model_class::{BlockClass, BlockModel, TransitionCounts};
use crate::mbrl::vaml::fit_vaml;
use crate::pg::estimators::Estimator;
use crate::pg::reinforce::{Reinforce, ReinforceConfig};
use crate::plot::Figure;
use crate::policy::MlpPolicy;
use crate::stats::mean_se;

/// The seed of run `r` of an experiment seeded with `seed`: `seed · 1000003 + r` (wrapping), so
/// runs of different experiments seeded alike share their streams (common random numbers).
pub fn run_seed(seed: u64, r: usize) -> u64 {
    seed.wrapping_mul(1_000_003).wrapping_add(r as u64)
}

/// `run(run_seed(seed, r))` for every run `r` in `0..runs`, in parallel: each run owns its seed,
/// so the results, in run order, do not depend on the thread count.
pub fn seeded_runs<T: Send>(
    runs: usize,
    seed: u64,
    run: impl Fn(u64) -> Result<T> + Sync + Send,
) -> Result<Vec<T>> {
    (0..runs)
        .into_par_iter()
        .map(|r| run(run_seed(seed, r)))
        .collect()
}

/// Trains a REINFORCE-family agent (REINFORCE, NPG or TRPO, as `config` says) to the end of its
/// budget and returns its learning curve: environment steps and mean episode return per update.
pub fn reinforce_curve(config: &ReinforceConfig) -> Result<(Vec<f64>, Vec<f64>)> {
    let mut agent = Reinforce::new(config)?;
    while !agent.is_done() {
        agent.update()?;
    }
    let logs = &agent.state.logs;
    Ok((
        logs.iter().map(|l| l.env_steps as f64).collect(),
        logs.iter().map(|l| l.mean_return).collect(),
    ))
}

/// Writes `text` to `out_dir/file` atomically and returns the path.
pub(crate) fn save_text(out_dir: &Path, file: &str, text: &str) -> Result<PathBuf> {
    let path = out_dir.join(file);
    write_atomic(&path, text.as_bytes())?;
    Ok(path)
}

/// Writes `figure` to `out_dir/file` and returns the path.
pub(crate) fn save_figure(out_dir: &Path, file: &str, figure: &Figure) -> Result<PathBuf> {
    let path = out_dir.join(file);
    figure.save(&path)?;
    Ok(path)
}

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

/// The fixed policy of the finite-MDP measurement: a tabular softmax policy with `θ ~ N(0, 1)`.
pub fn random_tabular_policy(env: &Featurized, seed: u64) -> Result<MlpPolicy> {
    let mut policy = MlpPolicy::linear_softmax(env.features().ncols(), env.mdp().n_actions())?;
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
    let theta = DVector::from_fn(policy.n_params(), |_, _| StandardNormal.sample(&mut rng));
    policy.set_params(&theta)?;
    Ok(policy)
}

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

/// How a model is learned.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Method {
    /// Maximum likelihood.
    Mle,
    /// VAML with a linear value class.
    Vaml,
    /// Iterative VAML.
    IterVaml,
}

impl Method {
    /// All three, in the chapter's order.
    pub const ALL: [Method; 3] = [Method::Mle, Method::Vaml, Method::IterVaml];

    /// The method's name in figures and tables.
    pub fn label(self) -> &'static str {
        match self {
            Method::Mle => "MLE",
            Method::Vaml => "VAML",
            Method::IterVaml => "IterVAML",
        }
    }
}

/// The chain's model classes: `("tabular", matched)` and `("aggregated", mismatched)`, the
/// latter [`CHAIN_BLOCKS`] contiguous blocks.
pub fn chain_classes() -> Vec<(&'static str, BlockClass)> {
    vec![
        ("tabular", BlockClass::tabular(CHAIN_STATES)),
        (
            "aggregated",
            BlockClass::contiguous(CHAIN_STATES, CHAIN_BLOCKS).expect("5 blocks fit 20 states"),
        ),
    ]
}

// ANCHOR: learned_values
/// The value `V̂` and action values `Q̂` a method computes from `data`: value iteration in the
/// fitted model (to `10⁻¹⁰`) for MLE and VAML (value class spanned by `features`),
/// [`CHAIN_ITERATIONS`] steps of IterVAML.
pub fn learned_values(
    mdp: &FiniteMdp,
    class: &BlockClass,
    method: Method,
    data: &TransitionCounts,
    features: &DMatrix<f64>,
) -> Result<(DVector<f64>, DMatrix<f64>)> {
    let plan = |model: BlockModel| -> Result<(DVector<f64>, DMatrix<f64>)> {
        let model_mdp = model.to_mdp(mdp)?;
        let (v, _) = value_iteration(&model_mdp, 1e-10, 100_000)?;
        let q = q_from_v(&model_mdp, &v)?;
        Ok((v, q))
    };
    match method {
        Method::Mle => plan(class.fit_mle(data)?),
        Method::Vaml => plan(fit_vaml(class, data, features)?),
        Method::IterVaml => {
            let steps = itervaml(mdp, class, data, CHAIN_ITERATIONS)?;
            let q = steps.last().expect("at least one iteration").q.clone();
            Ok((greedy_value(&q), q))
        }
    }
}
// ANCHOR_END: learned_values
