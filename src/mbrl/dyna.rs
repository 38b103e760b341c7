//! Dyna-Q and Dyna-Q+ on a finite state and action space — the lecture's "Dyna Architecture:
//! Finite State/Action Space" box, which is Sutton & Barto's Tabular Dyna-Q (§8.2).
//!
//! For each real time step `t`:
//!
//! 1. **act**: `A_t ~ π(·|X_t)`, ε-greedy in `Q` (ties broken at random); receive
//!    `X'_t ~ P*(·|X_t, A_t)` and `R_t` from the real world;
//! 2. **learn the model**: the maximum-likelihood estimate from counts
//!    `P̂(x'|x,a) = #{X'_i = x', X_i = x, A_i = a} / #{X_i = x, A_i = a}` and the mean reward
//!    `r̂(x,a)` ([`MleModel`]), or Sutton & Barto's deterministic model that remembers the last
//!    outcome ([`LastSeenModel`]);
//! 3. **TD update from the real sample**:
//!    `Q(X_t,A_t) ← Q(X_t,A_t) + α (R_t + γ max_a' Q(X'_t,a') − Q(X_t,A_t))`;
//! 4. **plan**, `p` times: draw `X̃ ~ ν̃` (a state visited before) and `Ã` (an action tried there
//!    before), `X̃' ~ P̂(·|X̃,Ã)`, `r̃ = r̂(X̃,Ã)`, and make the same TD update on `(X̃, Ã, r̃, X̃')`.
//!
//! The lecture writes the TD target with the policy's expectation `Σ_a' π(a'|X') Q(X',a')`; with
//! `π` greedy in `Q` that is the `max` of Q-learning, which Tabular Dyna-Q uses.
//!
//! **Dyna-Q+** (S&B §8.3) adds the exploration bonus `r̃ + κ√τ` in planning, `τ` the number of real
//! steps since `Ã` was last tried in `X̃`, and lets planning pick actions never tried in `X̃`,
//! which the model takes to lead back to `X̃` with reward 0 (S&B's footnote).
//!
//! Acting and planning draw from separate random streams, so the number of planning steps `p`
//! does not change the real trajectory's randomness: while every reward is 0 and `Q` is all zero,
//! planning leaves `Q` at zero and every `p` takes the same real steps.

use nalgebra::DMatrix;
use rand::RngExt;

use crate::env::{Action, Env, Space};
use crate::error::{check_in_range, Error, Result};
use crate::Rng;

/// One transition as the model stores and replays it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Outcome {
    /// The reward `r`.
    pub reward: f64,
    /// The next state `x'`.
    pub next: usize,
    /// True if `x'` is terminal (no bootstrapping past it).
    pub terminal: bool,
}

/// A learned model of a finite MDP: `P̂(x'|x,a)` and `r̂(x,a)` from the real transitions seen.
pub trait TabularModel: Send + Sync {
    /// Records the real transition `(x, a) → outcome`.
    fn update(&mut self, x: usize, a: usize, outcome: Outcome);
    /// A simulated transition `x' ~ P̂(·|x,a)` with reward `r̂(x,a)`; `None` if `(x, a)` was
    /// never tried.
    fn sample(&self, x: usize, a: usize, rng: &mut Rng) -> Option<Outcome>;
    /// `P̂(next|x,a)` (0 for a pair never tried).
    fn p(&self, x: usize, a: usize, next: usize) -> f64;
    /// `r̂(x,a)` (0 for a pair never tried).
    fn r(&self, x: usize, a: usize) -> f64;
    /// How many times `(x, a)` was tried.
    fn count(&self, x: usize, a: usize) -> usize;
}

/// The maximum-likelihood model of the lecture:
/// `P̂(x'|x,a) = #{X'_i = x', X_i = x, A_i = a} / #{X_i = x, A_i = a}`, `r̂(x,a)` = the mean of
/// the rewards seen after `(x, a)`. Sampling draws `x'` from the empirical distribution (without
/// touching the random stream when only one outcome was ever seen, so on a deterministic world it
/// replays exactly as [`LastSeenModel`] does).
#[derive(Debug, Clone, PartialEq)]
pub struct MleModel {
    n_actions: usize,
    /// `#{X_i = x, A_i = a}` at index `x · A + a`.
    counts: Vec<usize>,
    /// The sum of the rewards seen after `(x, a)`.
    reward_sums: Vec<f64>,
    /// `(x', terminal, count)` for every outcome seen after `(x, a)`, in order of first sight.
    outcomes: Vec<Vec<(usize, bool, usize)>>,
}

