//! Acrobot-v1: swing the tip of a two-link chain, actuated at the elbow, above a line.

use std::f64::consts::PI;

use rand::RngExt;

use crate::env::episode::Episode;
use crate::env::{Action, Env, Space, StepOutcome};
use crate::error::Result;

/// The layout of the state, as errors name it.
const LAYOUT: &str = "[theta1, theta2, theta1_dot, theta2_dot]";

/// Acrobot-v1 with the "book" dynamics (Sutton & Barto), bit for bit as gymnasium 1.4.
///
/// State `[θ₁, θ₂, θ̇₁, θ̇₂]` (θ₁ = 0 hangs down, θ₂ is relative to link 1). With torque τ:
///
/// ```text
/// d₁ = m₁l_c1² + m₂(l₁² + l_c2² + 2l₁l_c2 cos θ₂) + I₁ + I₂
/// d₂ = m₂(l_c2² + l₁l_c2 cos θ₂) + I₂
/// φ₂ = m₂l_c2 g cos(θ₁ + θ₂ − π/2)
/// φ₁ = −m₂l₁l_c2 θ̇₂² sin θ₂ − 2m₂l₁l_c2 θ̇₂θ̇₁ sin θ₂ + (m₁l_c1 + m₂l₁) g cos(θ₁ − π/2) + φ₂
/// θ̈₂ = (τ + d₂/d₁·φ₁ − m₂l₁l_c2 θ̇₁² sin θ₂ − φ₂) / (m₂l_c2² + I₂ − d₂²/d₁)
/// θ̈₁ = −(d₂θ̈₂ + φ₁) / d₁
/// ```
///
/// One classic RK4 step of the state augmented with τ over `[0, 0.2]`; then θ₁, θ₂ are wrapped
/// into `[−π, π]` and θ̇₁, θ̇₂ clipped to ±4π, ±9π. Terminated when the tip is above the line,
/// `−cos θ₁ − cos(θ₁ + θ₂) > 1`; reward −1 per step, 0 on the terminating step. The base env never
/// truncates; the registry's 500-step limit is applied by [`crate::env::TimeLimit`].
/// Observation `[cos θ₁, sin θ₁, cos θ₂, sin θ₂, θ̇₁, θ̇₂]` cast to float32.
/// Reset: four values ~ U(−0.1, 0.1) rounded to float32 (as gymnasium stores them).
///
/// Stepping before the first reset (or `set_state`) or after termination is an error.
#[derive(Debug, Clone, Default)]
pub struct Acrobot {
    state: [f64; 4],
    episode: Episode,
}

/// gymnasium's `wrap`: shifts `x` by whole turns `M − m` until `m <= x <= M`.
///
/// The while-loops are kept for bit-exactness; values far outside (and non-finite ones, which
/// would loop forever) are reduced with one `rem_euclid` instead.
#[inline]
fn wrap(mut x: f64, m: f64, big_m: f64) -> f64 {
    let diff = big_m - m;
    if !x.is_finite() {
        return x;
    }
    if x.abs() > 1e6 {
        x = (x - m).rem_euclid(diff) + m;
    }
    while x > big_m {
        x -= diff;
    }
    while x < m {
        x += diff;
    }
    x
}

impl Acrobot {
    /// Integration interval of one step (s): one RK4 step over `[0, DT]`.
    pub const DT: f64 = 0.2;
    /// Length of link 1, l₁ (m).
    pub const LINK_LENGTH_1: f64 = 1.0;
    /// Length of link 2, l₂ (m) (it only matters for the termination height, which uses 1).
    pub const LINK_LENGTH_2: f64 = 1.0;
    /// Mass of link 1, m₁ (kg).
    pub const LINK_MASS_1: f64 = 1.0;
    /// Mass of link 2, m₂ (kg).
    pub const LINK_MASS_2: f64 = 1.0;
    /// Position of link 1's centre of mass along it, l_c1 (m).
    pub const LINK_COM_POS_1: f64 = 0.5;
    /// Position of link 2's centre of mass along it, l_c2 (m).
    pub const LINK_COM_POS_2: f64 = 0.5;
    /// Moment of inertia of either link, I₁ = I₂ (kg·m²).
    pub const LINK_MOI: f64 = 1.0;
    /// Gravitational acceleration g (m/s²).
    pub const GRAVITY: f64 = 9.8;
    /// θ̇₁ is clipped to `[−4π, 4π]`.
    pub const MAX_VEL_1: f64 = 4.0 * PI;
    /// θ̇₂ is clipped to `[−9π, 9π]`.
    pub const MAX_VEL_2: f64 = 9.0 * PI;
    /// Elbow torque for actions 0, 1, 2 (N·m).
    pub const AVAIL_TORQUE: [f64; 3] = [-1.0, 0.0, 1.0];
    /// Episode limit that the registry applies with [`crate::env::TimeLimit`].
    pub const MAX_EPISODE_STEPS: usize = 500;

    /// Two hanging links at rest, RNG seeded with 0; call `reset` before stepping.
    pub fn new() -> Self {
        Self::default()
    }

