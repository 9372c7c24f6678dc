//! Why a scene could not be made, read or rendered.

/// Why a scene could not be made, read or rendered.
#[derive(Debug, thiserror::Error)]
pub enum SceneError {
    /// A file could not be read or written, or a scene file does not parse or does not
    /// make sense.
    #[error(transparent)]
    File(#[from] suction_schema::FileError),
    /// The meshes could not be loaded.
    #[error(transparent)]
    Mesh(#[from] suction_mesh::MeshError),
    /// A mesh could not be prepared (degenerate hull, …).
    #[error(transparent)]
    Model(#[from] suction_grasp::scene::SceneError),
    /// A level this crate cannot build.
    #[error("level {level}: {problem}")]
    Level {
        /// The level asked for.
        level: u8,
        /// Why not.
        problem: String,
    },
    /// The scene source's settings or meshes cannot make examples.
    #[error("scene source: {0}")]
    Source(String),
    /// The sensor code failed (writing the depth image or cloud, cropping a view).
    #[error(transparent)]
    Sensor(#[from] suction_sensor::SensorError),
}
