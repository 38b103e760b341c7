//! Line charts for the labs and the book's diagrams: a [`Panel`] of labelled [`Series`], drawn
//! alone ([`Panel::figure`]) or side by side under one title ([`panels`]), with an optional
//! equal-aspect mode (one data unit is as long on both axes, so an ellipse looks like one) and
//! a shaded x-interval; [`ratio_plot`] is the panel of PPO's objective against the ratio.

use std::ops::Range;

use plotters::coord::Shift;
use plotters::prelude::*;

use super::{draw_legend, min_max, plot_err, svg_figure, tick_label, Figure, PALETTE};
use crate::error::{Error, Result};

/// Where a panel's legend goes, inside the plotting area.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Corner {
    /// Top left.
    UpperLeft,
    /// Top right.
    UpperRight,
    /// Bottom left.
    LowerLeft,
    /// Bottom right.
    LowerRight,
    /// No legend.
    Hidden,
}

/// How a [`Series`] is drawn.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Style {
    /// A solid line, 2 px.
    Line,
    /// A solid line, 3 px: the series the panel is about.
    Bold,
    /// A light line (35 % opacity): a reference to compare with.
    Faint,
    /// A dashed line, 2 px.
    Dashed,
    /// Filled dots, no line.
    Points,
}

/// One labelled series of points `(x, y)`, drawn in palette colour `color` (the series' index
/// in its panel unless set). An empty label keeps it out of the legend.
#[derive(Clone, Debug, PartialEq)]
pub struct Series {
    /// Legend label (empty: not in the legend).
    pub label: String,
    /// The points, in drawing order; non-finite ones are skipped.
    pub points: Vec<(f64, f64)>,
    /// How it is drawn.
    pub style: Style,
    /// Palette index (`None`: the series' index in its panel).
    pub color: Option<usize>,
}

impl Series {
    /// A series drawn in `style`.
    pub fn new(label: impl Into<String>, points: Vec<(f64, f64)>, style: Style) -> Self {
        Series {
            label: label.into(),
            points,
            style,
            color: None,
        }
    }

    /// A solid line.
    pub fn line(label: impl Into<String>, points: Vec<(f64, f64)>) -> Self {
        Series::new(label, points, Style::Line)
    }

    /// A dashed line.
    pub fn dashed(label: impl Into<String>, points: Vec<(f64, f64)>) -> Self {
        Series::new(label, points, Style::Dashed)
    }

    /// Dots.
    pub fn points(label: impl Into<String>, points: Vec<(f64, f64)>) -> Self {
        Series::new(label, points, Style::Points)
    }

    /// The same series in palette colour `index` (0 blue, 1 orange, 2 green, 3 red, 4 purple,
    /// 5 brown, 6 pink, 7 grey).
    pub fn color(mut self, index: usize) -> Self {
        self.color = Some(index);
        self
    }

    /// The same series drawn in `style`.
    pub fn style(mut self, style: Style) -> Self {
        self.style = style;
        self
    }

    fn finite(&self) -> impl Iterator<Item = (f64, f64)> + Clone + '_ {
        self.points
            .iter()
            .copied()
            .filter(|(x, y)| x.is_finite() && y.is_finite())
    }
}

/// A shaded interval of x, with its legend label.
#[derive(Clone, Debug, PartialEq)]
struct Shade {
    from: f64,
    to: f64,
    label: String,
}

/// One chart: a title, axis labels, series, and how to lay them out.
///
/// ```
/// use rlbook::plot::{Corner, Panel, Series};
/// let circle: Vec<(f64, f64)> = (0..=100)
///     .map(|i| (i as f64 * 0.0628).cos())
///     .zip((0..=100).map(|i| (i as f64 * 0.0628).sin()))
///     .collect();
/// let fig = Panel::new("The unit circle", "x", "y")
///     .series(Series::line("‖x‖ = 1", circle))
///     .series(Series::points("origin", vec![(0.0, 0.0)]))
///     .legend(Corner::UpperRight)
///     .equal_aspect()
///     .figure()
///     .unwrap();
/// assert!(fig.svg.contains("unit circle"));
/// ```
#[derive(Clone, Debug, PartialEq)]
pub struct Panel {
    title: String,
    x_label: String,
    y_label: String,
    series: Vec<Series>,
    legend: Corner,
    x_range: Option<(f64, f64)>,
    y_range: Option<(f64, f64)>,
    shade: Option<Shade>,
    equal_aspect: bool,
    size: Option<(u32, u32)>,
}

