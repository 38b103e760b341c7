//! `N` copies of an env stepped together, as gymnasium's vector envs.
//!
//! **Auto-reset happens within the step** that ends an episode (gymnasium 0.29 / SB3
//! convention, not gymnasium 1.x's "next step"): the returned observation of a finished copy is
//! the first observation of its next episode, and the observation that ended the episode is kept
//! in [`VecStep::final_obs`] so that a truncated episode can still be bootstrapped from
//! `V(final_obs)`.
//!
//! Copy `i` is seeded once with `seed + i` and afterwards continues its own RNG stream, so the
//! result does not depend on whether the copies are stepped one after the other or in parallel
//! (rayon), nor on the number of threads: [`Parallelism`] changes speed, never numbers.
//!
//! A vectorized step costs what its copies' steps cost. [`VecEnv::step_into`] refills a
//! caller-owned [`VecStep`] and allocates nothing once the buffers have their size (a finished
//! episode's final observation reuses a buffer too); [`VecEnv::step`] is its allocating form.
//! Parallel stepping engages by itself only for envs whose [`Env::step_cost`] is
//! [`StepCost::Heavy`]: for a step of tens of nanoseconds the thread hand-off costs a hundred
//! times the step.

use rayon::prelude::*;

use super::{Action, Env, EnvSnapshot, Space, StepCost, StepOutcome};
use crate::error::{check_at_least, Error, Result};

/// What one vectorized step reports, one entry per copy.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct VecStep {
    /// Rewards.
    pub rewards: Vec<f64>,
    /// Terminated flags.
    pub terminated: Vec<bool>,
    /// Truncated flags.
    pub truncated: Vec<bool>,
    /// For copies whose episode ended in this step, the observation that ended it.
    pub final_obs: Vec<Option<Vec<f64>>>,
}

impl VecStep {
    /// True if copy `i`'s episode ended in this step (terminated or truncated).
    pub fn done(&self, i: usize) -> bool {
        self.terminated[i] || self.truncated[i]
    }

    /// The last observation of copy `i`'s episode if it was truncated (not terminated) in this
    /// step: the state a truncated episode's return is bootstrapped from. `None` otherwise.
    pub fn truncated_final_obs(&self, i: usize) -> Result<Option<&[f64]>> {
        if !self.truncated[i] || self.terminated[i] {
            return Ok(None);
        }
        match &self.final_obs[i] {
            Some(obs) => Ok(Some(obs)),
            None => Err(Error::invalid(
                "final_obs",
                "missing",
                "a finished episode keeps its last observation",
            )),
        }
    }

    /// Gives every field `n` entries (no allocation once it has had them).
    #[inline]
    fn fit(&mut self, n: usize) {
        if self.rewards.len() != n
            || self.terminated.len() != n
            || self.truncated.len() != n
            || self.final_obs.len() != n
        {
            self.rewards.resize(n, 0.0);
            self.terminated.resize(n, false);
            self.truncated.resize(n, false);
            self.final_obs.resize(n, None);
        }
    }
}

/// How a [`VecEnv`] steps its copies. Every choice gives bitwise the same results.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Hash)]
pub enum Parallelism {
    /// In parallel exactly when it pays: some copy's [`Env::step_cost`] is [`StepCost::Heavy`],
    /// there are at least two copies, and rayon's pool has at least two threads.
    #[default]
    Auto,
    /// One copy after the other on the calling thread.
    Sequential,
    /// On rayon's thread pool, whatever the step costs.
    Parallel,
}

/// One copy, with what its stepping leaves behind for the gathering pass when the copies are
/// stepped on other threads.
struct Slot {
    env: Box<dyn Env>,
    /// The outcome of the last parallel step, or its error, until gathered.
    outcome: Result<StepOutcome>,
    /// The observation that ended the episode, when the last parallel step ended one
    /// (`obs_dim` entries, allocated once).
    last_obs: Vec<f64>,
    /// A final-observation buffer handed back by a step that ended no episode, kept for the next
    /// one that does, so that episode ends allocate nothing either.
    spare: Option<Vec<f64>>,
}

impl Slot {
    /// Steps the copy on a worker thread; a finished episode is saved in `last_obs` and reset
    /// within the step.
    fn step_apart(&mut self, action: &Action, obs: &mut [f64]) {
        let outcome = self.env.step_into(action, obs);
        if matches!(outcome, Ok(o) if o.done()) {
            self.last_obs.copy_from_slice(obs);
            self.env.reset_into(None, obs);
        }
        self.outcome = outcome;
    }
}

