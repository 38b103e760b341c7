//! Chapter 5, part two: Dyna with a learned continuous model on the pendulums — TRPO planning
//! in a linear, an MLP or the true model against model-free TRPO at equal real samples, and the
//! distribution mismatch of the learned models (k-step errors, states after k model steps).

use std::path::{Path, PathBuf};

use rayon::prelude::*;

use crate::env::Env;
use crate::error::Result;
use crate::experiments::common::{save_figure, save_text};
use crate::mbrl::dyna_continuous::{
    train as train_continuous_dyna, ContinuousDynaConfig, DynaModel,
};
use crate::mbrl::env_model::{
    fit_model, k_step_errors, known_reward, record_transitions, MlpModelConfig, ModelClass,
    ModelEnv, RewardSource, Transitions, World,
};
use crate::pg::reinforce::Reinforce;
use crate::plot::{learning_curves, Curve, Figure};
use crate::rollout::{evaluate, run_episode, PolicyActor, States};
use crate::stats::{mean, mean_se};

/// The learners compared at equal real samples, in the figure's order.
pub const DYNA_METHODS: [(&str, Option<DynaModel>); 4] = [
    ("model-free TRPO", None),
    (
        "Dyna, linear model",
        Some(DynaModel::Learned(ModelClass::Linear)),
    ),
    ("Dyna, MLP model", Some(DynaModel::Learned(ModelClass::Mlp))),
    ("Dyna, true simulator", Some(DynaModel::True)),
];

/// One learner's run: real steps and mean real return at each logged point, the final policy's
/// evaluation, and the imagined steps it planned with.
#[derive(Debug, Clone, PartialEq)]
pub struct DynaPgRun {
    /// Real env steps at each log point.
    pub real_steps: Vec<f64>,
    /// Mean return of the real episodes played there.
    pub returns: Vec<f64>,
    /// Real episodes behind each logged return (10 per model-free TRPO update, 2 per Dyna
    /// iteration).
    pub episodes_per_log: usize,
    /// Mean return of [`DYNA_EVAL_EPISODES`] real episodes of the final (stochastic) policy,
    /// not counted in the budget.
    pub final_return: f64,
    /// The standard error of `final_return` (sample std of the episode returns over
    /// `√`[`DYNA_EVAL_EPISODES`]).
    pub final_se: f64,
    /// Imagined env steps (0 for the model-free learner).
    pub imagined_steps: usize,
}

/// Episodes of the final evaluation.
pub const DYNA_EVAL_EPISODES: usize = 10;

/// Runs learner `model` (`None`: model-free TRPO, [`crate::presets::dyna_planner`] on the
/// real env) on `env` for `real_steps` real steps with seed `seed`; the Dyna learners use
/// [`crate::presets::dyna`] otherwise.
pub fn dyna_pg_run(
    env: &str,
    model: Option<DynaModel>,
    real_steps: usize,
    seed: u64,
) -> Result<DynaPgRun> {
    let (policy, real, returns, imagined_steps, episodes_per_log) = match model {
        None => {
            let config = crate::pg::reinforce::ReinforceConfig {
                seed,
                max_env_steps: Some(real_steps),
                ..crate::presets::dyna_planner(env)
            };
            let mut agent = Reinforce::new(&config)?;
            while !agent.is_done() {
                agent.update()?;
            }
            let logs = &agent.state.logs;
            let x = logs.iter().map(|l| l.env_steps as f64).collect();
            let y = logs.iter().map(|l| l.mean_return).collect();
            (
                agent.state.policy.clone(),
                x,
                y,
                0,
                config.episodes_per_batch,
            )
        }
        Some(model) => {
            let config = ContinuousDynaConfig {
                seed,
                real_steps,
                ..crate::presets::dyna(env, model)
            };
            let dyna = train_continuous_dyna(&config, &mut |_| {})?;
            let x = dyna.logs.iter().map(|l| l.real_steps as f64).collect();
            let y = dyna.logs.iter().map(|l| l.mean_return).collect();
            let imagined = dyna.planner.state.env_steps;
            (dyna.policy().clone(), x, y, imagined, config.real_episodes)
        }
    };
    let mut eval_env = crate::env::make(env)?;
    let mut rng = crate::seeded(seed.wrapping_add(0xE7A1));
    let eval = evaluate(
        eval_env.as_mut(),
        &policy,
        DYNA_EVAL_EPISODES,
        1_000_000 + seed,
        false,
        &mut rng,
    )?;
    Ok(DynaPgRun {
        real_steps: real,
        returns,
        episodes_per_log,
        final_return: eval.mean_return(),
        final_se: eval.std_return() / (DYNA_EVAL_EPISODES as f64).sqrt(),
        imagined_steps,
    })
}

