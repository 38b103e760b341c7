//! Chapter 2 experiments: how reward-to-go and baselines change the variance of the policy
//! gradient estimate, measured against the exact gradient; Sutton & Barto's short corridor; and
//! learning curves on CartPole.

use nalgebra::DVector;
use rand::{RngExt, SeedableRng};
use rand_distr::{Distribution, StandardNormal};
use rand_xoshiro::Xoshiro256PlusPlus;
use rayon::prelude::*;

use crate::env::tabular::{short_corridor_value, Featurized, FiniteMdp, FiniteMdpSpec};
use crate::env::{make, Env, RewardShift, TimeLimit};
use crate::error::Result;
use crate::optim::OptimizerKind;
use crate::pg::estimators::{policy_gradient, reward_to_go, Estimator};
use crate::pg::exact_gradient::policy_gradient_exact;
use crate::pg::reinforce::{Reinforce, ReinforceConfig};
use crate::plot::{histograms, learning_curves, Curve, Figure};
use crate::policy::MlpPolicy;
use crate::rollout::{collect_episodes, EpisodeBatch};
use crate::value::ValueFunction;

/// The estimators the chapter compares, in its order.
/// (All of them but `Advantage`, which is biased for `γ < 1` and belongs to chapter 3.)
pub const COMPARED: &[Estimator] = Estimator::ALL.split_at(6).0;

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
        let mean = d.iter().sum::<f64>() / m;
        let var = d.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (m - 1.0);
        (mean * m / (m - 1.0), (var / m).sqrt() * m / (m - 1.0))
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

/// Sutton & Barto's initial short-corridor policy: `π(right) ≈ 0.05` (θ = [1.47, −1.47] for
/// [left, right]).
pub fn corridor_initial_policy() -> Result<MlpPolicy> {
    let mut policy = MlpPolicy::linear_softmax(1, 2)?;
    policy.set_params(&DVector::from_vec(vec![1.47, -1.47]))?;
    Ok(policy)
}

/// One short-corridor learner: REINFORCE with plain SGD, one episode per update.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CorridorLearner {
    /// The policy's step size α.
    pub alpha: f64,
    /// With a learned (scalar) value baseline and its step size, or without.
    pub baseline_alpha: Option<f64>,
}

impl CorridorLearner {
    /// The legend label, e.g. `α = 2^-13` or `with baseline, α = 2^-9, α_w = 2^-6`.
    pub fn label(&self) -> String {
        let pow = |a: f64| format!("2^{}", a.log2().round() as i32);
        match self.baseline_alpha {
            None => format!("REINFORCE α = {}", pow(self.alpha)),
            Some(w) => format!("with baseline α = {}, α_w = {}", pow(self.alpha), pow(w)),
        }
    }
}

/// The return of every episode of `runs` independent runs of `episodes` episodes each (runs in
/// parallel; each has its own seed, so the result does not depend on the thread count).
pub fn corridor_runs(
    learner: CorridorLearner,
    runs: usize,
    episodes: usize,
    seed: u64,
) -> Result<Vec<Vec<f64>>> {
    (0..runs)
        .into_par_iter()
        .map(|r| {
            let config = ReinforceConfig {
                env: "short-corridor".into(),
                seed: seed.wrapping_mul(1_000_003).wrapping_add(r as u64),
                iterations: episodes,
                episodes_per_batch: 1,
                estimator: if learner.baseline_alpha.is_some() {
                    Estimator::ValueBaseline
                } else {
                    Estimator::RewardToGo
                },
                optimizer: OptimizerKind::Sgd,
                learning_rate: learner.alpha,
                gamma: 1.0,
                hidden: vec![],
                value_hidden: vec![],
                value_learning_rate: learner.baseline_alpha.unwrap_or(1.0),
                // Ten full-batch steps on the episode's mean squared error stand in for Sutton &
                // Barto's one step per time step.
                value_iterations: 10,
                ..ReinforceConfig::default()
            };
            let mut agent = Reinforce::with_policy(
                &config,
                make("short-corridor")?,
                corridor_initial_policy()?,
            )?;
            let mut returns = Vec::with_capacity(episodes);
            while !agent.is_done() {
                returns.push(agent.update()?.mean_return);
            }
            Ok(returns)
        })
        .collect()
}

/// The corridor's exact value curve `v(p)` and its maximum (grid search on 10⁴ points).
pub fn corridor_value_curve() -> (Vec<f64>, Vec<f64>, f64, f64) {
    let ps: Vec<f64> = (1..1000).map(|i| i as f64 / 1000.0).collect();
    let vs: Vec<f64> = ps.iter().map(|&p| short_corridor_value(p)).collect();
    let (p_star, v_star) = (1..10_000)
        .map(|i| i as f64 / 10_000.0)
        .map(|p| (p, short_corridor_value(p)))
        .fold(
            (0.0, f64::NEG_INFINITY),
            |b, x| if x.1 > b.1 { x } else { b },
        );
    (ps, vs, p_star, v_star)
}