impl MleModel {
    /// An empty model of `n_states × n_actions` pairs.
    pub fn new(n_states: usize, n_actions: usize) -> Self {
        MleModel {
            n_actions,
            counts: vec![0; n_states * n_actions],
            reward_sums: vec![0.0; n_states * n_actions],
            outcomes: vec![Vec::new(); n_states * n_actions],
        }
    }
}

impl TabularModel for MleModel {
    fn update(&mut self, x: usize, a: usize, o: Outcome) {
        let i = x * self.n_actions + a;
        self.counts[i] += 1;
        self.reward_sums[i] += o.reward;
        match self.outcomes[i]
            .iter_mut()
            .find(|(next, terminal, _)| (*next, *terminal) == (o.next, o.terminal))
        {
            Some((_, _, count)) => *count += 1,
            None => self.outcomes[i].push((o.next, o.terminal, 1)),
        }
    }

    fn sample(&self, x: usize, a: usize, rng: &mut Rng) -> Option<Outcome> {
        let i = x * self.n_actions + a;
        let seen = &self.outcomes[i];
        let (next, terminal) = match seen.as_slice() {
            [] => return None,
            [(next, terminal, _)] => (*next, *terminal),
            _ => {
                // The k-th of the `n` recorded transitions, k uniform: x' with probability P̂.
                let mut k = rng.random_range(0..self.counts[i]);
                let &(next, terminal, _) = seen
                    .iter()
                    .find(|(_, _, count)| {
                        let hit = k < *count;
                        k = k.saturating_sub(*count);
                        hit
                    })
                    .expect("the counts sum to the total");
                (next, terminal)
            }
        };
        Some(Outcome {
            reward: self.r(x, a),
            next,
            terminal,
        })
    }

    fn p(&self, x: usize, a: usize, next: usize) -> f64 {
        let i = x * self.n_actions + a;
        let hits: usize = self.outcomes[i]
            .iter()
            .filter(|(n, _, _)| *n == next)
            .map(|(_, _, c)| c)
            .sum();
        if self.counts[i] == 0 {
            0.0
        } else {
            hits as f64 / self.counts[i] as f64
        }
    }

    fn r(&self, x: usize, a: usize) -> f64 {
        let i = x * self.n_actions + a;
        if self.counts[i] == 0 {
            0.0
        } else {
            self.reward_sums[i] / self.counts[i] as f64
        }
    }

    fn count(&self, x: usize, a: usize) -> usize {
        self.counts[x * self.n_actions + a]
    }
}

/// Sutton & Barto's deterministic model for the mazes: `(x, a)` leads to the outcome last seen
/// after it (`P̂(x'|x,a) = 1` for that `x'`). In a world that changes, it forgets the old
/// outcome at once, where the maximum-likelihood model would average old and new.
#[derive(Debug, Clone, PartialEq)]
pub struct LastSeenModel {
    n_actions: usize,
    last: Vec<Option<Outcome>>,
    counts: Vec<usize>,
}

impl LastSeenModel {
    /// An empty model of `n_states × n_actions` pairs.
    pub fn new(n_states: usize, n_actions: usize) -> Self {
        LastSeenModel {
            n_actions,
            last: vec![None; n_states * n_actions],
            counts: vec![0; n_states * n_actions],
        }
    }
}

impl TabularModel for LastSeenModel {
    fn update(&mut self, x: usize, a: usize, outcome: Outcome) {
        let i = x * self.n_actions + a;
        self.last[i] = Some(outcome);
        self.counts[i] += 1;
    }

    fn sample(&self, x: usize, a: usize, _rng: &mut Rng) -> Option<Outcome> {
        self.last[x * self.n_actions + a]
    }

    fn p(&self, x: usize, a: usize, next: usize) -> f64 {
        match self.last[x * self.n_actions + a] {
            Some(o) if o.next == next => 1.0,
            _ => 0.0,
        }
    }

    fn r(&self, x: usize, a: usize) -> f64 {
        self.last[x * self.n_actions + a].map_or(0.0, |o| o.reward)
    }

