//! A training run on disk: `metrics.csv` (one row per update), `summary.json` (final figures and
//! the full configuration), `checkpoint.json`; and reading runs back to plot them.
//!
//! `metrics.csv` is written from any [`Serialize`] row type, so the log structs of the algorithms
//! decide their own columns and this module knows none of them: every field is a column named as
//! the field (or its `#[serde(rename)]`), the fields of a `#[serde(flatten)]` struct are columns
//! of their own, a nested struct's fields are named `outer.inner`. Cells are numbers (floats
//! round-trip exact), `true`/`false`, or empty for `None` — read back as NaN.

use std::path::{Path, PathBuf};

use serde::ser::{self, Impossible, Serialize};

use crate::error::{Error, Result};
use crate::io::write_atomic;
use crate::plot::{learning_curves, Curve, Figure};

/// The CSV text of `rows`: a header line of column names, then one line per row (see the module
/// docs for how fields become columns). Every row must have the columns of the first; no rows
/// give an empty text, since the columns come from a row.
///
/// Errors name the field when a row type holds something that is not a cell (a list, a string,
/// an enum with data), or when rows disagree on their columns.
pub fn metrics_csv<T: Serialize>(rows: &[T]) -> Result<String> {
    let mut writer = csv::Writer::from_writer(Vec::new());
    let mut header: Option<Vec<String>> = None;
    for (i, r) in rows.iter().enumerate() {
        let row = flatten_row(r)?;
        match &header {
            None => {
                writer.write_record(&row.columns).map_err(csv_error)?;
                header = Some(row.columns);
            }
            Some(h) if *h != row.columns => {
                return Err(Error::invalid(
                    format!("metrics row {i}"),
                    format!("columns {}", row.columns.join(",")),
                    format!("must have the columns of row 0: {}", h.join(",")),
                ))
            }
            Some(_) => {}
        }
        writer.write_record(&row.cells).map_err(csv_error)?;
    }
    let bytes = writer
        .into_inner()
        .map_err(|e| csv_error(e.into_error().into()))?;
    // Cells are numbers, `true`, `false` or empty, and column names come from Rust identifiers
    // or serde renames: the text is UTF-8.
    String::from_utf8(bytes).map_err(|e| Error::invalid("metrics.csv", "bytes", e.to_string()))
}

/// Writes `metrics.csv` (from `rows`, see [`metrics_csv`]) and `summary.json` into `dir` (each
/// atomically).
///
/// The summary records the algorithm, rlbook's version, `final_return` (the last update's mean
/// return), `env_steps`, `iterations`, `wall_s`, `seed` and the full configuration.
pub fn write_run<T: Serialize>(
    dir: &Path,
    algorithm: &str,
    rows: &[T],
    config: &impl Serialize,
    final_return: f64,
    env_steps: usize,
    wall_s: f64,
) -> Result<()> {
    let metrics = metrics_csv(rows)?;
    let config = serde_json::to_value(config).map_err(|e| Error::json("config", e))?;
    let summary = serde_json::json!({
        "algorithm": algorithm,
        "rlbook_version": env!("CARGO_PKG_VERSION"),
        "final_return": final_return,
        "env_steps": env_steps,
        "iterations": rows.len(),
        "wall_s": wall_s,
        "seed": config.get("seed").cloned(),
        "config": config,
    });
    let text = serde_json::to_string_pretty(&summary).map_err(|e| Error::json("summary", e))?;
    write_atomic(&dir.join("metrics.csv"), metrics.as_bytes())?;
    write_atomic(&dir.join("summary.json"), text.as_bytes())
}

/// A csv failure as an I/O error on `metrics.csv`.
fn csv_error(e: csv::Error) -> Error {
    Error::io("metrics.csv", std::io::Error::other(e))
}

