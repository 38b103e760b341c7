//! The book's experiments, one module per chapter. Each chapter's functions return their data
//! and their [`crate::plot::Figure`], so the same code drives the chapter test (small budget),
//! the book figure, the notebook cell and the CLI; each chapter's `make_*` functions write one
//! book figure's files at the book's budget. This module is the registry of those figures
//! ([`FIGURES`]) and [`make_figures`], which `rlbook figures` runs.

pub mod ch01;
pub mod ch02;
pub mod ch03;
pub mod ch04;
pub mod ch05;
pub mod ch06;
pub mod ch07;
pub mod ch07_linear;
pub mod common;
pub mod diagrams;
pub mod exact_claims;
pub mod frontiers;
pub mod robot_figures;
pub mod robots;

use std::path::{Path, PathBuf};

use rayon::prelude::*;

use crate::error::{Error, Result};

/// A figure generator: writes its files into the folder and returns their paths.
type Generator = fn(&Path) -> Result<Vec<PathBuf>>;

/// How long a figure takes to regenerate, which decides whether CI remakes it on every run.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Cost {
    /// Seconds to a minute or two on two cores: CI regenerates it and compares the bits.
    Light,
    /// Many long training runs (minutes to tens of minutes): made by `rlbook figures NAME` or
    /// `rlbook figures --cost heavy`, committed, and not remade by every CI run.
    Heavy,
}

/// One book figure: its name, what it shows, its cost and its generator.
pub struct FigureSpec {
    /// The name `rlbook figures NAME` takes; the files it writes start with it.
    pub name: &'static str,
    /// One line on what it shows.
    pub about: &'static str,
    /// Whether CI remakes it.
    pub cost: Cost,
    /// Writes its files into the folder.
    pub make: Generator,
}

