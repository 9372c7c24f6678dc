//! The CNNB-CL grasp planner (the paper's Algorithm 2): from a camera's point cloud or depth
//! image to ranked suction grasps, and the choice of one by force–torque feedback.
//!
//! Data flow: sensor input → [`preprocess`] (2.1: world frame, table removal, voxels,
//! clusters) → [`candidates`] (2.2 sampling, 2.4 the dataset's patch cropped from the cloud)
//! → [`score`] (2.5–2.6: a trained model or a baseline) → [`select`] (2.8 smoothing, 2.9 top
//! k, 2.10 strategies and the feedback state) → [`planner::Plan`]. [`speed`] is Eq. 4;
//! [`load`] the lift's load estimated from the cloud (an optional check on the top k).
//!
//! Sensor formats live in [`camera`] (intrinsics, extrinsics, depth images, masks) and
//! [`cloud`] (PLY, PCD), read through [`input::Input`]; they, [`preprocess`] and
//! [`candidates`] are the `suction-sensor` crate's (the dataset's scene source crops with
//! the same code); [`repeat`] times repeated plans; outputs in [`draw`] (top-view PNG) and [`export`] (SuctionNet
//! `.npz`). The trained CNN plugs in through [`score::Scorer`], implemented in the
//! torch-linked `suction` build so that this crate stays free of libtorch.
//!
//! ```no_run
//! use suction_plan::{PlanConfig, PointCloud, FeedbackState, plan, score::PlaneFit};
//! let cloud = PointCloud::read("scene/cloud.ply".as_ref(), 1.0)?;
//! let cfg = PlanConfig::default();
//! let mut state = FeedbackState::new(cfg.strategies.clone());
//! let planned = plan(&cloud, None, &mut PlaneFit { f_n: cfg.f_n }, &mut state, &cfg)?;
//! println!("grasp at {:?}", planned.plan.selected.position_camera);
//! # Ok::<(), suction_plan::PlanError>(())
//! ```

pub use suction_sensor::{camera, candidates, cloud, preprocess};
pub mod config;
pub mod draw;
pub mod error;
pub mod export;
pub mod input;
pub mod load;
pub mod planner;
pub mod refine;
pub mod repeat;
pub mod score;
pub mod select;
pub mod speed;

pub use config::{ForgetFailures, Overrides, PlanConfig, Strategy};
pub use error::PlanError;
pub use input::Input;
pub use planner::{Plan, Planned, Scored, plan};
pub use select::{FeedbackState, Outcome};
pub use suction_sensor::{
    CropConfig, Cropped, DepthImage, Intrinsics, NotARigidMotion, PointCloud, Rigid, SensorError,
    crop_candidates, depth_to_cloud,
};

/// Writes a file atomically (temporary file, then rename), naming it on failure.
pub(crate) fn write_file(path: &std::path::Path, bytes: &[u8]) -> Result<(), PlanError> {
    suction_schema::write_atomic(path, bytes).map_err(|e| PlanError::io(path, e))
}
