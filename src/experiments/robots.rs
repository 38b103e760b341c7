//! The simulated robots' learned results: PPO and TRPO trained on each rapier robot over three
//! seeds, each final policy scored against a target stated before the runs, with a learning-curve
//! figure, a results table and an animation per robot.
//!
//! Every run is seeded; the seeds run in parallel and nothing depends on the thread count, so
//! `rlbook figures robot_hopper` makes the same bits each time. One training run of the table is
//! one command, printed in the table (e.g. `rlbook train ppo --env robot-hopper --seed 2`).

use rand::{RngExt, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;
use rayon::prelude::*;

use crate::env::robots::RapierReacher;
use crate::env::{self, Env};
use crate::error::{Error, Result};
use crate::pg::ppo::{self, PpoConfig, TrainedPolicy};
use crate::pg::reinforce::{Reinforce, ReinforceConfig};
use crate::plot::{learning_curves, Curve, Figure};
use crate::presets;
use crate::rollout::{evaluate_actor, Evaluation};
use crate::stats::{mean, mean_opt};

/// The training seeds of every robot and algorithm.
pub const SEEDS: [u64; 3] = [1, 2, 3];

/// Evaluation episodes per trained policy (deterministic actions, resets seeded from
/// [`EVAL_SEED`]), and the random policy's episodes for the reacher's reference distance.
pub const EVAL_EPISODES: usize = 20;

/// Seed of the first evaluation episode: far from the training seeds' reset streams.
pub const EVAL_SEED: u64 = 10_000;

/// What a robot's trained policy must achieve, measured over [`EVAL_EPISODES`] episodes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Target {
    /// Mean return at least this (cart-pole: balanced for the whole 500-step episode is 500).
    MeanReturn(f64),
    /// The pendulum ends the episode upright: `|θ| ≤` this many radians at the last step in
    /// every episode, i.e. it swung up and held.
    EndsUpright(f64),
    /// The acrobot's tip reaches the goal height in every episode, within this many steps on
    /// average (the limit is 500).
    ReachesGoal(f64),
    /// The reacher's final fingertip–target distance is at most this fraction of the random
    /// policy's.
    FinalDistanceBelow(f64),
    /// The hopper stays healthy for at least this fraction of the 1000-step episode on average,
    /// and ends ahead of where it started.
    StaysUp(f64),
}

impl Target {
    /// The target in words, for the table and the book.
    pub fn describe(&self) -> String {
        match self {
            Target::MeanReturn(r) => format!("mean return ≥ {r}"),
            Target::EndsUpright(a) => format!("|θ| ≤ {a} rad at the last step of every episode"),
            Target::ReachesGoal(n) => {
                format!("reaches the goal height in every episode, in ≤ {n} steps on average")
            }
            Target::FinalDistanceBelow(f) => {
                format!("final distance ≤ {f} × the random policy's")
            }
            Target::StaysUp(f) => format!(
                "healthy for ≥ {:.0}% of the episode on average, and moves forward",
                f * 100.0
            ),
        }
    }
}

/// One robot of the chapter: its env, the settings of both learners, and its target.
#[derive(Debug, Clone)]
pub struct RobotTask {
    /// The short env name (`robot-hopper`).
    pub env: &'static str,
    /// PPO's settings (what `rlbook train ppo --env NAME` uses).
    pub ppo: PpoConfig,
    /// TRPO's settings.
    pub trpo: ReinforceConfig,
    /// What the final policies must achieve.
    pub target: Target,
}

// ANCHOR: robot_tasks
/// The robots, in the chapter's order, each with its targets and both learners' presets:
/// [`presets::ppo`] (what `rlbook train ppo --env NAME` uses) and [`presets::trpo`] (what
/// `rlbook train trpo --env NAME` uses: chapter 3's TRPO with GAE(0.97) advantages, a step
/// budget and as many episodes per batch as the task needs).
pub fn tasks() -> Vec<RobotTask> {
    let task = |env: &'static str, target: Target| RobotTask {
        env,
        ppo: presets::ppo(env),
        trpo: presets::trpo(env),
        target,
    };
    vec![
        task("robot-cartpole", Target::MeanReturn(475.0)),
        task("robot-pendulum", Target::EndsUpright(0.2)),
        task("robot-acrobot", Target::ReachesGoal(150.0)),
        task("robot-reacher", Target::FinalDistanceBelow(0.25)),
        task("robot-hopper", Target::StaysUp(0.5)),
    ]
}
// ANCHOR_END: robot_tasks

/// The task of the robot named `env` (its short name or its id).
pub fn task(env: &str) -> Result<RobotTask> {
    let all = tasks();
    let names: Vec<&str> = all.iter().map(|t| t.env).collect();
    let names = names.join(", ");
    let id = env::make(env).map(|e| e.id().to_string()).ok();
    all.into_iter()
        .find(|t| t.env == env || id.as_deref() == env::make(t.env).ok().as_ref().map(|e| e.id()))
        .ok_or_else(|| Error::invalid("robot", env, format!("must be one of {names}")))
}