/// Pixels of a panel's title, margin and label areas.
const TITLE: i32 = 16;
const MARGIN: u32 = 12;
const X_AREA: u32 = 40;
const Y_AREA: u32 = 60;

impl Panel {
    /// An empty panel with a title and axis labels; the legend goes top right.
    pub fn new(
        title: impl Into<String>,
        x_label: impl Into<String>,
        y_label: impl Into<String>,
    ) -> Self {
        Panel {
            title: title.into(),
            x_label: x_label.into(),
            y_label: y_label.into(),
            series: Vec::new(),
            legend: Corner::UpperRight,
            x_range: None,
            y_range: None,
            shade: None,
            equal_aspect: false,
            size: None,
        }
    }

    /// A panel over the probability ratio `r = π_θ(a|s) / π_old(a|s) ∈ [0, 2]` with the clip
    /// range `[1 − ε, 1 + ε]` shaded, legend top left: the frame of PPO's
    /// `L^CLIP = min(r Â, clip(r, 1 − ε, 1 + ε) Â)`.
    pub fn ratio(title: impl Into<String>, y_label: impl Into<String>, eps: f64) -> Self {
        Panel::new(title, "r = π_θ(a|s) / π_old(a|s)", y_label)
            .x_range(0.0, 2.0)
            .shade_x(
                1.0 - eps,
                1.0 + eps,
                format!("clip range [1 − ε, 1 + ε], ε = {eps}"),
            )
            .legend(Corner::UpperLeft)
    }

    /// Adds a series.
    pub fn series(mut self, series: Series) -> Self {
        self.series.push(series);
        self
    }

    /// Adds several series.
    pub fn all(mut self, series: impl IntoIterator<Item = Series>) -> Self {
        self.series.extend(series);
        self
    }

    /// Puts the legend in `corner`; the y range grows to leave it room unless set by
    /// [`Panel::y_range`].
    pub fn legend(mut self, corner: Corner) -> Self {
        self.legend = corner;
        self
    }

    /// Fixes the x range (otherwise the points' extent).
    pub fn x_range(mut self, lo: f64, hi: f64) -> Self {
        self.x_range = Some((lo, hi));
        self
    }

    /// Fixes the y range (otherwise the points' extent, padded).
    pub fn y_range(mut self, lo: f64, hi: f64) -> Self {
        self.y_range = Some((lo, hi));
        self
    }

    /// Shades the band `from ≤ x ≤ to` over the whole height, with a legend entry.
    pub fn shade_x(mut self, from: f64, to: f64, label: impl Into<String>) -> Self {
        self.shade = Some(Shade {
            from,
            to,
            label: label.into(),
        });
        self
    }

    /// One data unit is as many pixels on x as on y (the ranges grow to fit the panel).
    pub fn equal_aspect(mut self) -> Self {
        self.equal_aspect = true;
        self
    }

    /// The size in pixels of [`Panel::figure`] (otherwise 600 × 600 if equal-aspect, else
    /// 720 × 440).
    pub fn size(mut self, width: u32, height: u32) -> Self {
        self.size = Some((width, height));
        self
    }

    /// The panel alone as a figure.
    pub fn figure(&self) -> Result<Figure> {
        let default = if self.equal_aspect {
            (600, 600)
        } else {
            (720, 440)
        };
        svg_figure(self.size.unwrap_or(default), |root| self.draw_on(root))
    }

