//! The grasp-quality CNN, trained with `tch` (libtorch) from the Parquet shards.
//!
//! The stage after the dataset (rows → shards → **training** → reports):
//! - [`config`]: training configs and presets (`paper`, `default`, `tiny`).
//! - [`model`]: the ResNet-style regressor, configurable in width, kernel and depth.
//! - [`data`]: the shards as a shuffled, streamed training split and an in-memory test split.
//! - [`input`]: the patch as the network sees it (cup radii, symmetries): one definition.
//! - [`adam`]: Adam with checkpointable state and gradient clipping.
//! - [`parallel`]: data-parallel training steps over CPU worker threads.
//! - [`metrics`]: what a planner needs: ranking of sealed rows, top-10-of-2,000, regret@1,
//!   seal AUC, and the error metrics of the paper.
//! - [`baselines`]: the mean, plane-fit and patch-metric scorers beside every model.
//! - [`run`]: the training job, checkpoints, resume and the model card.
//! - [`calibration`]: the monotone map that puts the predictions back on the labels' scale.
//! - [`trees`]: gradient-boosted trees on hand features, mixed into a model's scores.
//! - [`infer`]: a saved model scoring patches.
//! - [`ensemble`]: several trained runs scored as one model (the mean of their predictions).
//! - [`evaluation`]: a model beside the baselines on any dataset, and the table.

#![deny(missing_docs)]

pub mod adam;
pub mod baselines;
pub mod bench;
pub mod calibration;
pub mod card;
pub mod config;
pub mod data;
pub mod ensemble;
mod error;
pub mod evaluation;
pub mod infer;
pub mod input;
pub mod metrics;
pub mod model;
pub mod parallel;
pub mod run;
pub mod trees;

pub use card::{EpochLog, ModelCard};
pub use config::{ModelConfig, TrainConfig};
pub use error::TrainError;
pub use infer::Scorer;
pub use run::{TrainOptions, train};
