//! Environments in the spirit of gymnasium.
//!
//! An [`Env`] is reset with an optional seed and stepped with an [`Action`]; each step reports a
//! reward and two distinct flags: `terminated` (the MDP reached a terminal state, so the value of
//! the next state is zero) and `truncated` (the episode was cut by a time limit, so the next state
//! still has a value — advantage estimators must bootstrap there).
//!
//! - [`classic`]: CartPole-v1, Pendulum-v1, Acrobot-v1, matched to gymnasium 1.4 step for step;
//! - [`robots`]: cart-pole, pendulum, acrobot, reacher and hopper simulated with rapier;
//! - [`tabular`]: finite MDPs with explicit dynamics, where exact answers exist;
//! - [`TimeLimit`] (which [`make`] puts around every registered env) and [`VecEnv`] (PPO's batch
//!   of envs); [`EpisodeStats`], finished episodes' returns and lengths for a loop of your own;
//! - [`check_env`]: the checker every env passes;
//! - [`EnvSnapshot`]: everything that decides an env's future ([`Env::snapshot`],
//!   [`Env::restore`], [`VecEnv::snapshot`]), so that a saved run continues bitwise.

pub mod checker;
pub mod classic;
pub mod normalize;
pub mod robots;
mod snapshot;
pub mod tabular;
mod vec_env;

pub use checker::check_env;
pub use snapshot::{cannot_snapshot, EnvSnapshot, WrapperSnapshot};
pub use vec_env::{VecEnv, VecStep};

use crate::error::{Error, Result};

/// The set of valid observations or actions.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub enum Space {
    /// The integers `0..n`.
    Discrete {
        /// Number of elements.
        n: usize,
    },
    /// The box `low[i] <= x[i] <= high[i]` (bounds may be infinite).
    Box {
        /// Lower bounds.
        low: Vec<f64>,
        /// Upper bounds.
        high: Vec<f64>,
    },
}

impl Space {
    /// The box `−high[i] <= x[i] <= high[i]`.
    pub fn symmetric(high: Vec<f64>) -> Space {
        Space::Box {
            low: high.iter().map(|h| -h).collect(),
            high,
        }
    }

    /// Length of a vector holding one element (1 for a discrete space).
    pub fn dim(&self) -> usize {
        match self {
            Space::Discrete { .. } => 1,
            Space::Box { low, .. } => low.len(),
        }
    }

    /// True if `x` (a discrete element is stored as a one-entry vector) lies in the space.
    pub fn contains(&self, x: &[f64]) -> bool {
        match self {
            Space::Discrete { n } => {
                x.len() == 1 && x[0] >= 0.0 && x[0].fract() == 0.0 && (x[0] as usize) < *n
            }
            Space::Box { low, high } => {
                x.len() == low.len()
                    && x.iter()
                        .zip(low.iter().zip(high))
                        .all(|(v, (lo, hi))| *v >= *lo && *v <= *hi)
            }
        }
    }

    /// Human-readable description, as `rlbook envs` prints it.
    pub fn describe(&self) -> String {
        match self {
            Space::Discrete { n } => format!("Discrete({n})"),
            Space::Box { low, high } => {
                let fmt = |v: &[f64]| {
                    v.iter()
                        .map(|x| format!("{x:.4}"))
                        .collect::<Vec<_>>()
                        .join(", ")
                };
                format!("Box(low=[{}], high=[{}])", fmt(low), fmt(high))
            }
        }
    }
}

/// An action: an index for a discrete action space, a vector for a box.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(untagged)]
pub enum Action {
    /// Index into a [`Space::Discrete`].
    Discrete(usize),
    /// Point of a [`Space::Box`]; envs clip or reject it as their docs say.
    Continuous(Vec<f64>),
}

