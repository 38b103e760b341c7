//! Where a chart's legend goes: the first corner of the plotting area its box leaves clear of
//! the data, or, when every corner is taken, above the data in room made for it.

use plotters::prelude::*;

use super::{plot_err, Layout};
use crate::error::Result;

/// What the data covers at one x: the vertical extent `[lo, hi]` (a point of a line when
/// `lo = hi`, a band or a bar otherwise), all in data units.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Extent {
    pub x: f64,
    pub lo: f64,
    pub hi: f64,
}

impl Extent {
    /// A point of a line.
    pub fn point(x: f64, y: f64) -> Self {
        Extent { x, lo: y, hi: y }
    }
}

/// The extents of a polyline through `points` (x increasing or not), with points added between
/// neighbours so that a steep segment through a corner is seen even between two samples.
pub(crate) fn polyline(points: &[(f64, f64)]) -> Vec<Extent> {
    let mut out = Vec::with_capacity(points.len() * 8);
    for w in points.windows(2) {
        let ((x0, y0), (x1, y1)) = (w[0], w[1]);
        for i in 0..8 {
            let t = i as f64 / 8.0;
            out.push(Extent::point(x0 + t * (x1 - x0), y0 + t * (y1 - y0)));
        }
    }
    if let Some(&(x, y)) = points.last() {
        out.push(Extent::point(x, y));
    }
    out.retain(|e| e.x.is_finite() && e.lo.is_finite() && e.hi.is_finite());
    out
}

/// The legend's box in pixels for `entries` labels whose longest has `chars` characters, as
/// plotters lays it out (text about 10 px high in the SVG, 15 px a line, a 30 px marker column,
/// 10 px margins), with a character taken as 6 px, a little wider than the average.
pub(crate) fn legend_px(entries: usize, chars: usize) -> (f64, f64) {
    ((6 * chars + 50) as f64, (15 * entries + 20) as f64)
}

/// The size in pixels of the plotting area a chart with `layout` gets on a `size` canvas with a
/// caption (measured by laying it out on a scratch canvas).
pub(crate) fn plot_px(size: (u32, u32), layout: &Layout, captioned: bool) -> Result<(f64, f64)> {
    let mut scratch = String::new();
    let root = SVGBackend::with_string(&mut scratch, size).into_drawing_area();
    let mut builder = ChartBuilder::on(&root);
    if captioned {
        builder.caption("x", ("sans-serif", layout.caption));
    }
    let chart = builder
        .margin(layout.margin)
        .x_label_area_size(layout.x_labels)
        .y_label_area_size(layout.y_labels)
        .build_cartesian_2d(0.0..1.0, 0.0..1.0)
        .map_err(plot_err)?;
    let (w, h) = chart.plotting_area().dim_in_pixel();
    Ok((w.max(1) as f64, h.max(1) as f64))
}

/// The corners in the order they are tried: the upper ones first (most curves start low or
/// end high, and a legend reads best at the top), then the lower ones.
const CORNERS: [SeriesLabelPosition; 4] = [
    SeriesLabelPosition::UpperRight,
    SeriesLabelPosition::UpperLeft,
    SeriesLabelPosition::LowerRight,
    SeriesLabelPosition::LowerLeft,
];

/// The legend's place and the y range that leaves it room: the first corner whose box (`box_px`
/// on a plotting area of `plot_px`, 5 px in from its edges as plotters puts it) covers none of
/// `data`; if every corner covers some, the y range grows upwards until the box fits above the
/// data, top right.
pub(crate) fn place(
    data: &[Extent],
    (x0, x1): (f64, f64),
    (y0, y1): (f64, f64),
    box_px: (f64, f64),
    plot_px: (f64, f64),
) -> (SeriesLabelPosition, (f64, f64)) {
    let (bw, bh) = ((box_px.0 + 10.0) / plot_px.0, (box_px.1 + 10.0) / plot_px.1);
    let fx = |x: f64| (x - x0) / (x1 - x0);
    let fy = |y: f64| (y - y0) / (y1 - y0);
    let covers = |corner: &SeriesLabelPosition| {
        let (left, bottom) = match corner {
            SeriesLabelPosition::UpperLeft => (0.0, 1.0 - bh),
            SeriesLabelPosition::LowerRight => (1.0 - bw, 0.0),
            SeriesLabelPosition::LowerLeft => (0.0, 0.0),
            _ => (1.0 - bw, 1.0 - bh),
        };
        data.iter().any(|e| {
            let x = fx(e.x);
            x >= left && x <= left + bw && fy(e.hi) >= bottom && fy(e.lo) <= bottom + bh
        })
    };
    if let Some(corner) = CORNERS.iter().find(|c| !covers(c)) {
        return (corner.clone(), (y0, y1));
    }
    // The data's top, as a fraction of the range, is at most 1: stretch the range so that it
    // ends below the box.
    let top = data.iter().map(|e| fy(e.hi)).fold(0.0, f64::max).min(1.0);
    let scale = (top / (0.98 - bh).max(0.2)).max(1.0);
    (
        SeriesLabelPosition::UpperRight,
        (y0, y0 + (y1 - y0) * scale),
    )
}
