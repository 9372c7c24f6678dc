//! Rigid-body physics of a scene (rapier3d on the project's parry3d-f64): dropping objects into
//! piles, and re-settling the rest after a pick.
//!
//! Not used for the cup's push on an object: with rapier 3d-f64 0.36.1 a resting light body
//! given an external torque (the approach force off its centre) gains hundreds of rad/s in a
//! few steps even where statics says the contact holds it, so the picking benchmark judges
//! support quasi-statically instead (`suction_picking::execute::tips`).
//!
//! Each object collides as its convex hull when the mesh is nearly convex (its volume is at
//! least [`PhysicsConfig::solidity`] of its hull's) and otherwise as a V-HACD convex
//! decomposition bounded to [`PhysicsConfig::max_hulls`] pieces. The table is a fixed box under
//! z = 0 with a 30 cm rim around its rectangle (a bin's walls, which the camera does not
//! render), so piles stay on it; [`Physics::off_table`] reports anything that still escapes.
//!
//! The simulation is single-threaded, so the same inputs give the same poses on one build and
//! platform (rapier's `enhanced-determinism` would extend that across platforms, but it would
//! switch parry's maths for the dataset generator too, changing label bytes).

use crate::{Table, volume};
use parry3d_f64::bounding_volume::{Aabb, BoundingVolume};
use parry3d_f64::math::Vector;
use parry3d_f64::transformation::vhacd::VHACDParameters;
use rapier3d_f64::prelude::{
    Collider, ColliderBuilder, ColliderHandle, PhysicsWorld, RigidBodyBuilder, RigidBodyHandle,
    SharedShape,
};
use serde::{Deserialize, Serialize};
use suction_grasp::{MeshModel, Pose};

/// The physics settings.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PhysicsConfig {
    /// Time step (s).
    pub dt_s: f64,
    /// Coulomb friction between objects and with the table.
    pub friction: f64,
    /// A mesh whose volume is at least this share of its hull's collides as its hull.
    pub solidity: f64,
    /// Most convex pieces per object (V-HACD).
    pub max_hulls: u32,
    /// V-HACD voxel resolution.
    pub vhacd_resolution: u32,
    /// Longest settling (s).
    pub settle_max_s: f64,
    /// Natural frequency of the contact springs (Hz; fixed-body contacts twice this).
    pub contact_hz: f64,
    /// Settled when every body moves slower than this (m/s, and rad/s for turning).
    pub rest_speed: f64,
}

impl Default for PhysicsConfig {
    fn default() -> Self {
        Self {
            dt_s: 1.0 / 120.0,
            friction: 0.6,
            solidity: 0.9,
            max_hulls: 8,
            vhacd_resolution: 32,
            settle_max_s: 4.0,
            contact_hz: 60.0,
            rest_speed: 2e-3,
        }
    }
}

/// A vertex this close to a supporting body counts as a support contact (m).
pub const SUPPORT_GAP_M: f64 = 2e-3;

/// The vertices of a hull or of a decomposition's hulls, in the shape's frame.
fn shape_vertices(shape: &dyn parry3d_f64::shape::Shape) -> Vec<Vector> {
    if let Some(c) = shape.as_convex_polyhedron() {
        return c.points().to_vec();
    }
    let mut out = Vec::new();
    if let Some(compound) = shape.as_compound() {
        for (pose, part) in compound.shapes() {
            if let Some(c) = part.as_convex_polyhedron() {
                out.extend(c.points().iter().map(|p| pose.transform_point(*p)));
            }
        }
    } else if let Some(b) = shape.as_cuboid() {
        let h = b.half_extents;
        for i in 0..8 {
            let s = |bit: i32, v: f64| if i & bit == 0 { -v } else { v };
            out.push(Vector::new(s(1, h.x), s(2, h.y), s(4, h.z)));
        }
    }
    out
}

/// The collision shape of a mesh (see the module docs): its hull, or a bounded decomposition.
pub fn collision_shape(model: &MeshModel, cfg: &PhysicsConfig) -> SharedShape {
    let hull = SharedShape::convex_hull(&model.hull_vertices);
    let (hv, ht) = parry3d_f64::transformation::convex_hull(&model.hull_vertices);
    let hull_volume =
        parry3d_f64::mass_properties::MassProperties::from_trimesh(1.0, &hv, &ht).mass();
    let solid = model.mesh.is_closed() && volume(model) >= cfg.solidity * hull_volume;
    match hull {
        Some(h) if solid => h,
        hull => {
            let params = VHACDParameters {
                resolution: cfg.vhacd_resolution,
                max_convex_hulls: cfg.max_hulls,
                ..Default::default()
            };
            let m = &model.mesh;
            let shape =
                SharedShape::convex_decomposition_with_params(&m.vertices, &m.triangles, &params);
            // A decomposition that produced nothing usable falls back to the hull.
            if shape.as_compound().is_some_and(|c| !c.shapes().is_empty()) {
                shape
            } else {
                hull.unwrap_or(shape)
            }
        }
    }
}

