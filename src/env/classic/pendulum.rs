//! Pendulum-v1: swing a torque-limited pendulum up and hold it there.

use std::f64::consts::PI;

use rand::RngExt;
use rand_xoshiro::Xoshiro256PlusPlus;

use crate::env::episode::Episode;
use crate::env::{Action, Env, Space, StepOutcome};
use crate::error::Result;

/// The layout of the state, as errors name it.
const LAYOUT: &str = "[theta, theta_dot]";

/// Pendulum-v1, bit for bit as gymnasium 1.4 under numpy 2 computes it.
///
/// State `[θ, θ̇]` (float64; θ = 0 is upright and is *not* wrapped). With the torque
/// `u = clip(a, −2, 2)`:
///
/// ```text
/// cost = norm(θ)² + 0.1·θ̇² + 0.001·u²        (the state before the step; reward = −cost)
/// θ̇'  = clip(θ̇ + (3g/(2l)·sin θ + 3/(m l²)·u)·dt, −8, 8)
/// θ'   = θ + θ̇'·dt
/// ```
///
/// with `norm(x) = ((x + π) mod 2π) − π` (floor-mod). gymnasium receives the action as float32,
/// and numpy 2 keeps `clip(u)`, `3.0·u` and `0.001·u²` in float32; this port does the same, so
/// rewards match to the bit, not only to ~4e-10.
///
/// Never terminates; the registry's 200-step limit is applied by [`crate::env::TimeLimit`].
/// Observation `[cos θ, sin θ, θ̇]` cast to float32. Reset: θ ~ U(−π, π), θ̇ ~ U(−1, 1).
///
/// Out-of-range torques are clipped (as gymnasium does); NaN or infinite torques are rejected.
#[derive(Debug, Clone)]
pub struct Pendulum {
    state: [f64; 2],
    episode: Episode,
    action_space: Space,
}

impl Default for Pendulum {
    fn default() -> Self {
        Self::new()
    }
}

impl Pendulum {
    /// Maximum angular speed (rad/s); θ̇ is clipped to `[−8, 8]`.
    pub const MAX_SPEED: f64 = 8.0;
    /// Maximum torque (N·m); actions are clipped to `[−2, 2]`.
    pub const MAX_TORQUE: f64 = 2.0;
    /// Time step of the semi-implicit Euler integrator (s).
    pub const DT: f64 = 0.05;
    /// Gravitational acceleration g (m/s²).
    pub const GRAVITY: f64 = 10.0;
    /// Mass of the pendulum m (kg).
    pub const MASS: f64 = 1.0;
    /// Length of the pendulum l (m).
    pub const LENGTH: f64 = 1.0;
    /// Episode limit that the registry applies with [`crate::env::TimeLimit`].
    pub const MAX_EPISODE_STEPS: usize = 200;

    /// A pendulum hanging at rest (θ = π), RNG seeded with 0; call `reset` before stepping.
    pub fn new() -> Self {
        Pendulum {
            state: [PI, 0.0],
            episode: Episode::default(),
            action_space: Self::torque_space(),
        }
    }

    /// `Box([−2], [2])`: the torque, clipped when stepped.
    pub fn torque_space() -> Space {
        Space::Box {
            low: vec![-Self::MAX_TORQUE],
            high: vec![Self::MAX_TORQUE],
        }
    }

    /// A reset state: θ ~ U(−π, π), then θ̇ ~ U(−1, 1), drawn from `rng`.
    #[inline]
    pub fn sample_reset(rng: &mut Xoshiro256PlusPlus) -> [f64; 2] {
        [rng.random_range(-PI..PI), rng.random_range(-1.0..1.0)]
    }

    /// gymnasium's `angle_normalize`: `((x + π) mod 2π) − π` with numpy's floor-mod, in [−π, π).
    #[inline]
    pub fn angle_normalize(x: f64) -> f64 {
        let a = x + PI;
        let b = 2.0 * PI;
        // numpy's floor-mod: C fmod, shifted into [0, b) when the signs differ; zero becomes +0.
        let mut m = a % b;
        if m < 0.0 {
            m += b;
        } else if m == 0.0 {
            m = 0.0;
        }
        m - PI
    }

    /// One step from `s` under the (float32) torque `u`: returns the next state and the cost,
    /// in gymnasium's operation order and numpy 2's precisions.
    #[inline]
    pub fn dynamics(s: [f64; 2], u: f32) -> ([f64; 2], f64) {
        let [th, thdot] = s;
        let u = u.clamp(-Self::MAX_TORQUE as f32, Self::MAX_TORQUE as f32);
        let n = Self::angle_normalize(th);
        let cost = n * n + 0.1 * (thdot * thdot) + (0.001f32 * (u * u)) as f64;
        let gravity_term = 3.0 * Self::GRAVITY / (2.0 * Self::LENGTH) * th.sin();
        let torque_term = ((3.0 / (Self::MASS * Self::LENGTH * Self::LENGTH)) as f32 * u) as f64;
        let newthdot = (thdot + (gravity_term + torque_term) * Self::DT)
            .clamp(-Self::MAX_SPEED, Self::MAX_SPEED);
        let newth = th + newthdot * Self::DT;
        ([newth, newthdot], cost)
    }
}

impl Env for Pendulum {
    fn id(&self) -> &str {
        "Pendulum-v1"
    }

    /// `Box(±[1, 1, 8])`.
    fn observation_space(&self) -> Space {
        Space::Box {
            low: vec![-1.0, -1.0, -Self::MAX_SPEED],
            high: vec![1.0, 1.0, Self::MAX_SPEED],
        }
    }

    /// `Box([−2], [2])`: the torque; values outside are clipped when stepped.
    fn action_space(&self) -> Space {
        self.action_space.clone()
    }

    fn reset_into(&mut self, seed: Option<u64>, obs: &mut [f64]) {
        self.state = Self::sample_reset(self.episode.start(seed));
        self.observe(obs);
    }

    fn step_into(&mut self, action: &Action, obs: &mut [f64]) -> Result<StepOutcome> {
        self.episode
            .check_step(self.id(), action, &self.action_space, obs, 3)?;
        let Action::Continuous(v) = action else {
            unreachable!("validate() accepts only a one-entry vector here")
        };
        // gymnasium receives the torque as float32.
        let u = v[0] as f32;
        let (next, cost) = Self::dynamics(self.state, u);
        self.state = next;
        self.observe(obs);
        Ok(self.episode.outcome(-cost, false))
    }

    classic_state!();

    /// Writes `[cos θ, sin θ, θ̇]` rounded to f32.
    ///
    /// # Panics
    /// If `obs.len() != 3`.
    fn observe(&self, obs: &mut [f64]) {
        let [th, thdot] = self.state;
        super::write_f32(obs, &[th.cos(), th.sin(), thdot]);
    }
}
