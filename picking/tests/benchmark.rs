//! The benchmark's measuring instruments: the execution ceiling, the premise check and the
//! seen / unseen marking of each table row.

use suction_grasp::math::{Quat, Vector};
use suction_grasp::{MeshModel, Pose};
use suction_mesh::split::Half;
use suction_picking::execute::ExecConfig;
use suction_picking::premise::check_object;
use suction_picking::{
    Bench, BenchConfig, EpisodeConfig, Familiarity, PlannerKind, ShapeCache, TrainedMeshes,
    run_episode,
};
use suction_scene::{SCENE_FORMAT, SceneFile, SceneObject, Table};

fn builtin(name: &str) -> MeshModel {
    MeshModel::new(suction_mesh::procedural::builtin(name).unwrap()).unwrap()
}

/// Three basic objects apart, resting on their largest faces; the sphere is heavy enough that
/// only grasps near the top of it hold.
fn hand_made_scene() -> SceneFile {
    let place = |name: &str, x: f64, y: f64, mass_kg: f64| {
        let m = builtin(name);
        let p = m.rest_on_table(Quat::IDENTITY);
        SceneObject {
            mesh: name.into(),
            pose: Pose::new(p.rotation(), p.translation() + Vector::new(x, y, 0.0)),
            mass_kg,
            mass_source: None,
            sha256: m.mesh.sha256.clone(),
        }
    };
    SceneFile {
        format: SCENE_FORMAT.into(),
        level: 1,
        seed: 11,
        meshes: "builtin".into(),
        table: Table::default(),
        objects: vec![
            place("box_120x80x30", -0.12, 0.0, 0.2),
            place("cylinder_r35_h100", 0.08, 0.08, 0.3),
            place("sphere_r60", 0.1, -0.08, 1.2),
        ],
    }
}

#[test]
fn the_ceiling_never_does_worse_than_any_planner_on_a_hand_made_scene() {
    let scene = hand_made_scene();
    let mut cfg = EpisodeConfig::default();
    cfg.plan.candidates = 300;
    let mut shapes = ShapeCache::default();
    let planners = [
        PlannerKind::Random,
        PlannerKind::Highest,
        PlannerKind::Pickit,
        PlannerKind::PlaneFit,
        PlannerKind::PatchMetric,
        PlannerKind::Oracle,
    ];
    let rate = |r: &suction_picking::EpisodeRecord| {
        r.attempts.iter().filter(|a| a.success).count() as f64 / r.attempts.len().max(1) as f64
    };
    for e in 0..2 {
        let ceiling =
            run_episode(&scene, e, PlannerKind::Ceiling, None, &mut shapes, &cfg).unwrap().record;
        assert_eq!(ceiling.picked, 3, "the ceiling clears the scene: {ceiling:#?}");
        for p in planners {
            let r = run_episode(&scene, e, p, None, &mut shapes, &cfg).unwrap().record;
            // The first attempt sees the same scene, the same render and the same candidates.
            let first = |r: &suction_picking::EpisodeRecord| r.attempts.first().map(|a| a.success);
            assert!(
                first(&ceiling) >= first(&r),
                "episode {e}: {} succeeds at its first attempt and the ceiling does not",
                p.name()
            );
            // It clears at least as much. Its success per attempt bounds the planners that stop
            // where it does: the oracle ranks the spots where it failed last and stops when
            // only those are truly sealed, where the ceiling retries them at another rotation.
            assert!(ceiling.picked >= r.picked, "episode {e}: {} clears more", p.name());
            if p != PlannerKind::Oracle {
                assert!(rate(&ceiling) >= rate(&r), "episode {e}: {} beats it", p.name());
            }
        }
    }
}

