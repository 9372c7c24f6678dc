//! Why an episode or the benchmark folder failed: each variant names the file, the cell or
//! the episode.

use suction_schema::FileError;

/// Why an episode could not run.
#[derive(Debug, thiserror::Error)]
pub enum PickError {
    /// The scene could not be loaded or rendered.
    #[error(transparent)]
    Scene(#[from] suction_scene::SceneError),
    /// The planner failed.
    #[error(transparent)]
    Plan(#[from] suction_plan::PlanError),
}

/// Why the benchmark folder cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum BenchError {
    /// A file could not be read or written, or does not parse or does not fit.
    #[error(transparent)]
    File(#[from] FileError),
    /// An episode failed.
    #[error("level {level}, {planner}, episode {episode}: {source}")]
    Episode {
        /// Its level.
        level: u8,
        /// Its planner.
        planner: &'static str,
        /// Its number.
        episode: u64,
        /// Why.
        #[source]
        source: PickError,
    },
}
