//! Pendulum swing-up as a rapier multibody: a rod on a revolute joint, a torque at the pivot.

use rapier2d_f64::prelude::*;

use super::sim::Sim;
use super::{continuous_action, Robot, Shape2d, View};
use crate::env::classic::Pendulum;
use crate::env::episode::Episode;
use crate::env::{snapshot_via_state, Action, Env, Space, StepCost, StepOutcome};
use crate::error::{Error, Result};

/// Pendulum-v1's task on rapier: a uniform rod (1 kg, 1 m, inertia m l²/12 about its centre)
/// hangs from a frictionless revolute joint at one end; a torque acts at the pivot.
///
/// | | |
/// |---|---|
/// | state | `[θ, θ̇]`: θ = 0 upright, counter-clockwise positive, not wrapped |
/// | observation | `[cos θ, sin θ, θ̇]`, `Box([−1, −1, −∞], [1, 1, ∞])` |
/// | action | `Box([−2], [2])`: pivot torque (N·m), clipped |
/// | reward | `−(norm(θ)² + 0.1·θ̇² + 0.001·u²)` on the state before the step (Pendulum-v1's) |
/// | termination | never |
/// | truncation | 200 steps |
/// | reset | θ ~ U(−π, π), θ̇ ~ U(−1, 1) |
///
/// Differences from Pendulum-v1, on purpose: g = 9.8 like the other robots (Pendulum-v1 uses
/// 10), and no artificial clip of θ̇ at ±8 (a physics engine has none); the torque limit ±2 N·m
/// is below the 4.9 N·m that gravity exerts at the horizontal, so the pendulum must swing up.
/// Step 0.05 s in [`RapierPendulum::SUBSTEPS`] substeps (or as many as
/// [`RapierPendulum::with_substeps`] sets).
pub struct RapierPendulum {
    sim: Sim,
    substeps: usize,
    episode: Episode,
    action_space: Space,
}

impl RapierPendulum {
    /// Gravitational acceleration (m/s²).
    pub const GRAVITY: f64 = 9.8;
    /// Substeps per 0.05 s step.
    pub const SUBSTEPS: usize = 4;
    /// Moment of inertia about the pivot, m l²/3 (kg·m²).
    pub const PIVOT_INERTIA: f64 = Pendulum::MASS * Pendulum::LENGTH * Pendulum::LENGTH / 3.0;

    /// A pendulum with RNG seeded with 0 and [`RapierPendulum::SUBSTEPS`] substeps; reset
    /// before stepping.
    pub fn new() -> Self {
        Self::build(Self::SUBSTEPS)
    }

    /// A pendulum stepping 0.05 s in `substeps ≥ 1` substeps of `h = 0.05 s / substeps` each:
    /// the semi-implicit Euler step's energy error shrinks with `h`, and the cost of a step grows
    /// with `substeps`.
    ///
    /// ```
    /// use rlbook::env::robots::RapierPendulum;
    /// assert_eq!(RapierPendulum::with_substeps(8).unwrap().substeps(), 8);
    /// assert!(RapierPendulum::with_substeps(0).is_err());
    /// ```
    pub fn with_substeps(substeps: usize) -> Result<Self> {
        if substeps == 0 {
            return Err(Error::invalid(
                "RapierPendulum substeps",
                substeps,
                "must be at least 1",
            ));
        }
        Ok(Self::build(substeps))
    }

    /// Substeps per 0.05 s step.
    pub fn substeps(&self) -> usize {
        self.substeps
    }

    fn build(substeps: usize) -> Self {
        let mut sim = Sim::new(Self::GRAVITY, Pendulum::DT, substeps);
        let root = sim.fixed_root();
        let (m, l) = (Pendulum::MASS, Pendulum::LENGTH);
        let rod = sim.link(Pose::translation(0.0, l / 2.0), m, m * l * l / 12.0);
        sim.joint(
            root,
            rod,
            RevoluteJointBuilder::new().local_anchor2(Vector::new(0.0, -l / 2.0)),
        );
        RapierPendulum {
            sim,
            substeps,
            episode: Episode::default(),
            action_space: Pendulum::torque_space(),
        }
    }

    /// Mechanical energy `½ I θ̇² + m g (l/2) cos θ` (J), conserved when no torque acts.
    pub fn energy(&self) -> f64 {
        let [th, thdot] = self.sim.state();
        0.5 * Self::PIVOT_INERTIA * thdot * thdot
            + Pendulum::MASS * Self::GRAVITY * Pendulum::LENGTH / 2.0 * th.cos()
    }
}

impl Default for RapierPendulum {
    fn default() -> Self {
        Self::new()
    }
}

impl Env for RapierPendulum {
    fn id(&self) -> &str {
        "RapierPendulum-v0"
    }

    fn observation_space(&self) -> Space {
        Space::Box {
            low: vec![-1.0, -1.0, f64::NEG_INFINITY],
            high: vec![1.0, 1.0, f64::INFINITY],
        }
    }

    fn action_space(&self) -> Space {
        self.action_space.clone()
    }

    fn reset_into(&mut self, seed: Option<u64>, obs: &mut [f64]) {
        let s = Pendulum::sample_reset(self.episode.start(seed));
        self.sim.set_state(&s);
        self.observe(obs);
    }

    // ANCHOR: pendulum_step
    fn step_into(&mut self, action: &Action, obs: &mut [f64]) -> Result<StepOutcome> {
        self.episode
            .check_step(self.id(), action, &self.action_space, obs, 3)?;
        let u = continuous_action(action, &self.action_space)[0];
        let [th, thdot] = self.sim.state();
        let n = Pendulum::angle_normalize(th);
        let cost = n * n + 0.1 * thdot * thdot + 0.001 * u * u;
        self.sim.joint_torque(1, u);
        self.sim.step();
        self.observe(obs);
        Ok(self.episode.outcome(-cost, false))
    }
    // ANCHOR_END: pendulum_step

    fn state(&self) -> Vec<f64> {
        self.sim.state::<2>().to_vec()
    }

    fn set_state(&mut self, state: &[f64]) -> Result<()> {
        let s: [f64; 2] = super::checked_state(state, "[theta, theta_dot]")?;
        self.sim.set_state(&s);
        self.episode.restart();
        Ok(())
    }

    fn observe(&self, obs: &mut [f64]) {
        let [th, thdot] = self.sim.state();
        obs.copy_from_slice(&[th.cos(), th.sin(), thdot]);
    }

    snapshot_via_state!();

    fn max_episode_steps(&self) -> Option<usize> {
        Some(Pendulum::MAX_EPISODE_STEPS)
    }
    /// A rapier world step (solver set-up, the multibody's mass matrix, contacts): microseconds.
    fn step_cost(&self) -> StepCost {
        StepCost::Heavy
    }
}

impl Robot for RapierPendulum {
    fn shapes(&self) -> Vec<Shape2d> {
        let h = Pendulum::LENGTH / 2.0;
        vec![
            self.sim.bar(1, [0.0, -h], [0.0, h], 0.08, super::RED),
            Shape2d::Circle {
                center: [0.0, 0.0],
                radius: 0.04,
                color: super::DARK,
            },
        ]
    }

    fn view(&self) -> View {
        View {
            center: [0.0, 0.0],
            half_width: 1.6,
        }
    }
}
