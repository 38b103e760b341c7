//! Figures: learning curves with a mean line and a shaded band over seeds, as SVG.
//!
//! One convention for every band over runs (seeds, trials, instances): the mean ± its standard
//! error `s/√n` ([`crate::stats::standard_error`]), clipped to the bounds the quantity cannot
//! cross ([`Curve::bounded`]), and said so in the figure's legend.
//!
//! A [`Figure`] holds the SVG text. The same value is written to the book by `rlbook figures`
//! ([`Figure::save`]) and shown inline by a notebook: evcxr calls [`Figure::evcxr_display`] on a
//! cell's final value, so ending a cell with a figure draws it.
//!
//! Besides the learning curves, histograms and scatter panels of this file, the labs draw with
//! [`Panel`] (line charts, an equal-aspect mode for ellipses and contours, a shaded x-interval),
//! [`ratio_plot`] (PPO's objective against the probability ratio), [`heat_maps`] (values on a
//! grid with a colour bar) and [`flow_diagram`] (boxes and arrows); their ticks read as people
//! write numbers ([`tick_label`]: `600`, `50k`, `1M`, `0.25`).

mod charts;
mod flow;
mod heat;
mod legend;
mod ticks;

pub use charts::{panels, ratio_plot, Corner, Panel, Series, Style};
pub use flow::{flow_diagram, Arrow, Node};
pub use heat::{heat_maps, ColorScale, HeatGrid};
pub use ticks::tick_label;

use std::ops::Range;
use std::path::Path;

use plotters::coord::types::RangedCoordf64;
use plotters::coord::Shift;
use plotters::prelude::*;

use crate::error::{Error, Result};
use crate::stats::{mean, standard_error, std_population};

/// One labelled series measured over several runs (seeds) at shared x positions.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Curve {
    /// Legend label.
    pub label: String,
    /// x positions (e.g. iteration or environment steps).
    pub x: Vec<f64>,
    /// One y series per run, each as long as `x`.
    pub runs: Vec<Vec<f64>>,
    /// The range `[lo, hi]` the quantity cannot leave (steps ≥ 0, a probability in `[0, 1]`,
    /// a KL ≥ 0); the band is clipped to it. `None`: unbounded.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub bounds: Option<(f64, f64)>,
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
        Ok(Curve {
            label,
            x,
            runs,
            bounds: None,
        })
    }

    /// A curve from runs measured at *different* x positions (e.g. environment steps, which
    /// differ between seeds): each run is linearly interpolated onto `points` shared positions
    /// spanning the range every run covers.
    pub fn resampled(
        label: impl Into<String>,
        runs: &[(Vec<f64>, Vec<f64>)],
        points: usize,
    ) -> Result<Self> {
        let label = label.into();
        if runs.is_empty() || runs.iter().any(|(x, y)| x.is_empty() || x.len() != y.len()) {
            return Err(Error::invalid(
                format!("curve '{label}' runs"),
                runs.len(),
                "need at least one run, each with as many y as x values",
            ));
        }
        let start = runs
            .iter()
            .map(|(x, _)| x[0])
            .fold(f64::NEG_INFINITY, f64::max);
        let end = runs
            .iter()
            .map(|(x, _)| x[x.len() - 1])
            .fold(f64::INFINITY, f64::min);
        let n = points.max(2);
        let grid: Vec<f64> = (0..n)
            .map(|i| start + (end - start) * i as f64 / (n - 1) as f64)
            .collect();
        let ys = runs
            .iter()
            .map(|(xs, ys)| grid.iter().map(|&g| interpolate(xs, ys, g)).collect())
            .collect();
        Curve::new(label, grid, ys)
    }

    /// The same curve for a quantity that cannot leave `[lo, hi]` (use `f64::INFINITY` for no
    /// upper bound): its band is clipped there, since mean ± s.e. of a count near 0 or a
    /// probability near 1 would otherwise show values the quantity never takes.
    pub fn bounded(mut self, lo: f64, hi: f64) -> Self {
        self.bounds = Some((lo, hi));
        self
    }

    /// The runs' values at the `j`-th x position, in run order.
    fn column(&self, j: usize) -> Vec<f64> {
        self.runs.iter().map(|r| r[j]).collect()
    }

    /// Mean over runs at each x, `Σᵣ yᵣ / n`.
    pub fn mean(&self) -> Vec<f64> {
        (0..self.x.len()).map(|j| mean(&self.column(j))).collect()
    }

    /// Standard error of the mean over runs at each x, `s / √n` with the sample standard
    /// deviation `s` (0 for a single run).
    pub fn standard_error(&self) -> Vec<f64> {
        (0..self.x.len())
            .map(|j| standard_error(&self.column(j)))
            .collect()
    }

    /// The band [`learning_curves`] shades: `(mean, lower, upper)` at each x with
    /// `mean ∓ s.e.` clipped to [`Curve::bounds`].
    pub fn band(&self) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
        let (lo, hi) = self.bounds.unwrap_or((f64::NEG_INFINITY, f64::INFINITY));
        let mean = self.mean();
        let se = self.standard_error();
        let lower = mean.iter().zip(&se).map(|(m, e)| (m - e).max(lo)).collect();
        let upper = mean.iter().zip(&se).map(|(m, e)| (m + e).min(hi)).collect();
        (mean, lower, upper)
    }

    /// Standard deviation over runs at each x, population form `√(Σᵣ (yᵣ − ȳ)² / n)` (0 for a
    /// single run).
    pub fn std(&self) -> Vec<f64> {
        (0..self.x.len())
            .map(|j| std_population(&self.column(j)))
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

pub(crate) const PALETTE: [RGBColor; 8] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
];

