//! The ranking study: the candidates the planner draws in the benchmark's scenes (the first
//! view of each), scored by the model (and its trees), the plane fit and the patch metric,
//! against each candidate's label on the true scene. Writes `OUT/ranking/`.

use super::{Scenes, load_model, open_or_create};
use crate::EvalError;
use crate::ranking::{
    ObjectRanking, SceneScore, candidates_csv, csv, markdown, score_scene, summarize,
};
use std::path::PathBuf;
use suction_picking::{RankOptions, ShapeCache, rank_scene};
use suction_plan::score::{PatchMetric, PlaneFit, Scorer};
use suction_train::config::DeviceChoice;

/// What the ranking study scores.
#[derive(Debug, Clone)]
pub struct RankingStudy {
    /// The trained model's run folder.
    pub model: PathBuf,
    /// The benchmark folder whose scenes are used (created with `scenes` when absent).
    pub out: PathBuf,
    /// The scenes of a new folder; their levels and count are the study's in any folder.
    pub scenes: Scenes,
    /// Also write every candidate's label and scores (`candidates.csv`) and both of its
    /// patches (`camera.f32`, `dataset.f32`).
    pub candidates: bool,
    /// Where the model runs.
    pub device: DeviceChoice,
    /// Label the candidates with the robust label at this offset (mm; the `scenes-mix`
    /// preset's training label) instead of the metric's, into `OUT/ranking-robust/`; 0: the
    /// metric's, into `OUT/ranking/`.
    pub robust_offset_mm: f64,
    /// Add the label oracles' rows (`suction_picking::RankOptions::oracles`), the robust one at
    /// this offset (mm; 0: only the exact one); `None`: no oracle rows.
    pub oracles_mm: Option<f64>,
}

