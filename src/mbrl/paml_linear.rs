//! Policy-aware model learning (PAML) on a continuous linear system, with REINFORCE as the
//! planner (chapter 7, part B).
//!
//! PAML (Abachi, Ghavamzadeh & Farahmand 2020) learns the model so that the policy gradient
//! computed in the model matches the one of the real world,
//!
//! ```text
//! L(φ) = ‖ ∇_θ J_P(π_θ) − ∇_θ J_P̂φ(π_θ) ‖² ,
//! ```
//!
//! at the policy `π_θ` the planner is about to improve. Here both gradients are REINFORCE
//! estimates ([`reinforce_gradient`]): the real one from real trajectories, the model's from
//! trajectories rolled out in the model from the **same start states**. The model's rollouts
//! are reparameterized — `x_{t+1} = μ_φ(x_t, a_t) + σ ⊙ ε_t`, `a_t = K x_t + σ_a η_t` with the
//! noises `ε, η` drawn once ([`ModelNoise`]) — so the model's estimate is a smooth function of
//! `φ` and [`paml_loss_grad`] differentiates it exactly by carrying the tangents `∂x_t/∂φ`
//! forward through the rollouts.
//!
//! - [`RotatingSystem`]: our own test bed, two relevant dimensions that rotate and are
//!   driven by the action, `D − 2` irrelevant ones that decay with large noise.
//! - [`SharedRotationClass`]: a model class too small for it, one 2×2 rotation-and-scale block
//!   shared by every pair of coordinates. MLE spends it on the loud irrelevant pairs.
//! - [`closed_loop`]: collect real data, fit the model (MLE or PAML), take REINFORCE steps in
//!   the model; the true return of the policy is exact ([`RotatingSystem::true_return`]).

use nalgebra::{DMatrix, DVector};
use rand_distr::{Distribution, StandardNormal};

use crate::error::{check_at_least, check_positive, Error, Result};
use crate::optim::Adam;
use crate::pg::estimators::reward_to_go;
use crate::Rng;

/// The relevant dimensions: the first two coordinates, the only ones the reward reads and the
/// policy sees.
pub const RELEVANT: usize = 2;
/// The action's dimension `m`.
pub const ACT_DIM: usize = 2;

fn normal(rng: &mut Rng) -> f64 {
    StandardNormal.sample(rng)
}

fn normals(n: usize, rng: &mut Rng) -> DVector<f64> {
    DVector::from_fn(n, |_, _| normal(rng))
}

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

    fn check_gain(&self, k: &DMatrix<f64>) -> Result<()> {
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

/// `vec(K)` index of `K[j, k]` (column-major, as nalgebra stores it).
fn k_index(j: usize, k: usize) -> usize {
    k * ACT_DIM + j
}

// ANCHOR: reinforce_gradient
/// REINFORCE's estimate of `∇_K J`, with the reward-to-go and the per-step batch-mean baseline:
///
/// ```text
/// ĝ = (1/N) Σ_i Σ_t ∇_K log π(a_{i,t}|x_{i,t}) (G_{i,t} − b_t),
/// ∇_K log π(a|x) = (a − K x) xᵀ / σ_a² = η xᵀ / σ_a,     b_t = (1/N) Σ_i G_{i,t}
/// ```
///
/// (`x` = the relevant pair; `ĝ` as `vec(K)`, column-major). The same code scores real and
/// model episodes, so PAML compares like with like.
pub fn reinforce_gradient(batch: &Rollouts, policy_std: f64) -> DVector<f64> {
    let n = batch.episodes.len() as f64;
    let togo: Vec<Vec<f64>> = batch
        .episodes
        .iter()
        .map(|e| reward_to_go(&e.rewards, 1.0))
        .collect();
    let horizon = togo.iter().map(Vec::len).max().unwrap_or(0);
    let baseline: Vec<f64> = (0..horizon)
        .map(|t| togo.iter().map(|g| g[t]).sum::<f64>() / n)
        .collect();
    let mut g = DVector::zeros(ACT_DIM * RELEVANT);
    for (e, togo) in batch.episodes.iter().zip(&togo) {
        for t in 0..e.rewards.len() {
            let weight = (togo[t] - baseline[t]) / (policy_std * n);
            for j in 0..ACT_DIM {
                for k in 0..RELEVANT {
                    g[k_index(j, k)] += e.eta[t][j] * e.states[t][k] * weight;
                }
            }
        }
    }
    g
}
// ANCHOR_END: reinforce_gradient

// ANCHOR: model_class
/// The model class: `x' ~ N(s x + w J x + B̂ a, diag(σ²))`, where `J` turns every pair of
/// coordinates `(x_{2p}, x_{2p+1})` by 90° (`(Jx)_{2p} = −x_{2p+1}`, `(Jx)_{2p+1} = x_{2p}`).
///
/// So every pair gets the same 2×2 block `[[s, −w], [w, s]]` — a scaled rotation — with a free
/// input matrix `B̂` (`D × m`) and free noise scales `σ` (`D`). The parameters are
/// `φ = (s, w, vec B̂, σ)`, `p = 2 + Dm + D`. It holds the true system only when `D = 2`: the
/// relevant pair rotates, the irrelevant pairs only decay, and one block cannot do both.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SharedRotationClass {
    /// `D` (even).
    pub dim: usize,
}
// ANCHOR_END: model_class

