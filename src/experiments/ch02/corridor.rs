//! Sutton & Barto's short corridor (Example 13.1): its exact value curve, and REINFORCE with and
//! without a baseline at the step sizes of their Figures 13.1 and 13.2.

use std::path::{Path, PathBuf};

use nalgebra::DVector;

use crate::env::make;
use crate::env::tabular::short_corridor_value;
use crate::error::Result;
use crate::experiments::common::{save_figure, save_text, seeded_runs};
use crate::optim::OptimizerKind;
use crate::pg::estimators::Estimator;
use crate::pg::reinforce::{Reinforce, ReinforceConfig};
use crate::plot::{learning_curves, Curve, Figure};
use crate::policy::MlpPolicy;
use crate::stats::{mean, mean_se};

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

/// The baseline learner's full-batch steps on each episode's mean squared error, in the figures:
/// ten stand in for Sutton & Barto's one step per time step.
pub const CORRIDOR_VALUE_ITERATIONS: usize = 10;

/// The return of every episode of `runs` independent runs of `episodes` episodes each (run `r`
/// seeded with [`run_seed`](crate::experiments::common::run_seed)`(seed, r)`, in parallel without
/// the thread count changing a bit), the baseline fitted with [`CORRIDOR_VALUE_ITERATIONS`] steps.
pub fn corridor_runs(
    learner: CorridorLearner,
    runs: usize,
    episodes: usize,
    seed: u64,
) -> Result<Vec<Vec<f64>>> {
    corridor_runs_with(learner, runs, episodes, seed, CORRIDOR_VALUE_ITERATIONS)
}

/// [`corridor_runs`] with the baseline fitted by `value_iterations` full-batch steps per episode
/// (at least 1; without a baseline it is unused).
pub fn corridor_runs_with(
    learner: CorridorLearner,
    runs: usize,
    episodes: usize,
    seed: u64,
    value_iterations: usize,
) -> Result<Vec<Vec<f64>>> {
    crate::error::check_at_least("value_iterations", value_iterations, 1)?;
    seeded_runs(runs, seed, |run_seed| {
        let config = ReinforceConfig {
            env: "short-corridor".into(),
            seed: run_seed,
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
            value_iterations,
            ..ReinforceConfig::default()
        };
        let mut agent =
            Reinforce::with_policy(&config, make("short-corridor")?, corridor_initial_policy()?)?;
        let mut returns = Vec::with_capacity(episodes);
        while !agent.is_done() {
            returns.push(agent.update()?.mean_return);
        }
        Ok(returns)
    })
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

/// Learning curves of several corridor learners (mean return per episode over runs, ± s.e.), with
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
            .map(|r| r.chunks(block).map(mean).take(xs.len()).collect())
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
            let means: Vec<f64> = runs.iter().map(|r| mean(&r[a..b.min(r.len())])).collect();
            let (m, se) = mean_se(&means);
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

/// The book's `short_corridor` figures: the value curve (`short_corridor_value.svg`), Figures
/// 13.1 (`short_corridor_reinforce.svg`) and 13.2 (`short_corridor_baseline.svg`) from 100 runs ×
/// 1000 episodes, and the table of both (`short_corridor.md`).
pub fn make_short_corridor(out: &Path) -> Result<Vec<PathBuf>> {
    let fig_13_1: Vec<_> = FIGURE_13_1
        .iter()
        .map(|l| Ok((*l, corridor_runs(*l, 100, 1000, 1)?)))
        .collect::<Result<_>>()?;
    let fig_13_2: Vec<_> = FIGURE_13_2
        .iter()
        .map(|l| Ok((*l, corridor_runs(*l, 100, 1000, 1)?)))
        .collect::<Result<_>>()?;
    let table = corridor_table(fig_13_1.iter().chain(&fig_13_2[1..]));
    Ok(vec![
        save_figure(out, "short_corridor_value.svg", &corridor_value_figure()?)?,
        save_figure(
            out,
            "short_corridor_reinforce.svg",
            &corridor_figure("REINFORCE on the short corridor (S&B Fig. 13.1)", &fig_13_1)?,
        )?,
        save_figure(
            out,
            "short_corridor_baseline.svg",
            &corridor_figure("REINFORCE with baseline (S&B Fig. 13.2)", &fig_13_2)?,
        )?,
        save_text(out, "short_corridor.md", &table)?,
    ])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_baseline_fit_steps_are_a_parameter() {
        let learner = CorridorLearner {
            alpha: 2f64.powi(-9),
            baseline_alpha: Some(2f64.powi(-6)),
        };
        let default = corridor_runs(learner, 2, 20, 1).unwrap();
        let same = corridor_runs_with(learner, 2, 20, 1, CORRIDOR_VALUE_ITERATIONS).unwrap();
        assert_eq!(same, default);
        assert_ne!(corridor_runs_with(learner, 2, 20, 1, 1).unwrap(), default);
        let err = corridor_runs_with(learner, 2, 20, 1, 0)
            .unwrap_err()
            .to_string();
        assert!(err.contains("value_iterations"), "{err}");
    }
}
