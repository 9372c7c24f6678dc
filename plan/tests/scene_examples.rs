//! The dataset's scene source crops exactly what the planner crops: one definition of the
//! patch from training to serving.

use suction_grasp::{MetricConfig, Radius};
use suction_plan::candidates::Candidate;
use suction_plan::preprocess::Preprocessed;
use suction_plan::score::Scorer;
use suction_plan::{FeedbackState, PlanConfig, PlanError, plan};
use suction_scene::examples::{SceneSource, ScenesConfig};

fn builtin_source(level_weights: [f64; 6], examples_per_scene: usize) -> SceneSource {
    let cfg = ScenesConfig { level_weights, examples_per_scene, ..Default::default() };
    SceneSource::builtin(cfg, MetricConfig::default(), Radius::from_mm(20.0)).unwrap()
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
        let c = &view.crop;
        let cfg = PlanConfig {
            radius_mm: c.radius_mm,
            candidates: c.candidates,
            seed: c.seed,
            ..PlanConfig::default()
        };
        assert_eq!(&cfg.crop(), c, "the source crops with the planner's defaults");
        let mut state = FeedbackState::new(cfg.strategies.clone());
        let pose = view.camera.camera().pose;
        plan(&view.rendered.cloud, Some(&pose), &mut rec, &mut state, &cfg).unwrap();
        let ours: Vec<f32> = examples.iter().flat_map(|e| e.patch.iter().copied()).collect();
        let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert!(!ours.is_empty());
        assert_eq!(bits(&ours), bits(&rec.0), "seed {seed}: the patches differ");
        checked += 1;
    }
    assert!(checked >= 2, "only {checked} of 3 scenes had candidates");
}