/// Runs the study, logging each scene; returns the summary table (Markdown), which
/// `OUT/ranking/index.md` holds too.
pub fn run(study: &RankingStudy, log: &mut dyn FnMut(&str)) -> Result<String, EvalError> {
    let dev = suction_train::infer::device(study.device)?;
    let mut network = load_model(&study.model, dev, suction_train::Scorer::load_network)?;
    let trained = super::trained_meshes(&network);
    let mut kinds: std::collections::BTreeMap<&'static str, usize> = Default::default();
    let mut trees = suction_train::trees::Trees::load_from_run(&study.model)?;
    // An ensemble has no trees of its own; its members' mix is scored when they have them.
    let mut mixed = if trees.is_some() || suction_train::ensemble::is_ensemble(&study.model) {
        let m = load_model(&study.model, dev, suction_train::Scorer::load)?;
        m.trees_weight().is_some().then_some(m)
    } else {
        None
    };
    let bench = open_or_create(&study.out, || study.scenes.config(Vec::new()))?;
    let cfg = bench.config.episode.clone();
    let f_n = cfg.plan.f_n;
    let mut plane = PlaneFit { f_n };
    let mut patch = PatchMetric { metric: cfg.exec.metric.clone() };
    let mut scorers: Vec<&mut dyn Scorer> = vec![&mut network];
    if let Some(m) = mixed.as_mut() {
        scorers.push(m);
    }
    if let Some(t) = trees.as_mut() {
        scorers.push(t);
    }
    scorers.push(&mut plane);
    scorers.push(&mut patch);
    let names: Vec<String> = scorers.iter().map(|s| s.name()).collect();
    log(&format!("scorers: {}", names.join(", ")));
    let mut shapes = ShapeCache::default();
    let mut scores: Vec<SceneScore> = Vec::new();
    let mut by_object = ObjectRanking::default();
    let mut all_candidates: Vec<u8> = Vec::new();
    let (mut camera, mut dataset): (Vec<u8>, Vec<u8>) = (Vec::new(), Vec::new());
    let per_level = study.scenes.per_level;
    for &level in &study.scenes.levels {
        for e in 0..per_level {
            let scene = bench.scene(level, e)?;
            if let Ok(t) = &trained {
                *kinds.entry(t.familiarity(&scene).name()).or_default() += 1;
            }
            let opts = RankOptions {
                robust_offset_m: study.robust_offset_mm / 1000.0,
                oracles: study.oracles_mm.map(|mm| mm / 1000.0),
            };
            let (c, views) = rank_scene(&scene, e, &mut scorers, &mut shapes, &cfg, opts)
                .map_err(|err| EvalError::Scene { level, scene: e, source: Box::new(err) })?;
            let rows: Vec<SceneScore> =
                views.iter().map(|v| score_scene(&c, v, f_n as f32)).collect();
            log(&format!(
                "level {level} scene {e}: {} candidates, {} sealing; pick regret {}",
                c.positions.len(),
                rows.first().map_or(0, |r| r.sealing),
                rows.iter()
                    .map(|r| format!("{:.2}", r.pick_regret))
                    .collect::<Vec<_>>()
                    .join(" / ")
            ));
            if study.candidates {
                let first = all_candidates.is_empty();
                all_candidates.extend(candidates_csv(&c, &views, first));
                camera.extend(c.patches.iter().flat_map(|v| v.to_le_bytes()));
                dataset.extend(c.dataset_patches.iter().flat_map(|v| v.to_le_bytes()));
            }
            by_object.add(&c, &views, f_n as f32);
            scores.extend(rows);
        }
    }
    let table = markdown(&summarize(&scores));
    let objects = match &trained {
        Ok(_) => format!(
            "**Objects.** By mesh SHA-256 against the model's dataset (`_meshes.json`), the scenes' \
             objects are: {}. Rows on seen objects read higher than a user's unknown objects would.",
            kinds.iter().map(|(k, n)| format!("{k} in {n} scenes")).collect::<Vec<_>>().join(", ")
        ),
        Err(why) => format!("**Objects seen or not: unknown** ({why})."),
    };
    let note = super::note::run_note(
        &study.model.display().to_string(),
        mixed.as_ref().unwrap_or(&network),
        trained.as_ref().ok(),
    ) + " "
        + &objects;
    let robust = study.robust_offset_mm > 0.0;
    let labels = if robust {
        format!(
            "the robust label on the true scene: the metric's mean over the candidate and four points {} mm from it on the diagonals (neighbours and table included; the `scenes-mix` preset's training label)",
            study.robust_offset_mm
        )
    } else {
        "the metric on the true scene (neighbours and table included)".to_string()
    };
    let oracles = match study.oracles_mm {
        None => String::new(),
        Some(mm) => {
            let robust = if mm > 0.0 {
                format!(
                    " `oracle-robust-{mm}mm` scores by the robust label at {mm} mm (the mean over the centre and four points {mm} mm from it): a scorer that knows the true scene but not where within {mm} mm the cup lands. A scorer of camera patches, which cannot see sub-millimetre detail, should not be expected above it."
                )
            } else {
                String::new()
            };
            format!(
                " *Oracle rows* are references, not planners: `oracle` scores each candidate by its true label at its centre (its sealed Spearman and top-10 against that label are 1; its pick regret is what the planner's smoothing costs).{robust}"
            )
        }
    };
    let text = format!(
        "# Ranking the planner's candidates\n\nModel `{}`; scenes of `{}` (the first view of each, as a picking episode's first attempt sees it: {per_level} per level); candidates drawn and cropped by CNNB-CL's planner, each labelled by {labels}. Mean over scenes; `top-10` tie-aware; `regret@1` the label of the best-scored candidate minus the scene's best; `pick` the grasp the planner selects (smoothed scores, first strategy); confident leak: predicted < 1 N, labelled > 5 N. The *dataset-style* columns score the same candidates, with the same labels, on patches rendered as the dataset generator renders them (Algorithm 1 on the true scene, the generator's noise): the difference to the first columns is what the camera costs the scorer. *First attempt lifts*: the selected grasp executed as the episode's first attempt would be (same wrist rotation, support and lift rules, `docs/picking.md`); it depends on more than the label (support, the lift's load at the object's centre of mass), so a better ranking of the label need not raise it.{oracles}\n\n{note}\n\n{table}\n## By object\n\nEvery scene's sealing candidates pooled per object (the mesh each candidate's centre line meets first on the true scene; candidates on the table left out): each scorer's sealed Spearman over them, and the first scorer's mean score minus the mean label (negative: it rates the object's grasps better than they are). The table above averages each scene's Spearman over its mix of objects; this says which objects the ranking loses on. *Partial seals*: sealing candidates that seal in only some octagon rotations.\n\n{}",
        study.model.display(),
        bench.dir.display(),
        by_object.markdown(),
    );
    let dir = bench.dir.join(if robust { "ranking-robust" } else { "ranking" });
    std::fs::create_dir_all(&dir).map_err(|e| EvalError::io(&dir, e))?;
    let write = |name: &str, body: &[u8]| crate::write_file(&dir.join(name), body);
    write("scenes.csv", &csv(&scores))?;
    if study.candidates {
        write("candidates.csv", &all_candidates)?;
        write("camera.f32", &camera)?;
        write("dataset.f32", &dataset)?;
    }
    write("index.md", text.as_bytes())?;
    Ok(table)
}
