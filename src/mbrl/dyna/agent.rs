//! The Dyna-Q agent: ε-greedy acting, the TD update, one real step of the lecture's loop, and
//! the planning updates from the learned model.

use nalgebra::DMatrix;
use rand::RngExt;

use super::config::{DynaConfig, EpisodeLog, Transition};
use super::model::{Outcome, TabularModel};
use super::DynaRun;
use crate::env::{Action, Env, Space};
use crate::error::{Error, Result};
use crate::Rng;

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

    /// The finished run: its configuration, episode logs and action values.
    pub fn into_run(self) -> DynaRun {
        DynaRun {
            config: self.config,
            logs: self.logs,
            q: self.q,
        }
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
