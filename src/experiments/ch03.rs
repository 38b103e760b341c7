//! Chapter 3 experiments: the covariance of the natural gradient, the cost of the explicit solve
//! against conjugate gradient, and vanilla PG vs NPG vs TRPO.

use std::path::{Path, PathBuf};
use std::time::Instant;

use nalgebra::{DMatrix, DVector};
use rand::{Rng, SeedableRng};
use rand_distr::{Distribution, StandardNormal};
use rand_xoshiro::Xoshiro256PlusPlus;
use rayon::prelude::*;

use crate::env::{make, Env};
use crate::error::Result;
use crate::experiments::common::{reinforce_curve, save_figure, save_text};
use crate::nn::{orthogonal, Activation};
use crate::pg::estimators::{policy_gradient, Estimator};
use crate::pg::npg::{gauss_newton_fvp, mean_kl, natural_direction, Solver};
use crate::pg::reinforce::ReinforceConfig;
use crate::plot::{learning_curves, Curve, Figure};
use crate::policy::MlpPolicy;
use crate::rollout::{collect_episodes, EpisodeBatch};
use crate::stats::mean;

/// A fixed policy, batch and gradient estimate to take steps from: a linear-Gaussian policy on
/// Pendulum's observation (3 weights and `log σ`: 4 parameters, a full-rank Fisher) with random
/// weights, 20 episodes.
pub struct StepSetting {
    /// The policy at θ.
    pub policy: MlpPolicy,
    /// The batch drawn from it.
    pub batch: EpisodeBatch,
    /// The REINFORCE estimate `ĝ` (reward-to-go weights).
    pub grad: DVector<f64>,
    /// The Gauss-Newton Fisher at the batch's states, explicitly.
    pub fisher: DMatrix<f64>,
}

/// Builds the [`StepSetting`] from a seed.
pub fn step_setting(seed: u64) -> Result<StepSetting> {
    let mut env = make("pendulum")?;
    let mut policy = MlpPolicy::linear_gaussian(3, 1, -0.5)?;
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
    let theta = DVector::from_fn(policy.n_params(), |_, _| {
        let z: f64 = StandardNormal.sample(&mut rng);
        0.5 * z
    });
    policy.set_params(&theta)?;
    let mut seeds = Xoshiro256PlusPlus::seed_from_u64(seed + 1);
    let (batch, grad) = estimate(env.as_mut(), &policy, 20, &mut seeds, &mut rng)?;
    let fisher = crate::pg::npg::gauss_newton_fisher(&policy, &batch.obs_matrix());
    Ok(StepSetting {
        policy,
        batch,
        grad,
        fisher,
    })
}

/// A batch of `episodes` episodes of `policy` and its REINFORCE estimate `ĝ` (reward-to-go
/// weights, `γ = 1`, no baseline): the gradient both the covariance trials and the solve timings
/// step along.
fn estimate(
    env: &mut dyn Env,
    policy: &MlpPolicy,
    episodes: usize,
    seeds: &mut impl Rng,
    rng: &mut impl Rng,
) -> Result<(EpisodeBatch, DVector<f64>)> {
    let batch = collect_episodes(env, policy, episodes, seeds, rng)?;
    let grad = policy_gradient(Estimator::RewardToGo, policy, &batch, 1.0, None)?;
    Ok((batch, grad))
}

/// One reparameterization trial: how differently a step moves the policy when θ = Aφ.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CovarianceTrial {
    /// Condition number of `A`.
    pub condition: f64,
    /// Mean KL between the policies after a vanilla step in θ and in φ coordinates.
    pub vanilla_kl: f64,
    /// The same for natural steps.
    pub natural_kl: f64,
    /// Mean KL of the θ-coordinate natural step itself (its size, for scale).
    pub natural_step_kl: f64,
}