/// A run read back from its folder.
#[derive(Debug, Clone, PartialEq)]
pub struct RunLog {
    /// The folder.
    pub dir: PathBuf,
    /// The algorithm named in summary.json.
    pub algorithm: String,
    /// The configuration from summary.json.
    pub config: serde_json::Value,
    /// metrics.csv's column names.
    pub columns: Vec<String>,
    /// metrics.csv's rows.
    pub rows: Vec<Vec<f64>>,
}

impl RunLog {
    /// Reads `dir/summary.json` and `dir/metrics.csv`.
    pub fn read(dir: &Path) -> Result<Self> {
        let summary_path = dir.join("summary.json");
        let text =
            std::fs::read_to_string(&summary_path).map_err(|e| Error::io(&summary_path, e))?;
        let summary: serde_json::Value = serde_json::from_str(&text)
            .map_err(|e| Error::json(summary_path.display().to_string(), e))?;
        let algorithm = summary["algorithm"].as_str().unwrap_or("run").to_string();
        let config = summary.get("config").cloned().unwrap_or_default();
        let csv_path = dir.join("metrics.csv");
        let text = std::fs::read_to_string(&csv_path).map_err(|e| Error::io(&csv_path, e))?;
        let (columns, rows) = parse_metrics(&text, &csv_path.display().to_string())?;
        Ok(RunLog {
            dir: dir.to_path_buf(),
            algorithm,
            config,
            columns,
            rows,
        })
    }

    /// The column called `name`.
    pub fn column(&self, name: &str) -> Result<Vec<f64>> {
        let j = self.columns.iter().position(|c| c == name).ok_or_else(|| {
            Error::invalid(
                "metric",
                name,
                format!("must be one of {}", self.columns.join(", ")),
            )
        })?;
        Ok(self.rows.iter().map(|r| r[j]).collect())
    }

    /// The configuration without its seed: runs that share it are seeds of one experiment.
    fn group_key(&self) -> String {
        let mut c = self.config.clone();
        if let Some(map) = c.as_object_mut() {
            map.remove("seed");
        }
        format!("{} {c}", self.algorithm)
    }
}

/// Overlays runs: runs whose configurations differ only in the seed become one curve (mean ± s.e.
/// band); `x` is a column such as `iteration` or `env_steps` (runs are interpolated onto a shared
/// grid of 100 points when their x positions differ), `metric` a column such as `mean_return`.
pub fn plot_runs(runs: &[RunLog], x: &str, metric: &str) -> Result<Figure> {
    if runs.is_empty() {
        return Err(Error::invalid("runs", 0, "need at least one run folder"));
    }
    let mut groups: Vec<(String, Vec<&RunLog>)> = Vec::new();
    for run in runs {
        let key = run.group_key();
        match groups.iter_mut().find(|(k, _)| *k == key) {
            Some((_, members)) => members.push(run),
            None => groups.push((key, vec![run])),
        }
    }
    let curves = groups
        .iter()
        .map(|(_, members)| {
            let series: Vec<(Vec<f64>, Vec<f64>)> = members
                .iter()
                .map(|r| Ok((r.column(x)?, r.column(metric)?)))
                .collect::<Result<_>>()?;
            let env = members[0]
                .config
                .get("env")
                .and_then(|e| e.as_str())
                .unwrap_or("?");
            let label = format!("{} on {env}", members[0].algorithm);
            if series.windows(2).all(|w| w[0].0 == w[1].0) {
                let x = series[0].0.clone();
                Curve::new(label, x, series.into_iter().map(|s| s.1).collect())
            } else {
                Curve::resampled(label, &series, 100)
            }
        })
        .collect::<Result<Vec<_>>>()?;
    let curves = disambiguate(curves, &groups);
    learning_curves(&format!("{metric} over {x}"), x, metric, &curves)
}