pub(crate) fn plot_err(e: impl std::fmt::Display) -> Error {
    Error::Plot {
        path: "<svg>".into(),
        message: e.to_string(),
    }
}

/// A chart with both axes in `f64`.
pub(crate) type Chart<'a, DB> = ChartContext<'a, DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// Draws on a white SVG canvas of `size` pixels and returns the figure.
pub(crate) fn svg_figure(
    size: (u32, u32),
    draw: impl FnOnce(&DrawingArea<SVGBackend, Shift>) -> Result<()>,
) -> Result<Figure> {
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, size).into_drawing_area();
        root.fill(&WHITE).map_err(plot_err)?;
        draw(&root)?;
        root.present().map_err(plot_err)?;
    }
    Ok(Figure { svg })
}

/// The layout of a chart, in pixels: caption font size, margin, and the widths of the x and y
/// label areas.
pub(crate) struct Layout {
    caption: i32,
    margin: i32,
    x_labels: i32,
    y_labels: i32,
}

/// A figure that is one chart (learning curves, histograms).
const WHOLE: Layout = Layout {
    caption: 20,
    margin: 12,
    x_labels: 40,
    y_labels: 60,
};

/// One of several side-by-side panels under a shared title.
const PANEL: Layout = Layout {
    caption: 16,
    margin: 10,
    x_labels: 36,
    y_labels: 48,
};

/// A chart on `area`: title, labelled axes over `x` × `y` with ticks as people write numbers
/// ([`tick_label`]), no grid.
fn chart_on<'a, DB: DrawingBackend + 'a>(
    area: &'a DrawingArea<DB, Shift>,
    layout: &Layout,
    title: &str,
    (x_label, y_label): (&str, &str),
    x: Range<f64>,
    y: Range<f64>,
) -> Result<Chart<'a, DB>> {
    let (x_span, y_span) = (x.end - x.start, y.end - y.start);
    let mut chart = ChartBuilder::on(area)
        .caption(title, ("sans-serif", layout.caption))
        .margin(layout.margin)
        .x_label_area_size(layout.x_labels)
        .y_label_area_size(layout.y_labels)
        .build_cartesian_2d(x, y)
        .map_err(plot_err)?;
    chart
        .configure_mesh()
        .x_desc(x_label)
        .y_desc(y_label)
        .x_label_formatter(&|v| tick_label(*v, x_span))
        .y_label_formatter(&|v| tick_label(*v, y_span))
        .light_line_style(WHITE.mix(0.0))
        .draw()
        .map_err(plot_err)?;
    Ok(chart)
}

