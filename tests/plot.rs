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
    assert!(fig.svg.contains("two seeds (n=2)") && fig.svg.contains("iteration"));
    assert!(fig.svg.contains("<polygon"), "the 2-run curve needs a band");
    let dir = common::TempDir::new("plot");
    let path = dir.join("sub/fig.svg");
    fig.save(&path).unwrap();
    assert_eq!(std::fs::read_to_string(&path).unwrap(), fig.svg);
    let leftovers: Vec<_> = std::fs::read_dir(dir.join("sub")).unwrap().collect();
    assert_eq!(leftovers.len(), 1, "no temporary file may remain");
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