/// Every learner of [`DYNA_METHODS`] on `env` over `seeds` (all runs in parallel; each is
/// deterministic, so the thread count changes no bit).
pub fn dyna_pg_compare(env: &str, seeds: &[u64], real_steps: usize) -> Result<Vec<Vec<DynaPgRun>>> {
    let jobs: Vec<(usize, u64)> = (0..DYNA_METHODS.len())
        .flat_map(|m| seeds.iter().map(move |&s| (m, s)))
        .collect();
    let runs = jobs
        .par_iter()
        .map(|&(m, s)| dyna_pg_run(env, DYNA_METHODS[m].1, real_steps, s))
        .collect::<Result<Vec<_>>>()?;
    Ok(runs.chunks(seeds.len()).map(|c| c.to_vec()).collect())
}

/// Episodes behind each point of the comparison's curves.
pub const DYNA_CURVE_EPISODES: usize = 10;

/// Mean real return against real env steps, one curve (mean ± s.e. over seeds) per learner.
/// Every point averages the last [`DYNA_CURVE_EPISODES`] real episodes (one model-free batch,
/// five Dyna iterations), so that all curves carry the same episode noise.
pub fn dyna_pg_figure(title: &str, results: &[Vec<DynaPgRun>]) -> Result<Figure> {
    let curves = DYNA_METHODS
        .iter()
        .zip(results)
        .map(|((label, _), runs)| {
            let xy: Vec<(Vec<f64>, Vec<f64>)> = runs
                .iter()
                .map(|r| {
                    let w = DYNA_CURVE_EPISODES.div_ceil(r.episodes_per_log.max(1));
                    let smooth = (0..r.returns.len())
                        .map(|i| {
                            let lo = (i + 1).saturating_sub(w);
                            mean(&r.returns[lo..=i])
                        })
                        .collect();
                    (r.real_steps.clone(), smooth)
                })
                .collect();
            Curve::resampled(*label, &xy, 50)
        })
        .collect::<Result<Vec<_>>>()?;
    learning_curves(
        title,
        "real environment steps",
        "mean episode return",
        &curves,
    )
}

/// The final evaluation of every learner and seed, with the mean ± standard error over seeds
/// and the imagined steps per run.
pub fn dyna_pg_table(seeds: &[u64], real_steps: usize, results: &[Vec<DynaPgRun>]) -> String {
    let mut t = format!(
        "Return of the final policy over {DYNA_EVAL_EPISODES} real evaluation episodes, after \
         {real_steps} real steps.\n\n| learner |"
    );
    for s in seeds {
        t.push_str(&format!(" seed {s} |"));
    }
    t.push_str(" mean ± s.e. | imagined steps per run |\n|---|");
    t.push_str(&"---:|".repeat(seeds.len() + 2));
    t.push('\n');
    for ((label, _), runs) in DYNA_METHODS.iter().zip(results) {
        t.push_str(&format!("| {label} |"));
        for r in runs {
            t.push_str(&format!(" {:.1} |", r.final_return));
        }
        let finals: Vec<f64> = runs.iter().map(|r| r.final_return).collect();
        let (m, se) = mean_se(&finals);
        t.push_str(&format!(
            " {m:.1} ± {se:.1} | {} |\n",
            runs.first().map_or(0, |r| r.imagined_steps)
        ));
    }
    t
}

/// Points `(θ, θ̇)` of a state distribution.
pub type StatePoints = Vec<(f64, f64)>;

