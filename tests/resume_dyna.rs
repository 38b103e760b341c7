//! Continuous Dyna checkpoints: a run saved after k iterations, dropped, resumed and finished is
//! bitwise the uninterrupted run, for the linear, the MLP and the true model; the real-step budget
//! can grow on resume but not shrink below what is done; bad checkpoints are refused by name.

mod common;

use common::{bits, TempDir};
use rlbook::mbrl::dyna_continuous::{
    ContinuousDyna, ContinuousDynaConfig, ContinuousDynaLog, DynaModel,
};
use rlbook::mbrl::env_model::{MlpModelConfig, ModelClass, RewardSource};
use rlbook::pg::estimators::Estimator;
use rlbook::pg::reinforce::{IterationLog, Reinforce, ReinforceConfig, UpdateRule};
use rlbook::pg::trpo::TrustRegionConfig;

/// Pendulum (200-step episodes) with one real episode per iteration and a small planner: a few
/// iterations take a second or two.
fn config(model: DynaModel, real_steps: usize) -> ContinuousDynaConfig {
    ContinuousDynaConfig {
        env: "pendulum".into(),
        model,
        seed: 3,
        real_steps,
        real_episodes: 1,
        planner_updates: 2,
        horizon: 25,
        reward: RewardSource::Known,
        mlp: MlpModelConfig {
            hidden: vec![16],
            learning_rate: 1e-3,
            batch_size: 32,
            steps_per_fit: 40,
        },
        planner: ReinforceConfig {
            env: "pendulum".into(),
            iterations: usize::MAX,
            episodes_per_batch: 4,
            estimator: Estimator::Advantage,
            update: UpdateRule::TrustRegion(TrustRegionConfig {
                max_kl: 0.02,
                ..TrustRegionConfig::default()
            }),
            gamma: 0.9,
            hidden: vec![16],
            value_hidden: vec![16],
            value_iterations: 5,
            gae_lambda: Some(0.95),
            ..ReinforceConfig::default()
        },
    }
}

const MODELS: [DynaModel; 3] = [
    DynaModel::Learned(ModelClass::Linear),
    DynaModel::Learned(ModelClass::Mlp),
    DynaModel::True,
];

/// Every field of a Dyna log but the wall-clock time, as bits.
fn dyna_bits(logs: &[ContinuousDynaLog]) -> Vec<[u64; 6]> {
    logs.iter()
        .map(|l| {
            [
                l.iteration as u64,
                l.real_steps as u64,
                l.mean_return.to_bits(),
                l.heldout_mse.map_or(u64::MAX, f64::to_bits),
                l.imagined_return.to_bits(),
                l.imagined_steps as u64,
            ]
        })
        .collect()
}

/// The planner's logs with the wall-clock time zeroed.
fn planner_logs(dyna: &ContinuousDyna) -> Vec<IterationLog> {
    let mut logs = dyna.planner.state.logs.clone();
    for l in &mut logs {
        l.wall_s = 0.0;
    }
    logs
}

fn run_to_end(dyna: &mut ContinuousDyna) {
    while !dyna.is_done() {
        dyna.iterate().unwrap();
    }
}

/// Everything but wall times must agree bit for bit.
fn assert_same_run(a: &ContinuousDyna, b: &ContinuousDyna, what: &str) {
    assert_eq!(dyna_bits(&a.logs), dyna_bits(&b.logs), "{what}: logs");
    assert_eq!(
        bits(a.policy().params().iter()),
        bits(b.policy().params().iter()),
        "{what}: policy"
    );
    assert_eq!(planner_logs(a), planner_logs(b), "{what}: planner logs");
    assert!(a.planner.state.value == b.planner.state.value, "{what}: V");
    assert!(
        a.planner.state.optimizer == b.planner.state.optimizer,
        "{what}: optimizer"
    );
    assert!(a.data == b.data, "{what}: data");
    assert!(a.model == b.model, "{what}: model");
}

#[test]
fn a_resumed_run_is_bitwise_the_uninterrupted_run() {
    for model in MODELS {
        let c = config(model, 800);
        let mut straight = ContinuousDyna::new(&c).unwrap();
        run_to_end(&mut straight);
        assert_eq!(straight.logs.len(), 4);

        let dir = TempDir::new(&format!("resume-dyna-{}", model.name()));
        let path = dir.join("checkpoint.json");
        let mut first = ContinuousDyna::new(&c).unwrap();
        for _ in 0..2 {
            first.iterate().unwrap();
        }
        first.save(&path).unwrap();
        let saved_wall = first.logs[1].wall_s;
        drop(first);

        let mut resumed = ContinuousDyna::resume(&path).unwrap();
        assert_eq!(resumed.logs.len(), 2);
        assert_eq!(resumed.config, c);
        run_to_end(&mut resumed);
        assert_same_run(&straight, &resumed, model.name());
        // The wall time carries over: the resumed run's clock starts where the saved one stopped.
        assert!(resumed.logs[2].wall_s >= saved_wall, "{}", model.name());
        assert_eq!(resumed.model.is_some(), model != DynaModel::True);
    }
}

