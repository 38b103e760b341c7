//! The distribution a policy outputs for one observation: a [`Categorical`] over discrete actions
//! or a [`DiagGaussian`] over continuous ones, behind one type that takes and gives
//! [`Action`]s.

use rand::Rng;

use crate::dist::{Categorical, DiagGaussian};
use crate::env::Action;

/// The distribution a policy outputs for one observation.
#[derive(Debug, Clone, PartialEq)]
pub enum ActionDist {
    /// Over discrete actions.
    Categorical(Categorical),
    /// Over continuous actions.
    Gaussian(DiagGaussian),
}

impl ActionDist {
    /// Draws an action.
    pub fn sample<R: Rng + ?Sized>(&self, rng: &mut R) -> Action {
        match self {
            ActionDist::Categorical(c) => Action::Discrete(c.sample(rng)),
            ActionDist::Gaussian(g) => Action::Continuous(g.sample(rng)),
        }
    }

    /// The most likely action: the arg-max category, or the Gaussian's mean.
    pub fn mode(&self) -> Action {
        match self {
            ActionDist::Categorical(c) => {
                let best = c
                    .probs
                    .iter()
                    .enumerate()
                    .fold(
                        (0, f64::NEG_INFINITY),
                        |b, (i, &p)| if p > b.1 { (i, p) } else { b },
                    );
                Action::Discrete(best.0)
            }
            ActionDist::Gaussian(g) => Action::Continuous(g.mean.clone()),
        }
    }

    /// The category probabilities of a categorical distribution (`None` for a Gaussian).
    pub fn probs(&self) -> Option<&[f64]> {
        match self {
            ActionDist::Categorical(c) => Some(&c.probs),
            ActionDist::Gaussian(_) => None,
        }
    }

    /// `log π(a|s)`. The action must be of the distribution's kind.
    pub fn log_prob(&self, a: &Action) -> f64 {
        match (self, a) {
            (ActionDist::Categorical(c), Action::Discrete(i)) => c.log_prob(*i),
            (ActionDist::Gaussian(g), Action::Continuous(v)) => g.log_prob(v),
            _ => f64::NAN,
        }
    }

    /// Entropy `H(π(·|s))`.
    pub fn entropy(&self) -> f64 {
        match self {
            ActionDist::Categorical(c) => c.entropy(),
            ActionDist::Gaussian(g) => g.entropy(),
        }
    }

    /// The score ([`ActionDist::grad_log_prob`]) written into `g`, one entry per distribution
    /// parameter (NaN for an action of the other kind).
    pub fn grad_log_prob_into(&self, a: &Action, g: &mut [f64]) {
        match (self, a) {
            (ActionDist::Categorical(c), Action::Discrete(i)) => c.grad_log_prob_into(*i, g),
            (ActionDist::Gaussian(d), Action::Continuous(v)) => d.grad_log_prob_into(v, g),
            _ => g.fill(f64::NAN),
        }
    }

    /// `∇_φ H` ([`ActionDist::grad_entropy`]) written into `g`.
    pub fn grad_entropy_into(&self, g: &mut [f64]) {
        match self {
            ActionDist::Categorical(c) => c.grad_entropy_into(g),
            ActionDist::Gaussian(d) => d.grad_entropy_into(g),
        }
    }

    /// Score `∇_φ log π(a|s)` with respect to the distribution parameters φ (logits, or
    /// `[μ, log σ]`).
    pub fn grad_log_prob(&self, a: &Action) -> Vec<f64> {
        match (self, a) {
            (ActionDist::Categorical(c), Action::Discrete(i)) => c.grad_log_prob(*i),
            (ActionDist::Gaussian(g), Action::Continuous(v)) => g.grad_log_prob(v),
            (ActionDist::Categorical(c), _) => vec![f64::NAN; c.n()],
            (ActionDist::Gaussian(g), _) => vec![f64::NAN; 2 * g.dim()],
        }
    }

    /// `KL(self‖other)` between two distributions of the same kind (NaN otherwise).
    pub fn kl(&self, other: &ActionDist) -> f64 {
        match (self, other) {
            (ActionDist::Categorical(p), ActionDist::Categorical(q)) => p.kl(q),
            (ActionDist::Gaussian(p), ActionDist::Gaussian(q)) => p.kl(q),
            _ => f64::NAN,
        }
    }

    /// `∇_φ KL(self‖other)` with respect to **other's** parameters φ.
    pub fn grad_kl_wrt_other(&self, other: &ActionDist) -> Vec<f64> {
        match (self, other) {
            (ActionDist::Categorical(p), ActionDist::Categorical(q)) => p.grad_kl_wrt_other(q),
            (ActionDist::Gaussian(p), ActionDist::Gaussian(q)) => p.grad_kl_wrt_other(q),
            (_, ActionDist::Categorical(q)) => vec![f64::NAN; q.n()],
            (_, ActionDist::Gaussian(q)) => vec![f64::NAN; 2 * q.dim()],
        }
    }

    /// `M(φ) v`: the Fisher matrix of the distribution parameters times a vector (logits:
    /// `diag(p) − ppᵀ`; Gaussian `[μ, log σ]`: `diag(1/σ², 2)`).
    pub fn fisher_vector(&self, v: &[f64]) -> Vec<f64> {
        match self {
            ActionDist::Categorical(c) => c.fisher_vector(v),
            ActionDist::Gaussian(g) => g
                .fisher_diagonal()
                .iter()
                .zip(v)
                .map(|(m, x)| m * x)
                .collect(),
        }
    }

    /// `∇_φ H`.
    pub fn grad_entropy(&self) -> Vec<f64> {
        match self {
            ActionDist::Categorical(c) => c.grad_entropy(),
            ActionDist::Gaussian(g) => g.grad_entropy(),
        }
    }
}
