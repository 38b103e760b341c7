//! Chapter 4 in training: GAE's λ swept in PPO on Pendulum-v1 (rl-zoo's settings), and PPO's
//! two objectives — the clipped surrogate and the adaptive KL penalty — on the same seeds.
//!
//! Curves and tables give the mean ± standard error over seeds (`s/√n`, sample standard
//! deviation), so two arms whose bands do not overlap differ by more than two standard errors.

use std::path::{Path, PathBuf};

use super::{train_arms, Ablation};
use crate::error::Result;
use crate::experiments::common::{save_figure, save_text};
use crate::pg::ppo::{PolicyObjective, PpoConfig, PpoRun};
use crate::plot::{learning_curves, Curve, Figure};
use crate::stats::{mean_se, median};

/// The λ grid of the training sweep.
pub const SWEEP_LAMBDAS: [f64; 5] = [0.0, 0.5, 0.9, 0.95, 1.0];

/// The seeds of every arm.
pub const SEEDS: [u64; 5] = [1, 2, 3, 4, 5];

/// Points each learning curve is resampled onto.
const CURVE_POINTS: usize = 60;

/// The λ sweep's arms: `config` with `gae_lambda` set to each of `lambdas`, labelled "λ = …".
pub fn lambda_arms(config: &PpoConfig, lambdas: &[f64]) -> Vec<(String, PpoConfig)> {
    lambdas
        .iter()
        .map(|&gae_lambda| {
            let arm = PpoConfig {
                gae_lambda,
                ..config.clone()
            };
            (format!("λ = {gae_lambda}"), arm)
        })
        .collect()
}

/// The comparison's arms: `config` with the clipped objective, and with the adaptive KL penalty
/// (its `kl_target` and `kl_beta0`), everything else equal.
pub fn objective_arms(config: &PpoConfig) -> Vec<(String, PpoConfig)> {
    let with = |objective| PpoConfig {
        objective,
        ..config.clone()
    };
    vec![
        (
            format!("clipped, ε = {}", config.clip_coef),
            with(PolicyObjective::Clipped),
        ),
        (
            format!("adaptive KL, d_targ = {}", config.kl_target),
            with(PolicyObjective::AdaptiveKl),
        ),
    ]
}

/// Learning curves of every arm (episode return against environment steps, resampled onto
/// shared points), mean ± standard error over seeds.
pub fn return_curves(arms: &Ablation, title: &str) -> Result<Figure> {
    let curves = arms
        .labels
        .iter()
        .zip(&arms.runs)
        .map(|(label, runs)| {
            let points: Vec<(Vec<f64>, Vec<f64>)> = runs.iter().map(PpoRun::curve).collect();
            Curve::resampled(label.clone(), &points, CURVE_POINTS)
        })
        .collect::<Result<Vec<_>>>()?;
    learning_curves(title, "environment steps", "mean episode return", &curves)
}

/// A markdown table: each arm's final return ([`PpoRun::final_return`]) per seed, their mean ±
/// standard error and median.
pub fn finals_table(arms: &Ablation) -> String {
    let seeds: Vec<String> = arms.seeds.iter().map(|s| format!("seed {s}")).collect();
    let mut t = format!(
        "| arm | {} | mean ± s.e. | median |\n|---|{}---:|---:|\n",
        seeds.join(" | "),
        "---:|".repeat(seeds.len())
    );
    for (label, runs) in arms.labels.iter().zip(&arms.runs) {
        let finals: Vec<f64> = runs.iter().map(PpoRun::final_return).collect();
        let cells: Vec<String> = finals.iter().map(|f| format!("{f:.1}")).collect();
        let (m, se) = mean_se(&finals);
        t.push_str(&format!(
            "| {label} | {} | {m:.1} ± {se:.1} | {:.1} |\n",
            cells.join(" | "),
            median(&finals)
        ));
    }
    t
}

