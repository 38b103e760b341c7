//! The conceptual diagrams and the labs' plot helpers: each diagram's numbers are what the
//! library computes (KL contours, PPO's objective, the models' rollouts), and the helpers
//! refuse bad input with a one-line error naming the field.

use rlbook::experiments::diagrams::{
    clip_objective, dyna_loop_figure, fisher_ellipse, model_drift, ppo_clip_figure, step_kl,
    trust_region_example,
};
use rlbook::experiments::{make_figures, Selection};
use rlbook::plot::{heat_maps, panels, tick_label, ColorScale, HeatGrid, Panel, Series};

use nalgebra::{DMatrix, DVector};

#[test]
fn tick_labels_read_as_people_write_numbers() {
    for (value, span, label) in [
        (50_000.0, 200_000.0, "50k"),
        (1_500.0, 5_000.0, "1500"),
        (15_000.0, 50_000.0, "15k"),
        (-1400.0, 1500.0, "−1400"),
        (1_000_000.0, 2_000_000.0, "1M"),
        (600.0, 1000.0, "600"),
        (3.0, 10.0, "3"),
        (0.25, 1.0, "0.25"),
        (0.5, 1.0, "0.5"),
        (-2.0, 10.0, "−2"),
        (1e-17, 1.0, "0"),
        (0.001, 0.01, "0.001"),
        (0.001, 0.004, "1e-3"),
        (-0.0001, 10.0, "0"),
    ] {
        assert_eq!(tick_label(value, span), label, "value {value}, span {span}");
    }
}

#[test]
fn the_trust_region_curves_lie_where_they_say() {
    let tr = trust_region_example(0.05, 64).unwrap();
    let f = &tr.fisher;
    // Every ellipse point has ½ ΔᵀFΔ = δ.
    for &(a, b) in &tr.ellipse {
        let d = DVector::from_vec(vec![a, b]);
        assert!((0.5 * d.dot(&(f * &d)) - tr.delta).abs() < 1e-12);
    }
    // The natural step is on the ellipse and the Euclidean step has the same length.
    let q = 0.5 * tr.natural_step.dot(&(f * &tr.natural_step));
    assert!((q - tr.delta).abs() < 1e-12);
    assert!((tr.euclidean_step.norm() - tr.radius).abs() < 1e-12);
    // The ball through the natural step reaches far outside the KL region: its best step costs
    // about three times δ, while the natural step stays within 20 % of δ.
    assert!(tr.kl_euclidean > 2.5 * tr.delta, "{}", tr.kl_euclidean);
    assert!(
        (tr.kl_natural / tr.delta - 1.0).abs() < 0.2,
        "{}",
        tr.kl_natural
    );
    assert!(tr.kl_on_circle.0 < tr.delta && tr.kl_on_circle.1 > tr.delta);
    // The exact contour is where the exact KL is δ (50 bisections).
    let states: Vec<f64> = (0..50).map(|i| 3.0 + 4.0 * i as f64 / 49.0).collect();
    let obs = DMatrix::from_row_slice(1, 50, &states);
    let mut policy = rlbook::policy::MlpPolicy::linear_gaussian(1, 1, 0.0).unwrap();
    policy
        .set_params(&DVector::from_vec(vec![0.7, 0.0]))
        .unwrap();
    for &(a, b) in tr.exact.iter().step_by(8) {
        let kl = step_kl(&policy, &obs, &DVector::from_vec(vec![a, b])).unwrap();
        assert!((kl - tr.delta).abs() < 1e-9, "{kl}");
    }
}

#[test]
fn a_singular_fisher_is_refused_by_name() {
    let f = DMatrix::from_row_slice(2, 2, &[1.0, 0.0, 0.0, 0.0]);
    let e = fisher_ellipse(&f, 0.05, 10).unwrap_err().to_string();
    assert!(e.contains("fisher eigenvalues"), "{e}");
    let e = fisher_ellipse(&DMatrix::identity(2, 2), -1.0, 10)
        .unwrap_err()
        .to_string();
    assert!(e.contains("delta"), "{e}");
}

