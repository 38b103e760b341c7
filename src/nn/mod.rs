//! A multilayer perceptron on nalgebra, with hand-derived gradients.
//!
//! A batch is a matrix whose **columns are samples** (`in_dim × batch`), so each layer is one
//! matrix product `Z = W X + b 1ᵀ`. Three passes are provided:
//!
//! - [`Mlp::forward`]: `Y = f_L(W_L … f_1(W_1 X + b_1) … + b_L)`;
//! - [`Mlp::backward`]: the vector-Jacobian product `(∂Y/∂θ)ᵀ Ȳ` and `(∂Y/∂X)ᵀ Ȳ` for an upstream
//!   gradient `Ȳ` (reverse mode, what a loss gradient needs);
//! - [`Mlp::jvp`]: the Jacobian-vector product `(∂Y/∂θ) v` (forward mode, what a Fisher-vector
//!   product `Jᵀ M J v` needs).
//!
//! Parameters can be read and written as one flat vector ([`Mlp::params`], [`Mlp::set_params`]):
//! layer by layer, each weight matrix in column-major order followed by its bias.
//!
//! A network computes in `f64` by default; `Mlp<f32>` is the same network in single precision
//! ([`Real`], [`Mlp::cast`]), as PPO can train with.

use nalgebra::{DMatrix, DVector};
use rand::Rng;
use rand_distr::{Distribution, StandardNormal};

use crate::error::{Error, Result};
use crate::linalg::{gemm, matmul};

mod real;
mod small_gemm;
mod tanh;
pub use real::{Precision, Real};
pub use tanh::{tanh, tanh_f32, tanh_in_place, tanh_in_place_f32};

/// Element-wise nonlinearity applied after a dense layer.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum Activation {
    /// `tanh(z)`, derivative `1 − tanh²(z)`.
    Tanh,
    /// `max(z, 0)`, derivative `1[z > 0]`.
    Relu,
    /// `z`, derivative 1 (the output layer of a policy or value head).
    Identity,
}

impl Activation {
    /// Derivative expressed through the output `a = f(z)` alone (all three allow it:
    /// `1 − a²`, `1[a > 0]`, `1`), so the backward pass needs only the activations.
    fn derivative<T: Real>(self, a: T) -> T {
        match self {
            Activation::Tanh => T::one() - a * a,
            Activation::Relu => {
                if a > T::zero() {
                    T::one()
                } else {
                    T::zero()
                }
            }
            Activation::Identity => T::one(),
        }
    }

    /// `z ← f(z)` in place.
    fn apply_in_place<T: Real>(self, z: &mut DMatrix<T>) {
        match self {
            Activation::Tanh => T::tanh_in_place(z.as_mut_slice()),
            Activation::Relu => z.apply(|v| *v = v.max(T::zero())),
            Activation::Identity => {}
        }
    }

    /// `g ← g ⊙ f'(z)` in place, from the outputs `a = f(z)`.
    fn scale_by_derivative<T: Real>(self, g: &mut DMatrix<T>, a: &DMatrix<T>) {
        if self != Activation::Identity {
            g.zip_apply(a, |g, a| *g *= self.derivative(a));
        }
    }
}

/// The batch size from which [`Mlp::forward`] splits its columns across two threads: below it,
/// handing half the batch to another thread costs more than the half saves, so the acting batches
/// of a rollout (one column per env) stay on one thread.
pub const PARALLEL_COLUMNS: usize = 256;

/// One dense layer `z = W x + b` followed by an activation.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(bound = "")]
pub struct Dense<T: Real = f64> {
    /// Weights, `out × in`.
    pub w: DMatrix<T>,
    /// Bias, length `out` — or empty for a layer without bias (`z = W x`), as a linear
    /// function of features needs.
    pub b: DVector<T>,
    /// Nonlinearity after the affine map.
    pub activation: Activation,
}

/// A stack of dense layers, computing in `T` (`f64` unless said otherwise).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(bound = "")]
pub struct Mlp<T: Real = f64> {
    /// The layers, input to output.
    pub layers: Vec<Dense<T>>,
}

/// What [`Mlp::forward_cached`] keeps for the backward pass: each layer's input, and the
/// network output.
#[derive(Debug, Clone)]
pub struct MlpCache<T: Real = f64> {
    inputs: Vec<DMatrix<T>>,
    /// The network output `Y`.
    pub output: DMatrix<T>,
}

