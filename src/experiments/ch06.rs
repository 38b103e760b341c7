//! Chapter 6 experiments: MLE against VAML and IterVAML, in a matched and a mismatched model
//! class. Both problems are this library's own instances, built after the two the lecture shows
//! (a finite-state random walk with a state-aggregation model; a 10-dimensional
//! Gaussian/exponential problem with a Gaussian model), not reproductions of the paper's.
//!
//! - **The chain** ([`chain`]): a 20-state random walk with two actions, rewards at both ends.
//!   The models are tabular (matched) or aggregate the states into blocks of 4 (mismatched), and
//!   are scored by the error of the optimal value computed in the model against the true `V*`,
//!   and by the true return of the policy greedy in the model's values.
//! - **The continuous problem** ([`LinearSystem`]): a diagonal linear system in `R^D` where the
//!   reward reads only the first dimensions; the model is Gaussian with a shared gain
//!   (mismatched) or one gain per dimension (matched), scored by the error of the value of the
//!   reward computed in the model.
//!
//! Trial `r` of a sweep is seeded with [`crate::experiments::ch05::run_seed`]`(seed, r)` for
//! every method and sample size's data draw, and the trials run in parallel without the thread
//! count changing a bit of the result.

use nalgebra::{DMatrix, DVector};
use rand::RngExt;
use rayon::prelude::*;

use crate::env::tabular::{FiniteMdp, FiniteMdpSpec};
use crate::error::{Error, Result};
use crate::exact::{expected_return, greedy_policy, q_from_v, value_iteration};
use crate::experiments::ch05::{mean_se, run_seed};
use crate::mbrl::itervaml::{greedy_value, itervaml, itervaml_gaussian};
use crate::mbrl::model::{
    linear_value, BlockClass, BlockModel, ContinuousData, LinearGaussianClass, MeanFeatures,
    TransitionCounts,
};
use crate::mbrl::vaml::{fit_vaml, fit_vaml_gaussian};
use crate::plot::{learning_curves, Curve, Figure};
use crate::Rng;

/// The chain's number of states.
pub const CHAIN_STATES: usize = 20;
/// The chain's discount.
pub const CHAIN_GAMMA: f64 = 0.9;
/// The aggregated (mismatched) class's number of blocks: 5 blocks of 4 states.
pub const CHAIN_BLOCKS: usize = 5;
/// VAML's value class on the chain: `F = {wᵀφ : ‖w‖ ≤ B}` with this many features.
pub const CHAIN_FEATURES: usize = 4;
/// IterVAML's iterations: `γ^K ≤ 10⁻⁵` of the initial error is left (`0.9^110 ≈ 9·10⁻⁶`).
pub const ITERVAML_ITERATIONS: usize = 110;
/// Transitions per state-action pair in the sweeps.
pub const PER_PAIR: [usize; 6] = [1, 2, 4, 8, 16, 64];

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

// ANCHOR: chain
/// The chain (our own instance): states `0..20` in a line, actions left (0) and right (1). The
/// chosen move happens with probability 0.7, the agent stays with 0.2 and moves the other way
/// with 0.1 (a move off an end stays). Being in state 19 pays 1 per step and being in state 0
/// pays 0.5, `γ = 0.9`, uniform start. `V*` is steep near the ends and flat in the middle, and the
/// optimal policy heads left from the first few states and right from the rest.
pub fn chain() -> FiniteMdp {
    let n = CHAIN_STATES;
    let transitions = (0..n)
        .map(|x| {
            (0..2)
                .map(|a| {
                    let (toward, away) = if a == 0 {
                        (x.saturating_sub(1), (x + 1).min(n - 1))
                    } else {
                        ((x + 1).min(n - 1), x.saturating_sub(1))
                    };
                    let mut row = vec![0.0; n];
                    row[toward] += 0.7;
                    row[x] += 0.2;
                    row[away] += 0.1;
                    row
                })
                .collect()
        })
        .collect();
    let rewards = (0..n)
        .map(|x| {
            let r = if x == n - 1 {
                1.0
            } else if x == 0 {
                0.5
            } else {
                0.0
            };
            vec![r, r]
        })
        .collect();
    FiniteMdp::new(FiniteMdpSpec {
        name: "vaml-chain".into(),
        description: Some("rlbook chapter 6: 20-state random walk, rewards at both ends".into()),
        n_states: n,
        n_actions: 2,
        gamma: CHAIN_GAMMA,
        initial: vec![1.0 / n as f64; n],
        transitions,
        rewards,
        terminal: Vec::new(),
    })
    .expect("the chain's tables are valid")
}
// ANCHOR_END: chain