impl Action {
    /// Checks the action against `space`: the right kind, the right length, finite entries.
    /// Continuous actions outside the bounds are allowed here (envs clip, like gymnasium).
    pub fn validate(&self, space: &Space) -> Result<()> {
        match (self, space) {
            (Action::Discrete(a), Space::Discrete { n }) => {
                if a < n {
                    Ok(())
                } else {
                    Err(Error::invalid("action", a, format!("must be in 0..{n}")))
                }
            }
            (Action::Continuous(v), Space::Box { low, .. }) => {
                if v.len() != low.len() {
                    return Err(Error::invalid(
                        "action",
                        format!("{v:?}"),
                        format!("must have {} entries", low.len()),
                    ));
                }
                if let Some(i) = v.iter().position(|x| !x.is_finite()) {
                    return Err(Error::invalid(
                        format!("action[{i}]"),
                        v[i],
                        "must be finite",
                    ));
                }
                Ok(())
            }
            (Action::Discrete(a), Space::Box { low, .. }) => Err(Error::invalid(
                "action",
                a,
                format!("must be a vector of {} numbers", low.len()),
            )),
            (Action::Continuous(v), Space::Discrete { n }) => Err(Error::invalid(
                "action",
                format!("{v:?}"),
                format!("must be an integer in 0..{n}"),
            )),
        }
    }
}

/// What one step reports besides the observation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepOutcome {
    /// Reward for the transition.
    pub reward: f64,
    /// The MDP reached a terminal state: no bootstrapping past it.
    pub terminated: bool,
    /// The episode was cut (time limit): the next state still has a value.
    pub truncated: bool,
}

impl StepOutcome {
    /// True if the episode is over for either reason.
    pub fn done(&self) -> bool {
        self.terminated || self.truncated
    }
}

/// One step: the next observation and the outcome.
#[derive(Debug, Clone, PartialEq)]
pub struct Step {
    /// Observation after the step.
    pub obs: Vec<f64>,
    /// Reward for the transition.
    pub reward: f64,
    /// The MDP reached a terminal state.
    pub terminated: bool,
    /// The episode was cut by a time limit.
    pub truncated: bool,
}

/// A reinforcement-learning environment, gymnasium style.
///
/// Implementors write `reset_into` and `step_into`, which fill a caller-owned observation buffer so
/// that hot loops allocate nothing; `reset` and `step` are the allocating conveniences a notebook
/// uses.
pub trait Env: Send {
    /// Registry id, e.g. `CartPole-v1`.
    fn id(&self) -> &str;
    /// The observation space.
    fn observation_space(&self) -> Space;
    /// The action space.
    fn action_space(&self) -> Space;
    /// Starts an episode. `Some(seed)` reseeds the env's own RNG (as gymnasium's
    /// `reset(seed=...)`); `None` continues its stream. Writes the first observation into `obs`.
    fn reset_into(&mut self, seed: Option<u64>, obs: &mut [f64]);
    /// Applies `action` and writes the next observation into `obs`.
    ///
    /// Errors (never panics) for an invalid action or a step after the episode ended.
    fn step_into(&mut self, action: &Action, obs: &mut [f64]) -> Result<StepOutcome>;
    /// The internal (float64) state, e.g. `[x, ẋ, θ, θ̇]` for CartPole.
    fn state(&self) -> Vec<f64>;
    /// Overwrites the internal state (as the oracle protocol does) and makes the env steppable.
    fn set_state(&mut self, state: &[f64]) -> Result<()>;
    /// The observation of the current state.
    fn observe(&self, obs: &mut [f64]);
    /// The episode limit a registry `make` applies through [`TimeLimit`], if any.
    fn max_episode_steps(&self) -> Option<usize> {
        None
    }
    /// Everything that decides the env's future (state, RNG stream, episode flags, wrapper
    /// state), so that [`Env::restore`] can continue from here bitwise.
    ///
    /// The default refuses with [`cannot_snapshot`]'s error.
    fn snapshot(&self) -> Result<EnvSnapshot> {
        Err(cannot_snapshot(self.id()))
    }
    /// Puts the env back where [`Env::snapshot`] found it: stepping afterwards gives bitwise the
    /// same results as the env the snapshot was taken from. A snapshot of another env (another
    /// id, other wrappers) is refused and the env is left unchanged.
    ///
    /// The default refuses with [`cannot_snapshot`]'s error.
    fn restore(&mut self, snapshot: &EnvSnapshot) -> Result<()> {
        let _ = snapshot;
        Err(cannot_snapshot(self.id()))
    }

    /// Allocating form of [`Env::reset_into`].
    fn reset(&mut self, seed: Option<u64>) -> Vec<f64> {
        let mut obs = vec![0.0; self.observation_space().dim()];
        self.reset_into(seed, &mut obs);
        obs
    }

