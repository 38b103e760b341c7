//! Chapter 4 experiments: GAE's bias–variance trade across λ on a finite MDP where the exact
//! gradient is known, and the "implementation matters" ablation of PPO's code-level details;
//! [`training`] has GAE's λ swept in training and PPO's two objectives compared.

pub mod training;

use std::path::{Path, PathBuf};

use nalgebra::DVector;
use rand::SeedableRng;
use rand_distr::{Distribution, StandardNormal};
use rand_xoshiro::Xoshiro256PlusPlus;
use rayon::prelude::*;

use crate::env::tabular::Featurized;
use crate::env::TimeLimit;
use crate::error::Result;
use crate::exact::policy_evaluation;
use crate::experiments::common::{
    random_layered_mdp, random_tabular_policy, save_figure, save_text, summarize,
};
use crate::pg::estimators::{gradient_from_weights, Estimator};
use crate::pg::exact_gradient::{policy_gradient_exact, policy_table};
use crate::pg::gae::episode_advantages;
use crate::pg::ppo::{train, PpoConfig, PpoRun};
use crate::plot::{learning_curves, Curve, Figure};
use crate::rollout::{collect_episodes, EpisodeBatch};
use crate::stats::{mean, median, std_population};

/// The λ grid of the bias–variance figure.
pub const LAMBDAS: [f64; 11] = [0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0];

/// The sampling distribution of the GAE(γ, λ) policy gradient at one λ.
#[derive(Debug, Clone, PartialEq)]
pub struct LambdaPoint {
    /// GAE's λ.
    pub lambda: f64,
    /// `‖E ĝ − ∇J‖` (the mean over batches against the exact gradient).
    pub bias: f64,
    /// `√(tr Cov ĝ / B)`: what `bias` would be from sampling noise alone for an unbiased
    /// estimator with `B` batches.
    pub noise_floor: f64,
    /// The largest `|E ĝ_k − ∇J_k| / se_k` over coordinates.
    pub max_z: f64,
    /// `tr Cov ĝ`.
    pub total_variance: f64,
    /// Its standard error.
    pub total_variance_se: f64,
}

/// The GAE measurement: one row of [`LambdaPoint`]s per value function.
#[derive(Debug, Clone, PartialEq)]
pub struct GaeMeasurement {
    /// The exact `∇J(θ)`.
    pub exact_gradient: DVector<f64>,
    /// The standard deviation of the error added to `V^π` for the imperfect critic.
    pub value_noise: f64,
    /// With the exact `V^π`: every λ is unbiased.
    pub exact_value: Vec<LambdaPoint>,
    /// With `V̂ = V^π + ε`, `ε(s) ~ N(0, value_noise²)` fixed per state.
    pub noisy_value: Vec<LambdaPoint>,
}

/// The state an observation of a one-hot featurized MDP stands for.
fn state_of(obs: &[f64]) -> usize {
    obs.iter()
        .position(|&x| x == 1.0)
        .expect("a one-hot observation has a 1")
}

/// The GAE(γ, λ) estimate of the discounted-objective gradient on one batch,
/// `(1/N) Σ_i Σ_t γᵗ Â_t ∇log π(a_t|s_t)` with `V` read from the table `v`.
pub fn gae_gradient(
    policy: &crate::policy::MlpPolicy,
    batch: &EpisodeBatch,
    v: &[f64],
    gamma: f64,
    lambda: f64,
) -> DVector<f64> {
    let weights: Vec<f64> = batch
        .trajectories
        .iter()
        .flat_map(|traj| {
            let values: Vec<f64> = traj.obs.iter().map(|o| v[state_of(o)]).collect();
            // Every episode of the layered MDP terminates: no bootstrap.
            episode_advantages(&traj.rewards, &values, 0.0, gamma, lambda)
                .into_iter()
                .enumerate()
                .map(move |(t, a)| gamma.powi(t as i32) * a)
        })
        .collect();
    gradient_from_weights(policy, batch, &weights)
}

