//! The episode bookkeeping every base env shares: its own RNG stream and whether its episode has
//! ended, with the reset, step and `set_state` rules of [`super::Env`] written once.

use rand::SeedableRng;
use rand_xoshiro::Xoshiro256PlusPlus;

use super::{begin_step, Action, Space, StepOutcome};
use crate::error::Result;

/// A base env's RNG stream (the one `reset(None)` continues) and its done flag.
///
/// A fresh one is seeded with 0 and done, so the env refuses to step before its first
/// [`Episode::start`] (a `reset`) or [`Episode::restart`] (a `set_state`).
#[derive(Debug, Clone)]
pub(crate) struct Episode {
    pub rng: Xoshiro256PlusPlus,
    pub done: bool,
}

impl Default for Episode {
    fn default() -> Self {
        Episode {
            rng: Xoshiro256PlusPlus::seed_from_u64(0),
            done: true,
        }
    }
}

impl Episode {
    /// `reset(seed)`: reseeds the stream with `Some(seed)` (gymnasium's `reset(seed=...)`) or
    /// continues it with `None`, opens the episode, and returns the stream for the reset's draws.
    #[inline]
    pub fn start(&mut self, seed: Option<u64>) -> &mut Xoshiro256PlusPlus {
        if let Some(seed) = seed {
            self.rng = Xoshiro256PlusPlus::seed_from_u64(seed);
        }
        self.done = false;
        &mut self.rng
    }

    /// `set_state`: the env may step from the state just written.
    #[inline]
    pub fn restart(&mut self) {
        self.done = false;
    }

    /// [`begin_step`]'s checks with this episode's flag: the action, the observation buffer's
    /// length `obs_len`, and a step after the episode ended.
    #[inline]
    pub fn check_step(
        &self,
        id: &str,
        action: &Action,
        space: &Space,
        obs: &[f64],
        obs_len: usize,
    ) -> Result<()> {
        begin_step(id, self.done, action, space, obs, obs_len)
    }

    /// A step's outcome: a base env never truncates (the registry's [`super::TimeLimit`] does),
    /// and a terminating step ends the episode.
    #[inline]
    pub fn outcome(&mut self, reward: f64, terminated: bool) -> StepOutcome {
        self.done = terminated;
        StepOutcome {
            reward,
            terminated,
            truncated: false,
        }
    }
}