/// The distribution-mismatch measurements on one env, over several seeds.
#[derive(Debug, Clone, PartialEq)]
pub struct Mismatch {
    /// `k = 1..=k_max`.
    pub ks: Vec<usize>,
    /// Per model class (linear, MLP): per seed, the mean `‖ŝ_{t+k} − s_{t+k}‖²` at each `k`.
    pub errors: Vec<(String, Vec<Vec<f64>>)>,
    /// Held-out one-step error `‖ŝ' − s'‖²` per model class and seed.
    pub one_step: Vec<(String, Vec<f64>)>,
    /// For each `k` of [`MISMATCH_KS`], `(θ, θ̇)` after `k` steps under the policy from the same
    /// start states (seed 1): the true env's, the linear model's, the MLP model's.
    pub states: Vec<(usize, [StatePoints; 3])>,
}

/// The `k` whose state distributions the mismatch figure shows.
pub const MISMATCH_KS: [usize; 3] = [1, 5, 20];

/// Real episodes the mismatch models are fitted on; held-out episodes they are tested on.
pub const MISMATCH_EPISODES: (usize, usize) = (25, 5);

/// `(θ, θ̇)` from a pendulum observation `[cos θ, sin θ, θ̇]`, with θ in `[0, 2π)` so that the
/// hanging position θ = π is in the middle of the plots.
fn angle_velocity(obs: &[f64]) -> (f64, f64) {
    (
        obs[1].atan2(obs[0]).rem_euclid(2.0 * std::f64::consts::PI),
        obs[2],
    )
}

/// Distribution mismatch on `env`, a pendulum: for each seed, a fixed policy (the initial policy
/// of the chapter's TRPO planner, a broad Gaussian, so the data cover the state space) plays
/// [`MISMATCH_EPISODES`] real episodes to fit a linear and an MLP model (3000 Adam steps) and
/// held-out episodes to test them; the k-step errors ([`k_step_errors`]) are measured on the
/// held-out episodes, and, for seed `seeds[0]`, 400 closed-loop rollouts of the policy of
/// length 20 from held-out states near the bottom (cos θ < −0.8, |θ̇| < 2), in each model and in the true env with the same action noise,
/// give the state distributions after the [`MISMATCH_KS`] steps (`ρP̂ᵏ` against `ρPᵏ`).
pub fn model_mismatch(env: &str, seeds: &[u64], k_max: usize) -> Result<Mismatch> {
    let per_seed = seeds
        .par_iter()
        .map(|&seed| {
            let real = crate::env::make(env)?;
            let planner = Reinforce::with_env(
                &crate::pg::reinforce::ReinforceConfig {
                    seed,
                    ..crate::presets::dyna_planner(env)
                },
                crate::env::make(env)?,
            )?;
            let policy = planner.state.policy.clone();
            let mut real = real;
            let mut rng = crate::seeded(seed);
            let (train, _) = record_transitions(
                real.as_mut(),
                &policy,
                MISMATCH_EPISODES.0,
                seed * 1000,
                &mut rng,
            )?;
            let (test, _) = record_transitions(
                real.as_mut(),
                &policy,
                MISMATCH_EPISODES.1,
                seed * 1000 + 500,
                &mut rng,
            )?;
            let mlp_config = MlpModelConfig {
                steps_per_fit: 3000,
                ..MlpModelConfig::default()
            };
            let models = [
                fit_model(ModelClass::Linear, None, &train, &mlp_config, seed)?,
                fit_model(ModelClass::Mlp, None, &train, &mlp_config, seed)?,
            ];
            let episode_len = real.max_episode_steps().unwrap_or(test.len());
            let mut errors = Vec::new();
            let mut one_step = Vec::new();
            for m in &models {
                errors.push(k_step_errors(m, &test, episode_len, k_max)?);
                one_step.push(m.one_step_mse(&test).0);
            }
            let states = if seed == seeds[0] {
                let k_last = *MISMATCH_KS.iter().max().unwrap_or(&1);
                // A concentrated start distribution ρ (near the bottom, moving slowly), so that
                // the spread of ρPᵏ and its drift under P̂ are visible; a uniform ρ stays uniform.
                let near_bottom: Vec<usize> = (0..test.len())
                    .filter(|&i| {
                        let (th, thdot) = angle_velocity(&test.obs[i]);
                        th.cos() < -0.8 && thdot.abs() < 2.0
                    })
                    .collect();
                let hanging = test.select(&near_bottom);
                let mut worlds: Vec<World> = vec![World::True(crate::env::make(env)?)];
                worlds.extend(models.iter().cloned().map(World::Learned));
                let per_world = worlds
                    .into_iter()
                    .map(|w| {
                        imagined_states(real.as_ref(), w, &hanging, &policy, k_last, 400, seed)
                    })
                    .collect::<Result<Vec<_>>>()?;
                MISMATCH_KS
                    .iter()
                    .map(|&k| {
                        let at = |w: usize| per_world[w].iter().map(|traj| traj[k - 1]).collect();
                        (k, [at(0), at(1), at(2)])
                    })
                    .collect()
            } else {
                Vec::new()
            };
            Ok((errors, one_step, states))
        })
        .collect::<Result<Vec<_>>>()?;
    let labels = ["linear model", "MLP model"];
    let errors = labels
        .iter()
        .enumerate()
        .map(|(m, l)| {
            (
                l.to_string(),
                per_seed.iter().map(|p| p.0[m].clone()).collect(),
            )
        })
        .collect();
    let one_step = labels
        .iter()
        .enumerate()
        .map(|(m, l)| (l.to_string(), per_seed.iter().map(|p| p.1[m]).collect()))
        .collect();
    Ok(Mismatch {
        ks: (1..=k_max).collect(),
        errors,
        one_step,
        states: per_seed.into_iter().next().map(|p| p.2).unwrap_or_default(),
    })
}

