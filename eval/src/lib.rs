//! The evaluation stage: architecture sweeps and noise-robustness studies of the grasp-quality
//! CNN, written up as a report (… → training → **reports**).
//!
//! A sweep folder (`reports/<name>/`) holds everything:
//!
//! ```text
//! sweep.toml            the exact sweep config (a second run with another config is refused)
//! dataset.json          the dataset folder and the SHA-256 of its manifest
//! members/<id>/         one suction-train run folder per member, plus its eval.json
//! noise/predictions.csv every noise-study prediction
//! index.md, *.csv, *.png the report
//! ```
//!
//! - [`config`]: the sweep config and presets (`paper`, `default`, `tiny`).
//! - [`sweep`]: creating/opening a sweep folder, training and evaluating one member (an
//!   independent, resumable job: locally one after another, or one Slurm array task each).
//! - [`noise`]: the noise study's grasps, re-rendered at each σ, scored by the models.
//! - [`fits`]: the noise study's polynomial fits and monotonicity, top-k overlap.
//! - [`study`]: the picking and ranking studies on the picking benchmark's scenes
//!   ([`picking`]: its chart and Slurm array; [`ranking`]: its per-scene scores and tables).
//! - [`report`]: gathering every result into tables, plots and `index.md`; [`plot`] draws.

#![deny(missing_docs)]

pub mod config;
mod error;
pub mod fits;
pub mod noise;
pub mod noise_study;
pub mod picking;
pub mod plot;
pub mod ranking;
pub mod report;
pub mod study;
pub mod sweep;

pub use config::{Member, SweepConfig};
pub use error::EvalError;
pub use sweep::{MemberResult, Sweep};

use std::path::{Path, PathBuf};

/// Writes a file atomically ([`suction_schema::write_atomic`]), naming it on failure.
pub(crate) fn write_file(path: &Path, bytes: &[u8]) -> Result<(), EvalError> {
    suction_schema::write_atomic(path, bytes).map_err(|e| EvalError::io(path, e))
}

/// Trains and evaluates every member of `sweep` in turn (skipping finished ones), then, with
/// `report`, writes the report and returns its path: `suction-eval sweep`.
pub fn run_sweep(
    sweep: &Sweep,
    report: bool,
    log: &mut dyn FnMut(&str),
) -> Result<Option<PathBuf>, EvalError> {
    let members = sweep.members();
    log(&format!(
        "sweep {} over {}: {} members into {}",
        sweep.config.name,
        sweep.data.path.display(),
        members.len(),
        sweep.dir.display()
    ));
    for (i, m) in members.iter().enumerate() {
        log(&format!("[{}/{}] {}", i + 1, members.len(), m.id));
        sweep.run_member(i, None, true, &mut *log)?;
    }
    if report { report::write_report(sweep).map(Some) } else { Ok(None) }
}