/// The figures `rlbook figures` knows, in book order.
pub const FIGURES: &[FigureSpec] = &[
    FigureSpec {
        name: "reinforce_cartpole",
        about: "Ch. 1: REINFORCE learning curve on CartPole-v1, mean ± s.e. over 5 seeds, and its per-seed table",
        cost: Cost::Light,
        make: ch01::make_reinforce_cartpole,
    },
    FigureSpec {
        name: "variance_finite_mdp",
        about: "Ch. 2: bias and variance of every estimator against the exact gradient on a finite MDP (and with rewards shifted by 10)",
        cost: Cost::Light,
        make: ch02::make_variance_finite_mdp,
    },
    FigureSpec {
        name: "variance_cartpole",
        about: "Ch. 2: variance of every estimator on CartPole-v1 at a fixed policy",
        cost: Cost::Light,
        make: ch02::make_variance_cartpole,
    },
    FigureSpec {
        name: "short_corridor",
        about: "Ch. 2: Sutton & Barto's short corridor: the exact value curve, Figures 13.1 and 13.2 from 100 runs × 1000 episodes",
        cost: Cost::Light,
        make: ch02::make_short_corridor,
    },
    FigureSpec {
        name: "cartpole_estimators",
        about: "Ch. 2: total return vs reward-to-go vs learned baseline on CartPole-v1, 5 seeds, equal step budget",
        cost: Cost::Light,
        make: ch02::make_cartpole_estimators,
    },
    FigureSpec {
        name: "npg_covariance",
        about: "Ch. 3: vanilla vs natural steps under a reparameterization θ = Aφ, and a table of the trials",
        cost: Cost::Light,
        make: ch03::make_npg_covariance,
    },
    FigureSpec {
        name: "methods_cartpole",
        about: "Ch. 3: vanilla PG vs NPG vs TRPO on CartPole-v1, 5 seeds, 250k steps, and the final returns",
        cost: Cost::Light,
        make: ch03::make_methods_cartpole,
    },
    FigureSpec {
        name: "methods_pendulum",
        about: "Ch. 3: vanilla PG vs NPG vs TRPO on Pendulum-v1, 5 seeds, 200k steps, and the final returns",
        cost: Cost::Light,
        make: ch03::make_methods_pendulum,
    },
    FigureSpec {
        name: "gae_lambda",
        about: "Ch. 4: bias and variance of the GAE(γ, λ) policy gradient across λ on a finite MDP, exact and imperfect critic",
        cost: Cost::Light,
        make: ch04::make_gae_lambda,
    },
    FigureSpec {
        name: "ppo_ablation_cartpole",
        about: "Ch. 4: PPO's code-level details flipped one at a time on CartPole-v1 (CleanRL's configuration, 500k steps), 5 seeds",
        cost: Cost::Heavy,
        make: ch04::make_ppo_ablation_cartpole,
    },
    FigureSpec {
        name: "ppo_ablation_pendulum",
        about: "Ch. 4: PPO's code-level details flipped one at a time on Pendulum-v1 (rl-zoo settings, 100k steps), 5 seeds",
        cost: Cost::Heavy,
        make: ch04::make_ppo_ablation_pendulum,
    },
    FigureSpec {
        name: "ppo_lambda_pendulum",
        about: "Ch. 4: GAE in training: PPO on Pendulum-v1 (rl-zoo settings, 100k steps) for λ ∈ {0, 0.5, 0.9, 0.95, 1}, 5 seeds, curves ± s.e. and final returns",
        cost: Cost::Heavy,
        make: ch04::training::make_ppo_lambda_pendulum,
    },
    FigureSpec {
        name: "ppo_kl_penalty",
        about: "Ch. 4: PPO's clipped vs adaptive-KL objective on the same 5 seeds, Pendulum-v1 and CartPole-v1: curves, final returns, the measured KL and β per update",
        cost: Cost::Heavy,
        make: ch04::training::make_ppo_kl_penalty,
    },
    FigureSpec {
        name: "dyna_maze",
        about: "Ch. 5: Dyna-Q with 0, 5, 50 planning steps on the Dyna maze, steps per episode, 30 runs × 50 episodes (S&B Figure 8.2), and the table of episodes",
        cost: Cost::Light,
        make: ch05::make_dyna_maze,
    },
    FigureSpec {
        name: "dyna_blocking",
        about: "Ch. 5: Dyna-Q vs Dyna-Q+ on the blocking maze, cumulative reward over 3000 steps, 30 runs (S&B Figure 8.4)",
        cost: Cost::Light,
        make: ch05::make_dyna_blocking,
    },
    FigureSpec {
        name: "dyna_shortcut",
        about: "Ch. 5: Dyna-Q vs Dyna-Q+ on the shortcut maze, cumulative reward over 6000 steps, 30 runs (S&B Figure 8.5)",
        cost: Cost::Light,
        make: ch05::make_dyna_shortcut,
    },
    FigureSpec {
        name: "robot_cartpole",
        about: "Robots: PPO vs TRPO on the rapier cart-pole, 3 seeds, the evaluation table and an animation of PPO's policy",
        cost: Cost::Heavy,
        make: robot_figures::make_robot_cartpole,
    },
    FigureSpec {
        name: "robot_pendulum",
        about: "Robots: PPO vs TRPO on the rapier pendulum swing-up, 3 seeds, the evaluation table and an animation of PPO's policy",
        cost: Cost::Heavy,
        make: robot_figures::make_robot_pendulum,
    },
    FigureSpec {
        name: "robot_acrobot",
        about: "Robots: PPO vs TRPO on the rapier acrobot, 3 seeds, the evaluation table and an animation of PPO's policy",
        cost: Cost::Heavy,
        make: robot_figures::make_robot_acrobot,
    },
    FigureSpec {
        name: "robot_reacher",
        about: "Robots: PPO vs TRPO on the rapier reacher, 3 seeds, the evaluation table and an animation of PPO's policy",
        cost: Cost::Heavy,
        make: robot_figures::make_robot_reacher,
    },
    FigureSpec {
        name: "robot_hopper",
        about: "Robots: PPO vs TRPO on the rapier hopper, 3 seeds, the evaluation table and an animation of PPO's policy",
        cost: Cost::Heavy,
        make: robot_figures::make_robot_hopper,
    },
    FigureSpec {
        name: "vaml_chain",
        about: "Ch. 6: MLE vs VAML vs IterVAML on our 20-state chain, tabular (matched) and aggregated (mismatched) models, value error and greedy return across sample sizes, 30 trials, and the table",
        cost: Cost::Light,
        make: ch06::make_vaml_chain,
    },
    FigureSpec {
        name: "vaml_gaussian",
        about: "Ch. 6: MLE vs VAML vs IterVAML on our linear system where 2 of D dimensions matter, Gaussian model with per-dimension (matched) or shared (mismatched) gain, value error across n and D, 30 trials, and the table",
        cost: Cost::Light,
        make: ch06::make_vaml_gaussian,
    },
    FigureSpec {
        name: "paml_closed_loop",
        about: "Ch. 7: closed loop with exact gradients on our 20-state chain: true J of the policy over model-fit + PG-step iterations, MLE vs PAML vs the true model, tabular and aggregated classes, 10 initial policies, and the table",
        cost: Cost::Light,
        make: ch07::make_paml_closed_loop,
    },
    FigureSpec {
        name: "daml_comparison",
        about: "Ch. 7: MLE vs VAML vs IterVAML vs PAML on our 20-state chain (aggregated class): true J of each method's policy, value-based planners greedy, PG planners over iterations, and the table for both classes",
        cost: Cost::Light,
        make: ch07::make_daml_comparison,
    },
    FigureSpec {
        name: "dyna_pendulum",
        about: "Ch. 5: Dyna (TRPO planning in a linear, an MLP, the true model) vs model-free TRPO at equal real steps on Pendulum-v1 (10k) and RapierPendulum-v0 (20k), 5 seeds",
        cost: Cost::Heavy,
        make: ch05::make_dyna_pendulum,
    },
    FigureSpec {
        name: "dyna_mismatch",
        about: "Ch. 5: distribution mismatch of the learned pendulum models: k-step error vs k, and (θ, θ̇) after 1, 5, 20 model steps vs the true env",
        cost: Cost::Light,
        make: ch05::make_dyna_mismatch,
    },
    FigureSpec {
        name: "paml_linear",
        about: "Ch. 7: MLE vs PAML on our rotating linear system (2 of 10 dimensions matter), REINFORCE planning in the model, exact true return per round, 8 seeds, and the table with one-step MSEs",
        cost: Cost::Light,
        make: ch07_linear::make_paml_linear,
    },
    FigureSpec {
        name: "pg_not_gradient",
        about: "Frontiers: the direction without γᵗ against the exact ∇J on random episodic MDPs: the angle across γ (50 instances), and its non-zero circulation (not the gradient of any function)",
        cost: Cost::Light,
        make: frontiers::make_pg_not_gradient,
    },
    FigureSpec {
        name: "importance_ratio_horizon",
        about: "Ch. 3: exact variance of the trajectory importance ratio Π π′/π against the horizon on a 6-state MDP, three policy pairs, and the table up to T = 500",
        cost: Cost::Light,
        make: exact_claims::make_importance_ratio_horizon,
    },
    FigureSpec {
        name: "trpo_bound_exact",
        about: "Ch. 3: the performance-difference lemma, TRPO's surrogate and its lower bounds (max KL and max TV²) computed exactly along a segment of policies on a finite MDP",
        cost: Cost::Light,
        make: exact_claims::make_trpo_bound_exact,
    },
    FigureSpec {
        name: "npg_overshoot",
        about: "Ch. 3: NPG with a fixed step, NPG with a KL-sized step under little damping, and TRPO with the same step and its line search, on CartPole-v1, 5 seeds, 60k steps, and the table of returns and step KLs",
        cost: Cost::Light,
        make: exact_claims::make_npg_overshoot,
    },
    FigureSpec {
        name: "trust_region",
        about: "Ch. 3 diagram: the exact KL = δ contour of a two-parameter Gaussian policy against its Fisher ellipse and the Euclidean ball through the natural step, with each region's best step, and the table",
        cost: Cost::Light,
        make: diagrams::make_trust_region,
    },
    FigureSpec {
        name: "ppo_clip",
        about: "Ch. 4 diagram: PPO's L^CLIP against the probability ratio for Â > 0 and Â < 0, the clip range shaded, next to the unclipped r Â (Schulman et al. Figure 1)",
        cost: Cost::Light,
        make: diagrams::make_ppo_clip,
    },
    FigureSpec {
        name: "dyna_loop",
        about: "Ch. 5 diagram: Dyna's loop of real environment, data, model, planner and policy",
        cost: Cost::Light,
        make: diagrams::make_dyna_loop,
    },
    FigureSpec {
        name: "model_drift",
        about: "Ch. 5 diagram: the linear and MLP pendulum models' 150-step open-loop rollouts against the real Pendulum-v1 from the same start under the same actions, and the table of errors",
        cost: Cost::Light,
        make: diagrams::make_model_drift,
    },
];

