//! Benchmarks: wall-clock measurements, run by `rlbook bench` (never by tests, whose timing
//! would be flaky). Each returns the lines of its table; some also write a figure.

use std::path::Path;
use std::time::Instant;

use nalgebra::DMatrix;
use rand::SeedableRng;
use rand_xoshiro::Xoshiro256PlusPlus;

use crate::env::checker::random_action;
use crate::env::{Action, EnvId, Parallelism, VecEnv, VecStep};
use crate::error::{Error, Result};
use crate::nn::{Activation, Mlp};

/// The benchmarks, with what they measure.
pub const BENCHMARKS: &[(&str, &str)] = &[
    ("envs", "environment steps per second under random actions: one env, and a VecEnv of 8 (sequential, parallel, and as it chooses by itself)"),
    ("robots", "rapier robots: steps per second under random actions, one env and a VecEnv of 8 (sequential, parallel, and as it chooses by itself)"),
    ("mlp", "MLP forward + backward throughput (samples per second)"),
    ("npg_solve", "natural-gradient direction: explicit Cholesky solve vs 10 CG iterations as d grows (writes bench_npg_solve.svg)"),
    ("ppo", "end-to-end PPO: CartPole-v1 with CleanRL's configuration (500k steps) and Pendulum-v1 (100k steps), networks in f64 and in f32, 5 seeds each and their median"),
];

/// Runs one benchmark (or all) and returns the lines to print.
pub fn run(name: Option<&str>, out_dir: &Path) -> Result<Vec<String>> {
    if let Some(n) = name {
        if !BENCHMARKS.iter().any(|(b, _)| *b == n) {
            let names: Vec<&str> = BENCHMARKS.iter().map(|(b, _)| *b).collect();
            return Err(Error::invalid(
                "benchmark",
                n,
                format!("must be one of {}", names.join(", ")),
            ));
        }
    }
    let mut lines = vec![load_average()];
    for (bench, about) in BENCHMARKS
        .iter()
        .filter(|(b, _)| name.is_none_or(|n| n == *b))
    {
        lines.push(format!("## {bench}: {about}"));
        lines.extend(match *bench {
            "envs" => env_steps()?,
            "robots" => robot_steps()?,
            "mlp" => mlp_throughput()?,
            "npg_solve" => npg_solve(out_dir)?,
            "ppo" => ppo_end_to_end()?,
            other => unreachable!("benchmark {other} is listed but has no runner"),
        });
    }
    lines.push(load_average());
    Ok(lines)
}

/// The machine's load average as `/proc/loadavg` gives it (Linux), printed before and after the
/// measurements: on a shared machine it says how far to trust the absolute numbers.
fn load_average() -> String {
    match std::fs::read_to_string("/proc/loadavg") {
        Ok(s) => {
            let fields: Vec<&str> = s.split_whitespace().take(3).collect();
            format!("load average (1, 5, 15 min): {}", fields.join(", "))
        }
        Err(_) => "load average: not available on this system".to_string(),
    }
}

/// 4096 random actions for `space`, drawn beforehand so that only the env is timed.
fn random_actions(space: &crate::env::Space) -> Vec<Action> {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(0);
    (0..4096).map(|_| random_action(space, &mut rng)).collect()
}

/// How many times each rate is measured; the tables report the median, so that a burst of
/// other work on a shared machine moves one repeat, not the figure.
const REPEATS: usize = 5;

/// The median of [`REPEATS`] measurements of `rate`.
fn median_rate(mut rate: impl FnMut() -> Result<f64>) -> Result<f64> {
    let mut rates = (0..REPEATS).map(|_| rate()).collect::<Result<Vec<f64>>>()?;
    rates.sort_by(f64::total_cmp);
    Ok(rates[REPEATS / 2])
}