/// An orthogonal `rows × cols` matrix scaled by `gain` (orthonormal rows or columns, whichever are
/// fewer), as `torch.nn.init.orthogonal_` draws it: QR of a Gaussian matrix with the signs of R's
/// diagonal folded into Q so that the distribution is uniform (Haar).
pub fn orthogonal<R: Rng + ?Sized>(
    rows: usize,
    cols: usize,
    gain: f64,
    rng: &mut R,
) -> DMatrix<f64> {
    let (m, n) = if rows >= cols {
        (rows, cols)
    } else {
        (cols, rows)
    };
    let a = DMatrix::from_fn(m, n, |_, _| StandardNormal.sample(rng));
    let qr = a.qr();
    let mut q = qr.q();
    let r = qr.r();
    for j in 0..n {
        if r[(j, j)] < 0.0 {
            q.column_mut(j).neg_mut();
        }
    }
    let q = if rows >= cols { q } else { q.transpose() };
    q * gain
}

/// Checks that a flat parameter vector of length `given` has the `expected` length of the
/// `owner` it is written into (`"network"`, `"policy"`, `"head"`), naming both in the error.
pub(crate) fn check_param_count(given: usize, expected: usize, owner: &str) -> Result<()> {
    if given == expected {
        Ok(())
    } else {
        Err(Error::invalid(
            "params.len()",
            given,
            format!("must equal the {owner}'s parameter count {expected}"),
        ))
    }
}

impl Mlp {
    /// A network with layer widths `sizes` (`[in, hidden…, out]`), `hidden` activations on every
    /// layer but the last, `output` on the last; weights orthogonal with gain √2 on hidden layers
    /// and `output_gain` on the last, biases zero (the CleanRL/PPO initialisation).
    pub fn new<R: Rng + ?Sized>(
        sizes: &[usize],
        hidden: Activation,
        output: Activation,
        output_gain: f64,
        rng: &mut R,
    ) -> Result<Self> {
        if sizes.len() < 2 {
            return Err(Error::invalid(
                "layer sizes",
                format!("{sizes:?}"),
                "need at least an input and an output size",
            ));
        }
        if let Some(i) = sizes.iter().position(|&s| s == 0) {
            return Err(Error::invalid(
                format!("layer sizes[{i}]"),
                0,
                "every layer needs at least one unit",
            ));
        }
        crate::error::check_in_range("output_gain", output_gain, 0.0, f64::MAX)?;
        let last = sizes.len() - 2;
        let layers = sizes
            .windows(2)
            .enumerate()
            .map(|(i, io)| {
                let (gain, activation) = if i == last {
                    (output_gain, output)
                } else {
                    (std::f64::consts::SQRT_2, hidden)
                };
                Dense {
                    w: orthogonal(io[1], io[0], gain, rng),
                    b: DVector::zeros(io[1]),
                    activation,
                }
            })
            .collect();
        Ok(Mlp { layers })
    }

    /// A linear map `y = W x` without bias or nonlinearity, with `W = 0`: the linear-softmax
    /// policies and linear value functions of the textbook examples (`h(s, a) = θᵀ x(s, a)`).
    pub fn linear(in_dim: usize, out_dim: usize) -> Result<Self> {
        crate::error::check_at_least("in_dim", in_dim, 1)?;
        crate::error::check_at_least("out_dim", out_dim, 1)?;
        Ok(Mlp {
            layers: vec![Dense {
                w: DMatrix::zeros(out_dim, in_dim),
                b: DVector::zeros(0),
                activation: Activation::Identity,
            }],
        })
    }
}

impl<T: Real> Mlp<T> {
    /// The same network in another precision, every parameter rounded to the nearest `U`
    /// (exact from `f32` to `f64`, and from a type to itself).
    pub fn cast<U: Real>(&self) -> Mlp<U> {
        Mlp {
            layers: self
                .layers
                .iter()
                .map(|l| Dense {
                    w: l.w.map(|v| U::cast_from_f64(v.cast_to_f64())),
                    b: l.b.map(|v| U::cast_from_f64(v.cast_to_f64())),
                    activation: l.activation,
                })
                .collect(),
        }
    }

