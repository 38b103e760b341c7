//! The model classes fitted to [`Transitions`] — linear least squares here, the MLP in
//! [`super::mlp`] — the one type that holds either, and the open-loop k-step error that measures
//! how a model's predictions drift when it is iterated.

use nalgebra::{DMatrix, DVector};

use super::data::Transitions;
use super::mlp::{MlpModel, MlpModelConfig};
use crate::error::{check_at_least, Error, Result};

// ANCHOR: linear_model
/// `ŷ = W [s, a, 1]`: the least-squares (Gaussian maximum-likelihood) linear model of
/// `y = [s' − s, r]`.
///
/// `W = argmin Σ_i ‖y_i − W φ_i‖²` with `φ_i = [s_i, a_i, 1]`, solved by the SVD of the design
/// matrix `Φ` (rows `φ_iᵀ`), `Wᵀ = Φ⁺ Y`, which is exact up to rounding when the data come from
/// a linear system and stays defined when `Φ` is rank-deficient.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct LinearModel {
    /// `(d + 1) × (d + m + 1)`: rows are `Δs` components then `r`; columns `s`, `a`, 1.
    pub w: DMatrix<f64>,
}

impl LinearModel {
    /// Fits `W` to `data` by least squares; returns the training mean squared error per sample
    /// (summed over the outputs).
    pub fn fit(data: &Transitions) -> Result<(LinearModel, f64)> {
        check_at_least("transitions", data.len(), 1)?;
        let x = data.inputs();
        let y = data.targets();
        let n = data.len();
        let phi = DMatrix::from_fn(n, x.nrows() + 1, |i, k| {
            if k < x.nrows() {
                x[(k, i)]
            } else {
                1.0
            }
        });
        let wt = phi
            .clone()
            .svd(true, true)
            .solve(&y.transpose(), 1e-12)
            .map_err(|e| Error::invalid("least squares", e, "needs a solvable design matrix"))?;
        let residual = &phi * &wt - y.transpose();
        let mse = residual.norm_squared() / n as f64;
        Ok((LinearModel { w: wt.transpose() }, mse))
    }

    /// `ŷ = W [s, a, 1]`.
    pub fn predict(&self, obs: &[f64], action: &[f64]) -> DVector<f64> {
        let phi = DVector::from_iterator(
            self.w.ncols(),
            obs.iter()
                .chain(action)
                .copied()
                .chain(std::iter::once(1.0)),
        );
        &self.w * phi
    }
}
// ANCHOR_END: linear_model

/// Which model class Dyna learns.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ModelClass {
    /// [`LinearModel`] on `[s, a, 1]`.
    Linear,
    /// [`MlpModel`].
    Mlp,
}

impl ModelClass {
    /// `linear` or `mlp`.
    pub fn name(self) -> &'static str {
        match self {
            ModelClass::Linear => "linear",
            ModelClass::Mlp => "mlp",
        }
    }
}

/// A fitted model of either class.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LearnedModel {
    /// Linear least squares.
    Linear(LinearModel),
    /// An MLP trained by MSE (boxed: it is much larger than the linear model).
    Mlp(Box<MlpModel>),
}

impl LearnedModel {
    /// `(ŝ', r̂)` for one observation and (clipped) action.
    pub fn predict(&self, obs: &[f64], action: &[f64]) -> (Vec<f64>, f64) {
        let y = match self {
            LearnedModel::Linear(m) => m.predict(obs, action),
            LearnedModel::Mlp(m) => m.predict(obs, action),
        };
        let d = obs.len();
        let next = obs.iter().zip(y.iter()).map(|(s, dy)| s + dy).collect();
        (next, y[d])
    }

    /// Mean over `data` of `‖ŝ' − s'‖²` (next-observation error) and of `(r̂ − r)²`.
    pub fn one_step_mse(&self, data: &Transitions) -> (f64, f64) {
        let (mut obs_err, mut rew_err) = (0.0, 0.0);
        for i in 0..data.len() {
            let (next, r) = self.predict(&data.obs[i], &data.actions[i]);
            obs_err += next
                .iter()
                .zip(&data.next_obs[i])
                .map(|(p, t)| (p - t).powi(2))
                .sum::<f64>();
            rew_err += (r - data.rewards[i]).powi(2);
        }
        let n = data.len().max(1) as f64;
        (obs_err / n, rew_err / n)
    }
}

/// Fits (or refits, warm-starting an MLP) a model of class `class` to `data`.
pub fn fit_model(
    class: ModelClass,
    previous: Option<LearnedModel>,
    data: &Transitions,
    mlp: &MlpModelConfig,
    seed: u64,
) -> Result<LearnedModel> {
    check_at_least("transitions", data.len(), 2)?;
    Ok(match (class, previous) {
        (ModelClass::Linear, _) => LearnedModel::Linear(LinearModel::fit(data)?.0),
        (ModelClass::Mlp, Some(LearnedModel::Mlp(mut m))) => {
            m.fit(data)?;
            LearnedModel::Mlp(m)
        }
        (ModelClass::Mlp, _) => {
            let mut m = MlpModel::new(data.obs[0].len(), data.actions[0].len(), mlp, seed)?;
            m.fit(data)?;
            LearnedModel::Mlp(Box::new(m))
        }
    })
}

// ANCHOR: k_step
/// Open-loop k-step prediction: for every real trajectory in `data` (consecutive transitions,
/// episodes of `episode_len` steps) and every start `t` with `t + k_max ≤ episode_len`, iterate the
/// model `ŝ_{t+j+1} = ŝ_{t+j} + Δ̂s(ŝ_{t+j}, a_{t+j})` from `ŝ_t = s_t` under the *recorded*
/// actions and compare with the true `s_{t+j+1}`.
///
/// Returns, for `k = 1..=k_max`, the mean of `‖ŝ_{t+k} − s_{t+k}‖²` over all starts — the gap
/// between `ρP̂ᵏ` and `ρPᵏ` seen along real trajectories.
pub fn k_step_errors(
    model: &LearnedModel,
    data: &Transitions,
    episode_len: usize,
    k_max: usize,
) -> Result<Vec<f64>> {
    check_at_least("k_max", k_max, 1)?;
    if episode_len < k_max || !data.len().is_multiple_of(episode_len) {
        return Err(Error::invalid(
            "episode_len",
            episode_len,
            format!(
                "must be ≥ k_max = {k_max} and divide the {} transitions",
                data.len()
            ),
        ));
    }
    let mut sums = vec![0.0; k_max];
    let mut count = 0usize;
    for e in 0..data.len() / episode_len {
        for t in 0..=(episode_len - k_max) {
            let i0 = e * episode_len + t;
            let mut s = data.obs[i0].clone();
            for (j, sum) in sums.iter_mut().enumerate() {
                let (next, _) = model.predict(&s, &data.actions[i0 + j]);
                s = next;
                let truth = &data.next_obs[i0 + j];
                *sum += s
                    .iter()
                    .zip(truth)
                    .map(|(p, q)| (p - q).powi(2))
                    .sum::<f64>();
            }
            count += 1;
        }
    }
    Ok(sums.into_iter().map(|s| s / count as f64).collect())
}
// ANCHOR_END: k_step
