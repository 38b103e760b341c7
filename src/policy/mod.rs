//! Stochastic policies `π_θ(a|s)`: an MLP maps the observation to the parameters of an action
//! distribution ([`crate::dist`]).
//!
//! - discrete actions: the MLP outputs the logits of a [`Categorical`];
//! - continuous actions: the MLP outputs the mean of a [`DiagGaussian`] whose `log σ` is a
//!   separate, state-independent parameter vector.
//!
//! The flat parameter vector θ is the network's parameters followed by `log σ` (if any). All
//! gradients go through one mechanism, [`MlpPolicy::backprop_dist_grads`]: the caller gives, per
//! sample, the gradient of its objective with respect to the distribution's parameters, and the
//! policy chains it through the network (a vector-Jacobian product).

use nalgebra::{DMatrix, DVector};
use rand::Rng;

use crate::dist::{Categorical, DiagGaussian};
use crate::env::{Action, Space};
use crate::error::{Error, Result};
use crate::nn::{check_param_count, Activation, Mlp, Real};

mod action_dist;
pub use action_dist::ActionDist;

/// What the policy's output head parameterizes.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub enum PolicyHead {
    /// Logits of a categorical over `n` actions.
    Categorical {
        /// Number of actions.
        n: usize,
    },
    /// Mean of a diagonal Gaussian; `log_std` is a free, state-independent parameter.
    Gaussian {
        /// `log σ`, one per action dimension.
        log_std: DVector<f64>,
    },
}

impl PolicyHead {
    /// True if both heads parameterize the same kind and size of distribution.
    pub fn same_kind(&self, other: &PolicyHead) -> bool {
        match (self, other) {
            (PolicyHead::Categorical { n }, PolicyHead::Categorical { n: m }) => n == m,
            (PolicyHead::Gaussian { log_std: a }, PolicyHead::Gaussian { log_std: b }) => {
                a.len() == b.len()
            }
            _ => false,
        }
    }
}

/// An MLP policy for a discrete or a continuous action space.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct MlpPolicy {
    /// Observation → logits or mean.
    pub net: Mlp,
    /// How the output is read.
    pub head: PolicyHead,
}

impl MlpPolicy {
    /// A softmax policy over `n_actions` with the given hidden widths. The output layer is
    /// initialised with gain 0.01 so that the first policy is nearly uniform.
    pub fn categorical<R: Rng + ?Sized>(
        obs_dim: usize,
        n_actions: usize,
        hidden: &[usize],
        activation: Activation,
        rng: &mut R,
    ) -> Result<Self> {
        let sizes = layer_sizes(obs_dim, hidden, n_actions);
        Ok(MlpPolicy {
            net: Mlp::new(&sizes, activation, Activation::Identity, 0.01, rng)?,
            head: PolicyHead::Categorical { n: n_actions },
        })
    }

    /// The linear-softmax policy `π(a|s) ∝ exp(θ_aᵀ φ(s))` (no bias, θ = 0: uniform), the
    /// textbook's `h(s, a, θ) = θᵀ x(s, a)` with one weight vector per action. On one-hot
    /// features it is the tabular softmax policy.
    pub fn linear_softmax(feature_dim: usize, n_actions: usize) -> Result<Self> {
        Ok(MlpPolicy {
            net: Mlp::linear(feature_dim, n_actions)?,
            head: PolicyHead::Categorical { n: n_actions },
        })
    }

    /// The linear-Gaussian policy `a ~ N(W s, diag(σ²))` (no bias, `W = 0`, `log σ = init_log_std`).
    pub fn linear_gaussian(obs_dim: usize, act_dim: usize, init_log_std: f64) -> Result<Self> {
        if !init_log_std.is_finite() {
            return Err(Error::invalid(
                "init_log_std",
                init_log_std,
                "must be finite",
            ));
        }
        Ok(MlpPolicy {
            net: Mlp::linear(obs_dim, act_dim)?,
            head: PolicyHead::Gaussian {
                log_std: DVector::from_element(act_dim, init_log_std),
            },
        })
    }