/// Takes the same kind of step in θ and in φ = A⁻¹θ coordinates and measures how far apart the
/// two resulting policies are (mean KL over the batch's states). In φ coordinates the gradient
/// is `Aᵀĝ` and the Fisher `AᵀFA`, so a vanilla step moves θ by `α AAᵀĝ` instead of `α ĝ`, while
/// a natural step moves it by `α A(AᵀFA)⁻¹Aᵀĝ = α F⁻¹ĝ` — the same.
///
/// `alpha_vanilla` and `alpha_natural` are the step sizes (chosen so that each step in θ
/// coordinates has the same KL size).
pub fn covariance_trial(
    setting: &StepSetting,
    a: &DMatrix<f64>,
    alpha_vanilla: f64,
    alpha_natural: f64,
) -> Result<CovarianceTrial> {
    let g = &setting.grad;
    let f = &setting.fisher;
    let theta = setting.policy.params();
    let obs = setting.batch.obs_matrix();
    let old = setting.policy.dists(&obs);
    let policy_at = |t: DVector<f64>| -> Result<MlpPolicy> {
        let mut p = setting.policy.clone();
        p.set_params(&t)?;
        Ok(p)
    };
    let kl_between = |x: &MlpPolicy, y: &MlpPolicy| mean_kl(&x.dists(&obs), y, &obs);

    let vanilla_theta = policy_at(&theta + g * alpha_vanilla)?;
    let vanilla_phi = policy_at(&theta + a * (a.transpose() * g) * alpha_vanilla)?;
    let solve = |m: &DMatrix<f64>, b: &DVector<f64>| {
        natural_direction(&|v| m * v, b, Solver::Cholesky, 0.0).map(|(x, _, _)| x)
    };
    let natural_theta = policy_at(&theta + solve(f, g)? * alpha_natural)?;
    let f_phi = a.transpose() * f * a;
    let x_phi = solve(&f_phi, &(a.transpose() * g))?;
    let natural_phi = policy_at(&theta + a * x_phi * alpha_natural)?;
    let sv = a.clone().svd(false, false).singular_values;
    Ok(CovarianceTrial {
        condition: sv.max() / sv.min(),
        vanilla_kl: kl_between(&vanilla_theta, &vanilla_phi),
        natural_kl: kl_between(&natural_theta, &natural_phi),
        natural_step_kl: mean_kl(&old, &natural_theta, &obs),
    })
}

/// A random invertible `d × d` matrix with condition number `condition`: `U diag(σ) Vᵀ` with Haar
/// `U, V` and singular values spread log-uniformly over `[1, condition]`.
pub fn random_reparameterization(d: usize, condition: f64, seed: u64) -> DMatrix<f64> {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
    let u = orthogonal(d, d, 1.0, &mut rng);
    let v = orthogonal(d, d, 1.0, &mut rng);
    let sigma = DVector::from_fn(d, |i, _| condition.powf(i as f64 / (d - 1).max(1) as f64));
    u * DMatrix::from_diagonal(&sigma) * v.transpose()
}

/// Trials over a range of condition numbers; both step sizes are chosen so that the step in θ
/// coordinates has a quadratic-model KL of 0.01 (`α = √(2·0.01 / sᵀFs)` for the step `s`).
pub fn covariance_trials(seed: u64) -> Result<Vec<CovarianceTrial>> {
    let setting = step_setting(seed)?;
    let f = &setting.fisher;
    let (x, _, _) = natural_direction(&|v| f * v, &setting.grad, Solver::Cholesky, 0.0)?;
    let kl_sized = |s: &DVector<f64>| (2.0 * 0.01 / s.dot(&(f * s))).sqrt();
    let (alpha_vanilla, alpha_natural) = (kl_sized(&setting.grad), kl_sized(&x));
    let d = setting.policy.n_params();
    let trials = [1.0, 2.0, 5.0, 10.0, 30.0, 100.0]
        .iter()
        .enumerate()
        .map(|(k, &c)| {
            let a = random_reparameterization(d, c, seed + 10 + k as u64);
            covariance_trial(&setting, &a, alpha_vanilla, alpha_natural)
        })
        .collect::<Result<Vec<_>>>()?;
    Ok(trials)
}

/// The covariance figure: log₁₀ of the KL between the two parameterizations' steps, vanilla vs
/// natural, against the condition number of `A`.
pub fn covariance_figure(trials: &[CovarianceTrial]) -> Result<Figure> {
    let x: Vec<f64> = trials.iter().map(|t| t.condition.log10()).collect();
    let floor = |v: f64| v.max(1e-18).log10();
    let vanilla = Curve::new(
        "vanilla gradient step",
        x.clone(),
        vec![trials.iter().map(|t| floor(t.vanilla_kl)).collect()],
    )?;
    let natural = Curve::new(
        "natural gradient step",
        x.clone(),
        vec![trials.iter().map(|t| floor(t.natural_kl)).collect()],
    )?;
    let size = Curve::new(
        "size of the step itself, KL(π_θ‖π_θ')",
        x,
        vec![trials.iter().map(|t| floor(t.natural_step_kl)).collect()],
    )?;
    learning_curves(
        "Same step, two parameterizations θ = Aφ: how far apart do the policies land?",
        "log₁₀ condition number of A",
        "log₁₀ mean KL between the two results",
        &[vanilla, natural, size],
    )
}

