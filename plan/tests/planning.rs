//! The planner (`suction-plan`) end to end on scenes this crate renders: a box on a table, the two
//! input paths, the crop against the generator's patch, feedback, and bad input.

use parry3d_f64::glamx::DVec3;
use suction_grasp::patch::{GRID, HALF, PATCH_LEN, index, render_clean};
use suction_grasp::scene::Scene;
use suction_grasp::{MeshModel, Pose, Radius, RaycastBackend};
use suction_plan::candidates::Cropper;
use suction_plan::score::{PatchMetric, PlaneFit};
use suction_plan::{
    DepthImage, FeedbackState, ForgetFailures, Intrinsics, Outcome, PlanConfig, PlanError,
    PointCloud, Strategy, depth_to_cloud, plan,
};
use suction_scene::{Camera, LoadedScene, PlacedObject, RenderConfig, Rendered, Table, render};

fn box_scene() -> LoadedScene {
    let mesh = suction_mesh::procedural::builtin("box_120x80x30").unwrap();
    let model = MeshModel::new(mesh).unwrap();
    let pose = model.rest_on_table(suction_grasp::math::Quat::IDENTITY);
    LoadedScene {
        table: Table::default(),
        objects: vec![PlacedObject { model: model.into(), pose, mass_kg: 0.1 }],
    }
}

/// One plan of `r`'s cloud with the plane-fit scorer and a fresh feedback state.
fn plan_with_plane_fit(r: &Rendered, cfg: &PlanConfig) -> suction_plan::Planned {
    let mut state = FeedbackState::new(cfg.strategies.clone());
    plan(&r.cloud, None, &mut PlaneFit { f_n: cfg.f_n }, &mut state, cfg).unwrap()
}

fn rendered_box() -> Rendered {
    render(&box_scene(), &Camera::overhead(1.0), &RenderConfig { seed: 3, ..Default::default() })
        .unwrap()
}

#[test]
fn the_selected_grasp_on_a_box_is_on_its_top_face_away_from_the_edges() {
    let r = rendered_box();
    let cfg = PlanConfig::default();
    for scorer in [
        &mut PlaneFit { f_n: cfg.f_n } as &mut dyn suction_plan::score::Scorer,
        &mut PatchMetric { metric: Default::default() },
    ] {
        let mut state = FeedbackState::new(cfg.strategies.clone());
        let p = plan(&r.cloud, None, scorer, &mut state, &cfg).unwrap().plan;
        let [x, y, z] = p.selected.position_world;
        // The box is 120 × 80 × 30 mm, centred on the table's origin; the world frame comes
        // from the fitted table, so its x/y origin is the camera's foot: the box's centre.
        assert!((z - 0.030).abs() < 0.004, "{}: z {z}", p.scorer);
        assert!(
            x.abs() < 0.060 - 0.020 && y.abs() < 0.040 - 0.020,
            "{}: ({x}, {y}) too close to an edge",
            p.scorer
        );
        assert_eq!(p.top.len(), 10);
        assert!(p.counts.scored > 500 && p.counts.leaky > 0, "{:?}", p.counts);
        assert!(p.table_fitted);
        assert!(p.timings_ms.total > 0.0);
    }
}

#[test]
fn the_ply_path_and_the_depth_path_give_the_same_top_ten() {
    let r = rendered_box();
    let dir = tempfile::tempdir().unwrap();
    suction_scene::write_render(&r, dir.path()).unwrap();
    let ply = PointCloud::read(&dir.path().join("cloud.ply"), 1.0).unwrap();
    let intr = Intrinsics::read(&dir.path().join("intrinsics.json")).unwrap();
    let depth = DepthImage::read(&dir.path().join("depth.png"), 0.001).unwrap();
    let from_depth = depth_to_cloud(&depth, &intr, None, &dir.path().join("depth.png")).unwrap();
    assert_eq!(ply.points, from_depth.points);
    let cfg = PlanConfig::default();
    let run = |c: &PointCloud| {
        let mut state = FeedbackState::new(cfg.strategies.clone());
        plan(c, None, &mut PlaneFit { f_n: cfg.f_n }, &mut state, &cfg).unwrap().plan.top
    };
    assert_eq!(run(&ply), run(&from_depth));
    // With the extrinsics the renderer wrote, the frame is the scene's own: the box's top is
    // at 30 mm, and the top ten are on it.
    let ext = suction_plan::Rigid::read(&dir.path().join("extrinsics.json")).unwrap();
    let mut state = FeedbackState::new(cfg.strategies.clone());
    let p = plan(&ply, Some(&ext), &mut PlaneFit { f_n: cfg.f_n }, &mut state, &cfg).unwrap().plan;
    assert!(!p.table_fitted);
    assert!(p.top.iter().all(|g| (g.position_world[2] - 0.03).abs() < 0.004));
}

