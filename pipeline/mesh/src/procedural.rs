//! The built-in procedural mesh set: the offline default, with easy and hard surfaces.
//!
//! Every shape is a closed, consistently wound (outward) triangle mesh in metres, built from a
//! subdivided cube or a surface of revolution, so that sharp edges, flat faces, curved faces
//! and (in the bumpy and dented variants) surfaces that break the seal all occur. Sizes are
//! those of objects a suction gripper picks: 3 to 20 cm.
//!
//! The set is fixed: the same names and the same vertices on every machine. A shape's hash is
//! the SHA-256 of its OBJ text ([`Mesh::to_obj`]); `suction meshes export` writes those files.
//!
//! Beside it, [`family`] draws any number of primitives of random size (boxes, cylinders,
//! capsules, spheres, ellipsoids, cones, rounded boxes), each from (seed, index): training data
//! with more shapes than the fixed set, as Dex-Net's thousands of objects give it (`suction
//! meshes family`).

use crate::validate::validate;
use crate::{Mesh, Point, sha256_hex};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::collections::HashMap;
use std::f64::consts::{PI, TAU};

/// Raw geometry before validation.
#[derive(Debug, Clone, Default)]
pub struct Shape {
    /// Vertices (metres).
    pub vertices: Vec<Point>,
    /// Outward-wound triangles.
    pub triangles: Vec<[u32; 3]>,
}

impl Shape {
    /// Validates the shape and hashes its OBJ text.
    ///
    /// # Panics
    /// Never for the shapes this module builds; a panic here is a bug in a generator.
    pub fn into_mesh(self, name: &str) -> Mesh {
        let tris = self.triangles.iter().map(|t| t.map(u64::from)).collect();
        let mut m = validate(name.into(), name.into(), String::new(), self.vertices, tris, 1.0)
            .unwrap_or_else(|e| panic!("built-in shape {name} is invalid: {e}"));
        m.sha256 = sha256_hex(m.to_obj().as_bytes());
        m
    }

    /// Moves the shape by `d`.
    pub fn translated(mut self, d: Point) -> Self {
        self.vertices.iter_mut().for_each(|v| *v += d);
        self
    }

    /// Area-weighted vertex normals (unit length).
    pub fn vertex_normals(&self) -> Vec<Point> {
        let mut n = vec![Point::ZERO; self.vertices.len()];
        for t in &self.triangles {
            let [a, b, c] = t.map(|i| self.vertices[i as usize]);
            let face = (b - a).cross(c - a); // length = 2 × area
            for &i in t {
                n[i as usize] += face;
            }
        }
        n.into_iter().map(|v| v.normalize_or_zero()).collect()
    }

    /// Moves every vertex along its normal by `f(vertex)` metres (outward when positive).
    /// The connectivity is unchanged, so a closed shape stays closed.
    pub fn displaced(mut self, f: impl Fn(Point) -> f64) -> Self {
        let normals = self.vertex_normals();
        for (v, n) in self.vertices.iter_mut().zip(normals) {
            *v += n * f(*v);
        }
        self
    }
}

/// A cuboid with half-extents `h`, each face an `n × n` grid, centred at the origin.
pub fn cuboid(h: Point, n: u32) -> Shape {
    cube_lattice(n, |p| p * h)
}

/// A box with half-extents `h` whose edges and corners are rounded with radius `rho`.
pub fn rounded_box(h: Point, rho: f64, n: u32) -> Shape {
    let core = h - Point::splat(rho);
    cube_lattice(n, |p| {
        let q = p * h;
        let inner = q.clamp(-core, core);
        inner + (q - inner).normalize() * rho
    })
}

