//! The dataset crate's error type: every message names the file and says what to do.

use std::path::PathBuf;

/// What went wrong with a dataset. Messages name the file and say what to do.
#[derive(Debug, thiserror::Error)]
pub enum DatasetError {
    /// A file could not be read or written.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The error.
        #[source]
        source: std::io::Error,
    },
    /// A config value is out of range.
    #[error("invalid config: {0}")]
    Invalid(#[from] suction_schema::InvalidConfig),
    /// A config file was refused.
    #[error("{}: {source}", path.display())]
    ConfigFile {
        /// The file.
        path: PathBuf,
        /// Why.
        source: crate::config::ConfigError,
    },
    /// A manifest file that does not parse.
    #[error("{}: not a dataset manifest: {source}", path.display())]
    NotAManifest {
        /// The file.
        path: PathBuf,
        /// What the JSON parser said.
        source: serde_json::Error,
    },
    /// The folder holds another dataset.
    #[error(
        "{} holds a dataset made with a different {what}:\n  {detail}\n\
         hint: choose another output folder, or delete this one to start over",
        dir.display()
    )]
    Mismatch {
        /// The folder.
        dir: PathBuf,
        /// `config` or `mesh set`.
        what: &'static str,
        /// The first difference.
        detail: String,
    },
    /// A dataset folder in the first layout (side files without the `_` prefix).
    #[error(
        "{}: a dataset in the first folder layout (config.toml beside the shards); \
         run `suction migrate {}` to rename its side files, then run this again",
        dir.display(), dir.display()
    )]
    Legacy {
        /// The folder.
        dir: PathBuf,
    },
    /// A mesh problem.
    #[error(transparent)]
    Mesh(#[from] suction_mesh::MeshError),
    /// The scene source could not make a scene's examples.
    #[error("scene source: {0}")]
    Scenes(String),
    /// A scene problem.
    #[error(transparent)]
    Scene(#[from] suction_grasp::scene::SceneError),
    /// An example could not be drawn.
    #[error(transparent)]
    Sample(#[from] suction_grasp::SampleError),
    /// Encoding or decoding Parquet failed.
    #[error("{}: {source}", path.display())]
    Parquet {
        /// The file.
        path: PathBuf,
        /// The Arrow, Parquet or schema error.
        source: Box<dyn std::error::Error + Send + Sync>,
    },
    /// A shard's columns could not be read.
    #[error(transparent)]
    Read(#[from] suction_schema::read::ReadError),
    /// A shard range outside the dataset.
    #[error("shard range {start}..{end} is outside 0..{count}")]
    ShardRange {
        /// Start.
        start: u64,
        /// End.
        end: u64,
        /// Shard count.
        count: u64,
    },
}
