//! One function per book figure. Each returns its data and its [`crate::plot::Figure`], so the
//! same code drives the chapter test (small budget), the book figure (`rlbook figures`), the
//! notebook cell and the CLI.

pub mod ch01;

use std::path::{Path, PathBuf};

use crate::error::{Error, Result};

/// The figures `rlbook figures` knows, with a one-line description.
pub const FIGURES: &[(&str, &str)] = &[(
    "reinforce_cartpole",
    "Ch. 1: REINFORCE learning curve on CartPole-v1, mean ± std over 5 seeds, and its per-seed table",
)];

/// Regenerates one figure (or all, for `None`) into `out_dir`, returning the files written (an
/// SVG per figure, and for some a markdown table of the numbers behind it, which the book
/// includes rather than copies).
pub fn make_figures(name: Option<&str>, out_dir: &Path) -> Result<Vec<PathBuf>> {
    if let Some(n) = name {
        if !FIGURES.iter().any(|(f, _)| *f == n) {
            let names: Vec<&str> = FIGURES.iter().map(|(f, _)| *f).collect();
            return Err(Error::invalid(
                "figure",
                n,
                format!("must be one of {}", names.join(", ")),
            ));
        }
    }
    let mut written = Vec::new();
    for (figure, _) in FIGURES.iter().filter(|(f, _)| name.is_none_or(|n| n == *f)) {
        let path = out_dir.join(format!("{figure}.svg"));
        match *figure {
            "reinforce_cartpole" => {
                let exp = ch01::reinforce_cartpole(&ch01::FIGURE_SEEDS, &ch01::figure_config())?;
                exp.figure.save(&path)?;
                let table = out_dir.join(format!("{figure}_seeds.md"));
                crate::io::write_atomic(&table, ch01::seed_table(&exp).as_bytes())?;
                written.push(table);
            }
            other => unreachable!("figure {other} is listed but has no generator"),
        }
        written.push(path);
    }
    Ok(written)
}