/// One trained policy and how it did.
#[derive(Debug, Clone)]
pub struct TrainedRun {
    /// `ppo` or `trpo`.
    pub algorithm: &'static str,
    /// The training seed.
    pub seed: u64,
    /// `(environment steps, mean episode return)` per update.
    pub curve: (Vec<f64>, Vec<f64>),
    /// The final policy.
    pub policy: TrainedPolicy,
    /// Its deterministic evaluation.
    pub eval: Evaluation,
    /// The task's measure on the evaluation (see [`Score`]).
    pub score: Score,
}

/// A final policy's evaluation, in the task's own terms.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Score {
    /// Mean return over the evaluation episodes.
    pub mean_return: f64,
    /// Mean episode length.
    pub mean_length: f64,
    /// The task's measure: the fraction of full-length episodes (cart-pole), the largest final |θ| (pendulum), the
    /// success rate (acrobot), the mean final distance (reacher), the mean forward distance in
    /// metres (hopper).
    pub measure: f64,
    /// Whether the target holds.
    pub met: bool,
}

/// Trains PPO with the task's settings (seed replaced) and evaluates its final policy.
pub fn train_ppo(task: &RobotTask, seed: u64) -> Result<TrainedRun> {
    let run = ppo::train(
        &PpoConfig {
            seed,
            ..task.ppo.clone()
        },
        &mut |_| {},
    )?;
    finish(task, "ppo", seed, run.curve(), run.trained_policy())
}

/// Trains TRPO with the task's settings (seed replaced) and evaluates its final policy.
pub fn train_trpo(task: &RobotTask, seed: u64) -> Result<TrainedRun> {
    let mut agent = Reinforce::new(&ReinforceConfig {
        seed,
        ..task.trpo.clone()
    })?;
    while !agent.is_done() {
        agent.update()?;
    }
    let logs = &agent.state.logs;
    let curve = (
        logs.iter().map(|l| l.env_steps as f64).collect(),
        logs.iter().map(|l| l.mean_return).collect(),
    );
    let policy = TrainedPolicy {
        env: task.env.to_string(),
        policy: agent.state.policy.clone(),
        obs_norm: None,
    };
    finish(task, "trpo", seed, curve, policy)
}

fn finish(
    task: &RobotTask,
    algorithm: &'static str,
    seed: u64,
    curve: (Vec<f64>, Vec<f64>),
    policy: TrainedPolicy,
) -> Result<TrainedRun> {
    let mut env = env::make(task.env)?;
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(EVAL_SEED);
    let eval = policy.evaluate(env.as_mut(), EVAL_EPISODES, EVAL_SEED, true, &mut rng)?;
    let score = score(task, &eval)?;
    Ok(TrainedRun {
        algorithm,
        seed,
        curve,
        policy,
        eval,
        score,
    })
}

// ANCHOR: robot_score
/// Scores an evaluation against the task's target.
pub fn score(task: &RobotTask, eval: &Evaluation) -> Result<Score> {
    let n = eval.returns.len() as f64;
    let mean_return = mean(&eval.returns);
    let lengths: Vec<f64> = eval.lengths.iter().map(|&l| l as f64).collect();
    let mean_length = mean(&lengths);
    let (measure, met) = match task.target {
        Target::MeanReturn(r) => {
            let limit = env::make(task.env)?
                .max_episode_steps()
                .unwrap_or(usize::MAX);
            let full = eval.lengths.iter().filter(|&&l| l == limit).count() as f64;
            (full / n, mean_return >= r)
        }
        Target::EndsUpright(limit) => {
            // The state is [θ, θ̇] with θ = 0 upright; wrap θ to (−π, π].
            let worst = eval
                .final_states
                .iter()
                .map(|s| wrap_angle(s[0]).abs())
                .fold(0.0, f64::max);
            (worst, worst <= limit)
        }
        Target::ReachesGoal(steps) => {
            let limit = env::make(task.env)?
                .max_episode_steps()
                .unwrap_or(usize::MAX);
            let reached = eval.lengths.iter().filter(|&&l| l < limit).count() as f64;
            (reached / n, reached == n && mean_length <= steps)
        }
        Target::FinalDistanceBelow(fraction) => {
            let distance = mean_final_distance(&eval.final_states)?;
            let random = random_reacher_distance()?;
            (distance, distance <= fraction * random)
        }
        Target::StaysUp(fraction) => {
            let limit = env::make(task.env)?.max_episode_steps().unwrap_or(1) as f64;
            // The state starts with the torso's x, which every reset puts within ±5 mm of 0.
            let forward = mean(&eval.final_states.iter().map(|s| s[0]).collect::<Vec<_>>());
            (forward, mean_length >= fraction * limit && forward > 0.0)
        }
    };
    Ok(Score {
        mean_return,
        mean_length,
        measure,
        met,
    })
}
// ANCHOR_END: robot_score