#[test]
fn the_budget_can_grow_on_resume_and_not_shrink_below_what_is_done() {
    let model = DynaModel::Learned(ModelClass::Mlp);
    let mut straight = ContinuousDyna::new(&config(model, 800)).unwrap();
    run_to_end(&mut straight);

    let dir = TempDir::new("resume-dyna-budget");
    let path = dir.join("checkpoint.json");
    let mut short = ContinuousDyna::new(&config(model, 400)).unwrap();
    run_to_end(&mut short);
    assert_eq!(short.logs.len(), 2);
    short.save(&path).unwrap();
    drop(short);

    let mut resumed = ContinuousDyna::resume(&path).unwrap();
    assert!(resumed.is_done());
    let err = resumed.set_real_steps(399).unwrap_err().to_string();
    assert_eq!(
        err,
        "real_steps = 399: must be at least the 400 real steps already taken"
    );
    assert!(resumed.set_real_steps(0).is_err());
    assert_eq!(
        resumed.config.real_steps, 400,
        "a refused budget changes nothing"
    );
    resumed.set_real_steps(400).unwrap();
    assert!(resumed.is_done());
    resumed.set_real_steps(800).unwrap();
    assert!(!resumed.is_done());
    run_to_end(&mut resumed);
    // Only the budget differed: the extended run is the 800-step run.
    assert_eq!(dyna_bits(&resumed.logs), dyna_bits(&straight.logs));
    assert_eq!(
        bits(resumed.policy().params().iter()),
        bits(straight.policy().params().iter())
    );
}

#[test]
fn a_run_without_planning_resumes_with_its_nan_imagined_return() {
    let c = ContinuousDynaConfig {
        planner_updates: 0,
        ..config(DynaModel::Learned(ModelClass::Linear), 400)
    };
    let dir = TempDir::new("resume-dyna-nan");
    let path = dir.join("checkpoint.json");
    let mut dyna = ContinuousDyna::new(&c).unwrap();
    dyna.iterate().unwrap();
    assert!(dyna.logs[0].imagined_return.is_nan());
    dyna.save(&path).unwrap();
    let mut resumed = ContinuousDyna::resume(&path).unwrap();
    assert!(resumed.logs[0].imagined_return.is_nan());
    resumed.iterate().unwrap();
    dyna.iterate().unwrap();
    assert_eq!(dyna_bits(&dyna.logs), dyna_bits(&resumed.logs));
}

#[test]
fn bad_dyna_checkpoints_are_refused_by_name() {
    let dir = TempDir::new("resume-dyna-bad");
    let good = dir.join("good.json");
    let mut dyna =
        ContinuousDyna::new(&config(DynaModel::Learned(ModelClass::Linear), 400)).unwrap();
    dyna.iterate().unwrap();
    dyna.save(&good).unwrap();
    let doc = common::read_json(&good);

    let edited = |name: &str, edit: &dyn Fn(&mut serde_json::Value)| {
        let mut d = doc.clone();
        edit(&mut d);
        let p = dir.join(name);
        std::fs::write(&p, d.to_string()).unwrap();
        p
    };
    let reinforce = dir.join("reinforce.json");
    Reinforce::new(&ReinforceConfig::default())
        .unwrap()
        .save(&reinforce)
        .unwrap();
    let cases = [
        (
            reinforce,
            "algorithm = reinforce: expected a dyna checkpoint",
        ),
        (
            edited("class.json", &|d| {
                d["state"]["config"]["model"] = "true".into()
            }),
            "checkpoint model = linear: must be a true model",
        ),
        (
            edited("seed.json", &|d| {
                d["state"]["planner"]["config"]["seed"] = 99.into()
            }),
            "checkpoint planner config",
        ),
        (
            edited("rows.json", &|d| {
                d["state"]["data"]["rewards"].as_array_mut().unwrap().pop();
            }),
            "checkpoint data",
        ),
        (
            edited("dims.json", &|d| {
                d["state"]["data"]["actions"][5] = serde_json::json!([0.1, 0.2]);
            }),
            "checkpoint data[5]",
        ),
        (
            edited("field.json", &|d| d["state"]["episodes"] = "many".into()),
            "state",
        ),
    ];
    for (path, needle) in cases {
        let err = match ContinuousDyna::resume(&path) {
            Ok(_) => panic!("{} was accepted", path.display()),
            Err(e) => e.to_string(),
        };
        assert!(err.contains(needle), "{}: {err}", path.display());
        assert_eq!(err.lines().count(), 1, "{err}");
    }
    assert!(ContinuousDyna::resume(&good).is_ok());
}