    /// The ranges the panel spans, from the points and the settings.
    fn ranges(&self, plot_px: (f64, f64)) -> Result<(Range<f64>, Range<f64>)> {
        if self.series.iter().all(|s| s.finite().next().is_none()) {
            return Err(Error::invalid(
                format!("panel '{}' series", self.title),
                self.series.len(),
                "need at least one finite point",
            ));
        }
        let pts = || self.series.iter().flat_map(|s| s.finite());
        let (x0, x1) = self.x_range.unwrap_or_else(|| min_max(pts().map(|p| p.0)));
        let (y0, y1) = self.y_range.unwrap_or_else(|| min_max(pts().map(|p| p.1)));
        if self.equal_aspect {
            // Data units per pixel: the larger need of the two axes, with 10 % to spare.
            let scale = 1.1
                * ((x1 - x0) / plot_px.0)
                    .max((y1 - y0) / plot_px.1)
                    .max(1e-12);
            let (cx, cy) = ((x0 + x1) / 2.0, (y0 + y1) / 2.0);
            let (hx, hy) = (scale * plot_px.0 / 2.0, scale * plot_px.1 / 2.0);
            return Ok(((cx - hx)..(cx + hx), (cy - hy)..(cy + hy)));
        }
        let x = x0..x1.max(x0 + 1e-9);
        if self.y_range.is_some() {
            return Ok((x, y0..y1.max(y0 + 1e-9)));
        }
        let span = (y1 - y0).max(1e-9);
        // Room for the legend: about a tenth of the height per entry, on the legend's side.
        let room = 0.1 * self.legend_entries() as f64 * span;
        let (below, above) = match self.legend {
            Corner::UpperLeft | Corner::UpperRight => (0.05 * span, 0.05 * span + room),
            Corner::LowerLeft | Corner::LowerRight => (0.05 * span + room, 0.05 * span),
            Corner::Hidden => (0.05 * span, 0.05 * span),
        };
        Ok((x, (y0 - below)..(y1 + above)))
    }

    fn legend_entries(&self) -> usize {
        self.series.iter().filter(|s| !s.label.is_empty()).count()
            + usize::from(self.shade.is_some())
    }

    /// Draws the panel on `area`: the title above, then the chart.
    fn draw_on<DB: DrawingBackend>(&self, area: &DrawingArea<DB, Shift>) -> Result<()> {
        let area = area
            .titled(&self.title, ("sans-serif", TITLE))
            .map_err(plot_err)?;
        let (w, h) = area.dim_in_pixel();
        let plot_px = (
            w.saturating_sub(2 * MARGIN + Y_AREA).max(1) as f64,
            h.saturating_sub(2 * MARGIN + X_AREA).max(1) as f64,
        );
        let (x, y) = self.ranges(plot_px)?;
        let (x_span, y_span) = (x.end - x.start, y.end - y.start);
        let mut chart = ChartBuilder::on(&area)
            .margin(MARGIN)
            .x_label_area_size(X_AREA)
            .y_label_area_size(Y_AREA)
            .build_cartesian_2d(x.clone(), y.clone())
            .map_err(plot_err)?;
        chart
            .configure_mesh()
            .x_desc(self.x_label.as_str())
            .y_desc(self.y_label.as_str())
            .x_label_formatter(&|v| tick_label(*v, x_span))
            .y_label_formatter(&|v| tick_label(*v, y_span))
            .light_line_style(WHITE.mix(0.0))
            .draw()
            .map_err(plot_err)?;
        if let Some(s) = &self.shade {
            chart
                .draw_series(std::iter::once(Rectangle::new(
                    [(s.from, y.start), (s.to, y.end)],
                    BLACK.mix(0.07).filled(),
                )))
                .map_err(plot_err)?
                .label(s.label.as_str())
                .legend(|(x, y)| {
                    Rectangle::new([(x, y - 5), (x + 18, y + 5)], BLACK.mix(0.15).filled())
                });
        }
        for (k, s) in self.series.iter().enumerate() {
            let color = PALETTE[s.color.unwrap_or(k) % PALETTE.len()];
            let drawn = match s.style {
                Style::Points => chart
                    .draw_series(s.finite().map(|p| Circle::new(p, 4, color.filled())))
                    .map_err(plot_err)?,
                Style::Dashed => chart
                    .draw_series(DashedLineSeries::new(
                        s.finite(),
                        8,
                        5,
                        color.stroke_width(2),
                    ))
                    .map_err(plot_err)?,
                _ => chart
                    .draw_series(LineSeries::new(s.finite(), line_style(s.style, color)))
                    .map_err(plot_err)?,
            };
            if s.label.is_empty() {
                continue;
            }
            let style = s.style;
            drawn
                .label(s.label.as_str())
                .legend(move |(x, y)| match style {
                    Style::Points => Circle::new((x + 9, y), 4, color.filled()).into_dyn(),
                    _ => PathElement::new(vec![(x, y), (x + 18, y)], line_style(style, color))
                        .into_dyn(),
                });
        }
        let position = match self.legend {
            Corner::UpperLeft => SeriesLabelPosition::UpperLeft,
            Corner::UpperRight => SeriesLabelPosition::UpperRight,
            Corner::LowerLeft => SeriesLabelPosition::LowerLeft,
            Corner::LowerRight => SeriesLabelPosition::LowerRight,
            Corner::Hidden => return Ok(()),
        };
        if self.legend_entries() > 0 {
            draw_legend(&mut chart, position)?;
        }
        Ok(())
    }
}

