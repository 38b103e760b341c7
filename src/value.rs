//! State-value functions `V_φ(s)`: the learned baseline of chapter 2 and the critic of the
//! chapters after it.

use nalgebra::{DMatrix, DVector};
use rand::Rng;

use crate::error::{Error, Result};
use crate::nn::{Activation, Mlp, Real};
use crate::optim::{Optimizer, OptimizerKind};

/// `V_φ(s)`: a network with one output, and the optimizer that fits it.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ValueFunction {
    /// Observation → value. An empty hidden list gives a linear `V(s) = wᵀ s` without bias.
    pub net: Mlp,
    /// Fits `net` by regression.
    pub optimizer: Optimizer,
}

impl ValueFunction {
    /// A value network with the given hidden widths (tanh, output gain 1), or the linear
    /// `V(s) = wᵀ s` (starting at `w = 0`) when `hidden` is empty.
    pub fn new<R: Rng + ?Sized>(
        obs_dim: usize,
        hidden: &[usize],
        optimizer: OptimizerKind,
        lr: f64,
        rng: &mut R,
    ) -> Result<Self> {
        let net = if hidden.is_empty() {
            Mlp::linear(obs_dim, 1)?
        } else {
            let mut sizes = vec![obs_dim];
            sizes.extend_from_slice(hidden);
            sizes.push(1);
            Mlp::new(&sizes, Activation::Tanh, Activation::Identity, 1.0, rng)?
        };
        let optimizer = Optimizer::new(optimizer, net.n_params(), lr, 1e-8)?;
        Ok(ValueFunction { net, optimizer })
    }

    /// `V(s_i)` for every column of `obs`.
    pub fn predict(&self, obs: &DMatrix<f64>) -> Vec<f64> {
        Self::predict_on(&self.net, obs)
    }

    /// [`ValueFunction::predict`] through `net` in place of the value function's own network
    /// (the same network in another precision, [`Mlp::cast`]), the observations rounded to its
    /// precision and the values read back in `f64`.
    pub fn predict_on<T: Real>(net: &Mlp<T>, obs: &DMatrix<f64>) -> Vec<f64> {
        let x = obs.map(T::cast_from_f64);
        net.forward(&x)
            .row(0)
            .iter()
            .map(|v| v.cast_to_f64())
            .collect()
    }

    // ANCHOR: fit
    /// `iterations` full-batch steps on the regression loss
    /// `L(φ) = (1/2n) Σ_i (V_φ(s_i) − G_i)²`, whose gradient is
    /// `(1/n) Σ_i (V_φ(s_i) − G_i) ∇_φ V_φ(s_i)`. Returns the mean squared error before the first
    /// step.
    pub fn fit(&mut self, obs: &DMatrix<f64>, targets: &[f64], iterations: usize) -> Result<f64> {
        if targets.len() != obs.ncols() {
            return Err(Error::invalid(
                "targets.len()",
                targets.len(),
                format!("must equal the number of observations {}", obs.ncols()),
            ));
        }
        let mut first_mse = f64::NAN;
        let mut phi = self.net.params();
        for k in 0..iterations {
            let cache = self.net.forward_cached(obs);
            let n = targets.len().max(1) as f64;
            let residual =
                DMatrix::from_fn(1, obs.ncols(), |_, j| cache.output[(0, j)] - targets[j]);
            if k == 0 {
                first_mse = residual.norm_squared() / n;
            }
            let residual = residual / n;
            let grad = self.net.param_grad(&cache, &residual);
            self.optimizer.step(&mut phi, &grad);
            self.net.set_params(&phi)?;
        }
        Ok(first_mse)
    }
    // ANCHOR_END: fit

    /// The flat parameters φ.
    pub fn params(&self) -> DVector<f64> {
        self.net.params()
    }
}