/// The generator's clean patch and the planner's crop of a cloud of the same surface.
fn generator_and_crop(pitch_phase: Option<f64>) -> Vec<(f64, f64)> {
    let mesh = suction_mesh::procedural::builtin("ellipsoid_70x45x30").unwrap();
    let model = MeshModel::new(mesh).unwrap();
    let pose = model.rest_on_table(suction_grasp::math::Quat::from_rotation_z(0.4));
    let scene = Scene::new(&model, pose, RaycastBackend::Parry);
    let r = Radius::from_mm(15.0);
    let cell = r.m() / HALF as f64;
    let mut out = Vec::new();
    for (cx, cy) in [(0.0, 0.0), (0.012, -0.006), (0.030, 0.010), (-0.05, 0.02)] {
        let cz =
            suction_grasp::raycast::HeightField::probe(&scene, cx, cy).map_or(0.0, |h| h.height);
        let clean = render_clean(&scene, suction_grasp::math::Vec2::new(cx, cy), cz, r.m(), 3);
        // The cloud: vertical rays on a lattice around the patch, misses on the table (z = 0).
        let mut cloud = Vec::new();
        match pitch_phase {
            // Exactly the generator's s = 3 rays per cell.
            None => {
                let offs = [-cell / 3.0, 0.0, cell / 3.0];
                for row in 0..GRID {
                    for col in 0..GRID {
                        for dy in offs {
                            for dx in offs {
                                let x = cx + suction_grasp::patch::grid_offset(col, r.m()) + dx;
                                let y = cy + suction_grasp::patch::grid_offset(row, r.m()) + dy;
                                let z = suction_grasp::raycast::HeightField::probe(&scene, x, y)
                                    .map_or(0.0, |h| h.height);
                                cloud.push(DVec3::new(x, y, z));
                            }
                        }
                    }
                }
            }
            // A camera-like dense lattice (0.5 mm) not aligned with the cells.
            Some(phase) => {
                let n = ((r.m() + cell) / 0.0005) as i64 + 2;
                for i in -n..=n {
                    for j in -n..=n {
                        let (x, y) =
                            (cx + (i as f64 + phase) * 0.0005, cy + (j as f64 + phase) * 0.0005);
                        let z = suction_grasp::raycast::HeightField::probe(&scene, x, y)
                            .map_or(0.0, |h| h.height);
                        cloud.push(DVec3::new(x, y, z));
                    }
                }
            }
        }
        let crop = Cropper::new(&cloud, r).crop(DVec3::new(cx, cy, cz));
        for k in 0..PATCH_LEN {
            out.push((clean[k], crop[k] as f64));
        }
    }
    out
}

#[test]
fn the_crop_of_the_generators_rays_is_the_generators_patch() {
    // Same samples, same cells, same layout: equal to f32 rounding.
    for (g, c) in generator_and_crop(None) {
        assert!((g - c).abs() < 1e-3, "generator {g} mm, crop {c} mm");
    }
}

#[test]
fn the_crop_of_a_dense_cloud_matches_the_generator_within_sampling_error() {
    // 64 points per cell instead of 9: cells on a smooth surface agree to a fraction of a
    // millimetre; cells across the object's silhouette average a different share of table
    // and object (a step of up to 30 mm), so only the mean and the share of large
    // differences are bounded.
    let pairs = generator_and_crop(Some(0.37));
    let d: Vec<f64> = pairs.iter().map(|(g, c)| (g - c).abs()).collect();
    let mean = d.iter().sum::<f64>() / d.len() as f64;
    let large = d.iter().filter(|&&x| x > 1.0).count() as f64 / d.len() as f64;
    assert!(mean < 0.25, "mean |Δ| {mean} mm");
    assert!(large < 0.03, "{:.1} % of values differ by more than 1 mm", large * 100.0);
    for (k, dk) in d.iter().enumerate() {
        if k % PATCH_LEN < index(2, 0, 0) {
            assert!(*dk < 1e-4, "x/y channels are the cell centres");
        }
    }
}

#[test]
fn after_a_failure_the_next_plan_uses_the_next_strategy() {
    let r = rendered_box();
    let cfg = PlanConfig::default();
    let dir = tempfile::tempdir().unwrap();
    let state_path = dir.path().join("state.json");
    let mut state = FeedbackState::load(&state_path, cfg.strategies.clone()).unwrap();
    let first =
        plan(&r.cloud, None, &mut PlaneFit { f_n: cfg.f_n }, &mut state, &cfg).unwrap().plan;
    assert_eq!((first.strategy, first.attempt), (Strategy::NearestCenter, 0));
    state.save(&state_path).unwrap();
    let mut state = FeedbackState::load(&state_path, cfg.strategies.clone()).unwrap();
    state.record(Outcome::Failed);
    state.save(&state_path).unwrap();
    let mut state = FeedbackState::load(&state_path, cfg.strategies.clone()).unwrap();
    let second =
        plan(&r.cloud, None, &mut PlaneFit { f_n: cfg.f_n }, &mut state, &cfg).unwrap().plan;
    assert_eq!((second.strategy, second.attempt), (Strategy::Highest, 1));
}

