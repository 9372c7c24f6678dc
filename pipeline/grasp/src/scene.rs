//! Scenes: a mesh placed on the table by a pose (spec §2).
//!
//! [`MeshModel`] holds what is computed once per mesh: the parry BVH, the convex hull, the
//! centre of mass and the distribution of stable resting facets. [`Scene`] is a model in one
//! pose, with its top-view bounds and a fast height field for probing.

use crate::config::{PoseMode, SamplingConfig};
use crate::math::{Pose, Quat, Vector};
use crate::raycast::{HeightField, ParryHeightField, SurfaceHit, VerticalGrid};
use parry3d_f64::mass_properties::MassProperties;
use parry3d_f64::shape::TriMesh;
use rand::{Rng, RngExt};
use std::f64::consts::TAU;
use suction_mesh::Mesh;

/// Why a mesh cannot be turned into a scene model.
#[derive(Debug, thiserror::Error)]
#[error("mesh {name}: {message}")]
pub struct SceneError {
    /// The mesh.
    pub name: String,
    /// What failed.
    pub message: String,
}

/// A facet of the convex hull the mesh can rest on.
#[derive(Debug, Clone)]
pub struct RestingFacet {
    /// Outward unit normal of the facet (mesh frame).
    pub normal: Vector,
    /// Solid angle of the facet seen from the centre of mass (steradians).
    pub solid_angle: f64,
}

/// A mesh prepared for posing and ray casting.
pub struct MeshModel {
    /// The mesh.
    pub mesh: Mesh,
    /// parry's BVH over the triangles (mesh frame).
    pub trimesh: TriMesh,
    /// Vertices of the convex hull (mesh frame).
    pub hull_vertices: Vec<Vector>,
    /// Centre of mass (mesh frame), uniform density.
    pub center_of_mass: Vector,
    /// The stable resting facets, with their probabilities' weights.
    pub facets: Vec<RestingFacet>,
    cumulative: Vec<f64>,
}

impl MeshModel {
    /// Prepares a mesh. The centre of mass is the solid's (signed-volume integral) for a
    /// closed mesh, and the convex hull's for an open one (the mesh's warning says so).
    pub fn new(mesh: Mesh) -> Result<Self, SceneError> {
        let err = |message: String| SceneError { name: mesh.name.clone(), message };
        let trimesh = TriMesh::new(mesh.vertices.clone(), mesh.triangles.clone())
            .map_err(|e| err(format!("cannot build the BVH: {e:?}")))?;
        let (hull_vertices, hull_tris) = parry3d_f64::transformation::convex_hull(&mesh.vertices);
        if hull_tris.len() < 4 {
            return Err(err("the convex hull is degenerate".into()));
        }
        let hull_com = MassProperties::from_trimesh(1.0, &hull_vertices, &hull_tris).local_com;
        let center_of_mass = if mesh.is_closed() {
            let mp = MassProperties::from_trimesh(1.0, &mesh.vertices, &mesh.triangles);
            if mp.mass() > 0.0 && mp.local_com.is_finite() { mp.local_com } else { hull_com }
        } else {
            hull_com
        };
        let facets = resting_facets(&hull_vertices, &hull_tris, center_of_mass);
        if facets.is_empty() {
            return Err(err("no stable resting facet (centre of mass outside the hull?)".into()));
        }
        let mut cumulative = Vec::with_capacity(facets.len());
        let mut acc = 0.0;
        for f in &facets {
            acc += f.solid_angle;
            cumulative.push(acc);
        }
        Ok(Self { mesh, trimesh, hull_vertices, center_of_mass, facets, cumulative })
    }

