//! The learning-curve figure: valid SVG with a band per multi-run curve, atomic save.

mod common;

use rlbook::plot::{learning_curves, Curve};

#[test]
fn learning_curve_svg_has_line_band_and_labels() {
    let x: Vec<f64> = (0..10).map(f64::from).collect();
    let runs = vec![
        x.iter().map(|v| v * 2.0).collect(),
        x.iter().map(|v| v * 2.0 + 1.0).collect(),
    ];
    let a = Curve::new("two seeds", x.clone(), runs).unwrap();
    let b = Curve::new("one seed", x.clone(), vec![x.clone()]).unwrap();
    assert_eq!(a.mean()[3], 6.5);
    assert_eq!(a.std()[3], 0.5);
    let fig = learning_curves("test", "iteration", "return", &[a, b]).unwrap();
    assert!(fig.svg.starts_with("<svg"));
    assert!(fig.svg.contains("two seeds") && fig.svg.contains("iteration"));
    assert!(!fig.svg.contains("(n="), "legends carry no run count");
    assert!(
        fig.svg.contains("shaded: mean ± s.e. over 2 runs"),
        "the legend says what the band is"
    );
    assert!(fig.svg.contains("<polygon"), "the 2-run curve needs a band");
    let dir = common::TempDir::new("plot");
    let path = dir.join("sub/fig.svg");
    fig.save(&path).unwrap();
    assert_eq!(std::fs::read_to_string(&path).unwrap(), fig.svg);
    let leftovers: Vec<_> = std::fs::read_dir(dir.join("sub")).unwrap().collect();
    assert_eq!(leftovers.len(), 1, "no temporary file may remain");
}

#[test]
fn the_band_is_the_standard_error_clipped_to_the_bounds() {
    let x = vec![0.0, 1.0];
    let runs = vec![vec![0.0, 1.0], vec![2.0, 1.0], vec![1.0, 4.0]];
    let curve = Curve::new("c", x, runs).unwrap();
    // At x = 0: values 0, 2, 1, mean 1, s = 1, s.e. = 1/√3.
    let se = 1.0 / 3f64.sqrt();
    assert!((curve.standard_error()[0] - se).abs() < 1e-15);
    let (mean, lo, hi) = curve.band();
    assert_eq!(mean[0], 1.0);
    assert!((lo[0] - (1.0 - se)).abs() < 1e-15 && (hi[0] - (1.0 + se)).abs() < 1e-15);
    // A quantity in [0.5, 2.5]: the band stops at the bounds, the mean does not move.
    let (mean, lo, hi) = curve.clone().bounded(0.5, 2.5).band();
    assert_eq!((mean[1], lo[0], hi[1]), (2.0, 0.5, 2.5));
    assert!(lo[1] > 0.5 && hi[0] < 2.5);
}

#[test]
fn the_legend_goes_to_a_corner_the_curves_leave_free() {
    // A rising line leaves the upper left and the lower right free: the legend takes the
    // upper left (the first free corner in the order upper right, upper left, ...).
    let x: Vec<f64> = (0..50).map(f64::from).collect();
    let rising = Curve::new("rising", x.clone(), vec![x.clone()]).unwrap();
    let fig = learning_curves("t", "x", "y", &[rising]).unwrap();
    let label_x = |svg: &str, text: &str| -> f64 {
        let at = svg.find(&format!(">\n{text}\n</text>")).unwrap();
        let tag = &svg[svg[..at].rfind("<text").unwrap()..at];
        let x = tag.split("x=\"").nth(1).unwrap();
        x[..x.find('"').unwrap()].parse().unwrap()
    };
    assert!(
        label_x(&fig.svg, "rising") < 360.0,
        "legend on the left half"
    );
}

#[test]
fn mismatched_curve_is_a_clear_error() {
    let err = Curve::new("bad", vec![0.0, 1.0], vec![vec![1.0]])
        .unwrap_err()
        .to_string();
    assert_eq!(
        err,
        "curve 'bad' runs[0].len() = 1: must equal the number of x positions 2"
    );
    assert!(learning_curves("t", "x", "y", &[]).is_err());
}
