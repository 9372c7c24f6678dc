//! The grasp-quality CNN, trained with `tch` (libtorch) from the Parquet shards.
//!
//! The stage after the dataset (rows → shards → **training** → reports):
//! - [`config`]: training configs and presets (`paper`, `default`, `tiny`).
//! - [`model`]: the ResNet-style regressor, configurable in width, kernel and depth.
//! - [`data`]: the shards as a shuffled, streamed training split and an in-memory test split.
//! - [`input`]: the patch as the network sees it (cup radii, symmetries): one definition.
//! - [`adam`]: Adam with checkpointable state and gradient clipping.
//! - [`metrics`]: what a planner needs: ranking of sealed rows, top-10-of-2,000, regret@1,
//!   seal AUC, and the error metrics of the paper.
//! - [`baselines`]: the mean, plane-fit and patch-metric scorers beside every model.
//! - [`run`]: the training job, checkpoints, resume and the model card.
//! - [`infer`]: a saved model scoring patches.
//! - [`evaluation`]: a model beside the baselines on any dataset, and the table.

#![deny(missing_docs)]

pub mod adam;
pub mod baselines;
pub mod bench;
pub mod card;
pub mod config;
pub mod data;
pub mod evaluation;
pub mod infer;
pub mod input;
pub mod metrics;
pub mod model;
pub mod run;

pub use card::{EpochLog, ModelCard};
pub use config::{ModelConfig, TrainConfig};
pub use infer::Scorer;
pub use run::{TrainOptions, train};

use std::path::{Path, PathBuf};

/// What went wrong in training or inference.
#[derive(Debug, thiserror::Error)]
pub enum TrainError {
    /// A file could not be read or written.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The error.
        #[source]
        source: std::io::Error,
    },
    /// Bad or missing data.
    #[error("{0}")]
    Data(String),
    /// Bad config.
    #[error("{0}")]
    Config(String),
    /// libtorch failed.
    #[error("libtorch: {0}")]
    Torch(#[from] tch::TchError),
}

impl TrainError {
    fn io(path: &Path, source: std::io::Error) -> Self {
        Self::Io { path: path.into(), source }
    }
}
