//! A training run on disk: `metrics.csv` (one row per update), `summary.json` (final figures and
//! the full configuration), `checkpoint.json`; and reading runs back to plot them.

use std::path::{Path, PathBuf};

use crate::error::{Error, Result};
use crate::io::write_atomic;
use crate::plot::{learning_curves, Curve, Figure};

/// A row of per-update metrics that can be written as CSV.
pub trait MetricsRow {
    /// Column names.
    fn header() -> &'static [&'static str];
    /// Values, in the order of [`MetricsRow::header`].
    fn values(&self) -> Vec<f64>;
}

impl MetricsRow for crate::pg::reinforce::IterationLog {
    fn header() -> &'static [&'static str] {
        &[
            "iteration",
            "env_steps",
            "mean_return",
            "mean_length",
            "grad_norm",
            "entropy",
            "loss",
            "value_mse",
            "kl",
            "surrogate_gain",
            "backtracks",
            "cg_residual",
            "wall_s",
        ]
    }
    fn values(&self) -> Vec<f64> {
        vec![
            self.iteration as f64,
            self.env_steps as f64,
            self.mean_return,
            self.mean_length,
            self.grad_norm,
            self.entropy,
            self.loss,
            self.value_mse.unwrap_or(f64::NAN),
            self.step.kl.unwrap_or(f64::NAN),
            self.step.surrogate_gain.unwrap_or(f64::NAN),
            self.step.backtracks.map_or(f64::NAN, |b| b as f64),
            self.step.cg_residual.unwrap_or(f64::NAN),
            self.wall_s,
        ]
    }
}

impl MetricsRow for crate::pg::ppo::PpoLog {
    fn header() -> &'static [&'static str] {
        &[
            "iteration",
            "env_steps",
            "mean_return",
            "mean_length",
            "learning_rate",
            "policy_loss",
            "value_loss",
            "entropy",
            "old_approx_kl",
            "approx_kl",
            "clip_fraction",
            "explained_variance",
            "epochs",
            "wall_s",
        ]
    }
    fn values(&self) -> Vec<f64> {
        vec![
            self.iteration as f64,
            self.env_steps as f64,
            self.mean_return,
            self.mean_length,
            self.learning_rate,
            self.policy_loss,
            self.value_loss,
            self.entropy,
            self.old_approx_kl,
            self.approx_kl,
            self.clip_fraction,
            self.explained_variance,
            self.epochs as f64,
            self.wall_s,
        ]
    }
}

/// One row per episode (Dyna-Q's runs): the episode index, the real steps so far, the episode's
/// return and length.
impl MetricsRow for crate::mbrl::dyna_continuous::ContinuousDynaLog {
    fn header() -> &'static [&'static str] {
        &[
            "iteration",
            "env_steps",
            "mean_return",
            "heldout_mse",
            "imagined_return",
            "imagined_steps",
            "wall_s",
        ]
    }
    fn values(&self) -> Vec<f64> {
        vec![
            self.iteration as f64,
            self.real_steps as f64,
            self.mean_return,
            self.heldout_mse.unwrap_or(f64::NAN),
            self.imagined_return,
            self.imagined_steps as f64,
            self.wall_s,
        ]
    }
}

impl MetricsRow for crate::mbrl::dyna::EpisodeLog {
    fn header() -> &'static [&'static str] {
        &["episode", "env_steps", "return", "length"]
    }
    fn values(&self) -> Vec<f64> {
        vec![
            self.episode as f64,
            self.env_steps as f64,
            self.episode_return,
            self.length as f64,
        ]
    }
}

/// The CSV text of `rows` with a header line; floats are written round-trip exact.
pub fn metrics_csv<T: MetricsRow>(rows: &[T]) -> String {
    let mut csv = T::header().join(",");
    csv.push('\n');
    for r in rows {
        let line: Vec<String> = r.values().iter().map(|v| v.to_string()).collect();
        csv.push_str(&line.join(","));
        csv.push('\n');
    }
    csv
}

/// Writes `metrics.csv` and `summary.json` into `dir` (each atomically).
///
/// The summary records the algorithm, rlbook's version, `final_return` (the last update's mean
/// return), `env_steps`, `iterations`, `wall_s`, `seed` and the full configuration.
pub fn write_run<T: MetricsRow>(
    dir: &Path,
    algorithm: &str,
    rows: &[T],
    config: &impl serde::Serialize,
    final_return: f64,
    env_steps: usize,
    wall_s: f64,
) -> Result<()> {
    let config = serde_json::to_value(config).map_err(|e| Error::json("config", e))?;
    let summary = serde_json::json!({
        "algorithm": algorithm,
        "rlbook_version": env!("CARGO_PKG_VERSION"),
        "final_return": final_return,
        "env_steps": env_steps,
        "iterations": rows.len(),
        "wall_s": wall_s,
        "seed": config.get("seed").cloned(),
        "config": config,
    });
    let text = serde_json::to_string_pretty(&summary).map_err(|e| Error::json("summary", e))?;
    write_atomic(&dir.join("metrics.csv"), metrics_csv(rows).as_bytes())?;
    write_atomic(&dir.join("summary.json"), text.as_bytes())
}