/// What the KL of one run's updates did: `d` of every update, and the fractions of updates
/// inside the band `[d_targ/1.5, 1.5 d_targ]` and above it.
#[derive(Debug, Clone, PartialEq)]
pub struct KlTrace {
    /// `d`, the mean `KL(π_old ‖ π_θ)` over the batch after each update.
    pub kl: Vec<f64>,
    /// β of each update (NaN for the clipped objective).
    pub beta: Vec<f64>,
    /// Fraction of updates with `d_targ/1.5 ≤ d ≤ 1.5 d_targ`.
    pub in_band: f64,
    /// Fraction with `d > 1.5 d_targ`.
    pub above: f64,
}

/// The [`KlTrace`] of `run` against the target `target`.
pub fn kl_trace(run: &PpoRun, target: f64) -> KlTrace {
    let kl: Vec<f64> = run.logs.iter().map(|l| l.kl).collect();
    let n = kl.len().max(1) as f64;
    let count = |f: &dyn Fn(f64) -> bool| kl.iter().filter(|&&d| f(d)).count() as f64 / n;
    KlTrace {
        in_band: count(&|d| d >= target / 1.5 && d <= 1.5 * target),
        above: count(&|d| d > 1.5 * target),
        beta: run.logs.iter().map(|l| l.kl_beta).collect(),
        kl,
    }
}

/// The header of [`kl_rows`]' table.
pub const KL_TABLE_HEADER: &str = "| task, arm | seed | updates in [d_targ/1.5, 1.5 d_targ] | \
    above 1.5 d_targ | median d | β min | β max |\n|---|---:|---:|---:|---:|---:|---:|\n";

/// Markdown rows of the KL per arm and seed of `task`: the fraction of updates whose `d` fell
/// in the band `[d_targ/1.5, 1.5 d_targ]` and above it, the median `d`, and β's range over the
/// run (under [`KL_TABLE_HEADER`]).
pub fn kl_rows(arms: &Ablation, target: f64, task: &str) -> String {
    let mut t = String::new();
    for (label, runs) in arms.labels.iter().zip(&arms.runs) {
        for (seed, run) in arms.seeds.iter().zip(runs) {
            let tr = kl_trace(run, target);
            let betas: Vec<f64> = tr.beta.iter().copied().filter(|b| b.is_finite()).collect();
            let (lo, hi) = if betas.is_empty() {
                ("—".to_string(), "—".to_string())
            } else {
                let lo = betas.iter().copied().fold(f64::INFINITY, f64::min);
                let hi = betas.iter().copied().fold(f64::NEG_INFINITY, f64::max);
                (format!("{lo:.3e}"), format!("{hi:.3e}"))
            };
            t.push_str(&format!(
                "| {task}, {label} | {seed} | {:.0}% | {:.0}% | {:.4} | {lo} | {hi} |\n",
                100.0 * tr.in_band,
                100.0 * tr.above,
                median(&tr.kl),
            ));
        }
    }
    t
}

/// The measured KL `d` per update, mean ± standard error over seeds for each arm, with the
/// band `[d_targ/1.5, 1.5 d_targ]` the adaptive rule steers towards drawn as two lines.
pub fn kl_figure(arms: &Ablation, target: f64, title: &str) -> Result<Figure> {
    let updates = arms.runs[0][0].logs.len();
    let x: Vec<f64> = (0..updates).map(|i| i as f64).collect();
    let mut curves = arms
        .labels
        .iter()
        .zip(&arms.runs)
        .map(|(label, runs)| {
            let kl = runs.iter().map(|r| kl_trace(r, target).kl).collect();
            // A KL is never negative: the band stops at 0.
            Ok(Curve::new(label.clone(), x.clone(), kl)?.bounded(0.0, f64::INFINITY))
        })
        .collect::<Result<Vec<_>>>()?;
    for (label, level) in [("1.5 d_targ", 1.5 * target), ("d_targ / 1.5", target / 1.5)] {
        curves.push(Curve::new(label, x.clone(), vec![vec![level; updates]])?);
    }
    learning_curves(
        title,
        "update",
        "d = mean KL(π_old ‖ π_θ) after the update",
        &curves,
    )
}

