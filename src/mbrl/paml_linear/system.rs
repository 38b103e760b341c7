//! The test bed: our rotating linear system, its exact return and its real rollouts.

use nalgebra::{DMatrix, DVector};

use super::{normal, normals, RotationModel, SharedRotationClass, ACT_DIM, RELEVANT};
use crate::error::{check_at_least, check_positive, Error, Result};
use crate::Rng;

// ANCHOR: system
/// Our own linear system in `R^D` (`D ≥ 2` even), horizon `H`, no discount:
///
/// ```text
/// relevant   x_{0:2}' = ρ R(ω) x_{0:2} + b a + σ_rel ε          (a ∈ R², R(ω) a rotation)
/// irrelevant x_j'     = λ_j x_j + σ_irr ε_j                      (j ≥ 2, no action)
/// reward     r(x, a)  = −‖x_{0:2}‖² − c ‖a‖²
/// ```
///
/// With `ρ > 1` the relevant pair spirals outwards unless the policy pushes back. The
/// irrelevant dimensions start at (and stay in) their stationary spread `σ_irr / √(1 − λ_j²)`,
/// several times the relevant one: most of the variance a model sees is theirs.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct RotatingSystem {
    /// `ρ`, the relevant pair's growth per step.
    pub rho: f64,
    /// `ω`, its rotation per step (radians).
    pub omega: f64,
    /// `b`, the action's gain on the relevant pair (`B = b I₂` there, 0 elsewhere).
    pub input_gain: f64,
    /// `σ_rel`.
    pub relevant_noise: f64,
    /// `λ_j` for each irrelevant dimension (`D − 2` of them).
    pub decay: Vec<f64>,
    /// `σ_irr`.
    pub irrelevant_noise: f64,
    /// `c`.
    pub action_cost: f64,
    /// `H`.
    pub horizon: usize,
    /// The policy's action noise `σ_a` (fixed: the policy learns only its gain).
    pub policy_std: f64,
}
// ANCHOR_END: system

impl RotatingSystem {
    /// The chapter's instance in `dim` dimensions: `ρ = 1.05`, `ω = π/2` (a quarter turn per
    /// step, so a policy that only pushes back along `x` does not help), `b = 0.5`,
    /// `σ_rel = 0.3`, `λ_j` alternating 0.5 and 0.3, `σ_irr = 3` (stationary spreads 3.5 and
    /// 3.1 against the relevant pair's ≈ 1), `c = 0.1`, `H = 10`, `σ_a = 1` (a noisy policy
    /// keeps REINFORCE's variance manageable: its score is `η x / σ_a`).
    pub fn new(dim: usize) -> Result<Self> {
        check_at_least("dim", dim, RELEVANT)?;
        if !dim.is_multiple_of(2) {
            return Err(Error::invalid(
                "dim",
                dim,
                "must be even (the model class pairs the coordinates)",
            ));
        }
        Ok(RotatingSystem {
            rho: 1.05,
            omega: std::f64::consts::FRAC_PI_2,
            input_gain: 0.5,
            relevant_noise: 0.3,
            decay: (RELEVANT..dim)
                .map(|j| if j % 2 == 0 { 0.5 } else { 0.3 })
                .collect(),
            irrelevant_noise: 3.0,
            action_cost: 0.1,
            horizon: 10,
            policy_std: 1.0,
        })
    }

    /// `D`.
    pub fn dim(&self) -> usize {
        RELEVANT + self.decay.len()
    }