    /// A Gaussian policy over `act_dim` dimensions with initial `log σ = init_log_std`.
    pub fn gaussian<R: Rng + ?Sized>(
        obs_dim: usize,
        act_dim: usize,
        hidden: &[usize],
        activation: Activation,
        init_log_std: f64,
        rng: &mut R,
    ) -> Result<Self> {
        if !init_log_std.is_finite() {
            return Err(Error::invalid(
                "init_log_std",
                init_log_std,
                "must be finite",
            ));
        }
        let sizes = layer_sizes(obs_dim, hidden, act_dim);
        Ok(MlpPolicy {
            net: Mlp::new(&sizes, activation, Activation::Identity, 0.01, rng)?,
            head: PolicyHead::Gaussian {
                log_std: DVector::from_element(act_dim, init_log_std),
            },
        })
    }

    /// The policy that fits an env's spaces: categorical for `Discrete`, Gaussian for `Box`.
    pub fn for_spaces<R: Rng + ?Sized>(
        observation: &Space,
        action: &Space,
        hidden: &[usize],
        activation: Activation,
        rng: &mut R,
    ) -> Result<Self> {
        match action {
            Space::Discrete { n } => {
                Self::categorical(observation.dim(), *n, hidden, activation, rng)
            }
            Space::Box { low, .. } => {
                Self::gaussian(observation.dim(), low.len(), hidden, activation, 0.0, rng)
            }
        }
    }

    /// Number of parameters θ (network, then `log σ`).
    pub fn n_params(&self) -> usize {
        self.net.n_params() + self.n_log_std()
    }

    fn n_log_std(&self) -> usize {
        match &self.head {
            PolicyHead::Categorical { .. } => 0,
            PolicyHead::Gaussian { log_std } => log_std.len(),
        }
    }

    /// θ as one flat vector.
    pub fn params(&self) -> DVector<f64> {
        let net = self.net.params();
        match &self.head {
            PolicyHead::Categorical { .. } => net,
            PolicyHead::Gaussian { log_std } => DVector::from_iterator(
                net.len() + log_std.len(),
                net.iter().chain(log_std.iter()).copied(),
            ),
        }
    }

    /// Overwrites θ from a flat vector laid out as [`MlpPolicy::params`].
    pub fn set_params(&mut self, theta: &DVector<f64>) -> Result<()> {
        self.set_params_from_slice(theta.as_slice())
    }

    /// Overwrites the head's own parameters, `θ`'s entries after the network's (a Gaussian's
    /// `log σ`; nothing for a categorical head): what a copy of the network in another precision
    /// leaves to the policy.
    pub fn set_head_params_from_slice(&mut self, head: &[f64]) -> Result<()> {
        check_param_count(head.len(), self.n_log_std(), "head")?;
        if let PolicyHead::Gaussian { log_std } = &mut self.head {
            log_std.as_mut_slice().copy_from_slice(head);
        }
        Ok(())
    }

    /// [`MlpPolicy::set_params`] from a slice (a part of a longer parameter vector, as an
    /// optimizer over the actor and the critic together holds it), without a copy.
    pub fn set_params_from_slice(&mut self, theta: &[f64]) -> Result<()> {
        check_param_count(theta.len(), self.n_params(), "policy")?;
        let n_net = self.net.n_params();
        self.net.set_params_from_f64(&theta[..n_net])?;
        if let PolicyHead::Gaussian { log_std } = &mut self.head {
            log_std.as_mut_slice().copy_from_slice(&theta[n_net..]);
        }
        Ok(())
    }

    /// Makes `d` the distribution of the network output `out`, reusing its storage.
    fn refill_dist(&self, out: &[f64], d: &mut ActionDist) {
        match (&self.head, d) {
            (PolicyHead::Categorical { .. }, ActionDist::Categorical(c)) => c.set_logits(out),
            (PolicyHead::Gaussian { log_std }, ActionDist::Gaussian(g)) => {
                g.set(out, log_std.as_slice())
            }
            (_, d) => *d = self.dist_from_output(out),
        }
    }

    fn dist_from_output(&self, out: &[f64]) -> ActionDist {
        match &self.head {
            PolicyHead::Categorical { .. } => {
                ActionDist::Categorical(Categorical::from_logits(out))
            }
            PolicyHead::Gaussian { log_std } => {
                ActionDist::Gaussian(DiagGaussian::new(out, log_std.as_slice()))
            }
        }
    }

    /// `π(·|s)` for one observation.
    pub fn dist(&self, obs: &[f64]) -> ActionDist {
        let out = self.net.forward_one(obs);
        self.dist_from_output(out.as_slice())
    }