/// The surface of the cube `[-1, 1]³` as an `n × n` grid per face, mapped through `map`.
fn cube_lattice(n: u32, map: impl Fn(Point) -> Point) -> Shape {
    let mut index: HashMap<[u32; 3], u32> = HashMap::new();
    let mut s = Shape::default();
    // (fixed axis, fixed value, u axis, v axis) with u × v pointing outward.
    let faces =
        [(0, n, 1, 2), (0, 0, 2, 1), (1, n, 2, 0), (1, 0, 0, 2), (2, n, 0, 1), (2, 0, 1, 0)];
    for (axis, value, ua, va) in faces {
        let mut id = |a: u32, b: u32| -> u32 {
            let mut key = [0u32; 3];
            key[axis] = value;
            key[ua] = a;
            key[va] = b;
            *index.entry(key).or_insert_with(|| {
                let p = Point::new(key[0] as f64, key[1] as f64, key[2] as f64) * (2.0 / n as f64)
                    - Point::ONE;
                s.vertices.push(map(p));
                (s.vertices.len() - 1) as u32
            })
        };
        let mut tris = Vec::new();
        for a in 0..n {
            for b in 0..n {
                let (p00, p10, p11, p01) = (id(a, b), id(a + 1, b), id(a + 1, b + 1), id(a, b + 1));
                tris.push([p00, p10, p11]);
                tris.push([p00, p11, p01]);
            }
        }
        s.triangles.extend(tris);
    }
    s
}

/// A surface of revolution about z. `profile` is a list of `(radius, z)` points from the
/// bottom pole (radius 0) to the top pole (radius 0); `segments` vertices per ring.
pub fn revolve(profile: &[(f64, f64)], segments: u32) -> Shape {
    assert!(profile.len() >= 3 && profile[0].0 == 0.0 && profile[profile.len() - 1].0 == 0.0);
    let mut s = Shape::default();
    let rings = &profile[1..profile.len() - 1];
    s.vertices.push(Point::new(0.0, 0.0, profile[0].1));
    for &(r, z) in rings {
        for k in 0..segments {
            let th = TAU * k as f64 / segments as f64;
            s.vertices.push(Point::new(r * th.cos(), r * th.sin(), z));
        }
    }
    s.vertices.push(Point::new(0.0, 0.0, profile[profile.len() - 1].1));
    let top = (s.vertices.len() - 1) as u32;
    let ring = |k: usize, j: u32| 1 + k as u32 * segments + j % segments;
    for j in 0..segments {
        s.triangles.push([0, ring(0, j + 1), ring(0, j)]);
        for k in 0..rings.len() - 1 {
            let (a, b, c, d) = (ring(k, j), ring(k, j + 1), ring(k + 1, j + 1), ring(k + 1, j));
            s.triangles.push([a, b, c]);
            s.triangles.push([a, c, d]);
        }
        s.triangles.push([top, ring(rings.len() - 1, j), ring(rings.len() - 1, j + 1)]);
    }
    s
}

fn disc(r: f64, z: f64, steps: u32, outward: bool) -> Vec<(f64, f64)> {
    (1..steps)
        .map(|i| {
            let f = i as f64 / steps as f64;
            (r * if outward { f } else { 1.0 - f }, z)
        })
        .collect()
}

/// A closed cylinder of radius `r` and height `h`, its base at z = 0.
pub fn cylinder(r: f64, h: f64, segments: u32, side_steps: u32, cap_steps: u32) -> Shape {
    let mut p = vec![(0.0, 0.0)];
    p.extend(disc(r, 0.0, cap_steps, true));
    p.extend((0..=side_steps).map(|j| (r, h * j as f64 / side_steps as f64)));
    p.extend(disc(r, h, cap_steps, false));
    p.push((0.0, h));
    revolve(&p, segments)
}

/// A cone of base radius `r` and height `h`, its base at z = 0.
pub fn cone(r: f64, h: f64, segments: u32, steps: u32) -> Shape {
    let mut p = vec![(0.0, 0.0)];
    p.extend(disc(r, 0.0, steps, true));
    p.extend((0..steps).map(|j| {
        let f = j as f64 / steps as f64;
        (r * (1.0 - f), h * f)
    }));
    p.push((0.0, h));
    revolve(&p, segments)
}

/// A sphere of radius `r` centred at (0, 0, r).
pub fn sphere(r: f64, segments: u32, rings: u32) -> Shape {
    let p: Vec<(f64, f64)> = (0..=rings)
        .map(|k| {
            let phi = PI * k as f64 / rings as f64;
            let rad = if k == 0 || k == rings { 0.0 } else { r * phi.sin() };
            (rad, r - r * phi.cos())
        })
        .collect();
    revolve(&p, segments)
}