    /// Allocating form of [`Env::step_into`].
    fn step(&mut self, action: &Action) -> Result<Step> {
        let mut obs = vec![0.0; self.observation_space().dim()];
        let out = self.step_into(action, &mut obs)?;
        Ok(Step {
            obs,
            reward: out.reward,
            terminated: out.terminated,
            truncated: out.truncated,
        })
    }
}

/// The error every env returns when stepped after its episode ended.
pub fn stepped_after_done(env: &str) -> Error {
    Error::EnvUsage {
        env: env.to_string(),
        message: "step() called after the episode ended; call reset() first".to_string(),
    }
}

/// Truncates episodes after `max_steps` steps, like gymnasium's `TimeLimit`.
///
/// `truncated` is set on the step at which the count reaches the limit, and may coincide with
/// `terminated`.
pub struct TimeLimit<E: Env> {
    inner: E,
    max_steps: usize,
    elapsed: usize,
    done: bool,
}

impl<E: Env> TimeLimit<E> {
    /// Wraps `inner`, cutting episodes at `max_steps` (must be ≥ 1).
    pub fn new(inner: E, max_steps: usize) -> Result<Self> {
        crate::error::check_at_least("max_episode_steps", max_steps, 1)?;
        Ok(TimeLimit {
            inner,
            max_steps,
            elapsed: 0,
            done: true,
        })
    }

    /// Steps taken in the current episode.
    pub fn elapsed(&self) -> usize {
        self.elapsed
    }

    /// The wrapped env.
    pub fn inner(&self) -> &E {
        &self.inner
    }
}

impl<E: Env> Env for TimeLimit<E> {
    fn id(&self) -> &str {
        self.inner.id()
    }
    fn observation_space(&self) -> Space {
        self.inner.observation_space()
    }
    fn action_space(&self) -> Space {
        self.inner.action_space()
    }
    fn reset_into(&mut self, seed: Option<u64>, obs: &mut [f64]) {
        self.elapsed = 0;
        self.done = false;
        self.inner.reset_into(seed, obs);
    }
    fn step_into(&mut self, action: &Action, obs: &mut [f64]) -> Result<StepOutcome> {
        if self.done {
            return Err(stepped_after_done(self.id()));
        }
        let mut out = self.inner.step_into(action, obs)?;
        self.elapsed += 1;
        if self.elapsed >= self.max_steps {
            out.truncated = true;
        }
        self.done = out.done();
        Ok(out)
    }
    fn state(&self) -> Vec<f64> {
        self.inner.state()
    }
    fn set_state(&mut self, state: &[f64]) -> Result<()> {
        self.inner.set_state(state)?;
        self.done = false;
        Ok(())
    }
    fn observe(&self, obs: &mut [f64]) {
        self.inner.observe(obs)
    }
    fn max_episode_steps(&self) -> Option<usize> {
        Some(self.max_steps)
    }
    fn snapshot(&self) -> Result<EnvSnapshot> {
        let layer = TimeLimitState {
            max_steps: self.max_steps,
            elapsed: self.elapsed,
            done: self.done,
        };
        self.inner.snapshot()?.push_wrapper("TimeLimit", &layer)
    }
    fn restore(&mut self, snapshot: &EnvSnapshot) -> Result<()> {
        let (layer, inner): (TimeLimitState, _) = snapshot.pop_wrapper("TimeLimit", self.id())?;
        if layer.max_steps != self.max_steps {
            return Err(Error::invalid(
                "snapshot TimeLimit max_steps",
                layer.max_steps,
                format!("must be {}, this env's limit", self.max_steps),
            ));
        }
        self.inner.restore(&inner)?;
        self.elapsed = layer.elapsed;
        self.done = layer.done;
        Ok(())
    }
}

/// A [`TimeLimit`]'s layer of an [`EnvSnapshot`].
#[derive(serde::Serialize, serde::Deserialize)]
struct TimeLimitState {
    max_steps: usize,
    elapsed: usize,
    done: bool,
}

/// Running statistics of finished episodes: return and length, like gymnasium's
/// `RecordEpisodeStatistics`.
#[derive(Debug, Clone, Default, serde::Serialize, serde::Deserialize)]
pub struct EpisodeStats {
    current_return: f64,
    current_length: usize,
    /// Returns of the finished episodes, in order.
    pub returns: Vec<f64>,
    /// Lengths of the finished episodes, in order.
    pub lengths: Vec<usize>,
}

