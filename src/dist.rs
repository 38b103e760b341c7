//! Action distributions: what a policy network's output parameterizes.
//!
//! Each distribution offers what the lecture's estimators need — `sample`, `log_prob`,
//! `entropy`, `kl` — and the derivatives with respect to its own parameters, which the policy
//! chains through the network by a vector-Jacobian product:
//!
//! - the score `∇_φ log p_φ(a)` (REINFORCE, PPO),
//! - the KL gradient `∇ KL(p‖q)` with respect to either argument (TRPO's constraint),
//! - the Fisher matrix `M(φ) = E[∇_φ log p ∇_φ log pᵀ]` of the distribution parameters (the
//!   middle factor of the Gauss-Newton form `F = Jᵀ M J`).

use nalgebra::{DMatrix, DVector};
use rand::{Rng, RngExt};
use rand_distr::{Distribution, StandardNormal};

/// `log √(2π)`.
const LOG_SQRT_2PI: f64 = 0.918_938_533_204_672_8;

/// A categorical distribution over `0..n`, parameterized by logits `z`:
/// `p_i = exp(z_i) / Σ_j exp(z_j)`.
#[derive(Debug, Clone, PartialEq)]
pub struct Categorical {
    /// Log-probabilities `log p_i = z_i − logsumexp(z)`.
    pub log_probs: Vec<f64>,
    /// Probabilities `p_i`.
    pub probs: Vec<f64>,
}

impl Categorical {
    /// From logits, with the log-sum-exp computed stably.
    pub fn from_logits(logits: &[f64]) -> Self {
        let mut c = Categorical {
            log_probs: Vec::with_capacity(logits.len()),
            probs: Vec::with_capacity(logits.len()),
        };
        c.set_logits(logits);
        c
    }

    /// Becomes the distribution of `logits` ([`Categorical::from_logits`]), reusing its storage.
    pub fn set_logits(&mut self, logits: &[f64]) {
        let max = logits.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
        let lse = max + logits.iter().map(|z| (z - max).exp()).sum::<f64>().ln();
        self.log_probs.clear();
        self.log_probs.extend(logits.iter().map(|z| z - lse));
        self.probs.clear();
        self.probs.extend(self.log_probs.iter().map(|l| l.exp()));
    }

    /// Number of categories.
    pub fn n(&self) -> usize {
        self.probs.len()
    }

    /// Draws an index by inverse CDF from one uniform number.
    pub fn sample<R: Rng + ?Sized>(&self, rng: &mut R) -> usize {
        let u: f64 = rng.random();
        let mut acc = 0.0;
        for (i, p) in self.probs.iter().enumerate() {
            acc += p;
            if u < acc {
                return i;
            }
        }
        self.n() - 1
    }

    /// `log p_a`.
    pub fn log_prob(&self, a: usize) -> f64 {
        self.log_probs[a]
    }

    /// `H = −Σ p_i log p_i`.
    pub fn entropy(&self) -> f64 {
        -self
            .probs
            .iter()
            .zip(&self.log_probs)
            .map(|(p, l)| if *p > 0.0 { p * l } else { 0.0 })
            .sum::<f64>()
    }

    /// `KL(self‖q) = Σ p_i (log p_i − log q_i)`.
    pub fn kl(&self, q: &Categorical) -> f64 {
        self.probs
            .iter()
            .zip(self.log_probs.iter().zip(&q.log_probs))
            .map(|(p, (lp, lq))| if *p > 0.0 { p * (lp - lq) } else { 0.0 })
            .sum()
    }

    // ANCHOR: softmax_score
    /// Score with respect to the logits, `∂ log p_a / ∂z = e_a − p`, written into `g` (one entry
    /// per category).
    pub fn grad_log_prob_into(&self, a: usize, g: &mut [f64]) {
        for (g, p) in g.iter_mut().zip(&self.probs) {
            *g = -p;
        }
        g[a] += 1.0;
    }
    // ANCHOR_END: softmax_score

    /// The score `e_a − p` as a new vector ([`Categorical::grad_log_prob_into`]).
    pub fn grad_log_prob(&self, a: usize) -> Vec<f64> {
        let mut g = vec![0.0; self.n()];
        self.grad_log_prob_into(a, &mut g);
        g
    }

