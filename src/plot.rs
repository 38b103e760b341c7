//! Figures: learning curves with a mean line and a shaded band over seeds, as SVG.
//!
//! A [`Figure`] holds the SVG text. The same value is written to the book by `rlbook figures`
//! ([`Figure::save`]) and shown inline by a notebook: evcxr calls [`Figure::evcxr_display`] on a
//! cell's final value, so ending a cell with a figure draws it.

use std::path::Path;

use plotters::prelude::*;

use crate::error::{Error, Result};

/// One labelled series measured over several runs (seeds) at shared x positions.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Curve {
    /// Legend label.
    pub label: String,
    /// x positions (e.g. iteration or environment steps).
    pub x: Vec<f64>,
    /// One y series per run, each as long as `x`.
    pub runs: Vec<Vec<f64>>,
}

impl Curve {
    /// A curve from per-run series; every run must have as many points as `x`.
    pub fn new(label: impl Into<String>, x: Vec<f64>, runs: Vec<Vec<f64>>) -> Result<Self> {
        let label = label.into();
        if runs.is_empty() {
            return Err(Error::invalid(
                format!("curve '{label}' runs"),
                0,
                "need at least one run",
            ));
        }
        if let Some(i) = runs.iter().position(|r| r.len() != x.len()) {
            return Err(Error::invalid(
                format!("curve '{label}' runs[{i}].len()"),
                runs[i].len(),
                format!("must equal the number of x positions {}", x.len()),
            ));
        }
        Ok(Curve { label, x, runs })
    }

    /// Mean over runs at each x.
    pub fn mean(&self) -> Vec<f64> {
        let n = self.runs.len() as f64;
        (0..self.x.len())
            .map(|j| self.runs.iter().map(|r| r[j]).sum::<f64>() / n)
            .collect()
    }

    /// Standard deviation over runs at each x (population form; 0 for a single run).
    pub fn std(&self) -> Vec<f64> {
        let mean = self.mean();
        let n = self.runs.len() as f64;
        (0..self.x.len())
            .map(|j| {
                (self
                    .runs
                    .iter()
                    .map(|r| (r[j] - mean[j]).powi(2))
                    .sum::<f64>()
                    / n)
                    .sqrt()
            })
            .collect()
    }
}

/// An SVG figure.
#[derive(Debug, Clone, PartialEq)]
pub struct Figure {
    /// The SVG document.
    pub svg: String,
}

impl Figure {
    /// Writes the SVG to `path` (via a temporary file and a rename, so a reader never sees half a
    /// figure), creating the parent folder.
    pub fn save(&self, path: impl AsRef<Path>) -> Result<()> {
        crate::io::write_atomic(path.as_ref(), self.svg.as_bytes())
    }

    /// Shows the figure inline in a Jupyter notebook run by the evcxr kernel.
    pub fn evcxr_display(&self) {
        println!(
            "EVCXR_BEGIN_CONTENT image/svg+xml\n{}\nEVCXR_END_CONTENT",
            self.svg
        );
    }
}

const PALETTE: [RGBColor; 6] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
];

fn plot_err(e: impl std::fmt::Display) -> Error {
    Error::Plot {
        path: "<svg>".into(),
        message: e.to_string(),
    }
}

/// Learning curves: for each [`Curve`], the mean over runs as a line and mean ± one standard
/// deviation as a shaded band.
pub fn learning_curves(
    title: &str,
    x_label: &str,
    y_label: &str,
    curves: &[Curve],
) -> Result<Figure> {
    if curves.is_empty() {
        return Err(Error::invalid("curves", 0, "need at least one curve"));
    }
    let stats: Vec<(Vec<f64>, Vec<f64>)> = curves.iter().map(|c| (c.mean(), c.std())).collect();
    let finite = |v: &f64| v.is_finite();
    let xs = curves
        .iter()
        .flat_map(|c| c.x.iter().copied())
        .filter(finite);
    let (x_min, x_max) = min_max(xs);
    let ys = stats
        .iter()
        .flat_map(|(m, s)| m.iter().zip(s).flat_map(|(m, s)| [m - s, m + s]));
    let (y_min, y_max) = min_max(ys.filter(finite));
    let pad = ((y_max - y_min) * 0.05).max(1e-9);

    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (720, 440)).into_drawing_area();
        root.fill(&WHITE).map_err(plot_err)?;
        let mut chart = ChartBuilder::on(&root)
            .caption(title, ("sans-serif", 20))
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(60)
            .build_cartesian_2d(x_min..x_max.max(x_min + 1e-9), (y_min - pad)..(y_max + pad))
            .map_err(plot_err)?;
        chart
            .configure_mesh()
            .x_desc(x_label)
            .y_desc(y_label)
            .light_line_style(WHITE.mix(0.0))
            .draw()
            .map_err(plot_err)?;
        for (k, (curve, (mean, std))) in curves.iter().zip(&stats).enumerate() {
            let color = PALETTE[k % PALETTE.len()];
            if curve.runs.len() > 1 {
                let mut band: Vec<(f64, f64)> = curve
                    .x
                    .iter()
                    .zip(mean.iter().zip(std))
                    .map(|(x, (m, s))| (*x, m + s))
                    .collect();
                band.extend(
                    curve
                        .x
                        .iter()
                        .zip(mean.iter().zip(std))
                        .rev()
                        .map(|(x, (m, s))| (*x, m - s)),
                );
                chart
                    .draw_series(std::iter::once(Polygon::new(band, color.mix(0.2).filled())))
                    .map_err(plot_err)?;
            }
            chart
                .draw_series(LineSeries::new(
                    curve.x.iter().copied().zip(mean.iter().copied()),
                    color.stroke_width(2),
                ))
                .map_err(plot_err)?
                .label(format!("{} (n={})", curve.label, curve.runs.len()))
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 18, y)], color.stroke_width(2))
                });
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK.mix(0.3))
            .position(SeriesLabelPosition::LowerRight)
            .draw()
            .map_err(plot_err)?;
        root.present().map_err(plot_err)?;
    }
    Ok(Figure { svg })
}

fn min_max(values: impl Iterator<Item = f64>) -> (f64, f64) {
    let (lo, hi) = values.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
        (lo.min(v), hi.max(v))
    });
    if lo.is_finite() {
        (lo, hi)
    } else {
        (0.0, 1.0)
    }
}