/// `rollouts` closed-loop rollouts of `policy` for `k` steps in `world`, rollout `i` from the
/// start state and with the action noise of seed `seed + i` (so every world starts at the same
/// states and draws the same noise); returns `(θ, θ̇)` after each step.
fn imagined_states(
    real: &dyn crate::env::Env,
    world: World,
    starts: &Transitions,
    policy: &crate::policy::MlpPolicy,
    k: usize,
    rollouts: usize,
    seed: u64,
) -> Result<Vec<Vec<(f64, f64)>>> {
    let known = known_reward(real.id());
    let mut env = ModelEnv::new(real, world, starts, k, RewardSource::Model, known)?;
    (0..rollouts)
        .map(|i| {
            let s = seed.wrapping_mul(7919).wrapping_add(i as u64);
            let mut rng = crate::seeded(s);
            // The model env truncates after `k` steps, so each episode is one rollout.
            let mut actor = PolicyActor::new(policy, &mut rng);
            let episode = run_episode(&mut env, Some(s), &mut actor, States::Skip)?;
            Ok(episode.next_obs().map(angle_velocity).collect())
        })
        .collect()
}

/// The k-step error figure: `log₁₀` of the mean squared k-step error against `k`, mean ± s.e.
/// over seeds, per model class.
pub fn mismatch_error_figure(title: &str, m: &Mismatch) -> Result<Figure> {
    let curves = m
        .errors
        .iter()
        .map(|(label, runs)| {
            Curve::new(
                label.clone(),
                m.ks.iter().map(|&k| k as f64).collect(),
                runs.iter()
                    .map(|r| r.iter().map(|e| e.max(1e-300).log10()).collect())
                    .collect(),
            )
        })
        .collect::<Result<Vec<_>>>()?;
    learning_curves(
        title,
        "model steps k (open loop, recorded actions)",
        "log10 mean ‖ŝ(t+k) − s(t+k)‖²",
        &curves,
    )
}

