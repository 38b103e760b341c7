//! Chapter 7 — policy-aware model learning on finite MDPs. The lecture's claims, checked:
//!
//! - the PAML loss `‖∇J_P(π) − ∇J_P̂(π)‖²` is 0 at `P̂ = P` and positive at a perturbed model;
//! - its analytic gradient (through `(I − γP̂_π)⁻¹`) matches central finite differences;
//! - gradient descent on it decreases it monotonically, and reaches 0 when `P` is representable;
//! - closed loop with exact gradients: under aggregation PAML's policy improves at least as fast
//!   as MLE's; with the tabular class the two agree;
//! - the comparison: decision-aware models earn at least the MLE's return under aggregation,
//!   and every method ties with the tabular class;
//! - bad inputs are refused by name.
//!
//! Every random draw comes from a fixed seed; the tolerances are derived at each assert.

mod common;

use nalgebra::{DMatrix, DVector};
use rand::RngExt;

use rlbook::env::tabular::chain;
use rlbook::env::tabular::FiniteMdp;
use rlbook::exact::logit_gradient;
use rlbook::experiments::common::chain_classes;
use rlbook::mbrl::model_class::{BlockClass, TransitionCounts};
use rlbook::mbrl::paml::*;
use rlbook::seeded;

/// A softmax policy with logits `N(0, 1)` per entry, from `seed`.
fn random_policy(n: usize, na: usize, seed: u64) -> DMatrix<f64> {
    let mut rng = seeded(seed);
    softmax_policy(&DMatrix::from_fn(n, na, |_, _| {
        rng.random::<f64>() * 2.0 - 1.0
    }))
}

/// The tabular model whose logits are `ln P` (floored at `1e-300` where `P = 0`).
fn true_tabular(mdp: &FiniteMdp) -> SoftmaxBlockModel {
    let class = BlockClass::tabular(mdp.n_states());
    let mle = class
        .fit_mle(&TransitionCounts::expected(mdp, 1.0))
        .unwrap();
    SoftmaxBlockModel::from_model(&mle, mdp.n_actions(), 1e-300).unwrap()
}

#[test]
fn loss_is_zero_at_the_true_model_and_positive_when_perturbed() {
    for (mdp, seed) in [(chain(), 1), (FiniteMdp::random(6, 3, 0.9, 7).unwrap(), 2)] {
        let pi = random_policy(mdp.n_states(), mdp.n_actions(), seed);
        let target = logit_gradient(&mdp, &pi).unwrap();
        let exact = true_tabular(&mdp);
        // P̂ reproduces P to ~1e-16 per entry (the 1e-300 floor is invisible), so the two
        // gradients agree to a few ulps of their ~1e-1 entries: L ~ 1e-30, far below 1e-12.
        let l0 = paml_loss(&exact, &mdp, &pi, &target).unwrap();
        assert!(l0 <= 1e-12, "L(P) = {l0}");
        // Perturb one pair's logits by 0.5: its next-state distribution moves by O(0.1), so
        // the gradient moves by O(0.01) and L = O(1e-4) — far above 1e-12.
        let mut logits = exact.logits().to_vec();
        let x = mdp.n_states() / 2;
        logits[x * mdp.n_actions()] = logits[x * mdp.n_actions()].map(|w| w.max(-5.0));
        logits[x * mdp.n_actions()][0] += 2.0;
        let perturbed =
            SoftmaxBlockModel::from_logits(exact.class(), mdp.n_actions(), logits).unwrap();
        let l1 = paml_loss(&perturbed, &mdp, &pi, &target).unwrap();
        println!("L(P) = {l0:e}, L(perturbed) = {l1:e}");
        assert!(l1 > 1e-6, "L(perturbed) = {l1}");
    }
}