fn wrap_angle(theta: f64) -> f64 {
    let two_pi = std::f64::consts::TAU;
    let t = (theta + std::f64::consts::PI).rem_euclid(two_pi) - std::f64::consts::PI;
    if t <= -std::f64::consts::PI {
        t + two_pi
    } else {
        t
    }
}

/// The mean fingertip–target distance at the end of the reacher's episodes whose final states
/// these are.
pub fn mean_final_distance(final_states: &[Vec<f64>]) -> Result<f64> {
    let mut arm = RapierReacher::new();
    let distances = final_states
        .iter()
        .map(|s| {
            arm.set_state(s)?;
            let (tip, target) = (arm.fingertip(), arm.target());
            Ok((tip[0] - target[0]).hypot(tip[1] - target[1]))
        })
        .collect::<Result<Vec<f64>>>()?;
    Ok(mean(&distances))
}

/// The reacher's mean final distance under uniformly random actions over the evaluation
/// episodes: the reference its target is stated against.
pub fn random_reacher_distance() -> Result<f64> {
    let mut env = env::make("robot-reacher")?;
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(EVAL_SEED);
    // Each torque uniform on [−1, 1]: the action's log-density is −log 4.
    let mut random = |_: &[f64]| {
        let torques = vec![rng.random_range(-1.0..=1.0), rng.random_range(-1.0..=1.0)];
        (env::Action::Continuous(torques), -(4.0f64).ln())
    };
    let eval = evaluate_actor(env.as_mut(), &mut random, EVAL_EPISODES, EVAL_SEED)?;
    mean_final_distance(&eval.final_states)
}

/// Every run of one robot: both algorithms × [`SEEDS`], in parallel.
pub fn train_all(task: &RobotTask) -> Result<Vec<TrainedRun>> {
    let jobs: Vec<(&str, u64)> = ["ppo", "trpo"]
        .iter()
        .flat_map(|a| SEEDS.iter().map(move |&s| (*a, s)))
        .collect();
    jobs.par_iter()
        .map(|&(algorithm, seed)| {
            if algorithm == "ppo" {
                train_ppo(task, seed)
            } else {
                train_trpo(task, seed)
            }
        })
        .collect()
}

/// The learning curves of both algorithms on one robot, mean ± standard error over the seeds, on
/// environment steps.
pub fn curves_figure(task: &RobotTask, runs: &[TrainedRun]) -> Result<Figure> {
    let curves = ["ppo", "trpo"]
        .iter()
        .map(|a| {
            let per_seed: Vec<(Vec<f64>, Vec<f64>)> = runs
                .iter()
                .filter(|r| r.algorithm == *a)
                .map(|r| r.curve.clone())
                .collect();
            Curve::resampled(a.to_uppercase(), &per_seed, 100)
        })
        .collect::<Result<Vec<_>>>()?;
    learning_curves(
        &format!("PPO vs TRPO on {}", task.env),
        "environment steps",
        "mean episode return",
        &curves,
    )
}

/// A markdown table of every run: the command that reproduces it, its final training return,
/// the evaluation and whether the target holds.
pub fn results_table(task: &RobotTask, runs: &[TrainedRun]) -> String {
    let measure = match task.target {
        Target::MeanReturn(_) => "full episodes",
        Target::EndsUpright(_) => "largest final \\|θ\\| (rad)",
        Target::ReachesGoal(_) => "goal reached",
        Target::FinalDistanceBelow(_) => "mean final distance (m)",
        Target::StaysUp(_) => "mean forward distance (m)",
    };
    let mut t = format!(
        "Target: {}. Each row is one run of `rlbook train ALGORITHM --env {} --seed SEED`, \
         evaluated over {EVAL_EPISODES} episodes with the most likely action.\n\n| algorithm | seed | env steps | final training return | eval return | eval length | {measure} | target met |\n|---|---:|---:|---:|---:|---:|---:|:---:|\n",
        task.target.describe(),
        task.env
    );
    for r in runs {
        let steps = r.curve.0.last().copied().unwrap_or(0.0);
        let train_final = final_mean(&r.curve.1);
        t.push_str(&format!(
            "| {} | {} | {steps:.0} | {train_final:.1} | {:.1} | {:.1} | {:.3} | {} |\n",
            r.algorithm.to_uppercase(),
            r.seed,
            r.score.mean_return,
            r.score.mean_length,
            r.score.measure,
            if r.score.met { "yes" } else { "no" },
        ));
    }
    if let Target::FinalDistanceBelow(_) = task.target {
        if let Ok(d) = random_reacher_distance() {
            t.push_str(&format!(
                "\nThe random policy's mean final distance over the same {EVAL_EPISODES} episodes: {d:.3} m.\n"
            ));
        }
    }
    t
}

/// The mean of the last five finite values: a run's final training return.
fn final_mean(ys: &[f64]) -> f64 {
    let last: Vec<f64> = ys
        .iter()
        .rev()
        .filter(|y| y.is_finite())
        .take(5)
        .copied()
        .collect();
    mean_opt(&last).unwrap_or(0.0)
}
