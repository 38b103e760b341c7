//! Dyna with a learned continuous model: the lecture's "Prototypical MBRL Algorithm" box on
//! Pendulum, with a policy-search planner.
//!
//! Each iteration of [`ContinuousDyna::iterate`]:
//!
//! 1. **act in the real world**: play `real_episodes` episodes with the current policy `π_θ`,
//!    adding every transition `(s, a, r, s')` to the data set `D`;
//! 2. **update the model** `P̂, r̂` on all of `D` ([`crate::mbrl::env_model`]: linear least
//!    squares, or an MLP trained by MSE — the Gaussian MLE);
//! 3. **plan**: `planner_updates` TRPO updates of `π_θ`, each on imagined episodes that start
//!    at states drawn from `D` (`X̃ ~ ν̃`) and run `horizon` steps in the model
//!    ([`ModelEnv`]).
//!
//! The planner is the chapter-3 TRPO loop ([`Reinforce`]) itself, pointed at the model env, so
//! the model-free baseline is exactly the same learner on the real env, and the only difference
//! between the two is where the samples come from. With [`DynaModel::True`] the planner's
//! imagined episodes are played by the real simulator restarted at the visited states: the
//! "perfect model", an upper bound on what a learned model can give at the same real samples.
//!
//! Unlike the lecture's box, which plans after every real step, the real steps come in batches
//! of whole episodes: a policy-gradient planner needs a batch of episodes per update.

use std::time::Instant;

use rand::SeedableRng;

use crate::env::{self, Env};
use crate::error::{check_at_least, Error, Result};
use crate::mbrl::env_model::{
    fit_model, known_reward, record_transitions, LearnedModel, MlpModelConfig, ModelClass,
    ModelEnv, RewardFn, RewardSource, Transitions, World,
};
use crate::pg::reinforce::{Reinforce, ReinforceConfig};
use crate::policy::MlpPolicy;
use crate::Rng;

/// What the planner's imagined episodes are played by.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DynaModel {
    /// A learned model of this class.
    Learned(ModelClass),
    /// The true simulator restarted at visited states (the perfect model).
    True,
}

impl DynaModel {
    /// `linear`, `mlp` or `true`.
    pub fn name(self) -> &'static str {
        match self {
            DynaModel::Learned(c) => c.name(),
            DynaModel::True => "true",
        }
    }

    /// Parses `linear`, `mlp` or `true`.
    pub fn parse(name: &str) -> Result<Self> {
        match name {
            "linear" => Ok(DynaModel::Learned(ModelClass::Linear)),
            "mlp" => Ok(DynaModel::Learned(ModelClass::Mlp)),
            "true" => Ok(DynaModel::True),
            _ => Err(Error::invalid("model", name, "must be linear, mlp or true")),
        }
    }
}

/// Settings of [`ContinuousDyna`].
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ContinuousDynaConfig {
    /// Env name for [`crate::env::make`].
    pub env: String,
    /// The model the planner uses.
    pub model: DynaModel,
    /// Seed of the policy (the planner's `seed`), the model and the real episodes.
    pub seed: u64,
    /// Budget of real env steps.
    pub real_steps: usize,
    /// Real episodes per iteration (step 1).
    pub real_episodes: usize,
    /// Planner updates on imagined episodes per iteration (step 3).
    pub planner_updates: usize,
    /// Length of every imagined episode.
    pub horizon: usize,
    /// The imagined reward: the model's or the known reward function.
    pub reward: RewardSource,
    /// How the MLP model is trained.
    pub mlp: MlpModelConfig,
    /// The planner; its `episodes_per_batch` counts imagined episodes per update.
    pub planner: ReinforceConfig,
}

impl ContinuousDynaConfig {
    /// The chapter's settings on `env` with `model`: 10 000 real steps in batches of 2 episodes,
    /// 10 TRPO updates per batch on 10 imagined episodes of 50 steps, the known reward, and
    /// the planner [`ContinuousDynaConfig::planner_for`].
    pub fn new(env: &str, model: DynaModel) -> Self {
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
            planner: Self::planner_for(env),
        }
    }

    /// Chapter 3's TRPO on `env` ([`ReinforceConfig::trpo`], which gives the rapier pendulum
    /// Pendulum-v1's settings, γ = 0.9 and δ = 0.02) with GAE(γ, 0.95) advantages, which
    /// bootstrap the value of the state where an imagined episode is cut; the model-free
    /// baseline runs the same config on the real env.
    pub fn planner_for(env: &str) -> ReinforceConfig {
        ReinforceConfig {
            iterations: usize::MAX,
            gae_lambda: Some(0.95),
            ..ReinforceConfig::trpo(env)
        }
    }

    /// Checks every field.
    pub fn validate(&self) -> Result<()> {
        check_at_least("real_steps", self.real_steps, 1)?;
        check_at_least("real_episodes", self.real_episodes, 1)?;
        check_at_least("horizon", self.horizon, 1)?;
        self.mlp.validate()?;
        self.planner.validate()
    }
}