#[test]
fn analytic_gradient_matches_central_differences() {
    let cases = [
        (chain(), chain_classes()[1].1.clone(), 3),
        (chain(), chain_classes()[0].1.clone(), 4),
        (
            FiniteMdp::random(7, 3, 0.8, 11).unwrap(),
            BlockClass::contiguous(7, 3).unwrap(),
            5,
        ),
    ];
    for (mdp, class, seed) in cases {
        let (n, na) = (mdp.n_states(), mdp.n_actions());
        let pi = random_policy(n, na, seed);
        let target = logit_gradient(&mdp, &pi).unwrap();
        let mut rng = seeded(seed + 100);
        let logits = (0..n * na)
            .map(|_| DVector::from_fn(class.n_blocks(), |_, _| rng.random::<f64>() * 2.0 - 1.0))
            .collect();
        let model = SoftmaxBlockModel::from_logits(&class, na, logits).unwrap();
        let (loss, grad) = paml_loss_and_gradient(&model, &mdp, &pi, &target).unwrap();
        assert_eq!(loss, paml_loss(&model, &mdp, &pi, &target).unwrap());
        let h = 1e-5;
        let mut worst: f64 = 0.0;
        let scale = grad.iter().map(|g| g.amax()).fold(0.0, f64::max);
        for i in 0..n * na {
            for k in 0..class.n_blocks() {
                let bump = |d: f64| {
                    let mut l = model.logits().to_vec();
                    l[i][k] += d;
                    let m = SoftmaxBlockModel::from_logits(&class, na, l).unwrap();
                    paml_loss(&m, &mdp, &pi, &target).unwrap()
                };
                let fd = (bump(h) - bump(-h)) / (2.0 * h);
                worst = worst.max((fd - grad[i][k]).abs());
            }
        }
        // The central difference errs by h²/6 |∂³L| + ε_mach |L| / h. The loss is a squared
        // norm of O(0.3) entries whose logit derivatives are bounded (softmax's are ≤ 1/4), so
        // |∂³L| = O(1) and both terms are ~1e-11 at h = 1e-5 (measured: ≤ 4e-12). 1e-9 leaves a
        // 100× margin; a wrong derivation errs by the gradient's own size, ~1e-3 here.
        println!("L = {loss:e}, max |∂L| = {scale:e}, worst FD error = {worst:e}");
        assert!(
            worst <= 1e-9,
            "worst FD error {worst:e} (max |∂L| = {scale:e})"
        );
        assert!(
            scale > 1e-4,
            "a vanishing gradient would make the check vacuous"
        );
    }
}

#[test]
fn fitting_decreases_the_loss_and_reaches_zero_in_the_tabular_class() {
    let mdp = chain();
    let pi = random_policy(mdp.n_states(), mdp.n_actions(), 1);
    let target = logit_gradient(&mdp, &pi).unwrap();
    for (name, class) in chain_classes() {
        let start = SoftmaxBlockModel::uniform(&class, mdp.n_actions());
        let config = PamlFitConfig {
            // The tabular fit needs ~2500 steps from the uniform start; the aggregated one
            // plateaus long before 500.
            max_iters: if name == "tabular" { 3000 } else { 500 },
            loss_tol: 1e-10,
            ..PamlFitConfig::default()
        };
        let fit = fit_paml(&start, &mdp, &pi, &target, &config).unwrap();
        let last = *fit.losses.last().unwrap();
        println!(
            "{name}: L {:e} -> {last:e} in {} steps ({} evaluations, {:?})",
            fit.losses[0],
            fit.losses.len() - 1,
            fit.evaluations,
            fit.stop
        );
        // The line search accepts only decreasing steps: monotone with no tolerance at all.
        assert!(
            fit.losses.windows(2).all(|w| w[1] < w[0]),
            "{name}: not monotone"
        );
        assert_eq!(last, paml_loss(&fit.model, &mdp, &pi, &target).unwrap());
        if name == "tabular" {
            // P is representable, so the optimum is 0: the fit must get to the stopping
            // tolerance, 1e-10, i.e. the model's gradient matches to 1e-5 in norm.
            assert_eq!(fit.stop, PamlStop::Loss, "tabular fit stopped early");
            assert!(last <= 1e-10);
        } else {
            // Aggregated: the model's visitation η is constant on each block (its columns of
            // P̂_π are), so the true gradient is out of reach; the fit must still cut the
            // loss well down from the uniform start (measured: by a factor 3.7).
            assert!(
                last < 0.5 * fit.losses[0],
                "{name}: {last} from {}",
                fit.losses[0]
            );
        }
    }
}