    /// `π(·|s_i)` for every column of `obs` (`obs_dim × batch`).
    pub fn dists(&self, obs: &DMatrix<f64>) -> Vec<ActionDist> {
        self.dists_on(&self.net, obs)
    }

    /// [`MlpPolicy::dists`] with `net` in place of the policy's own network: the same network
    /// in another precision ([`Mlp::cast`]), whose outputs the head reads in `f64`.
    pub fn dists_on<T: Real>(&self, net: &Mlp<T>, obs: &DMatrix<T>) -> Vec<ActionDist> {
        let mut dists = Vec::with_capacity(obs.ncols());
        self.dists_into_on(net, obs, &mut dists);
        dists
    }

    /// [`MlpPolicy::dists_on`] into `dists`, which ends with one distribution per column of
    /// `obs`: each one already there is refilled in place, its storage reused, so that a loop
    /// calling it again and again (the acting steps of a rollout) allocates nothing.
    pub fn dists_into_on<T: Real>(
        &self,
        net: &Mlp<T>,
        obs: &DMatrix<T>,
        dists: &mut Vec<ActionDist>,
    ) {
        let out = net.forward(obs);
        dists.truncate(out.ncols());
        let mut out64 = Vec::with_capacity(out.nrows());
        for (i, c) in out.column_iter().enumerate() {
            out64.clear();
            out64.extend(c.iter().map(|v| v.cast_to_f64()));
            match dists.get_mut(i) {
                Some(d) => self.refill_dist(&out64, d),
                None => dists.push(self.dist_from_output(&out64)),
            }
        }
    }

    /// `log π(a_i|s_i)` for every column of `obs` and its action.
    pub fn log_probs(&self, obs: &DMatrix<f64>, actions: &[Action]) -> Vec<f64> {
        self.dists(obs)
            .iter()
            .zip(actions)
            .map(|(d, a)| d.log_prob(a))
            .collect()
    }

    /// Samples `a ~ π(·|s)`, returning the action and `log π(a|s)`.
    pub fn act<R: Rng + ?Sized>(&self, obs: &[f64], rng: &mut R) -> (Action, f64) {
        let d = self.dist(obs);
        let a = d.sample(rng);
        let lp = d.log_prob(&a);
        (a, lp)
    }

    /// The one gradient mechanism: for an objective `L = Σ_i ℓ_i(φ_i)` where `φ_i` are the
    /// distribution parameters at observation `i`, returns `∇_θ L` given a function that yields
    /// `∂ℓ_i/∂φ_i` from the sample index and its distribution.
    ///
    /// The network part is one backward pass with upstream gradient `[∂ℓ_i/∂(logits or μ)]_i`;
    /// the `log σ` part is `Σ_i ∂ℓ_i/∂log σ`.
    pub fn backprop_dist_grads<F>(&self, obs: &DMatrix<f64>, mut dist_grad: F) -> DVector<f64>
    where
        F: FnMut(usize, &ActionDist) -> Vec<f64>,
    {
        self.backprop_output_grads(&self.net, obs, |i, _, d, g| {
            let v = dist_grad(i, d);
            g.copy_from_slice(&v[..g.len()]);
        })
    }

    /// [`MlpPolicy::backprop_dist_grads`] with a per-sample function that writes `∂ℓ_i/∂φ_i`
    /// into the slice it is given (one entry per distribution parameter, every entry written)
    /// instead of returning a new vector: the form of the hot loops, which allocate nothing per
    /// sample.
    pub fn backprop_dist_grads_into<F>(&self, obs: &DMatrix<f64>, dist_grad: F) -> DVector<f64>
    where
        F: FnMut(usize, &ActionDist, &mut [f64]),
    {
        self.backprop_dist_grads_on(&self.net, obs, dist_grad)
    }

    /// [`MlpPolicy::backprop_dist_grads_into`] through `net` in place of the policy's own
    /// network (the same network in another precision, [`Mlp::cast`]): the distributions and
    /// their gradients are computed in `f64`, the passes through the network in `T`, and the
    /// gradient is returned in `f64`.
    pub fn backprop_dist_grads_on<T: Real, F>(
        &self,
        net: &Mlp<T>,
        obs: &DMatrix<T>,
        mut dist_grad: F,
    ) -> DVector<f64>
    where
        F: FnMut(usize, &ActionDist, &mut [f64]),
    {
        self.backprop_output_grads(net, obs, |i, _, d, g| dist_grad(i, d, g))
    }