/// A body to simulate: its shape, pose and mass.
pub struct Body<'a> {
    /// Collision shape in the mesh frame ([`collision_shape`]).
    pub shape: &'a SharedShape,
    /// Its placement.
    pub pose: Pose,
    /// Its mass (kg).
    pub mass_kg: f64,
}

/// A scene's objects as rigid bodies on a fixed table.
pub struct Physics {
    world: PhysicsWorld,
    bodies: Vec<Option<(RigidBodyHandle, ColliderHandle)>>,
    table: Table,
    cfg: PhysicsConfig,
}

impl Physics {
    /// A world with the table and `bodies` (index `k` is object `k`), gravity along −z.
    pub fn new(table: Table, bodies: &[Body<'_>], cfg: &PhysicsConfig) -> Self {
        let mut world = PhysicsWorld::new();
        world.gravity = Vector::new(0.0, 0.0, -9.81);
        world.integration_parameters.dt = cfg.dt_s;
        // Objects are centimetres across: rapier's tolerances scale with this unit.
        world.integration_parameters.length_unit = 0.1;
        // Stiffer contacts than rapier's 30 Hz default, so that objects under a pile do not
        // sink millimetres into each other (the renderer and the support rule see the meshes).
        world.integration_parameters.contact_softness =
            rapier3d_f64::dynamics::SpringCoefficients::new(cfg.contact_hz, 10.0);
        world.integration_parameters.static_contact_softness =
            rapier3d_f64::dynamics::SpringCoefficients::new(cfg.contact_hz * 2.0, 10.0);
        world.integration_parameters.num_solver_iterations = 8;
        // Recycled contacts go stale over the recycle distance (millimetres here), which is
        // the whole motion a push probe measures.
        world.integration_parameters.contact_recycling = false;
        world.integration_parameters.contact_clustering = false;
        let [sx, sy] = table.size_m;
        let ground =
            world.insert_body(RigidBodyBuilder::fixed().translation(Vector::new(0.0, 0.0, -0.05)));
        world.insert_collider(
            ColliderBuilder::cuboid(sx * 2.0, sy * 2.0, 0.05).friction(cfg.friction),
            Some(ground),
        );
        // A rim around the rectangle (a bin's walls, not rendered) keeps piles on the table.
        let t = 0.01;
        for (pos, half) in [
            (Vector::new(sx / 2.0 + t, 0.0, 0.15), Vector::new(t, sy / 2.0 + 2.0 * t, 0.15)),
            (Vector::new(-sx / 2.0 - t, 0.0, 0.15), Vector::new(t, sy / 2.0 + 2.0 * t, 0.15)),
            (Vector::new(0.0, sy / 2.0 + t, 0.15), Vector::new(sx / 2.0 + 2.0 * t, t, 0.15)),
            (Vector::new(0.0, -sy / 2.0 - t, 0.15), Vector::new(sx / 2.0 + 2.0 * t, t, 0.15)),
        ] {
            world.insert_collider(
                ColliderBuilder::cuboid(half.x, half.y, half.z)
                    .translation(pos)
                    .friction(cfg.friction),
                Some(ground),
            );
        }
        let mut me = Self { world, bodies: Vec::new(), table, cfg: *cfg };
        for b in bodies {
            me.add(b);
        }
        me
    }

    /// Adds a body; returns its index.
    pub fn add(&mut self, b: &Body<'_>) -> usize {
        let handle = self.world.insert_body(RigidBodyBuilder::dynamic().pose(b.pose.to_parry()));
        let collider = self.world.insert_collider(
            ColliderBuilder::new(b.shape.clone())
                .mass(b.mass_kg.max(1e-3))
                .friction(self.cfg.friction),
            Some(handle),
        );
        self.bodies.push(Some((handle, collider)));
        self.bodies.len() - 1
    }

    /// Number of bodies ever added (removed ones included).
    pub fn len(&self) -> usize {
        self.bodies.len()
    }

    /// Whether no body was ever added.
    pub fn is_empty(&self) -> bool {
        self.bodies.is_empty()
    }

    /// Steps until every body rests or `settle_max_s` passes; returns the simulated seconds.
    pub fn settle(&mut self) -> f64 {
        let steps = (self.cfg.settle_max_s / self.cfg.dt_s).ceil() as usize;
        let mut calm = 0;
        for step in 0..steps {
            self.world.step();
            let moving = self.bodies.iter().flatten().any(|(h, _)| {
                let b = &self.world.bodies[*h];
                !b.is_sleeping()
                    && (b.linvel().length() > self.cfg.rest_speed
                        || b.angvel().length() > self.cfg.rest_speed * 10.0)
            });
            // A few calm steps in a row: one slow instant at a bounce's top is not rest.
            calm = if moving { 0 } else { calm + 1 };
            if calm >= 10 {
                return (step + 1) as f64 * self.cfg.dt_s;
            }
        }
        steps as f64 * self.cfg.dt_s
    }

    /// Steps once, so that the narrow phase knows which bodies touch (what
    /// [`Self::support_points`] reads) without letting them settle: bodies placed at rest
    /// move by about g·dt² (under a millimetre).
    pub fn find_contacts(&mut self) {
        self.world.step();
    }

    /// The pose of body `k`, `None` once removed.
    pub fn pose(&self, k: usize) -> Option<Pose> {
        let (h, _) = (*self.bodies.get(k)?)?;
        let p = self.world.bodies[h].position();
        Some(Pose::new(p.rotation, p.translation))
    }

    /// Removes body `k` (a picked object).
    pub fn remove(&mut self, k: usize) {
        if let Some((h, _)) = self.bodies.get_mut(k).and_then(Option::take) {
            self.world.remove_body_with_colliders(h, true);
        }
    }

    /// Where body `k` is held from below, top view (world xy): the vertices of its collision
    /// shape within [`SUPPORT_GAP_M`] of a body (or the table) it rests on, plus the settled
    /// contact points. A body rests on another when their contact normal is within 72° of
    /// vertical (a slope friction can still bear on). The support polygon is their convex
    /// hull. (Contact manifolds alone hold at most a few points per pair, which would shrink
    /// a cylinder's round base to a sliver.)
    pub fn support_points(&self, k: usize) -> Vec<parry3d_f64::math::Vec2> {
        let Some((mut out, mine, supporters)) = self.contacts_from_below(k) else {
            return Vec::new();
        };
        // A vertex outside a supporter's box grown by the gap is farther than the gap from it
        // (grown by twice the gap, so rounding never drops one that counts): the box skips
        // most of the exact distance queries (GJK on a hull, tens of thousands of
        // instructions each).
        let supporters: Vec<(&Collider, Aabb)> = supporters
            .iter()
            .map(|c| (*c, c.compute_aabb().loosened(2.0 * SUPPORT_GAP_M)))
            .collect();
        let pose = *mine.position();
        for v in shape_vertices(mine.shape()) {
            let w = pose.transform_point(v);
            let touching = supporters.iter().any(|(c, near)| {
                near.contains_local_point(w)
                    && c.shape().distance_to_point(c.position(), w, true) <= SUPPORT_GAP_M
            });
            if touching {
                out.push(w.truncate());
            }
        }
        out
    }

    /// Body `k`'s settled contact points on what holds it up ([`Self::support_points`]), its
    /// collider and those of its supporters; `None` once removed.
    fn contacts_from_below(
        &self,
        k: usize,
    ) -> Option<(Vec<parry3d_f64::math::Vec2>, &Collider, Vec<&Collider>)> {
        let (_, me) = (*self.bodies.get(k)?)?;
        let mine = self.world.colliders.get(me)?;
        let pose = *mine.position();
        let mut out = Vec::new();
        let mut supporters = Vec::new();
        for pair in self.world.narrow_phase.contact_pairs_with(me) {
            let first = pair.collider1 == me;
            let other = if first { pair.collider2 } else { pair.collider1 };
            for m in pair.manifolds() {
                // The normal points from collider 1 to collider 2: down, when 2 holds 1 up.
                let up = if first { -m.data.normal.z } else { m.data.normal.z };
                if up < 0.3 {
                    continue;
                }
                if !supporters.contains(&other) {
                    supporters.push(other);
                }
                for pt in &m.points {
                    if pt.dist <= SUPPORT_GAP_M {
                        let local = if first { pt.local_p1 } else { pt.local_p2 };
                        out.push(pose.transform_point(local).truncate());
                    }
                }
            }
        }
        let supporters = supporters.iter().filter_map(|h| self.world.colliders.get(*h)).collect();
        Some((out, mine, supporters))
    }

    /// Bodies whose centre of mass lies off the table's rectangle (they fell off).
    pub fn off_table(&self) -> Vec<usize> {
        let [hx, hy] = [self.table.size_m[0] / 2.0, self.table.size_m[1] / 2.0];
        (0..self.bodies.len())
            .filter(|&k| {
                self.bodies[k].is_some_and(|(h, _)| {
                    let c = self.world.bodies[h].center_of_mass();
                    c.x.abs() > hx || c.y.abs() > hy || c.z < -0.01
                })
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use suction_grasp::math::Quat;
    use suction_mesh::procedural;

    fn block(name: &str, size: [f64; 3]) -> MeshModel {
        let h = Vector::new(size[0], size[1], size[2]) / 2.0;
        MeshModel::new(procedural::cuboid(h, 2).into_mesh(name)).unwrap()
    }

    fn cube(side: f64) -> MeshModel {
        block("cube", [side; 3])
    }

    #[test]
    fn a_dropped_box_comes_to_rest_on_the_table() {
        let m = cube(0.05);
        let cfg = PhysicsConfig::default();
        let shape = collision_shape(&m, &cfg);
        let pose = Pose::new(Quat::IDENTITY, Vector::new(0.0, 0.0, 0.1) - m.center_of_mass);
        let mut p =
            Physics::new(Table::default(), &[Body { shape: &shape, pose, mass_kg: 0.1 }], &cfg);
        let t = p.settle();
        assert!(t < cfg.settle_max_s, "never settled");
        let z = p.pose(0).unwrap().apply(m.center_of_mass).z;
        assert!((z - 0.025).abs() < 2e-3, "resting centre at {z}");
        assert!(p.off_table().is_empty());
    }

    #[test]
    fn a_box_dropped_on_a_box_rests_on_it() {
        let big = cube(0.06);
        let small = cube(0.03);
        let cfg = PhysicsConfig::default();
        let (s_big, s_small) = (collision_shape(&big, &cfg), collision_shape(&small, &cfg));
        let at = |m: &MeshModel, z: f64| {
            Pose::new(Quat::IDENTITY, Vector::new(0.0, 0.0, z) - m.center_of_mass)
        };
        let bodies = [
            Body { shape: &s_big, pose: at(&big, 0.03), mass_kg: 0.5 },
            Body { shape: &s_small, pose: at(&small, 0.12), mass_kg: 0.1 },
        ];
        let mut p = Physics::new(Table::default(), &bodies, &cfg);
        assert!(p.settle() < cfg.settle_max_s, "never settled");
        let z = p.pose(1).unwrap().apply(small.center_of_mass).z;
        assert!(
            (z - 0.075).abs() < 2e-3,
            "small cube's centre at {z}, expected 0.075 on the big one"
        );
        p.remove(0);
        assert!(p.pose(0).is_none());
        p.settle();
        let z = p.pose(1).unwrap().apply(small.center_of_mass).z;
        assert!((z - 0.015).abs() < 2e-3, "after removing its support the cube fell to {z}");
    }

    #[test]
    fn support_points_in_a_pile_are_those_of_the_exhaustive_distance_query() {
        let cfg = PhysicsConfig::default();
        let models: Vec<MeshModel> = procedural::builtin_set()
            .into_iter()
            .take(6)
            .map(|m| MeshModel::new(m).unwrap())
            .collect();
        let shapes: Vec<SharedShape> = models.iter().map(|m| collision_shape(m, &cfg)).collect();
        // Stacked a little off centre and tilted, so that they settle onto each other.
        let bodies: Vec<Body<'_>> = models
            .iter()
            .zip(&shapes)
            .enumerate()
            .map(|(i, (m, shape))| {
                let r =
                    Quat::from_rotation_x(0.4 * i as f64) * Quat::from_rotation_z(0.9 * i as f64);
                let at = Vector::new(0.01 * i as f64, -0.008 * i as f64, 0.08 + 0.16 * i as f64);
                Body { shape, pose: Pose::new(r, at - r * m.center_of_mass), mass_kg: 0.2 }
            })
            .collect();
        let mut p = Physics::new(Table::default(), &bodies, &cfg);
        p.settle();
        let mut on_others = 0;
        for k in 0..bodies.len() {
            let (mut expected, mine, supporters) = p.contacts_from_below(k).unwrap();
            let objects: Vec<&Collider> =
                p.bodies.iter().flatten().filter_map(|(_, h)| p.world.colliders.get(*h)).collect();
            on_others +=
                supporters.iter().filter(|c| objects.iter().any(|o| std::ptr::eq(*o, **c))).count();
            let pose = *mine.position();
            for v in shape_vertices(mine.shape()) {
                let w = pose.transform_point(v);
                if supporters
                    .iter()
                    .any(|c| c.shape().distance_to_point(c.position(), w, true) <= SUPPORT_GAP_M)
                {
                    expected.push(w.truncate());
                }
            }
            assert_eq!(p.support_points(k), expected, "body {k}");
        }
        assert!(on_others >= 2, "the pile has objects resting on objects: {on_others}");
    }
}