/// One timing of the explicit solve against conjugate gradient.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SolveTiming {
    /// Number of policy parameters d.
    pub d: usize,
    /// Seconds to form `F + λI` (d Fisher-vector products) and solve by Cholesky.
    pub explicit_s: f64,
    /// Seconds for 10 conjugate-gradient iterations.
    pub cg_s: f64,
    /// Relative difference of the two solutions.
    pub relative_gap: f64,
}

/// Times both solves for MLP policies of growing width on a CartPole batch (a benchmark: wall
/// time, not deterministic).
pub fn solve_timings(widths: &[usize]) -> Result<Vec<SolveTiming>> {
    let mut env = make("cartpole")?;
    widths
        .iter()
        .map(|&w| {
            let mut rng = Xoshiro256PlusPlus::seed_from_u64(w as u64);
            let policy = MlpPolicy::for_spaces(
                &env.observation_space(),
                &env.action_space(),
                &[w, w],
                Activation::Tanh,
                &mut rng,
            )?;
            let mut seeds = Xoshiro256PlusPlus::seed_from_u64(1);
            let (batch, grad) = estimate(env.as_mut(), &policy, 10, &mut seeds, &mut rng)?;
            let obs = batch.obs_matrix();
            let fvp = |v: &DVector<f64>| gauss_newton_fvp(&policy, &obs, v);
            let t = Instant::now();
            let (x_exp, _, _) = natural_direction(&fvp, &grad, Solver::Cholesky, 0.1)?;
            let explicit_s = t.elapsed().as_secs_f64();
            let t = Instant::now();
            let (x_cg, _, _) = natural_direction(
                &fvp,
                &grad,
                Solver::ConjugateGradient { iterations: 10 },
                0.1,
            )?;
            let cg_s = t.elapsed().as_secs_f64();
            Ok(SolveTiming {
                d: policy.n_params(),
                explicit_s,
                cg_s,
                relative_gap: (&x_exp - &x_cg).norm() / x_exp.norm(),
            })
        })
        .collect()
}

/// The cost figure from [`solve_timings`].
pub fn solve_timing_figure(timings: &[SolveTiming]) -> Result<Figure> {
    let x: Vec<f64> = timings.iter().map(|t| (t.d as f64).log10()).collect();
    let explicit = Curve::new(
        "form F, Cholesky solve",
        x.clone(),
        vec![timings.iter().map(|t| t.explicit_s.log10()).collect()],
    )?;
    let cg = Curve::new(
        "10 conjugate-gradient iterations",
        x,
        vec![timings.iter().map(|t| t.cg_s.log10()).collect()],
    )?;
    learning_curves(
        "Natural gradient direction: explicit solve vs conjugate gradient",
        "log₁₀ parameters d",
        "log₁₀ seconds",
        &[explicit, cg],
    )
}

/// Learning curves of several configurations (one per label), resampled on environment steps,
/// mean ± s.e. over `seeds` (seeds run in parallel; results do not depend on the thread count).
pub fn compare(
    configs: &[(String, ReinforceConfig)],
    seeds: &[u64],
    title: &str,
) -> Result<(Figure, Vec<Vec<f64>>)> {
    let mut finals = Vec::new();
    let curves = configs
        .iter()
        .map(|(label, base)| {
            let runs = seeds
                .par_iter()
                .map(|&seed| {
                    reinforce_curve(&ReinforceConfig {
                        seed,
                        ..base.clone()
                    })
                })
                .collect::<Result<Vec<_>>>()?;
            // The mean of the last five updates, summed from the last one back: the order the
            // published tables were computed in, so their bits stay.
            finals.push(
                runs.iter()
                    .map(|(_, y)| mean(&y.iter().rev().take(5).copied().collect::<Vec<_>>()))
                    .collect(),
            );
            Curve::resampled(label.clone(), &runs, 100)
        })
        .collect::<Result<Vec<_>>>()?;
    Ok((
        learning_curves(title, "environment steps", "mean episode return", &curves)?,
        finals,
    ))
}

