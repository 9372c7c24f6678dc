//! Scene ranking: how well a scorer ranks **the planner's own candidates** in a rendered
//! scene, against their labels on the true scene.
//!
//! The dataset's held-out rows measure a model on patches rendered the way the generator
//! renders them (one object, an orthographic ray grid, Gaussian noise on every value). The
//! planner sees something else: the camera's depth image of the whole scene (whole
//! millimetres, depth-dependent noise, dropouts on steep faces, neighbours and occlusion),
//! binned into the same 11 × 11 grid by `suction_plan::candidates::Cropper`. This module
//! takes the first view of a picking benchmark's scene, lets the planner (CNNB-CL's settings)
//! draw and crop its candidates, scores the same candidates with every scorer given, and
//! labels each candidate with the metric on the true scene (the oracle's label: every octagon
//! rotation, neighbours and table included). What it returns is what a planner's ranking
//! quality is made of; `suction-eval ranking` turns it into a table.

use crate::PickError;
use crate::episode::{EpisodeConfig, ShapeCache, render_seed, settled};
use crate::execute::{Trial, execute};
use crate::field::{Hit, SceneField, TrueObject};
use crate::planners::{Oracle, PlannerKind, rotation_at, true_label};
use parry3d_f64::glamx::DVec3;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use suction_grasp::Radius;
use suction_grasp::config::{PatchConfig, SamplingConfig};
use suction_grasp::math::Vec2;
use suction_grasp::patch::{PATCH_LEN, add_noise, render_clean};
use suction_grasp::raycast::SurfaceHit;
use suction_plan::candidates::Candidate;
use suction_plan::preprocess::Preprocessed;
use suction_plan::score::Scorer;
use suction_plan::{FeedbackState, PlanConfig, PlanError, plan};
use suction_scene::{Camera, RenderConfig, SceneFile, render};

/// The planner's candidates of one rendered scene, each with its label on the true scene.
#[derive(Debug, Clone)]
pub struct SceneCandidates {
    /// The scene's clutter level.
    pub level: u8,
    /// The episode (scene) number.
    pub episode: u64,
    /// Objects in the scene.
    pub objects: usize,
    /// The cup radius the patches were cropped for.
    pub radius: Radius,
    /// Each candidate's centre (world frame, m), in the planner's order.
    pub positions: Vec<DVec3>,
    /// The cropped patches, `363` values each, as the scorers saw them.
    pub patches: Vec<f32>,
    /// The table's height relative to each candidate's centre (mm).
    pub table_mm: Vec<f32>,
    /// The label on the true scene (N; `F_N` where the centre line misses every object); with
    /// a robust offset ([`rank_scene`]), the robust label: its mean over the candidate and
    /// [`suction_scene::examples::ROBUST_OFFSETS`] points that far away.
    pub truth: Vec<f32>,
    /// The share of octagon rotations that seal on the true scene (the robust mean likewise).
    pub sealed_fraction: Vec<f32>,
    /// The mesh each candidate's centre line meets first on the true scene (its name in the
    /// scene file); `None` where it meets the table or nothing.
    pub object: Vec<Option<String>>,
    /// The patch of each candidate as the dataset generator renders it (Algorithm 1 on the
    /// true scene, the default supersampling, the generator's noise with `σ` uniform in the
    /// default `[1 %, 7 %]`, seeded by scene and candidate): what the scorers were trained on.
    pub dataset_patches: Vec<f32>,
}

/// One scorer's view of a scene's candidates.
#[derive(Debug, Clone)]
pub struct ScorerView {
    /// The scorer's name.
    pub name: String,
    /// Raw predicted quality of each candidate (N).
    pub quality: Vec<f32>,
    /// After the planner's spatial smoothing.
    pub smoothed: Vec<f32>,
    /// The planner's top k (indices, best first).
    pub top: Vec<usize>,
    /// The grasp the planner would execute (its first strategy).
    pub selected: usize,
    /// Where it aims that grasp (world frame, m): the selected candidate's centre, or where the
    /// crest refinement moved it ([`PlanConfig::refine_crest_mm`]).
    pub aim: DVec3,
    /// Raw predicted quality of the same candidates' [`SceneCandidates::dataset_patches`]:
    /// the same centres, labels and scorer, only the patch rendered as the dataset renders it.
    pub quality_dataset: Vec<f32>,
    /// The selected grasp executed on the true scene as the picking episode's first attempt
    /// would execute it (the same wrist rotation, CNNB-CL's force–torque feedback): whether
    /// it lifts the object depends on more than the label (support, the lift's load).
    pub trial: Option<Trial>,
}