/// The state-distribution figure: `(θ, θ̇)` after each `k` of [`MISMATCH_KS`], the true env next
/// to each model.
pub fn mismatch_states_figure(title: &str, m: &Mismatch) -> Result<Figure> {
    let panels: Vec<crate::plot::ScatterPanel> = m
        .states
        .iter()
        .map(|(k, [truth, linear, mlp])| {
            (
                format!("after k = {k} steps"),
                // The truth is drawn last, on top: a model's points show where it differs.
                vec![
                    ("linear model".to_string(), linear.clone()),
                    ("MLP model".to_string(), mlp.clone()),
                    ("true env".to_string(), truth.clone()),
                ],
            )
        })
        .collect();
    crate::plot::scatter_panels(title, "θ (rad, 0 = upright)", "θ̇ (rad/s)", &panels)
}

/// The k-step errors at a few `k` (mean ± standard error over seeds), the held-out one-step
/// error, and the growth factor from `k = 1` to the last `k`.
pub fn mismatch_table(m: &Mismatch) -> String {
    let shown: Vec<usize> = [1, 2, 5, 10, 20, 30]
        .into_iter()
        .filter(|&k| k <= m.ks.len())
        .collect();
    let seeds = m.errors.first().map_or(0, |(_, r)| r.len());
    let mut t = format!(
        "Mean squared k-step error ‖ŝ(t+k) − s(t+k)‖² on held-out episodes, mean ± standard error \
         over {seeds} seeds.\n\n| model |"
    );
    for k in &shown {
        t.push_str(&format!(" k = {k} |"));
    }
    t.push_str(" growth k = 1 → last |\n|---|");
    t.push_str(&"---:|".repeat(shown.len() + 1));
    t.push('\n');
    for (label, runs) in &m.errors {
        t.push_str(&format!("| {label} |"));
        for &k in &shown {
            let v: Vec<f64> = runs.iter().map(|r| r[k - 1]).collect();
            let (mean, se) = mean_se(&v);
            t.push_str(&format!(" {mean:.2e} ± {se:.1e} |"));
        }
        let growth: Vec<f64> = runs.iter().map(|r| r[r.len() - 1] / r[0]).collect();
        t.push_str(&format!(" ×{:.0} |\n", mean_se(&growth).0));
    }
    t
}

/// Real-step budgets of the continuous Dyna comparison: the classic pendulum is solved by the
/// perfect model in about 5k real steps, the rapier one needs about twice as many.
const DYNA_PENDULUM_BUDGETS: [(&str, usize, &str); 2] = [
    ("pendulum", 10_000, "Pendulum-v1"),
    ("robot-pendulum", 20_000, "RapierPendulum-v0"),
];

/// The `dyna_pendulum` figures and tables, one per pendulum of [`DYNA_PENDULUM_BUDGETS`], 5
/// seeds.
pub(crate) fn make_dyna_pendulum(out: &Path) -> Result<Vec<PathBuf>> {
    let seeds = [1, 2, 3, 4, 5];
    let mut files = Vec::new();
    for (env, steps, id) in DYNA_PENDULUM_BUDGETS {
        let results = dyna_pg_compare(env, &seeds, steps)?;
        let name = format!("dyna_{}", env.replace('-', "_"));
        files.push(save_figure(
            out,
            &format!("{name}.svg"),
            &dyna_pg_figure(
                &format!("Dyna vs model-free TRPO on {id} (equal real steps)"),
                &results,
            )?,
        )?);
        files.push(save_text(
            out,
            &format!("{name}.md"),
            &dyna_pg_table(&seeds, steps, &results),
        )?);
    }
    Ok(files)
}

/// The `dyna_mismatch` figures (k-step error, states after k steps) and table, 5 seeds.
pub(crate) fn make_dyna_mismatch(out: &Path) -> Result<Vec<PathBuf>> {
    let m = model_mismatch("pendulum", &[1, 2, 3, 4, 5], 30)?;
    Ok(vec![
        save_figure(
            out,
            "dyna_mismatch_error.svg",
            &mismatch_error_figure(
                "k-step prediction error of the learned models (Pendulum-v1)",
                &m,
            )?,
        )?,
        save_figure(
            out,
            "dyna_mismatch_states.svg",
            &mismatch_states_figure(
                "(θ, θ̇) after k steps of the policy: true env vs the models",
                &m,
            )?,
        )?,
        save_text(out, "dyna_mismatch.md", &mismatch_table(&m))?,
    ])
}
