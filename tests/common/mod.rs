//! Helpers shared by the integration tests: the `rlbook` binary, temporary folders, and the files
//! a run writes (metrics, checkpoint). Each test file uses some of them.
#![allow(dead_code)]

pub mod minibatch;

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// Runs the `rlbook` binary with `args` and returns what it printed and its status.
pub fn rlbook(args: &[&str]) -> Output {
    rlbook_with_env(args, &[])
}

/// Runs the `rlbook` binary with `args` and extra environment variables `vars`.
pub fn rlbook_with_env(args: &[&str], vars: &[(&str, &str)]) -> Output {
    let mut command = Command::new(env!("CARGO_BIN_EXE_rlbook"));
    command.args(args);
    for (name, value) in vars {
        command.env(name, value);
    }
    command.output().expect("the rlbook binary runs")
}

/// Runs the `rlbook` binary and fails the test, showing its stderr, unless it succeeds.
pub fn rlbook_ok(args: &[&str]) -> Output {
    let o = rlbook(args);
    assert!(o.status.success(), "rlbook {args:?} failed: {}", stderr(&o));
    o
}

/// What a run printed on stdout.
pub fn stdout(o: &Output) -> String {
    String::from_utf8_lossy(&o.stdout).into_owned()
}

/// What a run printed on stderr.
pub fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// A fresh, empty folder `rlbook-NAME-PID` in the system's temporary folder, removed when
/// dropped. Names must differ between the tests of one file (they run in parallel).
pub struct TempDir(PathBuf);

impl TempDir {
    /// Creates the folder, emptying what an earlier run of the same test left there.
    pub fn new(name: &str) -> Self {
        let dir = std::env::temp_dir().join(format!("rlbook-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).expect("the temporary folder can be created");
        TempDir(dir)
    }

    /// The folder.
    pub fn path(&self) -> &Path {
        &self.0
    }

    /// A path inside the folder.
    pub fn join(&self, name: impl AsRef<Path>) -> PathBuf {
        self.0.join(name)
    }

    /// The folder as a command-line argument.
    pub fn arg(&self) -> &str {
        self.0.to_str().expect("temporary folders have UTF-8 paths")
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// Reads a JSON file.
pub fn read_json(path: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(path)
        .unwrap_or_else(|e| panic!("cannot read {}: {e}", path.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{} is not JSON: {e}", path.display()))
}

/// The lines of a run's `metrics.csv` without the last column (the wall-clock time, the one
/// number that differs between identical runs).
pub fn metrics_without_wall(dir: &Path) -> Vec<String> {
    std::fs::read_to_string(dir.join("metrics.csv"))
        .unwrap_or_else(|e| panic!("cannot read {}/metrics.csv: {e}", dir.display()))
        .lines()
        .map(|l| l.rsplit_once(',').map_or(l, |(head, _)| head).to_string())
        .collect()
}

/// The `state` of the checkpoint a run wrote into `dir`.
pub fn checkpoint_state(dir: &Path) -> serde_json::Value {
    read_json(&dir.join("checkpoint.json"))["state"].clone()
}

/// The bit patterns of `x`, for bitwise comparisons that show where two runs part.
pub fn bits<'a>(x: impl IntoIterator<Item = &'a f64>) -> Vec<u64> {
    x.into_iter().map(|v| v.to_bits()).collect()
}

/// Asserts that `rlbook ARGS` is refused: a non-zero exit and exactly one line on stderr,
/// mentioning `needle`, without a panic.
pub fn assert_refused(args: &[&str], needle: &str) {
    let o = rlbook(args);
    let err = stderr(&o);
    assert!(!o.status.success(), "{args:?} should fail");
    assert!(!err.contains("panicked"), "{args:?} panicked: {err}");
    assert_eq!(
        err.trim_end().lines().count(),
        1,
        "{args:?}: one line, got {err:?}"
    );
    assert!(
        err.contains(needle),
        "{args:?}: {err:?} should mention {needle:?}"
    );
}

/// `value` with every `wall_s` field (wall-clock seconds, the one thing two identical runs do
/// not share) removed, at any depth.
pub fn without_wall_times(value: &serde_json::Value) -> serde_json::Value {
    use serde_json::Value;
    match value {
        Value::Object(map) => Value::Object(
            map.iter()
                .filter(|(k, _)| k.as_str() != "wall_s")
                .map(|(k, v)| (k.clone(), without_wall_times(v)))
                .collect(),
        ),
        Value::Array(items) => Value::Array(items.iter().map(without_wall_times).collect()),
        other => other.clone(),
    }
}

/// Runs `rlbook train ALGORITHM ARGS` twice — once to the end, once paused with `--stop-at
/// STOP_AT` and continued with `--resume` — and asserts that the two runs are one: metrics.csv
/// but its wall-time column, and checkpoint.json's whole state but its wall times, bitwise
/// (rlbook writes floats so that they round-trip, so equal JSON is equal bits).
pub fn assert_pause_and_resume_is_bitwise(algorithm: &str, args: &[&str], stop_at: &str) {
    // Named by the whole command line: two tests of one algorithm (PPO on two envs) run in
    // parallel and must not share a folder.
    let tag: String = std::iter::once(algorithm)
        .chain(args.iter().copied())
        .collect::<Vec<_>>()
        .join("-")
        .chars()
        .filter(|c| c.is_ascii_alphanumeric() || *c == '-')
        .collect();
    let whole = TempDir::new(&format!("pause-{tag}-whole"));
    let paused = TempDir::new(&format!("pause-{tag}-paused"));
    let train = |extra: &[&str]| {
        let o = rlbook(&[&["train", algorithm][..], args, extra].concat());
        assert!(o.status.success(), "{algorithm} {extra:?}: {}", stderr(&o));
        stdout(&o)
    };
    train(&["--out", whole.arg()]);
    let text = train(&["--stop-at", stop_at, "--out", paused.arg()]);
    assert!(text.contains("paused at"), "{text}");
    let metrics = |dir: &TempDir| {
        let rows = metrics_without_wall(dir.path());
        let header = std::fs::read_to_string(dir.join("metrics.csv")).unwrap();
        let header = header.lines().next().unwrap_or_default();
        assert!(
            header.ends_with(",wall_s"),
            "the last column is the wall time: {header}"
        );
        rows
    };
    let (half, full) = (metrics(&paused).len(), metrics(&whole).len());
    assert!(
        1 < half && half < full,
        "paused after {half} of {full} rows"
    );
    let o = rlbook(&["train", algorithm, "--resume", paused.arg()]);
    assert!(o.status.success(), "resume {algorithm}: {}", stderr(&o));
    assert_eq!(metrics(&whole), metrics(&paused));
    let state = |dir: &TempDir| without_wall_times(&checkpoint_state(dir.path()));
    assert!(state(&whole).is_object(), "{algorithm} saves its state");
    assert_eq!(
        state(&whole),
        state(&paused),
        "{algorithm}: the checkpoints differ"
    );
}