    /// Checks every field; the error names the field, the value and what is allowed.
    pub fn validate(&self) -> Result<()> {
        if !self.decay.len().is_multiple_of(2) {
            return Err(Error::invalid(
                "decay",
                format!("{} entries", self.decay.len()),
                "must have an even number (D − 2, D even: the model class pairs the coordinates)",
            ));
        }
        for (name, v) in [
            ("rho", self.rho),
            ("omega", self.omega),
            ("input_gain", self.input_gain),
        ] {
            if !v.is_finite() {
                return Err(Error::invalid(name, v, "must be finite"));
            }
        }
        if let Some(l) = self.decay.iter().find(|l| l.is_nan() || l.abs() >= 1.0) {
            return Err(Error::invalid(
                "decay",
                l,
                "must be in (−1, 1) (the irrelevant dimensions decay)",
            ));
        }
        for (name, v) in [
            ("relevant_noise", self.relevant_noise),
            ("irrelevant_noise", self.irrelevant_noise),
            ("policy_std", self.policy_std),
        ] {
            check_positive(name, v)?;
        }
        if !(self.action_cost >= 0.0 && self.action_cost.is_finite()) {
            return Err(Error::invalid(
                "action_cost",
                self.action_cost,
                "must be finite and ≥ 0",
            ));
        }
        check_at_least("horizon", self.horizon, 1)
    }

    /// The relevant pair's dynamics `ρ R(ω)`.
    pub fn relevant_dynamics(&self) -> DMatrix<f64> {
        let (c, s) = (self.rho * self.omega.cos(), self.rho * self.omega.sin());
        DMatrix::from_row_slice(2, 2, &[c, -s, s, c])
    }

    /// The true model as a [`RotationModel`] of the class in `dim = 2` (no irrelevant
    /// dimensions): there the class holds the truth.
    pub fn as_model(&self) -> Result<RotationModel> {
        if self.dim() != RELEVANT {
            return Err(Error::invalid(
                "dim",
                self.dim(),
                "must be 2 for the shared class to hold the true model",
            ));
        }
        let class = SharedRotationClass { dim: RELEVANT };
        let mut phi = DVector::zeros(class.n_params());
        phi[0] = self.rho * self.omega.cos();
        phi[1] = self.rho * self.omega.sin();
        phi[class.b_index(0, 0)] = self.input_gain;
        phi[class.b_index(1, 1)] = self.input_gain;
        phi[class.sigma_index(0)] = self.relevant_noise;
        phi[class.sigma_index(1)] = self.relevant_noise;
        Ok(RotationModel { class, phi })
    }

    /// A start state: `x_{0:2} ~ N(0, I)`, `x_j ~ N(0, σ_irr² / (1 − λ_j²))`.
    pub fn sample_start(&self, rng: &mut Rng) -> DVector<f64> {
        let mut x = normals(self.dim(), rng);
        for (j, l) in self.decay.iter().enumerate() {
            x[RELEVANT + j] *= self.irrelevant_noise / (1.0 - l * l).sqrt();
        }
        x
    }

    /// One real step from `x` under `a`, its noise drawn from `rng`.
    pub fn step(&self, x: &DVector<f64>, a: &DVector<f64>, rng: &mut Rng) -> DVector<f64> {
        let mut next = DVector::zeros(self.dim());
        let rel = self.relevant_dynamics() * x.rows(0, RELEVANT);
        for j in 0..RELEVANT {
            next[j] = rel[j] + self.input_gain * a[j] + self.relevant_noise * normal(rng);
        }
        for (j, l) in self.decay.iter().enumerate() {
            next[RELEVANT + j] = l * x[RELEVANT + j] + self.irrelevant_noise * normal(rng);
        }
        next
    }

    /// `r(x, a) = −‖x_{0:2}‖² − c‖a‖²`.
    pub fn reward(&self, x: &DVector<f64>, a: &DVector<f64>) -> f64 {
        -x.rows(0, RELEVANT).norm_squared() - self.action_cost * a.norm_squared()
    }

