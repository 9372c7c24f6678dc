//! Invariants of the metric, checked on random grasps (proptest).

mod common;

use proptest::prelude::*;
use std::sync::OnceLock;
use suction_grasp::grasp::{center_at, evaluate};
use suction_grasp::math::{Pose, Quat, Radius, Vec2, Vector};
use suction_grasp::patch::{GRID, index, render_clean};
use suction_grasp::raycast::HeightField;
use suction_grasp::scene::{MeshModel, RaycastBackend, Scene};
use suction_grasp::{MetricConfig, SamplingConfig};

const SHAPES: [&str; 6] = [
    "box_120x80x30",
    "cylinder_r35_h100",
    "bumpy_sphere_r50",
    "dented_box_120x90x50",
    "rounded_box_100x70x50_r12",
    "cone_r50_h80",
];

fn models() -> &'static Vec<MeshModel> {
    static M: OnceLock<Vec<MeshModel>> = OnceLock::new();
    M.get_or_init(|| SHAPES.iter().map(|n| common::builtin(n)).collect())
}

/// A random posed scene and a centre that hits it.
fn case() -> impl Strategy<Value = (usize, Pose, Vec2, Radius)> {
    (0..SHAPES.len(), any::<u64>(), 0.0..1.0f64, 0.0..1.0f64, 10.0..30.0f64).prop_filter_map(
        "centre misses",
        |(k, seed, fx, fy, r_mm)| {
            use rand::SeedableRng;
            let m = &models()[k];
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
            let pose = m.sample_pose(&SamplingConfig::default(), &mut rng);
            let scene = Scene::new(m, pose, RaycastBackend::Grid);
            let [x0, y0, x1, y1] = scene.top_bounds;
            let xy = Vec2::new(x0 + fx * (x1 - x0), y0 + fy * (y1 - y0));
            center_at(&scene, xy).map(|_| (k, pose, xy, Radius::from_mm(r_mm)))
        },
    )
}

/// The pose rotated by `angle` about the vertical line through `c`.
fn rotated_about(pose: Pose, c: Vec2, angle: f64) -> Pose {
    let rz = Quat::from_rotation_z(angle);
    let axis = Vector::new(c.x, c.y, 0.0);
    Pose::new(rz * pose.rotation(), rz * (pose.translation() - axis) + axis)
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, ..ProptestConfig::default() })]

    #[test]
    fn quarter_turn_about_the_cup_axis_keeps_quality_and_rotates_the_patch((k, pose, xy, r) in case()) {
        let cfg = MetricConfig::default();
        let m = &models()[k];
        let a = Scene::new(m, pose, RaycastBackend::Grid);
        let b = Scene::new(m, rotated_about(pose, xy, std::f64::consts::FRAC_PI_2), RaycastBackend::Grid);
        let (ea, eb) = (evaluate(&a, xy, r, &cfg).unwrap(), evaluate(&b, xy, r, &cfg).unwrap());
        prop_assert!((ea.quality - eb.quality).abs() <= 1e-6 * ea.quality.max(1e-3),
            "{} vs {}", ea.quality, eb.quality);
        prop_assert_eq!(ea.sealed_fraction, eb.sealed_fraction);
        let cz = ea.center.0[2];
        let (pa, pb) = (render_clean(&a, xy, cz, r.m(), 3), render_clean(&b, xy, cz, r.m(), 3));
        // A point at offset (dx, dy) moves to (−dy, dx): new[row][col] = old[10 − col][row].
        for row in 0..GRID {
            for col in 0..GRID {
                let (new, old) = (pb[index(2, row, col)], pa[index(2, GRID - 1 - col, row)]);
                prop_assert!((new - old).abs() < 1e-6, "z[{row}][{col}]: {new} vs {old}");
            }
        }
    }

    #[test]
    fn translating_scene_and_centre_together_changes_nothing((k, pose, xy, r) in case(),
                                                              dx in -0.5..0.5f64, dy in -0.5..0.5f64) {
        let cfg = MetricConfig::default();
        let m = &models()[k];
        let shifted = Pose::new(pose.rotation(), pose.translation() + Vector::new(dx, dy, 0.0));
        let a = Scene::new(m, pose, RaycastBackend::Grid);
        let b = Scene::new(m, shifted, RaycastBackend::Grid);
        let xy2 = xy + Vec2::new(dx, dy);
        let (ea, eb) = (evaluate(&a, xy, r, &cfg).unwrap(), evaluate(&b, xy2, r, &cfg).unwrap());
        prop_assert!((ea.quality - eb.quality).abs() <= 1e-6 * ea.quality.max(1e-3));
        let cz = ea.center.0[2];
        let (pa, pb) = (render_clean(&a, xy, cz, r.m(), 3), render_clean(&b, xy2, cz, r.m(), 3));
        for i in 0..pa.len() {
            prop_assert!((pa[i] - pb[i]).abs() < 1e-6, "value {i}: {} vs {}", pa[i], pb[i]);
        }
    }

    #[test]
    fn quality_is_bounded_and_unsealed_rotations_are_exactly_fn((k, pose, xy, r) in case()) {
        let cfg = MetricConfig::default();
        let scene = Scene::new(&models()[k], pose, RaycastBackend::Grid);
        let e = evaluate(&scene, xy, r, &cfg).unwrap();
        prop_assert!((0.0..=35.0).contains(&e.quality), "{}", e.quality);
        for rot in &e.rotations {
            prop_assert!((0.0..=35.0).contains(&rot.quality));
            if rot.failure.is_some() {
                prop_assert_eq!(rot.quality, 35.0);
                prop_assert!(!rot.feasible);
            }
        }
        let sealed = e.rotations.iter().filter(|r| r.ring.is_some()).count();
        prop_assert_eq!(e.sealed_fraction, sealed as f64 / 8.0);
        prop_assert!(e.feasible_fraction <= e.sealed_fraction);
    }

    #[test]
    fn grid_and_parry_height_fields_agree((k, pose, _xy, _r) in case(), fx in 0.0..1.0f64, fy in 0.0..1.0f64) {
        let m = &models()[k];
        let g = Scene::new(m, pose, RaycastBackend::Grid);
        let p = Scene::new(m, pose, RaycastBackend::Parry);
        let [x0, y0, x1, y1] = g.top_bounds;
        let (x, y) = (x0 + fx * (x1 - x0), y0 + fy * (y1 - y0));
        match (g.probe(x, y), p.probe(x, y)) {
            (None, None) => {}
            (Some(a), Some(b)) => {
                prop_assert!((a.height - b.height).abs() < 1e-8, "{} vs {}", a.height, b.height);
                prop_assert!((a.normal - b.normal).length() < 1e-6, "{} vs {}", a.normal, b.normal);
            }
            (a, b) => prop_assert!(false, "hit disagreement at ({x}, {y}): {a:?} vs {b:?}"),
        }
    }
}