/// Measures GAE's policy gradient across [`LAMBDAS`] on chapter 2's random layered MDP with 10
/// layers (so that advantages look up to 10 steps ahead), at a fixed random tabular policy,
/// with the exact `V^π` and with `V^π + ε`; `batches` batches of `episodes_per_batch` episodes,
/// the same batches for every λ and both critics.
pub fn measure_gae(
    batches: usize,
    episodes_per_batch: usize,
    value_noise: f64,
) -> Result<GaeMeasurement> {
    let env = Featurized::one_hot(random_layered_mdp(10, 3, 3, 0.0, 7));
    let policy = random_tabular_policy(&env, 8)?;
    let (_, exact_gradient) = policy_gradient_exact(&policy, &env)?;
    let gamma = env.mdp().gamma();
    let v_exact: Vec<f64> = policy_evaluation(env.mdp(), &policy_table(&policy, &env)?)?
        .iter()
        .copied()
        .collect();
    let mut noise_rng = Xoshiro256PlusPlus::seed_from_u64(41);
    let v_noisy: Vec<f64> = v_exact
        .iter()
        .enumerate()
        .map(|(s, v)| {
            let e: f64 = StandardNormal.sample(&mut noise_rng);
            if env.mdp().is_terminal(s) {
                0.0
            } else {
                v + value_noise * e
            }
        })
        .collect();
    let mut limited = TimeLimit::new(env, 400)?;
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(42);
    let mut seeds = Xoshiro256PlusPlus::seed_from_u64(43);
    let mut samples = vec![vec![Vec::with_capacity(batches); LAMBDAS.len()]; 2];
    for _ in 0..batches {
        let batch = collect_episodes(
            &mut limited,
            &policy,
            episodes_per_batch,
            &mut seeds,
            &mut rng,
        )?;
        for (k, v) in [&v_exact, &v_noisy].iter().enumerate() {
            for (j, &lambda) in LAMBDAS.iter().enumerate() {
                samples[k][j].push(gae_gradient(&policy, &batch, v, gamma, lambda));
            }
        }
    }
    let points = |per_lambda: &[Vec<DVector<f64>>]| -> Vec<LambdaPoint> {
        LAMBDAS
            .iter()
            .zip(per_lambda)
            .map(|(&lambda, s)| {
                let stats = summarize(Estimator::Advantage, s, &exact_gradient);
                LambdaPoint {
                    lambda,
                    bias: (&stats.mean - &exact_gradient).norm(),
                    noise_floor: (stats.total_variance / s.len() as f64).sqrt(),
                    max_z: stats.max_z(&exact_gradient),
                    total_variance: stats.total_variance,
                    total_variance_se: stats.total_variance_se,
                }
            })
            .collect()
    };
    Ok(GaeMeasurement {
        exact_value: points(&samples[0]),
        noisy_value: points(&samples[1]),
        exact_gradient,
        value_noise,
    })
}

/// The two panels of the GAE figure: bias and total variance against λ, for both critics.
pub fn gae_figures(m: &GaeMeasurement) -> Result<(Figure, Figure)> {
    let x: Vec<f64> = LAMBDAS.to_vec();
    let series = |f: &dyn Fn(&LambdaPoint) -> f64| {
        let exact: Vec<f64> = m.exact_value.iter().map(f).collect();
        let noisy: Vec<f64> = m.noisy_value.iter().map(f).collect();
        (exact, noisy)
    };
    let line = |label: &str, y: Vec<f64>| Curve::new(label, x.clone(), vec![y]);
    let noisy_label = format!("V̂ = V^π + ε, σ = {}", m.value_noise);
    let (be, bn) = series(&|p| p.bias);
    let (fe, _) = series(&|p| p.noise_floor);
    let bias = learning_curves(
        "Bias of the GAE(γ, λ) gradient, ‖E ĝ − ∇J‖",
        "λ",
        "‖E ĝ − ∇J‖",
        &[
            line("exact V^π", be)?,
            line(&noisy_label, bn)?,
            line("sampling-noise floor √(tr Cov / B)", fe)?,
        ],
    )?;
    let (ve, vn) = series(&|p| p.total_variance);
    let variance = learning_curves(
        "Variance of the GAE(γ, λ) gradient, tr Cov ĝ",
        "λ",
        "tr Cov ĝ",
        &[line("exact V^π", ve)?, line(&noisy_label, vn)?],
    )?;
    Ok((bias, variance))
}