/// VAML's features on the chain: `d` Gaussian bumps `φ_j(x) = exp(−(x − c_j)²/(2 s²))` with
/// centres `c_j` spread evenly over `0..N−1` and width `s` = their spacing.
pub fn chain_features(n_states: usize, d: usize) -> DMatrix<f64> {
    let spacing = (n_states - 1) as f64 / (d.max(2) - 1) as f64;
    DMatrix::from_fn(n_states, d, |x, j| {
        let c = j as f64 * spacing;
        (-(x as f64 - c).powi(2) / (2.0 * spacing * spacing)).exp()
    })
}

/// The chain's model classes: `("tabular", matched)` and `("aggregated", mismatched)`.
pub fn chain_classes() -> Vec<(&'static str, BlockClass)> {
    vec![
        ("tabular", BlockClass::tabular(CHAIN_STATES)),
        (
            "aggregated",
            BlockClass::contiguous(CHAIN_STATES, CHAIN_BLOCKS).expect("5 blocks fit 20 states"),
        ),
    ]
}

/// How well one learned model does on the chain.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Score {
    /// `(1/N) Σ_x |V̂(x) − V*(x)|`: the value computed in the model against the true one.
    pub value_error: f64,
    /// `J(π̂) = Σ_x ν(x) V^{π̂}(x)` in the true MDP, `π̂` greedy in the model's `Q̂`.
    pub greedy_return: f64,
}

/// The value `V̂` and action values `Q̂` a method computes from `data`: value iteration in the
/// fitted model (to `10⁻¹⁰`) for MLE and VAML, [`ITERVAML_ITERATIONS`] steps of IterVAML.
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
            let steps = itervaml(mdp, class, data, ITERVAML_ITERATIONS)?;
            let q = steps.last().expect("at least one iteration").q.clone();
            Ok((greedy_value(&q), q))
        }
    }
}

/// Scores one method on `per_pair` sampled transitions per pair, drawn from `seed`.
pub fn chain_trial(
    mdp: &FiniteMdp,
    class: &BlockClass,
    method: Method,
    per_pair: usize,
    seed: u64,
) -> Result<Score> {
    let data = TransitionCounts::sample(mdp, per_pair, &mut crate::seeded(seed));
    let features = chain_features(mdp.n_states(), CHAIN_FEATURES);
    let (v_hat, q_hat) = learned_values(mdp, class, method, &data, &features)?;
    let (v_star, _) = value_iteration(mdp, 1e-10, 100_000)?;
    let value_error = (&v_hat - &v_star).abs().mean();
    let greedy_return = expected_return(mdp, &greedy_policy(&q_hat))?;
    Ok(Score {
        value_error,
        greedy_return,
    })
}

/// One cell of a sweep: a class, a method, a sample size and its trials.
#[derive(Debug, Clone)]
pub struct SweepCell {
    /// The class's name.
    pub class: &'static str,
    /// The method.
    pub method: Method,
    /// Transitions per pair.
    pub per_pair: usize,
    /// One score per trial.
    pub scores: Vec<Score>,
}

/// Every class × method × sample size on the chain, `trials` trials each (trial `r` draws its data
/// from [`run_seed`]`(seed, r)`, the same data for every method and class).
pub fn chain_sweep(per_pair: &[usize], trials: usize, seed: u64) -> Result<Vec<SweepCell>> {
    let mdp = chain();
    let mut cells = Vec::new();
    for (name, class) in chain_classes() {
        for method in Method::ALL {
            for &m in per_pair {
                let scores = (0..trials)
                    .into_par_iter()
                    .map(|r| chain_trial(&mdp, &class, method, m, run_seed(seed, r)))
                    .collect::<Result<Vec<_>>>()?;
                cells.push(SweepCell {
                    class: name,
                    method,
                    per_pair: m,
                    scores,
                });
            }
        }
    }
    Ok(cells)
}