    /// Overwrites all parameters from a flat `f64` vector laid out as [`Mlp::params`], each
    /// rounded to `T`: how a network computing in `f32` follows parameters an optimizer keeps in
    /// `f64`.
    pub fn set_params_from_f64(&mut self, p: &[f64]) -> Result<()> {
        check_param_count(p.len(), self.n_params(), "network")?;
        let mut o = 0;
        for l in &mut self.layers {
            for part in [l.w.as_mut_slice(), l.b.as_mut_slice()] {
                let n = part.len();
                for (x, v) in part.iter_mut().zip(&p[o..o + n]) {
                    *x = T::cast_from_f64(*v);
                }
                o += n;
            }
        }
        Ok(())
    }

    /// Input width.
    pub fn in_dim(&self) -> usize {
        self.layers[0].w.ncols()
    }

    /// Output width.
    pub fn out_dim(&self) -> usize {
        self.layers[self.layers.len() - 1].w.nrows()
    }

    /// Number of parameters (all weights and biases).
    pub fn n_params(&self) -> usize {
        self.layers.iter().map(|l| l.w.len() + l.b.len()).sum()
    }

    /// `W X + b 1ᵀ`: the bias is broadcast into the output first, then the product added to it.
    fn affine(layer: &Dense<T>, x: &DMatrix<T>) -> DMatrix<T> {
        let rows = layer.w.nrows();
        if layer.b.is_empty() {
            return matmul(&layer.w, false, x, false);
        }
        let mut z = DMatrix::from_fn(rows, x.ncols(), |i, _| layer.b[i]);
        gemm(T::one(), &layer.w, false, x, false, T::one(), &mut z);
        z
    }

    /// `Y = f(X)` for a batch `X` (`in_dim × batch`).
    ///
    /// A batch of [`PARALLEL_COLUMNS`] or more is split in two halves of columns computed on two
    /// threads: each output column depends on its own input column alone, through the same
    /// products in the same order, so the result is bitwise the same for any thread count.
    pub fn forward(&self, x: &DMatrix<T>) -> DMatrix<T> {
        let n = x.ncols();
        if n < PARALLEL_COLUMNS || rayon::current_num_threads() < 2 {
            return self.forward_serial(x);
        }
        let half = n / 2;
        let (left, right) = rayon::join(
            || self.forward_serial(&x.columns(0, half).into_owned()),
            || self.forward_serial(&x.columns(half, n - half).into_owned()),
        );
        let mut y = DMatrix::zeros(self.out_dim(), n);
        y.columns_mut(0, half).copy_from(&left);
        y.columns_mut(half, n - half).copy_from(&right);
        y
    }

    /// [`Mlp::forward`] on the calling thread alone.
    fn forward_serial(&self, x: &DMatrix<T>) -> DMatrix<T> {
        let mut a = x.clone();
        for layer in &self.layers {
            a = Self::affine(layer, &a);
            layer.activation.apply_in_place(&mut a);
        }
        a
    }

    /// Output for a single input vector.
    pub fn forward_one(&self, x: &[T]) -> DVector<T> {
        let xm = DMatrix::from_column_slice(x.len(), 1, x);
        self.forward(&xm).column(0).into_owned()
    }

    /// Forward pass that keeps what [`Mlp::backward`] needs.
    pub fn forward_cached(&self, x: &DMatrix<T>) -> MlpCache<T> {
        let mut inputs = Vec::with_capacity(self.layers.len());
        let mut a = x.clone();
        for layer in &self.layers {
            let mut next = Self::affine(layer, &a);
            layer.activation.apply_in_place(&mut next);
            inputs.push(a);
            a = next;
        }
        MlpCache { inputs, output: a }
    }

    /// Reverse mode: given `Ȳ = ∂ℓ/∂Y` (same shape as the output), returns `∂ℓ/∂θ` as a flat
    /// vector (summed over the batch) and `∂ℓ/∂X`.
    ///
    /// Per layer, with `Z = W X + b`, `A = f(Z)`: `Z̄ = Ā ⊙ f'(Z)`, `W̄ = Z̄ Xᵀ`,
    /// `b̄ = Z̄ 1`, `X̄ = Wᵀ Z̄`.
    pub fn backward(&self, cache: &MlpCache<T>, dy: &DMatrix<T>) -> (DVector<T>, DMatrix<T>) {
        let (grad, dx) = self.backward_to(cache, dy, true);
        (grad, dx.expect("asked for"))
    }

    /// [`Mlp::backward`]'s `∂ℓ/∂θ` alone: the first layer's `X̄ = Wᵀ Z̄`, which a loss gradient
    /// does not need, is not computed.
    pub fn param_grad(&self, cache: &MlpCache<T>, dy: &DMatrix<T>) -> DVector<T> {
        self.backward_to(cache, dy, false).0
    }

