//! The envs [`make`](super::make) builds, as a type: [`EnvId`].

use std::fmt;
use std::str::FromStr;

use super::{classic, robots, tabular, Env, TimeLimit};
use crate::error::Error;

/// An env the registry builds, named by its short name (`cartpole`) or its registry id
/// (`CartPole-v1`).
///
/// Parsing ([`FromStr`]) accepts a short name in any case or a registry id exactly, as
/// [`make`](super::make) does; [`Display`](fmt::Display) writes the registry id. Code that picks
/// settings per env (as [`crate::presets`] does) matches on this type instead of comparing
/// strings, so a short name and its id always get the same treatment.
///
/// # Examples
///
/// ```
/// use rlbook::env::EnvId;
/// let id: EnvId = "robot-hopper".parse()?;
/// assert_eq!(id, EnvId::RapierHopper);
/// assert_eq!(id.to_string(), "RapierHopper-v0");
/// assert_eq!("RapierHopper-v0".parse::<EnvId>()?, id);
/// assert_eq!(id.make().id(), "RapierHopper-v0");
/// assert!("hopper".parse::<EnvId>().is_err());
/// # Ok::<(), rlbook::Error>(())
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum EnvId {
    /// CartPole-v1 ([`classic::CartPole`]).
    CartPole,
    /// Pendulum-v1 ([`classic::Pendulum`]).
    Pendulum,
    /// Acrobot-v1 ([`classic::Acrobot`]).
    Acrobot,
    /// Sutton & Barto's short corridor ([`tabular::short_corridor`]).
    ShortCorridor,
    /// Sutton & Barto's Dyna maze ([`tabular::GridMaze::dyna_maze`]).
    DynaMaze,
    /// The blocking maze ([`tabular::GridMaze::blocking_maze`]).
    BlockingMaze,
    /// The shortcut maze ([`tabular::GridMaze::shortcut_maze`]).
    ShortcutMaze,
    /// The rapier cart-pole with two actions ([`robots::RapierCartPole::new`]).
    RapierCartPole,
    /// The rapier cart-pole with a force in `[−1, 1]` ([`robots::RapierCartPole::continuous`]).
    RapierCartPoleContinuous,
    /// The rapier pendulum ([`robots::RapierPendulum`]).
    RapierPendulum,
    /// The rapier acrobot ([`robots::RapierAcrobot`]).
    RapierAcrobot,
    /// The rapier reacher ([`robots::RapierReacher`]).
    RapierReacher,
    /// The rapier hopper ([`robots::RapierHopper`]).
    RapierHopper,
}

impl EnvId {
    /// Every env, in the order `rlbook envs` lists them.
    pub const ALL: [EnvId; 13] = [
        EnvId::CartPole,
        EnvId::Pendulum,
        EnvId::Acrobot,
        EnvId::ShortCorridor,
        EnvId::DynaMaze,
        EnvId::BlockingMaze,
        EnvId::ShortcutMaze,
        EnvId::RapierCartPole,
        EnvId::RapierCartPoleContinuous,
        EnvId::RapierPendulum,
        EnvId::RapierAcrobot,
        EnvId::RapierReacher,
        EnvId::RapierHopper,
    ];