/// Writes copy `i`'s outcome `o` into `out`; `ended` is the observation the step ended in,
/// kept as the final one if the episode ended. `spare` holds a buffer between episode ends.
#[inline(always)]
fn record(
    i: usize,
    o: StepOutcome,
    ended: &[f64],
    spare: &mut Option<Vec<f64>>,
    out: &mut VecStep,
) {
    out.rewards[i] = o.reward;
    out.terminated[i] = o.terminated;
    out.truncated[i] = o.truncated;
    let final_obs = &mut out.final_obs[i];
    if o.done() {
        keep_final(final_obs, spare, ended);
    } else if final_obs.is_some() {
        *spare = final_obs.take();
    }
}

/// Copies `ended` into `final_obs`, reusing its buffer or the spare one.
#[cold]
fn keep_final(final_obs: &mut Option<Vec<f64>>, spare: &mut Option<Vec<f64>>, ended: &[f64]) {
    let mut buffer = final_obs
        .take()
        .or_else(|| spare.take())
        .unwrap_or_default();
    buffer.clear();
    buffer.extend_from_slice(ended);
    *final_obs = Some(buffer);
}

/// `N` copies of one env with auto-reset.
pub struct VecEnv {
    slots: Vec<Slot>,
    obs: Vec<f64>,
    obs_dim: usize,
    parallelism: Parallelism,
    /// The costliest copy's [`Env::step_cost`].
    step_cost: StepCost,
}

impl VecEnv {
    /// Builds `n` copies with `make` and resets copy `i` with seed `seed + i`.
    pub fn new<F>(make: F, n: usize, seed: u64) -> Result<Self>
    where
        F: Fn() -> Result<Box<dyn Env>>,
    {
        check_at_least("num_envs", n, 1)?;
        let envs = (0..n).map(|_| make()).collect::<Result<Vec<_>>>()?;
        let obs_dim = envs[0].observation_space().dim();
        let step_cost = envs.iter().map(|e| e.step_cost()).max().unwrap_or_default();
        let slots = envs
            .into_iter()
            .map(|env| Slot {
                env,
                outcome: Ok(StepOutcome::default()),
                last_obs: vec![0.0; obs_dim],
                spare: None,
            })
            .collect();
        let mut v = VecEnv {
            slots,
            obs: vec![0.0; n * obs_dim],
            obs_dim,
            parallelism: Parallelism::Auto,
            step_cost,
        };
        v.reset(seed);
        Ok(v)
    }

    /// Resets every copy, copy `i` with seed `seed + i`.
    pub fn reset(&mut self, seed: u64) {
        let d = self.obs_dim;
        for (i, (slot, obs)) in self
            .slots
            .iter_mut()
            .zip(self.obs.chunks_mut(d))
            .enumerate()
        {
            slot.env.reset_into(Some(seed.wrapping_add(i as u64)), obs);
        }
    }

    /// Overrides [`Parallelism::Auto`]: `true` steps the copies on rayon's thread pool, `false`
    /// one after the other (bitwise the same results either way).
    pub fn set_parallel(&mut self, parallel: bool) {
        self.parallelism = if parallel {
            Parallelism::Parallel
        } else {
            Parallelism::Sequential
        };
    }

    /// Sets how the copies are stepped ([`Parallelism::Auto`] unless set).
    pub fn set_parallelism(&mut self, parallelism: Parallelism) {
        self.parallelism = parallelism;
    }

    /// How the copies are stepped, as set.
    pub fn parallelism(&self) -> Parallelism {
        self.parallelism
    }

    /// The costliest copy's [`Env::step_cost`], which [`Parallelism::Auto`] decides by.
    pub fn step_cost(&self) -> StepCost {
        self.step_cost
    }

    /// True if the next step runs the copies on rayon's pool: [`Parallelism`] resolved against
    /// the step cost and the threads of the pool the call runs in.
    pub fn steps_in_parallel(&self) -> bool {
        match self.parallelism {
            Parallelism::Sequential => false,
            Parallelism::Parallel => true,
            Parallelism::Auto => {
                self.step_cost == StepCost::Heavy
                    && self.slots.len() >= 2
                    && rayon::current_num_threads() >= 2
            }
        }
    }

