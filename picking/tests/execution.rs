//! Each execution rule on a hand-made case, and episodes where the oracle clears a scene.

use suction_grasp::math::{Quat, Vec2, Vector};
use suction_grasp::{MeshModel, Pose};
use suction_mesh::procedural;
use suction_picking::execute::{ExecConfig, Failure, execute, holds, load, seal, tips};
use suction_picking::{
    EpisodeConfig, PlannerKind, SceneField, ShapeCache, TrueObject, run_episode,
};
use suction_plan::speed::speed_scale;
use suction_scene::physics::{Body, Physics, PhysicsConfig, collision_shape};
use suction_scene::{SCENE_FORMAT, SceneFile, SceneObject, Table};

fn block(name: &str, size: [f64; 3]) -> MeshModel {
    let h = Vector::new(size[0], size[1], size[2]) / 2.0;
    MeshModel::new(procedural::cuboid(h, 4).into_mesh(name)).unwrap()
}

/// A pose that puts the block's centre at `c`.
fn at(m: &MeshModel, c: [f64; 3]) -> Pose {
    Pose::new(Quat::IDENTITY, Vector::from_array(c) - m.center_of_mass)
}

fn field<'a>(objects: Vec<TrueObject<'a>>) -> SceneField<'a> {
    SceneField { objects, table: Table::default() }
}

/// The objects settled by the physics (which also says what supports what), and the field of
/// the settled scene.
fn settled<'a>(objects: &[(&'a MeshModel, Pose, f64)]) -> (Physics, SceneField<'a>) {
    let cfg = PhysicsConfig::default();
    let shapes: Vec<_> = objects.iter().map(|(m, _, _)| collision_shape(m, &cfg)).collect();
    let bodies: Vec<Body> = objects
        .iter()
        .zip(&shapes)
        .map(|((_, pose, mass), shape)| Body { shape, pose: *pose, mass_kg: *mass })
        .collect();
    let mut p = Physics::new(Table::default(), &bodies, &cfg);
    p.settle();
    let f = field(
        objects
            .iter()
            .enumerate()
            .map(|(k, (m, _, mass))| TrueObject::new(k, m, p.pose(k).unwrap(), *mass))
            .collect(),
    );
    (p, f)
}

fn run(p: &Physics, f: &SceneField<'_>, xy: Vec2, feedback: bool) -> suction_picking::Trial {
    execute(f, &|k| p.support_points(k), xy, 0, feedback, &ExecConfig::default())
}

#[test]
fn a_neighbour_under_the_ring_breaks_a_seal_that_holds_alone() {
    let cfg = ExecConfig::default();
    let base = block("base", [0.12, 0.12, 0.04]);
    let chip = block("chip", [0.03, 0.03, 0.006]);
    let xy = Vec2::new(0.0, 0.0);
    let (p, alone) = settled(&[(&base, at(&base, [0.0, 0.0, 0.02]), 0.2)]);
    assert!(seal(&alone, xy, 0.0, &cfg).is_ok(), "a flat top must seal");
    assert!(run(&p, &alone, xy, false).success());
    // A thin object lying on the base, under one side of the ring but not under the centre.
    let (p, cluttered) = settled(&[
        (&base, at(&base, [0.0, 0.0, 0.02]), 0.2),
        (&chip, at(&chip, [0.03, 0.0, 0.043]), 0.01),
    ]);
    assert!(seal(&cluttered, xy, 0.0, &cfg).is_err(), "the neighbour must break the seal");
    let t = run(&p, &cluttered, xy, false);
    assert!(matches!(t.failure, Some(Failure::NoSeal { .. })), "{t:?}");
    assert_eq!(t.object, Some(0));
}

#[test]
fn a_heavy_object_held_far_from_its_centre_of_mass_drops() {
    let bar = block("bar", [0.24, 0.05, 0.04]);
    let (p, f) = settled(&[(&bar, at(&bar, [0.0, 0.0, 0.02]), 1.0)]);
    let centre = run(&p, &f, Vec2::new(0.0, 0.0), false);
    assert!(centre.success(), "{centre:?}");
    let end = run(&p, &f, Vec2::new(0.09, 0.0), false);
    assert_eq!(end.failure, Some(Failure::Dropped { limit: "elastic torque".into() }), "{end:?}");
    // The same grasp on a light bar holds.
    let (p, light) = settled(&[(&bar, at(&bar, [0.0, 0.0, 0.02]), 0.1)]);
    assert!(run(&p, &light, Vec2::new(0.09, 0.0), false).success());
}