/// A capsule: a cylinder of radius `r` and straight length `l` with hemispherical ends.
pub fn capsule(r: f64, l: f64, segments: u32, rings: u32) -> Shape {
    let half = rings / 2;
    let mut p = Vec::new();
    for k in 0..=half {
        let phi = PI / 2.0 * k as f64 / half as f64;
        p.push((r * phi.sin(), r - r * phi.cos()));
    }
    for j in 1..=4 {
        p.push((r, r + l * j as f64 / 4.0));
    }
    for k in 1..=half {
        let phi = PI / 2.0 * k as f64 / half as f64;
        p.push((if k == half { 0.0 } else { r * phi.cos() }, r + l + r * phi.sin()));
    }
    revolve(&p, segments)
}

/// An ellipsoid with semi-axes `a`, `b`, `c`.
pub fn ellipsoid(a: f64, b: f64, c: f64, segments: u32, rings: u32) -> Shape {
    let mut s = sphere(1.0, segments, rings).translated(Point::new(0.0, 0.0, -1.0));
    s.vertices.iter_mut().for_each(|v| *v *= Point::new(a, b, c));
    s
}

/// Smooth bumps of amplitude `amp` (m) and wavelength `lambda` (m).
pub fn bumps(amp: f64, lambda: f64) -> impl Fn(Point) -> f64 {
    let k = TAU / lambda;
    move |p: Point| amp * (k * p.x + 0.3).sin() * (k * p.y + 1.1).sin() * (k * p.z + 0.7).sin()
}

/// Inward Gaussian dents of `depth` (m) and width `w` (m) centred on `centres`.
pub fn dents(centres: Vec<Point>, depth: f64, w: f64) -> impl Fn(Point) -> f64 {
    move |p: Point| {
        -centres.iter().map(|c| depth * (-(p - *c).length_squared() / (w * w)).exp()).sum::<f64>()
    }
}

/// Names of the built-in shapes, in their fixed order.
pub fn builtin_names() -> Vec<&'static str> {
    BUILTINS.iter().map(|(n, _)| *n).collect()
}

/// Builds one built-in shape by name, or `None` for an unknown name.
pub fn builtin(name: &str) -> Option<Mesh> {
    BUILTINS.iter().find(|(n, _)| *n == name).map(|(n, f)| f().into_mesh(n))
}

/// The whole built-in set, in its fixed order.
pub fn builtin_set() -> Vec<Mesh> {
    BUILTINS.iter().map(|(n, f)| f().into_mesh(n)).collect()
}

/// `count` primitives of random kind and size, member `i` drawn from `(seed, i)` alone (so a
/// longer family starts with the shorter one). Named `family<seed>_<i>_<kind and size in mm>`,
/// e.g. `family7_012_capsule_r23_l95`. Sizes span what a suction gripper picks (12 to 150 mm;
/// [`FAMILY_KINDS`] lists the kinds and ranges). Tessellations differ from the fixed set's, so a
/// member of the same size as a built-in still has another hash.
pub fn family(seed: u64, count: usize) -> Vec<Mesh> {
    (0..count).map(|i| family_member(seed, i)).collect()
}

/// The kinds [`family`] draws from with equal odds, and their size ranges (mm, whole
/// millimetres).
pub const FAMILY_KINDS: [&str; 7] = [
    "box: sides 20–150, height 15–100",
    "cylinder: radius 12–60, height 15–150",
    "capsule: radius 12–40, straight length 20–140",
    "sphere: radius 15–60",
    "ellipsoid: semi-axes 20–70 ≥ 15–a ≥ 12–b",
    "cone: radius 25–60, height 30–100",
    "rounded box: sides 40–120, edge radius 4 to a quarter of the smallest side",
];

