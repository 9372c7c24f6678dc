//! Suction grasps: from a posed mesh to a labelled example.
//!
//! This crate implements `grasp-metric.md` (see `docs/metric.md` in the repository): the
//! second and third stage of the data flow (meshes → **scenes → grasps** → rows → shards).
//!
//! - [`scene`]: a mesh placed on the table ([`scene::MeshModel`], [`scene::Scene`]).
//! - [`raycast`]: the height field `h(x, y)`, `n(x, y)` under vertical rays.
//! - [`seal`]: the conical-spring seal test of one octagon rotation.
//! - [`wrench`] and [`qp`]: the grasp wrench matrix and the soft-constrained QP.
//! - [`patch`]: the 11×11×3 observation.
//! - [`grasp`]: one grasp, all rotations, the label.
//! - [`sample`]: drawing examples deterministically from (seed, index).
//! - [`explain`]: a human- and machine-readable account of one grasp.
//! - [`baseline`]: analytic scorers of an observed patch (plane fit, the metric on the patch).
//! - [`config`]: every constant, with the spec's defaults.

#![deny(missing_docs)]

pub mod baseline;
pub mod config;
pub mod explain;
pub mod grasp;
pub mod hold;
pub mod math;
pub mod patch;
pub mod qp;
pub mod raycast;
pub mod rng;
pub mod sample;
pub mod scene;
pub mod seal;
pub mod wrench;

pub use config::{MetricConfig, PatchConfig, PoseMode, QpSolverKind, SamplingConfig};
pub use grasp::{GraspEvaluation, evaluate};
pub use math::{GraspCenter, Pose, Radius};
pub use sample::{Generator, GeneratorConfig, GraspExample, SampleError};
pub use scene::{MeshModel, RaycastBackend, Scene};