/// A model of [`SharedRotationClass`]: its parameters `φ`.
#[derive(Debug, Clone, PartialEq)]
pub struct RotationModel {
    /// The class.
    pub class: SharedRotationClass,
    /// `φ = (s, w, vec B̂, σ)`.
    pub phi: DVector<f64>,
}

impl SharedRotationClass {
    /// `p = 2 + D m + D`.
    pub fn n_params(&self) -> usize {
        2 + self.dim * ACT_DIM + self.dim
    }

    /// Where `B̂[i, j]` sits in `φ`.
    pub fn b_index(&self, i: usize, j: usize) -> usize {
        2 + j * self.dim + i
    }

    /// Where `σ_i` sits in `φ`.
    pub fn sigma_index(&self, i: usize) -> usize {
        2 + self.dim * ACT_DIM + i
    }

    /// `J x`.
    pub fn turn(x: &DVector<f64>) -> DVector<f64> {
        DVector::from_fn(
            x.len(),
            |i, _| if i % 2 == 0 { -x[i + 1] } else { x[i - 1] },
        )
    }

    /// `∂x'/∂φ` at fixed `(x, a, ε)` for `x' = s x + w J x + B̂ a + σ ⊙ ε`: the `D × p` matrix
    /// `[x, Jx, a₁ I, …, a_m I, diag(ε)]` (the mean's columns are `Ψ(x, a)`, the mean being
    /// linear in them).
    fn jacobian(&self, x: &DVector<f64>, a: &DVector<f64>, eps: &DVector<f64>) -> DMatrix<f64> {
        let d = self.dim;
        let mut psi = DMatrix::zeros(d, self.n_params());
        psi.set_column(0, x);
        psi.set_column(1, &Self::turn(x));
        for i in 0..d {
            for j in 0..ACT_DIM {
                psi[(i, self.b_index(i, j))] = a[j];
            }
            psi[(i, self.sigma_index(i))] = eps[i];
        }
        psi
    }

    // ANCHOR: fit_mle
    /// Maximum likelihood on every coordinate: `(s, w, B̂)` by least squares of `x'` on
    /// `Ψ(x, a) = [x, Jx, a₁I, …, a_mI]` over all transitions, then `σ_i²` = the mean squared
    /// residual of coordinate `i`. With the irrelevant pairs `D/2 − 1` times as many and far
    /// louder, `(s, w)` is pulled to their decay and no rotation.
    pub fn fit_mle(&self, data: &Rollouts) -> Result<RotationModel> {
        self.fit_least_squares(data, self.dim)
    }