    fn count(&self, x: usize, a: usize) -> usize {
        self.counts[x * self.n_actions + a]
    }
}

/// Which model Dyna learns.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
#[cfg_attr(feature = "cli", derive(clap::ValueEnum))]
pub enum ModelKind {
    /// [`MleModel`]: counts → `P̂(x'|x,a)`, mean reward (the lecture's).
    Mle,
    /// [`LastSeenModel`]: the last outcome seen (Sutton & Barto's, for the mazes).
    #[cfg_attr(feature = "cli", value(alias = "last_seen"))]
    LastSeen,
}

impl std::fmt::Display for ModelKind {
    /// `mle` or `last-seen`.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            ModelKind::Mle => "mle",
            ModelKind::LastSeen => "last-seen",
        })
    }
}

impl std::str::FromStr for ModelKind {
    type Err = Error;

    /// Parses `mle` or `last-seen`.
    fn from_str(name: &str) -> Result<Self> {
        match name {
            "mle" => Ok(ModelKind::Mle),
            "last-seen" | "last_seen" => Ok(ModelKind::LastSeen),
            other => Err(Error::invalid(
                "model",
                other,
                "must be one of mle, last-seen",
            )),
        }
    }
}

impl ModelKind {
    /// An empty model of this kind.
    pub fn build(self, n_states: usize, n_actions: usize) -> Box<dyn TabularModel> {
        match self {
            ModelKind::Mle => Box::new(MleModel::new(n_states, n_actions)),
            ModelKind::LastSeen => Box::new(LastSeenModel::new(n_states, n_actions)),
        }
    }
}

/// Dyna-Q's settings. [`DynaConfig::default`] is Sutton & Barto's Figure 8.2 agent with 5
/// planning steps: `γ = 0.95`, `α = 0.1`, `ε = 0.1`, 50 episodes of the Dyna maze.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct DynaConfig {
    /// Env name for [`crate::env::make`] (used by [`train`]).
    pub env: String,
    /// Seed of the acting stream; the planning stream and the env's reset seed derive from it.
    pub seed: u64,
    /// Episodes [`train`] runs.
    pub episodes: usize,
    /// Discount `γ ∈ [0, 1]`.
    pub gamma: f64,
    /// TD step size `α ∈ (0, 1]`.
    pub alpha: f64,
    /// Exploration `ε ∈ [0, 1]` of the ε-greedy policy.
    pub epsilon: f64,
    /// Planning updates `p` per real step (0: plain Q-learning).
    pub planning_steps: usize,
    /// The model learned from real transitions.
    pub model: ModelKind,
    /// Dyna-Q+'s bonus weight `κ ≥ 0` in `r̃ + κ√τ`; 0 is plain Dyna-Q, `κ > 0` also lets
    /// planning try actions never taken in a state.
    pub kappa: f64,
}

impl Default for DynaConfig {
    fn default() -> Self {
        DynaConfig {
            env: "dyna-maze".into(),
            seed: 1,
            episodes: 50,
            gamma: 0.95,
            alpha: 0.1,
            epsilon: 0.1,
            planning_steps: 5,
            model: ModelKind::Mle,
            kappa: 0.0,
        }
    }
}

impl DynaConfig {
    /// Checks every field's range (the env name is checked when it is made).
    pub fn validate(&self) -> Result<()> {
        check_in_range("gamma", self.gamma, 0.0, 1.0)?;
        check_in_range("epsilon", self.epsilon, 0.0, 1.0)?;
        if !(self.alpha > 0.0 && self.alpha <= 1.0) {
            return Err(Error::invalid("alpha", self.alpha, "must be in (0, 1]"));
        }
        if !(self.kappa.is_finite() && self.kappa >= 0.0) {
            return Err(Error::invalid(
                "kappa",
                self.kappa,
                "must be a finite number ≥ 0",
            ));
        }
        crate::error::check_at_least("episodes", self.episodes, 1)
    }

    /// The algorithm's name: `dyna-q`, or `dyna-q+` when `κ > 0`.
    pub fn algorithm(&self) -> &'static str {
        if self.kappa > 0.0 {
            "dyna-q+"
        } else {
            "dyna-q"
        }
    }
}