/// Steps per second of env `id` alone under random actions, over `n` steps (resets included;
/// median of [`REPEATS`]).
fn single_env_rate(id: EnvId, n: usize) -> Result<f64> {
    let mut env = id.make();
    let actions = random_actions(&env.action_space());
    let mut obs = env.reset(Some(0));
    median_rate(|| {
        let start = Instant::now();
        for t in 0..n {
            let out = env.step_into(&actions[t % actions.len()], &mut obs)?;
            if out.done() {
                env.reset_into(None, &mut obs);
            }
        }
        Ok(n as f64 / start.elapsed().as_secs_f64())
    })
}

/// The width of the vectorized envs the tables measure.
const WIDTH: usize = 8;

/// Env steps per second (summed over the copies, auto-resets included) of a [`VecEnv`] of
/// [`WIDTH`] copies of `id` over `rounds` vectorized steps, stepped as `parallelism` says with
/// the allocation-free [`VecEnv::step_into`] (median of [`REPEATS`]). Also returns whether the
/// copies ran in parallel.
fn vec_env_rate(id: EnvId, parallelism: Parallelism, rounds: usize) -> Result<(f64, bool)> {
    let mut envs = VecEnv::new(|| Ok(id.make()), WIDTH, 0)?;
    envs.set_parallelism(parallelism);
    let actions = random_actions(&envs.action_space());
    let batches: Vec<&[Action]> = actions.chunks(WIDTH).collect();
    let mut out = VecStep::default();
    let rate = median_rate(|| {
        let start = Instant::now();
        for r in 0..rounds {
            envs.step_into(batches[r % batches.len()], &mut out)?;
            std::hint::black_box(&out);
        }
        Ok((rounds * WIDTH) as f64 / start.elapsed().as_secs_f64())
    })?;
    Ok((rate, envs.steps_in_parallel()))
}

/// The table of [`single_env_rate`] and [`vec_env_rate`] (sequential, parallel, and
/// [`Parallelism::Auto`] with what it chose) for the envs `picks` picks.
fn rate_table(
    header: &str,
    picks: impl Fn(EnvId) -> bool,
    (single_steps, vec_rounds): (usize, usize),
) -> Result<Vec<String>> {
    let mut lines = vec![
        format!("| {header} | one env, one core (steps/s) | VecEnv × {WIDTH}, sequential (steps/s) | VecEnv × {WIDTH}, parallel (steps/s) | VecEnv × {WIDTH}, auto (steps/s) | auto steps | sequential ÷ one env |"),
        "|---|---:|---:|---:|---:|---|---:|".to_string(),
    ];
    for id in EnvId::ALL.into_iter().filter(|&id| picks(id)) {
        let single = single_env_rate(id, single_steps)?;
        let (sequential, _) = vec_env_rate(id, Parallelism::Sequential, vec_rounds)?;
        let (parallel, _) = vec_env_rate(id, Parallelism::Parallel, vec_rounds)?;
        let (auto, auto_parallel) = vec_env_rate(id, Parallelism::Auto, vec_rounds)?;
        let chose = if auto_parallel {
            "parallel"
        } else {
            "sequential"
        };
        lines.push(format!(
            "| {id} | {single:.2e} | {sequential:.2e} | {parallel:.2e} | {auto:.2e} | {chose} | {:.2} |",
            sequential / single
        ));
    }
    Ok(lines)
}

/// Steps per second of every registered env except the robots (see [`robot_steps`]): one env on
/// one core, and a [`VecEnv`] of 8 copies stepped together (same-step auto-reset),
/// sequentially, in parallel, and as [`Parallelism::Auto`] chooses.
pub fn env_steps() -> Result<Vec<String>> {
    rate_table("env", |id| !id.is_robot(), (2_000_000, 50_000))
}

/// The same measurements for every rapier robot.
pub fn robot_steps() -> Result<Vec<String>> {
    rate_table("robot", EnvId::is_robot, (200_000, 25_000))
}

