//! Chapter 1 experiments: REINFORCE on CartPole-v1.

use std::path::{Path, PathBuf};

use crate::error::Result;
use crate::experiments::common::{save_figure, save_text};
use crate::pg::reinforce::{train, ReinforceConfig, ReinforceRun};
use crate::plot::{learning_curves, Curve, Figure};

/// The seeds of the book's REINFORCE figure.
pub const FIGURE_SEEDS: [u64; 5] = [1, 2, 3, 4, 5];

/// Runs of one configuration over several seeds and their learning-curve figure.
pub struct SeedSweep {
    /// One run per seed, in seed order.
    pub runs: Vec<ReinforceRun>,
    /// Mean return per iteration with a ± standard-error band over seeds.
    pub figure: Figure,
}

/// Trains REINFORCE on CartPole-v1 once per seed (every other setting from `base`) and plots
/// the mean return per iteration over seeds.
pub fn reinforce_cartpole(seeds: &[u64], base: &ReinforceConfig) -> Result<SeedSweep> {
    let runs = seeds
        .iter()
        .map(|&seed| {
            let config = ReinforceConfig {
                env: "cartpole".into(),
                seed,
                ..base.clone()
            };
            train(&config, &mut |_| {})
        })
        .collect::<Result<Vec<_>>>()?;
    let iterations = runs.iter().map(|r| r.logs.len()).min().unwrap_or(0);
    let x = (0..iterations).map(|i| i as f64).collect();
    let series = runs
        .iter()
        .map(|r| r.logs[..iterations].iter().map(|l| l.mean_return).collect())
        .collect();
    let label = format!("REINFORCE, N = {} episodes/update", base.episodes_per_batch);
    let curve = Curve::new(label, x, series)?;
    let figure = learning_curves(
        "REINFORCE on CartPole-v1",
        "update",
        "mean episode return",
        &[curve],
    )?;
    Ok(SeedSweep { runs, figure })
}

/// The book figure's configuration: the default REINFORCE settings for 100 updates.
pub fn figure_config() -> ReinforceConfig {
    ReinforceConfig {
        iterations: 100,
        ..ReinforceConfig::default()
    }
}

/// A markdown table of the sweep, one row per seed: the first batch's mean return (the nearly
/// uniform initial policy), the returns at the middle and last update, the best batch and when it
/// came, the first update whose batch averaged 500 (every episode reached the time limit), and
/// the environment steps used.
pub fn seed_table(sweep: &SeedSweep) -> String {
    let mut t = String::from(
        "| seed | first batch | update 59 | last update | best batch (update) | first update averaging 500 | environment steps |\n\
         |---:|---:|---:|---:|---:|---:|---:|\n",
    );
    for run in &sweep.runs {
        let logs = &run.logs;
        let at = |i: usize| {
            logs.get(i)
                .map_or("—".to_string(), |l| format!("{:.2}", l.mean_return))
        };
        let best = logs.iter().fold(
            &logs[0],
            |b, l| if l.mean_return > b.mean_return { l } else { b },
        );
        let perfect = logs
            .iter()
            .find(|l| l.mean_return >= 500.0)
            .map_or("—".to_string(), |l| l.iteration.to_string());
        let last = logs.last().expect("a run has at least one update");
        t.push_str(&format!(
            "| {} | {} | {} | {:.2} (update {}) | {:.2} (update {}) | {} | {} |\n",
            run.config.seed,
            at(0),
            at(59),
            last.mean_return,
            last.iteration,
            best.mean_return,
            best.iteration,
            perfect,
            last.env_steps
        ));
    }
    t
}

/// The book's `reinforce_cartpole` figure: the learning curve over [`FIGURE_SEEDS`]
/// (`reinforce_cartpole.svg`) and its [`seed_table`] (`reinforce_cartpole_seeds.md`).
pub fn make_reinforce_cartpole(out: &Path) -> Result<Vec<PathBuf>> {
    let exp = reinforce_cartpole(&FIGURE_SEEDS, &figure_config())?;
    Ok(vec![
        save_figure(out, "reinforce_cartpole.svg", &exp.figure)?,
        save_text(out, "reinforce_cartpole_seeds.md", &seed_table(&exp))?,
    ])
}
