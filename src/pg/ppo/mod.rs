//! Lecture 1, part 5 — Proximal Policy Optimization (Schulman et al. 2017), written like
//! CleanRL's `ppo.py`: one loop, top to bottom, with the code-level details that matter
//! (Engstrom et al. 2020) each behind a switch so that they can be ablated.
//!
//! TRPO constrains the step by the KL; PPO restricts how far the policy moves directly, through
//! the clipped surrogate
//!
//! ```text
//! L^CLIP(θ) = E[ min( r_t(θ) Â_t, clip(r_t(θ), 1 − ε, 1 + ε) Â_t ) ],   r_t = π_θ(a_t|s_t) / π_old(a_t|s_t)
//! ```
//!
//! which stops rewarding a move once the ratio leaves `[1 − ε, 1 + ε]` in the advantage's
//! direction — so several epochs of minibatch gradient steps on one batch stay safe, with no
//! second-order optimization. The paper's second variant ([`PolicyObjective::AdaptiveKl`])
//! penalizes the move instead, `L^KLPEN(θ) = E[r_t Â_t − β KL(π_old(·|s_t) ‖ π_θ(·|s_t))]`, and
//! doubles or halves β after each update as the measured KL lands above or below its target.
//!
//! The pieces, as Stable-Baselines3 cuts them: [`PpoConfig`] (the settings), [`RolloutBuffer`]
//! (one rollout and its advantages), the losses ([`clipped_loss_and_grad`],
//! [`value_loss_and_grad`], [`minibatch_loss_and_grad`]) and the agent [`Ppo`], whose
//! [`Ppo::update`] is one iteration of CleanRL's loop; [`train`] repeats it.
//! A run can be saved between updates and resumed with bitwise the same result as an
//! uninterrupted one ([`Ppo::save`], [`Ppo::resume`]).

mod agent;
mod buffer;
mod checkpoint;
mod config;
mod loss;
mod run;

pub use agent::{train, Ppo};
pub use buffer::RolloutBuffer;
pub use checkpoint::{load_trained_policy, PpoState};
pub use config::{PolicyObjective, PpoConfig};
pub use loss::{
    clipped_loss_and_grad, kl_penalty_and_grad, minibatch_loss_and_grad,
    minibatch_loss_and_grad_on, surrogate_loss_and_grad, value_loss_and_grad, EpochStats,
    MinibatchStats, PolicyLoss, SampleLosses, ValueLoss,
};
pub use run::{PpoLog, PpoRun, TrainedPolicy};

pub use crate::env::normalize::{RewardScale, RunningNorm};