/// One real step, as [`DynaQ::step`] took it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Transition {
    /// `X_t`.
    pub state: usize,
    /// `A_t`.
    pub action: usize,
    /// `R_t`.
    pub reward: f64,
    /// `X'_t`.
    pub next: usize,
    /// The episode ended in a terminal state.
    pub terminated: bool,
    /// The episode was cut by a time limit.
    pub truncated: bool,
}

/// One finished episode.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct EpisodeLog {
    /// Episode index, from 0.
    pub episode: usize,
    /// Real steps taken so far, all episodes.
    pub env_steps: usize,
    /// The episode's (undiscounted) return.
    #[serde(rename = "return")]
    pub episode_return: f64,
    /// The episode's length in steps.
    pub length: usize,
}

/// A Dyna-Q (or Dyna-Q+) agent: the table `Q`, the learned model, and the two random streams.
pub struct DynaQ {
    config: DynaConfig,
    n_actions: usize,
    q: DMatrix<f64>,
    model: Box<dyn TabularModel>,
    /// `ν̃`'s support: the states acted in, in order of first visit...
    visited: Vec<usize>,
    /// ...and for each state the actions tried there, in order of first try.
    tried: Vec<Vec<usize>>,
    /// The real step at which `(x, a)` was last tried (index `x · A + a`; 0 if never).
    last_tried: Vec<usize>,
    /// Real steps taken.
    time: usize,
    act_rng: Rng,
    plan_rng: Rng,
    env_seed: u64,
    started: bool,
    state: Option<usize>,
    obs: Vec<f64>,
    episode_return: f64,
    episode_length: usize,
    logs: Vec<EpisodeLog>,
}

impl DynaQ {
    /// A fresh agent for `n_states × n_actions` with `Q = 0` and an empty model.
    ///
    /// The acting stream is seeded with `config.seed`; the planning stream is the same generator
    /// jumped ahead by 2¹²⁸ steps (so the two never overlap), and the env's reset seed is drawn
    /// from a third, long-jumped copy.
    pub fn new(config: &DynaConfig, n_states: usize, n_actions: usize) -> Result<Self> {
        config.validate()?;
        crate::error::check_at_least("n_states", n_states, 1)?;
        crate::error::check_at_least("n_actions", n_actions, 1)?;
        let act_rng = crate::seeded(config.seed);
        let mut plan_rng = act_rng.clone();
        plan_rng.jump();
        let mut env_rng = act_rng.clone();
        env_rng.long_jump();
        Ok(DynaQ {
            config: config.clone(),
            n_actions,
            q: DMatrix::zeros(n_states, n_actions),
            model: config.model.build(n_states, n_actions),
            visited: Vec::new(),
            tried: vec![Vec::new(); n_states],
            last_tried: vec![0; n_states * n_actions],
            time: 0,
            act_rng,
            plan_rng,
            env_seed: env_rng.random(),
            started: false,
            state: None,
            obs: vec![0.0],
            episode_return: 0.0,
            episode_length: 0,
            logs: Vec::new(),
        })
    }

    /// The agent with `model` as its learned model in place of the one `config.model` names (e.g.
    /// a student's maximum-likelihood model). Call it before the first step: it replaces what
    /// the model has learned so far.
    pub fn with_model(mut self, model: Box<dyn TabularModel>) -> Self {
        self.model = model;
        self
    }

    /// A fresh agent sized for `env`, which must have discrete observations and actions.
    pub fn for_env(config: &DynaConfig, env: &dyn Env) -> Result<Self> {
        match (env.observation_space(), env.action_space()) {
            (Space::Discrete { n: states }, Space::Discrete { n: actions }) => {
                Self::new(config, states, actions)
            }
            (obs, act) => Err(Error::invalid(
                "env",
                env.id(),
                format!(
                    "Dyna-Q needs discrete observations and actions (a tabular env such as \
                     dyna-maze); this one has {} and {}",
                    obs.describe(),
                    act.describe()
                ),
            )),
        }
    }

    /// The configuration.
    pub fn config(&self) -> &DynaConfig {
        &self.config
    }

    /// The action values `Q(x, a)` (`n_states × n_actions`).
    pub fn q(&self) -> &DMatrix<f64> {
        &self.q
    }

