//! The MLP model class: a network on standardised inputs fitted by Adam to the squared error of
//! standardised targets (the Gaussian MLE with a fixed per-output variance).

use nalgebra::{DMatrix, DVector};
use rand::{RngExt, SeedableRng};

use super::data::Transitions;
use crate::error::{check_at_least, check_positive, Error, Result};
use crate::nn::{Activation, Mlp};
use crate::optim::Adam;
use crate::Rng;

/// How [`MlpModel`] is trained.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct MlpModelConfig {
    /// Hidden-layer widths (tanh).
    pub hidden: Vec<usize>,
    /// Adam's step size.
    pub learning_rate: f64,
    /// Minibatch size.
    pub batch_size: usize,
    /// Gradient steps per call of [`MlpModel::fit`] (the network is warm-started between calls,
    /// as Dyna refits it after every batch of real data).
    pub steps_per_fit: usize,
}

impl Default for MlpModelConfig {
    fn default() -> Self {
        MlpModelConfig {
            hidden: vec![64, 64],
            learning_rate: 1e-3,
            batch_size: 128,
            steps_per_fit: 300,
        }
    }
}

impl MlpModelConfig {
    /// Checks every field.
    pub fn validate(&self) -> Result<()> {
        check_positive("model learning_rate", self.learning_rate)?;
        check_at_least("model batch_size", self.batch_size, 1)?;
        check_at_least("model steps_per_fit", self.steps_per_fit, 1)?;
        if let Some(i) = self.hidden.iter().position(|&h| h == 0) {
            return Err(Error::invalid(
                format!("model hidden[{i}]"),
                0,
                "must be at least 1",
            ));
        }
        Ok(())
    }
}

// ANCHOR: mlp_model
/// `ŷ = μ_y + σ_y ⊙ f_θ((x − μ_x) / σ_x)`: an MLP on standardised inputs predicting standardised
/// targets `y = [s' − s, r]`.
///
/// [`MlpModel::fit`] takes Adam steps on minibatches `B` of
/// `L(θ) = (1/2|B|) Σ_{i∈B} Σ_j ((y_ij − μ_j)/σ_j − f_θ(x̄_i)_j)²`, the negative log-likelihood of
/// `y ~ N(ŷ, diag σ²)` up to constants. The scalings are recomputed from all the data at every
/// fit, so they follow the state distribution as the policy improves.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct MlpModel {
    /// The network on standardised inputs and targets.
    pub net: Mlp,
    /// Its optimizer (kept across fits: the network is warm-started).
    pub optimizer: Adam,
    /// Training settings.
    pub config: MlpModelConfig,
    x_mean: DVector<f64>,
    x_std: DVector<f64>,
    y_mean: DVector<f64>,
    y_std: DVector<f64>,
    rng: Rng,
}

impl MlpModel {
    /// An untrained model for `obs_dim`-dimensional observations and `act_dim`-dimensional
    /// actions, initialised and minibatched from `seed`.
    pub fn new(obs_dim: usize, act_dim: usize, config: &MlpModelConfig, seed: u64) -> Result<Self> {
        config.validate()?;
        let mut rng = Rng::seed_from_u64(seed);
        let (n_in, n_out) = (obs_dim + act_dim, obs_dim + 1);
        let mut sizes = vec![n_in];
        sizes.extend_from_slice(&config.hidden);
        sizes.push(n_out);
        let net = Mlp::new(
            &sizes,
            Activation::Tanh,
            Activation::Identity,
            1.0,
            &mut rng,
        )?;
        let optimizer = Adam::new(net.n_params(), config.learning_rate, 1e-8)?;
        Ok(MlpModel {
            net,
            optimizer,
            config: config.clone(),
            x_mean: DVector::zeros(n_in),
            x_std: DVector::from_element(n_in, 1.0),
            y_mean: DVector::zeros(n_out),
            y_std: DVector::from_element(n_out, 1.0),
            rng,
        })
    }

    // ANCHOR_END: mlp_model
    // ANCHOR: mlp_model_fit
    /// `config.steps_per_fit` Adam steps on minibatches of `data`; returns the mean over those
    /// steps of the minibatch loss `(1/|B|) Σ_i Σ_j (standardised residual)²`.
    pub fn fit(&mut self, data: &Transitions) -> Result<f64> {
        check_at_least("transitions", data.len(), 2)?;
        let x = data.inputs();
        let y = data.targets();
        let stats = |m: &DMatrix<f64>| {
            let mean = m.column_mean();
            let std = DVector::from_fn(m.nrows(), |k, _| {
                let v =
                    m.row(k).iter().map(|v| (v - mean[k]).powi(2)).sum::<f64>() / m.ncols() as f64;
                // A constant input or output (e.g. an unused action) must not divide by zero.
                v.sqrt().max(1e-6)
            });
            (mean, std)
        };
        (self.x_mean, self.x_std) = stats(&x);
        (self.y_mean, self.y_std) = stats(&y);
        let xs = self.standardise_inputs(&x);
        let ys = DMatrix::from_fn(y.nrows(), y.ncols(), |k, i| {
            (y[(k, i)] - self.y_mean[k]) / self.y_std[k]
        });
        let n = data.len();
        let b = self.config.batch_size.min(n);
        let mut theta = self.net.params();
        let mut total = 0.0;
        for _ in 0..self.config.steps_per_fit {
            let idx: Vec<usize> = (0..b).map(|_| self.rng.random_range(0..n)).collect();
            let xb = DMatrix::from_fn(xs.nrows(), b, |k, j| xs[(k, idx[j])]);
            let cache = self.net.forward_cached(&xb);
            let residual =
                DMatrix::from_fn(ys.nrows(), b, |k, j| cache.output[(k, j)] - ys[(k, idx[j])]);
            total += residual.norm_squared() / b as f64;
            let grad = self.net.param_grad(&cache, &(residual / b as f64));
            self.optimizer.step(&mut theta, &grad);
            self.net.set_params(&theta)?;
        }
        if theta.iter().any(|p| !p.is_finite()) {
            return Err(Error::NonFinite {
                quantity: "model parameter".to_string(),
                iteration: self.optimizer.steps() as usize,
            });
        }
        Ok(total / self.config.steps_per_fit as f64)
    }

    // ANCHOR_END: mlp_model_fit
    // ANCHOR: mlp_model_predict
    fn standardise_inputs(&self, x: &DMatrix<f64>) -> DMatrix<f64> {
        DMatrix::from_fn(x.nrows(), x.ncols(), |k, i| {
            (x[(k, i)] - self.x_mean[k]) / self.x_std[k]
        })
    }

    /// `ŷ = μ_y + σ_y ⊙ f_θ((x − μ_x)/σ_x)` for one `x = [s, a]`.
    pub fn predict(&self, obs: &[f64], action: &[f64]) -> DVector<f64> {
        let x: Vec<f64> = obs
            .iter()
            .chain(action)
            .enumerate()
            .map(|(k, v)| (v - self.x_mean[k]) / self.x_std[k])
            .collect();
        let f = self.net.forward_one(&x);
        DVector::from_fn(f.len(), |k, _| self.y_mean[k] + self.y_std[k] * f[k])
    }
}
// ANCHOR_END: mlp_model_predict