    /// Draws a pose: `stable` (a facet by solid angle, a clutter tilt, a yaw) or `uniform`,
    /// then the translation that puts the lowest point on the table and the centre of mass
    /// above the origin.
    pub fn sample_pose(&self, cfg: &SamplingConfig, rng: &mut impl Rng) -> Pose {
        let rotation = match cfg.pose_mode {
            PoseMode::Stable => {
                let total = *self.cumulative.last().unwrap();
                let u = rng.random::<f64>() * total;
                let k = self.cumulative.partition_point(|&c| c <= u).min(self.facets.len() - 1);
                let face = Quat::from_rotation_arc(self.facets[k].normal, Vector::NEG_Z);
                let psi = rng.random::<f64>() * TAU;
                let tilt = rng.random::<f64>() * cfg.tilt_max_deg.to_radians();
                let axis = Vector::new(psi.cos(), psi.sin(), 0.0);
                let yaw = rng.random::<f64>() * TAU;
                Quat::from_rotation_z(yaw) * Quat::from_axis_angle(axis, tilt) * face
            }
            PoseMode::Uniform => uniform_rotation(rng),
        };
        self.rest_on_table(rotation)
    }

    /// The pose with this rotation whose lowest point touches `z = 0`, centre of mass over
    /// the origin.
    pub fn rest_on_table(&self, rotation: Quat) -> Pose {
        let rotation = rotation.normalize();
        let min_z =
            self.hull_vertices.iter().map(|v| (rotation * *v).z).fold(f64::INFINITY, f64::min);
        let com = rotation * self.center_of_mass;
        Pose::new(rotation, Vector::new(-com.x, -com.y, -min_z))
    }
}

/// A rotation uniform on SO(3) (Shoemake's method).
pub fn uniform_rotation(rng: &mut impl Rng) -> Quat {
    let (u1, u2, u3): (f64, f64, f64) = (rng.random(), rng.random(), rng.random());
    let (a, b) = ((1.0 - u1).sqrt(), u1.sqrt());
    Quat::from_xyzw(
        a * (TAU * u2).sin(),
        a * (TAU * u2).cos(),
        b * (TAU * u3).sin(),
        b * (TAU * u3).cos(),
    )
}

/// Groups coplanar hull triangles into facets and keeps those the mesh can rest on: the
/// projection of the centre of mass onto the facet's plane lies inside the facet.
fn resting_facets(v: &[Vector], tris: &[[u32; 3]], com: Vector) -> Vec<RestingFacet> {
    struct Group {
        normal: Vector,
        offset: f64,
        tris: Vec<[Vector; 3]>,
    }
    let scale = v.iter().map(|p| (*p - com).length()).fold(0.0, f64::max).max(1e-9);
    let mut groups: Vec<Group> = Vec::new();
    for t in tris {
        let [a, b, c] = t.map(|i| v[i as usize]);
        let n = (b - a).cross(c - a);
        if n.length() <= 1e-18 {
            continue;
        }
        let n = n.normalize();
        let d = n.dot(a);
        match groups
            .iter_mut()
            .find(|g| g.normal.dot(n) > 1.0 - 1e-9 && (g.offset - d).abs() < 1e-9 * scale)
        {
            Some(g) => g.tris.push([a, b, c]),
            None => groups.push(Group { normal: n, offset: d, tris: vec![[a, b, c]] }),
        }
    }
    let mut out = Vec::new();
    for g in groups {
        let p = com - g.normal * (g.normal.dot(com) - g.offset);
        let inside = g.tris.iter().any(|&[a, b, c]| {
            let tol = -1e-9 * scale;
            let s1 = (b - a).cross(p - a).dot(g.normal);
            let s2 = (c - b).cross(p - b).dot(g.normal);
            let s3 = (a - c).cross(p - c).dot(g.normal);
            s1 >= tol * (b - a).length()
                && s2 >= tol * (c - b).length()
                && s3 >= tol * (a - c).length()
        });
        if !inside {
            continue;
        }
        let solid_angle: f64 =
            g.tris.iter().map(|&[a, b, c]| triangle_solid_angle(a - com, b - com, c - com)).sum();
        if solid_angle > 0.0 {
            out.push(RestingFacet { normal: g.normal, solid_angle });
        }
    }
    out
}

/// Solid angle of a triangle seen from the origin (Van Oosterom & Strackee).
fn triangle_solid_angle(a: Vector, b: Vector, c: Vector) -> f64 {
    let (la, lb, lc) = (a.length(), b.length(), c.length());
    let num = a.dot(b.cross(c)).abs();
    let den = la * lb * lc + a.dot(b) * lc + a.dot(c) * lb + b.dot(c) * la;
    2.0 * num.atan2(den)
}