/// Initial policies in the closed-loop tests (10 for the book; 6 keep the file under ~10 s).
const RUNS_HERE: usize = 6;

/// Every planner's closed loop on both chain classes, computed once for the two tests using it.
fn sweep() -> &'static [rlbook::experiments::ch07::ClosedLoopCell] {
    use rlbook::experiments::ch07::*;
    static CELLS: std::sync::OnceLock<Vec<ClosedLoopCell>> = std::sync::OnceLock::new();
    CELLS.get_or_init(|| {
        let planners = [
            Planner::Mle,
            Planner::Vaml,
            Planner::Paml,
            Planner::TrueModel,
        ];
        closed_loop_sweep(&planners, CHAIN_ITERATIONS, RUNS_HERE, 1).unwrap()
    })
}

#[test]
fn closed_loop_paml_improves_at_least_as_fast_as_mle_and_they_agree_when_tabular() {
    use rlbook::experiments::ch07::*;
    use rlbook::stats::mean_se;
    let runs = RUNS_HERE;
    let cells = sweep();
    let get = |class: &str, p: Planner| {
        cells
            .iter()
            .find(|c| c.class == class && c.planner == p)
            .unwrap()
    };
    // Aggregated: paired by initial policy, the PAML − MLE gap in true J at every iteration.
    // "At least as fast" holds if the mean gap minus three standard errors is ≥ 0 at every
    // iteration (a one-sided z-test at ~0.1% per iteration; the gaps at t = 0 are exactly 0).
    let (mle, paml) = (
        get("aggregated", Planner::Mle),
        get("aggregated", Planner::Paml),
    );
    for t in 0..=CHAIN_ITERATIONS {
        let gap: Vec<f64> = (0..runs)
            .map(|r| paml.runs[r].true_return[t] - mle.runs[r].true_return[t])
            .collect();
        let (m, se) = mean_se(&gap);
        assert!(m - 3.0 * se >= -1e-12, "t = {t}: gap {m} ± {se}");
    }
    let (j_mle, se_mle) = final_return(mle);
    let (j_paml, se_paml) = final_return(paml);
    println!("aggregated: MLE {j_mle:.4} ± {se_mle:.4}, PAML {j_paml:.4} ± {se_paml:.4}");
    // And strictly better at the end: the final gap exceeds 3 standard errors of both means.
    assert!(j_paml - j_mle > 3.0 * (se_mle.powi(2) + se_paml.powi(2)).sqrt());

    // Tabular: the MLE is P itself, and PAML refits until its gradient matches the true one.
    let (mle, paml) = (get("tabular", Planner::Mle), get("tabular", Planner::Paml));
    let worst = (0..runs)
        .flat_map(|r| {
            let (a, b) = (&mle.runs[r].true_return, &paml.runs[r].true_return);
            a.iter()
                .zip(b)
                .map(|(x, y)| (x - y).abs())
                .collect::<Vec<_>>()
        })
        .fold(0.0, f64::max);
    let first_loss = paml.runs.iter().map(|r| r.paml_loss[0]).fold(0.0, f64::max);
    println!("tabular: max |J_PAML − J_MLE| = {worst:e}, largest first refit loss {first_loss:e}");
    // With one PG step per refit, PAML's step differs from the true one only by its fit
    // residual (gradient error √L ≤ 2e-3 after the first fit, larger for a warm refit of 40
    // steps after a big policy move); the two runs drift apart mid-course and meet again at the
    // optimum. Measured: at most 0.05 over the run, 5e-4 at the end. Assert 0.1 (3% of J*)
    // over the run and 0.01 (0.3% of J*) at the end, per initial policy.
    assert!(worst <= 0.1, "tabular planners disagree by {worst}");
    for r in 0..runs {
        let gap =
            mle.runs[r].true_return[CHAIN_ITERATIONS] - paml.runs[r].true_return[CHAIN_ITERATIONS];
        assert!(gap.abs() <= 0.01, "run {r}: final gap {gap}");
    }
}

