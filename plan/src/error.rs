//! The planner's error type: every variant names the file or the input that failed and why.

use std::path::PathBuf;

/// Why a plan could not be made.
#[derive(Debug, thiserror::Error)]
pub enum PlanError {
    /// A file could not be read or written, or is not what the planner accepts.
    #[error(transparent)]
    File(#[from] suction_schema::FileError),
    /// The sensor input could not be read, or holds no table or no object.
    #[error(transparent)]
    Sensor(#[from] suction_sensor::SensorError),
    /// Every candidate was leaky or off the objects: nothing to rank.
    #[error(
        "no valid candidate among {sampled} sampled ({leaky} leaky: a hole inside the cup's ring)"
    )]
    NoCandidates {
        /// Candidates drawn.
        sampled: usize,
        /// Candidates excluded as leaky.
        leaky: usize,
    },
    /// A planner setting is out of range.
    #[error("invalid setting {name} = {value}: {problem}")]
    Setting {
        /// The setting.
        name: &'static str,
        /// Its value, as given.
        value: String,
        /// The allowed range.
        problem: &'static str,
    },
    /// The scorer failed (a model that cannot run, a wrong output size).
    #[error("scorer {scorer}: {problem}")]
    Scorer {
        /// The scorer's name.
        scorer: String,
        /// What went wrong.
        problem: String,
    },
}

impl PlanError {
    pub(crate) fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        Self::File(suction_schema::FileError::io(path, source))
    }

    pub(crate) fn format(path: impl Into<PathBuf>, problem: impl Into<String>) -> Self {
        Self::File(suction_schema::FileError::format(path, problem))
    }
}
