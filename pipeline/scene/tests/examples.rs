//! The scene source: its labels see the neighbours and the load, its scenes are a pure
//! function of their seed (that its patches are the planner's is checked in
//! `plan/tests/scene_examples.rs`).

use std::sync::Arc;
use suction_grasp::math::{Quat, Vec2, Vector};
use suction_grasp::{MeshModel, MetricConfig, Pose, Radius};
use suction_scene::Table;
use suction_scene::examples::{SceneSource, ScenesConfig, label};
use suction_scene::field::{SceneField, TrueObject};

fn model(name: &str) -> Arc<MeshModel> {
    Arc::new(MeshModel::new(suction_mesh::procedural::builtin(name).unwrap()).unwrap())
}

fn builtin_source(level_weights: [f64; 6], examples_per_scene: usize) -> SceneSource {
    let cfg = ScenesConfig { level_weights, examples_per_scene, ..Default::default() };
    SceneSource::builtin(cfg, MetricConfig::default(), Radius::from_mm(20.0)).unwrap()
}

#[test]
fn a_scene_is_a_pure_function_of_its_seed() {
    let source = builtin_source([1.0; 6], 40);
    let a = source.scene(7, 3).unwrap();
    let b = source.scene(7, 3).unwrap();
    assert_eq!(a.len(), 40);
    let key = |v: &[suction_scene::examples::SceneExample]| {
        v.iter()
            .map(|e| {
                (
                    e.scene_seed,
                    e.quality.to_bits(),
                    e.patch.iter().fold(0u32, |h, x| h.rotate_left(5) ^ x.to_bits()),
                )
            })
            .collect::<Vec<_>>()
    };
    assert_eq!(key(&a), key(&b));
    let other = source.scene(7, 4).unwrap();
    assert_ne!(key(&a), key(&other));
    // Labels within range, and the camera drawn from the ranges.
    for e in &a {
        assert!(e.scene_seed >> 63 == 1);
        assert!(
            (0.0..=1.0).contains(&e.sealed_fraction) && (0.0..=1.0).contains(&e.lifted_fraction)
        );
        assert!(e.lift_share >= 0.0 && e.lift_share <= suction_grasp::hold::LIFT_SHARE_CAP);
        assert!(
            (0.8..=1.2).contains(&e.camera.height_m) && (0.0..=20.0).contains(&e.camera.tilt_deg)
        );
        assert_eq!(e.patch.len(), suction_grasp::patch::PATCH_LEN);
        // The support is known exactly where the candidate lands on an object.
        assert_eq!(e.support_mm.is_nan(), e.object.is_none(), "{e:?}");
        assert_eq!(e.tips, e.support_mm < 2.0, "{e:?}");
    }
}

/// A 120 × 80 × 30 mm box lying flat at `(x, 0)`, with mass `kg`.
fn flat_box(x: f64) -> Pose {
    let m = model("box_120x80x30");
    let rest = m.rest_on_table(Quat::IDENTITY);
    Pose::new(rest.rotation(), rest.translation() + Vector::new(x, 0.0, 0.0))
}

#[test]
fn a_neighbour_under_the_ring_changes_the_label() {
    let low = model("box_120x80x30");
    let tall = model("box_60x60x60");
    let metric = MetricConfig::default();
    let r = Radius::from_mm(20.0);
    // The low box's top at z = 30 mm, from x = −60 to 60 mm; the cube lies on it over
    // x ∈ [−60, 0] mm. A cup at x = 15 mm reaches 5 mm onto the cube's top.
    let a = TrueObject::new(0, &low, flat_box(0.0), 0.3);
    let rest = tall.rest_on_table(Quat::IDENTITY);
    let tall_pose = Pose::new(rest.rotation(), rest.translation() + Vector::new(-0.03, 0.0, 0.03));
    let b = TrueObject::new(1, &tall, tall_pose, 0.3);
    let at = Vec2::new(0.015, 0.0);
    let alone = SceneField {
        objects: vec![TrueObject::new(0, &low, flat_box(0.0), 0.3)],
        table: Table::default(),
    };
    let beside = SceneField { objects: vec![a, b], table: Table::default() };
    let (l_alone, l_beside) =
        (label(&alone, at, r, &metric, 10.0), label(&beside, at, r, &metric, 10.0));
    assert_eq!(l_alone.object, Some(0));
    assert_eq!(l_beside.object, Some(0));
    assert!(l_alone.sealed_fraction > 0.0, "{l_alone:?}");
    assert_ne!(l_alone.quality_per_rotation, l_beside.quality_per_rotation);
    assert!(l_beside.sealed_fraction < l_alone.sealed_fraction, "{l_beside:?} vs {l_alone:?}");
    // Far from the neighbour, it makes no difference.
    let mid = Vec2::new(0.035, 0.0);
    assert_eq!(label(&alone, mid, r, &metric, 10.0), label(&beside, mid, r, &metric, 10.0));
}