/// Forwards to a scorer and keeps the patches it was given.
struct Recorder<'a> {
    inner: &'a mut dyn Scorer,
    patches: Vec<f32>,
    table_mm: Vec<f32>,
}

impl Scorer for Recorder<'_> {
    fn name(&self) -> String {
        self.inner.name()
    }
    fn prepare(&mut self, pre: &Preprocessed, candidates: &[Candidate]) {
        self.inner.prepare(pre, candidates)
    }
    fn score(&mut self, p: &[f32], r: Radius, t: &[f32]) -> Result<Vec<f32>, PlanError> {
        self.patches.extend_from_slice(p);
        self.table_mm.extend_from_slice(t);
        self.inner.score(p, r, t)
    }
    fn score_with_seal(
        &mut self,
        p: &[f32],
        r: Radius,
        t: &[f32],
    ) -> Result<(Vec<f32>, Option<Vec<f32>>), PlanError> {
        self.patches.extend_from_slice(p);
        self.table_mm.extend_from_slice(t);
        self.inner.score_with_seal(p, r, t)
    }
}

/// What [`rank_scene`] labels and which reference scorers it adds.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct RankOptions {
    /// `> 0`: label the candidates with the robust label at this offset (m; the `scenes-mix`
    /// preset's training label, `suction_scene::examples::robust_label`); 0: the metric's.
    pub robust_offset_m: f64,
    /// Also rank with the label oracles (after the scorers given): `oracle`, the metric on the
    /// true scene at each candidate's centre, and, for `Some(d)` with `d > 0`, the robust label
    /// at offset `d` (`oracle-robust-…`): what a scorer that knows the true scene reaches, and
    /// one that knows it but not where within `d` the cup lands.
    pub oracles: Option<f64>,
}