    /// `∂H/∂z_i = −p_i (log p_i + H)`, written into `g`.
    pub fn grad_entropy_into(&self, g: &mut [f64]) {
        let h = self.entropy();
        for (g, (p, l)) in g.iter_mut().zip(self.probs.iter().zip(&self.log_probs)) {
            *g = -p * (l + h);
        }
    }

    /// `∂H/∂z` as a new vector ([`Categorical::grad_entropy_into`]).
    pub fn grad_entropy(&self) -> Vec<f64> {
        let mut g = vec![0.0; self.n()];
        self.grad_entropy_into(&mut g);
        g
    }

    /// Gradient of `KL(self‖q)` with respect to **self's** logits:
    /// `∂/∂z^p_i = p_i (log p_i − log q_i − KL)`.
    pub fn grad_kl_wrt_self(&self, q: &Categorical) -> Vec<f64> {
        let kl = self.kl(q);
        self.probs
            .iter()
            .zip(self.log_probs.iter().zip(&q.log_probs))
            .map(|(p, (lp, lq))| p * (lp - lq - kl))
            .collect()
    }

    /// Gradient of `KL(self‖q)` with respect to **q's** logits: `∂/∂z^q = q − p`.
    pub fn grad_kl_wrt_other(&self, q: &Categorical) -> Vec<f64> {
        q.probs
            .iter()
            .zip(&self.probs)
            .map(|(q, p)| q - p)
            .collect()
    }

    /// Fisher matrix of the logits: `M = diag(p) − p pᵀ` (also the Hessian of `KL(p_old‖p)` at
    /// `p = p_old`).
    pub fn fisher(&self) -> DMatrix<f64> {
        let p = DVector::from_column_slice(&self.probs);
        DMatrix::from_diagonal(&p) - &p * p.transpose()
    }

    /// `M v` without forming `M`: `p ⊙ v − p (pᵀ v)`.
    pub fn fisher_vector(&self, v: &[f64]) -> Vec<f64> {
        let pv: f64 = self.probs.iter().zip(v).map(|(p, v)| p * v).sum();
        self.probs
            .iter()
            .zip(v)
            .map(|(p, v)| p * (v - pv))
            .collect()
    }
}

/// A diagonal Gaussian `N(μ, diag(σ²))` parameterized by the mean `μ` and `log σ`.
///
/// Parameters are ordered `[μ_1..μ_k, log σ_1..log σ_k]` wherever a gradient is returned.
#[derive(Debug, Clone, PartialEq)]
pub struct DiagGaussian {
    /// Mean `μ`.
    pub mean: Vec<f64>,
    /// `log σ` per dimension.
    pub log_std: Vec<f64>,
}

impl DiagGaussian {
    /// From a mean and per-dimension `log σ` (equal lengths).
    pub fn new(mean: &[f64], log_std: &[f64]) -> Self {
        debug_assert_eq!(mean.len(), log_std.len());
        DiagGaussian {
            mean: mean.to_vec(),
            log_std: log_std.to_vec(),
        }
    }

    /// Becomes `N(mean, diag(exp(log_std))²)`, reusing its storage.
    pub fn set(&mut self, mean: &[f64], log_std: &[f64]) {
        debug_assert_eq!(mean.len(), log_std.len());
        self.mean.clear();
        self.mean.extend_from_slice(mean);
        self.log_std.clear();
        self.log_std.extend_from_slice(log_std);
    }

    /// Dimension `k`.
    pub fn dim(&self) -> usize {
        self.mean.len()
    }

    /// `a = μ + σ ⊙ ε`, `ε ~ N(0, I)`.
    pub fn sample<R: Rng + ?Sized>(&self, rng: &mut R) -> Vec<f64> {
        self.mean
            .iter()
            .zip(&self.log_std)
            .map(|(m, ls)| {
                let e: f64 = StandardNormal.sample(rng);
                m + ls.exp() * e
            })
            .collect()
    }

    /// `log p(a) = Σ_i −(a_i − μ_i)² / (2σ_i²) − log σ_i − log √(2π)`.
    pub fn log_prob(&self, a: &[f64]) -> f64 {
        self.mean
            .iter()
            .zip(&self.log_std)
            .zip(a)
            .map(|((m, ls), a)| {
                let z = (a - m) / ls.exp();
                -0.5 * z * z - ls - LOG_SQRT_2PI
            })
            .sum()
    }