/// The legend marker of a line series: a short stroke in its colour.
pub(crate) fn line_marker(color: RGBColor) -> impl Fn((i32, i32)) -> PathElement<(i32, i32)> {
    move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], color.stroke_width(2))
}

/// Learning curves: for each [`Curve`], the mean over runs as a line and, for a curve of
/// several runs, mean ± one standard error `s/√n` as a shaded band (clipped to the curve's
/// [`Curve::bounds`]); the legend says what the band is and goes where it covers no curve.
pub fn learning_curves(
    title: &str,
    x_label: &str,
    y_label: &str,
    curves: &[Curve],
) -> Result<Figure> {
    if curves.is_empty() {
        return Err(Error::invalid("curves", 0, "need at least one curve"));
    }
    let bands: Vec<(Vec<f64>, Vec<f64>, Vec<f64>)> = curves.iter().map(Curve::band).collect();
    let finite = |v: &f64| v.is_finite();
    let xs = curves
        .iter()
        .flat_map(|c| c.x.iter().copied())
        .filter(finite);
    let (x_min, x_max) = min_max(xs);
    let x_max = x_max.max(x_min + 1e-9);
    let ys = bands
        .iter()
        .flat_map(|(m, lo, hi)| m.iter().chain(lo).chain(hi).copied());
    let (y_min, y_max) = min_max(ys.filter(finite));
    let pad = ((y_max - y_min) * 0.05).max(1e-9);

    let band_label = band_label(curves);
    let mut labels: Vec<&str> = curves.iter().map(|c| c.label.as_str()).collect();
    labels.extend(band_label.as_deref());
    let occupied: Vec<legend::Extent> = curves
        .iter()
        .zip(&bands)
        .flat_map(|(c, (m, lo, hi))| {
            let line: Vec<(f64, f64)> = c.x.iter().copied().zip(m.iter().copied()).collect();
            let band = (0..c.x.len())
                .filter(|_| c.runs.len() > 1)
                .map(|j| legend::Extent {
                    x: c.x[j],
                    lo: lo[j],
                    hi: hi[j],
                })
                .filter(|e| e.x.is_finite() && e.lo.is_finite() && e.hi.is_finite());
            legend::polyline(&line).into_iter().chain(band)
        })
        .collect();
    let size = (720, 440);
    let (corner, (y_lo, y_hi)) = legend::place(
        &occupied,
        (x_min, x_max),
        (y_min - pad, y_max + pad),
        legend_box(&labels),
        legend::plot_px(size, &WHOLE, true)?,
    );

    svg_figure(size, |root| {
        let mut chart = chart_on(
            root,
            &WHOLE,
            title,
            (x_label, y_label),
            x_min..x_max,
            y_lo..y_hi,
        )?;
        for (k, (curve, (mean, lower, upper))) in curves.iter().zip(&bands).enumerate() {
            let color = PALETTE[k % PALETTE.len()];
            if curve.runs.len() > 1 {
                let mut band: Vec<(f64, f64)> =
                    curve.x.iter().copied().zip(upper.iter().copied()).collect();
                band.extend(curve.x.iter().copied().zip(lower.iter().copied()).rev());
                chart
                    .draw_series(std::iter::once(Polygon::new(band, color.mix(0.2).filled())))
                    .map_err(plot_err)?;
            }
            let line = chart
                .draw_series(LineSeries::new(
                    curve.x.iter().copied().zip(mean.iter().copied()),
                    color.stroke_width(2),
                ))
                .map_err(plot_err)?;
            if !curve.label.is_empty() {
                line.label(curve.label.as_str()).legend(line_marker(color));
            }
        }
        if let Some(text) = &band_label {
            chart
                .draw_series(std::iter::empty::<Polygon<(f64, f64)>>())
                .map_err(plot_err)?
                .label(text.as_str())
                .legend(|(x, y)| {
                    Rectangle::new([(x, y - 5), (x + 18, y + 5)], BLACK.mix(0.15).filled())
                });
        }
        if labels.iter().all(|l| l.is_empty()) {
            return Ok(());
        }
        draw_legend(&mut chart, corner)
    })
}

