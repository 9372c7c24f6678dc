//! Height-field ray casting: the highest surface point of the posed mesh under `(x, y)`.
//!
//! Every ray of the metric is vertical (the cup axis is vertical), so the scene is queried as
//! a height field `h(x, y)` with the normal `n(x, y)` of the triangle hit (spec §3). A line
//! that misses the mesh is a miss (`None`): the table is not object.
//!
//! Two implementations answer the same question:
//! - [`ParryHeightField`]: a downward ray cast with parry3d against the mesh's BVH, the pose
//!   applied to the ray. The reference, used by `explain`.
//! - [`VerticalGrid`]: the posed triangles binned into a 2D grid, each query testing only the
//!   triangles over its cell, highest first. Several times faster; used for bulk generation.
//!   Tests check that both give the same heights and normals.

mod grid;
mod parry;

pub use grid::VerticalGrid;
pub use parry::ParryHeightField;

use crate::math::Vector;

/// A hit of a vertical ray.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SurfaceHit {
    /// Height of the highest intersection (metres).
    pub height: f64,
    /// Unit normal of the triangle hit, oriented so that `normal.z >= 0`.
    pub normal: Vector,
}

/// A posed scene seen from above.
pub trait HeightField: Sync {
    /// The highest surface point over `(x, y)`, or `None` where the vertical line misses.
    fn probe(&self, x: f64, y: f64) -> Option<SurfaceHit>;
}

/// Orients a triangle normal upward (spec §3: `n_z >= 0`).
pub(crate) fn upward(n: Vector) -> Vector {
    if n.z < 0.0 { -n } else { n }
}
