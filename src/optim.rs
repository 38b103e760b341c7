//! First-order optimizers on a flat parameter vector, gradient-norm clipping and the learning-rate
//! schedule.
//!
//! Every optimizer **minimizes**: it moves against the gradient it is given. Policy-gradient
//! methods, which ascend `J`, pass the gradient of the loss `−J`.

use nalgebra::DVector;

use crate::error::{check_in_range, check_positive, Result};
use crate::simd::simd_dispatch;

/// Plain gradient descent: `θ ← θ − α g`.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Sgd {
    /// Step size `α`.
    pub lr: f64,
}

impl Sgd {
    /// Checked constructor (`lr > 0`).
    pub fn new(lr: f64) -> Result<Self> {
        check_positive("lr", lr)?;
        Ok(Sgd { lr })
    }

    /// One step.
    pub fn step(&mut self, params: &mut DVector<f64>, grad: &DVector<f64>) {
        params.axpy(-self.lr, grad, 1.0);
    }
}

/// Adam (Kingma & Ba 2015) with bias correction:
///
/// `m ← β₁m + (1−β₁)g`, `v ← β₂v + (1−β₂)g²`,
/// `θ ← θ − α · m̂ / (√v̂ + ε)` with `m̂ = m/(1−β₁ᵗ)`, `v̂ = v/(1−β₂ᵗ)`.
///
/// `ε` matters in RL: PyTorch's default is 1e-8, CleanRL's PPO uses 1e-5.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Adam {
    /// Step size `α` (may be changed between steps by a schedule).
    pub lr: f64,
    /// First-moment decay `β₁`.
    pub beta1: f64,
    /// Second-moment decay `β₂`.
    pub beta2: f64,
    /// Denominator guard `ε`.
    pub eps: f64,
    m: DVector<f64>,
    v: DVector<f64>,
    t: u64,
}

impl Adam {
    /// Adam for `n` parameters with `β = (0.9, 0.999)`.
    pub fn new(n: usize, lr: f64, eps: f64) -> Result<Self> {
        check_positive("lr", lr)?;
        check_positive("adam_eps", eps)?;
        Ok(Adam {
            lr,
            beta1: 0.9,
            beta2: 0.999,
            eps,
            m: DVector::zeros(n),
            v: DVector::zeros(n),
            t: 0,
        })
    }

    /// The number of parameters its moments are for (`None` if the first and second moments
    /// disagree, as in an edited checkpoint).
    pub fn n_params(&self) -> Option<usize> {
        (self.m.len() == self.v.len()).then_some(self.m.len())
    }

    /// Overrides `β₁, β₂` (each in [0, 1)).
    pub fn with_betas(mut self, beta1: f64, beta2: f64) -> Result<Self> {
        check_in_range("beta1", beta1, 0.0, 1.0 - f64::EPSILON)?;
        check_in_range("beta2", beta2, 0.0, 1.0 - f64::EPSILON)?;
        self.beta1 = beta1;
        self.beta2 = beta2;
        Ok(self)
    }

    /// Steps taken so far.
    pub fn steps(&self) -> u64 {
        self.t
    }

    /// One step, arranged as PyTorch's `Adam` computes it:
    /// `θ ← θ − (α / (1−β₁ᵗ)) · m / (√v / √(1−β₂ᵗ) + ε)` — the same update as above, in an order
    /// whose loop over the parameters has no branches, so it vectorizes.
    pub fn step(&mut self, params: &mut DVector<f64>, grad: &DVector<f64>) {
        let half = params.len() / 2;
        self.step_split(params.as_mut_slice(), grad.as_slice(), half, |_| (), |_| ());
    }

    /// [`Adam::step`] on `params[..split]` and `params[split..]`, each followed by `after_first`
    /// or `after_second` on its updated part — on two threads from [`PARALLEL_PARAMS`]
    /// parameters on, one after the other below. Each parameter's update reads only its own
    /// entries, so any split gives bitwise the same parameters as one loop; split where the
    /// parameters' owners meet (PPO's actor and critic), each part's owner takes its new values
    /// on the thread that computed them.
    ///
    /// # Panics
    ///
    /// If `split > params.len()` or `grad` and `params` differ in length.
    pub fn step_split<A, B, RA, RB>(
        &mut self,
        params: &mut [f64],
        grad: &[f64],
        split: usize,
        after_first: A,
        after_second: B,
    ) -> (RA, RB)
    where
        A: FnOnce(&[f64]) -> RA + Send,
        B: FnOnce(&[f64]) -> RB + Send,
        RA: Send,
        RB: Send,
    {
        assert_eq!(
            params.len(),
            grad.len(),
            "Adam: parameter and gradient lengths"
        );
        self.t += 1;
        let bc1 = 1.0 - self.beta1.powi(self.t as i32);
        let bc2_sqrt = (1.0 - self.beta2.powi(self.t as i32)).sqrt();
        let step_size = self.lr / bc1;
        let c = AdamCoefficients {
            b1: self.beta1,
            b2: self.beta2,
            eps: self.eps,
            step_size,
            bc2_sqrt,
        };
        let parallel = params.len() >= PARALLEL_PARAMS && rayon::current_num_threads() >= 2;
        let (p0, p1) = params.split_at_mut(split);
        let (g0, g1) = grad.split_at(split);
        let (m0, m1) = self.m.as_mut_slice().split_at_mut(split);
        let (v0, v1) = self.v.as_mut_slice().split_at_mut(split);
        let first = || {
            adam_update(p0, g0, m0, v0, c);
            after_first(p0)
        };
        let second = || {
            adam_update(p1, g1, m1, v1, c);
            after_second(p1)
        };
        if parallel {
            rayon::join(first, second)
        } else {
            (first(), second())
        }
    }
}