    // ANCHOR: true_return
    /// The exact expected return `J(K) = Σ_{t<H} E[r_t]` of the policy `a = K x_{0:2} + σ_a η`.
    /// The relevant pair is a Gaussian with covariance
    ///
    /// ```text
    /// Σ₀ = I,   Σ_{t+1} = F Σ_t Fᵀ + (b² σ_a² + σ_rel²) I,   F = ρR(ω) + b K,
    /// E[r_t] = −tr Σ_t − c (tr(K Σ_t Kᵀ) + m σ_a²)
    /// ```
    ///
    /// (the irrelevant dimensions never reach the reward or the action).
    pub fn true_return(&self, k: &DMatrix<f64>) -> f64 {
        let f = self.relevant_dynamics() + k * self.input_gain;
        let w = (self.input_gain * self.policy_std).powi(2) + self.relevant_noise.powi(2);
        let mut sigma = DMatrix::<f64>::identity(RELEVANT, RELEVANT);
        let mut j = 0.0;
        for _ in 0..self.horizon {
            let action_var =
                (k * &sigma * k.transpose()).trace() + ACT_DIM as f64 * self.policy_std.powi(2);
            j -= sigma.trace() + self.action_cost * action_var;
            sigma = &f * &sigma * f.transpose() + DMatrix::identity(RELEVANT, RELEVANT) * w;
        }
        j
    }
    // ANCHOR_END: true_return

    pub(super) fn check_gain(&self, k: &DMatrix<f64>) -> Result<()> {
        if k.shape() != (ACT_DIM, RELEVANT) || k.iter().any(|v| !v.is_finite()) {
            return Err(Error::invalid(
                "K",
                format!("{}×{}", k.nrows(), k.ncols()),
                format!("must be a finite {ACT_DIM}×{RELEVANT} gain"),
            ));
        }
        Ok(())
    }

    /// `n` real episodes of the policy `a = K x_{0:2} + σ_a η` from fresh start states.
    pub fn rollouts(&self, k: &DMatrix<f64>, n: usize, rng: &mut Rng) -> Result<Rollouts> {
        self.check_gain(k)?;
        check_at_least("episodes", n, 1)?;
        let mut out = Rollouts::default();
        for _ in 0..n {
            let mut x = self.sample_start(rng);
            let mut ep = Episode::default();
            for _ in 0..self.horizon {
                let eta = normals(ACT_DIM, rng);
                let a = k * x.rows(0, RELEVANT) + &eta * self.policy_std;
                ep.rewards.push(self.reward(&x, &a));
                let next = self.step(&x, &a, rng);
                ep.states.push(std::mem::replace(&mut x, next));
                ep.actions.push(a);
                ep.eta.push(eta);
            }
            ep.states.push(x);
            out.episodes.push(ep);
        }
        Ok(out)
    }
}

/// One episode: states `x_0..x_H`, actions `a_t`, the policy noises `η_t` that drew them (the
/// agent drew them, so it knows them even in the real world) and rewards `r_t`.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Episode {
    /// `x_0, …, x_H`.
    pub states: Vec<DVector<f64>>,
    /// `a_0, …, a_{H−1}`.
    pub actions: Vec<DVector<f64>>,
    /// `η_t = (a_t − K x_t) / σ_a`.
    pub eta: Vec<DVector<f64>>,
    /// `r_0, …, r_{H−1}`.
    pub rewards: Vec<f64>,
}

/// A batch of episodes.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Rollouts {
    /// The episodes.
    pub episodes: Vec<Episode>,
}

impl Rollouts {
    /// The start states `x_0` of every episode.
    pub fn starts(&self) -> Vec<DVector<f64>> {
        self.episodes.iter().map(|e| e.states[0].clone()).collect()
    }

    /// The mean return `(1/N) Σ_i Σ_t r_{i,t}`.
    pub fn mean_return(&self) -> f64 {
        let n = self.episodes.len().max(1) as f64;
        self.episodes
            .iter()
            .map(|e| e.rewards.iter().sum::<f64>())
            .sum::<f64>()
            / n
    }

    /// Every transition `(x_t, a_t, x_{t+1})`.
    pub fn transitions(
        &self,
    ) -> impl Iterator<Item = (&DVector<f64>, &DVector<f64>, &DVector<f64>)> {
        self.episodes.iter().flat_map(|e| {
            (0..e.actions.len()).map(move |t| (&e.states[t], &e.actions[t], &e.states[t + 1]))
        })
    }
}