    /// The mechanism under [`MlpPolicy::backprop_dist_grads`]: the per-sample function also
    /// sees the network's raw output at the sample (the logits, or the Gaussian's mean), and
    /// writes one entry per distribution parameter (`n` logits, or `2k` for `[μ, log σ]`).
    /// One distribution and one gradient slice serve every sample in turn.
    fn backprop_output_grads<T: Real, F>(
        &self,
        net: &Mlp<T>,
        obs: &DMatrix<T>,
        mut dist_grad: F,
    ) -> DVector<f64>
    where
        F: FnMut(usize, &[f64], &ActionDist, &mut [f64]),
    {
        let cache = net.forward_cached(obs);
        let out_dim = net.out_dim();
        let n = obs.ncols();
        let mut upstream = DMatrix::<T>::zeros(out_dim, n);
        let mut log_std_grad = DVector::zeros(self.n_log_std());
        let mut g = vec![0.0; out_dim + self.n_log_std()];
        let mut out = vec![0.0; out_dim];
        let mut dist: Option<ActionDist> = None;
        for (i, col) in cache.output.column_iter().enumerate() {
            out.iter_mut()
                .zip(col.iter())
                .for_each(|(o, v)| *o = v.cast_to_f64());
            let d = match dist.as_mut() {
                Some(d) => {
                    self.refill_dist(&out, d);
                    d
                }
                None => dist.insert(self.dist_from_output(&out)),
            };
            dist_grad(i, &out, d, &mut g);
            upstream
                .column_mut(i)
                .iter_mut()
                .zip(&g[..out_dim])
                .for_each(|(u, v)| *u = T::cast_from_f64(*v));
            if !log_std_grad.is_empty() {
                for (k, v) in g[out_dim..].iter().enumerate() {
                    log_std_grad[k] += v;
                }
            }
        }
        let net_grad = net.param_grad(&cache, &upstream);
        let mut grad = DVector::zeros(net_grad.len() + log_std_grad.len());
        let (net_part, log_std_part) = grad.as_mut_slice().split_at_mut(net_grad.len());
        net_part
            .iter_mut()
            .zip(net_grad.iter())
            .for_each(|(g, v)| *g = v.cast_to_f64());
        log_std_part.copy_from_slice(log_std_grad.as_slice());
        grad
    }

    /// The tangent of every sample's distribution parameters along a parameter direction `v`:
    /// column `i` is `J_i v` with `J_i = ∂φ_i/∂θ` (forward mode through the network; the
    /// Gaussian's `log σ` part is `v`'s own `log σ` block).
    pub fn dist_param_jvp(&self, obs: &DMatrix<f64>, v: &DVector<f64>) -> DMatrix<f64> {
        let n_net = self.net.n_params();
        let (_, dout) = self.net.jvp(obs, &v.rows(0, n_net).into_owned());
        match &self.head {
            PolicyHead::Categorical { .. } => dout,
            PolicyHead::Gaussian { log_std } => {
                let k = log_std.len();
                let mut t = DMatrix::zeros(2 * k, obs.ncols());
                t.rows_mut(0, k).copy_from(&dout);
                for mut col in t.columns_mut(0, obs.ncols()).column_iter_mut() {
                    col.rows_mut(k, k).copy_from(&v.rows(n_net, k));
                }
                t
            }
        }
    }

    /// The score of every sample, `∇_θ log π(a_i|s_i)`, as the rows of an `N × d` matrix (one
    /// backward pass per sample: for the small policies whose Fisher matrix is formed explicitly).
    pub fn per_sample_scores(&self, obs: &DMatrix<f64>, actions: &[Action]) -> DMatrix<f64> {
        let mut g = DMatrix::zeros(obs.ncols(), self.n_params());
        for i in 0..obs.ncols() {
            let col = obs.columns(i, 1).into_owned();
            let score = self.grad_weighted_log_prob(&col, &actions[i..i + 1], &[1.0]);
            g.row_mut(i).copy_from(&score.transpose());
        }
        g
    }