/// What one Adam step multiplies each parameter's moments and update by.
#[derive(Clone, Copy)]
struct AdamCoefficients {
    b1: f64,
    b2: f64,
    eps: f64,
    step_size: f64,
    bc2_sqrt: f64,
}

simd_dispatch! {
    /// Adam's update of each parameter from its gradient entry and moments, in the widest
    /// vectors the CPU has (two square roots and divisions per four parameters with AVX2, per
    /// two with the baseline's SSE2).
    fn adam_update(
        p: &mut [f64],
        g: &[f64],
        m: &mut [f64],
        v: &mut [f64],
        c: AdamCoefficients,
    ) = for (((p, g), m), v) in p.iter_mut().zip(g).zip(m.iter_mut()).zip(v.iter_mut()) {
        *m = c.b1 * *m + (1.0 - c.b1) * g;
        *v = c.b2 * *v + (1.0 - c.b2) * g * g;
        *p -= c.step_size * *m / (v.sqrt() / c.bc2_sqrt + c.eps);
    };
}

/// The parameter count from which [`Adam::step`] updates its two halves on two threads (PPO's
/// actor and critic together have about 9000; the book's small policies stay on one).
pub const PARALLEL_PARAMS: usize = 4096;

/// Rescales `grad` in place so that `‖grad‖₂ ≤ max_norm`; returns the norm before clipping.
pub fn clip_grad_norm(grad: &mut DVector<f64>, max_norm: f64) -> f64 {
    let norm = grad.norm();
    if norm > max_norm {
        *grad *= max_norm / (norm + 1e-6);
    }
    norm
}

/// Linear annealing to zero over `total` iterations, as CleanRL anneals PPO's learning rate:
/// `α_k = α₀ · (1 − k/total)` for iteration `k = 0, 1, …, total−1`.
pub fn linear_anneal(lr0: f64, iteration: usize, total: usize) -> f64 {
    if total == 0 {
        return lr0;
    }
    lr0 * (1.0 - iteration.min(total) as f64 / total as f64)
}

/// Which first-order method an algorithm uses, by name in a configuration.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
#[cfg_attr(feature = "cli", derive(clap::ValueEnum))]
pub enum OptimizerKind {
    /// [`Sgd`].
    #[cfg_attr(
        feature = "cli",
        value(help = "stochastic gradient descent, θ ← θ − α g")
    )]
    Sgd,
    /// [`Adam`].
    #[cfg_attr(
        feature = "cli",
        value(help = "Adam: steps scaled by running moments of g")
    )]
    Adam,
}

impl std::fmt::Display for OptimizerKind {
    /// `sgd` or `adam`.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            OptimizerKind::Sgd => "sgd",
            OptimizerKind::Adam => "adam",
        })
    }
}

impl std::str::FromStr for OptimizerKind {
    type Err = crate::error::Error;

    /// Parses `sgd` or `adam`.
    fn from_str(name: &str) -> Result<Self> {
        match name {
            "sgd" => Ok(OptimizerKind::Sgd),
            "adam" => Ok(OptimizerKind::Adam),
            other => Err(crate::error::Error::invalid(
                "optimizer",
                other,
                "must be one of sgd, adam",
            )),
        }
    }
}

/// An optimizer chosen at run time; [`Optimizer::step`] dispatches to it.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub enum Optimizer {
    /// Plain gradient descent.
    Sgd(Sgd),
    /// Adam.
    Adam(Adam),
}

impl Optimizer {
    /// A fresh optimizer of `kind` for `n` parameters (`eps` is Adam's ε).
    pub fn new(kind: OptimizerKind, n: usize, lr: f64, eps: f64) -> Result<Self> {
        Ok(match kind {
            OptimizerKind::Sgd => Optimizer::Sgd(Sgd::new(lr)?),
            OptimizerKind::Adam => Optimizer::Adam(Adam::new(n, lr, eps)?),
        })
    }

    /// One descent step on `params` along `−grad`.
    pub fn step(&mut self, params: &mut DVector<f64>, grad: &DVector<f64>) {
        match self {
            Optimizer::Sgd(o) => o.step(params, grad),
            Optimizer::Adam(o) => o.step(params, grad),
        }
    }
}
