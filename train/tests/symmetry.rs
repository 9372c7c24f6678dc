//! The training augmentation is a symmetry of the label: for each of the 8 symmetries of the
//! square patch, the metric gives the transformed scene the same quality and sealed share,
//! and `apply_symmetry` of the original patch is the transformed scene's patch.
//!
//! The transformed scene is the posed mesh with every vertex mapped (quarter turns and the
//! mirror `x → −x` about the vertical line through the grasp centre; a mirror also reverses
//! the triangles' winding) and the identity pose.

use rand::SeedableRng;
use suction_grasp::grasp::{center_at, evaluate};
use suction_grasp::math::{Pose, Quat, Radius, Vec2, Vector};
use suction_grasp::patch::render_clean;
use suction_grasp::scene::{MeshModel, RaycastBackend, Scene};
use suction_grasp::{MetricConfig, SamplingConfig};
use suction_mesh::{Mesh, procedural};
use suction_train::input::apply_symmetry;

/// `(dx, dy)` → its image under symmetry `g` (mirror first when `g >= 4`, then `g % 4`
/// counter-clockwise quarter turns), as `apply_symmetry` moves the patch.
fn map(g: u8, dx: f64, dy: f64) -> (f64, f64) {
    let (mut x, mut y) = if g >= 4 { (-dx, dy) } else { (dx, dy) };
    for _ in 0..g % 4 {
        (x, y) = (-y, x);
    }
    (x, y)
}

/// The posed mesh mapped by symmetry `g` about the vertical line through `c`.
fn transformed(mesh: &Mesh, pose: Pose, c: Vec2, g: u8) -> MeshModel {
    let mut m = mesh.clone();
    for v in &mut m.vertices {
        let p = pose.apply(*v);
        let (x, y) = map(g, p.x - c.x, p.y - c.y);
        *v = Vector::new(c.x + x, c.y + y, p.z);
    }
    if g >= 4 {
        for t in &mut m.triangles {
            t.swap(1, 2);
        }
    }
    MeshModel::new(m).unwrap()
}

#[test]
fn every_symmetry_of_the_patch_keeps_the_label_and_moves_the_patch() {
    let cfg = MetricConfig::default();
    let identity = Pose::new(Quat::IDENTITY, Vector::ZERO);
    let mut checked = 0;
    let mut sealed_cases = 0;
    for name in ["dented_box_120x90x50", "bumpy_sphere_r50", "cone_r50_h80", "box_120x80x30"] {
        let mesh = procedural::builtin(name).unwrap();
        let model = MeshModel::new(mesh.clone()).unwrap();
        for seed in 0..6u64 {
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
            let pose = model.sample_pose(&SamplingConfig::default(), &mut rng);
            let scene = Scene::new(&model, pose, RaycastBackend::Grid);
            let [x0, y0, x1, y1] = scene.top_bounds;
            // Centres at irregular fractions of the top view, so they are not on symmetric
            // tessellation lines.
            let f = [(0.43, 0.57), (0.31, 0.62), (0.55, 0.38)][seed as usize % 3];
            let c = Vec2::new(x0 + f.0 * (x1 - x0), y0 + f.1 * (y1 - y0));
            let r = Radius::from_mm(12.0 + 3.0 * seed as f64);
            let Some(e) = evaluate(&scene, c, r, &cfg) else { continue };
            let cz = center_at(&scene, c).unwrap().0[2];
            let patch: Vec<f32> = render_clean(&scene, c, cz, r.m(), 3).map(|v| v as f32).to_vec();
            sealed_cases += usize::from(e.sealed_fraction > 0.0);
            for g in 1..8u8 {
                let tm = transformed(&mesh, pose, c, g);
                let ts = Scene::new(&tm, identity, RaycastBackend::Grid);
                let te = evaluate(&ts, c, r, &cfg).expect("the centre still hits");
                assert!(
                    (te.quality - e.quality).abs() <= 1e-5 * e.quality.max(1.0),
                    "{name} seed {seed} g {g}: quality {} vs {}",
                    te.quality,
                    e.quality
                );
                assert_eq!(te.sealed_fraction, e.sealed_fraction, "{name} seed {seed} g {g}");
                let tp = render_clean(&ts, c, cz, r.m(), 3);
                let moved = apply_symmetry(&patch, g);
                for (k, (a, b)) in moved.iter().zip(&tp).enumerate() {
                    assert!((*a as f64 - b).abs() < 1e-3, "{name} g {g} value {k}: {a} vs {b}");
                }
                checked += 1;
            }
        }
    }
    assert!(checked >= 7 * 12, "only {checked} transformed grasps checked");
    assert!(sealed_cases >= 4, "only {sealed_cases} sealed grasps among the cases");
}
