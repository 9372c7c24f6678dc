//! The one error type of training and inference: each variant names the file, folder or
//! setting that failed and why.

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
    /// The dataset folder has no manifest: not generated, or not finished.
    #[error("{0}\nhint: generate the dataset first (`make dataset`), or finalize it")]
    NoDataset(#[source] suction_dataset::DatasetError),
    /// The dataset's side files could not be read.
    #[error(transparent)]
    Dataset(#[from] suction_dataset::DatasetError),
    /// A shard could not be read.
    #[error(transparent)]
    Read(#[from] suction_schema::read::ReadError),
    /// `recipe.tipped_as_unsealed` on a scene shard made before the `tips` column.
    #[error(
        "{}: recipe.tipped_as_unsealed needs the scene source's `tips` column, which this shard \
         (made before it) lacks\nhint: generate the dataset again, or train with \
         recipe.tipped_as_unsealed = false",
        path.display()
    )]
    NoTips {
        /// The shard.
        path: PathBuf,
    },
    /// `recipe.robust_labels` on a scene shard without robust labels.
    #[error(
        "{}: recipe.robust_labels needs the scene source's `robust_quality` and \
         `robust_sealed_fraction`, which this shard lacks (made with scenes.robust_offset_mm = \
         0, or before the columns)\nhint: generate the dataset with scenes.robust_offset_mm > 0, \
         or train with recipe.robust_labels = false",
        path.display()
    )]
    NoRobust {
        /// The shard.
        path: PathBuf,
    },
    /// The dataset holds none of the rows asked for.
    #[error("{}: {what}", data.display())]
    NoRows {
        /// The dataset folder.
        data: PathBuf,
        /// Which rows were missing.
        what: &'static str,
    },
    /// A JSON file of a run (model card, checkpoint state) that does not parse.
    #[error("{}: {source}", path.display())]
    Json {
        /// The file.
        path: PathBuf,
        /// What the parser said.
        source: serde_json::Error,
    },
    /// A training config value out of range.
    #[error("invalid training config: {0}")]
    Invalid(#[from] suction_schema::InvalidConfig),
    /// The run folder holds a run made with another config.
    #[error("{} holds a run with another config\nhint: choose another run folder", dir.display())]
    OtherRun {
        /// The run folder.
        dir: PathBuf,
    },
    /// The run folder already holds this run, and resuming was not asked for.
    #[error(
        "{} already holds a run\nhint: pass --resume to continue it, or choose another run folder",
        dir.display()
    )]
    RunExists {
        /// The run folder.
        dir: PathBuf,
    },
    /// `device = "cuda"` on a machine where libtorch sees no GPU.
    #[error("device = \"cuda\" but libtorch sees no GPU")]
    NoGpu,
    /// A classifier run where a quality regressor is needed.
    #[error("{}: a classifier predicts levels, not qualities; evaluate a regressor", run.display())]
    NotARegressor {
        /// The run folder.
        run: PathBuf,
    },
    /// An ensemble folder ([`crate::ensemble`]) that cannot be read or made.
    #[error("{}: not a usable ensemble: {why}", dir.display())]
    Ensemble {
        /// The ensemble's folder.
        dir: PathBuf,
        /// What is wrong.
        why: String,
    },
    /// Fitting, reading or checking a model's trees ([`trees`]) failed.
    #[error("trees: {0}")]
    Trees(String),
    /// libtorch failed.
    #[error("libtorch: {0}")]
    Torch(#[from] tch::TchError),
}

impl TrainError {
    pub(crate) fn io(path: &Path, source: std::io::Error) -> Self {
        Self::Io { path: path.into(), source }
    }
}