    /// `H = Σ_i (log σ_i + ½ log(2πe))`.
    pub fn entropy(&self) -> f64 {
        self.log_std.iter().map(|ls| ls + 0.5 + LOG_SQRT_2PI).sum()
    }

    /// `KL(self‖q) = Σ_i log(σ_q/σ_p) + (σ_p² + (μ_p − μ_q)²) / (2σ_q²) − ½`.
    pub fn kl(&self, q: &DiagGaussian) -> f64 {
        (0..self.dim())
            .map(|i| {
                let (mp, lp) = (self.mean[i], self.log_std[i]);
                let (mq, lq) = (q.mean[i], q.log_std[i]);
                let vq = (2.0 * lq).exp();
                lq - lp + ((2.0 * lp).exp() + (mp - mq).powi(2)) / (2.0 * vq) - 0.5
            })
            .sum()
    }

    // ANCHOR: gaussian_score
    /// Score `[∂/∂μ, ∂/∂log σ] log p(a) = [(a − μ)/σ², (a − μ)²/σ² − 1]`, written into `g`
    /// (`2k` entries).
    pub fn grad_log_prob_into(&self, a: &[f64], g: &mut [f64]) {
        let k = self.dim();
        for i in 0..k {
            let var = (2.0 * self.log_std[i]).exp();
            let d = a[i] - self.mean[i];
            g[i] = d / var;
            g[k + i] = d * d / var - 1.0;
        }
    }
    // ANCHOR_END: gaussian_score

    /// The score as a new vector ([`DiagGaussian::grad_log_prob_into`]).
    pub fn grad_log_prob(&self, a: &[f64]) -> Vec<f64> {
        let mut g = vec![0.0; 2 * self.dim()];
        self.grad_log_prob_into(a, &mut g);
        g
    }

    /// `∂H/∂μ = 0`, `∂H/∂log σ = 1`, written into `g`.
    pub fn grad_entropy_into(&self, g: &mut [f64]) {
        let k = self.dim();
        g[..k].iter_mut().for_each(|x| *x = 0.0);
        g[k..2 * k].iter_mut().for_each(|x| *x = 1.0);
    }

    /// `∂H/∂[μ, log σ]` as a new vector ([`DiagGaussian::grad_entropy_into`]).
    pub fn grad_entropy(&self) -> Vec<f64> {
        let mut g = vec![0.0; 2 * self.dim()];
        self.grad_entropy_into(&mut g);
        g
    }

    /// Gradient of `KL(self‖q)` with respect to **self's** `[μ_p, log σ_p]`:
    /// `[(μ_p − μ_q)/σ_q², σ_p²/σ_q² − 1]`.
    pub fn grad_kl_wrt_self(&self, q: &DiagGaussian) -> Vec<f64> {
        let k = self.dim();
        let mut g = vec![0.0; 2 * k];
        for i in 0..k {
            let vq = (2.0 * q.log_std[i]).exp();
            g[i] = (self.mean[i] - q.mean[i]) / vq;
            g[k + i] = (2.0 * self.log_std[i]).exp() / vq - 1.0;
        }
        g
    }

    /// Gradient of `KL(self‖q)` with respect to **q's** `[μ_q, log σ_q]`:
    /// `[(μ_q − μ_p)/σ_q², 1 − (σ_p² + (μ_p − μ_q)²)/σ_q²]`.
    pub fn grad_kl_wrt_other(&self, q: &DiagGaussian) -> Vec<f64> {
        let k = self.dim();
        let mut g = vec![0.0; 2 * k];
        for i in 0..k {
            let vq = (2.0 * q.log_std[i]).exp();
            let d = self.mean[i] - q.mean[i];
            g[i] = -d / vq;
            g[k + i] = 1.0 - ((2.0 * self.log_std[i]).exp() + d * d) / vq;
        }
        g
    }

    /// Fisher matrix of `[μ, log σ]`: `diag(1/σ², 2)`.
    pub fn fisher(&self) -> DMatrix<f64> {
        DMatrix::from_diagonal(&DVector::from_vec(self.fisher_diagonal()))
    }

    /// Diagonal of [`DiagGaussian::fisher`].
    pub fn fisher_diagonal(&self) -> Vec<f64> {
        let mut d: Vec<f64> = self.log_std.iter().map(|ls| (-2.0 * ls).exp()).collect();
        d.extend(std::iter::repeat_n(2.0, self.dim()));
        d
    }
}
