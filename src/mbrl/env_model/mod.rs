//! A learned model of a continuous MDP — the "Model Learning: MLE" box of the lecture — and the
//! env that plays it, so that any model-free learner can plan in it (Dyna's imagined samples).
//!
//! The model predicts the change of the observation and the reward from the observation and the
//! (clipped) action:
//!
//! ```text
//! x = [s, a]        y = [s' − s, r]        ŷ = f(x),    ŝ' = s + ŷ[..d],    r̂ = ŷ[d]
//! ```
//!
//! Two model classes, both fitted by least squares, i.e. the maximum-likelihood estimate under
//! the Gaussian model `y ~ N(f(x), σ² I)` with a fixed variance (`−log p = ‖y − f(x)‖²/(2σ²)` +
//! const, so maximising the likelihood is minimising the squared error):
//!
//! - [`LinearModel`]: `f(x) = W [s, a, 1]`, the exact least-squares solution (SVD);
//! - [`MlpModel`]: `f` an MLP ([`crate::nn::Mlp`]) trained by Adam on minibatches of the squared
//!   error of standardised targets (each output divided by its standard deviation over the data —
//!   the Gaussian MLE with a fixed per-output variance `σ_j²` equal to that spread).
//!
//! [`ModelEnv`] turns a model into an [`Env`](crate::env::Env): each episode starts from a state the agent really
//! visited (the lecture's `X̃ ~ ν̃`), runs for a fixed imagined horizon, and takes its reward from
//! the model or from the known reward function ([`RewardSource`]). [`World::True`] puts the true
//! simulator behind the same interface — the "perfect model" that bounds what any learned model
//! can give. [`k_step_errors`] measures how open-loop predictions drift from the truth as the
//! model is iterated (`ρP̂ᵏ` against `ρPᵏ`, the lecture's distribution mismatch).
//!
//! The pieces: [`data`] records real transitions, [`model`] and [`mlp`] are the two model
//! classes and their errors, [`model_env`] plays a model (or the true simulator) as an env.

pub mod data;
pub mod mlp;
pub mod model;
pub mod model_env;

pub use data::{clipped_action, record_transitions, Transitions};
pub use mlp::{MlpModel, MlpModelConfig};
pub use model::{fit_model, k_step_errors, LearnedModel, LinearModel, ModelClass};
pub use model_env::{known_reward, pendulum_reward, ModelEnv, RewardFn, RewardSource, World};