#[test]
fn after_a_failure_the_next_plan_tries_elsewhere_until_a_success() {
    let r = rendered_box();
    // One strategy, so that only the failure memory can move the next grasp.
    let cfg = PlanConfig { strategies: vec![Strategy::Highest], ..PlanConfig::default() };
    let dir = tempfile::tempdir().unwrap();
    let state_path = dir.path().join("state.json");
    let mut fit = PlaneFit { f_n: cfg.f_n };
    let mut state = FeedbackState::new(cfg.strategies.clone());
    let first = plan(&r.cloud, None, &mut fit, &mut state, &cfg).unwrap().plan;
    // What `suction plan --feedback failed --state` does between two plans.
    state.save(&state_path).unwrap();
    let mut state = FeedbackState::load(&state_path, cfg.strategies.clone()).unwrap();
    state.record(Outcome::Failed);
    assert_eq!(state.failed_at, vec![first.selected.position_world]);
    let at = DVec3::from_array(first.selected.position_world);
    let away = |p: &suction_plan::Plan| {
        p.top.iter().map(|g| DVec3::from_array(g.position_world).distance(at)).fold(1.0, f64::min)
    };
    let mut retry = state.clone();
    let second = plan(&r.cloud, None, &mut fit, &mut retry, &cfg).unwrap().plan;
    assert!(away(&second) >= cfg.avoid_failed_m(), "{} m from the failed grasp", away(&second));
    assert!(second.counts.near_failure > 0, "{:?}", second.counts);
    assert!(second.warnings.iter().any(|w| w.contains("failed since the last success")));
    // Off, nothing is ranked away from it.
    let off = PlanConfig { avoid_failed_mm: Some(0.0), ..cfg.clone() };
    let mut plain = state.clone();
    let third = plan(&r.cloud, None, &mut fit, &mut plain, &off).unwrap().plan;
    assert_eq!(third.counts.near_failure, 0);
    assert!(away(&third) < off.radius_mm / 1000.0, "the box's best spot is where it failed");
    // Forgetting on success, a success (elsewhere) forgets the failures; by default they stay
    // while the box lies as it did (`where_moved_…` below).
    retry.record(Outcome::Success);
    let on_success = PlanConfig { forget_failures: ForgetFailures::OnSuccess, ..cfg.clone() };
    let fourth = plan(&r.cloud, None, &mut fit, &mut retry.clone(), &on_success).unwrap().plan;
    assert_eq!(fourth.counts.near_failure, 0);
    let fifth = plan(&r.cloud, None, &mut fit, &mut retry, &cfg).unwrap().plan;
    assert!(fifth.counts.near_failure > 0, "{:?}", fifth.counts);
}

#[test]
fn where_moved_remembers_a_failure_past_a_success_elsewhere_until_its_surface_moves() {
    let r = rendered_box();
    let kept = PlanConfig { strategies: vec![Strategy::Highest], ..PlanConfig::default() };
    assert_eq!(kept.forget_failures, ForgetFailures::WhereMoved, "the default");
    let cfg = PlanConfig { forget_failures: ForgetFailures::OnSuccess, ..kept.clone() };
    let mut fit = PlaneFit { f_n: cfg.f_n };
    let mut state = FeedbackState::new(cfg.strategies.clone());
    let first = plan(&r.cloud, None, &mut fit, &mut state, &cfg).unwrap().plan;
    let at = DVec3::from_array(first.selected.position_world);
    state.record(Outcome::Failed);
    // Another object, off this cloud, was picked: the box lies as it did.
    state.record_at(Outcome::Success, Some([0.5, 0.5, 0.03]));
    assert!(state.failed_at.is_empty());
    let from_it =
        |p: &suction_plan::Plan| DVec3::from_array(p.selected.position_world).distance(at);
    let forgot = plan(&r.cloud, None, &mut fit, &mut state.clone(), &cfg).unwrap().plan;
    assert!(from_it(&forgot) < cfg.avoid_failed_m(), "on success: back to the best spot");
    let mut s = state.clone();
    let still = plan(&r.cloud, None, &mut fit, &mut s, &kept).unwrap().plan;
    assert!(from_it(&still) >= cfg.avoid_failed_m(), "{} m", from_it(&still));
    assert!(still.warnings.iter().any(|w| w.contains("before the last success")));
    assert_eq!(s.failed_before.len(), 1, "the surface there has not moved");
    // The box 10 mm higher: the surface at the failed grasp moved, the spot is new.
    let mut raised = box_scene();
    raised.objects[0].pose.translation[2] += 0.010;
    let moved =
        render(&raised, &Camera::overhead(1.0), &RenderConfig { seed: 3, ..Default::default() })
            .unwrap();
    let mut s = state.clone();
    let again = plan(&moved.cloud, None, &mut fit, &mut s, &kept).unwrap().plan;
    assert!(s.failed_before.is_empty(), "{:?}", s.failed_before);
    let xy = |p: DVec3| p.truncate();
    let back = xy(DVec3::from_array(again.selected.position_world)).distance(xy(at));
    assert!(back < cfg.avoid_failed_m(), "{back} m");
    // Forgetting on success keeps no list in the state.
    let mut s = state.clone();
    plan(&r.cloud, None, &mut fit, &mut s, &cfg).unwrap();
    assert!(s.failed_before.is_empty());
}

/// Predicts a seal only within 5 mm of one point of the world (every other patch F_N).
struct OneSpot {
    at: DVec3,
    f_n: f64,
    near: Vec<bool>,
    next: usize,
}