/// A markdown table of the measurement.
pub fn gae_table(m: &GaeMeasurement) -> String {
    let mut t = String::from(
        "| λ | bias, exact V | max \\|z\\|, exact V | bias, noisy V | max \\|z\\|, noisy V | noise floor | tr Cov, exact V | tr Cov, noisy V |\n\
         |---:|---:|---:|---:|---:|---:|---:|---:|\n",
    );
    for (e, n) in m.exact_value.iter().zip(&m.noisy_value) {
        t.push_str(&format!(
            "| {:.1} | {:.4} | {:.2} | {:.4} | {:.2} | {:.4} | {:.3} ± {:.3} | {:.3} ± {:.3} |\n",
            e.lambda,
            e.bias,
            e.max_z,
            n.bias,
            n.max_z,
            e.noise_floor,
            e.total_variance,
            e.total_variance_se,
            n.total_variance,
            n.total_variance_se
        ));
    }
    t
}

/// A switch that flips one code-level detail of a configuration.
pub type Flip = fn(&mut PpoConfig);

/// The code-level details of the ablation, each as a name and a switch that flips it.
pub const DETAILS: &[(&str, Flip)] = &[
    ("advantage normalization", |c| c.norm_adv = !c.norm_adv),
    ("value clipping", |c| c.clip_vloss = !c.clip_vloss),
    ("observation normalization", |c| c.norm_obs = !c.norm_obs),
    ("LR annealing", |c| c.anneal_lr = !c.anneal_lr),
    ("gradient clipping", |c| {
        c.max_grad_norm = match c.max_grad_norm {
            Some(_) => None,
            None => Some(0.5),
        }
    }),
    ("orthogonal init", |c| c.ortho_init = !c.ortho_init),
];

fn detail_on(c: &PpoConfig, detail: &str) -> bool {
    match detail {
        "advantage normalization" => c.norm_adv,
        "value clipping" => c.clip_vloss,
        "observation normalization" => c.norm_obs,
        "LR annealing" => c.anneal_lr,
        "gradient clipping" => c.max_grad_norm.is_some(),
        "orthogonal init" => c.ortho_init,
        other => unreachable!("unknown detail {other}"),
    }
}

/// The ablation's arms for a reference configuration: the reference itself, then each detail
/// flipped in turn — switched off where the reference uses it ("− value clipping"), switched
/// on where it does not ("+ observation normalization").
pub fn ablation_arms(reference: &PpoConfig) -> Vec<(String, PpoConfig)> {
    let mut arms = vec![("reference".to_string(), reference.clone())];
    for (name, flip) in DETAILS {
        let sign = if detail_on(reference, name) {
            "−"
        } else {
            "+"
        };
        let mut c = reference.clone();
        flip(&mut c);
        arms.push((format!("{sign} {name}"), c));
    }
    arms
}

/// Runs of several arms on the same seeds (the ablation's, or any [`train_arms`]'): one run
/// per arm and seed.
pub struct Ablation {
    /// Arm labels, in order.
    pub labels: Vec<String>,
    /// `runs[arm][seed]`.
    pub runs: Vec<Vec<PpoRun>>,
    /// The seeds.
    pub seeds: Vec<u64>,
}

/// Trains every arm of [`ablation_arms`] on every seed ([`train_arms`]).
pub fn ablation(reference: &PpoConfig, seeds: &[u64]) -> Result<Ablation> {
    train_arms(ablation_arms(reference), seeds)
}

/// Trains every labelled configuration ("arm") on every seed, each run with its arm's settings
/// and the seed, in parallel over runs and collected in order (the result does not depend on
/// the thread count).
pub fn train_arms(arms: Vec<(String, PpoConfig)>, seeds: &[u64]) -> Result<Ablation> {
    let jobs: Vec<(usize, u64)> = (0..arms.len())
        .flat_map(|a| seeds.iter().map(move |&s| (a, s)))
        .collect();
    let mut flat = jobs
        .par_iter()
        .map(|&(a, seed)| {
            train(
                &PpoConfig {
                    seed,
                    ..arms[a].1.clone()
                },
                &mut |_| {},
            )
        })
        .collect::<Result<Vec<PpoRun>>>()?
        .into_iter();
    let runs = arms
        .iter()
        .map(|_| flat.by_ref().take(seeds.len()).collect())
        .collect();
    Ok(Ablation {
        labels: arms.into_iter().map(|(l, _)| l).collect(),
        runs,
        seeds: seeds.to_vec(),
    })
}