#[test]
fn the_lift_share_passes_one_for_a_heavy_object_held_far_from_its_centre_of_mass() {
    let low = model("box_120x80x30");
    let metric = MetricConfig::default();
    let r = Radius::from_mm(20.0);
    let field = SceneField {
        objects: vec![TrueObject::new(0, &low, flat_box(0.0), 0.8)],
        table: Table::default(),
    };
    let near = label(&field, Vec2::new(0.0, 0.0), r, &metric, 10.0);
    let far = label(&field, Vec2::new(0.035, 0.015), r, &metric, 10.0);
    assert!(near.sealed_fraction == 1.0 && far.sealed_fraction == 1.0, "{near:?} {far:?}");
    assert!(near.lift_share < 1.0 && near.lifted_fraction == 1.0, "{near:?}");
    assert!(far.lift_share > 1.0 && far.lifted_fraction == 0.0, "{far:?}");
    // The centre of mass, seen from the cup: 15 mm below the top, 35 mm back along x.
    assert!(
        (far.com_cup[0] + 0.035).abs() < 1e-6 && (far.com_cup[2] + 0.015).abs() < 1e-6,
        "{far:?}"
    );
    assert_eq!(far.mass_kg, 0.8);
    // On the table: nothing lifted, labelled unsealed.
    let table = label(&field, Vec2::new(0.15, 0.1), r, &metric, 10.0);
    assert_eq!((table.object, table.sealed_fraction), (None, 0.0));
    assert_eq!(table.quality, metric.normal_force());
}

#[test]
fn bad_settings_name_the_setting() {
    let meshes = vec![model("box_60x60x60")];
    let mut cfg = ScenesConfig::default();
    cfg.camera.tilt_deg = [10.0, 5.0];
    let e = SceneSource::new(
        meshes.clone(),
        "builtin",
        cfg,
        MetricConfig::default(),
        Radius::from_mm(20.0),
    )
    .err()
    .expect("refused");
    assert!(e.to_string().contains("scenes.camera.tilt_deg"), "{e}");
    let cfg = ScenesConfig { level_weights: [0.0; 6], ..Default::default() };
    let e =
        SceneSource::new(meshes, "builtin", cfg, MetricConfig::default(), Radius::from_mm(20.0))
            .err()
            .expect("refused");
    assert!(e.to_string().contains("level_weights"), "{e}");
}

/// A block of `size` (m), centred on its origin.
fn block(name: &str, size: [f64; 3]) -> MeshModel {
    let h = Vector::new(size[0], size[1], size[2]) / 2.0;
    MeshModel::new(suction_mesh::procedural::cuboid(h, 4).into_mesh(name)).unwrap()
}

#[test]
fn a_push_on_a_planks_overhang_tips_it_where_it_lies_and_one_over_its_support_does_not() {
    use suction_scene::physics::{Body, Physics, PhysicsConfig, collision_shape};
    use suction_scene::support::{SUPPORT_MARGIN_M, convex_hull_2d, support_inside};
    let cfg = PhysicsConfig::default();
    let (cube, plank) = (block("cube", [0.06, 0.06, 0.06]), block("plank", [0.2, 0.05, 0.01]));
    let at = |m: &MeshModel, z: f64| {
        Pose::new(Quat::IDENTITY, Vector::new(0.0, 0.0, z) - m.center_of_mass)
    };
    let placed = [(&cube, at(&cube, 0.03), 0.5), (&plank, at(&plank, 0.065), 0.05)];
    let shapes: Vec<_> = placed.iter().map(|(m, _, _)| collision_shape(m, &cfg)).collect();
    let bodies: Vec<Body> = placed
        .iter()
        .zip(&shapes)
        .map(|((_, pose, kg), shape)| Body { shape, pose: *pose, mass_kg: *kg })
        .collect();
    // Not settled: the scene source reads the contacts where the scene generator left them.
    let mut physics = Physics::new(Table::default(), &bodies, &cfg);
    physics.find_contacts();
    let on_plank = convex_hull_2d(&physics.support_points(1));
    let obj = TrueObject::new(1, &plank, placed[1].1, 0.05);
    let f = MetricConfig::default().approach_force_n;
    let over_support = support_inside(&obj, &on_plank, Vec2::new(0.0, 0.0), f);
    let overhang = support_inside(&obj, &on_plank, Vec2::new(0.08, 0.0), f);
    assert!(over_support > SUPPORT_MARGIN_M, "{over_support}");
    assert!(overhang < -0.02, "{overhang}");
    // Nothing under it: it tips wherever it is pushed.
    assert_eq!(support_inside(&obj, &[], Vec2::new(0.0, 0.0), f), f64::NEG_INFINITY);
    // The cube on the table holds a push anywhere over its top.
    let cube_obj = TrueObject::new(0, &cube, placed[0].1, 0.5);
    let on_table = convex_hull_2d(&physics.support_points(0));
    let corner = support_inside(&cube_obj, &on_table, Vec2::new(0.025, 0.025), f);
    assert!(corner > SUPPORT_MARGIN_M, "{corner}");
}