impl EpisodeStats {
    /// Records one step; closes the episode when `done`.
    pub fn record(&mut self, reward: f64, done: bool) {
        self.current_return += reward;
        self.current_length += 1;
        if done {
            self.returns.push(self.current_return);
            self.lengths.push(self.current_length);
            self.current_return = 0.0;
            self.current_length = 0;
        }
    }

    /// Forgets finished episodes (the one in progress is kept).
    pub fn clear_finished(&mut self) {
        self.returns.clear();
        self.lengths.clear();
    }

    /// Mean return of the finished episodes, `None` if there are none.
    pub fn mean_return(&self) -> Option<f64> {
        mean(&self.returns)
    }

    /// Mean length of the finished episodes, `None` if there are none.
    pub fn mean_length(&self) -> Option<f64> {
        let l: Vec<f64> = self.lengths.iter().map(|&l| l as f64).collect();
        mean(&l)
    }
}

fn mean(v: &[f64]) -> Option<f64> {
    (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
}

/// Short names accepted by [`make`], with the registry ids they stand for.
pub const ENV_NAMES: &[(&str, &str)] = &[
    ("cartpole", "CartPole-v1"),
    ("pendulum", "Pendulum-v1"),
    ("acrobot", "Acrobot-v1"),
    ("short-corridor", "ShortCorridor"),
    ("dyna-maze", "DynaMaze"),
    ("blocking-maze", "BlockingMaze"),
    ("shortcut-maze", "ShortcutMaze"),
    ("robot-cartpole", "RapierCartPole-v0"),
    ("robot-cartpole-continuous", "RapierCartPoleContinuous-v0"),
    ("robot-pendulum", "RapierPendulum-v0"),
    ("robot-acrobot", "RapierAcrobot-v0"),
    ("robot-reacher", "RapierReacher-v0"),
    ("robot-hopper", "RapierHopper-v0"),
];

/// Builds an env by short name or registry id, wrapped in [`TimeLimit`] with the registry's
/// episode limit (CartPole-v1 500, Pendulum-v1 200, Acrobot-v1 500; each robot's in
/// [`robots`]), as gymnasium's `make` does. Sutton & Barto's mazes ([`tabular::GridMaze`]) have
/// no time limit, as in the book.
pub fn make(name: &str) -> Result<Box<dyn Env>> {
    fn limited<E: Env + 'static>(env: E) -> Result<Box<dyn Env>> {
        let limit = env.max_episode_steps().unwrap_or(usize::MAX);
        Ok(Box::new(TimeLimit::new(env, limit)?))
    }
    let short = ENV_NAMES
        .iter()
        .find(|(short, id)| name.eq_ignore_ascii_case(short) || name == *id)
        .map(|(short, _)| *short);
    match short {
        Some("cartpole") => limited(classic::CartPole::new()),
        Some("pendulum") => limited(classic::Pendulum::new()),
        Some("acrobot") => limited(classic::Acrobot::new()),
        Some("robot-cartpole") => limited(robots::RapierCartPole::new()),
        Some("robot-cartpole-continuous") => limited(robots::RapierCartPole::continuous()),
        Some("robot-pendulum") => limited(robots::RapierPendulum::new()),
        Some("robot-acrobot") => limited(robots::RapierAcrobot::new()),
        Some("robot-reacher") => limited(robots::RapierReacher::new()),
        Some("robot-hopper") => limited(robots::RapierHopper::new()),
        Some("short-corridor") => Ok(Box::new(TimeLimit::new(
            tabular::short_corridor(),
            tabular::SHORT_CORRIDOR_MAX_STEPS,
        )?)),
        Some("dyna-maze") => Ok(Box::new(tabular::GridMaze::dyna_maze())),
        Some("blocking-maze") => Ok(Box::new(tabular::GridMaze::blocking_maze())),
        Some("shortcut-maze") => Ok(Box::new(tabular::GridMaze::shortcut_maze())),
        _ => {
            let names: Vec<&str> = ENV_NAMES.iter().map(|(s, _)| *s).collect();
            Err(Error::invalid(
                "env",
                name,
                format!("must be one of {}", names.join(", ")),
            ))
        }
    }
}