/// A run read back from its folder.
#[derive(Debug, Clone, PartialEq)]
pub struct RunLog {
    /// The folder.
    pub dir: PathBuf,
    /// The algorithm named in summary.json.
    pub algorithm: String,
    /// The configuration from summary.json.
    pub config: serde_json::Value,
    /// metrics.csv's column names.
    pub columns: Vec<String>,
    /// metrics.csv's rows.
    pub rows: Vec<Vec<f64>>,
}

impl RunLog {
    /// Reads `dir/summary.json` and `dir/metrics.csv`.
    pub fn read(dir: &Path) -> Result<Self> {
        let summary_path = dir.join("summary.json");
        let text =
            std::fs::read_to_string(&summary_path).map_err(|e| Error::io(&summary_path, e))?;
        let summary: serde_json::Value = serde_json::from_str(&text)
            .map_err(|e| Error::json(summary_path.display().to_string(), e))?;
        let algorithm = summary["algorithm"].as_str().unwrap_or("run").to_string();
        let config = summary.get("config").cloned().unwrap_or_default();
        let csv_path = dir.join("metrics.csv");
        let csv = std::fs::read_to_string(&csv_path).map_err(|e| Error::io(&csv_path, e))?;
        let mut lines = csv.lines();
        let columns: Vec<String> = lines
            .next()
            .ok_or_else(|| {
                Error::invalid(
                    csv_path.display().to_string(),
                    "empty",
                    "needs a header line",
                )
            })?
            .split(',')
            .map(str::to_string)
            .collect();
        let rows = lines
            .enumerate()
            .map(|(i, line)| {
                let row: std::result::Result<Vec<f64>, _> =
                    line.split(',').map(str::parse).collect();
                match row {
                    Ok(r) if r.len() == columns.len() => Ok(r),
                    _ => Err(Error::invalid(
                        format!("{} line {}", csv_path.display(), i + 2),
                        line,
                        format!("must hold {} numbers", columns.len()),
                    )),
                }
            })
            .collect::<Result<Vec<_>>>()?;
        Ok(RunLog {
            dir: dir.to_path_buf(),
            algorithm,
            config,
            columns,
            rows,
        })
    }

    /// The column called `name`.
    pub fn column(&self, name: &str) -> Result<Vec<f64>> {
        let j = self.columns.iter().position(|c| c == name).ok_or_else(|| {
            Error::invalid(
                "metric",
                name,
                format!("must be one of {}", self.columns.join(", ")),
            )
        })?;
        Ok(self.rows.iter().map(|r| r[j]).collect())
    }

    /// The configuration without its seed: runs that share it are seeds of one experiment.
    fn group_key(&self) -> String {
        let mut c = self.config.clone();
        if let Some(map) = c.as_object_mut() {
            map.remove("seed");
        }
        format!("{} {c}", self.algorithm)
    }
}

/// Overlays runs: runs whose configurations differ only in the seed become one curve (mean ± std
/// band); `x` is a column such as `iteration` or `env_steps` (runs are interpolated onto a shared
/// grid of 100 points when their x positions differ), `metric` a column such as `mean_return`.
pub fn plot_runs(runs: &[RunLog], x: &str, metric: &str) -> Result<Figure> {
    if runs.is_empty() {
        return Err(Error::invalid("runs", 0, "need at least one run folder"));
    }
    let mut groups: Vec<(String, Vec<&RunLog>)> = Vec::new();
    for run in runs {
        let key = run.group_key();
        match groups.iter_mut().find(|(k, _)| *k == key) {
            Some((_, members)) => members.push(run),
            None => groups.push((key, vec![run])),
        }
    }
    let curves = groups
        .iter()
        .map(|(_, members)| {
            let series: Vec<(Vec<f64>, Vec<f64>)> = members
                .iter()
                .map(|r| Ok((r.column(x)?, r.column(metric)?)))
                .collect::<Result<_>>()?;
            let env = members[0]
                .config
                .get("env")
                .and_then(|e| e.as_str())
                .unwrap_or("?");
            let label = format!("{} on {env}", members[0].algorithm);
            if series.windows(2).all(|w| w[0].0 == w[1].0) {
                let x = series[0].0.clone();
                Curve::new(label, x, series.into_iter().map(|s| s.1).collect())
            } else {
                Curve::resampled(label, &series, 100)
            }
        })
        .collect::<Result<Vec<_>>>()?;
    let curves = disambiguate(curves, &groups);
    learning_curves(&format!("{metric} over {x}"), x, metric, &curves)
}

/// When two curves would share a label, append the configuration fields that tell them apart.
fn disambiguate(mut curves: Vec<Curve>, groups: &[(String, Vec<&RunLog>)]) -> Vec<Curve> {
    let configs: Vec<&serde_json::Value> = groups.iter().map(|(_, m)| &m[0].config).collect();
    let shared: Vec<bool> = curves
        .iter()
        .map(|c| curves.iter().filter(|o| o.label == c.label).count() > 1)
        .collect();
    for i in 0..curves.len() {
        if !shared[i] {
            continue;
        }
        let Some(map) = configs[i].as_object() else {
            continue;
        };
        let differing: Vec<String> = map
            .iter()
            .filter(|(k, v)| *k != "seed" && configs.iter().any(|c| c.get(k.as_str()) != Some(v)))
            .map(|(k, v)| format!("{k}={v}"))
            .collect();
        curves[i].label = format!("{} ({})", curves[i].label, differing.join(", "));
    }
    curves
}
