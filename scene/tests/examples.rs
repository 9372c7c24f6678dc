//! The scene source: its patches are the planner's, its labels see the neighbours and the
//! load, and its scenes are a pure function of their seed.

use std::sync::Arc;
use suction_grasp::math::{Quat, Vec2, Vector};
use suction_grasp::{MeshModel, MetricConfig, Pose, Radius};
use suction_plan::candidates::Candidate;
use suction_plan::preprocess::Preprocessed;
use suction_plan::score::Scorer;
use suction_plan::{FeedbackState, PlanError, plan};
use suction_scene::Table;
use suction_scene::examples::{SceneSource, ScenesConfig, label};
use suction_scene::field::{SceneField, TrueObject};

fn model(name: &str) -> Arc<MeshModel> {
    Arc::new(MeshModel::new(suction_mesh::procedural::builtin(name).unwrap()).unwrap())
}

fn builtin_source(level_weights: [f64; 6], examples_per_scene: usize) -> SceneSource {
    let meshes = suction_mesh::procedural::builtin_set()
        .into_iter()
        .map(|m| Arc::new(MeshModel::new(m).unwrap()))
        .collect();
    let cfg = ScenesConfig { level_weights, examples_per_scene, ..Default::default() };
    SceneSource::new(meshes, "builtin", cfg, MetricConfig::default(), Radius::from_mm(20.0))
        .unwrap()
}

/// Keeps every patch the planner scores.
struct Recorder(Vec<f32>);

impl Scorer for Recorder {
    fn name(&self) -> String {
        "recorder".into()
    }
    fn prepare(&mut self, _: &Preprocessed, _: &[Candidate]) {}
    fn score(&mut self, p: &[f32], _: Radius, t: &[f32]) -> Result<Vec<f32>, PlanError> {
        self.0.extend_from_slice(p);
        Ok(vec![1.0; t.len()])
    }
}

#[test]
fn a_scene_examples_patch_is_the_patch_suction_plan_crops_on_the_same_render() {
    let source = builtin_source([1.0, 1.0, 1.0, 0.0, 0.0, 0.0], 120);
    let mut checked = 0;
    for seed in [11u64 | 1 << 63, 12 | 1 << 63, 13 | 1 << 63] {
        let Some(view) = source.view(seed, 1, 120).unwrap() else { continue };
        let mut examples = Vec::new();
        source.examples_of(seed, 1, 120, &mut examples).unwrap();
        let mut rec = Recorder(Vec::new());
        let mut state = FeedbackState::new(view.plan.strategies.clone());
        let pose = view.camera.camera().pose;
        plan(&view.rendered.cloud, Some(&pose), &mut rec, &mut state, &view.plan).unwrap();
        let ours: Vec<f32> = examples.iter().flat_map(|e| e.patch.iter().copied()).collect();
        let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert!(!ours.is_empty());
        assert_eq!(bits(&ours), bits(&rec.0), "seed {seed}: the patches differ");
        checked += 1;
    }
    assert!(checked >= 2, "only {checked} of 3 scenes had candidates");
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
        assert!(e.lift_share >= 0.0 && e.lift_share <= suction_plan::load::LIFT_SHARE_CAP);
        assert!(
            (0.8..=1.2).contains(&e.camera.height_m) && (0.0..=20.0).contains(&e.camera.tilt_deg)
        );
        assert_eq!(e.patch.len(), suction_grasp::patch::PATCH_LEN);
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

/// `cargo test --release -p suction-scene --test examples -- --ignored --nocapture`: how long
/// a scene's examples take (the dataset's `make bench` measures the source's rate).
#[test]
#[ignore]
fn time_the_scene_source() {
    let ycb = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/meshes/ycb");
    let set = if ycb.is_dir() { ycb.to_string_lossy().into_owned() } else { "builtin".into() };
    let lib = suction_mesh::MeshLibrary::load(
        &suction_mesh::MeshSet::parse(&set),
        suction_mesh::LoadOptions::default(),
        &[],
    )
    .unwrap();
    let meshes: Vec<_> =
        lib.meshes.into_iter().map(|m| Arc::new(MeshModel::new(m).unwrap())).collect();
    {
        let mut sc = ScenesConfig::default();
        if let Ok(h) = std::env::var("H") {
            let h: f64 = h.parse().unwrap();
            sc.camera.height_m = [h, h];
        }
        if let Ok(h) = std::env::var("TILT") {
            let h: f64 = h.parse().unwrap();
            sc.camera.tilt_deg = [h, h];
        }
        if std::env::var("KINECT").is_ok() {
            sc.camera.models = vec![suction_scene::examples::CameraModel::KinectV2];
        }
        let source = SceneSource::new(
            meshes.clone(),
            &set,
            sc,
            MetricConfig::default(),
            Radius::from_mm(20.0),
        )
        .unwrap();
        for i in 0..6u64 {
            let seed = suction_scene::examples::scene_seed(1, i, 0);
            let t = std::time::Instant::now();
            let v = source.view(seed, 0, 1000).unwrap().unwrap();
            let tv = t.elapsed().as_secs_f64();
            let t = std::time::Instant::now();
            let scene = suction_scene::generate_among(
                &suction_scene::GenerateConfig::new(
                    suction_scene::Level::from_number(v.level).unwrap(),
                    seed,
                    &set,
                ),
                &[],
            )
            .err();
            let _ = scene;
            let r = suction_scene::render(&v.loaded, &v.camera.camera(), &v.camera.render).unwrap();
            let tr = t.elapsed().as_secs_f64();
            let t = std::time::Instant::now();
            let _c =
                suction_plan::crop_candidates(&r.cloud, Some(&v.camera.camera().pose), 0, &v.plan)
                    .unwrap();
            let tc = t.elapsed().as_secs_f64();
            let t = std::time::Instant::now();
            let mut out = Vec::new();
            source.examples_of(seed, 0, 1000, &mut out).unwrap();
            let te = t.elapsed().as_secs_f64();
            let on = out.iter().filter(|e| e.object.is_some()).count();
            let sealed = out.iter().map(|e| e.sealed_fraction).sum::<f64>() / out.len() as f64;
            let lifts = out.iter().filter(|e| e.lift_share <= 1.0 && e.object.is_some()).count();
            eprintln!(
                "  on objects {on}, mean sealed {sealed:.2}, lift ≤ 1: {lifts}, points {}, drawn {}, leaky {}, valid {}",
                v.cropped.points,
                v.cropped.drawn_positions.len(),
                v.cropped.leaky,
                v.cropped.candidates.len()
            );
            eprintln!(
                "level {} {} objects {:?}: view {tv:.2} s, render {tr:.2} s, crop {tc:.2} s; examples_of {te:.2} s for {}",
                v.level,
                v.loaded.objects.len(),
                v.camera.model,
                out.len()
            );
        }
    }
    for per in [500usize, 1000, 2000] {
        let cfg = ScenesConfig { examples_per_scene: per, ..Default::default() };
        let source = SceneSource::new(
            meshes.clone(),
            &set,
            cfg,
            MetricConfig::default(),
            Radius::from_mm(20.0),
        )
        .unwrap();
        let t = std::time::Instant::now();
        let n: usize = (0..6).map(|i| source.scene(1, i).unwrap().len()).sum();
        let s = t.elapsed().as_secs_f64();
        eprintln!("{set}: {per} per scene: {n} examples in {s:.2} s = {:.0}/s", n as f64 / s);
    }
}