    /// Least squares of the first `rows` coordinates of `x'` on their rows of `Ψ(x, a)`, then
    /// `σ_i²` = the mean squared residual of every coordinate `i`.
    fn fit_least_squares(&self, data: &Rollouts, rows: usize) -> Result<RotationModel> {
        let mean_params = 2 + self.dim * ACT_DIM;
        let mut gram = DMatrix::zeros(mean_params, mean_params);
        let mut rhs = DVector::zeros(mean_params);
        let mut n = 0usize;
        let zero = DVector::zeros(self.dim);
        for (x, a, next) in data.transitions() {
            if x.len() != self.dim {
                return Err(Error::invalid(
                    "data",
                    format!("{} dimensions", x.len()),
                    format!("must have the class's dimension {}", self.dim),
                ));
            }
            let psi = self
                .jacobian(x, a, &zero)
                .view((0, 0), (rows, mean_params))
                .into_owned();
            gram += psi.transpose() * &psi;
            rhs += psi.transpose() * next.rows(0, rows);
            n += 1;
        }
        if n == 0 {
            return Err(Error::invalid(
                "data",
                0,
                "must hold at least one transition",
            ));
        }
        let theta = gram
            .pseudo_inverse(1e-12)
            .map_err(|e| Error::invalid("normal equations", e, "must have a pseudo-inverse"))?
            * rhs;
        let mut phi = DVector::zeros(self.n_params());
        phi.rows_mut(0, mean_params).copy_from(&theta);
        let mut model = RotationModel { class: *self, phi };
        let mut sse = DVector::zeros(self.dim);
        for (x, a, next) in data.transitions() {
            sse += (next - model.mean(x, a)).map(|e| e * e);
        }
        for i in 0..self.dim {
            model.phi[self.sigma_index(i)] = (sse[i] / n as f64).sqrt();
        }
        Ok(model)
    }
    // ANCHOR_END: fit_mle

    // ANCHOR: fit_value_aware
    /// VAML with the value class spanned by the coordinates the reward reads,
    /// `F = {x ↦ vᵀ x_rel : ‖v‖ ≤ B}`: chapter 6's closed form makes the loss
    /// `Σ_i sup_{V ∈ F} |V(X'_i) − (P̂V)(X_i, A_i)|² = B² Σ_i ‖X'_{i,rel} − μ̂_rel(X_i, A_i)‖²`,
    /// least squares on the relevant pair alone. The irrelevant rows of `B̂` then have no data
    /// and stay 0; their `σ_i` are the residuals of the fitted block. With the value class
    /// `{vᵀx}` over *every* coordinate the same closed form gives back the MLE, so this fit is
    /// only as good as the planner's knowledge of which coordinates its values depend on.
    pub fn fit_value_aware(&self, data: &Rollouts) -> Result<RotationModel> {
        self.fit_least_squares(data, RELEVANT)
    }
    // ANCHOR_END: fit_value_aware
}

impl RotationModel {
    /// `s`, the shared block's scale `ρ̂ cos ω̂`.
    pub fn scale(&self) -> f64 {
        self.phi[0]
    }

    /// `w`, the shared block's rotation part `ρ̂ sin ω̂`.
    pub fn rotation(&self) -> f64 {
        self.phi[1]
    }

    /// `B̂`, `D × m`.
    pub fn input(&self) -> DMatrix<f64> {
        let c = self.class;
        DMatrix::from_fn(c.dim, ACT_DIM, |i, j| self.phi[c.b_index(i, j)])
    }

    /// The predicted mean `s x + w J x + B̂ a`.
    pub fn mean(&self, x: &DVector<f64>, a: &DVector<f64>) -> DVector<f64> {
        x * self.scale() + SharedRotationClass::turn(x) * self.rotation() + self.input() * a
    }

