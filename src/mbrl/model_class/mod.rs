//! Model classes for decision-aware model learning, each fitted by maximum likelihood and by a
//! value-aware loss (chapter 6).
//!
//! # Finite state spaces: block models
//!
//! A [`BlockClass`] partitions the `N` states into `K` blocks `b(x')` and models the next state as
//! "first a block, then a state of the block uniformly":
//!
//! ```text
//! P̂_q(x'|x,a) = q_{x,a}(b(x')) / |b(x')|,        q_{x,a} ∈ Δ_K (a probability vector over blocks)
//! ```
//!
//! With one state per block (`K = N`, [`BlockClass::tabular`]) this is the unconstrained tabular
//! model; with fewer, larger blocks ([`BlockClass::contiguous`]) it is **state aggregation**, a
//! misspecified class: no `q` can say "from `x` you move to `x + 1`" once `x + 1` shares its block
//! with other states. Everything a finite model needs from the data is the table of transition
//! counts ([`TransitionCounts`]).
//!
//! - **Maximum likelihood** ([`BlockClass::fit_mle`]): the log-likelihood
//!   `Σ_i log q_{X_i,A_i}(b(X'_i)) − log |b(X'_i)|` splits over pairs, so `q̂_{x,a}(k)` is the
//!   fraction of the tries of `(x, a)` that landed in block `k` (for `K = N` this is the
//!   empirical frequency table of chapter 5).
//! - **Feature matching** ([`BlockClass::fit_feature_mean`]): for a feature map `φ: X → R^d`,
//!   minimize `Σ_i ‖φ(X'_i) − E_{P̂}[φ(X') | X_i, A_i]‖²` over `q`. The VAML loss with a linear
//!   value class reduces to this ([`crate::mbrl::vaml`]), and so does the IterVAML loss with
//!   `φ = V_k` ([`crate::mbrl::itervaml`]). The model's feature mean is linear in `q`, so for each
//!   pair this is a least-squares problem over the simplex ([`simplex_least_squares`]).
//!
//! # Continuous state spaces: Gaussian models with a mean linear in features
//!
//! A [`LinearGaussianClass`] models `x' ∈ R^D` as `N(Ψ(x) θ, σ² I)`: the mean is linear in the
//! parameters `θ ∈ R^p` through a `D × p` feature matrix `Ψ(x)` ([`MeanFeatures`]). The shared
//! class (one gain and one offset for every dimension) is misspecified when the dimensions move
//! differently; the per-dimension class is matched for a diagonal linear system. MLE is least
//! squares on every coordinate of `x'`; the value-aware fits are least squares on a linear map
//! `L x'` of it ([`LinearGaussianClass::fit_projected`]).

mod finite;
mod gaussian;

pub use finite::{
    project_to_simplex, simplex_least_squares, BlockClass, BlockModel, TransitionCounts,
};
pub use gaussian::{
    linear_value, ContinuousData, LinearGaussianClass, LinearGaussianModel, MeanFeatures,
};