/// Vanilla PG, NPG and TRPO on `env` with the chapter's settings and a budget of `env_steps`.
pub fn method_configs(env: &str, env_steps: usize) -> Vec<(String, ReinforceConfig)> {
    let budget = |c: ReinforceConfig| ReinforceConfig {
        iterations: usize::MAX,
        max_env_steps: Some(env_steps),
        ..c
    };
    vec![
        (
            "vanilla PG (Adam)".to_string(),
            budget(crate::presets::vanilla_pg(env)),
        ),
        (
            "NPG (KL-sized step)".to_string(),
            budget(crate::presets::npg(env)),
        ),
        (
            "TRPO".to_string(),
            budget(crate::presets::trpo_chapter3(env)),
        ),
    ]
}

/// A markdown table of final returns (mean of each run's last 5 updates), per method and seed.
pub fn finals_table(labels: &[String], finals: &[Vec<f64>], seeds: &[u64]) -> String {
    let mut t = String::from("| method |");
    for s in seeds {
        t.push_str(&format!(" seed {s} |"));
    }
    t.push_str(" mean |\n|---|");
    t.push_str(&"---:|".repeat(seeds.len() + 1));
    t.push('\n');
    for (label, f) in labels.iter().zip(finals) {
        t.push_str(&format!("| {label} |"));
        for v in f {
            t.push_str(&format!(" {v:.1} |"));
        }
        t.push_str(&format!(" {:.1} |\n", mean(f)));
    }
    t
}

/// The markdown table of the covariance trials: per condition number of `A`, the KL between the
/// two parameterizations' results for each kind of step, and the natural step's own KL size.
pub fn covariance_table(trials: &[CovarianceTrial]) -> String {
    let mut table = String::from(
        "| condition number of A | KL between vanilla results | KL between natural results | KL size of the natural step |\n|---:|---:|---:|---:|\n",
    );
    for t in trials {
        table.push_str(&format!(
            "| {:.1} | {:.3e} | {:.3e} | {:.3e} |\n",
            t.condition, t.vanilla_kl, t.natural_kl, t.natural_step_kl
        ));
    }
    table
}

/// The book's `npg_covariance` figure: vanilla vs natural steps under θ = Aφ for the setting of
/// seed 7 (`npg_covariance.svg`) and the [`covariance_table`] (`npg_covariance.md`).
pub fn make_npg_covariance(out: &Path) -> Result<Vec<PathBuf>> {
    let trials = covariance_trials(7)?;
    Ok(vec![
        save_figure(out, "npg_covariance.svg", &covariance_figure(&trials)?)?,
        save_text(out, "npg_covariance.md", &covariance_table(&trials))?,
    ])
}

/// The figure and table of [`compare`] over [`method_configs`] on `env`, seeds 1–5:
/// `methods_{env}.svg` and `methods_{env}.md`.
fn make_methods(out: &Path, env: &str, steps: usize, title: &str) -> Result<Vec<PathBuf>> {
    let seeds = [1, 2, 3, 4, 5];
    let configs = method_configs(env, steps);
    let (figure, finals) = compare(&configs, &seeds, title)?;
    let labels: Vec<String> = configs.iter().map(|(l, _)| l.clone()).collect();
    Ok(vec![
        save_figure(out, &format!("methods_{env}.svg"), &figure)?,
        save_text(
            out,
            &format!("methods_{env}.md"),
            &finals_table(&labels, &finals, &seeds),
        )?,
    ])
}

/// The book's `methods_cartpole` figure: vanilla PG vs NPG vs TRPO on CartPole-v1 at 250k steps.
pub fn make_methods_cartpole(out: &Path) -> Result<Vec<PathBuf>> {
    make_methods(
        out,
        "cartpole",
        250_000,
        "Vanilla PG vs NPG vs TRPO on CartPole-v1 (equal step budget)",
    )
}

/// The book's `methods_pendulum` figure: vanilla PG vs NPG vs TRPO on Pendulum-v1 at 200k steps.
pub fn make_methods_pendulum(out: &Path) -> Result<Vec<PathBuf>> {
    make_methods(
        out,
        "pendulum",
        200_000,
        "Vanilla PG vs NPG vs TRPO on Pendulum-v1 (equal step budget)",
    )
}
