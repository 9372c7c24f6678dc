//! The reference height field: parry3d ray casts against the mesh BVH.

use super::{HeightField, SurfaceHit, upward};
use crate::math::{Pose, Vector};
use parry3d_f64::query::{Ray, RayCast};
use parry3d_f64::shape::TriMesh;

/// Casts a ray straight down from above the object for each query.
pub struct ParryHeightField<'a> {
    mesh: &'a TriMesh,
    pose: parry3d_f64::math::Pose,
    /// Height of the ray origins: above the highest posed point.
    z_start: f64,
}

impl<'a> ParryHeightField<'a> {
    /// A height field over `mesh` placed at `pose`; `z_top` is the highest posed point.
    pub fn new(mesh: &'a TriMesh, pose: &Pose, z_top: f64) -> Self {
        Self { mesh, pose: pose.to_parry(), z_start: z_top + 1.0 }
    }
}

impl HeightField for ParryHeightField<'_> {
    fn probe(&self, x: f64, y: f64) -> Option<SurfaceHit> {
        // parry's ray-triangle test is not watertight: a ray exactly through an edge shared
        // by two triangles (octagon vertices often fall on the edges of a regular
        // tessellation) can slip between them and report a hit on a lower sheet, or none.
        // Rays a nanometre to each side do not pass through that edge. The direct hit stands
        // unless a nudged ray finds the surface clearly (a micrometre) higher.
        const NUDGE: f64 = 1e-9;
        const SLIP: f64 = 1e-6;
        let direct = self.cast(x, y);
        let nudged = [(NUDGE, 0.0), (-NUDGE, 0.0), (0.0, NUDGE), (0.0, -NUDGE)]
            .into_iter()
            .filter_map(|(dx, dy)| self.cast(x + dx, y + dy))
            .max_by(|a, b| a.height.total_cmp(&b.height));
        match (direct, nudged) {
            (Some(d), Some(n)) if n.height > d.height + SLIP => Some(n),
            (None, n) => n,
            (d, _) => d,
        }
    }
}

impl ParryHeightField<'_> {
    fn cast(&self, x: f64, y: f64) -> Option<SurfaceHit> {
        let ray = Ray::new(Vector::new(x, y, self.z_start), Vector::NEG_Z);
        let hit = self.mesh.cast_ray_and_get_normal(&self.pose, &ray, f64::MAX, true)?;
        let normal = upward(hit.normal.normalize());
        Some(SurfaceHit { height: self.z_start - hit.time_of_impact, normal })
    }
}
