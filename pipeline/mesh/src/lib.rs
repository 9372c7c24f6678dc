//! Triangle meshes for suction-grasp datasets.
//!
//! This crate is the first stage of the data flow (meshes → scenes → grasps → rows → shards):
//! it turns files on disk (OBJ, STL, PLY) or the built-in procedural shapes into validated
//! [`Mesh`] values in metres, each with a content hash that identifies it in the dataset.
//!
//! - [`load`]: reading one file ([`load_mesh_file`]).
//! - [`validate`]: the checks every mesh passes before it is used ([`MeshError`],
//!   [`MeshWarning`]).
//! - [`procedural`]: the offline default set (boxes, cylinders, spheres, … and bumpy or dented
//!   variants).
//! - [`library`]: a set of meshes from a folder, a YCB download folder or the built-in set.
//! - [`split`]: the fixed split of the objects into the picking benchmark's half and the
//!   training half (unseen objects).
//! - [`ycb`]: downloading and unpacking the official YCB `google_16k` archives.

mod error;
pub mod library;
pub mod load;
pub mod procedural;
pub mod split;
pub mod validate;
pub mod ycb;

pub use error::MeshError;
pub use library::{MeshLibrary, MeshSet};
pub use load::{LoadOptions, load_mesh_file};
pub use validate::MeshWarning;

use parry3d_f64::math::Vector;

/// A point or vector in metres (the mesh's own frame, after any recorded scale).
pub type Point = Vector;

/// A validated, closed-or-warned triangle mesh in metres.
#[derive(Debug, Clone)]
pub struct Mesh {
    /// The mesh's name in the dataset (`mesh` column): for a mesh folder, its path relative to
    /// the folder without extension; for YCB, the object id; for built-ins, the shape name.
    pub name: String,
    /// Hex SHA-256 of the mesh's content: the file's bytes for a file (so `sha256sum` agrees),
    /// the canonical OBJ text ([`Mesh::to_obj`]) for a built-in shape.
    pub sha256: String,
    /// Vertex positions in metres: the file's coordinates times [`Mesh::scale`].
    pub vertices: Vec<Point>,
    /// Triangles as indices into `vertices`, counter-clockwise seen from outside where the file
    /// is consistently wound.
    pub triangles: Vec<[u32; 3]>,
    /// The factor applied to the file's coordinates (1 for metres, 0.001 for millimetres).
    pub scale: f64,
    /// What validation noticed but did not refuse.
    pub warnings: Vec<MeshWarning>,
}

impl Mesh {
    /// Axis-aligned bounds of the vertices `(min, max)`, in metres.
    pub fn bounds(&self) -> (Point, Point) {
        let mut lo = Point::splat(f64::INFINITY);
        let mut hi = Point::splat(f64::NEG_INFINITY);
        for v in &self.vertices {
            lo = lo.min(*v);
            hi = hi.max(*v);
        }
        (lo, hi)
    }

    /// `true` when validation found the surface closed and edge-manifold.
    pub fn is_closed(&self) -> bool {
        !self
            .warnings
            .iter()
            .any(|w| matches!(w, MeshWarning::Open { .. } | MeshWarning::NonManifold { .. }))
    }

    /// The mesh as Wavefront OBJ text (`v` and `f` lines only). Coordinates are printed with
    /// Rust's shortest round-trip formatting, so reading the text back as f64 gives the same
    /// vertices bit for bit. Built-in shapes are hashed over this text.
    pub fn to_obj(&self) -> String {
        use std::fmt::Write;
        let mut s = String::with_capacity(self.vertices.len() * 40 + self.triangles.len() * 20);
        let _ = writeln!(s, "# {} (suction built-in procedural mesh, metres)", self.name);
        for v in &self.vertices {
            let _ = writeln!(s, "v {:?} {:?} {:?}", v.x, v.y, v.z);
        }
        for t in &self.triangles {
            let _ = writeln!(s, "f {} {} {}", t[0] + 1, t[1] + 1, t[2] + 1);
        }
        s
    }
}

pub use suction_schema::sha256_hex;