/// The columns and rows of a `metrics.csv` text (`path` names it in errors): empty cells are
/// NaN, `true`/`false` are 1/0, every line must have one cell per column.
fn parse_metrics(text: &str, path: &str) -> Result<(Vec<String>, Vec<Vec<f64>>)> {
    let mut reader = csv::Reader::from_reader(text.as_bytes());
    let columns: Vec<String> = reader
        .headers()
        .map_err(|e| Error::invalid(path, "header", e.to_string()))?
        .iter()
        .map(str::to_string)
        .collect();
    if columns.is_empty() {
        return Err(Error::invalid(path, "empty", "needs a header line"));
    }
    let mut rows = Vec::new();
    for record in reader.records() {
        let record = record.map_err(|e| match e.kind() {
            csv::ErrorKind::UnequalLengths {
                pos: Some(pos),
                len,
                ..
            } => Error::invalid(
                format!("{path} line {}", pos.line()),
                format!("{len} cells"),
                format!("must hold {} cells, one per column", columns.len()),
            ),
            _ => Error::invalid(path, "unreadable line", e.to_string()),
        })?;
        let line = record.position().map_or(0, |p| p.line());
        let row = record
            .iter()
            .zip(&columns)
            .map(|(cell, column)| {
                parse_cell(cell).ok_or_else(|| {
                    Error::invalid(
                        format!("{path} line {line}, column {column}"),
                        cell,
                        "must be a number, true, false or empty",
                    )
                })
            })
            .collect::<Result<Vec<f64>>>()?;
        rows.push(row);
    }
    Ok((columns, rows))
}

/// A cell's value: a number, 1/0 for `true`/`false`, NaN when empty (a `None`).
fn parse_cell(cell: &str) -> Option<f64> {
    match cell {
        "" => Some(f64::NAN),
        "true" => Some(1.0),
        "false" => Some(0.0),
        number => number.parse().ok(),
    }
}

/// When two curves would share a label, append the configuration fields that tell them apart.
fn disambiguate(mut curves: Vec<Curve>, groups: &[(String, Vec<&RunLog>)]) -> Vec<Curve> {
    let configs: Vec<&serde_json::Value> = groups.iter().map(|(_, m)| &m[0].config).collect();
    let shared: Vec<bool> = curves
        .iter()
        .map(|c| curves.iter().filter(|o| o.label == c.label).count() > 1)
        .collect();
    for i in 0..curves.len() {
        if !shared[i] {
            continue;
        }
        let Some(map) = configs[i].as_object() else {
            continue;
        };
        let differing: Vec<String> = map
            .iter()
            .filter(|(k, v)| *k != "seed" && configs.iter().any(|c| c.get(k.as_str()) != Some(v)))
            .map(|(k, v)| format!("{k}={v}"))
            .collect();
        curves[i].label = format!("{} ({})", curves[i].label, differing.join(", "));
    }
    curves
}

/// One metrics row as columns and cells.
#[derive(Debug, Default)]
struct Row {
    columns: Vec<String>,
    cells: Vec<String>,
}

/// `row` flattened by [`Cells`].
fn flatten_row<T: Serialize + ?Sized>(row: &T) -> Result<Row> {
    let mut out = Row::default();
    row.serialize(Cells {
        row: &mut out,
        name: None,
    })
    .map_err(|e| Error::invalid(e.field, e.value, e.allowed))?;
    Ok(out)
}

/// Why a value cannot be written as metrics cells, in the parts of an [`Error::Invalid`].
#[derive(Debug)]
struct RowError {
    field: String,
    value: String,
    allowed: String,
}

impl RowError {
    fn not_a_cell(name: &Option<String>, value: &str) -> Self {
        RowError {
            field: name.clone().unwrap_or_else(|| "metrics row".into()),
            value: value.into(),
            allowed: "a metrics cell must be a number, a bool or an Option of one".into(),
        }
    }
}

impl std::fmt::Display for RowError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{} = {}: {}", self.field, self.value, self.allowed)
    }
}

impl std::error::Error for RowError {}

impl ser::Error for RowError {
    fn custom<M: std::fmt::Display>(msg: M) -> Self {
        RowError {
            field: "metrics row".into(),
            value: "(not serializable)".into(),
            allowed: msg.to_string(),
        }
    }
}