/// What one iteration logs.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ContinuousDynaLog {
    /// Iteration index, from 0.
    pub iteration: usize,
    /// Real env steps taken so far, this iteration's included.
    pub real_steps: usize,
    /// Mean return of this iteration's real episodes (played by the policy before it planned
    /// on them).
    pub mean_return: f64,
    /// Mean over this iteration's real transitions of `‖ŝ' − s'‖²` under the model fitted
    /// *before* them — a held-out one-step error (`None` for the first iteration and the true
    /// model).
    pub heldout_mse: Option<f64>,
    /// Mean return of the imagined episodes of the last planner update.
    pub imagined_return: f64,
    /// Imagined env steps taken so far.
    pub imagined_steps: usize,
    /// Seconds since the run started.
    pub wall_s: f64,
}

/// A Dyna run in progress.
pub struct ContinuousDyna {
    /// The settings.
    pub config: ContinuousDynaConfig,
    /// The planner: TRPO whose env is the current model.
    pub planner: Reinforce,
    /// Every real transition so far (the model's training set and the start states).
    pub data: Transitions,
    /// The current learned model (`None` before the first fit, and for the true model).
    pub model: Option<LearnedModel>,
    /// One row per iteration.
    pub logs: Vec<ContinuousDynaLog>,
    real: Box<dyn Env>,
    known: Option<RewardFn>,
    act_rng: Rng,
    episodes: u64,
    start: Instant,
}

impl ContinuousDyna {
    /// A fresh run. The planner is built exactly as a model-free [`Reinforce`] run with the
    /// same seed, so both start from the same policy.
    pub fn new(config: &ContinuousDynaConfig) -> Result<Self> {
        config.validate()?;
        let real = env::make(&config.env)?;
        let known = known_reward(&config.env);
        if config.reward == RewardSource::Known
            && known.is_none()
            && config.model != DynaModel::True
        {
            return Err(Error::invalid(
                "reward",
                "known",
                format!("{} has no known reward function; use model", config.env),
            ));
        }
        let planner_config = ReinforceConfig {
            seed: config.seed,
            ..config.planner.clone()
        };
        // The placeholder env is replaced by the first model before the first update.
        let planner = Reinforce::with_env(&planner_config, env::make(&config.env)?)?;
        Ok(ContinuousDyna {
            config: config.clone(),
            planner,
            data: Transitions::default(),
            model: None,
            logs: Vec::new(),
            real,
            known,
            act_rng: Rng::seed_from_u64(config.seed.wrapping_mul(0x9E37_79B9).wrapping_add(7)),
            episodes: 0,
            start: Instant::now(),
        })
    }

    /// The current policy.
    pub fn policy(&self) -> &MlpPolicy {
        &self.planner.state.policy
    }

    /// True once the real-step budget is used up.
    pub fn is_done(&self) -> bool {
        self.data.len() >= self.config.real_steps
    }

    // ANCHOR: dyna_iteration
    /// One Dyna iteration: act in the real world, refit the model, plan in it.
    pub fn iterate(&mut self) -> Result<&ContinuousDynaLog> {
        let c = &self.config;

        // 1. Act in the real world with π_θ: `real_episodes` episodes, every transition into D.
        let seed = c.seed.wrapping_mul(1_000_003).wrapping_add(self.episodes);
        let (batch, returns) = record_transitions(
            self.real.as_mut(),
            &self.planner.state.policy,
            c.real_episodes,
            seed,
            &mut self.act_rng,
        )?;
        self.episodes += c.real_episodes as u64;
        // The model fitted before this batch has not seen it: its error here is held out.
        let heldout_mse = self.model.as_ref().map(|m| m.one_step_mse(&batch).0);
        self.data.extend(&batch);

        // 2. Update the model P̂, r̂ on all real data (the true simulator needs no fitting).
        let world = match c.model {
            DynaModel::Learned(class) => {
                let model = fit_model(class, self.model.take(), &self.data, &c.mlp, c.seed)?;
                self.model = Some(model.clone());
                World::Learned(model)
            }
            DynaModel::True => World::True(env::make(&c.env)?),
        };

        // 3. Plan: TRPO updates on imagined episodes from visited states X̃ ~ ν̃ (uniform over
        //    D), `horizon` model steps each.
        let imagined = ModelEnv::new(
            self.real.as_ref(),
            world,
            &self.data,
            c.horizon,
            c.reward,
            self.known,
        )?;
        self.planner.set_env(Box::new(imagined));
        let mut imagined_return = f64::NAN;
        for _ in 0..c.planner_updates {
            imagined_return = self.planner.update()?.mean_return;
        }

        self.logs.push(ContinuousDynaLog {
            iteration: self.logs.len(),
            real_steps: self.data.len(),
            mean_return: returns.iter().sum::<f64>() / returns.len() as f64,
            heldout_mse,
            imagined_return,
            imagined_steps: self.planner.state.env_steps,
            wall_s: self.start.elapsed().as_secs_f64(),
        });
        Ok(self.logs.last().expect("just pushed"))
    }
    // ANCHOR_END: dyna_iteration
}

/// Runs Dyna until the real-step budget is used up, calling `on_iteration` after each iteration.
pub fn train(
    config: &ContinuousDynaConfig,
    on_iteration: &mut dyn FnMut(&ContinuousDynaLog),
) -> Result<ContinuousDyna> {
    let mut dyna = ContinuousDyna::new(config)?;
    while !dyna.is_done() {
        on_iteration(dyna.iterate()?);
    }
    Ok(dyna)
}
