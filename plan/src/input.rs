//! What the planner is given: a point cloud file, or a depth image with its intrinsics (and
//! an optional mask), read into one [`PointCloud`] in the camera frame.

use crate::camera::{DepthImage, Intrinsics, depth_to_cloud, read_mask};
use crate::cloud::PointCloud;
use crate::error::PlanError;
use std::path::PathBuf;

/// A scene as a sensor gives it.
#[derive(Debug, Clone, PartialEq)]
pub enum Input {
    /// A point cloud in the camera frame (`.ply` or `.pcd`), its coordinates multiplied by
    /// `scale` (0.001 for a cloud in mm).
    Cloud {
        /// The file.
        path: PathBuf,
        /// Metres per unit of the file.
        scale: f64,
    },
    /// A depth image (16-bit PNG, or float32 `.npy` in metres) with its intrinsics.
    Depth {
        /// The image.
        path: PathBuf,
        /// The intrinsics JSON.
        intrinsics: PathBuf,
        /// Metres per PNG depth unit.
        depth_scale: f64,
        /// A PNG whose nonzero pixels are the ones kept.
        mask: Option<PathBuf>,
    },
}

impl Input {
    /// Reads the input into a cloud in the camera frame.
    pub fn read(&self) -> Result<PointCloud, PlanError> {
        match self {
            Input::Cloud { path, scale } => Ok(PointCloud::read(path, *scale)?),
            Input::Depth { path, intrinsics, depth_scale, mask } => {
                let intr = Intrinsics::read(intrinsics)?;
                let depth = DepthImage::read(path, *depth_scale)?;
                let mask =
                    mask.as_deref().map(|m| read_mask(m, depth.width, depth.height)).transpose()?;
                Ok(depth_to_cloud(&depth, &intr, mask.as_deref(), path)?)
            }
        }
    }
}
