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
//! (rayon): [`VecEnv::set_parallel`] changes speed, never numbers.

use rayon::prelude::*;

use super::{Action, Env, EnvSnapshot, Space};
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

/// `N` copies of one env with auto-reset.
pub struct VecEnv {
    envs: Vec<Box<dyn Env>>,
    obs: Vec<f64>,
    obs_dim: usize,
    parallel: bool,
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
        let mut v = VecEnv {
            envs,
            obs: vec![0.0; n * obs_dim],
            obs_dim,
            parallel: false,
        };
        v.reset(seed);
        Ok(v)
    }

    /// Resets every copy, copy `i` with seed `seed + i`.
    pub fn reset(&mut self, seed: u64) {
        let d = self.obs_dim;
        for (i, (env, obs)) in self.envs.iter_mut().zip(self.obs.chunks_mut(d)).enumerate() {
            env.reset_into(Some(seed.wrapping_add(i as u64)), obs);
        }
    }

    /// Steps copies on rayon's thread pool (bitwise the same results as sequential).
    pub fn set_parallel(&mut self, parallel: bool) {
        self.parallel = parallel;
    }

    /// Number of copies.
    pub fn num_envs(&self) -> usize {
        self.envs.len()
    }

    /// The observation space of one copy.
    pub fn observation_space(&self) -> Space {
        self.envs[0].observation_space()
    }

    /// The action space of one copy.
    pub fn action_space(&self) -> Space {
        self.envs[0].action_space()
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
        let n = self.envs.len();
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
        self.envs.iter().map(|env| env.snapshot()).collect()
    }

    /// Restores every copy from `snapshots` (one per copy, as [`VecEnv::snapshot`] took them) and
    /// the current observations from the restored states, so that the next [`VecEnv::step`]
    /// continues bitwise where the snapshot was taken. If a copy refuses, every copy is put back
    /// as it was and the error returned.
    pub fn restore(&mut self, snapshots: &[EnvSnapshot]) -> Result<()> {
        self.check_len("snapshots.len()", snapshots.len())?;
        let before = self.snapshot()?;
        let restored = self
            .envs
            .iter_mut()
            .zip(snapshots)
            .try_for_each(|(env, s)| env.restore(s));
        if let Err(e) = restored {
            for (env, s) in self.envs.iter_mut().zip(&before) {
                env.restore(s)?;
            }
            return Err(e);
        }
        let d = self.obs_dim;
        for (env, obs) in self.envs.iter().zip(self.obs.chunks_mut(d)) {
            env.observe(obs);
        }
        Ok(())
    }

    /// Steps every copy with its action; finished copies reset within the step.
    pub fn step(&mut self, actions: &[Action]) -> Result<VecStep> {
        self.check_len("actions.len()", actions.len())?;
        let d = self.obs_dim;
        let step_one = |(env, (obs, action)): (&mut Box<dyn Env>, (&mut [f64], &Action))| {
            let out = env.step_into(action, obs)?;
            let final_obs = if out.done() {
                let last = obs.to_vec();
                env.reset_into(None, obs);
                Some(last)
            } else {
                None
            };
            Ok((out, final_obs))
        };
        let results: Vec<Result<_>> = if self.parallel {
            self.envs
                .par_iter_mut()
                .zip(self.obs.par_chunks_mut(d).zip(actions.par_iter()))
                .map(step_one)
                .collect()
        } else {
            self.envs
                .iter_mut()
                .zip(self.obs.chunks_mut(d).zip(actions.iter()))
                .map(step_one)
                .collect()
        };
        let mut step = VecStep::default();
        for r in results {
            let (out, final_obs) = r?;
            step.rewards.push(out.reward);
            step.terminated.push(out.terminated);
            step.truncated.push(out.truncated);
            step.final_obs.push(final_obs);
        }
        Ok(step)
    }
}