#[test]
fn bad_inputs_are_refused_by_name() {
    let mdp = chain();
    let (n, na) = (mdp.n_states(), mdp.n_actions());
    let class = BlockClass::contiguous(n, 5).unwrap();
    let pi = random_policy(n, na, 1);
    let target = logit_gradient(&mdp, &pi).unwrap();
    let model = SoftmaxBlockModel::uniform(&class, na);
    let err = |r: rlbook::Result<f64>| r.unwrap_err().to_string();

    let short = vec![DVector::zeros(5); 3];
    let e = SoftmaxBlockModel::from_logits(&class, na, short).unwrap_err();
    assert!(e.to_string().contains("logits"), "{e}");
    let mut nan = vec![DVector::zeros(5); n * na];
    nan[7][2] = f64::NAN;
    let e = SoftmaxBlockModel::from_logits(&class, na, nan).unwrap_err();
    assert!(e.to_string().contains("logits[7]"), "{e}");
    let mle = class
        .fit_mle(&TransitionCounts::expected(&mdp, 1.0))
        .unwrap();
    let e = SoftmaxBlockModel::from_model(&mle, na, 0.0).unwrap_err();
    assert!(e.to_string().contains("floor"), "{e}");

    let wrong = DMatrix::zeros(n, na + 1);
    assert!(err(paml_loss(&model, &mdp, &pi, &wrong)).contains("target"));
    let bad_pi = DMatrix::from_element(n, na, 0.7);
    assert!(err(paml_loss(&model, &mdp, &bad_pi, &target)).contains("pi["));

    let mut spec = mdp.to_spec();
    spec.gamma = 1.0;
    let undiscounted = FiniteMdp::new(spec).unwrap();
    assert!(err(paml_loss(&model, &undiscounted, &pi, &target)).contains("gamma"));
    let mut spec = mdp.to_spec();
    spec.terminal = vec![19];
    spec.initial = (0..n)
        .map(|x| if x < 19 { 1.0 / 19.0 } else { 0.0 })
        .collect();
    let episodic = FiniteMdp::new(spec).unwrap();
    assert!(err(paml_loss(&model, &episodic, &pi, &target)).contains("mdp"));
    let other = SoftmaxBlockModel::uniform(&BlockClass::tabular(4), na);
    assert!(err(paml_loss(&other, &mdp, &pi, &target)).contains("model"));

    let config = PamlFitConfig {
        initial_step: 0.0,
        ..PamlFitConfig::default()
    };
    let e = fit_paml(&model, &mdp, &pi, &target, &config).unwrap_err();
    assert!(e.to_string().contains("initial_step"), "{e}");

    let q = vec![DVector::from_element(5, 0.3); n * na];
    let e = rlbook::mbrl::model_class::BlockModel::from_q(&class, na, q).unwrap_err();
    assert!(e.to_string().contains("q[0]"), "{e}");
}

