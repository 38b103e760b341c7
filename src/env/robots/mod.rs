//! Simulated robots on rapier (2D, f64, reduced-coordinate multibodies).
//!
//! | short name | id | task | observation | action | episode |
//! |---|---|---|---|---|---|
//! | `robot-cartpole` | `RapierCartPole-v0` | balance a pole on a cart | `[x, ẋ, θ, θ̇]` | `Discrete(2)` ±10 N | 500 |
//! | `robot-cartpole-continuous` | `RapierCartPoleContinuous-v0` | the same | `[x, ẋ, θ, θ̇]` | `Box([−1], [1])` × 10 N | 500 |
//! | `robot-pendulum` | `RapierPendulum-v0` | swing a rod up, torque at the pivot | `[cos θ, sin θ, θ̇]` | `Box([−2], [2])` N·m | 200 |
//! | `robot-acrobot` | `RapierAcrobot-v0` | swing the tip of two links above a bar, torque at the elbow | `[cos θ₁, sin θ₁, cos θ₂, sin θ₂, θ̇₁, θ̇₂]` | `Discrete(3)` −1, 0, 1 N·m | 500 |
//! | `robot-reacher` | `RapierReacher-v0` | bring a two-link arm's tip to a random target | joints, target, tip − target (10) | `Box(±[1, 1])` × 0.05 N·m | 50 |
//! | `robot-hopper` | `RapierHopper-v0` | hop forward on one leg without falling | z, pitch, joints, clipped velocities (11) | `Box(±[1, 1, 1])` × 200 N·m | 1000 |
//!
//! Every robot is one rapier multibody (a tree of links in joint coordinates; the hopper's root
//! is a free planar joint and its links touch a fixed ground) in its own `PhysicsWorld`, stepped at a fixed `dt` with a fixed number of substeps. The physics is
//! reproducible to the bit: rapier is built with `enhanced-determinism` (libm math, no SIMD, no
//! threads), each robot owns its RNG stream, and `reset`/`set_state` write the joint coordinates
//! exactly (see `Sim::set_qv`), so the same seed gives the same trajectory in any env instance
//! after any history. Actions are user forces and torques for exactly one step: rapier keeps
//! user forces until they are reset, so the robots reset them after every step.
//!
//! Each robot also reports its links as plain geometry ([`Robot::shapes`]), which
//! [`crate::render`] draws as a frame or a GIF.

mod acrobot;
mod cartpole;
mod hopper;
mod pendulum;
mod reacher;
mod sim;

pub use acrobot::RapierAcrobot;
pub use cartpole::RapierCartPole;
pub use hopper::RapierHopper;
pub use pendulum::RapierPendulum;
pub use reacher::RapierReacher;

use rand_xoshiro::Xoshiro256PlusPlus;

use crate::env::{Action, Env, EnvSnapshot, Space};
use crate::error::{Error, Result};

/// One piece of a robot's picture, in world coordinates (metres).
#[derive(Debug, Clone, PartialEq)]
pub enum Shape2d {
    /// A bar from `a` to `b` (a link).
    Segment {
        /// One end.
        a: [f64; 2],
        /// The other end.
        b: [f64; 2],
        /// Thickness (m).
        width: f64,
        /// RGB colour.
        color: [u8; 3],
    },
    /// A rotated rectangle (a cart, a torso).
    Box {
        /// Centre.
        center: [f64; 2],
        /// Half width and half height before rotation.
        half_extents: [f64; 2],
        /// Rotation (rad, counter-clockwise).
        angle: f64,
        /// RGB colour.
        color: [u8; 3],
    },
    /// A disc (a joint, a target).
    Circle {
        /// Centre.
        center: [f64; 2],
        /// Radius (m).
        radius: f64,
        /// RGB colour.
        color: [u8; 3],
    },
}

/// The part of the world a frame shows: `half_width` metres either side of `center`
/// (the height follows from the frame's aspect ratio).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct View {
    /// Centre of the frame (m).
    pub center: [f64; 2],
    /// Half the width of the frame (m).
    pub half_width: f64,
}

