//! Chapter 6 experiments: MLE against VAML and IterVAML, in a matched and a mismatched model
//! class. Both problems are this library's own instances, built after the two the lecture shows
//! (a finite-state random walk with a state-aggregation model; a 10-dimensional
//! Gaussian/exponential problem with a Gaussian model), not reproductions of the paper's.
//!
//! - **The chain** ([`chain()`]): a 20-state random walk with two actions, rewards at both ends.
//!   The models are tabular (matched) or aggregate the states into blocks of 4 (mismatched), and
//!   are scored by the error of the optimal value computed in the model against the true `V*`,
//!   and by the true return of the policy greedy in the model's values.
//! - **The continuous problem** ([`LinearSystem`]): a diagonal linear system in `R^D` where the
//!   reward reads only the first dimensions; the model is Gaussian with a shared gain
//!   (mismatched) or one gain per dimension (matched), scored by the error of the value of the
//!   reward computed in the model.
//!
//! Trial `r` of a sweep is seeded with [`run_seed`](crate::experiments::common::run_seed)`(seed, r)` for
//! every method and sample size's data draw, and the trials run in parallel without the thread
//! count changing a bit of the result.

use std::path::{Path, PathBuf};

use nalgebra::{DMatrix, DVector};
use rand::RngExt;

use crate::env::tabular::{
    chain, chain_features, FiniteMdp, CHAIN_FEATURES, CHAIN_GAMMA, CHAIN_STATES,
};
use crate::error::{Error, Result};
use crate::exact::{expected_return, greedy_policy, q_from_v, value_iteration};
use crate::experiments::common::{
    chain_classes, learned_values, save_figure, save_text, seeded_runs, Method,
};
use crate::mbrl::itervaml::itervaml_gaussian;
use crate::mbrl::model_class::{
    linear_value, BlockClass, ContinuousData, LinearGaussianClass, MeanFeatures, TransitionCounts,
};
use crate::mbrl::vaml::fit_vaml_gaussian;
use crate::plot::{learning_curves, Curve, Figure};
use crate::stats::mean_se;
use crate::Rng;

/// Transitions per state-action pair in the sweeps.
pub const PER_PAIR: [usize; 6] = [1, 2, 4, 8, 16, 64];

/// How well one learned model does on the chain.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Score {
    /// `(1/N) Σ_x |V̂(x) − V*(x)|`: the value computed in the model against the true one.
    pub value_error: f64,
    /// `J(π̂) = Σ_x ν(x) V^{π̂}(x)` in the true MDP, `π̂` greedy in the model's `Q̂`.
    pub greedy_return: f64,
}

/// Scores one method on `per_pair` sampled transitions per pair, drawn from `seed`, VAML with
/// the chain's [`CHAIN_FEATURES`] bump features.
pub fn chain_trial(
    mdp: &FiniteMdp,
    class: &BlockClass,
    method: Method,
    per_pair: usize,
    seed: u64,
) -> Result<Score> {
    chain_trial_with(mdp, class, method, per_pair, CHAIN_FEATURES, seed)
}

// ANCHOR: chain_trial
/// Scores one method on `per_pair` sampled transitions per pair, drawn from `seed`, VAML's value
/// class `n_features` Gaussian bumps ([`chain_features`], at least 1).
pub fn chain_trial_with(
    mdp: &FiniteMdp,
    class: &BlockClass,
    method: Method,
    per_pair: usize,
    n_features: usize,
    seed: u64,
) -> Result<Score> {
    crate::error::check_at_least("n_features", n_features, 1)?;
    let data = TransitionCounts::sample(mdp, per_pair, &mut crate::seeded(seed));
    let features = chain_features(mdp.n_states(), n_features);
    let (v_hat, q_hat) = learned_values(mdp, class, method, &data, &features)?;
    let (v_star, _) = value_iteration(mdp, 1e-10, 100_000)?;
    let value_error = (&v_hat - &v_star).abs().mean();
    let greedy_return = expected_return(mdp, &greedy_policy(&q_hat))?;
    Ok(Score {
        value_error,
        greedy_return,
    })
}
// ANCHOR_END: chain_trial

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

