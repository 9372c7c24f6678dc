//! The true scene seen from above: every object's surface and the table, as the metric's
//! height field, with which object each vertical line hits first.

use crate::Table;
use suction_grasp::math::Vector;
use suction_grasp::raycast::{HeightField, SurfaceHit, VerticalGrid};
use suction_grasp::{MeshModel, Pose};

/// What a vertical line over `(x, y)` hits first.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Hit {
    /// Object `k` of the scene.
    Object(usize),
    /// The table.
    Table,
}

/// One object of the true scene: its prepared mesh, pose, mass and top-view grid.
pub struct TrueObject<'a> {
    /// Index in the scene file.
    pub index: usize,
    /// The mesh.
    pub model: &'a MeshModel,
    /// Where it is now.
    pub pose: Pose,
    /// Mass (kg).
    pub mass_kg: f64,
    grid: VerticalGrid,
}

impl<'a> TrueObject<'a> {
    /// An object at `pose`.
    pub fn new(index: usize, model: &'a MeshModel, pose: Pose, mass_kg: f64) -> Self {
        let grid = VerticalGrid::new(&model.mesh.vertices, &model.mesh.triangles, &pose);
        Self { index, model, pose, mass_kg, grid }
    }

    /// The centre of mass, world frame.
    pub fn center_of_mass(&self) -> Vector {
        self.pose.apply(self.model.center_of_mass)
    }

    /// The highest point of this object over `(x, y)`.
    pub fn top(&self, x: f64, y: f64) -> Option<SurfaceHit> {
        self.grid.probe(x, y)
    }
}

/// The scene's objects on the table.
pub struct SceneField<'a> {
    /// The objects still on the table.
    pub objects: Vec<TrueObject<'a>>,
    /// The table rectangle (z = 0).
    pub table: Table,
}

impl SceneField<'_> {
    /// The first surface over `(x, y)` and what it belongs to; `None` off the table with no
    /// object there.
    pub fn probe_hit(&self, x: f64, y: f64) -> Option<(SurfaceHit, Hit)> {
        let mut best: Option<(SurfaceHit, Hit)> = None;
        for o in &self.objects {
            if let Some(h) = o.top(x, y)
                && best.is_none_or(|(b, _)| h.height > b.height)
            {
                best = Some((h, Hit::Object(o.index)));
            }
        }
        let on_table =
            x.abs() <= self.table.size_m[0] / 2.0 && y.abs() <= self.table.size_m[1] / 2.0;
        if best.is_none() && on_table {
            best = Some((SurfaceHit { height: 0.0, normal: Vector::Z }, Hit::Table));
        }
        best
    }

    /// The object with scene index `k`.
    pub fn object(&self, k: usize) -> Option<&TrueObject<'_>> {
        self.objects.iter().find(|o| o.index == k)
    }
}

impl HeightField for SceneField<'_> {
    fn probe(&self, x: f64, y: f64) -> Option<SurfaceHit> {
        self.probe_hit(x, y).map(|(h, _)| h)
    }
}