    /// Number of copies.
    pub fn num_envs(&self) -> usize {
        self.slots.len()
    }

    /// The observation space of one copy.
    pub fn observation_space(&self) -> Space {
        self.slots[0].env.observation_space()
    }

    /// The action space of one copy.
    pub fn action_space(&self) -> Space {
        self.slots[0].env.action_space()
    }

    /// Current observations, copy after copy (`obs_dim × num_envs`, column-major).
    pub fn obs(&self) -> &[f64] {
        &self.obs
    }

    /// Current observation of copy `i`.
    pub fn obs_of(&self, i: usize) -> &[f64] {
        &self.obs[i * self.obs_dim..(i + 1) * self.obs_dim]
    }

    /// Errors unless `len`, the length of the argument `field`, is one per copy.
    fn check_len(&self, field: &str, len: usize) -> Result<()> {
        let n = self.slots.len();
        if len == n {
            Ok(())
        } else {
            Err(Error::invalid(
                field,
                len,
                format!("must equal num_envs = {n}"),
            ))
        }
    }

    /// A snapshot of every copy, in order (see [`Env::snapshot`]).
    pub fn snapshot(&self) -> Result<Vec<EnvSnapshot>> {
        self.slots.iter().map(|slot| slot.env.snapshot()).collect()
    }

    /// Restores every copy from `snapshots` (one per copy, as [`VecEnv::snapshot`] took them) and
    /// the current observations from the restored states, so that the next [`VecEnv::step`]
    /// continues bitwise where the snapshot was taken. If a copy refuses, every copy is put back
    /// as it was and the error returned.
    pub fn restore(&mut self, snapshots: &[EnvSnapshot]) -> Result<()> {
        self.check_len("snapshots.len()", snapshots.len())?;
        let before = self.snapshot()?;
        let restored = self
            .slots
            .iter_mut()
            .zip(snapshots)
            .try_for_each(|(slot, s)| slot.env.restore(s));
        if let Err(e) = restored {
            for (slot, s) in self.slots.iter_mut().zip(&before) {
                slot.env.restore(s)?;
            }
            return Err(e);
        }
        let d = self.obs_dim;
        for (slot, obs) in self.slots.iter().zip(self.obs.chunks_mut(d)) {
            slot.env.observe(obs);
        }
        Ok(())
    }

    /// Steps every copy with its action and writes what each reports into `out` (resized to
    /// one entry per copy); finished copies reset within the step. Allocates nothing when `out`
    /// is reused from step to step.
    ///
    /// Errors with the first failing copy's error (an invalid action); the other copies have
    /// then stepped, as a sequence of single-env steps would have, and `out` is unspecified.
    pub fn step_into(&mut self, actions: &[Action], out: &mut VecStep) -> Result<()> {
        self.check_len("actions.len()", actions.len())?;
        out.fit(self.slots.len());
        let d = self.obs_dim;
        let mut first_error = None;
        if self.steps_in_parallel() {
            self.slots
                .par_iter_mut()
                .zip(self.obs.par_chunks_mut(d))
                .zip(actions.par_iter())
                .for_each(|((slot, obs), action)| slot.step_apart(action, obs));
            for (i, slot) in self.slots.iter_mut().enumerate() {
                match std::mem::replace(&mut slot.outcome, Ok(StepOutcome::default())) {
                    Ok(o) => record(i, o, &slot.last_obs, &mut slot.spare, out),
                    Err(e) => first_error = first_error.or(Some(e)),
                }
            }
        } else {
            let copies = self.slots.iter_mut().zip(self.obs.chunks_exact_mut(d));
            for (i, ((slot, obs), action)) in copies.zip(actions).enumerate() {
                match slot.env.step_into(action, obs) {
                    Ok(o) => {
                        record(i, o, obs, &mut slot.spare, out);
                        if o.done() {
                            slot.env.reset_into(None, obs);
                        }
                    }
                    Err(e) => first_error = first_error.or(Some(e)),
                }
            }
        }
        first_error.map_or(Ok(()), Err)
    }

    /// Allocating form of [`VecEnv::step_into`]: steps every copy with its action and returns
    /// what each reports; finished copies reset within the step.
    pub fn step(&mut self, actions: &[Action]) -> Result<VecStep> {
        let mut out = VecStep::default();
        self.step_into(actions, &mut out)?;
        Ok(out)
    }
}
