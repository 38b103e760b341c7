//! metrics.csv from serde: any `Serialize` row type writes its fields as columns (flattened
//! structs included), `None` is an empty cell read back as NaN, and what is not a cell is refused
//! by name.

use rlbook::pg::npg::StepLog;
use rlbook::pg::reinforce::IterationLog;
use rlbook::runlog::{metrics_csv, write_run, RunLog};

#[derive(serde::Serialize)]
struct Inner {
    kl: Option<f64>,
    accepted: Option<bool>,
}

#[derive(serde::Serialize)]
struct Row {
    iteration: usize,
    #[serde(rename = "return")]
    ret: f64,
    #[serde(flatten)]
    step: Inner,
    nested: Nested,
}

#[derive(serde::Serialize)]
struct Nested {
    a: u32,
}

fn temp_dir(name: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("rlbook-runlog-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

#[test]
fn fields_become_columns_and_read_back() {
    let rows = [
        Row {
            iteration: 0,
            ret: 0.1 + 0.2,
            step: Inner {
                kl: None,
                accepted: Some(true),
            },
            nested: Nested { a: 7 },
        },
        Row {
            iteration: 1,
            ret: f64::NAN,
            step: Inner {
                kl: Some(1e-300),
                accepted: Some(false),
            },
            nested: Nested { a: 8 },
        },
    ];
    let text = metrics_csv(&rows).unwrap();
    assert_eq!(
        text,
        "iteration,return,kl,accepted,nested.a\n0,0.30000000000000004,,true,7\n1,NaN,1e-300,false,8\n"
    );
    let dir = temp_dir("roundtrip");
    write_run(
        &dir,
        "test",
        &rows,
        &serde_json::json!({"seed": 3}),
        0.0,
        0,
        0.0,
    )
    .unwrap();
    let run = RunLog::read(&dir).unwrap();
    assert_eq!(
        run.columns,
        ["iteration", "return", "kl", "accepted", "nested.a"]
    );
    assert_eq!(
        run.column("return").unwrap()[0],
        0.1 + 0.2,
        "floats round-trip"
    );
    assert!(run.column("return").unwrap()[1].is_nan());
    let kl = run.column("kl").unwrap();
    assert!(kl[0].is_nan(), "None reads back as NaN");
    assert_eq!(kl[1], 1e-300);
    assert_eq!(run.column("accepted").unwrap(), [1.0, 0.0]);
    assert_eq!(run.column("nested.a").unwrap(), [7.0, 8.0]);
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn trpo_step_statistics_reach_the_columns() {
    let log = IterationLog {
        iteration: 2,
        env_steps: 300,
        mean_return: 21.5,
        mean_length: 21.5,
        grad_norm: 0.5,
        entropy: 0.69,
        loss: -1.0,
        value_mse: None,
        step: StepLog {
            kl: Some(0.01),
            surrogate_gain: Some(0.02),
            backtracks: Some(1),
            cg_residual: Some(1e-9),
            cg_iterations: Some(10),
            accepted: Some(true),
        },
        wall_s: 1.25,
    };
    let text = metrics_csv(&[log]).unwrap();
    let mut lines = text.lines();
    assert_eq!(
        lines.next(),
        Some(
            "iteration,env_steps,mean_return,mean_length,grad_norm,entropy,loss,value_mse,kl,\
             surrogate_gain,backtracks,cg_residual,cg_iterations,accepted,wall_s"
        )
    );
    assert_eq!(
        lines.next(),
        Some("2,300,21.5,21.5,0.5,0.69,-1,,0.01,0.02,1,1e-9,10,true,1.25")
    );
}

#[test]
fn what_is_not_a_cell_is_refused_by_name() {
    #[derive(serde::Serialize)]
    struct Listy {
        xs: Vec<f64>,
    }
    #[derive(serde::Serialize)]
    struct Texty {
        label: String,
    }
    let e = metrics_csv(&[Listy { xs: vec![1.0] }])
        .unwrap_err()
        .to_string();
    assert_eq!(
        e,
        "xs = a list: a metrics cell must be a number, a bool or an Option of one"
    );
    let e = metrics_csv(&[Texty { label: "a".into() }])
        .unwrap_err()
        .to_string();
    assert!(e.starts_with("label = \"a\": "), "{e}");
    let e = metrics_csv(&[1.0]).unwrap_err().to_string();
    assert!(e.contains("must be a struct"), "{e}");

    // Rows that disagree on their columns (a skipped field) are refused.
    #[derive(serde::Serialize)]
    struct Skippy {
        #[serde(skip_serializing_if = "Option::is_none")]
        x: Option<f64>,
        y: f64,
    }
    let e = metrics_csv(&[
        Skippy {
            x: Some(1.0),
            y: 2.0,
        },
        Skippy { x: None, y: 3.0 },
    ])
    .unwrap_err()
    .to_string();
    assert_eq!(
        e,
        "metrics row 1 = columns y: must have the columns of row 0: x,y"
    );
    assert_eq!(metrics_csv::<Skippy>(&[]).unwrap(), "");
}

#[test]
fn malformed_metrics_name_the_line_and_column() {
    let dir = temp_dir("bad");
    std::fs::write(
        dir.join("summary.json"),
        r#"{"algorithm": "x", "config": {}}"#,
    )
    .unwrap();
    std::fs::write(dir.join("metrics.csv"), "a,b\n1,2\n3\n").unwrap();
    let e = RunLog::read(&dir).unwrap_err().to_string();
    assert!(
        e.contains("line 3") && e.contains("must hold 2 cells"),
        "{e}"
    );
    std::fs::write(dir.join("metrics.csv"), "a,b\n1,2\n3,x\n").unwrap();
    let e = RunLog::read(&dir).unwrap_err().to_string();
    assert!(e.contains("line 3, column b = x"), "{e}");
    std::fs::write(dir.join("metrics.csv"), "").unwrap();
    let e = RunLog::read(&dir).unwrap_err().to_string();
    assert!(e.contains("needs a header line"), "{e}");
    let _ = std::fs::remove_dir_all(dir);
}
