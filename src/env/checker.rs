//! An env checker in the spirit of gymnasium's `check_env`.
//!
//! It plays a short random rollout and verifies the contract every algorithm relies on; it
//! reports the first violation as an error instead of panicking.

use rand::{RngExt, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;

use super::{Action, Env, Space};
use crate::error::{Error, Result};

fn violation(env: &dyn Env, message: String) -> Error {
    Error::EnvUsage {
        env: env.id().to_string(),
        message: format!("env check failed: {message}"),
    }
}

/// A uniformly random action from `space` (bounded boxes only).
pub fn random_action<R: rand::Rng + ?Sized>(space: &Space, rng: &mut R) -> Action {
    match space {
        Space::Discrete { n } => Action::Discrete(rng.random_range(0..*n)),
        Space::Box { low, high } => Action::Continuous(
            low.iter()
                .zip(high)
                .map(|(lo, hi)| {
                    let (lo, hi) = (lo.max(-1e3), hi.min(1e3));
                    lo + (hi - lo) * rng.random::<f64>()
                })
                .collect(),
        ),
    }
}

/// Actions that must be rejected by an env with this action space.
fn invalid_actions(space: &Space) -> Vec<Action> {
    match space {
        Space::Discrete { n } => vec![Action::Discrete(*n), Action::Continuous(vec![0.0])],
        Space::Box { low, .. } => vec![
            Action::Continuous(vec![f64::NAN; low.len()]),
            Action::Continuous(vec![0.0; low.len() + 1]),
            Action::Discrete(0),
        ],
    }
}

/// Checks that `env`:
///
/// - gives the same first observation for the same reset seed, and the observation's length
///   matches the observation space;
/// - keeps every observation inside its observation space and every reward finite during
///   `steps` random steps;
/// - rejects out-of-space actions (wrong index, wrong kind, wrong length, NaN) with an error;
/// - rejects a step after the episode ended with an error;
/// - if it can be snapshot ([`Env::snapshot`]), continues bitwise after a restore: the same 50
///   random steps (resets included) from a snapshot give the same observations, rewards and flags
///   twice. An env that refuses snapshots passes this check.
pub fn check_env(env: &mut dyn Env, steps: usize) -> Result<()> {
    let obs_space = env.observation_space();
    let act_space = env.action_space();
    let first = env.reset(Some(123));
    let again = env.reset(Some(123));
    if first != again {
        return Err(violation(env, "reset(seed) is not deterministic".into()));
    }
    if first.len() != obs_space.dim() || !obs_space.contains(&first) {
        return Err(violation(
            env,
            format!(
                "reset observation {first:?} is outside {}",
                obs_space.describe()
            ),
        ));
    }
    for bad in invalid_actions(&act_space) {
        if env.step(&bad).is_ok() {
            return Err(violation(env, format!("accepted invalid action {bad:?}")));
        }
    }
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(7);
    let mut ended = false;
    env.reset(Some(5));
    for t in 0..steps {
        let a = random_action(&act_space, &mut rng);
        let s = env.step(&a)?;
        if !obs_space.contains(&s.obs) {
            return Err(violation(
                env,
                format!(
                    "step {t}: observation {:?} is outside {}",
                    s.obs,
                    obs_space.describe()
                ),
            ));
        }
        if !s.reward.is_finite() {
            return Err(violation(
                env,
                format!("step {t}: reward {} is not finite", s.reward),
            ));
        }
        if s.terminated || s.truncated {
            ended = true;
            let after = random_action(&act_space, &mut rng);
            if env.step(&after).is_ok() {
                return Err(violation(
                    env,
                    "accepted a step after the episode ended".into(),
                ));
            }
            env.reset(None);
        }
    }
    if !ended && env.max_episode_steps().is_some_and(|m| m <= steps) {
        return Err(violation(
            env,
            format!("no episode ended within {steps} steps"),
        ));
    }
    check_restore(env, &act_space)
}

/// Plays 50 random steps from a snapshot twice and compares the bits.
fn check_restore(env: &mut dyn Env, act_space: &Space) -> Result<()> {
    let Ok(snapshot) = env.snapshot() else {
        return Ok(());
    };
    let play = |env: &mut dyn Env| -> Result<Vec<u64>> {
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(9);
        let mut bits = Vec::new();
        for _ in 0..50 {
            let s = env.step(&random_action(act_space, &mut rng))?;
            bits.extend(s.obs.iter().chain([&s.reward]).map(|x| x.to_bits()));
            bits.extend([s.terminated as u64, s.truncated as u64]);
            if s.terminated || s.truncated {
                bits.extend(env.reset(None).iter().map(|x| x.to_bits()));
            }
        }
        Ok(bits)
    };
    let first = play(env)?;
    env.restore(&snapshot)?;
    if play(env)? != first {
        return Err(violation(
            env,
            "stepping after restore(snapshot()) differs from the first time".into(),
        ));
    }
    Ok(())
}
