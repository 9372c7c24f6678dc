//! The reference cases of grasp-metric.md §8, on procedural meshes, to their tolerances,
//! with both height-field backends.

mod common;

use suction_grasp::MetricConfig;
use suction_grasp::grasp::evaluate;
use suction_grasp::math::{Pose, Radius, Vec2};
use suction_grasp::scene::{RaycastBackend, Scene};
use suction_grasp::seal::SealFailure;

const BACKENDS: [RaycastBackend; 2] = [RaycastBackend::Grid, RaycastBackend::Parry];
const F_N: f64 = 35.0;

#[test]
fn flat_horizontal_plane_is_zero_for_any_radius() {
    let m = common::slab();
    let cfg = MetricConfig::default();
    for backend in BACKENDS {
        let scene = Scene::new(&m, m.rest_on_table(Default::default()), backend);
        for r_mm in [10.0, 17.5, 20.0, 30.0] {
            let e =
                evaluate(&scene, Vec2::new(0.003, -0.002), Radius::from_mm(r_mm), &cfg).unwrap();
            assert!(e.quality.abs() < 1e-3, "{backend:?} r={r_mm}: {}", e.quality);
            assert_eq!(e.sealed_fraction, 1.0);
            assert_eq!(e.feasible_fraction, 1.0);
        }
    }
}

#[test]
fn tilted_plane_matches_2_fn_sin_half_alpha() {
    let m = common::slab();
    let cfg = MetricConfig::default();
    for (deg, expected) in [(5.0, 3.0534), (10.0, 6.1009), (15.0, 9.1368)] {
        let exact = 2.0 * F_N * (f64::to_radians(deg) / 2.0).sin();
        assert!((exact - expected).abs() < 1e-4);
        let (pose, [x, y]) = common::tilted_slab_pose(deg);
        for backend in BACKENDS {
            let scene = Scene::new(&m, pose, backend);
            for r_mm in [10.0, 20.0, 30.0] {
                let e = evaluate(&scene, Vec2::new(x, y), Radius::from_mm(r_mm), &cfg).unwrap();
                assert!(
                    (e.quality - exact).abs() < 1e-3,
                    "{deg}° {backend:?} r={r_mm}: {} vs {exact}",
                    e.quality
                );
                assert_eq!(e.sealed_fraction, 1.0);
            }
        }
    }
}

#[test]
fn plane_tilted_by_20_degrees_fails_the_cone_springs() {
    let m = common::slab();
    let cfg = MetricConfig::default();
    let (pose, [x, y]) = common::tilted_slab_pose(20.0);
    for backend in BACKENDS {
        let scene = Scene::new(&m, pose, backend);
        let e = evaluate(&scene, Vec2::new(x, y), Radius::from_mm(20.0), &cfg).unwrap();
        assert_eq!(e.quality, F_N);
        assert_eq!(e.sealed_fraction, 0.0);
        for r in &e.rotations {
            assert!(matches!(r.failure, Some(SealFailure::Cone { .. })), "{:?}", r.failure);
            assert_eq!(r.quality, F_N);
        }
    }
}

#[test]
fn sphere_top_matches_fn_one_minus_sqrt() {
    let cfg = MetricConfig::default();
    for (big_r, expected) in [(0.05, 2.9220), (0.04, 4.6891)] {
        let m = common::sphere(big_r);
        for backend in BACKENDS {
            let scene = Scene::new(&m, Pose::IDENTITY, backend);
            let e = evaluate(&scene, Vec2::new(0.0, 0.0), Radius::from_mm(20.0), &cfg).unwrap();
            assert!(
                (e.quality - expected).abs() <= 0.03 * expected,
                "R={big_r} {backend:?}: {} vs {expected}",
                e.quality
            );
            assert_eq!(e.sealed_fraction, 1.0);
        }
    }
}

#[test]
fn box_top_face_centre_far_from_edges_is_zero() {
    let m = common::builtin("box_120x80x30");
    let cfg = MetricConfig::default();
    for backend in BACKENDS {
        let scene = Scene::new(&m, m.rest_on_table(Default::default()), backend);
        let e = evaluate(&scene, Vec2::new(0.01, 0.005), Radius::from_mm(20.0), &cfg).unwrap();
        assert!(e.quality.abs() < 1e-3, "{}", e.quality);
    }
}

#[test]
fn box_top_face_centre_near_an_edge_misses_a_vertex() {
    let m = common::builtin("box_120x80x30");
    let cfg = MetricConfig::default();
    for backend in BACKENDS {
        let scene = Scene::new(&m, m.rest_on_table(Default::default()), backend);
        // 10 mm from the x = +60 mm edge, cup radius 20 mm.
        let e = evaluate(&scene, Vec2::new(0.05, 0.0), Radius::from_mm(20.0), &cfg).unwrap();
        assert_eq!(e.quality, F_N);
        for r in &e.rotations {
            assert!(matches!(r.failure, Some(SealFailure::VertexMiss { .. })), "{:?}", r.failure);
        }
    }
}