    /// The one-step mean squared error `(1/n|I|) Σ_t Σ_{i∈I} (x'_{t,i} − μ̂_i(x_t, a_t))²` of
    /// the mean over the coordinates `I` (all of them, or only the relevant pair) of `data`.
    pub fn one_step_mse(&self, data: &Rollouts, relevant_only: bool) -> f64 {
        let dims = if relevant_only {
            RELEVANT
        } else {
            self.class.dim
        };
        let (mut sse, mut n) = (0.0, 0usize);
        for (x, a, next) in data.transitions() {
            sse += (next - self.mean(x, a)).rows(0, dims).norm_squared();
            n += dims;
        }
        sse / n.max(1) as f64
    }
}

// ANCHOR: model_noise
/// The noises of `N` model episodes, drawn once: start states `x_{i,0}` (the real batch's),
/// model noises `ε_{i,t} ∈ R^D` and policy noises `η_{i,t} ∈ R^m`. With them fixed, a model
/// episode `x_{t+1} = μ_φ(x_t, a_t) + σ ⊙ ε_t`, `a_t = K x_t + σ_a η_t` is a differentiable
/// function of `φ` (the reparameterization trick), and so is the model's gradient estimate.
#[derive(Debug, Clone, PartialEq)]
pub struct ModelNoise {
    /// `x_{i,0}`.
    pub starts: Vec<DVector<f64>>,
    /// `ε_{i,t}`.
    pub eps: Vec<Vec<DVector<f64>>>,
    /// `η_{i,t}`.
    pub eta: Vec<Vec<DVector<f64>>>,
}
// ANCHOR_END: model_noise

impl ModelNoise {
    /// `episodes` episodes of `horizon` steps, episode `i` starting from `starts[i mod len]`.
    pub fn draw(
        starts: &[DVector<f64>],
        episodes: usize,
        horizon: usize,
        rng: &mut Rng,
    ) -> Result<Self> {
        check_at_least("starts", starts.len(), 1)?;
        check_at_least("model_episodes", episodes, 2)?;
        check_at_least("horizon", horizon, 1)?;
        let dim = starts[0].len();
        let mut noise = ModelNoise {
            starts: Vec::with_capacity(episodes),
            eps: Vec::with_capacity(episodes),
            eta: Vec::with_capacity(episodes),
        };
        for i in 0..episodes {
            noise.starts.push(starts[i % starts.len()].clone());
            let mut eps = Vec::with_capacity(horizon);
            let mut eta = Vec::with_capacity(horizon);
            for _ in 0..horizon {
                eps.push(normals(dim, rng));
                eta.push(normals(ACT_DIM, rng));
            }
            noise.eps.push(eps);
            noise.eta.push(eta);
        }
        Ok(noise)
    }
}

/// `∂x_t/∂φ` of one model step, a `D × p` matrix stored row-major (`[i · p + c]`).
type Tangent = Vec<f64>;

