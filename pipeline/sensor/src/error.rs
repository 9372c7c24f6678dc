//! The sensor code's error type: every variant names the file or the input that failed and why.

use std::path::PathBuf;

/// Why a sensor input could not be read or made into candidates.
#[derive(Debug, thiserror::Error)]
pub enum SensorError {
    /// A file could not be read or written, or is not what the planner accepts.
    #[error(transparent)]
    File(#[from] suction_schema::FileError),
    /// The input holds no usable point (empty, or every point NaN/infinite/zero depth).
    #[error(
        "{source_name}: no valid points (empty cloud, or every point is NaN, infinite or at zero depth)"
    )]
    EmptyCloud {
        /// The file or input the cloud came from.
        source_name: String,
    },
    /// No plane holds enough of the points to be the table.
    #[error(
        "{source_name}: no table plane found (the best plane holds {inliers} of {points} points, \
         fewer than {needed}); pass --extrinsics with a camera-to-world pose instead"
    )]
    NoTable {
        /// The file or input the cloud came from.
        source_name: String,
        /// Points on the best plane.
        inliers: usize,
        /// Points tried.
        points: usize,
        /// Points the table must hold.
        needed: usize,
    },
    /// Nothing is left above the table to grasp.
    #[error(
        "{source_name}: no object above the table ({points} points above it, clusters need {min_points})\nhint: a cloud already in the world frame (z up, table at z = 0) is read as a camera's (z along the view); pass --extrinsics with an identity pose for it"
    )]
    NoObjects {
        /// The file or input the cloud came from.
        source_name: String,
        /// Points above the table.
        points: usize,
        /// The smallest cluster kept.
        min_points: usize,
    },
    /// A setting is out of range.
    #[error("invalid setting {name} = {value}: {problem}")]
    Setting {
        /// The setting.
        name: &'static str,
        /// Its value, as given.
        value: String,
        /// The allowed range.
        problem: &'static str,
    },
}

impl SensorError {
    pub(crate) fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        Self::File(suction_schema::FileError::io(path, source))
    }

    pub(crate) fn format(path: impl Into<PathBuf>, problem: impl Into<String>) -> Self {
        Self::File(suction_schema::FileError::format(path, problem))
    }
}
