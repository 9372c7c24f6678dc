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
//! - [`stats`]: polynomial fits and monotonicity, Kendall's τ-b, top-k overlap.
//! - [`report`]: gathering every result into tables, plots and `index.md`; [`plot`] draws.

#![deny(missing_docs)]

pub mod config;
pub mod noise;
pub mod noise_study;
pub mod picking;
pub mod plot;
pub mod report;
pub mod stats;
pub mod sweep;

pub use config::{Member, SweepConfig};
pub use sweep::{MemberResult, Sweep};

use std::path::{Path, PathBuf};

/// What went wrong in a sweep.
#[derive(Debug, thiserror::Error)]
pub enum EvalError {
    /// A file could not be read or written.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The error.
        #[source]
        source: std::io::Error,
    },
    /// Bad config, or a folder that holds another sweep.
    #[error("{0}")]
    Config(String),
    /// Bad or missing data.
    #[error("{0}")]
    Data(String),
    /// Training or inference failed.
    #[error(transparent)]
    Train(#[from] suction_train::TrainError),
    /// A plot could not be drawn.
    #[error("plot {}: {message}", path.display())]
    Plot {
        /// The image.
        path: PathBuf,
        /// What failed.
        message: String,
    },
}

impl EvalError {
    pub(crate) fn io(path: &Path, source: std::io::Error) -> Self {
        Self::Io { path: path.into(), source }
    }
}

/// Writes a file atomically ([`suction_schema::write_atomic`]), naming it on failure.
pub(crate) fn write_file(path: &Path, bytes: &[u8]) -> Result<(), EvalError> {
    suction_schema::write_atomic(path, bytes).map_err(|e| EvalError::io(path, e))
}
