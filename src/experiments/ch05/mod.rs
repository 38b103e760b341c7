//! Chapter 5 experiments: Dyna-Q on Sutton & Barto's mazes — Figure 8.2 (planning steps against
//! episodes on the Dyna maze) and Figures 8.4 and 8.5 (Dyna-Q against Dyna-Q+ when the maze
//! changes). Then Dyna with a learned continuous model on the pendulums: TRPO planning in a
//! linear, an MLP or the true model against model-free TRPO at equal real samples, and the
//! distribution mismatch of the learned models (k-step errors, states after k model steps).
//!
//! Run `r` of an experiment is seeded with [`run_seed`]`(seed, r)` whatever the agent, so agents
//! that differ only in `p` share their acting stream (common random numbers), and the runs go in
//! parallel without the thread count changing a bit of the result.

use std::path::{Path, PathBuf};

use rayon::prelude::*;

use crate::env::tabular::GridMaze;
use crate::error::Result;
use crate::exact::{policy_evaluation, uniform_policy};
use crate::experiments::common::{run_seed, save_figure, save_text};
use crate::mbrl::dyna::{DynaConfig, DynaQ, ModelKind};
use crate::plot::{learning_curves, Curve, Figure};
use crate::stats::{mean, mean_se};

mod continuous;

pub use continuous::{
    dyna_pg_compare, dyna_pg_figure, dyna_pg_run, dyna_pg_table, mismatch_error_figure,
    mismatch_states_figure, mismatch_table, model_mismatch, DynaPgRun, Mismatch, StatePoints,
    DYNA_CURVE_EPISODES, DYNA_EVAL_EPISODES, DYNA_METHODS, MISMATCH_EPISODES, MISMATCH_KS,
};
pub(crate) use continuous::{make_dyna_mismatch, make_dyna_pendulum};

/// Figure 8.2's planning steps per real step.
pub const PLANNING_STEPS: [usize; 3] = [0, 5, 50];

/// The episodes the Dyna maze table reports.
pub const TABLE_EPISODES: [usize; 7] = [1, 2, 3, 5, 10, 25, 50];

/// "Near optimal" on the Dyna maze: fewer than 20 steps per episode on average over runs (the
/// shortest path takes 14; ε = 0.1 exploration adds a few).
pub const NEAR_OPTIMAL_STEPS: f64 = 20.0;

/// Sutton & Barto's Figure 8.2 agent with `p` planning steps: `γ = 0.95`, `α = 0.1`, `ε = 0.1`,
/// `Q = 0` at the start, the deterministic last-seen model.
pub fn maze_config(planning_steps: usize) -> DynaConfig {
    DynaConfig {
        planning_steps,
        model: ModelKind::LastSeen,
        ..DynaConfig::default()
    }
}

/// Steps per episode on the Dyna maze: `runs` runs of `episodes` episodes of the agent `config`
/// (its seed replaced by [`run_seed`]`(seed, r)` for run `r`).
pub fn dyna_maze_runs(
    config: &DynaConfig,
    runs: usize,
    episodes: usize,
    seed: u64,
) -> Result<Vec<Vec<usize>>> {
    (0..runs)
        .into_par_iter()
        .map(|r| {
            let mut env = GridMaze::dyna_maze();
            let config = DynaConfig {
                seed: run_seed(seed, r),
                ..config.clone()
            };
            let mut agent = DynaQ::for_env(&config, &env)?;
            (0..episodes)
                .map(|_| Ok(agent.episode(&mut env)?.length))
                .collect()
        })
        .collect()
}

/// The mean over runs of the steps of each episode.
pub fn mean_steps(runs: &[Vec<usize>]) -> Vec<f64> {
    (0..runs[0].len())
        .map(|e| mean(&runs.iter().map(|r| r[e] as f64).collect::<Vec<_>>()))
        .collect()
}

/// The first episode (counted from 1) whose mean is below `threshold`.
pub fn first_episode_below(mean: &[f64], threshold: f64) -> Option<usize> {
    mean.iter().position(|&m| m < threshold).map(|e| e + 1)
}

/// The exact expected length of an episode of the uniform random walk on `maze` (what every
/// agent's first episode is, while `Q` is all zero): the value of the start under reward 1 per
/// step and `γ = 1`, by policy evaluation.
pub fn random_walk_steps(maze: &GridMaze) -> Result<f64> {
    let mut spec = maze.to_finite_mdp(1.0)?.to_spec();
    for row in &mut spec.rewards {
        row.fill(1.0);
    }
    let mdp = crate::env::tabular::FiniteMdp::new(spec)?;
    let v = policy_evaluation(&mdp, &uniform_policy(&mdp))?;
    Ok(v[maze.start()])
}