/// Learning curves of every arm, mean ± standard error over seeds.
pub fn ablation_figure(ablation: &Ablation, title: &str) -> Result<Figure> {
    let curves = ablation
        .labels
        .iter()
        .zip(&ablation.runs)
        .map(|(label, runs)| {
            let points: Vec<(Vec<f64>, Vec<f64>)> = runs.iter().map(PpoRun::curve).collect();
            Curve::resampled(label.clone(), &points, 60)
        })
        .collect::<Result<Vec<_>>>()?;
    learning_curves(title, "environment steps", "mean episode return", &curves)
}

/// A markdown table: each arm's final return per seed, their mean ± std (population) and median.
pub fn ablation_table(ablation: &Ablation) -> String {
    let seeds: Vec<String> = ablation.seeds.iter().map(|s| format!("seed {s}")).collect();
    let mut t = format!(
        "| arm | {} | mean ± std | median |\n|---|{}---:|---:|\n",
        seeds.join(" | "),
        "---:|".repeat(seeds.len())
    );
    for (label, runs) in ablation.labels.iter().zip(&ablation.runs) {
        let finals: Vec<f64> = runs.iter().map(PpoRun::final_return).collect();
        let cells: Vec<String> = finals.iter().map(|f| format!("{f:.1}")).collect();
        t.push_str(&format!(
            "| {label} | {} | {:.1} ± {:.1} | {:.1} |\n",
            cells.join(" | "),
            mean(&finals),
            std_population(&finals),
            median(&finals)
        ));
    }
    t
}

/// The book's `gae_lambda` figures: bias (`gae_lambda_bias.svg`) and variance
/// (`gae_lambda_variance.svg`) across [`LAMBDAS`], 2000 batches of 10 episodes, critic noise
/// σ = 0.5, and the [`gae_table`] (`gae_lambda.md`).
pub fn make_gae_lambda(out: &Path) -> Result<Vec<PathBuf>> {
    let m = measure_gae(2000, 10, 0.5)?;
    let (bias, variance) = gae_figures(&m)?;
    Ok(vec![
        save_figure(out, "gae_lambda_bias.svg", &bias)?,
        save_figure(out, "gae_lambda_variance.svg", &variance)?,
        save_text(out, "gae_lambda.md", &gae_table(&m))?,
    ])
}

/// The [`ablation`] of `reference` over seeds 1–5: its figure (`{name}.svg`) and table
/// (`{name}.md`).
fn make_ablation(
    out: &Path,
    name: &str,
    reference: &PpoConfig,
    title: &str,
) -> Result<Vec<PathBuf>> {
    let ablation = ablation(reference, &[1, 2, 3, 4, 5])?;
    Ok(vec![
        save_figure(
            out,
            &format!("{name}.svg"),
            &ablation_figure(&ablation, title)?,
        )?,
        save_text(out, &format!("{name}.md"), &ablation_table(&ablation))?,
    ])
}

/// The book's `ppo_ablation_cartpole` figure: the ablation of CleanRL's CartPole configuration
/// ([`PpoConfig::default`]).
pub fn make_ppo_ablation_cartpole(out: &Path) -> Result<Vec<PathBuf>> {
    make_ablation(
        out,
        "ppo_ablation_cartpole",
        &PpoConfig::default(),
        "PPO on CartPole-v1: one code-level detail flipped at a time",
    )
}

/// The book's `ppo_ablation_pendulum` figure: the ablation of rl-zoo's Pendulum settings
/// ([`PpoConfig::pendulum`]).
pub fn make_ppo_ablation_pendulum(out: &Path) -> Result<Vec<PathBuf>> {
    make_ablation(
        out,
        "ppo_ablation_pendulum",
        &PpoConfig::pendulum(),
        "PPO on Pendulum-v1: one code-level detail flipped at a time",
    )
}