/// Rolls the model out with the fixed `noise` under the gain `k`, and returns the episodes
/// and, with `tangents`, `X_{i,t} = ∂x_{i,t}/∂φ` for every episode and step `t ≤ H`.
fn model_rollouts(
    system: &RotatingSystem,
    model: &RotationModel,
    k: &DMatrix<f64>,
    noise: &ModelNoise,
    tangents: bool,
) -> (Rollouts, Vec<Vec<Tangent>>) {
    let class = model.class;
    let (d, p) = (class.dim, class.n_params());
    let b_hat = model.input();
    let sigma = DVector::from_fn(d, |i, _| model.phi[class.sigma_index(i)]);
    let (s, w) = (model.scale(), model.rotation());
    // B̂ K, the action's feedback through the relevant pair: `D × 2`.
    let bk = &b_hat * k;
    let mut out = Rollouts::default();
    let mut all_tangents = Vec::new();
    for ((start, eps), eta) in noise.starts.iter().zip(&noise.eps).zip(&noise.eta) {
        let mut ep = Episode::default();
        let mut x = start.clone();
        let mut dx: Tangent = vec![0.0; d * p];
        let mut dxs = Vec::new();
        for (e, h) in eps.iter().zip(eta) {
            let a = k * x.rows(0, RELEVANT) + h * system.policy_std;
            let next = model.mean(&x, &a) + sigma.component_mul(e);
            if tangents {
                // X_{t+1} = (sI + wJ) X_t + B̂ K X_t^{0:2} + Ψ(x_t, a_t, ε_t): the chain rule
                // through the state and the action, plus φ's direct effect.
                let mut dnext = vec![0.0; d * p];
                for i in 0..d {
                    let (partner, sign) = if i % 2 == 0 {
                        (i + 1, -1.0)
                    } else {
                        (i - 1, 1.0)
                    };
                    let (bk0, bk1) = (bk[(i, 0)], bk[(i, 1)]);
                    for c in 0..p {
                        dnext[i * p + c] = s * dx[i * p + c]
                            + w * sign * dx[partner * p + c]
                            + bk0 * dx[c]
                            + bk1 * dx[p + c];
                    }
                    dnext[i * p] += x[i];
                    dnext[i * p + 1] += sign * x[partner];
                    for j in 0..ACT_DIM {
                        dnext[i * p + class.b_index(i, j)] += a[j];
                    }
                    dnext[i * p + class.sigma_index(i)] += e[i];
                }
                dxs.push(std::mem::replace(&mut dx, dnext));
            }
            ep.rewards.push(system.reward(&x, &a));
            ep.states.push(std::mem::replace(&mut x, next));
            ep.actions.push(a);
            ep.eta.push(h.clone());
        }
        ep.states.push(x);
        dxs.push(dx);
        out.episodes.push(ep);
        all_tangents.push(dxs);
    }
    (out, all_tangents)
}

/// Fails unless the gain, the model and the noise's start states fit `system`.
fn check_model_inputs(
    system: &RotatingSystem,
    model: &RotationModel,
    k: &DMatrix<f64>,
    noise: &ModelNoise,
) -> Result<()> {
    system.check_gain(k)?;
    if model.class.dim != system.dim()
        || noise.starts.first().map(|s| s.len()) != Some(system.dim())
    {
        return Err(Error::invalid(
            "model",
            format!("dimension {}", model.class.dim),
            format!(
                "must match the system's and the noise's dimension {}",
                system.dim()
            ),
        ));
    }
    Ok(())
}

/// Fails unless the real-world gradient has one entry per gain entry.
fn check_real_gradient(real_gradient: &DVector<f64>) -> Result<()> {
    if real_gradient.len() != ACT_DIM * RELEVANT {
        return Err(Error::invalid(
            "real_gradient",
            format!("{} entries", real_gradient.len()),
            format!("must have one per gain entry ({})", ACT_DIM * RELEVANT),
        ));
    }
    Ok(())
}

/// The model's REINFORCE estimate of `∇_K J_P̂` ([`reinforce_gradient`]) on the episodes that
/// `noise` fixes.
pub fn model_gradient(
    system: &RotatingSystem,
    model: &RotationModel,
    k: &DMatrix<f64>,
    noise: &ModelNoise,
) -> Result<DVector<f64>> {
    check_model_inputs(system, model, k, noise)?;
    let (batch, _) = model_rollouts(system, model, k, noise, false);
    Ok(reinforce_gradient(&batch, system.policy_std))
}

