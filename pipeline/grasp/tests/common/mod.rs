//! Fixtures shared by the integration tests: procedural scenes with known answers.
#![allow(dead_code)]

use suction_grasp::math::{Pose, Quat, Vector};
use suction_grasp::scene::MeshModel;
use suction_mesh::procedural;

/// A 200 × 200 × 40 mm slab: its top face is the "plane" of the reference cases.
pub fn slab() -> MeshModel {
    let shape = procedural::cuboid(Vector::new(0.1, 0.1, 0.02), 8);
    MeshModel::new(shape.into_mesh("slab_200x200x40")).unwrap()
}

/// The slab tilted by `deg` about the y axis, and the xy of its top-face centre.
pub fn tilted_slab_pose(deg: f64) -> (Pose, [f64; 2]) {
    let rot = Quat::from_rotation_y(deg.to_radians());
    let pose = Pose::new(rot, Vector::new(0.0, 0.0, 0.2));
    let top = pose.apply(Vector::new(0.0, 0.0, 0.02));
    (pose, [top.x, top.y])
}

/// A finely tessellated sphere of radius `r` (m) centred at (0, 0, r).
pub fn sphere(r: f64) -> MeshModel {
    MeshModel::new(procedural::sphere(r, 256, 256).into_mesh("sphere")).unwrap()
}

/// A built-in shape.
pub fn builtin(name: &str) -> MeshModel {
    MeshModel::new(procedural::builtin(name).unwrap()).unwrap()
}

/// The YCB folder of `../shared`, when present.
pub fn ycb_dir() -> Option<std::path::PathBuf> {
    let d = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/meshes/ycb");
    if d.is_dir() {
        Some(d)
    } else {
        eprintln!("skipping YCB part: {} not found", d.display());
        None
    }
}