impl suction_plan::score::Scorer for OneSpot {
    fn name(&self) -> String {
        "one-spot".into()
    }
    fn prepare(
        &mut self,
        _pre: &suction_plan::preprocess::Preprocessed,
        candidates: &[suction_plan::candidates::Candidate],
    ) {
        self.near = candidates.iter().map(|c| c.position.distance(self.at) < 0.005).collect();
        self.next = 0;
    }
    fn score(&mut self, _: &[f32], _: Radius, table_mm: &[f32]) -> Result<Vec<f32>, PlanError> {
        let near = &self.near[self.next..self.next + table_mm.len()];
        self.next += table_mm.len();
        Ok(near.iter().map(|&n| if n { 1.0 } else { self.f_n as f32 }).collect())
    }
}

#[test]
fn with_failed_rank_last_a_failed_spot_ranks_after_the_grasps_predicted_not_to_seal() {
    let r = rendered_box();
    // No smoothing, so that the one spot's scores stand as they are.
    let cfg = PlanConfig {
        strategies: vec![Strategy::Highest],
        smoothing_radius_mm: Some(0.0),
        failed_rank_last: false,
        ..PlanConfig::default()
    };
    let mut state = FeedbackState::new(cfg.strategies.clone());
    let first = plan(&r.cloud, None, &mut PlaneFit { f_n: cfg.f_n }, &mut state, &cfg).unwrap();
    let at = DVec3::from_array(first.plan.selected.position_world);
    let mut one = OneSpot { at, f_n: cfg.f_n, near: Vec::new(), next: 0 };
    state.record(Outcome::Failed);
    // By default the only spot predicted to seal is tried again, failure or not.
    let again = plan(&r.cloud, None, &mut one, &mut state.clone(), &cfg).unwrap().plan;
    assert!(DVec3::from_array(again.selected.position_world).distance(at) < 0.005);
    assert!(f64::from(again.selected.quality) < cfg.f_n / 2.0);
    // Ranked last, a grasp away from it is chosen, predicted not to seal: a stop rule on the
    // chosen score ends there.
    let last = PlanConfig { failed_rank_last: true, ..cfg.clone() };
    let away = plan(&r.cloud, None, &mut one, &mut state.clone(), &last).unwrap().plan;
    let d = DVec3::from_array(away.selected.position_world).distance(at);
    assert!(d >= last.avoid_failed_m(), "{d} m from the failed grasp");
    assert!(f64::from(away.selected.quality) >= cfg.f_n / 2.0, "{}", away.selected.quality);
}