// ANCHOR: paml_loss_grad
/// The PAML loss `L(φ) = ‖g − ĝ_P̂φ‖²` against the real-world estimate `g`, and its gradient
/// `∇_φ L = −2 (∂ĝ/∂φ)ᵀ (g − ĝ)`. With `X_t = ∂x_t/∂φ` carried forward by
///
/// ```text
/// X₀ = 0,   X_{t+1} = (sI + wJ) X_t + B̂ K X_t^{0:2} + Ψ(x_t, a_t, ε_t)
/// ```
///
/// every piece of `ĝ = (1/N) Σ_{i,t} ψ_{i,t} (G_{i,t} − b_t)` has a derivative:
/// `∂ψ_{jk} = η_j ∂x_k / σ_a` (the score `ψ = η xᵀ/σ_a`), `∂r_t = −2 x_tᵀ X_t^{0:2} − 2c a_tᵀ K
/// X_t^{0:2}`, `∂G_t = Σ_{t'≥t} ∂r_{t'}`, `∂b_t = (1/N) Σ_i ∂G_{i,t}`, so
///
/// ```text
/// ∂ĝ = (1/N) Σ_{i,t} [ ∂ψ_{i,t} (G_{i,t} − b_t) + ψ_{i,t} (∂G_{i,t} − ∂b_t) ] .
/// ```
pub fn paml_loss_grad(
    system: &RotatingSystem,
    model: &RotationModel,
    k: &DMatrix<f64>,
    real_gradient: &DVector<f64>,
    noise: &ModelNoise,
) -> Result<(f64, DVector<f64>)> {
    check_model_inputs(system, model, k, noise)?;
    check_real_gradient(real_gradient)?;
    let p = model.class.n_params();
    let (batch, tangents) = model_rollouts(system, model, k, noise, true);
    let g_model = reinforce_gradient(&batch, system.policy_std);
    let n = batch.episodes.len() as f64;
    let sa = system.policy_std;
    let horizon = system.horizon;
    // Per episode: the reward-to-go G_t and its derivative ∂G_t (a row of p, at [t · p + c]).
    let mut togo = Vec::new();
    let mut dtogo = Vec::new();
    for (e, dx) in batch.episodes.iter().zip(&tangents) {
        let mut acc = vec![0.0; p];
        let mut d = vec![0.0; horizon * p];
        for t in (0..horizon).rev() {
            // ∂r_t = −2 x_tᵀ X_t^{0:2} − 2c a_tᵀ K X_t^{0:2} = −2 (x_t + c Kᵀa_t)ᵀ X_t^{0:2}.
            let coef = (e.states[t].rows(0, RELEVANT)
                + k.transpose() * &e.actions[t] * system.action_cost)
                * -2.0;
            for (c, acc) in acc.iter_mut().enumerate() {
                *acc += coef[0] * dx[t][c] + coef[1] * dx[t][p + c];
            }
            d[t * p..(t + 1) * p].copy_from_slice(&acc);
        }
        togo.push(reward_to_go(&e.rewards, 1.0));
        dtogo.push(d);
    }
    let baseline: Vec<f64> = (0..horizon)
        .map(|t| togo.iter().map(|g| g[t]).sum::<f64>() / n)
        .collect();
    let mut dbaseline = vec![0.0; horizon * p];
    for d in &dtogo {
        for (b, v) in dbaseline.iter_mut().zip(d) {
            *b += v / n;
        }
    }
    let mut jac = DMatrix::zeros(ACT_DIM * RELEVANT, p);
    for (i, e) in batch.episodes.iter().enumerate() {
        for t in 0..horizon {
            let adv = togo[i][t] - baseline[t];
            for j in 0..ACT_DIM {
                for kk in 0..RELEVANT {
                    let row = k_index(j, kk);
                    let eta = e.eta[t][j] / sa;
                    let psi = eta * e.states[t][kk];
                    let dx = &tangents[i][t][kk * p..(kk + 1) * p];
                    for c in 0..p {
                        let dadv = dtogo[i][t * p + c] - dbaseline[t * p + c];
                        jac[(row, c)] += eta * adv * dx[c] + psi * dadv;
                    }
                }
            }
        }
    }
    jac /= n;
    let residual = real_gradient - &g_model;
    let grad = jac.transpose() * &residual * -2.0;
    Ok((residual.norm_squared(), grad))
}
// ANCHOR_END: paml_loss_grad

/// The PAML loss alone (what [`paml_loss_grad`] returns first).
pub fn paml_loss(
    system: &RotatingSystem,
    model: &RotationModel,
    k: &DMatrix<f64>,
    real_gradient: &DVector<f64>,
    noise: &ModelNoise,
) -> Result<f64> {
    check_real_gradient(real_gradient)?;
    Ok((real_gradient - model_gradient(system, model, k, noise)?).norm_squared())
}