#[test]
fn an_object_no_grasp_can_lift_is_excluded_under_the_premise_and_counted_without_it() {
    let exec = ExecConfig::default();
    let box_ = builtin("box_120x80x30");
    let light = check_object(&box_, 0.2, &exec);
    // Lying on its 120 × 30 mm side it has no face a 40 mm cup seals on; on its large faces it
    // does, and they are most of its resting probability.
    assert!(light.passes && light.poses >= 3, "{light:?}");
    assert!(light.poses_passing >= 2 && light.poses_passing < light.poses, "{light:?}");
    assert_eq!(light.failing_rule.as_deref(), Some("no seal (check 2)"));
    let heavy = check_object(&box_, 40.0, &exec);
    assert!(!heavy.passes && heavy.poses_passing == 0, "{heavy:?}");
    assert!(heavy.failing_rule.as_deref().is_some_and(|r| r.starts_with("dropped")), "{heavy:?}");

    // In a benchmark: the 40 kg box is listed and kept out of the scenes, or kept in them
    // with the premise off.
    let contains_box = |premise: bool| {
        let dir = tempfile::tempdir().unwrap();
        let mut cfg = BenchConfig::new(vec![1], vec![PlannerKind::Random], 4);
        cfg.premise = premise;
        cfg.masses.0.insert("box_120x80x30".into(), 40.0);
        let bench = Bench::create(dir.path(), cfg).unwrap();
        let rows = bench.premise().unwrap();
        assert_eq!(rows.len(), 6, "the benchmark half of the basic shapes: {rows:?}");
        let failing: Vec<&str> =
            rows.iter().filter(|r| !r.passes).map(|r| r.object.as_str()).collect();
        assert!(failing.contains(&"box_120x80x30"), "{failing:?}");
        let csv = std::fs::read_to_string(dir.path().join("premise.csv")).unwrap();
        assert!(csv.starts_with("object,mass_kg,poses,poses_passing,passing_share,passes,"));
        let mut any = false;
        for e in 0..4 {
            let scene = bench.scene(1, e).unwrap();
            for o in &scene.objects {
                assert!(
                    Half::Benchmark.contains(&o.mesh),
                    "{} is not in the benchmark half",
                    o.mesh
                );
                assert!(!premise || !failing.contains(&o.mesh.as_str()), "{}", o.mesh);
            }
            any |= scene.objects.iter().any(|o| o.mesh == "box_120x80x30");
        }
        let toml = std::fs::read_to_string(dir.path().join("bench.toml")).unwrap();
        assert!(toml.contains("box_120x80x30 = 40.0"), "bench.toml records the masses: {toml}");
        any
    };
    assert!(!contains_box(true));
    assert!(contains_box(false));
}

#[test]
fn each_row_says_whether_the_model_saw_its_objects() {
    let scene = hand_made_scene();
    let hashes: Vec<String> = scene.objects.iter().map(|o| o.sha256.clone()).collect();
    assert_eq!(TrainedMeshes::from_hashes(hashes.clone()).familiarity(&scene), Familiarity::Seen);
    assert_eq!(TrainedMeshes::from_hashes([]).familiarity(&scene), Familiarity::Unseen);
    let one = TrainedMeshes::from_hashes(hashes[..1].to_vec());
    assert_eq!(one.familiarity(&scene), Familiarity::Mixed);
    let mut old = scene.clone();
    old.objects[0].sha256.clear();
    assert_eq!(one.familiarity(&old), Familiarity::Unknown);

    // The dataset's mesh list, less its held-out test meshes.
    let dir = tempfile::tempdir().unwrap();
    let list = format!(
        r#"[{{"name":"a","sha256":"{}","triangles":12,"test":false}},
            {{"name":"b","sha256":"{}","triangles":12,"test":true}}]"#,
        hashes[0], hashes[1]
    );
    std::fs::write(dir.path().join("_meshes.json"), list).unwrap();
    let t = TrainedMeshes::read(dir.path()).unwrap();
    assert!(t.contains(&hashes[0]) && !t.contains(&hashes[1]));

    // A benchmark's summary.csv carries the column.
    let out = tempfile::tempdir().unwrap();
    let mut cfg = BenchConfig::new(vec![1], vec![PlannerKind::Random, PlannerKind::Ceiling], 1);
    cfg.episode.plan.candidates = 200;
    let bench = Bench::create(out.path(), cfg).unwrap();
    let mut shapes = ShapeCache::default();
    for c in 0..bench.cells().len() {
        bench.run_cell(c, None, &mut shapes, &mut |_| {}).unwrap();
    }
    let scene = bench.scene(1, 0).unwrap();
    let trained = TrainedMeshes::from_hashes(scene.objects.iter().map(|o| o.sha256.clone()));
    let (index, cells) = bench.write_report(None, None, Some(&trained)).unwrap();
    assert!(cells.iter().all(|c| c.objects == Familiarity::Seen), "{cells:?}");
    let csv = std::fs::read_to_string(out.path().join("summary.csv")).unwrap();
    assert!(csv.starts_with(
        "level,planner,objects,episodes,attempts,successes,success_pct,ci_low_pct,ci_high_pct,"
    ));
    assert!(csv.contains("1,ceiling,seen,1,"), "{csv}");
    let md = std::fs::read_to_string(index).unwrap();
    assert!(md.contains("## Seen objects") && md.contains("Gap to the ceiling"), "{md}");
    assert!(md.contains("## What caps the ceiling\n\n- Level 1: "), "{md}");
}