/// A mesh in one pose: what the sampler and the metric see.
pub struct Scene<'a> {
    /// The prepared mesh.
    pub model: &'a MeshModel,
    /// Its placement.
    pub pose: Pose,
    /// Top-view bounding box `[min_x, min_y, max_x, max_y]` of the posed mesh (metres).
    pub top_bounds: [f64; 4],
    /// Height of the highest posed point.
    pub top_z: f64,
    field: Field<'a>,
}

enum Field<'a> {
    Grid(VerticalGrid),
    Parry(ParryHeightField<'a>),
}

/// Which height field a scene probes with.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RaycastBackend {
    /// [`VerticalGrid`]: fast, for bulk generation.
    Grid,
    /// [`ParryHeightField`]: the parry3d reference.
    Parry,
}

impl<'a> Scene<'a> {
    /// Places `model` at `pose`.
    pub fn new(model: &'a MeshModel, pose: Pose, backend: RaycastBackend) -> Self {
        let (rot, t) = (pose.rotation(), pose.translation());
        let mut lo = Vector::splat(f64::INFINITY);
        let mut hi = Vector::splat(f64::NEG_INFINITY);
        for v in &model.hull_vertices {
            let p = rot * *v + t;
            lo = lo.min(p);
            hi = hi.max(p);
        }
        let field = match backend {
            RaycastBackend::Grid => {
                Field::Grid(VerticalGrid::new(&model.mesh.vertices, &model.mesh.triangles, &pose))
            }
            RaycastBackend::Parry => {
                Field::Parry(ParryHeightField::new(&model.trimesh, &pose, hi.z))
            }
        };
        Self { model, pose, top_bounds: [lo.x, lo.y, hi.x, hi.y], top_z: hi.z, field }
    }
}

impl HeightField for Scene<'_> {
    #[inline]
    fn probe(&self, x: f64, y: f64) -> Option<SurfaceHit> {
        match &self.field {
            Field::Grid(g) => g.probe(x, y),
            Field::Parry(p) => p.probe(x, y),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use suction_mesh::procedural::builtin;

    #[test]
    fn a_box_rests_on_its_six_faces_by_solid_angle() {
        let m = MeshModel::new(builtin("box_120x80x30").unwrap()).unwrap();
        assert_eq!(m.facets.len(), 6);
        let total: f64 = m.facets.iter().map(|f| f.solid_angle).sum();
        assert!((total - 4.0 * std::f64::consts::PI).abs() < 1e-9, "{total}");
        // The large faces (120 × 80) dominate.
        let big =
            m.facets.iter().filter(|f| f.normal.z.abs() > 0.99).map(|f| f.solid_angle).sum::<f64>();
        assert!(big / total > 0.5);
    }

    #[test]
    fn a_cone_never_rests_on_its_apex() {
        let m = MeshModel::new(builtin("cone_r50_h80").unwrap()).unwrap();
        assert!(m.facets.iter().all(|f| f.normal.z < 0.999), "apex-up facets only");
    }

    #[test]
    fn sampled_poses_touch_the_table() {
        let m = MeshModel::new(builtin("ellipsoid_70x45x30").unwrap()).unwrap();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        for mode in [PoseMode::Stable, PoseMode::Uniform] {
            let cfg = SamplingConfig { pose_mode: mode, ..Default::default() };
            for _ in 0..50 {
                let pose = m.sample_pose(&cfg, &mut rng);
                let min_z =
                    m.mesh.vertices.iter().map(|v| pose.apply(*v).z).fold(f64::INFINITY, f64::min);
                assert!(min_z.abs() < 1e-12, "{min_z}");
            }
        }
    }

    #[test]
    fn untilted_stable_box_poses_have_a_face_down() {
        let m = MeshModel::new(builtin("box_60x60x60").unwrap()).unwrap();
        let cfg = SamplingConfig { tilt_max_deg: 0.0, ..Default::default() };
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        for _ in 0..20 {
            let pose = m.sample_pose(&cfg, &mut rng);
            let s = Scene::new(&m, pose, RaycastBackend::Grid);
            assert!((s.top_z - 0.06).abs() < 1e-9, "{}", s.top_z);
        }
    }
}
