//! Checkpoints: everything a training run needs to continue bitwise as if never stopped.
//!
//! A checkpoint is one JSON file with a header — `format`, `version`, `algorithm`, the rlbook
//! version that wrote it — and the algorithm's state (configuration, parameters, optimizer
//! moments, RNG states, counters, logs). Floats are written round-trip exact. Files are written
//! atomically (temporary file, then rename), so an interrupted save leaves the previous checkpoint
//! intact.

use std::path::Path;

use serde::de::DeserializeOwned;
use serde::Serialize;

use crate::error::{Error, Result};
use crate::io::write_atomic;

/// The `format` value every rlbook checkpoint carries.
pub const FORMAT: &str = "rlbook-checkpoint";

/// The checkpoint layout this build writes and reads.
pub const VERSION: u64 = 1;

/// The file name of a run's checkpoint inside its output folder.
pub const FILE_NAME: &str = "checkpoint.json";

/// Writes `state` as the checkpoint of an `algorithm` run to `path`, atomically.
pub fn save<T: Serialize>(path: &Path, algorithm: &str, state: &T) -> Result<()> {
    let doc = serde_json::json!({
        "format": FORMAT,
        "version": VERSION,
        "algorithm": algorithm,
        "rlbook_version": env!("CARGO_PKG_VERSION"),
        "state": state,
    });
    let text =
        serde_json::to_string(&doc).map_err(|e| Error::json(path.display().to_string(), e))?;
    write_atomic(path, text.as_bytes())
}

/// Reads the header of the checkpoint at `path` and returns its algorithm name and document.
pub fn read(path: &Path) -> Result<(String, serde_json::Value)> {
    let what = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
    let doc: serde_json::Value =
        serde_json::from_str(&text).map_err(|e| Error::json(format!("checkpoint {what}"), e))?;
    let field = |name: &str| doc.get(name).cloned().unwrap_or(serde_json::Value::Null);
    if field("format") != FORMAT {
        return Err(Error::invalid(
            format!("{what}: format"),
            field("format"),
            format!("must be \"{FORMAT}\" (not an rlbook checkpoint)"),
        ));
    }
    if field("version") != VERSION {
        return Err(Error::invalid(
            format!("{what}: version"),
            field("version"),
            format!("this rlbook reads checkpoint version {VERSION}"),
        ));
    }
    let algorithm = field("algorithm")
        .as_str()
        .map(str::to_string)
        .ok_or_else(|| {
            Error::invalid(
                format!("{what}: algorithm"),
                field("algorithm"),
                "must be a string",
            )
        })?;
    Ok((algorithm, doc))
}

/// Loads the state of an `algorithm` checkpoint, with a clear error for a file that is missing,
/// corrupt, of another version or of another algorithm.
pub fn load<T: DeserializeOwned>(path: &Path, algorithm: &str) -> Result<T> {
    let (found, mut doc) = read(path)?;
    let what = path.display().to_string();
    if found != algorithm {
        return Err(Error::invalid(
            format!("{what}: algorithm"),
            found,
            format!("expected a {algorithm} checkpoint"),
        ));
    }
    let state = doc
        .get_mut("state")
        .map(serde_json::Value::take)
        .ok_or_else(|| {
            Error::invalid(
                format!("{what}: state"),
                "missing",
                "a checkpoint needs a state",
            )
        })?;
    serde_json::from_value(state).map_err(|e| Error::json(format!("checkpoint {what}: state"), e))
}
