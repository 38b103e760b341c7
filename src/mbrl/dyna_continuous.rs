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
    /// Every choice, as the command line lists them.
    pub const ALL: [DynaModel; 3] = [
        DynaModel::Learned(ModelClass::Linear),
        DynaModel::Learned(ModelClass::Mlp),
        DynaModel::True,
    ];

    /// `linear`, `mlp` or `true`.
    pub fn name(self) -> &'static str {
        match self {
            DynaModel::Learned(c) => c.name(),
            DynaModel::True => "true",
        }
    }
}

crate::error::named_choice!(DynaModel, "model");

/// On the command line the model is one flat choice: `linear`, `mlp` or `true`.
#[cfg(feature = "cli")]
impl clap::ValueEnum for DynaModel {
    fn value_variants<'a>() -> &'a [Self] {
        &Self::ALL
    }

    fn to_possible_value(&self) -> Option<clap::builder::PossibleValue> {
        let help = match self {
            DynaModel::Learned(ModelClass::Linear) => "a linear model on [s, a, 1], least squares",
            DynaModel::Learned(ModelClass::Mlp) => "an MLP trained by MSE (the Gaussian MLE)",
            DynaModel::True => "the true simulator restarted at visited states",
        };
        Some(clap::builder::PossibleValue::new(self.name()).help(help))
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
    #[serde(rename = "env_steps")]
    pub real_steps: usize,
    /// Mean return of this iteration's real episodes (played by the policy before it planned
    /// on them).
    pub mean_return: f64,
    /// Mean over this iteration's real transitions of `‖ŝ' − s'‖²` under the model fitted
    /// *before* them — a held-out one-step error (`None` for the first iteration and the true
    /// model).
    pub heldout_mse: Option<f64>,
    /// Mean return of the imagined episodes of the last planner update (NaN with no planner
    /// updates; JSON writes it as `null`, read back as NaN).
    #[serde(deserialize_with = "nan_from_null")]
    pub imagined_return: f64,
    /// Imagined env steps taken so far.
    pub imagined_steps: usize,
    /// Seconds since the run started (wall time before a resume included).
    pub wall_s: f64,
}

/// JSON has no NaN: serde_json writes it as `null`, which this reads back as NaN.
fn nan_from_null<'de, D: serde::Deserializer<'de>>(d: D) -> std::result::Result<f64, D::Error> {
    Ok(<Option<f64> as serde::Deserialize>::deserialize(d)?.unwrap_or(f64::NAN))
}

/// Everything a [`ContinuousDyna`] run carries from one iteration to the next — what its
/// checkpoint holds.
///
/// The envs are not in it: every real episode starts from `reset(seed)` with a seed drawn from
/// the episode counter, and the imagined env is rebuilt from the data and the model at every
/// iteration, so neither carries anything across iterations.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ContinuousDynaState {
    /// The settings.
    pub config: ContinuousDynaConfig,
    /// The planner's state: policy, value function, optimizer, streams, counters, logs.
    pub planner: crate::pg::reinforce::ReinforceState,
    /// Every real transition so far.
    pub data: Transitions,
    /// The current learned model, with an MLP's optimizer moments and minibatch stream (the
    /// next fit warm-starts from them).
    pub model: Option<LearnedModel>,
    /// The stream that samples the real episodes' actions.
    pub act_rng: Rng,
    /// Real episodes played so far (they pick the next episodes' reset seeds).
    pub episodes: u64,
    /// Seconds of wall time spent so far.
    pub wall_s: f64,
    /// One row per iteration so far.
    pub logs: Vec<ContinuousDynaLog>,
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
    /// Seconds of wall time the run had spent before its last resume.
    wall_s: f64,
    start: Instant,
}

