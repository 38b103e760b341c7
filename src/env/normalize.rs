//! Running normalization of observations and rewards, gymnasium's `NormalizeObservation` and
//! `NormalizeReward` wrappers as plain state that a training loop applies itself (PPO's
//! `norm_obs` and `norm_reward`).
//!
//! They are not [`crate::env::Env`] wrappers because the trained policy needs the observation
//! statistics frozen at the end of training, outside any env, and because their statistics are
//! part of the learner's checkpoint.

use nalgebra::{DMatrix, DVector};

/// Running mean and variance of observations (Welford / Chan's parallel update), used to
/// normalize them: `(x − μ) / √(σ² + 1e-8)` as gymnasium's `NormalizeObservation` does, then
/// clipped to ±10 as CleanRL's continuous PPO does with a separate `TransformObservation`.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct RunningNorm {
    /// Running mean.
    pub mean: DVector<f64>,
    /// Running variance.
    pub var: DVector<f64>,
    /// Pseudo-count (starts at 1e-4 like gymnasium's).
    pub count: f64,
}

impl RunningNorm {
    /// A normalizer for `dim` inputs.
    pub fn new(dim: usize) -> Self {
        RunningNorm {
            mean: DVector::zeros(dim),
            var: DVector::from_element(dim, 1.0),
            count: 1e-4,
        }
    }

    /// Folds in the columns of `x`: with the batch's mean `μ_B`, variance `σ²_B` and size `n`,
    /// `δ = μ_B − μ`, `μ ← μ + δ n / (c + n)`, `σ² ← (c σ² + n σ²_B + δ² c n / (c + n)) / (c + n)`,
    /// `c ← c + n`.
    pub fn update(&mut self, x: &DMatrix<f64>) {
        let n = x.ncols() as f64;
        let batch_mean = x.column_mean();
        let batch_var = x.column_variance();
        let delta = &batch_mean - &self.mean;
        let total = self.count + n;
        self.mean += &delta * (n / total);
        let m2 = &self.var * self.count
            + batch_var * n
            + delta.component_mul(&delta) * (self.count * n / total);
        self.var = m2 / total;
        self.count = total;
    }

    /// Normalizes the columns of `x`.
    pub fn apply(&self, x: &DMatrix<f64>) -> DMatrix<f64> {
        let mut y = x.clone();
        for mut col in y.column_iter_mut() {
            self.apply_in_place(col.as_mut_slice());
        }
        y
    }

    /// Normalizes one observation in place: `clip((x − μ) / √(σ² + 1e-8), ±10)`.
    pub fn apply_in_place(&self, x: &mut [f64]) {
        for (i, xi) in x.iter_mut().enumerate() {
            *xi = ((*xi - self.mean[i]) / (self.var[i] + 1e-8).sqrt()).clamp(-10.0, 10.0);
        }
    }
}

/// Reward scaling by the running standard deviation of the discounted return (gymnasium's
/// `NormalizeReward`): per env `G ← γ G (1 − terminated) + r`, the variance σ² of all `G` seen so
/// far, and the reward passed on as `clip(r / √(σ² + 1e-8), ±10)`. It keeps the critic's targets
/// near unit scale whatever the task's reward scale, without shifting them (a shift would change
/// which policies are optimal once episodes have varying lengths).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct RewardScale {
    /// The running discounted return of each env.
    pub returns: Vec<f64>,
    /// The running statistics of those returns.
    pub stats: RunningNorm,
    /// The discount γ.
    pub gamma: f64,
}

impl RewardScale {
    /// A scaler for `n_envs` envs with discount `gamma`.
    pub fn new(n_envs: usize, gamma: f64) -> Self {
        RewardScale {
            returns: vec![0.0; n_envs],
            stats: RunningNorm::new(1),
            gamma,
        }
    }

    /// Folds one vector step into the statistics and returns the scaled rewards.
    pub fn scale(&mut self, rewards: &[f64], terminated: &[bool]) -> Vec<f64> {
        for ((g, r), done) in self.returns.iter_mut().zip(rewards).zip(terminated) {
            *g = *g * self.gamma * if *done { 0.0 } else { 1.0 } + r;
        }
        self.stats.update(&DMatrix::from_row_slice(
            1,
            self.returns.len(),
            &self.returns,
        ));
        let std = (self.stats.var[0] + 1e-8).sqrt();
        rewards
            .iter()
            .map(|r| (r / std).clamp(-10.0, 10.0))
            .collect()
    }
}