/// Ranks the candidates of the first view of `scene` (the one a picking episode's first
/// attempt plans on) with each of `scorers` (and the oracles of `opts`). Every scorer plans on
/// the same cloud with the same seed, so they all see the same candidates; the patches kept
/// are the first scorer's.
pub fn rank_scene(
    scene: &SceneFile,
    episode: u64,
    scorers: &mut [&mut dyn Scorer],
    shapes: &mut ShapeCache,
    cfg: &EpisodeConfig,
    opts: RankOptions,
) -> Result<(SceneCandidates, Vec<ScorerView>), PickError> {
    let (loaded, physics) = settled(scene, shapes, cfg)?;
    let camera = Camera::overhead(cfg.camera_height_m);
    let render_cfg = RenderConfig { seed: render_seed(cfg, scene, episode, 0), ..cfg.render };
    let rendered = render(&loaded, &camera, &render_cfg)?;
    let plan_cfg = PlannerKind::CnnbCl
        .plan_config(&PlanConfig { seed: scene.seed ^ episode, ..cfg.plan.clone() });
    let objects: Vec<TrueObject> = loaded
        .objects
        .iter()
        .enumerate()
        .map(|(k, o)| TrueObject::new(k, &o.model, o.pose, o.mass_kg))
        .collect();
    let field = SceneField { objects, table: loaded.table };
    let metric = &cfg.exec.metric;
    let accel = cfg.exec.lift_accel_max;
    let mut oracles: Vec<Oracle<'_>> = match opts.oracles {
        None => Vec::new(),
        Some(d) => std::iter::once(None)
            .chain((d > 0.0).then_some(Some((d, accel))))
            .map(|robust| Oracle::new(&field, metric, robust))
            .collect(),
    };
    let given = scorers.len();
    let mut views = Vec::with_capacity(given + oracles.len());
    let mut first: Option<(Vec<DVec3>, Vec<f32>, Vec<f32>)> = None;
    let mut plan_with = |s: &mut dyn Scorer| -> Result<(), PickError> {
        let mut rec = Recorder { inner: s, patches: Vec::new(), table_mm: Vec::new() };
        let mut state = FeedbackState::new(plan_cfg.strategies.clone());
        let planned = plan(&rendered.cloud, Some(&camera.pose), &mut rec, &mut state, &plan_cfg)?;
        let aim = DVec3::from_array(planned.plan.selected.position_world);
        let sc = planned.scored;
        let positions: Vec<DVec3> = sc.candidates.iter().map(|c| c.position).collect();
        let name = rec.inner.name();
        match &first {
            None => first = Some((positions, rec.patches, rec.table_mm)),
            Some((p, _, _)) if *p != positions => {
                return Err(PickError::Plan(PlanError::Scorer {
                    scorer: name,
                    problem: "planned on other candidates than the first scorer (the candidates must not depend on the scorer)".into(),
                }));
            }
            Some(_) => {}
        }
        views.push(ScorerView {
            name,
            quality: sc.quality,
            smoothed: sc.smoothed,
            top: sc.top,
            selected: sc.selected,
            aim,
            quality_dataset: Vec::new(),
            trial: None,
        });
        Ok(())
    };
    for s in scorers.iter_mut() {
        plan_with(&mut **s)?;
    }
    for o in &mut oracles {
        plan_with(o)?;
    }
    let (positions, patches, table_mm) = first.unwrap_or_default();
    let radius = Radius::from_mm(plan_cfg.radius_mm);
    let robust = (opts.robust_offset_m > 0.0).then_some((opts.robust_offset_m, accel));
    let labels: Vec<(f32, f32)> = positions
        .par_iter()
        .map(|p| true_label(&field, Vec2::new(p.x, p.y), radius, metric, robust))
        .collect();
    let (truth, sealed_fraction) = labels.into_iter().unzip();
    let rotation = rotation_at(scene.seed ^ episode, 0, metric.rotations);
    let support = |k: usize| physics.support_points(k);
    let off = crate::execute::position_offset(cfg.exec.position_error_mm, scene.seed ^ episode, 0);
    for v in &mut views {
        let xy = Vec2::new(v.aim.x, v.aim.y) + off;
        let feedback = PlannerKind::CnnbCl.feedback();
        v.trial = Some(execute(&field, &support, xy, rotation, feedback, &cfg.exec));
    }
    let hits: Vec<Option<(SurfaceHit, Hit)>> =
        positions.iter().map(|p| field.probe_hit(p.x, p.y)).collect();
    let heights: Vec<f64> = hits.iter().map(|h| h.map_or(0.0, |(h, _)| h.height)).collect();
    let object = hits
        .iter()
        .map(|h| match h {
            Some((_, Hit::Object(k))) => scene.objects.get(*k).map(|o| o.mesh.clone()),
            _ => None,
        })
        .collect();
    let dataset_patches =
        dataset_patches(&field, &positions, &heights, radius, scene.seed ^ episode);
    let table: Vec<f32> = heights.iter().map(|z| (-z * 1000.0) as f32).collect();
    for (s, v) in scorers.iter_mut().zip(views.iter_mut()) {
        for (p, t) in
            dataset_patches.chunks(plan_cfg.batch * PATCH_LEN).zip(table.chunks(plan_cfg.batch))
        {
            v.quality_dataset.extend(s.score_with_seal(p, radius, t)?.0);
        }
    }
    // An oracle reads no patch: its scores are the same on either rendering.
    for v in &mut views[given..] {
        v.quality_dataset = v.quality.clone();
    }
    Ok((
        SceneCandidates {
            level: scene.level,
            episode,
            objects: loaded.objects.len(),
            radius,
            positions,
            patches,
            table_mm,
            truth,
            sealed_fraction,
            object,
            dataset_patches,
        },
        views,
    ))
}