/// How the closed loop fits its model.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
#[cfg_attr(feature = "cli", derive(clap::ValueEnum))]
pub enum ModelFit {
    /// Maximum likelihood on all real transitions so far.
    Mle,
    /// VAML with the relevant pair's linear value features
    /// ([`SharedRotationClass::fit_value_aware`]) on all real transitions so far.
    Vaml,
    /// The MLE, then [`PamlLinearConfig::paml_steps`] Adam steps on the PAML loss at the
    /// current policy.
    Paml,
}

impl ModelFit {
    /// All three, in the lecture's order.
    pub const ALL: [ModelFit; 3] = [ModelFit::Mle, ModelFit::Vaml, ModelFit::Paml];

    /// The name in figures and tables.
    pub fn label(self) -> &'static str {
        match self {
            ModelFit::Mle => "MLE",
            ModelFit::Vaml => "VAML",
            ModelFit::Paml => "PAML",
        }
    }
}

impl std::fmt::Display for ModelFit {
    /// `mle`, `vaml` or `paml`.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            ModelFit::Mle => "mle",
            ModelFit::Vaml => "vaml",
            ModelFit::Paml => "paml",
        })
    }
}

impl std::str::FromStr for ModelFit {
    type Err = Error;

    /// Parses `mle`, `vaml` or `paml` (any case).
    fn from_str(name: &str) -> Result<Self> {
        match name.to_ascii_lowercase().as_str() {
            "mle" => Ok(ModelFit::Mle),
            "vaml" => Ok(ModelFit::Vaml),
            "paml" => Ok(ModelFit::Paml),
            _ => Err(Error::invalid("model", name, "must be mle, vaml or paml")),
        }
    }
}

/// The closed loop's settings ([`PamlLinearConfig::default`] is the chapter's).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct PamlLinearConfig {
    /// The real system.
    pub system: RotatingSystem,
    /// Rounds of collect → fit → plan.
    pub iterations: usize,
    /// Real episodes per round (the real gradient's batch).
    pub real_episodes: usize,
    /// Model episodes per PAML loss evaluation (they carry tangents, so they cost `p` times
    /// more than a planning episode).
    pub model_episodes: usize,
    /// Model episodes per planning step.
    pub planning_episodes: usize,
    /// Adam steps on the PAML loss per round.
    pub paml_steps: usize,
    /// Their step size.
    pub paml_lr: f64,
    /// REINFORCE steps in the model per round.
    pub planning_steps: usize,
    /// The policy's Adam step size.
    pub policy_lr: f64,
}

impl Default for PamlLinearConfig {
    fn default() -> Self {
        PamlLinearConfig {
            system: RotatingSystem::new(10).expect("10 is even"),
            iterations: 12,
            real_episodes: 200,
            model_episodes: 50,
            planning_episodes: 200,
            paml_steps: 50,
            paml_lr: 0.01,
            planning_steps: 10,
            policy_lr: 0.05,
        }
    }
}

impl PamlLinearConfig {
    /// Checks every field; the error names the field, the value and what is allowed.
    pub fn validate(&self) -> Result<()> {
        self.system.validate()?;
        check_at_least("iterations", self.iterations, 1)?;
        check_at_least("real_episodes", self.real_episodes, 2)?;
        check_at_least("model_episodes", self.model_episodes, 2)?;
        check_at_least("planning_steps", self.planning_steps, 1)?;
        check_at_least("planning_episodes", self.planning_episodes, 2)?;
        check_positive("paml_lr", self.paml_lr)?;
        check_positive("policy_lr", self.policy_lr)
    }
}

/// One closed-loop run.
#[derive(Debug, Clone, PartialEq)]
pub struct ClosedLoopRun {
    /// The exact true return `J(K)` before round 1 and after every round (`iterations + 1`).
    pub true_returns: Vec<f64>,
    /// The last round's model.
    pub model: RotationModel,
    /// The final gain `K`.
    pub gain: DMatrix<f64>,
    /// The last model's one-step MSE on fresh real episodes of the final policy, all
    /// coordinates.
    pub mse_all: f64,
    /// The same on the relevant pair only.
    pub mse_relevant: f64,
}

