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
//! Snapshots ([`crate::env::EnvSnapshot`]) follow from that exactness: a robot's state, RNG stream
//! and done flag decide its future, so the cart-pole, pendulum, acrobot and reacher restore
//! bitwise. The hopper refuses: once its foot touches the ground, rapier's contact solver carries
//! state from step to step (contact pairs, warm-started impulses) that the joint coordinates do
//! not hold — a hopper rebuilt from its state in contact leaves the original trajectory at the
//! first step, one rebuilt in flight does not.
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

use crate::env::{Action, Env, EnvId, Space};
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
    EnvId::from_registry_id(id).and_then(robot)
}

/// The robot `id` (not wrapped in a time limit), or `None` for an env that is not a robot.
pub fn robot(id: EnvId) -> Option<Box<dyn Robot>> {
    Some(match id {
        EnvId::RapierCartPole => Box::new(RapierCartPole::new()),
        EnvId::RapierCartPoleContinuous => Box::new(RapierCartPole::continuous()),
        EnvId::RapierPendulum => Box::new(RapierPendulum::new()),
        EnvId::RapierAcrobot => Box::new(RapierAcrobot::new()),
        EnvId::RapierReacher => Box::new(RapierReacher::new()),
        EnvId::RapierHopper => Box::new(RapierHopper::new()),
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

use crate::env::checked_state;