/// Prints the premise check of every paper object at its published mass; run with
/// `cargo test -p suction-picking --release --test benchmark -- --ignored --nocapture` where
/// `../shared/meshes/ycb` exists.
#[test]
#[ignore]
fn premise_of_the_paper_objects() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/meshes/ycb");
    let class = suction_scene::class_meshes(
        suction_scene::Level::TypicalIndependent,
        &dir.display().to_string(),
    )
    .unwrap();
    let basic =
        suction_scene::class_meshes(suction_scene::Level::BasicIndependent, "builtin").unwrap();
    let masses = suction_scene::Masses::default();
    for mesh in class.into_iter().chain(basic) {
        let model = MeshModel::new(mesh).unwrap();
        let t = std::time::Instant::now();
        let row = check_object(&model, masses.of(&model).0, &ExecConfig::default());
        eprintln!(
            "{:<28} {:>7.3} kg {:>2}/{:<2} poses {:>5.1} % {:<5} {:<28} {:>6.1} s {}",
            row.object,
            row.mass_kg,
            row.poses_passing,
            row.poses,
            100.0 * row.passing_share,
            row.passes,
            row.failing_rule.unwrap_or_default(),
            t.elapsed().as_secs_f64(),
            if Half::Benchmark.contains(&row.object) { "benchmark half" } else { "" }
        );
    }
}

#[test]
fn an_episode_whose_camera_sees_no_object_ends_without_an_attempt() {
    // One box far outside the camera's view: the depth image holds the table alone.
    let mut scene = hand_made_scene();
    scene.objects.truncate(1);
    scene.objects[0].pose =
        Pose::new(scene.objects[0].pose.rotation(), Vector::new(3.0, 0.0, 0.015));
    let mut cfg = EpisodeConfig::default();
    cfg.plan.candidates = 300;
    let r =
        run_episode(&scene, 0, PlannerKind::PatchMetric, None, &mut ShapeCache::default(), &cfg)
            .expect("an empty view ends the episode, not the run")
            .record;
    assert!(r.attempts.is_empty(), "{r:#?}");
    assert_eq!(r.stop, suction_picking::episode::Stop::NoCandidates);
}

#[test]
fn the_ceiling_also_tries_where_the_crest_refinement_would_aim() {
    // A capsule lying on its side seals only within about a millimetre of its ridge: with 40
    // candidates few centres land there, and their crests do.
    let name = "capsule_r25_l120";
    let m = builtin(name);
    let p = m.rest_on_table(Quat::from_rotation_y(std::f64::consts::FRAC_PI_2));
    let mut scene = hand_made_scene();
    scene.objects = vec![SceneObject {
        mesh: name.into(),
        pose: p,
        mass_kg: 0.1,
        mass_source: None,
        sha256: m.mesh.sha256.clone(),
    }];
    let mut refined = EpisodeConfig::default();
    refined.plan.candidates = 40;
    let plain = EpisodeConfig {
        plan: suction_plan::PlanConfig { refine_crest_mm: 0.0, ..refined.plan.clone() },
        ..refined.clone()
    };
    let mut shapes = ShapeCache::default();
    let mut at_crest = 0;
    for e in 0..6 {
        let run = |cfg: &EpisodeConfig, shapes: &mut ShapeCache| {
            run_episode(&scene, e, PlannerKind::Ceiling, None, shapes, cfg).unwrap()
        };
        let (with, without) = (run(&refined, &mut shapes), run(&plain, &mut shapes));
        let first = |o: &suction_picking::episode::EpisodeOutput| o.record.attempts[0].clone();
        // The same candidates in the same order, each tried also at its crest.
        assert!(first(&with).success >= first(&without).success, "episode {e}");
        let centres = &with.first_plan.as_ref().unwrap().scored.candidates;
        let aimed = first(&with).position;
        if first(&with).success && centres.iter().all(|c| c.position.to_array() != aimed) {
            at_crest += 1;
        }
    }
    assert!(at_crest > 0, "no first attempt succeeded at a crest off every candidate's centre");
}