#[test]
fn comparison_decision_aware_beats_mle_under_aggregation_and_all_tie_when_tabular() {
    use rlbook::experiments::ch07::*;
    use rlbook::stats::mean_se;
    let rows = comparison(sweep()).unwrap();
    let row = |class: &str, method: &str, pg: bool| {
        rows.iter()
            .find(|r| r.class == class && r.method == method && (r.returns.len() > 1) == pg)
            .unwrap_or_else(|| panic!("no row {class} {method} pg={pg}"))
    };
    let j_star = {
        let mdp = chain();
        let q = rlbook::exact::q_star(&mdp, 1e-10).unwrap();
        rlbook::exact::expected_return(&mdp, &rlbook::exact::greedy_policy(&q)).unwrap()
    };
    // Value-based planners are deterministic (population counts, no seed): the ordering is
    // exact. VAML and IterVAML beat the MLE under aggregation (measured 2.41 and 2.51 vs 1.10).
    let greedy = |class, m| row(class, m, false).returns[0];
    for m in ["VAML", "IterVAML"] {
        assert!(
            greedy("aggregated", m) > greedy("aggregated", "MLE"),
            "{m} vs MLE"
        );
    }
    // PG planners start from random policies: PAML's mean beats MLE's and VAML's by more than
    // three standard errors of the difference (independent means; the runs are paired, which
    // would only shrink the error).
    let pg = |class, m| mean_se(&row(class, m, true).returns);
    let (paml, paml_se) = pg("aggregated", "PAML");
    for m in ["MLE", "VAML"] {
        let (j, se) = pg("aggregated", m);
        println!("aggregated PG: PAML {paml:.4} ± {paml_se:.4}, {m} {j:.4} ± {se:.4}");
        assert!(
            paml - j > 3.0 * (paml_se.powi(2) + se.powi(2)).sqrt(),
            "PAML vs {m}"
        );
    }
    // Tabular: the MLE and VAML models are P itself, and all three value-based planners find
    // the optimal policy (value iteration to 1e-10 leaves no tie to break differently).
    for m in ["MLE", "VAML", "IterVAML"] {
        assert!((greedy("tabular", m) - j_star).abs() < 1e-9, "{m}");
    }
    // The PG planners agree run by run: MLE and VAML are exactly the true model's PG; PAML is
    // within its fit residual (the closed-loop test's 0.01, 0.3% of J*).
    let truth = &row("tabular", "true model", true).returns;
    for m in ["MLE", "VAML", "PAML"] {
        let tol = if m == "PAML" { 0.01 } else { 1e-9 };
        for (a, b) in row("tabular", m, true).returns.iter().zip(truth) {
            assert!((a - b).abs() <= tol, "tabular {m}: {a} vs {b}");
        }
    }
}

