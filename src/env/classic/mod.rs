//! Classic control, matched to gymnasium 1.4 step for step.
//!
//! - [`CartPole`] (CartPole-v1): explicit Euler, 500-step registry limit;
//! - [`Pendulum`] (Pendulum-v1): semi-implicit Euler, float32 torque, 200-step limit;
//! - [`Acrobot`] (Acrobot-v1): one RK4 step per action, book dynamics, 500-step limit.
//!
//! Each env keeps gymnasium's float64 internal state and reports the float32 observation gymnasium
//! returns (widened back to f64), computed with gymnasium's operation order so that trajectories
//! agree to the bit; `tests/oracle_replay.rs` replays recorded gymnasium trajectories to prove it.
//! Each env owns a [`rand_xoshiro::Xoshiro256PlusPlus`] stream: `reset(Some(seed))` reseeds it,
//! `reset(None)` continues it (the reset *values* are therefore not gymnasium's, whose RNG is
//! numpy's PCG64, but the distributions are).
//!
//! The base envs never truncate; `max_episode_steps()` reports the registry limit, which
//! [`crate::env::TimeLimit`] applies (as `gymnasium.make` does). A base env refuses to step before
//! its first `reset`/`set_state` and after a terminating step, with
//! [`crate::env::stepped_after_done`]'s error (gymnasium only warns there).

/// The [`crate::env::Env`] methods every classic env writes alike, used inside its `impl Env`
/// block: the state is the array `self.state` (its layout `LAYOUT` in errors), the rest is
/// `self.episode`, and the registry limit is `Self::MAX_EPISODE_STEPS`.
macro_rules! classic_state {
    () => {
        fn state(&self) -> Vec<f64> {
            self.state.to_vec()
        }

        fn set_state(&mut self, state: &[f64]) -> Result<()> {
            self.state = super::checked_state(state, LAYOUT)?;
            self.episode.restart();
            Ok(())
        }

        fn max_episode_steps(&self) -> Option<usize> {
            Some(Self::MAX_EPISODE_STEPS)
        }

        $crate::env::snapshot_via_state!();
    };
}

mod acrobot;
mod cartpole;
mod pendulum;

pub use acrobot::Acrobot;
pub use cartpole::CartPole;
pub use pendulum::Pendulum;

use crate::env::checked_state;

/// Writes `values` rounded to f32 (gymnasium's `np.array(..., dtype=float32)`) into `obs`.
///
/// Panics with a clear message if the lengths differ.
#[inline]
fn write_f32(obs: &mut [f64], values: &[f64]) {
    assert_eq!(
        obs.len(),
        values.len(),
        "observation buffer has {} entries, the env writes {}",
        obs.len(),
        values.len()
    );
    for (o, v) in obs.iter_mut().zip(values) {
        *o = *v as f32 as f64;
    }
}