/// The results of one cell of a [`sweep`]: class name, method, sample size, one result per trial.
type SweepResults<T> = (&'static str, Method, usize, Vec<T>);

/// `trial(class, method, size, seed)` for every class × method × sample size, `trials` trials
/// each, in that nesting order: trial `r` is seeded with
/// [`run_seed`](crate::experiments::common::run_seed)`(seed, r)` for every method and class, so
/// they all see the same data.
fn sweep<C: Sync, T: Send>(
    classes: &[(&'static str, C)],
    sizes: &[usize],
    trials: usize,
    seed: u64,
    trial: impl Fn(&C, Method, usize, u64) -> Result<T> + Sync + Send,
) -> Result<Vec<SweepResults<T>>> {
    let mut cells = Vec::new();
    for (name, class) in classes {
        for method in Method::ALL {
            for &size in sizes {
                let results = seeded_runs(trials, seed, |s| trial(class, method, size, s))?;
                cells.push((*name, method, size, results));
            }
        }
    }
    Ok(cells)
}

/// Every class × method × sample size on the chain, `trials` trials each (trial `r`'s data from
/// [`run_seed`](crate::experiments::common::run_seed)`(seed, r)`, the same for every method and
/// class), VAML with the chain's [`CHAIN_FEATURES`] bump features.
pub fn chain_sweep(per_pair: &[usize], trials: usize, seed: u64) -> Result<Vec<SweepCell>> {
    chain_sweep_with(per_pair, trials, CHAIN_FEATURES, seed)
}

/// [`chain_sweep`] with VAML's value class `n_features` bump features (at least 1).
pub fn chain_sweep_with(
    per_pair: &[usize],
    trials: usize,
    n_features: usize,
    seed: u64,
) -> Result<Vec<SweepCell>> {
    crate::error::check_at_least("n_features", n_features, 1)?;
    let mdp = chain();
    let cells = sweep(
        &chain_classes(),
        per_pair,
        trials,
        seed,
        |class, method, m, s| chain_trial_with(&mdp, class, method, m, n_features, s),
    )?;
    Ok(cells
        .into_iter()
        .map(|(class, method, per_pair, scores)| SweepCell {
            class,
            method,
            per_pair,
            scores,
        })
        .collect())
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
/// `x(cell)` against the per-trial values `ys(cell)`, mean ± one standard error over trials.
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
/// (mean ± one standard error over trials) per class and method.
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
    )?
    .into_iter()
    // Both statistics plotted, a mean absolute value error and a return of the chain's
    // rewards (0, 0.5 or 1), are never negative.
    .map(|c| c.bounded(0.0, f64::INFINITY))
    .collect::<Vec<_>>();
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

    // ANCHOR_END: linear_system
    // ANCHOR: linear_system_data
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
// ANCHOR_END: linear_system_data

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
/// from [`run_seed`](crate::experiments::common::run_seed)`(seed, r)`, the same for every method
/// and class).
pub fn gaussian_sweep(
    dim: usize,
    samples: &[usize],
    trials: usize,
    seed: u64,
) -> Result<Vec<GaussianCell>> {
    let system = LinearSystem::new(dim)?;
    let cells = sweep(
        &gaussian_classes(dim),
        samples,
        trials,
        seed,
        |class, method, n, s| gaussian_trial(&system, class, method, n, s),
    )?;
    Ok(cells
        .into_iter()
        .map(|(class, method, n, errors)| GaussianCell {
            dim,
            class,
            method,
            n,
            errors,
        })
        .collect())
}

/// The Gaussian sweep's figure: value error against `log₁₀ n`, one curve per class and method.
pub fn gaussian_figure(cells: &[GaussianCell], title: &str) -> Result<Figure> {
    let curves = sweep_curves(
        cells,
        &["per-dimension", "shared"],
        |c| (c.class, c.method),
        |c| (c.n as f64).log10(),
        |c| c.errors.clone(),
    )?
    .into_iter()
    // An RMS error is never negative.
    .map(|c| c.bounded(0.0, f64::INFINITY))
    .collect::<Vec<_>>();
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

/// The `vaml_chain` figures (value error, greedy return) and table: 30 trials per cell.
pub(crate) fn make_vaml_chain(out: &Path) -> Result<Vec<PathBuf>> {
    let cells = chain_sweep(&PER_PAIR, 30, 1)?;
    Ok(vec![
        save_figure(
            out,
            "vaml_chain_value.svg",
            &chain_figure(
                &cells,
                "Value error on our 20-state chain (matched: tabular, mismatched: aggregated)",
                "(1/N) Σ |V̂ − V*|",
                |s| s.value_error,
            )?,
        )?,
        save_figure(
            out,
            "vaml_chain_return.svg",
            &chain_figure(
                &cells,
                "True return of the greedy policy on our 20-state chain",
                "J(π̂)",
                |s| s.greedy_return,
            )?,
        )?,
        save_text(out, "vaml_chain.md", &chain_table(&cells)?)?,
    ])
}

/// The `vaml_gaussian` figure (D = 10 across n) and table (also D = 2, 4, 20 at n = 200).
pub(crate) fn make_vaml_gaussian(out: &Path) -> Result<Vec<PathBuf>> {
    let mut cells = gaussian_sweep(10, &GAUSSIAN_SAMPLES, 30, 1)?;
    let figure = gaussian_figure(
        &cells,
        "Value error on our linear system, D = 10 (2 dimensions matter)",
    )?;
    for dim in [2, 4, 20] {
        cells.extend(gaussian_sweep(dim, &[200], 30, 1)?);
    }
    Ok(vec![
        save_figure(out, "vaml_gaussian.svg", &figure)?,
        save_text(out, "vaml_gaussian.md", &gaussian_table(&cells)?)?,
    ])
}
