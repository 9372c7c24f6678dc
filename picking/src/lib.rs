//! The simulated random-picking benchmark (the paper's Table 4 without a robot).
//!
//! Data flow: a scene ([`suction_scene`]) is rendered by the virtual camera, a planner
//! ([`planners`], all through `suction_plan::plan`) picks a grasp from the noisy cloud, and
//! the [`execute`] model tries it on the **true** scene ([`field`]): the metric's seal and QP
//! on the whole scene's surface, the tool's clearance, the object's support, and the lift's
//! wrench against the cup's limits, with force–torque feedback (Eq. 4). [`episode`] repeats
//! that until the scene is clear; [`report`] turns episodes into Table 4's rows. Before the
//! scenes are drawn, [`premise`] checks that the cup can lift each object at all, and
//! [`seen`] tells the objects the model was trained on from the ones it never saw.
//!
//! The crate is torch-free: the trained network comes in as a `suction_plan::score::Scorer`
//! from the torch-linked `suction-eval picking` command.

pub mod bench;
pub mod episode;
mod error;
pub mod execute;
pub use suction_scene::field;
pub mod planners;
pub mod premise;
pub mod ranking;
pub mod report;
pub mod seen;

pub use bench::{Bench, BenchConfig};
pub use episode::{EpisodeConfig, EpisodeRecord, ShapeCache, run_episode};
pub use error::{BenchError, PickError};
pub use execute::{ExecConfig, Failure, Trial, execute};
pub use field::{SceneField, TrueObject};
pub use planners::PlannerKind;
pub use premise::PremiseRow;
pub use ranking::{RankOptions, SceneCandidates, ScorerView, rank_scene};
pub use seen::{Familiarity, TrainedMeshes};
