//! The gymnasium oracle: replaying recorded action sequences from a given state, the protocol
//! that checks the classic envs against gymnasium's own trajectories (not a replay buffer).
//!
//! The protocol (the one the gymnasium recordings in `tests/data/oracle` follow):
//!
//! 1. build the env with its registry time limit ([`crate::env::make`]), `reset(Some(0))`, and
//!    overwrite the state with `initial_state`;
//! 2. step each action in turn, recording one [`ReplayRow`];
//! 3. after a step that is terminated or truncated, `reset(None)` and set `initial_state` again
//!    (the time-limit counter restarts), and mark that row `reset_after: true`.

use crate::env::{Action, Space};
use crate::error::{Error, Result};

/// One replayed step, with the field names of the oracle files.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct ReplayRow {
    /// Index of the action in the sequence (0-based).
    pub t: usize,
    /// Steps taken in the current episode, this one included (1-based).
    pub episode_step: usize,
    /// The action stepped: an index, or a torque (written as a bare number for a 1-entry box).
    #[serde(serialize_with = "serialize_action")]
    pub action: Action,
    /// Observation after the step (float32 values widened to f64).
    pub obs: Vec<f64>,
    /// Internal float64 state after the step (before any reset).
    pub state: Vec<f64>,
    /// Reward of the step.
    pub reward: f64,
    /// The step reached a terminal state.
    pub terminated: bool,
    /// The step hit the time limit.
    pub truncated: bool,
    /// The env was reset (and `initial_state` restored) after this step.
    pub reset_after: bool,
}

/// Writes a discrete action as an integer, a one-entry continuous action as a bare number (as the
/// oracle files do) and longer ones as arrays.
fn serialize_action<S: serde::Serializer>(
    action: &Action,
    s: S,
) -> std::result::Result<S::Ok, S::Error> {
    use serde::Serialize;
    match action {
        Action::Discrete(a) => s.serialize_u64(*a as u64),
        Action::Continuous(v) if v.len() == 1 => s.serialize_f64(v[0]),
        Action::Continuous(v) => v.serialize(s),
    }
}

/// Replays `actions` on the env `env_name` from `initial_state` under the oracle protocol
/// (see the module docs), returning one row per action.
///
/// Errors for an unknown env, an `initial_state` of the wrong length or with non-finite entries,
/// and an invalid action (the error names its index).
pub fn replay(env_name: &str, initial_state: &[f64], actions: &[Action]) -> Result<Vec<ReplayRow>> {
    let mut env = crate::env::make(env_name)?;
    let mut obs = vec![0.0; env.observation_space().dim()];
    env.reset_into(Some(0), &mut obs);
    env.set_state(initial_state)?;
    let mut rows = Vec::with_capacity(actions.len());
    let mut episode_step = 0;
    for (t, action) in actions.iter().enumerate() {
        let out = env.step_into(action, &mut obs).map_err(|e| match e {
            Error::Invalid { value, allowed, .. } => Error::Invalid {
                field: format!("actions[{t}]"),
                value,
                allowed,
            },
            other => other,
        })?;
        episode_step += 1;
        let done = out.done();
        rows.push(ReplayRow {
            t,
            episode_step,
            action: action.clone(),
            obs: obs.clone(),
            state: env.state(),
            reward: out.reward,
            terminated: out.terminated,
            truncated: out.truncated,
            reset_after: done,
        });
        if done {
            env.reset_into(None, &mut obs);
            env.set_state(initial_state)?;
            episode_step = 0;
        }
    }
    Ok(rows)
}

/// Parses a JSON array of actions for `space`: integers for a discrete space, and for a box
/// either numbers (a 1-dimensional box) or arrays of `dim` numbers.
///
/// Errors name the offending index, e.g. `actions[3] = 2.5: must be an integer in 0..2`; text
/// that is not JSON gives an [`Error::Json`]. Box actions outside the bounds are accepted (envs
/// clip them, like gymnasium).
pub fn parse_actions(text: &str, space: &Space) -> Result<Vec<Action>> {
    let value: serde_json::Value =
        serde_json::from_str(text).map_err(|e| Error::json("actions", e))?;
    let items = value.as_array().ok_or_else(|| {
        Error::invalid("actions", short(&value), "must be a JSON array of actions")
    })?;
    items
        .iter()
        .enumerate()
        .map(|(i, item)| parse_one(i, item, space))
        .collect()
}

fn parse_one(i: usize, item: &serde_json::Value, space: &Space) -> Result<Action> {
    let field = || format!("actions[{i}]");
    match space {
        Space::Discrete { n } => {
            let allowed = format!("must be an integer in 0..{n}");
            let a = item
                .as_f64()
                .filter(|x| x.fract() == 0.0 && *x >= 0.0 && *x < *n as f64)
                .ok_or_else(|| Error::invalid(field(), short(item), allowed))?;
            Ok(Action::Discrete(a as usize))
        }
        Space::Box { low, .. } => {
            let dim = low.len();
            let allowed = if dim == 1 {
                "must be a number or an array of 1 number".to_string()
            } else {
                format!("must be an array of {dim} numbers")
            };
            let bad = || Error::invalid(field(), short(item), allowed.clone());
            let v: Vec<f64> = match item {
                serde_json::Value::Number(x) if dim == 1 => vec![x.as_f64().ok_or_else(bad)?],
                serde_json::Value::Array(xs) if xs.len() == dim => xs
                    .iter()
                    .map(|x| x.as_f64().ok_or_else(bad))
                    .collect::<Result<_>>()?,
                _ => return Err(bad()),
            };
            Ok(Action::Continuous(v))
        }
    }
}

/// A JSON value as text, cut to a readable length for an error message.
fn short(v: &serde_json::Value) -> String {
    let s = v.to_string();
    if s.chars().count() > 40 {
        format!("{}…", s.chars().take(40).collect::<String>())
    } else {
        s
    }
}