    // ANCHOR: grad_weighted_log_prob
    /// `∇_θ Σ_i w_i log π(a_i|s_i)`: the score-function gradient every policy-gradient estimator
    /// is built from (the weights `w_i` are returns, rewards-to-go or advantages).
    pub fn grad_weighted_log_prob(
        &self,
        obs: &DMatrix<f64>,
        actions: &[Action],
        weights: &[f64],
    ) -> DVector<f64> {
        self.backprop_dist_grads(obs, |i, d| {
            d.grad_log_prob(&actions[i])
                .into_iter()
                .map(|g| g * weights[i])
                .collect()
        })
    }
    // ANCHOR_END: grad_weighted_log_prob
}

/// A softmax head's score `(logits z, action a) ↦ ∇_z log softmax(z)_a = e_a − softmax(z)`, the
/// signature of [`crate::exercises::check_softmax_score`].
pub type SoftmaxScoreFn = fn(logits: &[f64], action: usize) -> Vec<f64>;

/// A diagonal-Gaussian head's score `(μ, log σ, a) ↦ [∂_μ log π, ∂_{log σ} log π]` with
/// `∂_μ = (a − μ)/σ²` and `∂_{log σ} = (a − μ)²/σ² − 1`, the signature of
/// [`crate::exercises::check_gaussian_score`].
pub type GaussianScoreFn = fn(mean: &[f64], log_std: &[f64], action: &[f64]) -> Vec<f64>;

/// The score functions `∇_φ log π(a|φ)` of the heads, in the head's parameters φ; `None` is the
/// library's own ([`Categorical::grad_log_prob`], [`DiagGaussian::grad_log_prob`]).
#[derive(Debug, Clone, Copy, Default)]
pub struct HeadScores {
    /// The softmax head's score, from the logits.
    pub softmax: Option<SoftmaxScoreFn>,
    /// The Gaussian head's score, from `μ` and `log σ`.
    pub gaussian: Option<GaussianScoreFn>,
}

impl HeadScores {
    /// True if both are the library's own.
    pub fn is_library(&self) -> bool {
        self.softmax.is_none() && self.gaussian.is_none()
    }
}

impl MlpPolicy {
    /// [`MlpPolicy::grad_weighted_log_prob`] with the head's score from `scores`:
    /// `∇_θ Σ_i w_i log π(a_i|s_i) = Σ_i w_i J_iᵀ score(φ_i, a_i)`, the same backward pass.
    /// With the library's scores it is bitwise [`MlpPolicy::grad_weighted_log_prob`].
    ///
    /// Fails if a score has the wrong length (`n` entries for `n` logits, `2k` for a
    /// `k`-dimensional Gaussian) or an action does not fit the head.
    pub fn grad_weighted_log_prob_with(
        &self,
        obs: &DMatrix<f64>,
        actions: &[Action],
        weights: &[f64],
        scores: &HeadScores,
    ) -> Result<DVector<f64>> {
        if scores.is_library() {
            return Ok(self.grad_weighted_log_prob(obs, actions, weights));
        }
        let mut problem = None;
        let grad = self.backprop_output_grads(&self.net, obs, |i, out, d, g| {
            let score = match (d, &actions[i], scores) {
                (
                    ActionDist::Categorical(_),
                    Action::Discrete(a),
                    HeadScores {
                        softmax: Some(f), ..
                    },
                ) => f(out, *a),
                (
                    ActionDist::Gaussian(g),
                    Action::Continuous(a),
                    HeadScores {
                        gaussian: Some(f), ..
                    },
                ) => f(&g.mean, &g.log_std, a),
                (d, a, _) => d.grad_log_prob(a),
            };
            let len = match d {
                ActionDist::Categorical(c) => c.n(),
                ActionDist::Gaussian(g) => 2 * g.dim(),
            };
            if score.len() != len && problem.is_none() {
                problem = Some(Error::invalid(
                    "score.len()",
                    score.len(),
                    format!("must be {len}, one entry per parameter of the head"),
                ));
            }
            let mut scaled = score.iter().map(|s| s * weights[i]);
            g.fill_with(|| scaled.next().unwrap_or(f64::NAN));
        });
        match problem {
            Some(e) => Err(e),
            None => Ok(grad),
        }
    }
}

fn layer_sizes(input: usize, hidden: &[usize], output: usize) -> Vec<usize> {
    let mut sizes = Vec::with_capacity(hidden.len() + 2);
    sizes.push(input);
    sizes.extend_from_slice(hidden);
    sizes.push(output);
    sizes
}