/// [`SceneCandidates::dataset_patches`]: each centre's patch rendered by the generator's
/// Algorithm 1 on the true scene, centred on the true surface under it (the table where the
/// centre line misses), with the generator's noise.
fn dataset_patches(
    field: &SceneField<'_>,
    at: &[DVec3],
    heights: &[f64],
    radius: Radius,
    seed: u64,
) -> Vec<f32> {
    let sampling = SamplingConfig::default();
    let supersample = PatchConfig::default().supersample;
    at.par_iter()
        .zip(heights)
        .enumerate()
        .flat_map_iter(|(i, (p, &c_z))| {
            let xy = Vec2::new(p.x, p.y);
            let clean = render_clean(field, xy, c_z, radius.m(), supersample);
            let mut rng = ChaCha8Rng::seed_from_u64(seed ^ (i as u64).wrapping_mul(0x9E37_79B9));
            let [lo, hi] = sampling.noise_sigma;
            let sigma = lo + (hi - lo) * rng.random::<f64>();
            add_noise(&clean, sigma, radius.mm(), rng.random())
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use suction_plan::score::PlaneFit;
    use suction_scene::{GenerateConfig, Level, generate};

    #[test]
    fn every_scorer_ranks_the_same_labelled_candidates() {
        let scene = generate(&GenerateConfig::new(Level::from_number(1).unwrap(), 3, "builtin"))
            .expect("a builtin level-1 scene");
        let mut cfg = EpisodeConfig::default();
        cfg.plan.candidates = 200;
        let (mut a, mut b) = (PlaneFit { f_n: 35.0 }, PlaneFit { f_n: 35.0 });
        let exact = RankOptions { robust_offset_m: 0.0, oracles: Some(0.001) };
        let mut scorers: [&mut dyn Scorer; 2] = [&mut a, &mut b];
        let (c, views) =
            rank_scene(&scene, 0, &mut scorers, &mut ShapeCache::default(), &cfg, exact).unwrap();
        let n = c.positions.len();
        assert!(n > 50, "{n} candidates");
        assert_eq!(c.patches.len(), n * PATCH_LEN);
        assert_eq!(c.dataset_patches.len(), n * PATCH_LEN);
        assert_eq!(views[0].quality_dataset, views[1].quality_dataset);
        assert_eq!(views[0].quality_dataset.len(), n);
        assert_eq!((c.truth.len(), c.sealed_fraction.len(), c.table_mm.len()), (n, n, n));
        assert_eq!(views.len(), 4, "the two scorers and the two oracles");
        assert_eq!(
            (views[2].name.as_str(), views[3].name.as_str()),
            ("oracle", "oracle-robust-1mm")
        );
        assert_eq!(views[2].quality, c.truth, "the oracle scores the exact label");
        assert_eq!(views[2].quality_dataset, c.truth, "on either rendering");
        assert_eq!(views[0].quality, views[1].quality, "the same scorer on the same patches");
        assert!(views[0].quality.len() == n && views[0].selected < n);
        assert_eq!(views[0].trial, views[1].trial, "the same pick, executed the same way");
        assert!(
            views[0].trial.as_ref().is_some_and(|t| t.object.is_some()),
            "it lands on the object"
        );
        // A level-1 scene is one object on the table: some of its candidates seal, and a
        // label is F_N where no rotation seals.
        assert!(c.truth.iter().any(|&q| q < 35.0));
        for (q, s) in c.truth.iter().zip(&c.sealed_fraction) {
            assert!((0.0..=35.0).contains(q) && (0.0..=1.0).contains(s));
            assert!(*s > 0.0 || *q == 35.0, "q {q} with no rotation sealed");
        }
        // With a robust offset the same candidates get the robust label: the scene crate's,
        // which differs from the metric's somewhere (edges) and equals it on flat faces.
        let robust = RankOptions { robust_offset_m: 0.001, oracles: None };
        let (r, robust_views) =
            rank_scene(&scene, 0, &mut scorers, &mut ShapeCache::default(), &cfg, robust).unwrap();
        assert_eq!(robust_views.len(), 2, "no oracles asked for");
        assert_eq!(r.positions, c.positions);
        assert_eq!(views[3].quality, r.truth, "the robust oracle scores the robust label");
        assert_ne!(r.truth, c.truth);
        assert!(r.truth.iter().zip(&c.truth).any(|(a, b)| (a - b).abs() < 1e-6));
        let (loaded, _) = settled(&scene, &mut ShapeCache::default(), &cfg).unwrap();
        let objects = loaded.objects.iter().enumerate();
        let objects = objects.map(|(k, o)| TrueObject::new(k, &o.model, o.pose, o.mass_kg));
        let field = SceneField { objects: objects.collect(), table: loaded.table };
        let (radius, metric, accel) = (c.radius, &cfg.exec.metric, cfg.exec.lift_accel_max);
        for i in [0, n / 2, n - 1] {
            let xy = Vec2::new(c.positions[i].x, c.positions[i].y);
            let centre = suction_scene::examples::label(&field, xy, radius, metric, accel);
            let (q, s) = suction_scene::examples::robust_label(
                &field, xy, &centre, 0.001, radius, metric, accel,
            );
            assert_eq!((r.truth[i], r.sealed_fraction[i]), (q as f32, s as f32), "candidate {i}");
        }
    }
}