impl ContinuousDyna {
    /// A fresh run. The planner is built exactly as a model-free [`Reinforce`] run with the
    /// same seed, so both start from the same policy.
    pub fn new(config: &ContinuousDynaConfig) -> Result<Self> {
        let (real, known) = Self::real_env(config)?;
        // The placeholder env is replaced by the first model before the first update.
        let planner = Reinforce::with_env(&Self::planner_config(config), env::make(&config.env)?)?;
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
            wall_s: 0.0,
            start: Instant::now(),
        })
    }

    /// The real env of `config` and its known reward function, refusing a known reward the
    /// env does not have.
    fn real_env(config: &ContinuousDynaConfig) -> Result<(Box<dyn Env>, Option<RewardFn>)> {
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
        Ok((real, known))
    }

    /// The planner's settings: `config.planner` with the run's seed.
    fn planner_config(config: &ContinuousDynaConfig) -> ReinforceConfig {
        ReinforceConfig {
            seed: config.seed,
            ..config.planner.clone()
        }
    }

    /// Continues a run from its saved state, checking that the parts fit together.
    pub fn from_state(state: ContinuousDynaState) -> Result<Self> {
        let ContinuousDynaState {
            config,
            planner,
            data,
            model,
            act_rng,
            episodes,
            wall_s,
            logs,
        } = state;
        let (real, known) = Self::real_env(&config)?;
        if planner.config != Self::planner_config(&config) {
            return Err(Error::invalid(
                "checkpoint planner config",
                planner.config.update.algorithm(),
                "must be the run's planner config with the run's seed",
            ));
        }
        let n = data.len();
        let lengths = [
            data.obs.len(),
            data.actions.len(),
            data.next_obs.len(),
            data.states.len(),
        ];
        if lengths.iter().any(|&l| l != n) {
            return Err(Error::invalid(
                "checkpoint data",
                format!("{lengths:?} rows and {n} rewards"),
                "every column of the transitions must have one row per reward",
            ));
        }
        let (obs_dim, act_dim) = (real.observation_space().dim(), real.action_space().dim());
        if let Some(i) = (0..n).find(|&i| {
            data.obs[i].len() != obs_dim
                || data.next_obs[i].len() != obs_dim
                || data.actions[i].len() != act_dim
        }) {
            return Err(Error::invalid(
                format!("checkpoint data[{i}]"),
                format!(
                    "{}-dim observation, {}-dim action",
                    data.obs[i].len(),
                    data.actions[i].len()
                ),
                format!(
                    "{} has {obs_dim}-dim observations and {act_dim}-dim actions",
                    config.env
                ),
            ));
        }
        let (n_in, n_out) = (obs_dim + act_dim, obs_dim + 1);
        let model_fits = match (&model, config.model) {
            (None, _) => true,
            (Some(LearnedModel::Linear(m)), DynaModel::Learned(ModelClass::Linear)) => {
                m.w.shape() == (n_out, n_in + 1)
            }
            (Some(LearnedModel::Mlp(m)), DynaModel::Learned(ModelClass::Mlp)) => {
                m.net.in_dim() == n_in && m.net.out_dim() == n_out
            }
            _ => false,
        };
        if !model_fits {
            return Err(Error::invalid(
                "checkpoint model",
                model.as_ref().map_or("none", |m| match m {
                    LearnedModel::Linear(_) => "linear",
                    LearnedModel::Mlp(_) => "mlp",
                }),
                format!(
                    "must be a {} model of {n_in} inputs and {n_out} outputs",
                    config.model.name()
                ),
            ));
        }
        Ok(ContinuousDyna {
            planner: Reinforce::from_state(planner)?,
            config,
            data,
            model,
            logs,
            real,
            known,
            act_rng,
            episodes,
            wall_s,
            start: Instant::now(),
        })
    }

    /// The run's state as a checkpoint holds it (the wall time so far included).
    pub fn state(&self) -> ContinuousDynaState {
        let wall_s = self.wall_s();
        let mut planner = self.planner.state.clone();
        // The planner only ever runs inside this loop, so its wall time is the run's.
        planner.wall_s = wall_s;
        ContinuousDynaState {
            config: self.config.clone(),
            planner,
            data: self.data.clone(),
            model: self.model.clone(),
            act_rng: self.act_rng.clone(),
            episodes: self.episodes,
            wall_s,
            logs: self.logs.clone(),
        }
    }

    /// Writes the run's checkpoint to `path` (atomically; algorithm `dyna`). A run resumed from
    /// it ([`ContinuousDyna::resume`]) continues bitwise as if never stopped.
    pub fn save(&self, path: &std::path::Path) -> Result<()> {
        crate::checkpoint::save(path, "dyna", &self.state())
    }

    /// Reads a checkpoint written by [`ContinuousDyna::save`].
    pub fn resume(path: &std::path::Path) -> Result<Self> {
        Self::from_state(crate::checkpoint::load(path, "dyna")?)
    }

    /// Changes the budget of real env steps, e.g. to train a resumed run further. Refuses a
    /// total below the real steps already taken.
    pub fn set_real_steps(&mut self, total: usize) -> Result<()> {
        let done = self.data.len();
        check_at_least("real_steps", total, 1)?;
        if total < done {
            return Err(Error::invalid(
                "real_steps",
                total,
                format!("must be at least the {done} real steps already taken"),
            ));
        }
        self.config.real_steps = total;
        Ok(())
    }

    /// Seconds of wall time spent so far, before a resume included.
    fn wall_s(&self) -> f64 {
        self.wall_s + self.start.elapsed().as_secs_f64()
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
            mean_return: crate::stats::mean(&returns),
            heldout_mse,
            imagined_return,
            imagined_steps: self.planner.state.env_steps,
            wall_s: self.wall_s(),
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