#[test]
fn the_clipped_objective_is_min_of_the_two_terms() {
    let eps = 0.2;
    for adv in [1.0, -1.0, 2.5] {
        let (clipped, plain) = clip_objective(adv, eps, 200);
        for ((r, l), (_, u)) in clipped.iter().zip(&plain) {
            let expected = (r * adv).min(r.clamp(1.0 - eps, 1.0 + eps) * adv);
            assert!(
                (l - expected).abs() < 1e-12,
                "r {r}, Â {adv}: {l} vs {expected}"
            );
            assert!(l <= u, "L^CLIP is a lower bound of r Â");
        }
    }
    assert!(ppo_clip_figure(0.2).unwrap().svg.contains("clip range"));
}

#[test]
fn the_learned_models_drift_from_the_real_pendulum() {
    let d = model_drift("pendulum", 1, 40).unwrap();
    assert_eq!(d.truth.len(), 41);
    assert_eq!(
        d.truth[0], d.models[0].1[0],
        "every rollout starts at the real state"
    );
    for (label, e) in &d.errors {
        assert_eq!(e.len(), 40);
        assert!(
            e[39] > 5.0 * e[0],
            "{label}: error {} at k = 1, {} at k = 40",
            e[0],
            e[39]
        );
    }
    let e = model_drift("pendulum", 1, 0).unwrap_err().to_string();
    assert!(e.contains("horizon"), "{e}");
}

#[test]
fn the_diagrams_are_deterministic() {
    assert_eq!(dyna_loop_figure().unwrap(), dyna_loop_figure().unwrap());
    let dir = std::env::temp_dir().join(format!("rlbook-diagrams-{}", std::process::id()));
    let first = make_figures(Selection::Named("trust_region"), &dir).unwrap();
    let bytes: Vec<Vec<u8>> = first.iter().map(|p| std::fs::read(p).unwrap()).collect();
    let again = make_figures(Selection::Named("trust_region"), &dir).unwrap();
    for (p, b) in again.iter().zip(&bytes) {
        assert_eq!(&std::fs::read(p).unwrap(), b, "{}", p.display());
    }
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn the_plot_helpers_refuse_bad_input_by_name() {
    let e = HeatGrid::new("V", 2, 3, vec![0.0; 5])
        .unwrap_err()
        .to_string();
    assert!(e.contains("values.len()") && e.contains('5'), "{e}");
    let g = HeatGrid::new("V", 1, 2, vec![0.0, 0.0]).unwrap();
    let e = heat_maps("", "V", &[g], ColorScale::Log { decades: 4.0 })
        .unwrap_err()
        .to_string();
    assert!(e.contains("log colour scale"), "{e}");
    let e = Panel::new("empty", "x", "y")
        .figure()
        .unwrap_err()
        .to_string();
    assert!(e.contains("panel 'empty' series"), "{e}");
    assert!(panels("none", &[]).is_err());
    let one = Panel::new("p", "x", "y").series(Series::line("l", vec![(0.0, 1.0), (1.0, 2.0)]));
    assert!(panels("one", &[one]).unwrap().svg.contains("<svg"));
}

#[test]
fn a_heat_map_draws_walls_marks_and_a_log_colour_bar() {
    let maze = rlbook::env::tabular::GridMaze::dyna_maze();
    let n = maze.rows() * maze.cols();
    let v: Vec<f64> = (0..n).map(|s| 0.95f64.powi((n - s) as i32)).collect();
    let grid = HeatGrid::maze("V", &maze, v).unwrap();
    assert_eq!(grid.marks.len(), 2);
    assert!(grid.blocked.iter().all(|&s| maze.is_wall(s)));
    let fig = heat_maps("", "V(x)", &[grid], ColorScale::Log { decades: 4.0 }).unwrap();
    let texts: Vec<&str> = fig.svg.lines().map(str::trim).collect();
    for label in ["10⁻¹", "10⁻⁴", "S", "G", "0"] {
        assert!(texts.contains(&label), "no text '{label}' in the heat map");
    }
}