/// Serializes one value of a row: a scalar becomes the cell of column `name`; a struct or map
/// (what `#[serde(flatten)]` produces) becomes one column per field. `name` is `None` only for
/// the row itself, which must be a struct.
struct Cells<'a> {
    row: &'a mut Row,
    name: Option<String>,
}

impl<'a> Cells<'a> {
    fn push(self, cell: String) -> std::result::Result<(), RowError> {
        match self.name {
            Some(name) => {
                self.row.columns.push(name);
                self.row.cells.push(cell);
                Ok(())
            }
            None => Err(RowError {
                field: "metrics row".into(),
                value: cell,
                allowed: "must be a struct, one column per field".into(),
            }),
        }
    }

    fn fields(self) -> Fields<'a> {
        Fields {
            row: self.row,
            prefix: self.name,
            key: None,
        }
    }
}

macro_rules! display_cells {
    ($($method:ident: $t:ty),*) => {
        $(fn $method(self, v: $t) -> std::result::Result<(), RowError> {
            self.push(v.to_string())
        })*
    };
}

/// Shortest round-trip decimals: plain (`0.25`, `-3`, `NaN`, `inf`) for magnitudes in
/// `[1e-5, 1e16)`, scientific (`1e-12`) outside, where plain digits would run to hundreds.
macro_rules! float_cells {
    ($($method:ident: $t:ty),*) => {
        $(fn $method(self, v: $t) -> std::result::Result<(), RowError> {
            let plain = v == 0.0 || !v.is_finite() || (1e-5..1e16).contains(&v.abs());
            self.push(if plain { v.to_string() } else { format!("{v:e}") })
        })*
    };
}

impl<'a> ser::Serializer for Cells<'a> {
    type Ok = ();
    type Error = RowError;
    type SerializeSeq = Impossible<(), RowError>;
    type SerializeTuple = Impossible<(), RowError>;
    type SerializeTupleStruct = Impossible<(), RowError>;
    type SerializeTupleVariant = Impossible<(), RowError>;
    type SerializeMap = Fields<'a>;
    type SerializeStruct = Fields<'a>;
    type SerializeStructVariant = Impossible<(), RowError>;

    display_cells!(
        serialize_bool: bool, serialize_i8: i8, serialize_i16: i16, serialize_i32: i32,
        serialize_i64: i64, serialize_i128: i128, serialize_u8: u8, serialize_u16: u16,
        serialize_u32: u32, serialize_u64: u64, serialize_u128: u128
    );
    float_cells!(serialize_f32: f32, serialize_f64: f64);