/// The true chain's `V*` and the return of its optimal policy.
pub fn chain_optimum() -> Result<(DVector<f64>, f64)> {
    let mdp = chain();
    let (v, _) = value_iteration(&mdp, 1e-10, 100_000)?;
    let j = expected_return(&mdp, &greedy_policy(&q_from_v(&mdp, &v)?))?;
    Ok((v, j))
}

/// The mean ± standard error of one statistic of a cell's scores.
fn cell_stat(cell: &SweepCell, stat: fn(&Score) -> f64) -> (f64, f64) {
    mean_se(&cell.scores.iter().map(stat).collect::<Vec<_>>())
}

/// One curve per class and method of a sweep (in the order of `classes` and [`Method::ALL`]):
/// `x(cell)` against the per-trial values `ys(cell)`, mean ± one standard deviation over trials.
fn sweep_curves<C>(
    cells: &[C],
    classes: &[&str],
    key: impl Fn(&C) -> (&'static str, Method),
    x: impl Fn(&C) -> f64,
    ys: impl Fn(&C) -> Vec<f64>,
) -> Result<Vec<Curve>> {
    let mut curves = Vec::new();
    for &class in classes {
        for method in Method::ALL {
            let mine: Vec<&C> = cells.iter().filter(|c| key(c) == (class, method)).collect();
            if let Some(first) = mine.first() {
                let per_cell: Vec<Vec<f64>> = mine.iter().map(|c| ys(c)).collect();
                let runs = (0..ys(first).len())
                    .map(|r| per_cell.iter().map(|v| v[r]).collect())
                    .collect();
                let xs = mine.iter().map(|c| x(c)).collect();
                curves.push(Curve::new(
                    format!("{class} · {}", method.label()),
                    xs,
                    runs,
                )?);
            }
        }
    }
    Ok(curves)
}

/// One figure of a chain sweep: `stat` against `log₂` of the transitions per pair, one curve
/// (mean ± one standard deviation over trials) per class and method.
pub fn chain_figure(
    cells: &[SweepCell],
    title: &str,
    y_label: &str,
    stat: fn(&Score) -> f64,
) -> Result<Figure> {
    let curves = sweep_curves(
        cells,
        &["tabular", "aggregated"],
        |c| (c.class, c.method),
        |c| (c.per_pair as f64).log2(),
        |c| c.scores.iter().map(stat).collect(),
    )?;
    learning_curves(
        title,
        "log₂ (transitions per state-action pair)",
        y_label,
        &curves,
    )
}

/// The chain sweep as a table: value error and true return of the greedy policy, mean ±
/// standard error over trials, per class, method and sample size.
pub fn chain_table(cells: &[SweepCell]) -> Result<String> {
    let (v_star, j_star) = chain_optimum()?;
    let trials = cells.first().map_or(0, |c| c.scores.len());
    let mut t = format!(
        "Our own instance: the 20-state chain of `ch06::chain()`, γ = {CHAIN_GAMMA}. The optimal \
         policy's return is J* = {j_star:.4}; V* ranges from {:.3} to {:.3}. Mean ± standard \
         error over {trials} trials (trial r's data is drawn from seed run_seed(1, r), the same \
         for every method and class).\n\n\
         | class | method | transitions per pair | n | value error (1/N) Σ \\|V̂ − V*\\| | true return of the greedy policy |\n\
         |---|---|---:|---:|---:|---:|\n",
        v_star.min(),
        v_star.max()
    );
    for c in cells {
        let (ve, ve_se) = cell_stat(c, |s| s.value_error);
        let (j, j_se) = cell_stat(c, |s| s.greedy_return);
        t.push_str(&format!(
            "| {} | {} | {} | {} | {ve:.3} ± {ve_se:.3} | {j:.3} ± {j_se:.3} |\n",
            c.class,
            c.method.label(),
            c.per_pair,
            c.per_pair * CHAIN_STATES * 2,
        ));
    }
    Ok(t)
}

// ANCHOR: linear_system
/// The continuous problem (our own instance): `x' = a ⊙ x + ε` in `R^D`, `D ≥ 2`, with reward
/// `r(x) = x₀ + x₁` — only the first two dimensions matter for the value. Those two have gain
/// 0.9 and Gaussian noise of scale 0.3; the other `D − 2` have gains alternating −0.5 and 0.3 and
/// centred exponential noise `Exp(1) − 1` (a Gaussian model is wrong about its shape). Data are
/// `X ~ N(0, diag(s²))` with `s = 1` on the first two dimensions and `s = 3` on the others, so
/// the irrelevant dimensions carry most of the variance, and `γ = 0.8`.
#[derive(Debug, Clone, PartialEq)]
pub struct LinearSystem {
    /// `a`.
    pub gains: Vec<f64>,
    /// `s`, the data's spread in each dimension.
    pub spread: Vec<f64>,
    /// The reward weights `c` (`r(x) = cᵀx`).
    pub reward: DVector<f64>,
    /// `γ`.
    pub gamma: f64,
}

/// How many of the [`LinearSystem`]'s dimensions the reward reads.
pub const RELEVANT_DIMS: usize = 2;

impl LinearSystem {
    /// The system in `dim ≥ 2` dimensions.
    pub fn new(dim: usize) -> Result<Self> {
        crate::error::check_at_least("dim", dim, RELEVANT_DIMS)?;
        let relevant = |j: usize| j < RELEVANT_DIMS;
        Ok(LinearSystem {
            gains: (0..dim)
                .map(|j| match (relevant(j), j % 2) {
                    (true, _) => 0.9,
                    (false, 0) => -0.5,
                    (false, _) => 0.3,
                })
                .collect(),
            spread: (0..dim)
                .map(|j| if relevant(j) { 1.0 } else { 3.0 })
                .collect(),
            reward: DVector::from_fn(dim, |j, _| if relevant(j) { 1.0 } else { 0.0 }),
            gamma: 0.8,
        })
    }

    /// `D`.
    pub fn dim(&self) -> usize {
        self.gains.len()
    }

    /// `n` transitions `(X_i, X'_i)` drawn from `rng`.
    pub fn sample(&self, n: usize, rng: &mut Rng) -> ContinuousData {
        let d = self.dim();
        let normal = |rng: &mut Rng| -> f64 {
            // Box–Muller from two uniforms in (0, 1].
            let (u, v): (f64, f64) = (1.0 - rng.random::<f64>(), rng.random());
            (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
        };
        let mut x = DMatrix::zeros(n, d);
        let mut next = DMatrix::zeros(n, d);
        for i in 0..n {
            for j in 0..d {
                x[(i, j)] = self.spread[j] * normal(rng);
                let noise = if j < RELEVANT_DIMS {
                    0.3 * normal(rng)
                } else {
                    -(1.0 - rng.random::<f64>()).ln() - 1.0
                };
                next[(i, j)] = self.gains[j] * x[(i, j)] + noise;
            }
        }
        ContinuousData { x, next }
    }

    /// The true value of the reward: `(w, β)` with `V(x) = wᵀx + β` ([`linear_value`]).
    pub fn value(&self) -> Result<(DVector<f64>, f64)> {
        let go: Vec<(f64, f64)> = self.gains.iter().map(|&g| (g, 0.0)).collect();
        linear_value(&go, &self.reward, self.gamma)
    }

    /// VAML's value class: `F = {wᵀ C x' : ‖w‖ ≤ B}` with `C` reading the dimensions the reward
    /// reads (`RELEVANT_DIMS × D`).
    pub fn value_features(&self) -> DMatrix<f64> {
        DMatrix::from_fn(
            RELEVANT_DIMS,
            self.dim(),
            |i, j| if i == j { 1.0 } else { 0.0 },
        )
    }

    /// The root-mean-square error of `V̂(x) = ŵᵀx + β̂` against the true value over the data's
    /// distribution: `√(Σ_j s_j² (ŵ_j − w_j)² + (β̂ − β)²)`, exact for `X ~ N(0, diag(s²))`.
    pub fn value_error(&self, w_hat: &DVector<f64>, beta_hat: f64) -> Result<f64> {
        let (w, beta) = self.value()?;
        let sq: f64 = (0..self.dim())
            .map(|j| (self.spread[j] * (w_hat[j] - w[j])).powi(2))
            .sum();
        Ok((sq + (beta_hat - beta).powi(2)).sqrt())
    }
}
// ANCHOR_END: linear_system

/// The Gaussian classes: `("per-dimension", matched)` and `("shared", mismatched)`.
pub fn gaussian_classes(dim: usize) -> Vec<(&'static str, LinearGaussianClass)> {
    vec![
        (
            "per-dimension",
            LinearGaussianClass {
                dim,
                features: MeanFeatures::PerDimension,
            },
        ),
        (
            "shared",
            LinearGaussianClass {
                dim,
                features: MeanFeatures::Shared,
            },
        ),
    ]
}

/// The value error of one method on `n` transitions of `system` drawn from `seed`: the value of
/// the reward in the fitted model for MLE and VAML, [`GAUSSIAN_ITERATIONS`] IterVAML iterations.
pub fn gaussian_trial(
    system: &LinearSystem,
    class: &LinearGaussianClass,
    method: Method,
    n: usize,
    seed: u64,
) -> Result<f64> {
    let data = system.sample(n, &mut crate::seeded(seed));
    let (w, beta) = match method {
        Method::Mle => {
            let model = class.fit_mle(&data)?;
            linear_value(&model.gains_and_offsets(), &system.reward, system.gamma)?
        }
        Method::Vaml => {
            let model = fit_vaml_gaussian(class, &data, &system.value_features())?;
            linear_value(&model.gains_and_offsets(), &system.reward, system.gamma)?
        }
        Method::IterVaml => {
            let steps = itervaml_gaussian(
                class,
                &data,
                &system.reward,
                system.gamma,
                GAUSSIAN_ITERATIONS,
            )?;
            let last = steps
                .last()
                .ok_or_else(|| Error::invalid("iterations", 0, "≥ 1"))?;
            (last.w.clone(), last.beta)
        }
    };
    system.value_error(&w, beta)
}

/// IterVAML's iterations on the continuous problem: the value weights contract at the rate
/// `γ g ≈ 0.8 · 0.9 = 0.72`, so `0.72^80 ≈ 4·10⁻¹²` of the first error is left.
pub const GAUSSIAN_ITERATIONS: usize = 80;

/// The sample sizes of the Gaussian sweep.
pub const GAUSSIAN_SAMPLES: [usize; 6] = [20, 50, 100, 200, 500, 2000];

/// One cell of the Gaussian sweep.
#[derive(Debug, Clone)]
pub struct GaussianCell {
    /// `D`.
    pub dim: usize,
    /// The class's name.
    pub class: &'static str,
    /// The method.
    pub method: Method,
    /// Transitions.
    pub n: usize,
    /// One value error per trial.
    pub errors: Vec<f64>,
}

/// Every class × method × sample size in `dim` dimensions, `trials` trials each (trial `r`'s data
/// from [`run_seed`]`(seed, r)`, the same for every method and class).
pub fn gaussian_sweep(
    dim: usize,
    samples: &[usize],
    trials: usize,
    seed: u64,
) -> Result<Vec<GaussianCell>> {
    let system = LinearSystem::new(dim)?;
    let mut cells = Vec::new();
    for (name, class) in gaussian_classes(dim) {
        for method in Method::ALL {
            for &n in samples {
                let errors = (0..trials)
                    .into_par_iter()
                    .map(|r| gaussian_trial(&system, &class, method, n, run_seed(seed, r)))
                    .collect::<Result<Vec<_>>>()?;
                cells.push(GaussianCell {
                    dim,
                    class: name,
                    method,
                    n,
                    errors,
                });
            }
        }
    }
    Ok(cells)
}

/// The Gaussian sweep's figure: value error against `log₁₀ n`, one curve per class and method.
pub fn gaussian_figure(cells: &[GaussianCell], title: &str) -> Result<Figure> {
    let curves = sweep_curves(
        cells,
        &["per-dimension", "shared"],
        |c| (c.class, c.method),
        |c| (c.n as f64).log10(),
        |c| c.errors.clone(),
    )?;
    learning_curves(title, "log₁₀ (transitions n)", "RMS value error", &curves)
}

/// The Gaussian sweeps as a table: value error, mean ± standard error over trials, per
/// dimension, class, method and sample size.
pub fn gaussian_table(cells: &[GaussianCell]) -> Result<String> {
    let trials = cells.first().map_or(0, |c| c.errors.len());
    let mut t = format!(
        "Our own instance: `ch06::LinearSystem`, reward x₀ + x₁, γ = 0.8. The true value is \
         V(x) = {w:.4} (x₀ + x₁). Root-mean-square error of the value computed in the model over \
         the data's distribution, mean ± standard error over {trials} trials (trial r's data from \
         run_seed(1, r)).\n\n\
         | D | class | method | n | value error |\n|---:|---|---|---:|---:|\n",
        w = LinearSystem::new(RELEVANT_DIMS)?.value()?.0[0],
    );
    for c in cells {
        let (m, se) = mean_se(&c.errors);
        t.push_str(&format!(
            "| {} | {} | {} | {} | {m:.3} ± {se:.3} |\n",
            c.dim,
            c.class,
            c.method.label(),
            c.n
        ));
    }
    Ok(t)
}

/// A `rlbook train itervaml` run on the chain: `per_pair` sampled transitions per pair from
/// `seed`, a class of `blocks` contiguous blocks (20: tabular), `iterations` IterVAML steps.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct IterVamlRunConfig {
    /// Seed of the data draw.
    pub seed: u64,
    /// Transitions per state-action pair.
    pub per_pair: usize,
    /// Blocks of the model class (1 to 20; 20 is the tabular class).
    pub blocks: usize,
    /// IterVAML iterations `K`.
    pub iterations: usize,
}

/// One IterVAML iteration of a [`IterVamlRunConfig`] run, as `metrics.csv` records it.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct IterVamlLog {
    /// `k`, from 0.
    pub iteration: usize,
    /// The step-`k` loss `(1/n) Σ_i |V_k(X'_i) − (P̂_k V_k)(X_i, A_i)|²` of the IterVAML model.
    pub loss: f64,
    /// The same loss of the MLE model of the class.
    pub mle_loss: f64,
    /// `(1/N) Σ_x |V_{k+1}(x) − V*(x)|`.
    pub value_error: f64,
    /// The true return of the policy greedy in `Q_{k+1}`.
    pub greedy_return: f64,
}

/// Runs IterVAML on the chain as `config` says and logs every iteration.
pub fn itervaml_chain_run(config: &IterVamlRunConfig) -> Result<Vec<IterVamlLog>> {
    crate::error::check_at_least("per_pair", config.per_pair, 1)?;
    let mdp = chain();
    let class = BlockClass::contiguous(CHAIN_STATES, config.blocks)?;
    let data = TransitionCounts::sample(&mdp, config.per_pair, &mut crate::seeded(config.seed));
    let (v_star, _) = value_iteration(&mdp, 1e-10, 100_000)?;
    let mle = class.fit_mle(&data)?;
    itervaml(&mdp, &class, &data, config.iterations)?
        .iter()
        .enumerate()
        .map(|(k, step)| {
            Ok(IterVamlLog {
                iteration: k,
                loss: crate::mbrl::itervaml::itervaml_loss(&step.model, &data, &step.v)?,
                mle_loss: crate::mbrl::itervaml::itervaml_loss(&mle, &data, &step.v)?,
                value_error: (greedy_value(&step.q) - &v_star).abs().mean(),
                greedy_return: expected_return(&mdp, &greedy_policy(&step.q))?,
            })
        })
        .collect()
}