/// Forward + backward of a 4-64-64-2 tanh MLP on batches of 512 (median of 5 repeats).
pub fn mlp_throughput() -> Result<Vec<String>> {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(0);
    let net = Mlp::new(
        &[4, 64, 64, 2],
        Activation::Tanh,
        Activation::Identity,
        1.0,
        &mut rng,
    )?;
    let x = DMatrix::from_fn(4, 512, |i, j| ((i * 7 + j) % 13) as f64 / 13.0 - 0.5);
    let dy = DMatrix::from_element(2, 512, 0.1);
    let reps = 400;
    let rate = median_rate(|| {
        let start = Instant::now();
        for _ in 0..reps {
            let cache = net.forward_cached(&x);
            std::hint::black_box(net.backward(&cache, &dy));
        }
        Ok((reps * 512) as f64 / start.elapsed().as_secs_f64())
    })?;
    Ok(vec![format!(
        "MLP 4-64-64-2 tanh, batch 512: {rate:.3e} samples/s forward+backward (median of {REPEATS})"
    )])
}

/// The explicit solve against conjugate gradient, with the figure.
pub fn npg_solve(out_dir: &Path) -> Result<Vec<String>> {
    let timings = crate::experiments::ch03::solve_timings(&[2, 4, 8, 16, 24, 32, 48])?;
    let mut lines = vec![
        "| parameters d | explicit solve (s) | 10 CG iterations (s) | ratio | relative gap |"
            .to_string(),
        "|---:|---:|---:|---:|---:|".to_string(),
    ];
    for t in &timings {
        lines.push(format!(
            "| {} | {:.4} | {:.4} | {:.1} | {:.1e} |",
            t.d,
            t.explicit_s,
            t.cg_s,
            t.explicit_s / t.cg_s,
            t.relative_gap
        ));
    }
    let path = out_dir.join("bench_npg_solve.svg");
    crate::experiments::ch03::solve_timing_figure(&timings)?.save(&path)?;
    lines.push(format!("wrote {}", path.display()));
    Ok(lines)
}

/// PPO end to end: wall time, steps per second and final return (mean of the last 5 updates'
/// finished episodes) per seed, for CartPole-v1 (CleanRL's configuration, 500k steps) and
/// Pendulum-v1 (rl-zoo's settings, 100k steps), with the networks in `f64` (the default) and in
/// `f32`, and for each task and precision the median over the seeds.
pub fn ppo_end_to_end() -> Result<Vec<String>> {
    use crate::nn::Precision;
    use crate::pg::ppo::{train, PpoConfig};
    use crate::stats::median;
    let mut lines = vec![
        "| task | precision | seed | wall (s) | steps/s | final return |".to_string(),
        "|---|---|---:|---:|---:|---:|".to_string(),
    ];
    let tasks = [
        ("CartPole-v1, 500k steps", PpoConfig::default()),
        ("Pendulum-v1, 100k steps", PpoConfig::pendulum()),
    ];
    for ((task, base), precision) in tasks.iter().flat_map(|t| Precision::ALL.map(|p| (t, p))) {
        let (mut walls, mut rates, mut returns) = (Vec::new(), Vec::new(), Vec::new());
        for seed in 1..=5 {
            let config = PpoConfig {
                seed,
                precision,
                ..base.clone()
            };
            let start = Instant::now();
            let run = train(&config, &mut |_| {})?;
            let wall = start.elapsed().as_secs_f64();
            let final_return = run.final_return();
            let steps = run.logs.last().map_or(0, |l| l.env_steps);
            let rate = steps as f64 / wall;
            lines.push(format!(
                "| {task} | {precision} | {seed} | {wall:.2} | {rate:.3e} | {final_return:.1} |"
            ));
            walls.push(wall);
            rates.push(rate);
            returns.push(final_return);
        }
        lines.push(format!(
            "| {task} | {precision} | median | {:.2} | {:.3e} | {:.1} |",
            median(&walls),
            median(&rates),
            median(&returns)
        ));
    }
    Ok(lines)
}