/// Figure 8.2: steps per episode against episodes, one curve per `p`, from episode 2 (the first,
/// a random walk of several hundred steps for every `p`, would flatten the rest; the table gives
/// it).
pub fn dyna_maze_figure(results: &[(usize, Vec<Vec<usize>>)]) -> Result<Figure> {
    let curves = results
        .iter()
        .map(|(p, runs)| {
            let episodes = runs[0].len();
            Curve::new(
                format!("{p} planning steps"),
                (2..=episodes).map(|e| e as f64).collect(),
                runs.iter()
                    .map(|r| r[1..].iter().map(|&s| s as f64).collect())
                    .collect(),
            )
            // An episode takes at least one step.
            .map(|c| c.bounded(1.0, f64::INFINITY))
        })
        .collect::<Result<Vec<_>>>()?;
    learning_curves(
        "Dyna-Q on the Dyna maze (S&B Figure 8.2)",
        "episode",
        "steps per episode",
        &curves,
    )
}

/// The Dyna maze table: mean steps (± standard error over runs) at the [`TABLE_EPISODES`] and
/// the first episode averaging under [`NEAR_OPTIMAL_STEPS`], per `p`, next to the exact random
/// walk and the shortest path.
pub fn dyna_maze_table(results: &[(usize, Vec<Vec<usize>>)]) -> Result<String> {
    let maze = GridMaze::dyna_maze();
    let runs = results.first().map_or(0, |(_, r)| r.len());
    let mut t = format!(
        "Shortest path: {} steps. Expected length of a random walk (every agent's first episode): \
         {:.1} steps (exact). Mean ± standard error over {runs} runs.\n\n| planning steps p |",
        maze.shortest_path().unwrap_or(0),
        random_walk_steps(&maze)?,
    );
    // The table's columns are the listed episodes the runs reached (all of them for 50 episodes).
    let episodes = results
        .iter()
        .map(|(_, r)| r.first().map_or(0, |run| run.len()))
        .min()
        .unwrap_or(0);
    let shown: Vec<usize> = TABLE_EPISODES
        .iter()
        .copied()
        .filter(|&e| e <= episodes)
        .collect();
    for e in &shown {
        t.push_str(&format!(" episode {e} |"));
    }
    t.push_str(" first episode under 20 steps |\n|---:|");
    t.push_str(&"---:|".repeat(shown.len() + 1));
    t.push('\n');
    for (p, runs) in results {
        t.push_str(&format!("| {p} |"));
        for &e in &shown {
            let steps: Vec<f64> = runs.iter().map(|r| r[e - 1] as f64).collect();
            let (m, se) = mean_se(&steps);
            t.push_str(&format!(" {m:.1} ± {se:.1} |"));
        }
        let first = first_episode_below(&mean_steps(runs), NEAR_OPTIMAL_STEPS);
        t.push_str(&format!(
            " {} |\n",
            first.map_or("not within the run".into(), |e| e.to_string())
        ));
    }
    Ok(t)
}

/// A changing-maze experiment (S&B Examples 8.2 and 8.3): the maze, the step budget and the
/// agents compared.
#[derive(Debug, Clone)]
pub struct ChangingMaze {
    /// Short name, e.g. `blocking`.
    pub name: &'static str,
    /// The maze (its walls change after [`GridMaze::change_at`] steps).
    pub maze: GridMaze,
    /// Real steps per run.
    pub steps: usize,
    /// `(label, agent)` pairs.
    pub agents: Vec<(String, DynaConfig)>,
}

/// The agents of Figures 8.4 and 8.5: Dyna-Q and Dyna-Q+ (`κ`), `p` planning steps, the
/// last-seen model, `α = 1` (the mazes are deterministic, so the last sample is the whole truth),
/// `γ = 0.95`, `ε = 0.1`.
fn changing_agents(planning_steps: usize, kappa: f64) -> Vec<(String, DynaConfig)> {
    let base = DynaConfig {
        alpha: 1.0,
        ..maze_config(planning_steps)
    };
    vec![
        ("Dyna-Q".into(), base.clone()),
        (
            format!("Dyna-Q+ (κ = {kappa:e})"),
            DynaConfig { kappa, ..base },
        ),
    ]
}

/// Figure 8.4: the blocking maze, 3000 steps, `p = 10`, `κ = 10⁻⁴`.
pub fn blocking() -> ChangingMaze {
    ChangingMaze {
        name: "blocking",
        maze: GridMaze::blocking_maze(),
        steps: 3000,
        agents: changing_agents(10, 1e-4),
    }
}

/// Figure 8.5: the shortcut maze, 6000 steps, `p = 50`, `κ = 10⁻³`.
pub fn shortcut() -> ChangingMaze {
    ChangingMaze {
        name: "shortcut",
        maze: GridMaze::shortcut_maze(),
        steps: 6000,
        agents: changing_agents(50, 1e-3),
    }
}

/// The cumulative reward after each step of `runs` runs of `config` on `experiment`'s maze (run
/// `r` seeded by [`run_seed`]`(seed, r)`).
pub fn changing_maze_runs(
    experiment: &ChangingMaze,
    config: &DynaConfig,
    runs: usize,
    seed: u64,
) -> Result<Vec<Vec<f64>>> {
    (0..runs)
        .into_par_iter()
        .map(|r| {
            let mut env = experiment.maze.clone();
            let config = DynaConfig {
                seed: run_seed(seed, r),
                ..config.clone()
            };
            let mut agent = DynaQ::for_env(&config, &env)?;
            let rewards = agent.run_steps(&mut env, experiment.steps)?;
            Ok(rewards
                .iter()
                .scan(0.0, |sum, r| {
                    *sum += r;
                    Some(*sum)
                })
                .collect())
        })
        .collect()
}

