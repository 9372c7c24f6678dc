//! The mesh crate's error type: why a mesh (file, folder, download) was refused.

use std::path::PathBuf;

use crate::validate::MAX_EXTENT_M;

/// Why a mesh was refused. Every variant names the file (or built-in shape) it is about.
#[derive(Debug, thiserror::Error)]
pub enum MeshError {
    /// The file could not be read.
    #[error("{}: cannot read the file: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The underlying error.
        #[source]
        source: std::io::Error,
    },
    /// The extension is not one of `.obj`, `.stl`, `.ply`.
    #[error("{}: unsupported mesh format {ext:?} (expected .obj, .stl or .ply)", path.display())]
    UnsupportedFormat {
        /// The file.
        path: PathBuf,
        /// Its extension.
        ext: String,
    },
    /// The parser rejected the file.
    #[error("{}: not a valid {format} file: {message}", path.display())]
    Parse {
        /// The file.
        path: PathBuf,
        /// `OBJ`, `STL` or `PLY`.
        format: &'static str,
        /// What the parser said.
        message: String,
    },
    /// The file holds no triangles.
    #[error("{}: the mesh is empty ({vertices} vertices, 0 triangles)", path.display())]
    Empty {
        /// The file.
        path: PathBuf,
        /// How many vertices it had.
        vertices: usize,
    },
    /// A vertex coordinate is NaN or infinite.
    #[error("{}: vertex {index} has a non-finite coordinate ({x}, {y}, {z})", path.display())]
    NonFinite {
        /// The file.
        path: PathBuf,
        /// 0-based vertex index.
        index: usize,
        /// Its coordinates.
        x: f64,
        /// Its coordinates.
        y: f64,
        /// Its coordinates.
        z: f64,
    },
    /// A triangle refers to a vertex that does not exist.
    #[error(
        "{}: triangle {triangle} uses vertex {index}, but the mesh has only {vertices} vertices",
        path.display()
    )]
    IndexOutOfRange {
        /// The file.
        path: PathBuf,
        /// 0-based triangle index.
        triangle: usize,
        /// The bad vertex index (0-based).
        index: u64,
        /// Number of vertices.
        vertices: usize,
    },
    /// The mesh has no volume: every triangle has zero area, or it is flat in some direction.
    #[error("{}: degenerate mesh: {reason}", path.display())]
    Degenerate {
        /// The file.
        path: PathBuf,
        /// What makes it degenerate.
        reason: String,
    },
    /// The mesh is larger than any graspable object: most likely its units are millimetres.
    #[error(
        "{}: the mesh is {extent:.1} units across, which in metres is larger than any object a \
         suction cup picks (limit {limit} m); it is probably in millimetres\n\
         hint: set `scale = 0.001` in the mesh section of the config (or pass --scale 0.001)",
        path.display(),
        limit = MAX_EXTENT_M
    )]
    LooksLikeMillimetres {
        /// The file.
        path: PathBuf,
        /// The largest bounding-box extent, in the file's units times the scale.
        extent: f64,
    },
    /// A mesh library folder does not exist.
    #[error(
        "mesh folder {} does not exist\n\
         hint: `make meshes` downloads the YCB objects into meshes/ycb; `builtin` selects the \
         procedural set that needs no download",
        path.display()
    )]
    MissingFolder {
        /// The folder.
        path: PathBuf,
    },
    /// A mesh library folder holds no mesh files.
    #[error("{}: no .obj, .stl or .ply files found", path.display())]
    EmptyLibrary {
        /// The folder.
        path: PathBuf,
    },
    /// A download or archive problem (YCB).
    #[error("{what}: {message}")]
    Download {
        /// The URL or archive.
        what: String,
        /// What went wrong.
        message: String,
    },
}