/// Member `index` of [`family`]`(seed, …)`.
pub fn family_member(seed: u64, index: usize) -> Mesh {
    let mut rng =
        ChaCha8Rng::seed_from_u64(seed ^ (index as u64 + 1).wrapping_mul(0x9E37_79B9_7F4A_7C15));
    let kind = rng.random_range(0..FAMILY_KINDS.len());
    let mut mm = |lo: f64, hi: f64| rng.random_range(lo..=hi).round();
    let m = |x: f64| x / 1000.0;
    let (name, shape) = match kind {
        0 => {
            let (x, y, z) = (mm(20.0, 150.0), mm(20.0, 150.0), mm(15.0, 100.0));
            (format!("box_{x}x{y}x{z}"), cuboid(v(m(x) / 2.0, m(y) / 2.0, m(z) / 2.0), 12))
        }
        1 => {
            let (r, h) = (mm(12.0, 60.0), mm(15.0, 150.0));
            (format!("cylinder_r{r}_h{h}"), cylinder(m(r), m(h), 72, 8, 6))
        }
        2 => {
            let (r, l) = (mm(12.0, 40.0), mm(20.0, 140.0));
            (format!("capsule_r{r}_l{l}"), capsule(m(r), m(l), 72, 32))
        }
        3 => {
            let r = mm(15.0, 60.0);
            (format!("sphere_r{r}"), sphere(m(r), 72, 36))
        }
        4 => {
            let a = mm(20.0, 70.0);
            let b = mm(15.0, a.max(15.0));
            let c = mm(12.0, b.max(12.0));
            (format!("ellipsoid_{}x{}x{}", a, b, c), ellipsoid(m(a), m(b), m(c), 72, 36))
        }
        5 => {
            let (r, h) = (mm(25.0, 60.0), mm(30.0, 100.0));
            (format!("cone_r{r}_h{h}"), cone(m(r), m(h), 72, 16))
        }
        _ => {
            let (x, y, z) = (mm(40.0, 120.0), mm(40.0, 120.0), mm(40.0, 120.0));
            let rho = mm(4.0, (x.min(y).min(z) / 4.0).max(4.0));
            let h = v(m(x) / 2.0, m(y) / 2.0, m(z) / 2.0);
            (format!("rounded_box_{x}x{y}x{z}_r{rho}"), rounded_box(h, m(rho), 24))
        }
    };
    shape.into_mesh(&format!("family{seed}_{index:03}_{name}"))
}

type Builder = fn() -> Shape;

const fn v(x: f64, y: f64, z: f64) -> Point {
    Point::new(x, y, z)
}

