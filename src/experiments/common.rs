//! What the chapters' experiments share: the seed of a run, writing a figure's files, and the
//! value-based model learners of chapters 6 and 7 on the chain ([`crate::env::tabular::chain`])
//! with its two model classes.

use std::path::{Path, PathBuf};

use nalgebra::{DMatrix, DVector};

use crate::env::tabular::{FiniteMdp, CHAIN_BLOCKS, CHAIN_STATES};
use crate::error::Result;
use crate::exact::{q_from_v, value_iteration};
use crate::io::write_atomic;
use crate::mbrl::itervaml::{greedy_value, itervaml, CHAIN_ITERATIONS};
use crate::mbrl::model_class::{BlockClass, BlockModel, TransitionCounts};
use crate::mbrl::vaml::fit_vaml;
use crate::plot::Figure;

/// The seed of run `r` of an experiment seeded with `seed`: `seed · 1000003 + r` (wrapping), so
/// runs of different experiments seeded alike share their streams (common random numbers).
pub fn run_seed(seed: u64, r: usize) -> u64 {
    seed.wrapping_mul(1_000_003).wrapping_add(r as u64)
}

/// Writes `text` to `out_dir/file` atomically and returns the path.
pub(crate) fn save_text(out_dir: &Path, file: &str, text: &str) -> Result<PathBuf> {
    let path = out_dir.join(file);
    write_atomic(&path, text.as_bytes())?;
    Ok(path)
}

/// Writes `figure` to `out_dir/file` and returns the path.
pub(crate) fn save_figure(out_dir: &Path, file: &str, figure: &Figure) -> Result<PathBuf> {
    let path = out_dir.join(file);
    figure.save(&path)?;
    Ok(path)
}

/// How a model is learned.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Method {
    /// Maximum likelihood.
    Mle,
    /// VAML with a linear value class.
    Vaml,
    /// Iterative VAML.
    IterVaml,
}

impl Method {
    /// All three, in the chapter's order.
    pub const ALL: [Method; 3] = [Method::Mle, Method::Vaml, Method::IterVaml];

    /// The method's name in figures and tables.
    pub fn label(self) -> &'static str {
        match self {
            Method::Mle => "MLE",
            Method::Vaml => "VAML",
            Method::IterVaml => "IterVAML",
        }
    }
}

/// The chain's model classes: `("tabular", matched)` and `("aggregated", mismatched)`, the
/// latter [`CHAIN_BLOCKS`] contiguous blocks.
pub fn chain_classes() -> Vec<(&'static str, BlockClass)> {
    vec![
        ("tabular", BlockClass::tabular(CHAIN_STATES)),
        (
            "aggregated",
            BlockClass::contiguous(CHAIN_STATES, CHAIN_BLOCKS).expect("5 blocks fit 20 states"),
        ),
    ]
}

// ANCHOR: learned_values
/// The value `V̂` and action values `Q̂` a method computes from `data`: value iteration in the
/// fitted model (to `10⁻¹⁰`) for MLE and VAML (value class spanned by `features`),
/// [`CHAIN_ITERATIONS`] steps of IterVAML.
pub fn learned_values(
    mdp: &FiniteMdp,
    class: &BlockClass,
    method: Method,
    data: &TransitionCounts,
    features: &DMatrix<f64>,
) -> Result<(DVector<f64>, DMatrix<f64>)> {
    let plan = |model: BlockModel| -> Result<(DVector<f64>, DMatrix<f64>)> {
        let model_mdp = model.to_mdp(mdp)?;
        let (v, _) = value_iteration(&model_mdp, 1e-10, 100_000)?;
        let q = q_from_v(&model_mdp, &v)?;
        Ok((v, q))
    };
    match method {
        Method::Mle => plan(class.fit_mle(data)?),
        Method::Vaml => plan(fit_vaml(class, data, features)?),
        Method::IterVaml => {
            let steps = itervaml(mdp, class, data, CHAIN_ITERATIONS)?;
            let q = steps.last().expect("at least one iteration").q.clone();
            Ok((greedy_value(&q), q))
        }
    }
}
// ANCHOR_END: learned_values
