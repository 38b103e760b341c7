//! Snapshots of an env: everything that decides its future, so that a run can stop, be saved to
//! JSON and continue bitwise as if it had never stopped.
//!
//! A snapshot is layered as the env is: the base env's own state (its internal float64 state, its
//! RNG stream, whether its episode has ended), then one [`WrapperSnapshot`] per wrapper that keeps
//! state of its own (a time limit's elapsed steps, episode statistics, running normalizers),
//! innermost first. [`Env::snapshot`](super::Env::snapshot) builds it from the inside out and
//! [`Env::restore`](super::Env::restore) peels it from the outside in, each layer checking that
//! the snapshot was taken from an env like itself.

use rand_xoshiro::Xoshiro256PlusPlus;
use serde::de::DeserializeOwned;
use serde::Serialize;

use crate::error::{Error, Result};

/// Everything that decides an env's future: restoring it into an env of the same kind and then
/// stepping with the same actions gives bitwise the same observations, rewards and flags as the
/// env it was taken from.
///
/// Floats are stored as float64 values; with serde_json's `float_roundtrip` (rlbook's setting)
/// they survive a JSON round trip exactly.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct EnvSnapshot {
    /// Registry id of the base env ([`Env::id`](super::Env::id)); restoring into another env is
    /// refused.
    pub id: String,
    /// The base env's internal state, as [`Env::state`](super::Env::state) reports it.
    pub state: Vec<f64>,
    /// The base env's own RNG stream (the one `reset(None)` continues), for envs that have one.
    pub rng: Option<Xoshiro256PlusPlus>,
    /// The base env's episode has ended: it refuses to step until the next reset.
    pub done: bool,
    /// Steps the base env counts across episodes, for envs whose world changes with it (the
    /// blocking and shortcut mazes); 0 for the others.
    pub clock: usize,
    /// The wrappers' own state, innermost first.
    pub wrappers: Vec<WrapperSnapshot>,
}

/// The state of one wrapper layer of an [`EnvSnapshot`].
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct WrapperSnapshot {
    /// The wrapper's name, e.g. `TimeLimit`.
    pub wrapper: String,
    /// The wrapper's state, in the wrapper's own serde form.
    pub state: serde_json::Value,
}

impl EnvSnapshot {
    /// A snapshot of a base env (no wrapper layers yet).
    pub fn base(
        id: &str,
        state: Vec<f64>,
        rng: Option<Xoshiro256PlusPlus>,
        done: bool,
        clock: usize,
    ) -> Self {
        EnvSnapshot {
            id: id.to_string(),
            state,
            rng,
            done,
            clock,
            wrappers: Vec::new(),
        }
    }

    /// Checks that this is a snapshot of the base env `id` with no wrapper layers left, as a base
    /// env's `restore` must before it changes anything.
    pub fn check_base(&self, id: &str) -> Result<()> {
        self.check_id(id)?;
        if let Some(w) = self.wrappers.last() {
            return Err(Error::invalid(
                "snapshot wrapper",
                &w.wrapper,
                format!("is not a wrapper of this env ({id} has no more wrappers)"),
            ));
        }
        Ok(())
    }

    fn check_id(&self, id: &str) -> Result<()> {
        if self.id == id {
            Ok(())
        } else {
            Err(Error::invalid(
                "snapshot id",
                &self.id,
                format!("must be {id}, the env it is restored into"),
            ))
        }
    }

    /// The base env's RNG stream, or an error for a snapshot that has none.
    pub fn rng_of(&self) -> Result<Xoshiro256PlusPlus> {
        self.rng.clone().ok_or_else(|| {
            Error::invalid(
                "snapshot rng",
                "none",
                format!("must hold the RNG stream of {}", self.id),
            )
        })
    }

    /// Adds the outermost wrapper layer `wrapper` holding `state`.
    pub fn push_wrapper<T: Serialize>(mut self, wrapper: &str, state: &T) -> Result<Self> {
        let state = serde_json::to_value(state)
            .map_err(|e| Error::json(format!("snapshot of {wrapper}"), e))?;
        self.wrappers.push(WrapperSnapshot {
            wrapper: wrapper.to_string(),
            state,
        });
        Ok(self)
    }

    /// Takes off the outermost wrapper layer, which must be `wrapper`'s, of a snapshot of the env
    /// `id`: the layer's state, and the snapshot of the env it wraps.
    pub fn pop_wrapper<T: DeserializeOwned>(
        &self,
        wrapper: &str,
        id: &str,
    ) -> Result<(T, EnvSnapshot)> {
        self.check_id(id)?;
        let mut inner = self.clone();
        let layer = inner.wrappers.pop();
        match layer {
            Some(w) if w.wrapper == wrapper => {
                let state = serde_json::from_value(w.state)
                    .map_err(|e| Error::json(format!("snapshot of {wrapper}"), e))?;
                Ok((state, inner))
            }
            other => Err(Error::invalid(
                "snapshot wrapper",
                other.map_or_else(|| "none".to_string(), |w| w.wrapper),
                format!("must be {wrapper}, the outermost wrapper of {}", self.id),
            )),
        }
    }
}

/// The error of [`Env::snapshot`](super::Env::snapshot) and [`Env::restore`](super::Env::restore)
/// for an env that does not implement them.
pub fn cannot_snapshot(id: &str) -> Error {
    Error::invalid(
        "env",
        id,
        "cannot be snapshot: this env does not save its state (the classic envs, the robots \
         without contacts, the tabular envs and every wrapper can)",
    )
}

/// [`Env::snapshot`](super::Env::snapshot) and [`Env::restore`](super::Env::restore) for an env
/// whose `state`/`set_state` hold its physical state exactly and whose only other state is its
/// `episode` (an RNG stream and a done flag; the classic envs and the robots without contacts).
/// Used inside the env's `impl Env` block.
macro_rules! snapshot_via_state {
    () => {
        /// The state (as [`Env::state`] reports it), the RNG stream and the done flag.
        fn snapshot(&self) -> $crate::error::Result<$crate::env::EnvSnapshot> {
            let rng = Some(self.episode.rng.clone());
            let state = self.state();
            Ok($crate::env::EnvSnapshot::base(
                self.id(),
                state,
                rng,
                self.episode.done,
                0,
            ))
        }

        /// Checks the snapshot's id, RNG and state (through `set_state`) before changing anything.
        fn restore(&mut self, snapshot: &$crate::env::EnvSnapshot) -> $crate::error::Result<()> {
            snapshot.check_base(self.id())?;
            let rng = snapshot.rng_of()?;
            self.set_state(&snapshot.state)?;
            (self.episode.rng, self.episode.done) = (rng, snapshot.done);
            Ok(())
        }
    };
}
pub(crate) use snapshot_via_state;