/// A robot env that can be drawn from its bodies' poses.
pub trait Robot: Env {
    /// The links, joints and scenery at the current state, from the rapier bodies' poses.
    fn shapes(&self) -> Vec<Shape2d>;
    /// Where the camera looks at the current state.
    fn view(&self) -> View;
}

const GROUND: [u8; 3] = [60, 60, 60];
const DARK: [u8; 3] = [60, 60, 60];
const WOOD: [u8; 3] = [202, 152, 101];
const JOINT: [u8; 3] = [129, 132, 203];
const RED: [u8; 3] = [204, 77, 77];
const TEAL: [u8; 3] = [0, 204, 204];
const YELLOW: [u8; 3] = [204, 204, 0];

/// The robot with registry id `id` (not wrapped in a time limit), or `None`.
pub fn robot_by_id(id: &str) -> Option<Box<dyn Robot>> {
    Some(match id {
        "RapierCartPole-v0" => Box::new(RapierCartPole::new()),
        "RapierCartPoleContinuous-v0" => Box::new(RapierCartPole::continuous()),
        "RapierPendulum-v0" => Box::new(RapierPendulum::new()),
        "RapierAcrobot-v0" => Box::new(RapierAcrobot::new()),
        "RapierReacher-v0" => Box::new(RapierReacher::new()),
        "RapierHopper-v0" => Box::new(RapierHopper::new()),
        _ => return None,
    })
}

/// The shapes of robot `id` at `state` (as [`Env::state`] returned it).
pub fn shapes_at(id: &str, state: &[f64]) -> Result<(Vec<Shape2d>, View)> {
    let mut robot = robot_by_id(id)
        .ok_or_else(|| Error::invalid("robot id", id, "must be a RapierXxx-v0 robot"))?;
    robot.set_state(state)?;
    Ok((robot.shapes(), robot.view()))
}

/// A validated continuous action clipped into the box (entries beyond `low.len()` are 0).
#[inline]
fn continuous_action(action: &Action, space: &Space) -> [f64; 4] {
    let mut out = [0.0; 4];
    if let (Action::Continuous(v), Space::Box { low, high }) = (action, space) {
        for (i, o) in out.iter_mut().enumerate().take(v.len()) {
            *o = v[i].clamp(low[i], high[i]);
        }
    }
    out
}

/// The checks every robot's `step_into` makes first: a valid action, an observation buffer of
/// `obs_len`, and an episode that has not ended.
#[inline]
fn begin_step(
    id: &str,
    done: bool,
    action: &Action,
    space: &Space,
    obs: &[f64],
    obs_len: usize,
) -> Result<()> {
    action.validate(space)?;
    check_obs_len(obs, obs_len)?;
    if done {
        return Err(crate::env::stepped_after_done(id));
    }
    Ok(())
}

/// A robot's snapshot: its state as [`Env::state`] reports it (joint coordinates and velocities,
/// which `Sim::set_qv` writes back exactly), its RNG stream and its done flag.
fn snapshot_of(env: &dyn Env, rng: &Xoshiro256PlusPlus, done: bool) -> EnvSnapshot {
    EnvSnapshot::base(env.id(), env.state(), Some(rng.clone()), done, 0)
}

/// The RNG stream and done flag of a snapshot of robot `id`, checked before the robot changes
/// (its state is then written by `set_state`, which checks it first).
fn snapshot_rng(snapshot: &EnvSnapshot, id: &str) -> Result<(Xoshiro256PlusPlus, bool)> {
    snapshot.check_base(id)?;
    Ok((snapshot.rng_of()?, snapshot.done))
}

/// Reseeds a robot's RNG stream when `reset` is given a seed (and keeps the stream otherwise).
fn reseed(rng: &mut Xoshiro256PlusPlus, seed: Option<u64>) {
    if let Some(seed) = seed {
        *rng = rand::SeedableRng::seed_from_u64(seed);
    }
}

use crate::env::classic::{check_obs_len, checked_state};
