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

mod acrobot;
mod cartpole;
mod pendulum;

pub use acrobot::Acrobot;
pub use cartpole::CartPole;
pub use pendulum::Pendulum;

use rand_xoshiro::Xoshiro256PlusPlus;

use crate::env::EnvSnapshot;
use crate::error::{Error, Result};

/// The state, RNG stream and done flag of a snapshot of the base env `id`, all checked before
/// the env changes (so that a refused `restore` leaves it as it was).
pub(crate) fn snapshot_parts<const N: usize>(
    snapshot: &EnvSnapshot,
    id: &str,
    layout: &str,
) -> Result<([f64; N], Xoshiro256PlusPlus, bool)> {
    snapshot.check_base(id)?;
    let state = checked_state(&snapshot.state, layout)?;
    Ok((state, snapshot.rng_of()?, snapshot.done))
}

/// Errors unless the caller's observation buffer has `n` entries.
#[inline]
pub(crate) fn check_obs_len(obs: &[f64], n: usize) -> Result<()> {
    if obs.len() == n {
        Ok(())
    } else {
        Err(Error::invalid(
            "obs buffer length",
            obs.len(),
            format!("must be {n}"),
        ))
    }
}

/// A state of `N` finite entries, or an error naming the layout.
pub(crate) fn checked_state<const N: usize>(state: &[f64], layout: &str) -> Result<[f64; N]> {
    let arr: [f64; N] = state.try_into().map_err(|_| {
        Error::invalid(
            "state",
            format!("{state:?}"),
            format!("must have {N} entries {layout}"),
        )
    })?;
    if let Some(i) = arr.iter().position(|x| !x.is_finite()) {
        return Err(Error::invalid(
            format!("state[{i}]"),
            arr[i],
            "must be finite",
        ));
    }
    Ok(arr)
}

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
