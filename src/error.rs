//! The crate's one error type.
//!
//! Every message names the field, the value and what is allowed, e.g.
//! `gamma = 1.5: must be in [0, 1]`, so a CLI user or a notebook reader can fix the input
//! without reading a backtrace.

use std::fmt::Display;

/// Everything that can go wrong in rlbook, as one typed error.
///
/// Non-exhaustive: new kinds of failure may be added, so a `match` outside rlbook needs a `_` arm.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// A configuration value, argument or input field outside what is allowed.
    #[error("{field} = {value}: {allowed}")]
    Invalid {
        /// The name of the field, e.g. `gamma` or `actions[3]`.
        field: String,
        /// The offending value, as the user wrote it.
        value: String,
        /// What would have been accepted, e.g. `must be in [0, 1]`.
        allowed: String,
    },
    /// An environment was used out of protocol (e.g. stepped after its episode ended).
    #[error("{env}: {message}")]
    EnvUsage {
        /// Environment id.
        env: String,
        /// What went wrong.
        message: String,
    },
    /// A training quantity became NaN or infinite.
    #[error("training stopped at iteration {iteration}: the {quantity} became NaN or infinite")]
    NonFinite {
        /// Which quantity (loss, gradient, parameter, observation).
        quantity: String,
        /// The iteration at which it was first seen.
        iteration: usize,
    },
    /// A file could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The path involved.
        path: String,
        /// The underlying error.
        source: std::io::Error,
    },
    /// A JSON document did not parse or did not match its schema, e.g.
    /// `mdp.json: transitions[2]: invalid type: string "x", expected a sequence at line 9 column 7`.
    #[error("{what}: {}{source}", at_path(.path))]
    Json {
        /// The file or argument that held the JSON.
        what: String,
        /// Where in the document the error is, e.g. `transitions[2][1]` (empty when the document
        /// as a whole is at fault, e.g. a syntax error outside any field).
        path: String,
        /// serde_json's error: why, with line and column when parsing text.
        #[source]
        source: serde_json::Error,
    },
    /// A plot could not be drawn.
    #[error("plot {path}: {message}")]
    Plot {
        /// The output path.
        path: String,
        /// What failed.
        message: String,
    },
}

/// Short for `std::result::Result<T, rlbook::Error>`.
pub type Result<T> = std::result::Result<T, Error>;

impl Error {
    /// An [`Error::Invalid`] from the field name, the value and the rule it broke.
    pub fn invalid(
        field: impl Into<String>,
        value: impl Display,
        allowed: impl Into<String>,
    ) -> Self {
        Error::Invalid {
            field: field.into(),
            value: value.to_string(),
            allowed: allowed.into(),
        }
    }

    /// An [`Error::Io`] for `path`.
    pub fn io(path: impl AsRef<std::path::Path>, source: std::io::Error) -> Self {
        Error::Io {
            path: path.as_ref().display().to_string(),
            source,
        }
    }

    /// An [`Error::Json`] naming what held the JSON.
    pub fn json(what: impl Into<String>, source: serde_json::Error) -> Self {
        Error::json_at(what, "", source)
    }

    /// An [`Error::Json`] naming what held the JSON and the path to the field at fault in it.
    pub fn json_at(
        what: impl Into<String>,
        path: impl Into<String>,
        source: serde_json::Error,
    ) -> Self {
        Error::Json {
            what: what.into(),
            path: path.into(),
            source,
        }
    }
}

/// `"path: "`, or nothing for the document as a whole.
fn at_path(path: &str) -> String {
    if path.is_empty() {
        String::new()
    } else {
        format!("{path}: ")
    }
}

/// Checks that `value` is finite and strictly positive.
pub fn check_positive(field: &str, value: f64) -> Result<()> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(Error::invalid(field, value, "must be a finite number > 0"))
    }
}

/// Checks that `value` lies in the closed interval `[lo, hi]` (NaN is rejected).
pub fn check_in_range(field: &str, value: f64, lo: f64, hi: f64) -> Result<()> {
    if value >= lo && value <= hi {
        Ok(())
    } else {
        Err(Error::invalid(
            field,
            value,
            format!("must be in [{lo}, {hi}]"),
        ))
    }
}

/// Checks that a count is at least `min`.
pub fn check_at_least(field: &str, value: usize, min: usize) -> Result<()> {
    if value >= min {
        Ok(())
    } else {
        Err(Error::invalid(
            field,
            value,
            format!("must be at least {min}"),
        ))
    }
}

/// Parses one of a fixed set of named choices: the `c` of `all` with `name_of(c) == name` (`_`
/// read as `-`, so serde's `snake_case` spellings are accepted too), else an
/// [`Error::Invalid`] naming `field`, the value and every allowed name.
pub fn parse_choice<T: Copy>(
    field: &str,
    name: &str,
    all: &[T],
    name_of: fn(T) -> &'static str,
) -> Result<T> {
    let wanted = name.replace('_', "-");
    all.iter()
        .copied()
        .find(|&c| name_of(c) == wanted)
        .ok_or_else(|| {
            let names: Vec<&str> = all.iter().map(|&c| name_of(c)).collect();
            Error::invalid(field, name, format!("must be one of {}", names.join(", ")))
        })
}

/// `Display` and `FromStr` for a choice enum that has `const ALL: [Self; N]` and
/// `fn name(self) -> &'static str`: `Display` writes the name and `FromStr` reads it back
/// ([`parse_choice`], the error naming `$field`), so the two can never disagree.
macro_rules! named_choice {
    ($ty:ty, $field:literal) => {
        impl std::fmt::Display for $ty {
            /// The choice's name.
            fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                f.write_str(self.name())
            }
        }

        impl std::str::FromStr for $ty {
            type Err = $crate::error::Error;

            /// Parses a choice's name (`_` read as `-`).
            fn from_str(name: &str) -> $crate::error::Result<Self> {
                $crate::error::parse_choice($field, name, &<$ty>::ALL, <$ty>::name)
            }
        }
    };
}
pub(crate) use named_choice;