/// The stroke of a line series in `style`.
fn line_style(style: Style, color: RGBColor) -> ShapeStyle {
    match style {
        Style::Bold => color.stroke_width(3),
        Style::Faint => color.mix(0.35).stroke_width(2),
        _ => color.stroke_width(2),
    }
}

/// Panels side by side under one title, each 460 × 420 pixels (420 × 420 if equal-aspect).
///
/// ```
/// use rlbook::plot::{panels, Panel, Series};
/// let up = Panel::new("rising", "t", "y").series(Series::line("t", vec![(0.0, 0.0), (1.0, 1.0)]));
/// let down = Panel::new("falling", "t", "y").series(Series::line("−t", vec![(0.0, 0.0), (1.0, -1.0)]));
/// let fig = panels("Two panels", &[up, down]).unwrap();
/// assert!(fig.svg.contains("falling"));
/// ```
pub fn panels(title: &str, panels: &[Panel]) -> Result<Figure> {
    if panels.is_empty() {
        return Err(Error::invalid("panels", 0, "need at least one panel"));
    }
    let square = panels.iter().all(|p| p.equal_aspect);
    let (w, h) = if square { (420, 450) } else { (460, 450) };
    svg_figure((w * panels.len() as u32, h), |root| {
        let root = root.titled(title, ("sans-serif", 20)).map_err(plot_err)?;
        for (area, panel) in root.split_evenly((1, panels.len())).iter().zip(panels) {
            panel.draw_on(area)?;
        }
        Ok(())
    })
}

/// Lines over the probability ratio `r ∈ [0, 2]` with the clip range `[1 − ε, 1 + ε]` shaded
/// ([`Panel::ratio`]), legend top left.
///
/// ```
/// use rlbook::plot::{ratio_plot, Series, Style};
/// let eps = 0.2;
/// let r: Vec<f64> = (0..=200).map(|i| i as f64 / 100.0).collect();
/// let clip = r.iter().map(|&r| (r, (r * 1.0f64).min(r.clamp(1.0 - eps, 1.0 + eps)))).collect();
/// let plain = r.iter().map(|&r| (r, r)).collect();
/// let fig = ratio_plot("L^CLIP for Â = 1", "L^CLIP", eps, vec![
///     Series::new("min(r Â, clip(r) Â)", clip, Style::Bold),
///     Series::new("r Â", plain, Style::Faint).color(0),
/// ]).unwrap();
/// assert!(fig.svg.contains("clip range"));
/// ```
pub fn ratio_plot(title: &str, y_label: &str, eps: f64, series: Vec<Series>) -> Result<Figure> {
    if !(eps > 0.0 && eps < 1.0) {
        return Err(Error::invalid("eps", eps, "must be in (0, 1)"));
    }
    Panel::ratio(title, y_label, eps).all(series).figure()
}