    /// The short name, e.g. `cartpole`, `robot-hopper`.
    pub const fn name(self) -> &'static str {
        match self {
            EnvId::CartPole => "cartpole",
            EnvId::Pendulum => "pendulum",
            EnvId::Acrobot => "acrobot",
            EnvId::ShortCorridor => "short-corridor",
            EnvId::DynaMaze => "dyna-maze",
            EnvId::BlockingMaze => "blocking-maze",
            EnvId::ShortcutMaze => "shortcut-maze",
            EnvId::RapierCartPole => "robot-cartpole",
            EnvId::RapierCartPoleContinuous => "robot-cartpole-continuous",
            EnvId::RapierPendulum => "robot-pendulum",
            EnvId::RapierAcrobot => "robot-acrobot",
            EnvId::RapierReacher => "robot-reacher",
            EnvId::RapierHopper => "robot-hopper",
        }
    }

    /// The registry id, e.g. `CartPole-v1`, `RapierHopper-v0`: what the env's [`Env::id`]
    /// reports.
    pub const fn registry_id(self) -> &'static str {
        match self {
            EnvId::CartPole => "CartPole-v1",
            EnvId::Pendulum => "Pendulum-v1",
            EnvId::Acrobot => "Acrobot-v1",
            EnvId::ShortCorridor => "ShortCorridor",
            EnvId::DynaMaze => "DynaMaze",
            EnvId::BlockingMaze => "BlockingMaze",
            EnvId::ShortcutMaze => "ShortcutMaze",
            EnvId::RapierCartPole => "RapierCartPole-v0",
            EnvId::RapierCartPoleContinuous => "RapierCartPoleContinuous-v0",
            EnvId::RapierPendulum => "RapierPendulum-v0",
            EnvId::RapierAcrobot => "RapierAcrobot-v0",
            EnvId::RapierReacher => "RapierReacher-v0",
            EnvId::RapierHopper => "RapierHopper-v0",
        }
    }

    /// The env whose registry id is exactly `id` (an env's [`Env::id`]), or `None`.
    pub fn from_registry_id(id: &str) -> Option<EnvId> {
        EnvId::ALL.into_iter().find(|e| e.registry_id() == id)
    }

    /// True for the rapier robots ([`robots`]).
    pub const fn is_robot(self) -> bool {
        matches!(
            self,
            EnvId::RapierCartPole
                | EnvId::RapierCartPoleContinuous
                | EnvId::RapierPendulum
                | EnvId::RapierAcrobot
                | EnvId::RapierReacher
                | EnvId::RapierHopper
        )
    }

    /// Builds the env, wrapped in [`TimeLimit`] with the registry's episode limit (CartPole-v1
    /// 500, Pendulum-v1 200, Acrobot-v1 500, the short corridor
    /// [`tabular::SHORT_CORRIDOR_MAX_STEPS`]; each robot's in [`robots`]), as gymnasium's `make`
    /// does. Sutton & Barto's mazes have no time limit, as in the book.
    pub fn make(self) -> Box<dyn Env> {
        fn limited<E: Env + 'static>(env: E, limit: Option<usize>) -> Box<dyn Env> {
            let limit = limit.or(env.max_episode_steps()).unwrap_or(usize::MAX);
            Box::new(TimeLimit::registry(env, limit))
        }
        match self {
            EnvId::CartPole => limited(classic::CartPole::new(), None),
            EnvId::Pendulum => limited(classic::Pendulum::new(), None),
            EnvId::Acrobot => limited(classic::Acrobot::new(), None),
            EnvId::ShortCorridor => limited(
                tabular::short_corridor(),
                Some(tabular::SHORT_CORRIDOR_MAX_STEPS),
            ),
            EnvId::DynaMaze => Box::new(tabular::GridMaze::dyna_maze()),
            EnvId::BlockingMaze => Box::new(tabular::GridMaze::blocking_maze()),
            EnvId::ShortcutMaze => Box::new(tabular::GridMaze::shortcut_maze()),
            EnvId::RapierCartPole => limited(robots::RapierCartPole::new(), None),
            EnvId::RapierCartPoleContinuous => limited(robots::RapierCartPole::continuous(), None),
            EnvId::RapierPendulum => limited(robots::RapierPendulum::new(), None),
            EnvId::RapierAcrobot => limited(robots::RapierAcrobot::new(), None),
            EnvId::RapierReacher => limited(robots::RapierReacher::new(), None),
            EnvId::RapierHopper => limited(robots::RapierHopper::new(), None),
        }
    }

    /// The table behind [`super::ENV_NAMES`]: `(short name, registry id)` of every env.
    pub(super) const fn names() -> [(&'static str, &'static str); 13] {
        let mut out = [("", ""); 13];
        let mut i = 0;
        while i < out.len() {
            out[i] = (EnvId::ALL[i].name(), EnvId::ALL[i].registry_id());
            i += 1;
        }
        out
    }
}

impl fmt::Display for EnvId {
    /// The registry id.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.registry_id())
    }
}

impl FromStr for EnvId {
    type Err = Error;

    /// A short name in any case (`cartpole`, `CartPole`) or a registry id exactly
    /// (`CartPole-v1`); anything else is an error listing the short names.
    fn from_str(name: &str) -> Result<Self, Error> {
        EnvId::ALL
            .into_iter()
            .find(|e| name.eq_ignore_ascii_case(e.name()) || name == e.registry_id())
            .ok_or_else(|| {
                let names: Vec<&str> = EnvId::ALL.iter().map(|e| e.name()).collect();
                Error::invalid("env", name, format!("must be one of {}", names.join(", ")))
            })
    }
}

/// `--env NAME` on the command line: the short names, each with its registry id as an alias, so
/// `--help` lists them.
#[cfg(feature = "cli")]
impl clap::ValueEnum for EnvId {
    fn value_variants<'a>() -> &'a [Self] {
        &EnvId::ALL
    }

    fn to_possible_value(&self) -> Option<clap::builder::PossibleValue> {
        Some(
            clap::builder::PossibleValue::new(self.name())
                .alias(self.registry_id())
                .help(self.registry_id()),
        )
    }
}
