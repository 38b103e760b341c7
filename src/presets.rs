//! Every per-env hyperparameter in one place, rl-baselines3-zoo style: what `rlbook train ALGO
//! --env NAME` starts from, and what the book's figures run.
//!
//! The algorithms keep only env-independent defaults ([`PpoConfig::default`],
//! [`PpoConfig::pendulum`], [`PpoConfig::mujoco`], [`ReinforceConfig::default`]); the functions
//! here pick among them by env and record why each env differs. An env is recognized by its
//! [`EnvId`] (parsed from the name), so a short name (`robot-hopper`) and its id
//! (`RapierHopper-v0`) get the same settings; a name no env has gets the generic defaults, and
//! the algorithm's constructor then reports the bad name.

use crate::env::EnvId;
use crate::mbrl::dyna_continuous::{ContinuousDynaConfig, DynaModel};
use crate::mbrl::env_model::{MlpModelConfig, RewardSource};
use crate::pg::estimators::Estimator;
use crate::pg::npg::{NaturalConfig, NaturalStep};
use crate::pg::ppo::PpoConfig;
use crate::pg::reinforce::{ReinforceConfig, UpdateRule};
use crate::pg::trpo::TrustRegionConfig;

/// The env named `env` (`EnvId::CartPole` for `cartpole` or `CartPole-v1`), or `None` if no env
/// has that name.
fn id(env: &str) -> Option<EnvId> {
    env.parse().ok()
}

/// Pendulum-v1's task: the classic pendulum and the rapier one (same reward, limits and episode
/// length).
fn is_pendulum(env: &str) -> bool {
    matches!(id(env), Some(EnvId::Pendulum | EnvId::RapierPendulum))
}

// ANCHOR: ppo
/// PPO's settings on `env`: [`PpoConfig::pendulum`] for the pendulums (classic and rapier),
/// [`PpoConfig::mujoco`] for the rapier reacher and hopper (on the hopper with γ = 0.995), and
/// CleanRL's discrete-action defaults otherwise (without the entropy bonus on the rapier
/// cart-pole); the budgets are the ones the book's results use (see `experiments::robots`).
///
/// # Examples
///
/// ```
/// let pendulum = rlbook::presets::ppo("pendulum");
/// assert_eq!((pendulum.gamma, pendulum.total_steps), (0.9, 100_000));
/// // A short name or a registry id; elsewhere CleanRL's ppo.py defaults.
/// let cartpole = rlbook::presets::ppo("CartPole-v1");
/// assert_eq!(cartpole.clip_coef, rlbook::pg::ppo::PpoConfig::default().clip_coef);
/// assert_eq!(cartpole.env, "CartPole-v1");
/// ```
pub fn ppo(env: &str) -> PpoConfig {
    match id(env) {
        Some(EnvId::Pendulum) => PpoConfig::pendulum(),
        // At 200k steps one seed in three still lets the rod fall in some evaluation episodes.
        Some(EnvId::RapierPendulum) => PpoConfig {
            env: env.into(),
            total_steps: 300_000,
            ..PpoConfig::pendulum()
        },
        // With CleanRL's entropy bonus of 0.01, one of the book's three seeds balances for
        // 500 steps and then collapses to ~170 around 320k steps; without it (SB3's and
        // rl-zoo's default), all three hold 500 to the end.
        Some(EnvId::RapierCartPole) => PpoConfig {
            env: env.into(),
            ent_coef: 0.0,
            ..PpoConfig::default()
        },
        Some(EnvId::RapierCartPoleContinuous) => PpoConfig {
            env: env.into(),
            ..PpoConfig::pendulum()
        },
        Some(EnvId::RapierReacher) => PpoConfig {
            total_steps: 300_000,
            ..PpoConfig::mujoco(env)
        },
        // CleanRL's 1M steps, with γ = 0.995. Under γ = 0.99 (a horizon of ~100 steps,
        // 0.8 s) a fall hundreds of steps later costs little against speed now: seed 2's
        // policy fell after 272 steps on average. γ = 0.999 (the episode's 1000 steps) makes
        // standing still the safest policy (seed 2: 1000 steps, −0.1 m); 0.997 shuffles
        // (1000 steps, 2.5 m); 0.995 hops (724 steps, 12.3 m). Twice the budget at γ = 0.99
        // made the deterministic policies fall sooner, not later.
        Some(EnvId::RapierHopper) => PpoConfig {
            gamma: 0.995,
            ..PpoConfig::mujoco(env)
        },
        _ => PpoConfig {
            env: env.into(),
            ..PpoConfig::default()
        },
    }
}
// ANCHOR_END: ppo

/// REINFORCE's settings on `env` (chapter 1): [`ReinforceConfig::default`] — the whole return
/// `R(τ)` weighting every score, 20 episodes per update, Adam at α = 0.01, γ = 1 — on every env.
pub fn reinforce(env: &str) -> ReinforceConfig {
    ReinforceConfig {
        env: env.to_string(),
        ..ReinforceConfig::default()
    }
}