#[test]
fn candidates_in_piles_tip_more_often_than_on_objects_alone() {
    // Level 1: objects alone on the table, held from below by their whole base (a ball by a
    // small patch: pushed on its side it rolls); Level 3: piles, where objects lie on others.
    let share = |level: usize| {
        let mut w = [0.0; 6];
        w[level - 1] = 1.0;
        let source = builtin_source(w, 200);
        let e: Vec<_> = (0..4).flat_map(|i| source.scene(5, i).unwrap()).collect();
        e.iter().filter(|e| e.tips).count() as f64 / e.len() as f64
    };
    let (alone, piles) = (share(1), share(3));
    eprintln!("tipping share: level 1 {alone:.3}, level 3 {piles:.3}");
    assert!(piles > alone && piles > 0.0, "level 1 {alone}, level 3 {piles}");
}

#[test]
fn the_robust_label_is_the_metric_on_a_flat_top_and_far_worse_on_a_capsules_crest() {
    use suction_scene::examples::robust_label;
    let metric = MetricConfig::default();
    let r = Radius::from_mm(20.0);
    let capsule = model("capsule_r25_l120");
    // Lying along x, centred at the origin: its crest is the line y = 0 at z = 50 mm.
    let lying = capsule.rest_on_table(Quat::from_rotation_y(std::f64::consts::FRAC_PI_2));
    let field = SceneField {
        objects: vec![TrueObject::new(0, &capsule, lying, 0.3)],
        table: Table::default(),
    };
    let crest = label(&field, Vec2::ZERO, r, &metric, 10.0);
    let (q, s) = robust_label(&field, Vec2::ZERO, &crest, 0.001, r, &metric, 10.0);
    let off = label(&field, Vec2::new(0.0, 0.0007), r, &metric, 10.0);
    assert!(crest.quality < 2.0 && crest.sealed_fraction == 1.0, "{crest:?}");
    assert!(off.quality > crest.quality + 10.0, "0.7 mm off the crest: {off:?}");
    assert!(q > crest.quality + 10.0 && s < 0.8, "robust {q} N, sealed {s}; crest {crest:?}");
    // The middle of a box's flat top: a millimetre changes nothing.
    let boxed = model("box_120x80x30");
    let field = SceneField {
        objects: vec![TrueObject::new(0, &boxed, flat_box(0.0), 0.3)],
        table: Table::default(),
    };
    let top = label(&field, Vec2::ZERO, r, &metric, 10.0);
    let (q, s) = robust_label(&field, Vec2::ZERO, &top, 0.001, r, &metric, 10.0);
    assert!((q - top.quality).abs() < 1e-6 && s == top.sealed_fraction, "{q} {s} vs {top:?}");
}

#[test]
fn the_robust_columns_are_off_by_default_and_leave_every_other_label_unchanged() {
    let plain = builtin_source([1.0, 0.0, 0.0, 0.0, 0.0, 1.0], 30);
    let cfg = ScenesConfig {
        level_weights: [1.0, 0.0, 0.0, 0.0, 0.0, 1.0],
        examples_per_scene: 30,
        robust_offset_mm: 1.0,
        ..Default::default()
    };
    let robust = SceneSource::builtin(cfg, MetricConfig::default(), Radius::from_mm(20.0)).unwrap();
    let (a, b) = (plain.scene(3, 1).unwrap(), robust.scene(3, 1).unwrap());
    assert_eq!(a.len(), b.len());
    let f_n = MetricConfig::default().normal_force();
    for (x, y) in a.iter().zip(&b) {
        assert!(x.robust_quality.is_nan() && x.robust_sealed_fraction.is_nan());
        assert_eq!(
            (x.patch.clone(), x.quality, x.sealed_fraction),
            (y.patch.clone(), y.quality, y.sealed_fraction)
        );
        assert!((0.0..=f_n).contains(&y.robust_quality), "{y:?}");
        assert!((0.0..=1.0).contains(&y.robust_sealed_fraction), "{y:?}");
    }
    assert!(b.iter().any(|e| e.robust_quality != e.quality), "some candidate lies near an edge");
}