/// The legend entry that says what the bands are, `shaded: mean ± s.e. over 5 runs` (`3–5 runs`
/// when the curves differ), or `None` when no curve has a band.
fn band_label(curves: &[Curve]) -> Option<String> {
    let counts = curves
        .iter()
        .map(|c| c.runs.len())
        .filter(|&n| n > 1)
        .fold(None, |acc: Option<(usize, usize)>, n| match acc {
            None => Some((n, n)),
            Some((lo, hi)) => Some((lo.min(n), hi.max(n))),
        })?;
    let runs = match counts {
        (lo, hi) if lo == hi => format!("{lo}"),
        (lo, hi) => format!("{lo}–{hi}"),
    };
    Some(format!("shaded: mean ± s.e. over {runs} runs"))
}

/// The legend's box in pixels for `labels` (empty ones are not drawn).
fn legend_box(labels: &[&str]) -> (f64, f64) {
    let shown: Vec<&&str> = labels.iter().filter(|l| !l.is_empty()).collect();
    let chars = shown.iter().map(|l| l.chars().count()).max().unwrap_or(0);
    legend::legend_px(shown.len(), chars)
}

/// The legend every figure draws: a light box with a thin border at `position`.
pub(crate) fn draw_legend<'a, DB: DrawingBackend + 'a>(
    chart: &mut Chart<'a, DB>,
    position: SeriesLabelPosition,
) -> Result<()> {
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK.mix(0.3))
        .position(position)
        .draw()
        .map_err(plot_err)
}

pub(crate) fn min_max(values: impl Iterator<Item = f64>) -> (f64, f64) {
    let (lo, hi) = values.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
        (lo.min(v), hi.max(v))
    });
    if lo.is_finite() {
        (lo, hi)
    } else {
        (0.0, 1.0)
    }
}

/// Linear interpolation of the points `(xs, ys)` (xs increasing) at `x`, holding the end values
/// outside the range.
pub fn interpolate(xs: &[f64], ys: &[f64], x: f64) -> f64 {
    match xs.iter().position(|&v| v >= x) {
        None => *ys.last().unwrap_or(&f64::NAN),
        Some(0) => ys[0],
        Some(j) => {
            let t = (x - xs[j - 1]) / (xs[j] - xs[j - 1]);
            ys[j - 1] + t * (ys[j] - ys[j - 1])
        }
    }
}

/// Overlaid histograms (outlines, shared bins) of several samples, e.g. the sampling
/// distribution of a gradient estimate under different estimators.
pub fn histograms(
    title: &str,
    x_label: &str,
    samples: &[(String, Vec<f64>)],
    bins: usize,
) -> Result<Figure> {
    let all = samples
        .iter()
        .flat_map(|(_, v)| v.iter().copied())
        .filter(|v| v.is_finite());
    let (lo, hi) = min_max(all);
    let bins = bins.max(1);
    let width = ((hi - lo) / bins as f64).max(1e-12);
    let counts: Vec<Vec<f64>> = samples
        .iter()
        .map(|(_, v)| {
            let mut c = vec![0.0; bins];
            for x in v.iter().filter(|x| x.is_finite()) {
                let b = (((x - lo) / width) as usize).min(bins - 1);
                c[b] += 1.0 / v.len() as f64 / width;
            }
            c
        })
        .collect();
    let top = counts.iter().flatten().cloned().fold(0.0, f64::max) * 1.05;
    // A legend over the bars would hide them: the bars' whole height counts as taken.
    let occupied: Vec<legend::Extent> = counts
        .iter()
        .flat_map(|c| {
            c.iter().enumerate().flat_map(move |(b, h)| {
                let x0 = lo + b as f64 * width;
                (0..=4).map(move |i| legend::Extent {
                    x: x0 + width * i as f64 / 4.0,
                    lo: 0.0,
                    hi: *h,
                })
            })
        })
        .collect();
    let labels: Vec<&str> = samples.iter().map(|(l, _)| l.as_str()).collect();
    let size = (720, 440);
    let x_hi = hi.max(lo + 1e-9);
    let (corner, (_, y_hi)) = legend::place(
        &occupied,
        (lo, x_hi),
        (0.0, top.max(1e-9)),
        legend_box(&labels),
        legend::plot_px(size, &WHOLE, true)?,
    );
    svg_figure(size, |root| {
        let mut chart = chart_on(
            root,
            &WHOLE,
            title,
            (x_label, "density"),
            lo..x_hi,
            0.0..y_hi,
        )?;
        for (k, ((label, _), c)) in samples.iter().zip(&counts).enumerate() {
            let color = PALETTE[k % PALETTE.len()];
            let mut outline = vec![(lo, 0.0)];
            for (b, h) in c.iter().enumerate() {
                let x0 = lo + b as f64 * width;
                outline.push((x0, *h));
                outline.push((x0 + width, *h));
            }
            outline.push((lo + bins as f64 * width, 0.0));
            chart
                .draw_series(LineSeries::new(outline, color.stroke_width(2)))
                .map_err(plot_err)?
                .label(label.clone())
                .legend(line_marker(color));
        }
        draw_legend(&mut chart, corner)
    })
}