    fn serialize_char(self, v: char) -> std::result::Result<(), RowError> {
        Err(RowError::not_a_cell(&self.name, &format!("{v:?}")))
    }
    fn serialize_str(self, v: &str) -> std::result::Result<(), RowError> {
        Err(RowError::not_a_cell(&self.name, &format!("{v:?}")))
    }
    fn serialize_bytes(self, _: &[u8]) -> std::result::Result<(), RowError> {
        Err(RowError::not_a_cell(&self.name, "bytes"))
    }
    fn serialize_none(self) -> std::result::Result<(), RowError> {
        self.push(String::new())
    }
    fn serialize_some<T: Serialize + ?Sized>(self, v: &T) -> std::result::Result<(), RowError> {
        v.serialize(self)
    }
    fn serialize_unit(self) -> std::result::Result<(), RowError> {
        self.push(String::new())
    }
    fn serialize_unit_struct(self, _: &'static str) -> std::result::Result<(), RowError> {
        self.push(String::new())
    }
    fn serialize_unit_variant(
        self,
        _: &'static str,
        _: u32,
        variant: &'static str,
    ) -> std::result::Result<(), RowError> {
        Err(RowError::not_a_cell(&self.name, variant))
    }
    fn serialize_newtype_struct<T: Serialize + ?Sized>(
        self,
        _: &'static str,
        v: &T,
    ) -> std::result::Result<(), RowError> {
        v.serialize(self)
    }
    fn serialize_newtype_variant<T: Serialize + ?Sized>(
        self,
        _: &'static str,
        _: u32,
        variant: &'static str,
        _: &T,
    ) -> std::result::Result<(), RowError> {
        Err(RowError::not_a_cell(&self.name, variant))
    }
    fn serialize_seq(self, _: Option<usize>) -> std::result::Result<Self::SerializeSeq, RowError> {
        Err(RowError::not_a_cell(&self.name, "a list"))
    }
    fn serialize_tuple(self, _: usize) -> std::result::Result<Self::SerializeTuple, RowError> {
        Err(RowError::not_a_cell(&self.name, "a tuple"))
    }
    fn serialize_tuple_struct(
        self,
        name: &'static str,
        _: usize,
    ) -> std::result::Result<Self::SerializeTupleStruct, RowError> {
        Err(RowError::not_a_cell(&self.name, name))
    }
    fn serialize_tuple_variant(
        self,
        _: &'static str,
        _: u32,
        variant: &'static str,
        _: usize,
    ) -> std::result::Result<Self::SerializeTupleVariant, RowError> {
        Err(RowError::not_a_cell(&self.name, variant))
    }
    fn serialize_map(self, _: Option<usize>) -> std::result::Result<Fields<'a>, RowError> {
        Ok(self.fields())
    }
    fn serialize_struct(
        self,
        _: &'static str,
        _: usize,
    ) -> std::result::Result<Fields<'a>, RowError> {
        Ok(self.fields())
    }
    fn serialize_struct_variant(
        self,
        _: &'static str,
        _: u32,
        variant: &'static str,
        _: usize,
    ) -> std::result::Result<Self::SerializeStructVariant, RowError> {
        Err(RowError::not_a_cell(&self.name, variant))
    }
}

/// The fields of a struct or map inside a row, each a column named `prefix.key` (`key` alone at
/// the top level, and for flattened structs, whose fields arrive as the enclosing map's entries).
struct Fields<'a> {
    row: &'a mut Row,
    prefix: Option<String>,
    key: Option<String>,
}

impl Fields<'_> {
    fn column(&self, key: &str) -> String {
        match &self.prefix {
            Some(p) => format!("{p}.{key}"),
            None => key.to_string(),
        }
    }

    fn cell<T: Serialize + ?Sized>(
        &mut self,
        key: &str,
        value: &T,
    ) -> std::result::Result<(), RowError> {
        let name = Some(self.column(key));
        value.serialize(Cells {
            row: &mut *self.row,
            name,
        })
    }
}

impl ser::SerializeStruct for Fields<'_> {
    type Ok = ();
    type Error = RowError;
    fn serialize_field<T: Serialize + ?Sized>(
        &mut self,
        key: &'static str,
        value: &T,
    ) -> std::result::Result<(), RowError> {
        self.cell(key, value)
    }
    fn end(self) -> std::result::Result<(), RowError> {
        Ok(())
    }
}

impl ser::SerializeMap for Fields<'_> {
    type Ok = ();
    type Error = RowError;
    fn serialize_key<T: Serialize + ?Sized>(
        &mut self,
        key: &T,
    ) -> std::result::Result<(), RowError> {
        let key = match serde_json::to_value(key) {
            Ok(serde_json::Value::String(s)) => s,
            Ok(other) => other.to_string(),
            Err(e) => return Err(ser::Error::custom(e)),
        };
        self.key = Some(key);
        Ok(())
    }
    fn serialize_value<T: Serialize + ?Sized>(
        &mut self,
        value: &T,
    ) -> std::result::Result<(), RowError> {
        let key = self.key.take().unwrap_or_default();
        self.cell(&key, value)
    }
    fn end(self) -> std::result::Result<(), RowError> {
        Ok(())
    }
}
