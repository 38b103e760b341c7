//! CartPole-v1: balance a pole on a cart pushed left or right.

use rand::RngExt;
use rand_xoshiro::Xoshiro256PlusPlus;

use crate::env::episode::Episode;
use crate::env::{Action, Env, Space, StepOutcome};
use crate::error::Result;

/// The layout of the state, as errors name it.
const LAYOUT: &str = "[x, x_dot, theta, theta_dot]";

/// CartPole-v1, bit for bit as gymnasium 1.4 computes it.
///
/// State `[x, ẋ, θ, θ̇]` (float64). With force `F = ±10`, `M = m_p + m_c`, `l` the half-length:
///
/// ```text
/// temp = (F + m_p·l·θ̇²·sin θ) / M
/// θ̈    = (g·sin θ − cos θ·temp) / (l·(4/3 − m_p·cos²θ / M))
/// ẍ    = temp − m_p·l·θ̈·cos θ / M
/// ```
///
/// then one explicit Euler step of length τ, positions advancing with the *old* velocities:
/// `x' = x + τ·ẋ`, `ẋ' = ẋ + τ·ẍ`, `θ' = θ + τ·θ̇`, `θ̇' = θ̇ + τ·θ̈`.
///
/// Reward 1 on every step, the terminating one included. Terminated when `|x'| > 2.4` or
/// `|θ'| > 12°`. The base env never truncates; the registry's 500-step limit is applied by
/// [`crate::env::TimeLimit`] (see [`Env::max_episode_steps`]). Observation: the state cast to
/// float32 (widened back to f64). Reset: each state entry ~ U(−0.05, 0.05).
///
/// Stepping before the first reset (or `set_state`) or after termination is an error.
#[derive(Debug, Clone, Default)]
pub struct CartPole {
    state: [f64; 4],
    episode: Episode,
}

impl CartPole {
    /// Gravitational acceleration g (m/s²).
    pub const GRAVITY: f64 = 9.8;
    /// Mass of the cart m_c (kg).
    pub const MASS_CART: f64 = 1.0;
    /// Mass of the pole m_p (kg).
    pub const MASS_POLE: f64 = 0.1;
    /// Total mass M = m_p + m_c (kg), summed in gymnasium's order.
    pub const TOTAL_MASS: f64 = Self::MASS_POLE + Self::MASS_CART;
    /// Half the pole's length l (m): the distance from the pivot to the pole's centre of mass.
    pub const HALF_LENGTH: f64 = 0.5;
    /// m_p·l, the pole's mass times its half-length (kg·m).
    pub const POLE_MASS_LENGTH: f64 = Self::MASS_POLE * Self::HALF_LENGTH;
    /// Magnitude of the force on the cart (N): action 1 pushes with +F, action 0 with −F.
    pub const FORCE_MAG: f64 = 10.0;
    /// Time step τ of the explicit Euler integrator (s).
    pub const TAU: f64 = 0.02;
    /// The episode terminates when |x| exceeds this (m).
    pub const X_THRESHOLD: f64 = 2.4;
    /// The episode terminates when |θ| exceeds this: 12° = 12·2π/360 rad.
    pub const THETA_THRESHOLD_RADIANS: f64 = 12.0 * 2.0 * std::f64::consts::PI / 360.0;
    /// Episode limit that the registry applies with [`crate::env::TimeLimit`].
    pub const MAX_EPISODE_STEPS: usize = 500;

    /// A cart-pole at rest at the origin, RNG seeded with 0; call `reset` before stepping.
    pub fn new() -> Self {
        Self::default()
    }

    /// A reset state: each entry ~ U(−0.05, 0.05), drawn in order from `rng`.
    #[inline]
    pub fn sample_reset(rng: &mut Xoshiro256PlusPlus) -> [f64; 4] {
        std::array::from_fn(|_| rng.random_range(-0.05..0.05))
    }

    /// One Euler step of the dynamics from `s` under force `force` (N), in gymnasium's exact
    /// operation order (a one-ulp change here grows to ~1e-2 within an episode).
    #[inline]
    pub fn dynamics(s: [f64; 4], force: f64) -> [f64; 4] {
        let [x, x_dot, theta, theta_dot] = s;
        let costheta = theta.cos();
        let sintheta = theta.sin();
        let temp = (force + Self::POLE_MASS_LENGTH * (theta_dot * theta_dot) * sintheta)
            / Self::TOTAL_MASS;
        let thetaacc = (Self::GRAVITY * sintheta - costheta * temp)
            / (Self::HALF_LENGTH
                * (4.0 / 3.0 - Self::MASS_POLE * (costheta * costheta) / Self::TOTAL_MASS));
        let xacc = temp - Self::POLE_MASS_LENGTH * thetaacc * costheta / Self::TOTAL_MASS;
        [
            x + Self::TAU * x_dot,
            x_dot + Self::TAU * xacc,
            theta + Self::TAU * theta_dot,
            theta_dot + Self::TAU * thetaacc,
        ]
    }

    /// True if the state is outside the track or the pole has fallen past 12°.
    #[inline]
    pub fn is_terminal(s: &[f64; 4]) -> bool {
        s[0] < -Self::X_THRESHOLD
            || s[0] > Self::X_THRESHOLD
            || s[2] < -Self::THETA_THRESHOLD_RADIANS
            || s[2] > Self::THETA_THRESHOLD_RADIANS
    }
}

impl Env for CartPole {
    fn id(&self) -> &str {
        "CartPole-v1"
    }

    /// `Box(±[4.8, ∞, 24°, ∞])` (the finite bounds rounded to f32, as gymnasium stores them).
    fn observation_space(&self) -> Space {
        let x = (Self::X_THRESHOLD * 2.0) as f32 as f64;
        let th = (Self::THETA_THRESHOLD_RADIANS * 2.0) as f32 as f64;
        let high = vec![x, f64::INFINITY, th, f64::INFINITY];
        Space::Box {
            low: high.iter().map(|h| -h).collect(),
            high,
        }
    }

    /// `Discrete(2)`: 0 pushes left, 1 pushes right.
    fn action_space(&self) -> Space {
        Space::Discrete { n: 2 }
    }

    fn reset_into(&mut self, seed: Option<u64>, obs: &mut [f64]) {
        self.state = Self::sample_reset(self.episode.start(seed));
        self.observe(obs);
    }

    fn step_into(&mut self, action: &Action, obs: &mut [f64]) -> Result<StepOutcome> {
        self.episode
            .check_step(self.id(), action, &self.action_space(), obs, 4)?;
        let force = match action {
            Action::Discrete(1) => Self::FORCE_MAG,
            _ => -Self::FORCE_MAG,
        };
        self.state = Self::dynamics(self.state, force);
        self.observe(obs);
        Ok(self.episode.outcome(1.0, Self::is_terminal(&self.state)))
    }

    classic_state!();

    /// Writes `[x, ẋ, θ, θ̇]` rounded to f32.
    ///
    /// # Panics
    /// If `obs.len() != 4`.
    fn observe(&self, obs: &mut [f64]) {
        super::write_f32(obs, &self.state);
    }
}