    /// The learned model.
    pub fn model(&self) -> &dyn TabularModel {
        self.model.as_ref()
    }

    /// Real steps taken so far.
    pub fn time(&self) -> usize {
        self.time
    }

    /// The states visited so far, in the order first visited (planning's `ν̃`).
    pub fn visited(&self) -> &[usize] {
        &self.visited
    }

    /// For every state, the actions tried there so far, in the order first tried.
    pub fn tried_actions(&self) -> &[Vec<usize>] {
        &self.tried
    }

    /// The planning stream in its current state (what the next planning update draws from).
    pub fn planning_rng(&self) -> &Rng {
        &self.plan_rng
    }

    /// The finished episodes.
    pub fn logs(&self) -> &[EpisodeLog] {
        &self.logs
    }

    /// `A ~ π(·|x)`, ε-greedy in `Q` from the acting stream: with probability `ε` a uniform
    /// action, otherwise `argmax_a Q(x, a)` with ties broken uniformly at random (with `Q`
    /// all zero this is a random walk).
    pub fn act(&mut self, x: usize) -> usize {
        let rng = &mut self.act_rng;
        if rng.random::<f64>() < self.config.epsilon {
            return rng.random_range(0..self.n_actions);
        }
        let row = self.q.row(x);
        let best = row.max();
        let ties = row.iter().filter(|&&v| v == best).count();
        let pick = if ties > 1 {
            rng.random_range(0..ties)
        } else {
            0
        };
        row.iter()
            .enumerate()
            .filter(|(_, &v)| v == best)
            .nth(pick)
            .map(|(a, _)| a)
            .expect("at least one action attains the maximum")
    }

    /// The TD(0) / Q-learning update `Q(x,a) ← Q(x,a) + α (r + γ max_a' Q(x',a') − Q(x,a))`, with
    /// no bootstrapping past a terminal `x'`.
    pub fn td_update(&mut self, x: usize, a: usize, r: f64, next: usize, terminal: bool) {
        let next_value = if terminal {
            0.0
        } else {
            self.q.row(next).max()
        };
        let target = r + self.config.gamma * next_value;
        self.q[(x, a)] += self.config.alpha * (target - self.q[(x, a)]);
    }

    // ANCHOR: dyna_q
    /// One real time step of the lecture's loop, then `p` planning updates ([`DynaQ::plan`]).
    /// Starts an episode first if none is running (the first reset seeds the env).
    pub fn step(&mut self, env: &mut dyn Env) -> Result<Transition> {
        let x = match self.state {
            Some(x) => x,
            None => self.start_episode(env)?,
        };
        // Take A_t ~ π(·|X_t); receive X'_t ~ P*(·|X_t, A_t) and R_t from the real world.
        let a = self.act(x);
        let out = env.step_into(&Action::Discrete(a), &mut self.obs)?;
        let next = self.observed_state(env)?;
        if !out.reward.is_finite() {
            return Err(Error::NonFinite {
                quantity: "reward".into(),
                iteration: self.time,
            });
        }
        self.time += 1;
        // Update the model P̂, r̂ (and the record of what was tried where, and when).
        let outcome = Outcome {
            reward: out.reward,
            next,
            terminal: out.terminated,
        };
        self.model.update(x, a, outcome);
        self.remember(x, a);
        // Update Q from the real sample.
        self.td_update(x, a, out.reward, next, out.terminated);
        // Plan: p updates from samples of the model.
        self.plan();
        // X_{t+1} ← X'_t.
        self.episode_return += out.reward;
        self.episode_length += 1;
        self.state = if out.done() {
            self.finish_episode();
            None
        } else {
            Some(next)
        };
        Ok(Transition {
            state: x,
            action: a,
            reward: out.reward,
            next,
            terminated: out.terminated,
            truncated: out.truncated,
        })
    }
    // ANCHOR_END: dyna_q

    // ANCHOR: planning
    /// `p` planning updates: draw `X̃ ~ ν̃` (uniform over the states visited) and `Ã` (uniform
    /// over the actions tried in `X̃`; for Dyna-Q+ over all actions), `X̃' ~ P̂(·|X̃,Ã)`,
    /// `r̃ = r̂(X̃,Ã)` (+ `κ√τ` for Dyna-Q+), and make the TD update. Uses only the planning stream.
    pub fn plan(&mut self) {
        self.plan_steps(self.config.planning_steps);
    }

