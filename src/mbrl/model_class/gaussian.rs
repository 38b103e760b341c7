//! Gaussian models on `R^D` with a mean linear in features, fitted by least squares on every
//! coordinate (MLE) or on a linear map of the next state (the value-aware fits).

use nalgebra::{DMatrix, DVector};

use crate::error::{Error, Result};

/// How the mean of a [`LinearGaussianClass`] depends on the state: `μ_θ(x) = Ψ(x) θ`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MeanFeatures {
    /// `Ψ(x) = [x, 1]`: one gain and one offset shared by every dimension,
    /// `μ_j(x) = θ₀ x_j + θ₁` (`p = 2`).
    Shared,
    /// `Ψ(x) = [diag(x), I]`: a gain and an offset per dimension, `μ_j(x) = θ_j x_j + θ_{D+j}`
    /// (`p = 2D`).
    PerDimension,
}

/// Gaussian next-state models `x' ~ N(Ψ(x) θ, σ² I)` on `R^D`, the mean linear in `θ`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LinearGaussianClass {
    /// `D`.
    pub dim: usize,
    /// The mean's features.
    pub features: MeanFeatures,
}

/// A batch of transitions `(X_i, X'_i)` in `R^D` (rows of the two `n × D` matrices).
#[derive(Debug, Clone, PartialEq)]
pub struct ContinuousData {
    /// `X_i`, one row per transition.
    pub x: DMatrix<f64>,
    /// `X'_i`, one row per transition.
    pub next: DMatrix<f64>,
}

/// A fitted [`LinearGaussianClass`] model.
#[derive(Debug, Clone, PartialEq)]
pub struct LinearGaussianModel {
    /// The class.
    pub class: LinearGaussianClass,
    /// `θ`.
    pub theta: DVector<f64>,
    /// The noise scale `σ` (the maximum-likelihood one for [`LinearGaussianClass::fit_mle`]);
    /// it does not change any mean, so no value-aware loss here depends on it.
    pub sigma: f64,
}

impl LinearGaussianClass {
    /// The number of parameters `p`.
    pub fn n_params(&self) -> usize {
        match self.features {
            MeanFeatures::Shared => 2,
            MeanFeatures::PerDimension => 2 * self.dim,
        }
    }

    /// `Ψ(x)`, `D × p`.
    pub fn psi(&self, x: &[f64]) -> DMatrix<f64> {
        let d = self.dim;
        match self.features {
            MeanFeatures::Shared => DMatrix::from_fn(d, 2, |j, k| if k == 0 { x[j] } else { 1.0 }),
            MeanFeatures::PerDimension => DMatrix::from_fn(d, 2 * d, |j, k| {
                if k == j {
                    x[j]
                } else if k == d + j {
                    1.0
                } else {
                    0.0
                }
            }),
        }
    }

    fn check_data(&self, data: &ContinuousData) -> Result<()> {
        if data.x.ncols() != self.dim || data.next.ncols() != self.dim {
            return Err(Error::invalid(
                "data",
                format!("{} and {} columns", data.x.ncols(), data.next.ncols()),
                format!("must have the class's dimension {} in both", self.dim),
            ));
        }
        if data.x.nrows() != data.next.nrows() || data.x.nrows() == 0 {
            return Err(Error::invalid(
                "data",
                format!("{} and {} rows", data.x.nrows(), data.next.nrows()),
                "must have the same, nonzero number of transitions",
            ));
        }
        Ok(())
    }

    // ANCHOR: gaussian_mle
    /// Maximum likelihood: for `N(Ψ(x)θ, σ²I)` the log-likelihood is
    /// `−(1/2σ²) Σ_i ‖X'_i − Ψ(X_i)θ‖² − nD log σ + const`, so `θ̂` is least squares on every
    /// coordinate of `x'` (whatever `σ`) and `σ̂² = (1/nD) Σ_i ‖X'_i − Ψ(X_i)θ̂‖²`.
    pub fn fit_mle(&self, data: &ContinuousData) -> Result<LinearGaussianModel> {
        self.check_data(data)?;
        let identity = DMatrix::identity(self.dim, self.dim);
        let theta = self.least_squares(data, &identity, None)?;
        let mut model = LinearGaussianModel {
            class: *self,
            theta,
            sigma: 0.0,
        };
        let n = data.x.nrows();
        let sse: f64 = (0..n)
            .map(|i| {
                let x: Vec<f64> = data.x.row(i).iter().copied().collect();
                (data.next.row(i).transpose() - model.mean(&x)).norm_squared()
            })
            .sum();
        model.sigma = (sse / (n * self.dim) as f64).sqrt();
        Ok(model)
    }
    // ANCHOR_END: gaussian_mle

    // ANCHOR: gaussian_projected
    /// The value-aware fit through a linear map `L` (`m × D`):
    ///
    /// ```text
    /// θ = argmin_θ Σ_i ‖L (X'_i − Ψ(X_i) θ)‖² ,
    /// ```
    ///
    /// least squares on what `L` sees of `x'` (VAML with `F = {wᵀ L x'}` and IterVAML with
    /// `L = w_kᵀ` both reduce to it). `L = I` is the MLE. Directions of `θ` that `L` cannot see
    /// are left at the MLE's values: the minimizer closest to `θ̂_MLE`. `σ` is the MLE's.
    pub fn fit_projected(
        &self,
        data: &ContinuousData,
        l: &DMatrix<f64>,
    ) -> Result<LinearGaussianModel> {
        self.check_data(data)?;
        if l.ncols() != self.dim {
            return Err(Error::invalid(
                "L",
                format!("{}×{}", l.nrows(), l.ncols()),
                format!("must have D = {} columns", self.dim),
            ));
        }
        let mle = self.fit_mle(data)?;
        self.fit_projected_from(data, l, &mle)
    }
    // ANCHOR_END: gaussian_projected