/// Cumulative reward against time steps, one curve per agent (every 10th step), as in S&B's
/// Figures 8.4 and 8.5.
pub fn changing_maze_figure(title: &str, results: &[(String, Vec<Vec<f64>>)]) -> Result<Figure> {
    let curves = results
        .iter()
        .map(|(label, runs)| {
            let every: Vec<usize> = (9..runs[0].len()).step_by(10).collect();
            Curve::new(
                label.clone(),
                every.iter().map(|&t| (t + 1) as f64).collect(),
                runs.iter()
                    .map(|r| every.iter().map(|&t| r[t]).collect())
                    .collect(),
            )
            // Rewards are 0 or 1: the cumulative reward is never negative.
            .map(|c| c.bounded(0.0, f64::INFINITY))
        })
        .collect::<Result<Vec<_>>>()?;
    learning_curves(title, "time steps", "cumulative reward", &curves)
}

/// The reward each agent collected before the walls changed and after (mean ± standard error
/// over runs), and the after-change gain of the last agent over the first, paired by run.
pub fn changing_maze_table(switch_at: usize, results: &[(String, Vec<Vec<f64>>)]) -> String {
    let before = |r: &Vec<f64>| r[switch_at - 1];
    let after = |r: &Vec<f64>| r[r.len() - 1] - r[switch_at - 1];
    let runs = results.first().map_or(0, |(_, r)| r.len());
    let mut t = format!(
        "Mean ± standard error over {runs} runs.\n\n| agent | reward in steps 1–{switch_at} | \
         reward after step {switch_at} |\n|---|---:|---:|\n"
    );
    for (label, runs) in results {
        let (mb, sb) = mean_se(&runs.iter().map(before).collect::<Vec<_>>());
        let (ma, sa) = mean_se(&runs.iter().map(after).collect::<Vec<_>>());
        t.push_str(&format!(
            "| {label} | {mb:.1} ± {sb:.1} | {ma:.1} ± {sa:.1} |\n"
        ));
    }
    if let [(first, a), .., (last, b)] = results {
        let gap: Vec<f64> = a.iter().zip(b).map(|(x, y)| after(y) - after(x)).collect();
        let (m, se) = mean_se(&gap);
        t.push_str(&format!(
            "\n{last} minus {first} after step {switch_at}, paired by run: {m:.1} ± {se:.1}.\n"
        ));
    }
    t
}

// ---------------------------------------------------------------------------------------------
// The chapter's figures.

/// The `dyna_maze` figure and table: 30 runs × 50 episodes per number of planning steps.
pub(crate) fn make_dyna_maze(out: &Path) -> Result<Vec<PathBuf>> {
    let results = PLANNING_STEPS
        .iter()
        .map(|&p| Ok((p, dyna_maze_runs(&maze_config(p), 30, 50, 1)?)))
        .collect::<Result<Vec<_>>>()?;
    Ok(vec![
        save_figure(out, "dyna_maze.svg", &dyna_maze_figure(&results)?)?,
        save_text(out, "dyna_maze.md", &dyna_maze_table(&results)?)?,
    ])
}

/// A changing maze's figure and table (`dyna_NAME.svg`, `dyna_NAME.md`), 30 runs per agent.
fn make_changing_maze(out: &Path, experiment: &ChangingMaze, title: &str) -> Result<Vec<PathBuf>> {
    let results = experiment
        .agents
        .iter()
        .map(|(label, config)| {
            Ok((
                label.clone(),
                changing_maze_runs(experiment, config, 30, 1)?,
            ))
        })
        .collect::<Result<Vec<_>>>()?;
    let switch_at = experiment.maze.change_at().unwrap_or(experiment.steps);
    let name = format!("dyna_{}", experiment.name);
    Ok(vec![
        save_figure(
            out,
            &format!("{name}.svg"),
            &changing_maze_figure(title, &results)?,
        )?,
        save_text(
            out,
            &format!("{name}.md"),
            &changing_maze_table(switch_at, &results),
        )?,
    ])
}

/// The `dyna_blocking` figure and table (S&B Figure 8.4).
pub(crate) fn make_dyna_blocking(out: &Path) -> Result<Vec<PathBuf>> {
    make_changing_maze(
        out,
        &blocking(),
        "Blocking maze: the short path closes after 1000 steps (S&B Figure 8.4)",
    )
}

/// The `dyna_shortcut` figure and table (S&B Figure 8.5).
pub(crate) fn make_dyna_shortcut(out: &Path) -> Result<Vec<PathBuf>> {
    make_changing_maze(
        out,
        &shortcut(),
        "Shortcut maze: a shorter path opens after 3000 steps (S&B Figure 8.5)",
    )
}