    /// Time derivative of the augmented state `[θ₁, θ₂, θ̇₁, θ̇₂, τ]` (book dynamics), in
    /// gymnasium's operation order.
    #[inline]
    pub fn dsdt(s: &[f64; 5]) -> [f64; 5] {
        let (m1, m2) = (Self::LINK_MASS_1, Self::LINK_MASS_2);
        let (l1, lc1, lc2) = (
            Self::LINK_LENGTH_1,
            Self::LINK_COM_POS_1,
            Self::LINK_COM_POS_2,
        );
        let (i1, i2) = (Self::LINK_MOI, Self::LINK_MOI);
        let g = Self::GRAVITY;
        let [theta1, theta2, dtheta1, dtheta2, a] = *s;
        let (sin2, cos2) = (theta2.sin(), theta2.cos());
        let d1 = m1 * (lc1 * lc1) + m2 * (l1 * l1 + lc2 * lc2 + 2.0 * l1 * lc2 * cos2) + i1 + i2;
        let d2 = m2 * (lc2 * lc2 + l1 * lc2 * cos2) + i2;
        let phi2 = m2 * lc2 * g * (theta1 + theta2 - PI / 2.0).cos();
        let phi1 = -m2 * l1 * lc2 * (dtheta2 * dtheta2) * sin2
            - 2.0 * m2 * l1 * lc2 * dtheta2 * dtheta1 * sin2
            + (m1 * lc1 + m2 * l1) * g * (theta1 - PI / 2.0).cos()
            + phi2;
        let ddtheta2 = (a + d2 / d1 * phi1 - m2 * l1 * lc2 * (dtheta1 * dtheta1) * sin2 - phi2)
            / (m2 * (lc2 * lc2) + i2 - (d2 * d2) / d1);
        let ddtheta1 = -(d2 * ddtheta2 + phi1) / d1;
        [dtheta1, dtheta2, ddtheta1, ddtheta2, 0.0]
    }

    /// One step from `s` under torque `torque`: a single classic RK4 step of the augmented
    /// state over `[0, DT]`, then the angle wrap and the velocity clip.
    #[inline]
    pub fn dynamics(s: [f64; 4], torque: f64) -> [f64; 4] {
        let y0 = [s[0], s[1], s[2], s[3], torque];
        let dt = Self::DT - 0.0;
        let dt2 = dt / 2.0;
        let shifted =
            |k: &[f64; 5], h: f64| -> [f64; 5] { std::array::from_fn(|i| y0[i] + h * k[i]) };
        let k1 = Self::dsdt(&y0);
        let k2 = Self::dsdt(&shifted(&k1, dt2));
        let k3 = Self::dsdt(&shifted(&k2, dt2));
        let k4 = Self::dsdt(&shifted(&k3, dt));
        let w = dt / 6.0;
        let y1: [f64; 4] =
            std::array::from_fn(|i| y0[i] + w * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]));
        [
            wrap(y1[0], -PI, PI),
            wrap(y1[1], -PI, PI),
            y1[2].clamp(-Self::MAX_VEL_1, Self::MAX_VEL_1),
            y1[3].clamp(-Self::MAX_VEL_2, Self::MAX_VEL_2),
        ]
    }

    /// True if the tip is above the line one link length over the pivot:
    /// `−cos θ₁ − cos(θ₁ + θ₂) > 1`.
    #[inline]
    pub fn is_terminal(s: &[f64; 4]) -> bool {
        -s[0].cos() - (s[1] + s[0]).cos() > 1.0
    }

    /// The reward of a step: −1, or 0 on the terminating one.
    #[inline]
    pub fn reward(terminated: bool) -> f64 {
        if terminated {
            0.0
        } else {
            -1.0
        }
    }
}

impl Env for Acrobot {
    fn id(&self) -> &str {
        "Acrobot-v1"
    }

    /// `Box(±[1, 1, 1, 1, 4π, 9π])` (bounds rounded to f32, as gymnasium stores them).
    fn observation_space(&self) -> Space {
        let high = vec![
            1.0,
            1.0,
            1.0,
            1.0,
            Self::MAX_VEL_1 as f32 as f64,
            Self::MAX_VEL_2 as f32 as f64,
        ];
        Space::Box {
            low: high.iter().map(|h| -h).collect(),
            high,
        }
    }

    /// `Discrete(3)`: elbow torque −1, 0, +1.
    fn action_space(&self) -> Space {
        Space::Discrete { n: 3 }
    }

    fn reset_into(&mut self, seed: Option<u64>, obs: &mut [f64]) {
        let rng = self.episode.start(seed);
        self.state = std::array::from_fn(|_| rng.random_range(-0.1..0.1) as f32 as f64);
        self.observe(obs);
    }

    fn step_into(&mut self, action: &Action, obs: &mut [f64]) -> Result<StepOutcome> {
        self.episode
            .check_step(self.id(), action, &self.action_space(), obs, 6)?;
        let Action::Discrete(a) = *action else {
            unreachable!("validate() accepts only an index here")
        };
        self.state = Self::dynamics(self.state, Self::AVAIL_TORQUE[a]);
        let terminated = Self::is_terminal(&self.state);
        self.observe(obs);
        Ok(self.episode.outcome(Self::reward(terminated), terminated))
    }

    classic_state!();

    /// Writes `[cos θ₁, sin θ₁, cos θ₂, sin θ₂, θ̇₁, θ̇₂]` rounded to f32.
    ///
    /// # Panics
    /// If `obs.len() != 6`.
    fn observe(&self, obs: &mut [f64]) {
        let [t1, t2, v1, v2] = self.state;
        super::write_f32(obs, &[t1.cos(), t1.sin(), t2.cos(), t2.sin(), v1, v2]);
    }
}