/// Which figures [`make_figures`] makes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Selection<'a> {
    /// The one with this name.
    Named(&'a str),
    /// Every figure.
    All,
    /// Every figure of this cost.
    Cost(Cost),
}

/// Regenerates the selected figures into `out_dir`, returning the files written (an SVG per
/// figure, and for some a markdown table of the numbers behind it, which the book includes
/// rather than copies).
pub fn make_figures(selection: Selection, out_dir: &Path) -> Result<Vec<PathBuf>> {
    if let Selection::Named(n) = selection {
        if !FIGURES.iter().any(|f| f.name == n) {
            let names: Vec<&str> = FIGURES.iter().map(|f| f.name).collect();
            return Err(Error::invalid(
                "figure",
                n,
                format!("must be one of {}", names.join(", ")),
            ));
        }
    }
    // The generators are independent and each is deterministic, so they run concurrently (the
    // sequential ones fill the cores the parallel ones leave idle); the files are the same bits.
    let per_figure = FIGURES
        .par_iter()
        .filter(|f| match selection {
            Selection::Named(n) => f.name == n,
            Selection::All => true,
            Selection::Cost(c) => f.cost == c,
        })
        .map(|f| (f.make)(out_dir))
        .collect::<Result<Vec<Vec<PathBuf>>>>()?;
    Ok(per_figure.into_iter().flatten().collect())
}