#[test]
fn a_badly_supported_object_tips_when_pressed_off_its_support() {
    let cfg = ExecConfig::default();
    let cube = block("cube", [0.06, 0.06, 0.06]);
    let plank = block("plank", [0.2, 0.05, 0.01]);
    // A plank balanced on a cube, overhanging 7 cm on each side.
    let (p, f) = settled(&[
        (&cube, at(&cube, [0.0, 0.0, 0.03]), 0.5),
        (&plank, at(&plank, [0.0, 0.0, 0.0655]), 0.05),
    ]);
    let on_plank = p.support_points(1);
    assert_eq!(tips(&f, 1, &on_plank, Vec2::new(0.0, 0.0), &cfg), None, "pressed over its support");
    let out = tips(&f, 1, &on_plank, Vec2::new(0.06, 0.0), &cfg)
        .expect("pressed on the overhang it tips");
    assert!(out > 0.01, "{out}");
    let t = run(&p, &f, Vec2::new(0.06, 0.0), false);
    assert!(matches!(t.failure, Some(Failure::BadlySupported { .. })), "{t:?}");
    // On the table the cube is supported everywhere under its top.
    assert_eq!(tips(&f, 0, &p.support_points(0), Vec2::new(0.02, 0.02), &cfg), None);
}

#[test]
fn eq4_lowers_the_lift_wrench_and_saves_a_marginal_grasp() {
    let cfg = ExecConfig::default();
    let bx = block("box", [0.12, 0.12, 0.04]);
    let m = 0.5;
    let (p, f) = settled(&[(&bx, at(&bx, [0.0, 0.0, 0.02]), m)]);
    // 19.6 mm from the centre of mass: the bending torque is over the limit at full speed and
    // under it at the speed Eq. 4 picks from the static reading.
    let xy = Vec2::new(0.0196, 0.0);
    let (ring, qp) = seal(&f, xy, 0.0, &cfg).unwrap();
    let contact = Vector::from_array(ring.center);
    let com = f.object(0).unwrap().center_of_mass();
    let reading = load(m, com, contact, 0.0);
    let s = speed_scale(&reading, &cfg.speed);
    assert!(s < 1.0 && s > 0.5, "{s}");
    let full = load(m, com, contact, cfg.lift_accel_max);
    let slow = load(m, com, contact, cfg.lift_accel_max * s);
    let norm = |w: &suction_plan::speed::Wrench| Vector::from_array(w.torque).length();
    assert!(norm(&slow) < norm(&full) && slow.force[2].abs() < full.force[2].abs());
    assert!(holds(&full, &ring, qp.quality, &cfg).is_err());
    assert!(holds(&slow, &ring, qp.quality, &cfg).is_ok());
    assert!(!run(&p, &f, xy, false).success());
    let with = run(&p, &f, xy, true);
    assert!(with.success() && with.speed_scale < 1.0, "{with:?}");
}

#[test]
fn the_oracle_clears_a_hand_made_scene_and_random_fails_more_often() {
    // Three basic objects, apart, in stable poses.
    let lib = suction_mesh::MeshLibrary::load(
        &suction_mesh::MeshSet::parse("builtin"),
        suction_mesh::LoadOptions::default(),
        &[],
    )
    .unwrap();
    let place = |name: &str, x: f64, y: f64| {
        let m = MeshModel::new(lib.get(name).unwrap().clone()).unwrap();
        let p = m.rest_on_table(Quat::IDENTITY);
        SceneObject {
            mesh: name.into(),
            pose: Pose::new(p.rotation(), p.translation() + Vector::new(x, y, 0.0)),
            mass_kg: 0.2,
            mass_source: None,
            sha256: String::new(),
        }
    };
    let scene = SceneFile {
        format: SCENE_FORMAT.into(),
        level: 1,
        seed: 5,
        meshes: "builtin".into(),
        table: Table::default(),
        objects: vec![
            place("box_120x80x30", -0.12, 0.0),
            place("cylinder_r35_h100", 0.08, 0.08),
            place("sphere_r60", 0.1, -0.08),
        ],
    };
    let mut cfg = EpisodeConfig::default();
    cfg.plan.candidates = 300;
    let mut shapes = ShapeCache::default();
    let oracle =
        run_episode(&scene, 0, PlannerKind::Oracle, None, &mut shapes, &cfg).unwrap().record;
    assert_eq!(oracle.picked, 3, "{oracle:#?}");
    let rate = |r: &suction_picking::EpisodeRecord| r.picked as f64 / r.attempts.len() as f64;
    let mut random_successes = 0;
    let mut random_attempts = 0;
    for e in 0..3 {
        let r =
            run_episode(&scene, e, PlannerKind::Random, None, &mut shapes, &cfg).unwrap().record;
        random_successes += r.picked;
        random_attempts += r.attempts.len();
    }
    let random = random_successes as f64 / random_attempts as f64;
    assert!(random < rate(&oracle), "random {random} vs oracle {}", rate(&oracle));
}