/// The value-curve figure (S&B Example 13.1).
pub fn corridor_value_figure() -> Result<Figure> {
    let (ps, vs, p_star, v_star) = corridor_value_curve();
    let keep: Vec<usize> = (0..ps.len()).filter(|&i| vs[i] > -100.0).collect();
    let curve = Curve::new(
        "v(p) = (2p − 4) / (p(1 − p))",
        keep.iter().map(|&i| ps[i]).collect(),
        vec![keep.iter().map(|&i| vs[i]).collect()],
    )?;
    let optimum = Curve::new(
        format!("optimum p* = {p_star:.2}, v* = {v_star:.2}"),
        vec![0.0, 1.0],
        vec![vec![v_star, v_star]],
    )?;
    learning_curves(
        "Short corridor: value of the start state",
        "probability of right, p",
        "v(p)",
        &[curve, optimum],
    )
}

/// Learning curves of several corridor learners (mean return per episode over runs, ± std), with
/// the optimum `v*` as a reference line.
pub fn corridor_figure(
    title: &str,
    results: &[(CorridorLearner, Vec<Vec<f64>>)],
) -> Result<Figure> {
    let (_, _, _, v_star) = corridor_value_curve();
    let mut curves = Vec::new();
    for (learner, runs) in results {
        let episodes = runs[0].len();
        // Average over blocks of 10 episodes first: the per-episode returns of one run are very
        // noisy and the figure shows the trend.
        let block = 10.min(episodes);
        let xs: Vec<f64> = (0..episodes / block)
            .map(|b| ((b + 1) * block) as f64)
            .collect();
        let smoothed = runs
            .iter()
            .map(|r| {
                r.chunks(block)
                    .map(|c| c.iter().sum::<f64>() / c.len() as f64)
                    .take(xs.len())
                    .collect()
            })
            .collect();
        curves.push(Curve::new(learner.label(), xs, smoothed)?);
    }
    let last = curves[0].x[curves[0].x.len() - 1];
    curves.push(Curve::new(
        format!("v* = {v_star:.1}"),
        vec![0.0, last],
        vec![vec![v_star, v_star]],
    )?);
    learning_curves(
        title,
        "episode",
        "total reward per episode (mean of 10)",
        &curves,
    )
}

/// Sutton & Barto's Figure 13.1 learners (no baseline).
pub const FIGURE_13_1: [CorridorLearner; 3] = [
    CorridorLearner {
        alpha: 1.0 / 4096.0,
        baseline_alpha: None,
    },
    CorridorLearner {
        alpha: 1.0 / 8192.0,
        baseline_alpha: None,
    },
    CorridorLearner {
        alpha: 1.0 / 16384.0,
        baseline_alpha: None,
    },
];

/// Sutton & Barto's Figure 13.2 learners: REINFORCE at 2⁻¹³ and with baseline at α = 2⁻⁹, α_w = 2⁻⁶.
pub const FIGURE_13_2: [CorridorLearner; 2] = [
    CorridorLearner {
        alpha: 1.0 / 8192.0,
        baseline_alpha: None,
    },
    CorridorLearner {
        alpha: 1.0 / 512.0,
        baseline_alpha: Some(1.0 / 64.0),
    },
];

/// CartPole learning curves of several estimators at the same budget of environment steps,
/// resampled onto shared step counts, mean ± std over `seeds`.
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
                    let config = ReinforceConfig {
                        seed,
                        estimator,
                        iterations: usize::MAX,
                        max_env_steps: Some(env_steps),
                        ..ReinforceConfig::default()
                    };
                    let mut agent = Reinforce::new(&config)?;
                    while !agent.is_done() {
                        agent.update()?;
                    }
                    let logs = &agent.state.logs;
                    Ok((
                        logs.iter().map(|l| l.env_steps as f64).collect(),
                        logs.iter().map(|l| l.mean_return).collect(),
                    ))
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

/// A markdown table of corridor learners: mean return (± standard error over runs) over
/// episodes 1–100, 101–300 and 901–1000, next to the optimum.
pub fn corridor_table<'a>(
    results: impl Iterator<Item = &'a (CorridorLearner, Vec<Vec<f64>>)>,
) -> String {
    let (_, _, p_star, v_star) = corridor_value_curve();
    let mut t = format!(
        "Optimum: p* = {p_star:.3}, v* = {v_star:.3}.\n\n| learner | episodes 1–100 | 101–300 | 901–1000 |\n|---|---:|---:|---:|\n"
    );
    for (learner, runs) in results {
        let cell = |a: usize, b: usize| {
            let means: Vec<f64> = runs
                .iter()
                .map(|r| r[a..b.min(r.len())].iter().sum::<f64>() / (b - a) as f64)
                .collect();
            let n = means.len() as f64;
            let m = means.iter().sum::<f64>() / n;
            let se = (means.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (n - 1.0) / n).sqrt();
            format!("{m:.2} ± {se:.2}")
        };
        t.push_str(&format!(
            "| {} | {} | {} | {} |\n",
            learner.label(),
            cell(0, 100),
            cell(100, 300),
            cell(900, 1000)
        ));
    }
    t
}