#[test]
fn bad_input_gets_a_clear_error() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = PlanConfig::default();
    // Empty and all-NaN clouds.
    assert!(matches!(
        PointCloud::new(vec![], "empty.ply".into()),
        Err(suction_plan::SensorError::EmptyCloud { .. })
    ));
    assert!(matches!(
        PointCloud::new(vec![[f32::NAN; 3]; 10], "nan.ply".into()),
        Err(suction_plan::SensorError::EmptyCloud { .. })
    ));
    // No table: points scattered in a ball.
    let ball: Vec<[f32; 3]> = (0..3000)
        .map(|k| {
            let (a, b) = (k as f32 * 0.7, k as f32 * 1.3);
            [0.1 * a.sin() * b.cos(), 0.1 * a.sin() * b.sin(), 1.0 + 0.1 * a.cos()]
        })
        .collect();
    let ball = PointCloud::new(ball, "ball.ply".into()).unwrap();
    let mut state = FeedbackState::new(cfg.strategies.clone());
    let e = plan(&ball, None, &mut PlaneFit { f_n: cfg.f_n }, &mut state, &cfg).unwrap_err();
    assert!(
        matches!(e, PlanError::Sensor(suction_plan::SensorError::NoTable { .. }))
            && e.to_string().contains("ball.ply"),
        "{e}"
    );
    // Intrinsics that do not match the depth image.
    let depth = DepthImage { width: 4, height: 3, metres: vec![1.0; 12] };
    let e = depth_to_cloud(&depth, &Intrinsics::KINECT_V2, None, "d.png".as_ref()).unwrap_err();
    assert!(e.to_string().contains("d.png") && e.to_string().contains("4×3"), "{e}");
    // A depth PNG of the wrong bit depth.
    let png8 = dir.path().join("depth8.png");
    {
        let f = std::fs::File::create(&png8).unwrap();
        let mut enc = png::Encoder::new(f, 2, 2);
        enc.set_color(png::ColorType::Grayscale);
        enc.set_depth(png::BitDepth::Eight);
        enc.write_header().unwrap().write_image_data(&[1, 2, 3, 4]).unwrap();
    }
    let e = DepthImage::read(&png8, 0.001).unwrap_err().to_string();
    assert!(e.contains("depth8.png") && e.contains("16-bit"), "{e}");
    // Intrinsics JSON with a missing key, and the autolab names accepted.
    let bad = dir.path().join("cam.json");
    std::fs::write(&bad, r#"{"fx": 1, "fy": 1, "cx": 0}"#).unwrap();
    assert!(Intrinsics::read(&bad).unwrap_err().to_string().contains("cam.json"));
    std::fs::write(&bad, r#"{"_fx": 365, "_fy": 365, "_cx": 256, "_cy": 212, "_width": 512, "_height": 424, "_frame": "kinect"}"#).unwrap();
    assert_eq!(Intrinsics::read(&bad).unwrap().width, 512);
    // Out-of-range settings.
    let e = plan(
        &ball,
        None,
        &mut PlaneFit { f_n: 1.0 },
        &mut state,
        &PlanConfig { radius_mm: -1.0, ..cfg.clone() },
    )
    .unwrap_err();
    assert!(e.to_string().contains("radius-mm"), "{e}");
}

#[test]
fn fewer_valid_candidates_than_asked_plans_with_what_there_is_and_says_so() {
    // A 30 mm cylinder under a 20 mm cup: most of its top is within the ring of its edge.
    let mesh = suction_mesh::procedural::builtin("cylinder_r35_h100").unwrap();
    let model = MeshModel::new(mesh).unwrap();
    let pose = model.rest_on_table(suction_grasp::math::Quat::IDENTITY);
    let scene = LoadedScene {
        table: Table::default(),
        objects: vec![PlacedObject { model: model.into(), pose, mass_kg: 0.1 }],
    };
    let r = render(&scene, &Camera::overhead(1.0), &RenderConfig::default()).unwrap();
    let cfg = PlanConfig { radius_mm: 25.0, ..Default::default() };
    let mut state = FeedbackState::new(cfg.strategies.clone());
    let p = plan(&r.cloud, None, &mut PlaneFit { f_n: cfg.f_n }, &mut state, &cfg).unwrap().plan;
    assert!(p.counts.leaky > 0 && p.counts.scored < cfg.candidates, "{:?}", p.counts);
    assert!(p.warnings.iter().any(|w| w.contains("fewer than the 2000 asked")), "{:?}", p.warnings);
    let _ = Pose::IDENTITY;
}

#[test]
fn a_float32_npy_depth_and_a_mask_are_read() {
    let r = rendered_box();
    let dir = tempfile::tempdir().unwrap();
    // The same depth as .npy (metres): the same cloud as the PNG path.
    let npy = dir.path().join("depth.npy");
    {
        use npyz::WriterBuilder;
        let mut bytes = Vec::new();
        let mut w = npyz::WriteOptions::new()
            .default_dtype()
            .shape(&[r.depth.height as u64, r.depth.width as u64])
            .writer(&mut bytes)
            .begin_nd()
            .unwrap();
        w.extend(r.depth.metres.iter().copied()).unwrap();
        w.finish().unwrap();
        std::fs::write(&npy, bytes).unwrap();
    }
    let d = DepthImage::read(&npy, 0.001).unwrap();
    assert_eq!(d, r.depth);
    let intr = Intrinsics::KINECT_V2;
    assert_eq!(depth_to_cloud(&d, &intr, None, &npy).unwrap().points, r.cloud.points);
    // A mask keeping the left half of the image.
    let mask_path = dir.path().join("mask.png");
    {
        let f = std::fs::File::create(&mask_path).unwrap();
        let mut enc = png::Encoder::new(f, intr.width, intr.height);
        enc.set_color(png::ColorType::Grayscale);
        enc.set_depth(png::BitDepth::Eight);
        let data: Vec<u8> = (0..intr.width * intr.height)
            .map(|k| if k % intr.width < intr.width / 2 { 255 } else { 0 })
            .collect();
        enc.write_header().unwrap().write_image_data(&data).unwrap();
    }
    let mask = suction_plan::camera::read_mask(&mask_path, intr.width, intr.height).unwrap();
    let half = depth_to_cloud(&d, &intr, Some(&mask), &npy).unwrap();
    assert!(half.points.iter().all(|p| p[0] < 0.001), "only the left half (x < 0) is kept");
    assert!(half.points.len() * 3 > r.cloud.points.len(), "{}", half.points.len());
    let e = suction_plan::camera::read_mask(&mask_path, 10, 10).unwrap_err().to_string();
    assert!(e.contains("mask.png") && e.contains("10×10"), "{e}");
}

/// A plane fit that also reports a seal probability, `seal(q / F_N)` of its own score (`1 − q /
/// F_N` agrees with the ranking), or a wrong number of them.
struct WithSeal {
    inner: PlaneFit,
    short: bool,
    seal: fn(f32) -> f32,
}

impl WithSeal {
    fn agreeing(f_n: f64, short: bool) -> Self {
        Self { inner: PlaneFit { f_n }, short, seal: |share| 1.0 - share }
    }
}

impl suction_plan::score::Scorer for WithSeal {
    fn name(&self) -> String {
        "plane-fit with a seal".into()
    }
    fn score(&mut self, p: &[f32], r: Radius, t: &[f32]) -> Result<Vec<f32>, PlanError> {
        self.inner.score(p, r, t)
    }
    fn score_with_seal(
        &mut self,
        p: &[f32],
        r: Radius,
        t: &[f32],
    ) -> Result<(Vec<f32>, Option<Vec<f32>>), PlanError> {
        let q = self.inner.score(p, r, t)?;
        let mut s: Vec<f32> = q.iter().map(|q| (self.seal)(q / self.inner.f_n as f32)).collect();
        if self.short {
            s.pop();
        }
        Ok((q, Some(s)))
    }
}

#[test]
fn the_plan_reports_the_seal_probability_when_the_scorer_has_one() {
    use suction_plan::score::Scorer as _;
    let r = rendered_box();
    let cfg = PlanConfig::default();
    let mut state = FeedbackState::new(cfg.strategies.clone());
    let plain = plan(&r.cloud, None, &mut PlaneFit { f_n: cfg.f_n }, &mut state, &cfg).unwrap();
    assert!(plain.plan.top.iter().all(|g| g.seal_probability.is_none()));
    let json = serde_json::to_string(&plain.plan).unwrap();
    assert!(!json.contains("seal_probability"), "absent, not null, without a seal head");

    let mut state = FeedbackState::new(cfg.strategies.clone());
    let mut s = WithSeal::agreeing(cfg.f_n, false);
    let p = plan(&r.cloud, None, &mut s, &mut state, &cfg).unwrap().plan;
    for g in p.top.iter().chain([&p.selected]) {
        let expected = 1.0 - g.quality / cfg.f_n as f32;
        assert_eq!(g.seal_probability, Some(expected), "each grasp carries its own p̂");
    }

    let mut state = FeedbackState::new(cfg.strategies.clone());
    let mut short = WithSeal::agreeing(cfg.f_n, true);
    let name = short.name();
    match plan(&r.cloud, None, &mut short, &mut state, &cfg) {
        Err(PlanError::Scorer { scorer, problem }) => {
            assert_eq!(scorer, name);
            assert!(problem.contains("seal probabilities"), "{problem}");
        }
        other => panic!("a short list of seal probabilities is an error, got {other:?}"),
    }
}

#[test]
fn the_patch_check_chooses_only_among_the_top_k_it_passes() {
    let r = rendered_box();
    let plain_cfg = PlanConfig::default();
    let run = |cfg: &PlanConfig| plan_with_plane_fit(&r, cfg);
    let plain = run(&plain_cfg);
    assert!(plain.plan.top.iter().all(|g| g.patch_metric.is_none()));

    // Every top grasp carries the analytic metric of its own observed patch.
    let loose = PlanConfig { check_below_n: Some(35.1), ..plain_cfg.clone() };
    let checked = run(&loose);
    let radius = Radius::from_mm(loose.radius_mm);
    let cropper = Cropper::new(&checked.pre.scene, radius);
    let metric = suction_grasp::MetricConfig::default();
    let mut scores = Vec::new();
    for g in &checked.plan.top {
        let at = DVec3::from_array(g.position_world);
        let patch = cropper.crop(at);
        let o = suction_grasp::baseline::Observation {
            patch: &patch,
            radius,
            table_mm: (-at.z * 1000.0) as f32,
        };
        let expected = suction_grasp::baseline::patch_metric_quality(&o, &metric) as f32;
        assert_eq!(g.patch_metric, Some(expected), "rank {}", g.rank);
        scores.push(expected);
    }
    // A bar every grasp passes (all are at most F_N) changes nothing else.
    let (a, b) = (&checked.plan.selected, &plain.plan.selected);
    assert_eq!((a.rank, a.position_world, a.quality), (b.rank, b.position_world, b.quality));

    // A bar between the top's scores: the strategy chooses among those below it only.
    let mut sorted = scores.clone();
    sorted.sort_by(f32::total_cmp);
    let bar = (sorted[0] + sorted[sorted.len() - 1]) / 2.0;
    assert!(sorted[0] < sorted[sorted.len() - 1], "the noisy patches score apart: {sorted:?}");
    let cfg = PlanConfig { check_below_n: Some(bar as f64), ..plain_cfg.clone() };
    let p = run(&cfg).plan;
    assert!(p.selected.patch_metric.unwrap() < bar, "{:?}", p.selected);
    assert_eq!(p.top[p.selected.rank - 1], p.selected, "the rank is its place in the top k");
    assert!(!p.warnings.iter().any(|w| w.contains("patch check")), "{:?}", p.warnings);
    // None passes: the plan chooses among all of them and says so.
    let strict = PlanConfig { check_below_n: Some(1e-9), ..plain_cfg.clone() };
    let p = run(&strict).plan;
    assert_eq!(p.selected.rank, plain.plan.selected.rank);
    assert!(p.warnings.iter().any(|w| w.contains("patch check")), "{:?}", p.warnings);
    // A bar that is not a positive quality is refused.
    let bad = PlanConfig { check_below_n: Some(-1.0), ..plain_cfg };
    assert!(bad.validate().unwrap_err().to_string().contains("check-below"));
}

#[test]
fn the_surest_strategy_executes_the_sure_pick_over_the_top_k() {
    use suction_plan::select::{first_passing, sure_order};
    let r = rendered_box();
    let run = |cfg: &PlanConfig| {
        let mut state = FeedbackState::new(cfg.strategies.clone());
        // A seal that disagrees with the score (the worse, the surer), so the surest grasp
        // is not the best-ranked one.
        let mut s =
            WithSeal { seal: |share| 0.9 + 0.1 * share, ..WithSeal::agreeing(cfg.f_n, false) };
        plan(&r.cloud, None, &mut s, &mut state, cfg).unwrap().plan
    };
    let surest = PlanConfig { strategies: vec![Strategy::Surest], ..PlanConfig::default() };
    // The rule the metric measures, recomputed from what the plan reports of its top k.
    let expected = |p: &suction_plan::Plan, tolerance: f32| {
        let score: Vec<f32> = p.top.iter().map(|g| g.quality_smoothed).collect();
        let seal: Vec<f32> = p.top.iter().map(|g| g.seal_probability.unwrap()).collect();
        let all: Vec<usize> = (0..p.top.len()).collect();
        sure_order(&score, &seal, &all, tolerance)
    };
    let p = run(&surest);
    assert_eq!(p.strategy, Strategy::Surest);
    let order = expected(&p, 0.2);
    assert_eq!(p.selected.rank, order[0] + 1, "{:?}", p.top);
    // No tolerance: the best-ranked grasp; an infinite one: the surest of the whole top k.
    let exact = run(&PlanConfig { sure_tolerance_n: 0.0, ..surest.clone() });
    assert_eq!(exact.selected.rank, 1);
    let whole = run(&PlanConfig { sure_tolerance_n: surest.f_n, ..surest.clone() });
    let surest_of_all = expected(&whole, f32::INFINITY)[0];
    assert_eq!(whole.selected.rank, surest_of_all + 1);
    assert!(
        whole.top.iter().all(|g| g.seal_probability <= whole.selected.seal_probability),
        "the surest of the top k"
    );
    // A tolerance that takes in the best three only chooses among them.
    let t = whole.top[2].quality_smoothed - whole.top[0].quality_smoothed + 1e-6;
    let narrow = run(&PlanConfig { sure_tolerance_n: f64::from(t), ..surest.clone() });
    assert_eq!(narrow.selected.rank, expected(&narrow, t)[0] + 1);
    assert!(narrow.selected.rank <= 3);
    assert_ne!(narrow.selected.rank, whole.selected.rank, "the tolerance decides here");

    // With the patch check: the first of the sure order whose patch passes.
    let scores: Vec<f32> = run(&PlanConfig { check_below_n: Some(35.1), ..surest.clone() })
        .top
        .iter()
        .map(|g| g.patch_metric.unwrap())
        .collect();
    let mut sorted = scores.clone();
    sorted.sort_by(f32::total_cmp);
    let bar = (sorted[0] + sorted[sorted.len() - 1]) / 2.0;
    let checked = run(&PlanConfig { check_below_n: Some(f64::from(bar)), ..surest.clone() });
    let (i, passed) = first_passing(&expected(&checked, 0.2), |i| scores[i] < bar).unwrap();
    assert_eq!(checked.selected.rank, i + 1);
    assert_eq!(
        passed,
        !checked.warnings.iter().any(|w| w.contains("patch check")),
        "a warning exactly when no sure candidate passes: {:?}",
        checked.warnings
    );
    let strict = run(&PlanConfig { check_below_n: Some(1e-9), ..surest.clone() });
    assert_eq!(strict.selected.rank, p.selected.rank, "none passes: the sure pick");
    assert!(
        strict.warnings.iter().any(|w| w.contains("chose the surest")),
        "{:?}",
        strict.warnings
    );

    for v in [-0.1, f64::INFINITY, f64::NAN] {
        let bad = PlanConfig { sure_tolerance_n: v, ..surest.clone() };
        assert!(bad.validate().unwrap_err().to_string().contains("sure-tolerance"), "{v}");
    }
}

#[test]
fn patches_are_centred_on_the_surface_not_on_the_noisy_drawn_point() {
    // The box's top is flat at 30 mm: centred on the surface, the candidates' heights (and so
    // every patch's offset) vary far less than the camera points they were drawn at.
    let r = rendered_box();
    let spread = |centre_on_surface: bool| {
        let cfg = PlanConfig { centre_on_surface, ..PlanConfig::default() };
        let mut state = FeedbackState::new(cfg.strategies.clone());
        let planned =
            plan(&r.cloud, None, &mut PlaneFit { f_n: cfg.f_n }, &mut state, &cfg).unwrap();
        let top: Vec<&DVec3> = planned
            .scored
            .candidates
            .iter()
            .map(|c| &c.position)
            .filter(|p| p.x.abs() < 0.04 && p.y.abs() < 0.02)
            .collect();
        assert!(top.len() > 100, "{} candidates inside the top face", top.len());
        let mean = top.iter().map(|p| p.z).sum::<f64>() / top.len() as f64;
        let sd = (top.iter().map(|p| (p.z - mean).powi(2)).sum::<f64>() / top.len() as f64).sqrt();
        (top.iter().map(|p| (p.x, p.y)).collect::<Vec<_>>(), mean, sd)
    };
    let (on_surface, mean_s, sd_s) = spread(true);
    let (on_point, mean_p, sd_p) = spread(false);
    assert_eq!(on_surface, on_point, "the same candidates, only their heights differ");
    assert!((mean_s - 0.030).abs() < 0.002 && (mean_p - 0.030).abs() < 0.002);
    assert!(sd_s < 0.5 * sd_p, "surface sd {:.2} mm, point sd {:.2} mm", sd_s * 1e3, sd_p * 1e3);
}

#[test]
fn the_load_check_keeps_the_top_k_where_the_cup_can_lift_the_object() {
    use suction_plan::load::{LoadCheck, estimate};
    let r = rendered_box();
    let plain_cfg = PlanConfig::default();
    let run = |cfg: &PlanConfig| plan_with_plane_fit(&r, cfg);
    let plain = run(&plain_cfg);
    assert!(plain.plan.top.iter().all(|g| g.lift_torque_nm.is_none()));
    // The 120 × 80 × 30 mm box seen from above is a 288 cm³ solid: 115 g at 400 kg/m³ (the
    // columns along its edges round the area up a little).
    let load = estimate(&plain.pre.clusters[0].points, 400.0).unwrap();
    assert!((0.10..0.14).contains(&load.mass_kg), "{load:?}");
    assert!(load.centre_of_mass.truncate().length() < 0.003, "{load:?}");

    let with = |check: LoadCheck| PlanConfig { load_check: Some(check), ..plain_cfg.clone() };
    // So light a box holds anywhere on its top: the same top k, each with its torque.
    let light = LoadCheck::default();
    let p = run(&with(light)).plan;
    let at = |p: &suction_plan::Plan| p.top.iter().map(|g| g.position_world).collect::<Vec<_>>();
    assert_eq!(at(&p), at(&plain.plan));
    assert!(p.top.iter().all(|g| g.lift_torque_nm.is_some_and(|t| t <= light.limit(20.0))));

    // Ten times as dense (1.15 kg), it holds only near its centre: every top grasp is there
    // (and predicted to seal), and a grasp of the plain top k that would bend the lip too far
    // is not among them.
    let heavy = LoadCheck { density_kg_m3: 4000.0, ..LoadCheck::default() };
    let p = run(&with(heavy)).plan;
    let limit = heavy.limit(20.0);
    let heavy_load = estimate(&plain.pre.clusters[0].points, heavy.density_kg_m3).unwrap();
    for g in &p.top {
        let t = g.lift_torque_nm.expect("checked");
        assert!(t <= limit, "rank {}: {t} N·m over {limit}", g.rank);
        assert_eq!(g.lift_breaks, None, "rank {}", g.rank);
        let [x, y, _] = g.position_world;
        assert!(x.hypot(y) < 0.02, "rank {} at ({x}, {y})", g.rank);
        assert!(f64::from(g.quality_smoothed) < plain_cfg.f_n / 2.0, "rank {}", g.rank);
    }
    let too_far = plain
        .plan
        .top
        .iter()
        .filter(|g| heavy.torque(&heavy_load, DVec3::from_array(g.position_world)) > limit)
        .count();
    if too_far > 0 {
        assert_ne!(at(&p), at(&plain.plan));
    }
    assert!(!p.warnings.iter().any(|w| w.contains("load check")), "{:?}", p.warnings);

    // Nothing holds a box of lead-like density: ranked as without the check, and said so.
    let p = run(&with(LoadCheck { density_kg_m3: 1e6, ..LoadCheck::default() })).plan;
    assert_eq!(at(&p), at(&plain.plan));
    assert!(p.warnings.iter().any(|w| w.contains("load check")), "{:?}", p.warnings);
    // A density that is not positive is refused, by its name.
    let bad = with(LoadCheck { density_kg_m3: -1.0, ..LoadCheck::default() });
    assert!(bad.validate().unwrap_err().to_string().contains("density-kg-m3"));
}

#[test]
fn the_crest_refinement_moves_a_grasp_onto_a_lying_capsules_ridge_and_leaves_a_box_alone() {
    let mesh = suction_mesh::procedural::builtin("capsule_r25_l120").unwrap();
    let model = MeshModel::new(mesh).unwrap();
    let lying = suction_grasp::math::Quat::from_rotation_y(std::f64::consts::FRAC_PI_2);
    let pose = model.rest_on_table(lying);
    let scene = LoadedScene {
        table: Table::default(),
        objects: vec![PlacedObject { model: model.into(), pose, mass_kg: 0.1 }],
    };
    let r = render(&scene, &Camera::overhead(1.0), &RenderConfig { seed: 5, ..Default::default() })
        .unwrap();
    let plain = PlanConfig { refine_crest_mm: 0.0, ..PlanConfig::default() };
    let refined = PlanConfig::default();
    let before = plan_with_plane_fit(&r, &plain).plan.selected;
    let after = plan_with_plane_fit(&r, &refined).plan.selected;
    assert_eq!(before.crest_step_mm, None, "off: not moved");
    // The capsule lies along x through the camera's foot (the fitted world frame's origin):
    // its ridge is y = 0, and the plane fit's pick lies beside it.
    let ([x0, y0, _], [x1, y1, _]) = (before.position_world, after.position_world);
    assert!(y0.abs() > 0.001, "the plain pick is {:.2} mm off the ridge", 1000.0 * y0);
    assert!(y1.abs() < 0.0006, "refined: {:.2} mm off the ridge", 1000.0 * y1);
    assert!((x1 - x0).abs() < 0.0002, "moved across the ridge only");
    let step = after.crest_step_mm.expect("it moved");
    assert!((step - 1000.0 * (y1 - y0).abs()).abs() < 0.2, "{step} mm");
    let box_plan = plan_with_plane_fit(&rendered_box(), &refined).plan.selected;
    assert_eq!(box_plan.crest_step_mm, None, "a flat top has no crest");
}