#[test]
fn cli_train_paml_writes_metrics_and_refuses_what_it_does_not_take() {
    use common::{rlbook, stderr, stdout};
    let out = common::TempDir::new("ch07-paml");
    let o = rlbook(&[
        "train",
        "paml",
        "--iters",
        "3",
        "--blocks",
        "5",
        "--seed",
        "2",
        "--out",
        out.arg(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stdout(&o).contains("paml on the chain (5 blocks)"));
    let csv = std::fs::read_to_string(out.join("metrics.csv")).unwrap();
    let lines: Vec<&str> = csv.lines().collect();
    assert_eq!(lines[0], "iteration,paml_return,mle_return,paml_loss");
    assert_eq!(lines.len(), 4, "{csv}");
    // The same numbers as the library's closed loop from the same seed.
    let runs = rlbook::mbrl::paml::run_on_chain(&rlbook::mbrl::paml::ChainRunConfig {
        seed: 2,
        blocks: 5,
        iterations: 3,
        ..Default::default()
    })
    .unwrap();
    let last: Vec<f64> = lines[3].split(',').map(|v| v.parse().unwrap()).collect();
    assert!((last[1] - runs[2].paml_return).abs() <= 1e-12 * runs[2].paml_return.abs());
    let summary = std::fs::read_to_string(out.join("summary.json")).unwrap();
    assert!(summary.contains("\"paml\""), "{summary}");

    for (args, named) in [
        (&["train", "paml", "--lr", "0.1"][..], "--lr"),
        (&["train", "paml", "--resume", "runs/x"][..], "--resume"),
        (
            &["train", "paml", "--blocks", "0", "--iters", "1"][..],
            "n_blocks",
        ),
    ] {
        let o = rlbook(args);
        let err = stderr(&o);
        assert!(!o.status.success(), "{args:?} was accepted");
        assert!(err.contains(named), "{args:?}: {err}");
        assert_eq!(err.trim().lines().count(), 1, "a one-line error: {err}");
    }
}

#[test]
fn the_exercise_checker_accepts_the_loss_and_names_a_slip() {
    use rlbook::exercises::check_paml_loss;
    // The loss written from the library's pieces: the gradient in each MDP, squared distance.
    fn right(mdp: &FiniteMdp, model: &FiniteMdp, pi: &DMatrix<f64>) -> f64 {
        (logit_gradient(model, pi).unwrap() - logit_gradient(mdp, pi).unwrap()).norm_squared()
    }
    let report = check_paml_loss(&right);
    assert!(report.passed(), "{report}");
    assert_eq!(report.cases, 40);
    // The normalized visitation d = (1 − γ)η: off by (1 − γ)² everywhere, named at case 0.
    let normalized = |mdp: &FiniteMdp, model: &FiniteMdp, pi: &DMatrix<f64>| {
        right(mdp, model, pi) * (1.0 - mdp.gamma()).powi(2)
    };
    let why = check_paml_loss(&normalized)
        .first_failure
        .expect("must fail");
    assert!(
        why.contains("case 0") && why.contains("normalized visitation"),
        "{why}"
    );
    let unsquared =
        |mdp: &FiniteMdp, model: &FiniteMdp, pi: &DMatrix<f64>| right(mdp, model, pi).sqrt();
    let why = check_paml_loss(&unsquared)
        .first_failure
        .expect("must fail");
    assert!(why.contains("without the square"), "{why}");
    let nan = |_: &FiniteMdp, _: &FiniteMdp, _: &DMatrix<f64>| f64::NAN;
    assert!(!check_paml_loss(&nan).passed());
}

#[test]
fn data_version_paml_still_beats_mle_under_aggregation() {
    use rlbook::experiments::ch07::*;
    use rlbook::experiments::common::run_seed;
    use rlbook::stats::mean_se;
    let class = &chain_classes()[1].1;
    let gaps: Vec<f64> = (0..RUNS_HERE)
        .map(|r| {
            let (mle, paml) =
                closed_loop_from_data(class, 8, CHAIN_ITERATIONS, run_seed(7, r)).unwrap();
            paml.true_return[CHAIN_ITERATIONS] - mle.true_return[CHAIN_ITERATIONS]
        })
        .collect();
    let (m, se) = mean_se(&gaps);
    println!("data version, 8 per pair: PAML − MLE final true J = {m:.4} ± {se:.4}");
    // Paired over data draws and initial policies: the mean gain exceeds 3 standard errors.
    assert!(m > 3.0 * se, "gain {m} ± {se}");
}

// The planner's settings, a parameter of the closed loop.

#[test]
fn the_planner_settings_are_validated_and_change_the_run() -> rlbook::Result<()> {
    use rlbook::env::tabular::{chain_features, CHAIN_FEATURES, CHAIN_STATES};
    let mdp = chain();
    let class = BlockClass::contiguous(CHAIN_STATES, rlbook::env::tabular::CHAIN_BLOCKS)?;
    let features = chain_features(CHAIN_STATES, CHAIN_FEATURES);
    let task = ClosedLoop::exact(&mdp, &class, features.clone());
    // The default is the chapter's constants, and a step function equal to the library's gives
    // the same run.
    assert_eq!(
        task.pg,
        PgSettings {
            steps: PG_STEPS,
            lr: PG_LR
        }
    );
    let one = task.run(Planner::Mle, 3, 1)?;
    assert_eq!(
        task.run_with_step(Planner::Mle, 3, 1, &policy_gradient_step)?,
        one
    );
    // Two steps per fit are two applications of the step: the same as one step per fit with the
    // MLE (its model does not depend on the policy) over twice the iterations, every other one.
    let two = ClosedLoop::exact(&mdp, &class, features.clone())
        .with_pg(PgSettings {
            steps: 2,
            ..PgSettings::default()
        })
        .run(Planner::Mle, 3, 1)?;
    let six = task.run(Planner::Mle, 6, 1)?;
    let every_other: Vec<f64> = six.true_return.iter().step_by(2).copied().collect();
    assert_eq!(two.true_return, every_other);
    assert_ne!(two.true_return, one.true_return);
    for (pg, field) in [
        (
            PgSettings {
                steps: 0,
                ..PgSettings::default()
            },
            "pg_steps",
        ),
        (
            PgSettings {
                lr: -1.0,
                ..PgSettings::default()
            },
            "pg_lr",
        ),
    ] {
        let err = ClosedLoop::exact(&mdp, &class, features.clone())
            .with_pg(pg)
            .run(Planner::Mle, 1, 1)
            .unwrap_err()
            .to_string();
        assert!(err.contains(field), "{err}");
        let err = rlbook::experiments::ch07::closed_loop_sweep_with(&[Planner::Mle], 1, 1, 1, pg)
            .unwrap_err()
            .to_string();
        assert!(err.contains(field), "{err}");
    }
    Ok(())
}
