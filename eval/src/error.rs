//! The one error type of the evaluation stage (sweeps, the noise study, the picking and
//! ranking studies): each variant names the folder, file or setting that failed.

use std::path::{Path, PathBuf};

/// What went wrong in a sweep.
#[derive(Debug, thiserror::Error)]
pub enum EvalError {
    /// A file could not be read or written.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The error.
        #[source]
        source: std::io::Error,
    },
    /// A sweep config value out of range.
    #[error("invalid sweep config: {0}")]
    Invalid(#[from] suction_schema::InvalidConfig),
    /// The dataset folder (or its manifest) is missing.
    #[error(
        "{}: {source}\nhint: pass the dataset folder with DATA=… (made and finalized by `make dataset`)",
        path.display()
    )]
    NoDataset {
        /// The folder or manifest.
        path: PathBuf,
        /// The error.
        source: std::io::Error,
    },
    /// The folder is not a sweep.
    #[error(
        "{}: {source}\nhint: start the sweep with `suction-eval sweep --preset … --data … --out {}`",
        path.display(), dir.display()
    )]
    NotASweep {
        /// The sweep folder.
        dir: PathBuf,
        /// Its config file.
        path: PathBuf,
        /// The error.
        source: std::io::Error,
    },
    /// The folder holds a sweep with another config.
    #[error(
        "{} holds a sweep with another config ({})\nhint: choose another OUT folder, or run \
         `suction-eval sweep --out {}` with no preset to continue that one",
        dir.display(), dir.join(crate::sweep::CONFIG_FILE).display(), dir.display()
    )]
    OtherSweep {
        /// The sweep folder.
        dir: PathBuf,
    },
    /// The folder holds a sweep over another dataset.
    #[error(
        "{} is a sweep over {} (manifest {}), not {} (manifest {})\nhint: choose another OUT folder",
        dir.display(), was.display(), short(was_sha256), now.display(), short(now_sha256)
    )]
    OtherDataset {
        /// The sweep folder.
        dir: PathBuf,
        /// The dataset it was made over.
        was: PathBuf,
        /// That dataset's manifest hash.
        was_sha256: String,
        /// The dataset asked for now.
        now: PathBuf,
        /// Its manifest hash.
        now_sha256: String,
    },
    /// The sweep's dataset was regenerated or changed after the sweep started.
    #[error(
        "{}: the dataset changed since the sweep started (manifest {} → {})\nhint: start a new \
         sweep in another folder",
        data.display(), short(was_sha256), short(now_sha256)
    )]
    DatasetChanged {
        /// The dataset folder.
        data: PathBuf,
        /// The manifest hash the sweep recorded.
        was_sha256: String,
        /// The manifest hash now.
        now_sha256: String,
    },
    /// A sweep side file that does not parse.
    #[error("{}: {message}", path.display())]
    Parse {
        /// The file.
        path: PathBuf,
        /// What the parser said.
        message: String,
    },
    /// A member index past the end of the sweep.
    #[error("member index {index} out of range: the sweep has {count} members (0..{count})")]
    MemberIndex {
        /// The index asked for.
        index: usize,
        /// How many members the sweep has.
        count: usize,
    },
    /// Members still to train before the report can be written.
    #[error(
        "{}: members not finished: {}\nhint: run `suction-eval sweep --out {}` to train them",
        dir.display(), missing.join(", "), dir.display()
    )]
    Unfinished {
        /// The sweep folder.
        dir: PathBuf,
        /// The members not done.
        missing: Vec<String>,
    },
    /// The dataset holds no test rows.
    #[error("{}: no test rows to evaluate on", data.display())]
    NoTestRows {
        /// The dataset folder.
        data: PathBuf,
    },
    /// Too few sealed test rows for the noise study's fit.
    #[error(
        "only {found} sealed test rows found; the noise study needs more than {needed}\nhint: a \
         larger dataset, or a larger noise.scan_limit"
    )]
    TooFewSealed {
        /// Sealed test rows found.
        found: usize,
        /// The fit's minimum.
        needed: usize,
    },
    /// A shard could not be read.
    #[error(transparent)]
    Read(#[from] suction_schema::read::ReadError),
    /// A Slurm script could not be written or submitted.
    #[error(transparent)]
    Batch(#[from] suction_batch::BatchError),
    /// Training or inference failed.
    #[error(transparent)]
    Train(#[from] suction_train::TrainError),
    /// Settings that cannot work together, with what to do instead.
    #[error("{0}")]
    Usage(String),
    /// A trained model that cannot be loaded.
    #[error("{}: cannot load the model (trained by an incompatible version?)", run.display())]
    Model {
        /// The run folder.
        run: PathBuf,
        /// Why.
        #[source]
        source: Box<suction_train::TrainError>,
    },
    /// `--cell` or `--report-only` on a folder without a benchmark.
    #[error("{}: --cell and --report-only need an existing benchmark folder", dir.display())]
    NoBench {
        /// The folder.
        dir: PathBuf,
        /// Why it could not be opened.
        #[source]
        source: Box<suction_picking::BenchError>,
    },
    /// The benchmark folder cannot be used.
    #[error(transparent)]
    Bench(Box<suction_picking::BenchError>),
    /// A scene of the ranking study could not be planned or labelled.
    #[error("level {level}, scene {scene}")]
    Scene {
        /// Its level.
        level: u8,
        /// Its number.
        scene: u64,
        /// Why.
        #[source]
        source: Box<suction_picking::PickError>,
    },
    /// A plot could not be drawn.
    #[error("plot {}: {message}", path.display())]
    Plot {
        /// The image.
        path: PathBuf,
        /// What failed.
        message: String,
    },
}

/// The first 12 hex digits of a hash, as the messages show it.
fn short(sha256: &str) -> &str {
    &sha256[..12.min(sha256.len())]
}

impl From<suction_picking::BenchError> for EvalError {
    fn from(e: suction_picking::BenchError) -> Self {
        Self::Bench(Box::new(e))
    }
}

impl EvalError {
    pub(crate) fn io(path: &Path, source: std::io::Error) -> Self {
        Self::Io { path: path.into(), source }
    }
}