    /// [`LinearGaussianClass::fit_projected`] with the MLE already fitted (IterVAML refits for a
    /// new `L` every iteration on the same data).
    pub fn fit_projected_from(
        &self,
        data: &ContinuousData,
        l: &DMatrix<f64>,
        mle: &LinearGaussianModel,
    ) -> Result<LinearGaussianModel> {
        self.check_data(data)?;
        let theta = self.least_squares(data, l, Some(&mle.theta))?;
        Ok(LinearGaussianModel {
            class: *self,
            theta,
            sigma: mle.sigma,
        })
    }

    /// `argmin_θ Σ_i ‖L(X'_i − Ψ(X_i)θ)‖²`: the normal equations `(Σ ZᵢᵀZᵢ) θ = Σ Zᵢᵀ L X'_i`,
    /// `Zᵢ = L Ψ(X_i)`, solved by the pseudo-inverse; with `anchor`, the minimizer closest to it.
    fn least_squares(
        &self,
        data: &ContinuousData,
        l: &DMatrix<f64>,
        anchor: Option<&DVector<f64>>,
    ) -> Result<DVector<f64>> {
        let p = self.n_params();
        let mut gram = DMatrix::zeros(p, p);
        let mut rhs = DVector::zeros(p);
        for i in 0..data.x.nrows() {
            let x: Vec<f64> = data.x.row(i).iter().copied().collect();
            let z = l * self.psi(&x);
            gram += z.transpose() * &z;
            rhs += z.transpose() * (l * data.next.row(i).transpose());
        }
        let start = anchor.cloned().unwrap_or_else(|| DVector::zeros(p));
        // θ = anchor + G⁺ (r − G anchor): the least-squares step of minimal norm from the anchor.
        let scale = gram.amax().max(1.0);
        let step = gram
            .clone()
            .pseudo_inverse(1e-12 * scale)
            .map_err(|e| Error::invalid("normal equations", e, "must have a pseudo-inverse"))?
            * (rhs - &gram * &start);
        let theta = start + step;
        if theta.iter().all(|t| t.is_finite()) {
            Ok(theta)
        } else {
            Err(Error::invalid(
                "data",
                "non-finite fit",
                "must give finite least-squares normal equations",
            ))
        }
    }
}

impl LinearGaussianModel {
    /// The predicted mean `μ_θ(x) = Ψ(x) θ`.
    pub fn mean(&self, x: &[f64]) -> DVector<f64> {
        self.class.psi(x) * &self.theta
    }

    /// For the shared class, the gain and offset `(θ₀, θ₁)`; for the per-dimension class, the
    /// gains and offsets of each dimension `(θ_j, θ_{D+j})`, as `D` pairs.
    pub fn gains_and_offsets(&self) -> Vec<(f64, f64)> {
        let d = self.class.dim;
        (0..d)
            .map(|j| match self.class.features {
                MeanFeatures::Shared => (self.theta[0], self.theta[1]),
                MeanFeatures::PerDimension => (self.theta[j], self.theta[d + j]),
            })
            .collect()
    }
}

/// The value `V(x) = wᵀx + β` of the reward `r(x) = cᵀx` under mean dynamics `x' = G x + o + ε`
/// with `G = diag(g)` and zero-mean noise `ε`: from `V = r + γ E[V(X')]`,
///
/// ```text
/// w_j = c_j / (1 − γ g_j),      β = γ wᵀo / (1 − γ)
/// ```
///
/// (the noise drops out because `V` is linear). Errors unless `γ < 1` and `|γ g_j| < 1` wherever
/// `c_j ≠ 0`.
pub fn linear_value(
    gains_and_offsets: &[(f64, f64)],
    c: &DVector<f64>,
    gamma: f64,
) -> Result<(DVector<f64>, f64)> {
    if !(0.0..1.0).contains(&gamma) {
        return Err(Error::invalid("gamma", gamma, "must be in [0, 1)"));
    }
    if c.len() != gains_and_offsets.len() {
        return Err(Error::invalid(
            "c",
            format!("{} entries", c.len()),
            format!("must have one per dimension ({})", gains_and_offsets.len()),
        ));
    }
    // A dimension the reward does not read (c_j = 0) has w_j = 0 whatever its gain.
    if let Some(j) = gains_and_offsets
        .iter()
        .zip(c.iter())
        .position(|((g, _), cj)| *cj != 0.0 && (gamma * g).abs() >= 1.0)
    {
        return Err(Error::invalid(
            format!("gain[{j}]"),
            gains_and_offsets[j].0,
            format!("must satisfy |γ g| < 1 (γ = {gamma}) for the value to exist"),
        ));
    }
    let w = DVector::from_iterator(
        c.len(),
        c.iter()
            .zip(gains_and_offsets)
            .map(|(cj, (g, _))| cj / (1.0 - gamma * g)),
    );
    let wo: f64 = w
        .iter()
        .zip(gains_and_offsets)
        .map(|(wj, (_, o))| wj * o)
        .sum();
    Ok((w, gamma * wo / (1.0 - gamma)))
}