    /// The backward pass, down to the input gradient if `input` (else it stops at `∂ℓ/∂θ`).
    fn backward_to(
        &self,
        cache: &MlpCache<T>,
        dy: &DMatrix<T>,
        input: bool,
    ) -> (DVector<T>, Option<DMatrix<T>>) {
        let mut grad = DVector::zeros(self.n_params());
        let offsets = self.offsets();
        let mut upstream = dy.clone();
        for (l, layer) in self.layers.iter().enumerate().rev() {
            let a = if l + 1 < self.layers.len() {
                &cache.inputs[l + 1]
            } else {
                &cache.output
            };
            let mut dz = upstream;
            layer.activation.scale_by_derivative(&mut dz, a);
            let dw = matmul(&dz, false, &cache.inputs[l], true);
            let o = offsets[l];
            grad.rows_mut(o, dw.len()).copy_from_slice(dw.as_slice());
            if !layer.b.is_empty() {
                grad.rows_mut(o + dw.len(), layer.b.len())
                    .copy_from(&dz.column_sum());
            }
            if l == 0 && !input {
                return (grad, None);
            }
            upstream = matmul(&layer.w, true, &dz, false);
        }
        (grad, Some(upstream))
    }

    /// Forward mode: `(Y, Ẏ)` with `Ẏ = (∂Y/∂θ) v` for a parameter tangent `v` (flat, same layout
    /// as [`Mlp::params`]).
    ///
    /// Per layer: `Ż = Ẇ X + W Ẋ + ḃ`, `Ȧ = f'(Z) ⊙ Ż`, starting from `Ẋ = 0`.
    pub fn jvp(&self, x: &DMatrix<T>, v: &DVector<T>) -> (DMatrix<T>, DMatrix<T>) {
        let offsets = self.offsets();
        let mut a = x.clone();
        let mut da = DMatrix::zeros(x.nrows(), x.ncols());
        for (l, layer) in self.layers.iter().enumerate() {
            let (dw, db) = self.split_layer(v, offsets[l], l);
            let mut next = Self::affine(layer, &a);
            layer.activation.apply_in_place(&mut next);
            let mut dz = matmul(&dw, false, &a, false);
            gemm(T::one(), &layer.w, false, &da, false, T::one(), &mut dz);
            if !db.is_empty() {
                for mut col in dz.column_iter_mut() {
                    col += &db;
                }
            }
            layer.activation.scale_by_derivative(&mut dz, &next);
            da = dz;
            a = next;
        }
        (a, da)
    }

    fn offsets(&self) -> Vec<usize> {
        let mut o = 0;
        self.layers
            .iter()
            .map(|l| {
                let start = o;
                o += l.w.len() + l.b.len();
                start
            })
            .collect()
    }

    fn split_layer(&self, v: &DVector<T>, offset: usize, l: usize) -> (DMatrix<T>, DVector<T>) {
        let (rows, cols) = self.layers[l].w.shape();
        let w = DMatrix::from_column_slice(rows, cols, &v.as_slice()[offset..offset + rows * cols]);
        let nb = self.layers[l].b.len();
        let b = DVector::from_column_slice(
            &v.as_slice()[offset + rows * cols..offset + rows * cols + nb],
        );
        (w, b)
    }

    /// All parameters as one flat vector: per layer, `W` column-major then `b`.
    pub fn params(&self) -> DVector<T> {
        let mut p = Vec::with_capacity(self.n_params());
        for l in &self.layers {
            p.extend_from_slice(l.w.as_slice());
            p.extend_from_slice(l.b.as_slice());
        }
        DVector::from_vec(p)
    }

    /// Overwrites all parameters from a flat vector laid out as [`Mlp::params`].
    pub fn set_params(&mut self, p: &DVector<T>) -> Result<()> {
        check_param_count(p.len(), self.n_params(), "network")?;
        let mut o = 0;
        for l in &mut self.layers {
            let nw = l.w.len();
            l.w.as_mut_slice().copy_from_slice(&p.as_slice()[o..o + nw]);
            o += nw;
            let nb = l.b.len();
            l.b.as_mut_slice().copy_from_slice(&p.as_slice()[o..o + nb]);
            o += nb;
        }
        Ok(())
    }
}