/// The chapter-3 settings shared by vanilla PG, NPG and TRPO on `env`: advantages
/// `G_t − V(s_t)` from a learned value function, 10 episodes per update, 32-unit networks,
/// `γ = 0.99` and δ = 0.01 — except on Pendulum (classic or rapier), whose dense reward over
/// 200-step episodes makes Monte-Carlo advantages very noisy at `γ = 0.99`: there `γ = 0.9` (a
/// shorter horizon: less variance for some bias, the trade chapter 4's GAE makes with λ) and
/// δ = 0.02.
fn chapter3(env: &str, mut update: UpdateRule) -> ReinforceConfig {
    let pendulum = is_pendulum(env);
    if pendulum {
        match &mut update {
            UpdateRule::TrustRegion(c) => c.max_kl = 0.02,
            UpdateRule::Natural(c) => c.step = NaturalStep::Kl { max_kl: 0.02 },
            UpdateRule::Gradient => {}
        }
    }
    ReinforceConfig {
        env: env.to_string(),
        iterations: 50,
        episodes_per_batch: 10,
        estimator: Estimator::Advantage,
        update,
        gamma: if pendulum { 0.9 } else { 0.99 },
        hidden: vec![32],
        value_hidden: vec![32],
        value_learning_rate: 0.01,
        value_iterations: 20,
        ..ReinforceConfig::default()
    }
}

/// Vanilla policy gradient on chapter 3's advantages (Adam, α = 0.01): the chapter-3 baseline.
pub fn vanilla_pg(env: &str) -> ReinforceConfig {
    chapter3(env, UpdateRule::Gradient)
}

/// The natural policy gradient on chapter 3's settings, with the KL-sized step `√(2δ / xᵀFx)`
/// (δ = 0.01, 0.02 on Pendulum), no line search.
pub fn npg(env: &str) -> ReinforceConfig {
    chapter3(env, UpdateRule::Natural(NaturalConfig::default()))
}

/// Chapter 3's TRPO on `env`: δ = 0.01 (0.02 on Pendulum), 10 CG iterations, damping 0.1,
/// β = 0.8, 10 backtracks, on the settings of [`vanilla_pg`]. This is what the chapter's
/// comparisons and the Dyna planner ([`dyna_planner`]) use on every env, robots included.
pub fn trpo_chapter3(env: &str) -> ReinforceConfig {
    chapter3(env, UpdateRule::TrustRegion(TrustRegionConfig::default()))
}

// ANCHOR: robot_trpo
/// TRPO's settings on `env`: on a robot, the ones its book results use — chapter 3's
/// ([`trpo_chapter3`]) with GAE(0.97) advantages, a budget of env steps and as many episodes per
/// batch as the task needs; elsewhere [`trpo_chapter3`].
pub fn trpo(env: &str) -> ReinforceConfig {
    let robot = |env_steps: usize, episodes: usize| ReinforceConfig {
        iterations: usize::MAX,
        max_env_steps: Some(env_steps),
        episodes_per_batch: episodes,
        gae_lambda: Some(0.97),
        ..trpo_chapter3(env)
    };
    match id(env) {
        Some(EnvId::RapierCartPole) => robot(100_000, 10),
        Some(EnvId::RapierPendulum) => robot(400_000, 20),
        Some(EnvId::RapierAcrobot) => robot(100_000, 10),
        // Many small batches: with 100 episodes per batch (5000 steps) TRPO stalls near half the
        // random policy's distance; 20 episodes give 5× the updates for the same samples.
        Some(EnvId::RapierReacher) => robot(2_000_000, 20),
        // γ = 0.995 for both learners, as PPO's (see [`ppo`]): under 0.99 TRPO's seed 3 fell
        // after 388 steps on average; under 0.995 it stays up for all 1000.
        Some(EnvId::RapierHopper) => ReinforceConfig {
            gamma: 0.995,
            ..robot(1_000_000, 20)
        },
        _ => trpo_chapter3(env),
    }
}
// ANCHOR_END: robot_trpo

/// Dyna's planner on `env`: chapter 3's TRPO ([`trpo_chapter3`], which gives the rapier
/// pendulum Pendulum-v1's settings, γ = 0.9 and δ = 0.02) with GAE(γ, 0.95) advantages, which
/// bootstrap the value of the state where an imagined episode is cut, and no limit on updates
/// (the real-step budget ends the run). The model-free baseline runs the same config on the real
/// env.
pub fn dyna_planner(env: &str) -> ReinforceConfig {
    ReinforceConfig {
        iterations: usize::MAX,
        gae_lambda: Some(0.95),
        ..trpo_chapter3(env)
    }
}

/// Chapter 5's Dyna settings on `env` with `model`: 10 000 real steps in batches of 2 episodes,
/// 10 TRPO updates per batch on 10 imagined episodes of 50 steps, the known reward, and the
/// planner [`dyna_planner`].
pub fn dyna(env: &str, model: DynaModel) -> ContinuousDynaConfig {
    ContinuousDynaConfig {
        env: env.to_string(),
        model,
        seed: 1,
        real_steps: 10_000,
        real_episodes: 2,
        planner_updates: 10,
        horizon: 50,
        reward: RewardSource::Known,
        mlp: MlpModelConfig::default(),
        planner: dyna_planner(env),
    }
}