/// One round of a [`ClosedLoopRun`] as a metrics row: the round (0 = before any) and the exact
/// true return of the policy after it.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct RoundLog {
    /// The round.
    pub round: usize,
    /// `J(K)` after it.
    pub true_return: f64,
}

impl ClosedLoopRun {
    /// The rounds as metrics rows.
    pub fn rounds(&self) -> Vec<RoundLog> {
        self.true_returns
            .iter()
            .enumerate()
            .map(|(round, &true_return)| RoundLog { round, true_return })
            .collect()
    }
}

// ANCHOR: closed_loop
/// Model-based policy gradient in closed loop, from `K = 0`: every round
///
/// 1. collects `real_episodes` real episodes with the current policy;
/// 2. fits the model: the MLE on every real transition so far; for PAML, then `paml_steps`
///    Adam steps on `‖ĝ_real − ĝ_P̂φ‖²` from the MLE, `ĝ_real` from this round's episodes and
///    the model's episodes from their start states, with noise drawn once for the round;
/// 3. takes `planning_steps` REINFORCE steps (Adam ascent on `K`) on fresh model episodes from
///    the same start states.
///
/// Only step 1 touches the real system; everything is seeded from `seed`.
pub fn closed_loop(config: &PamlLinearConfig, fit: ModelFit, seed: u64) -> Result<ClosedLoopRun> {
    config.validate()?;
    let system = &config.system;
    let class = SharedRotationClass { dim: system.dim() };
    let mut rng = crate::seeded(seed);
    let mut k = DMatrix::zeros(ACT_DIM, RELEVANT);
    let mut k_opt = Adam::new(ACT_DIM * RELEVANT, config.policy_lr, 1e-8)?;
    let mut data = Rollouts::default();
    let mut true_returns = vec![system.true_return(&k)];
    let mut model = None;
    for _ in 0..config.iterations {
        let batch = system.rollouts(&k, config.real_episodes, &mut rng)?;
        data.episodes.extend(batch.episodes.iter().cloned());
        let mut m = match fit {
            ModelFit::Vaml => class.fit_value_aware(&data)?,
            ModelFit::Mle | ModelFit::Paml => class.fit_mle(&data)?,
        };
        if fit == ModelFit::Paml {
            let g_real = reinforce_gradient(&batch, system.policy_std);
            let noise = ModelNoise::draw(
                &batch.starts(),
                config.model_episodes,
                system.horizon,
                &mut rng,
            )?;
            let mut opt = Adam::new(class.n_params(), config.paml_lr, 1e-8)?;
            for _ in 0..config.paml_steps {
                let (_, grad) = paml_loss_grad(system, &m, &k, &g_real, &noise)?;
                opt.step(&mut m.phi, &grad);
            }
        }
        for _ in 0..config.planning_steps {
            let noise = ModelNoise::draw(
                &batch.starts(),
                config.planning_episodes,
                system.horizon,
                &mut rng,
            )?;
            // Adam descends, so hand it −ĝ to climb J.
            let g = -model_gradient(system, &m, &k, &noise)?;
            let mut theta = DVector::from_column_slice(k.as_slice());
            k_opt.step(&mut theta, &g);
            k = DMatrix::from_column_slice(ACT_DIM, RELEVANT, theta.as_slice());
        }
        if k.iter().any(|v| !v.is_finite()) {
            return Err(Error::invalid(
                "K",
                "non-finite",
                "the planner diverged; lower policy_lr",
            ));
        }
        true_returns.push(system.true_return(&k));
        model = Some(m);
    }
    let model = model.expect("at least one iteration");
    let held_out = system.rollouts(&k, config.real_episodes, &mut rng)?;
    Ok(ClosedLoopRun {
        true_returns,
        mse_all: model.one_step_mse(&held_out, false),
        mse_relevant: model.one_step_mse(&held_out, true),
        model,
        gain: k,
    })
}
// ANCHOR_END: closed_loop
