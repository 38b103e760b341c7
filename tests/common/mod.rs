//! Helpers shared by the integration tests: the `rlbook` binary, temporary folders, and the files
//! a run writes (metrics, checkpoint). Each test file uses some of them.
#![allow(dead_code)]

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