/// log₂ β per update of every seed of the adaptive-KL arm `runs`, one line each.
pub fn beta_figure(runs: &[PpoRun], seeds: &[u64], title: &str) -> Result<Figure> {
    let curves = runs
        .iter()
        .zip(seeds)
        .map(|(run, seed)| {
            let x = (0..run.logs.len()).map(|i| i as f64).collect();
            let y = run.logs.iter().map(|l| l.kl_beta.log2()).collect();
            Curve::new(format!("seed {seed}"), x, vec![y])
        })
        .collect::<Result<Vec<_>>>()?;
    learning_curves(title, "update", "log₂ β", &curves)
}

/// The book's `ppo_lambda_pendulum` figure: PPO with rl-zoo's Pendulum-v1 settings
/// ([`PpoConfig::pendulum`], 100k steps) for every λ of [`SWEEP_LAMBDAS`] on [`SEEDS`]:
/// learning curves (`ppo_lambda_pendulum.svg`) and final returns (`ppo_lambda_pendulum.md`).
pub fn make_ppo_lambda_pendulum(out: &Path) -> Result<Vec<PathBuf>> {
    let arms = train_arms(lambda_arms(&PpoConfig::pendulum(), &SWEEP_LAMBDAS), &SEEDS)?;
    let figure = return_curves(
        &arms,
        "PPO on Pendulum-v1 (rl-zoo settings) across GAE's λ, 5 seeds",
    )?;
    Ok(vec![
        save_figure(out, "ppo_lambda_pendulum.svg", &figure)?,
        save_text(out, "ppo_lambda_pendulum.md", &finals_table(&arms))?,
    ])
}

/// The book's `ppo_kl_penalty` figure: the clipped and the adaptive-KL objectives on
/// [`SEEDS`], on Pendulum-v1 (rl-zoo settings, 100k steps) and CartPole-v1 (CleanRL's
/// configuration, 500k steps): learning curves (`ppo_kl_penalty_{pendulum,cartpole}.svg`), the
/// measured KL per update and β per update on Pendulum (`ppo_kl_penalty_kl.svg`,
/// `ppo_kl_penalty_beta.svg`), and the tables of final returns and KL (`ppo_kl_penalty.md`).
pub fn make_ppo_kl_penalty(out: &Path) -> Result<Vec<PathBuf>> {
    let pendulum = PpoConfig::pendulum();
    let target = pendulum.kl_target;
    let p = train_arms(objective_arms(&pendulum), &SEEDS)?;
    let c = train_arms(objective_arms(&PpoConfig::default()), &SEEDS)?;
    let tables = format!(
        "**Pendulum-v1**, final return (mean of the last five updates' episode returns)\n\n{}\n\
         **CartPole-v1**, final return\n\n{}\n\
         **The measured KL d per update** (d_targ = {target})\n\n{KL_TABLE_HEADER}{}{}",
        finals_table(&p),
        finals_table(&c),
        kl_rows(&p, target, "Pendulum"),
        kl_rows(&c, target, "CartPole"),
    );
    Ok(vec![
        save_figure(
            out,
            "ppo_kl_penalty_pendulum.svg",
            &return_curves(
                &p,
                "PPO's two objectives on Pendulum-v1 (rl-zoo settings), 5 seeds",
            )?,
        )?,
        save_figure(
            out,
            "ppo_kl_penalty_cartpole.svg",
            &return_curves(&c, "PPO's two objectives on CartPole-v1 (CleanRL), 5 seeds")?,
        )?,
        save_figure(
            out,
            "ppo_kl_penalty_kl.svg",
            &kl_figure(
                &p,
                target,
                "How far each update moved the policy, Pendulum-v1",
            )?,
        )?,
        save_figure(
            out,
            "ppo_kl_penalty_beta.svg",
            &beta_figure(
                &p.runs[1],
                &p.seeds,
                "The adaptive penalty's β per update, Pendulum-v1",
            )?,
        )?,
        save_text(out, "ppo_kl_penalty.md", &tables)?,
    ])
}