/// One scatter panel: its title and its labelled point sets.
pub type ScatterPanel = (String, Vec<(String, Vec<(f64, f64)>)>);

/// Side-by-side scatter panels sharing axes: each panel is titled and holds labelled point
/// sets, e.g. the states a model predicts next to the true ones after `k` steps.
pub fn scatter_panels(
    title: &str,
    x_label: &str,
    y_label: &str,
    panels: &[ScatterPanel],
) -> Result<Figure> {
    if panels.is_empty() {
        return Err(Error::invalid("panels", 0, "need at least one panel"));
    }
    let points = || {
        panels
            .iter()
            .flat_map(|(_, sets)| sets.iter().flat_map(|(_, p)| p.iter()))
            .filter(|(x, y)| x.is_finite() && y.is_finite())
    };
    let (x_min, x_max) = min_max(points().map(|p| p.0));
    let (y_min, y_max) = min_max(points().map(|p| p.1));
    let (xp, yp) = (
        ((x_max - x_min) * 0.03).max(1e-9),
        ((y_max - y_min) * 0.03).max(1e-9),
    );
    let x_range = (x_min - xp, x_max + xp);
    // Each panel's legend goes where its own points leave room (the range grows for a panel
    // whose corners are all taken, and every panel then takes the largest range).
    let panel_px = legend::plot_px((360, 400 - 30), &PANEL, true)?;
    let placed: Vec<(SeriesLabelPosition, (f64, f64))> = panels
        .iter()
        .map(|(_, sets)| {
            let occupied: Vec<legend::Extent> = sets
                .iter()
                .flat_map(|(_, p)| p.iter().map(|&(x, y)| legend::Extent::point(x, y)))
                .filter(|e| e.x.is_finite() && e.lo.is_finite())
                .collect();
            let labels: Vec<&str> = sets.iter().map(|(l, _)| l.as_str()).collect();
            legend::place(
                &occupied,
                x_range,
                (y_min - yp, y_max + yp),
                legend_box(&labels),
                panel_px,
            )
        })
        .collect();
    let y_hi = placed
        .iter()
        .map(|(_, (_, hi))| *hi)
        .fold(y_max + yp, f64::max);
    svg_figure((360 * panels.len() as u32, 400), |root| {
        let root = root.titled(title, ("sans-serif", 20)).map_err(plot_err)?;
        let areas = root.split_evenly((1, panels.len()));
        for ((area, (panel_title, sets)), (corner, _)) in areas.iter().zip(panels).zip(&placed) {
            let mut chart = chart_on(
                area,
                &PANEL,
                panel_title,
                (x_label, y_label),
                x_range.0..x_range.1,
                (y_min - yp)..y_hi,
            )?;
            for (k, (label, pts)) in sets.iter().enumerate() {
                let color = PALETTE[k % PALETTE.len()];
                chart
                    .draw_series(
                        pts.iter()
                            .filter(|(x, y)| x.is_finite() && y.is_finite())
                            .map(|&(x, y)| Circle::new((x, y), 2, color.mix(0.6).filled())),
                    )
                    .map_err(plot_err)?
                    .label(label.clone())
                    .legend(move |(x, y)| Circle::new((x + 9, y), 4, color.filled()));
            }
            draw_legend(&mut chart, corner.clone())?;
        }
        Ok(())
    })
}