    /// `n` planning updates as in [`DynaQ::plan`] (the exercise checker calls it with its own
    /// `n`).
    pub fn plan_steps(&mut self, n: usize) {
        if self.visited.is_empty() {
            return;
        }
        let plus = self.config.kappa > 0.0;
        for _ in 0..n {
            // Draw a simulated state X̃ ~ ν̃ and an action Ã.
            let x = self.visited[self.plan_rng.random_range(0..self.visited.len())];
            let a = if plus {
                self.plan_rng.random_range(0..self.n_actions)
            } else {
                let tried = &self.tried[x];
                tried[self.plan_rng.random_range(0..tried.len())]
            };
            // X̃' ~ P̂(·|X̃,Ã), r̃ = r̂(X̃,Ã); an untried action (Dyna-Q+ only) leads back to X̃
            // with reward 0.
            let o = self
                .model
                .sample(x, a, &mut self.plan_rng)
                .unwrap_or(Outcome {
                    reward: 0.0,
                    next: x,
                    terminal: false,
                });
            // Dyna-Q+'s bonus κ√τ, τ = real steps since Ã was last tried in X̃.
            let tau = (self.time - self.last_tried[x * self.n_actions + a]) as f64;
            let bonus = self.config.kappa * tau.sqrt();
            self.td_update(x, a, o.reward + bonus, o.next, o.terminal);
        }
    }
    // ANCHOR_END: planning

    /// Runs real steps until the current episode ends (starting one if none is running).
    pub fn episode(&mut self, env: &mut dyn Env) -> Result<EpisodeLog> {
        loop {
            let t = self.step(env)?;
            if t.terminated || t.truncated {
                return Ok(*self.logs.last().expect("an episode just finished"));
            }
        }
    }

    /// Runs `steps` real steps, across episode boundaries (an episode in progress at the end is
    /// left running), and returns the reward of each.
    pub fn run_steps(&mut self, env: &mut dyn Env, steps: usize) -> Result<Vec<f64>> {
        (0..steps).map(|_| Ok(self.step(env)?.reward)).collect()
    }

    fn start_episode(&mut self, env: &mut dyn Env) -> Result<usize> {
        let seed = (!self.started).then_some(self.env_seed);
        self.started = true;
        env.reset_into(seed, &mut self.obs);
        self.observed_state(env)
    }

    fn observed_state(&self, env: &dyn Env) -> Result<usize> {
        let s = self.obs[0];
        if s >= 0.0 && s.fract() == 0.0 && (s as usize) < self.q.nrows() {
            Ok(s as usize)
        } else {
            Err(Error::invalid(
                format!("{} observation", env.id()),
                s,
                format!("must be a state index in 0..{}", self.q.nrows()),
            ))
        }
    }

    fn remember(&mut self, x: usize, a: usize) {
        if self.tried[x].is_empty() {
            self.visited.push(x);
        }
        if !self.tried[x].contains(&a) {
            self.tried[x].push(a);
        }
        self.last_tried[x * self.n_actions + a] = self.time;
    }

    fn finish_episode(&mut self) {
        self.logs.push(EpisodeLog {
            episode: self.logs.len(),
            env_steps: self.time,
            episode_return: self.episode_return,
            length: self.episode_length,
        });
        self.episode_return = 0.0;
        self.episode_length = 0;
    }
}

/// A finished [`train`] run.
pub struct DynaRun {
    /// The configuration.
    pub config: DynaConfig,
    /// One entry per episode.
    pub logs: Vec<EpisodeLog>,
    /// The final action values.
    pub q: DMatrix<f64>,
}

/// Trains a fresh agent on `config.env` for `config.episodes` episodes, calling `on_episode`
/// after each.
pub fn train(config: &DynaConfig, on_episode: &mut dyn FnMut(&EpisodeLog)) -> Result<DynaRun> {
    config.validate()?;
    let mut env = crate::env::make(&config.env)?;
    let mut agent = DynaQ::for_env(config, env.as_ref())?;
    for _ in 0..config.episodes {
        on_episode(&agent.episode(env.as_mut())?);
    }
    Ok(DynaRun {
        config: agent.config.clone(),
        logs: agent.logs,
        q: agent.q,
    })
}