/// (name, generator). Names say shape and size in millimetres.
const BUILTINS: &[(&str, Builder)] = &[
    ("box_60x60x60", || cuboid(v(0.03, 0.03, 0.03), 12)),
    ("box_120x80x30", || cuboid(v(0.06, 0.04, 0.015), 12)),
    ("box_50x50x150", || cuboid(v(0.025, 0.025, 0.075), 12)),
    ("box_200x40x40", || cuboid(v(0.10, 0.02, 0.02), 12)),
    ("cylinder_r35_h100", || cylinder(0.035, 0.10, 64, 8, 6)),
    ("cylinder_r60_h20", || cylinder(0.06, 0.02, 96, 2, 8)),
    ("sphere_r40", || sphere(0.04, 64, 32)),
    ("sphere_r60", || sphere(0.06, 96, 48)),
    ("ellipsoid_70x45x30", || ellipsoid(0.07, 0.045, 0.03, 96, 48)),
    ("capsule_r25_l120", || capsule(0.025, 0.12, 64, 32)),
    ("cone_r50_h80", || cone(0.05, 0.08, 96, 16)),
    ("rounded_box_100x70x50_r12", || rounded_box(v(0.05, 0.035, 0.025), 0.012, 32)),
    ("bumpy_sphere_r50", || sphere(0.05, 96, 48).displaced(bumps(0.002, 0.03))),
    ("bumpy_box_100x80x40", || cuboid(v(0.05, 0.04, 0.02), 40).displaced(bumps(0.0015, 0.025))),
    ("bumpy_cylinder_r30_h120", || cylinder(0.03, 0.12, 96, 40, 8).displaced(bumps(0.0015, 0.02))),
    ("dented_box_120x90x50", || {
        let d = vec![v(0.02, 0.01, 0.025), v(-0.03, -0.02, 0.025), v(0.0, 0.045, 0.0)];
        cuboid(v(0.06, 0.045, 0.025), 40).displaced(dents(d, 0.004, 0.012))
    }),
    ("dented_cylinder_r40_h90", || {
        let d = vec![v(0.01, 0.0, 0.09), v(0.04, 0.0, 0.045), v(-0.028, 0.028, 0.03)];
        cylinder(0.04, 0.09, 96, 30, 16).displaced(dents(d, 0.004, 0.01))
    }),
];

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_builtin_is_closed_outward_and_sized_like_an_object() {
        for m in builtin_set() {
            assert!(m.warnings.is_empty(), "{}: {:?}", m.name, m.warnings);
            // Positive signed volume: triangles wound outward.
            let vol: f64 = m
                .triangles
                .iter()
                .map(|t| {
                    let [a, b, c] = t.map(|i| m.vertices[i as usize]);
                    a.dot(b.cross(c)) / 6.0
                })
                .sum();
            assert!(vol > 1e-6, "{}: volume {vol}", m.name);
            let (lo, hi) = m.bounds();
            let ext = hi - lo;
            assert!(ext.max_element() <= 0.21 && ext.min_element() >= 0.015, "{}: {ext}", m.name);
        }
    }

    #[test]
    fn a_family_is_reproducible_valid_sized_and_varied() {
        let a = family(7, 60);
        assert_eq!(
            a.iter().map(|m| &m.sha256).collect::<Vec<_>>(),
            family(7, 60).iter().map(|m| &m.sha256).collect::<Vec<_>>(),
            "same seed, same meshes"
        );
        assert_eq!(family(7, 10)[9].sha256, a[9].sha256, "a member depends on (seed, index) alone");
        assert_ne!(family(8, 1)[0].sha256, a[0].sha256, "another seed, another family");
        let builtin: Vec<String> = builtin_set().into_iter().map(|m| m.sha256).collect();
        let mut kinds = std::collections::BTreeSet::new();
        for m in &a {
            assert!(m.warnings.is_empty(), "{}: {:?}", m.name, m.warnings);
            assert!(!builtin.contains(&m.sha256), "{} equals a built-in", m.name);
            let (lo, hi) = m.bounds();
            let ext = hi - lo;
            assert!(ext.max_element() <= 0.221 && ext.min_element() >= 0.0119, "{}: {ext}", m.name);
            kinds.insert(m.name.split('_').nth(2).unwrap().to_string());
        }
        assert_eq!(kinds.len(), 7, "every kind drawn in 60: {kinds:?}");
        let names: std::collections::BTreeSet<&str> = a.iter().map(|m| m.name.as_str()).collect();
        assert_eq!(names.len(), a.len(), "names are unique");
    }

    #[test]
    fn builtins_are_reproducible_and_distinct() {
        let a = builtin_set();
        let b = builtin_set();
        let mut hashes: Vec<_> = a.iter().map(|m| m.sha256.clone()).collect();
        assert_eq!(hashes, b.iter().map(|m| m.sha256.clone()).collect::<Vec<_>>());
        hashes.sort();
        hashes.dedup();
        assert_eq!(hashes.len(), a.len());
        assert!(builtin("sphere_r40").is_some() && builtin("nope").is_none());
    }

    #[test]
    fn cuboid_faces_are_flat() {
        let m = builtin("box_60x60x60").unwrap();
        let top: Vec<_> = m.vertices.iter().filter(|v| v.z > 0.0299).collect();
        assert_eq!(top.len(), 13 * 13);
        assert!(top.iter().all(|v| v.z == 0.03));
    }

    #[test]
    fn sphere_vertices_lie_on_the_sphere() {
        let m = builtin("sphere_r40").unwrap();
        let c = Point::new(0.0, 0.0, 0.04);
        assert!(m.vertices.iter().all(|v| ((*v - c).length() - 0.04).abs() < 1e-12));
    }
}
