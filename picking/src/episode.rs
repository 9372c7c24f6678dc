//! One episode: plan → execute on the true scene until it is clear, `2 N` attempts pass, or
//! five fail in a row. Every draw derives from the episode's seed and the attempt number.

use crate::PickError;
use crate::execute::{ExecConfig, Failure, execute, position_offset};
use crate::field::{SceneField, TrueObject};
use crate::planners::{PlannerKind, rotation_at, scorer};
use parry3d_f64::glamx::DVec3;
use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, HashMap};
use suction_grasp::math::Vec2;
use suction_plan::refine::{CrestFit, to_crest};
use suction_plan::score::Scorer;
use suction_plan::{FeedbackState, Outcome, PlanConfig, Planned, Scored, plan};
use suction_scene::physics::{Body, Physics, PhysicsConfig, collision_shape};
use suction_scene::{Camera, LoadedScene, RenderConfig, SceneFile, render};

/// Everything an episode depends on besides the scene and the planner.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct EpisodeConfig {
    /// The planner's settings (before [`PlannerKind::plan_config`]).
    pub plan: PlanConfig,
    /// The execution model.
    pub exec: ExecConfig,
    /// The sensor.
    pub render: RenderConfig,
    /// Camera height over the table (m).
    pub camera_height_m: f64,
    /// Re-settling after each pick.
    pub physics: PhysicsConfig,
    /// Attempts allowed per object in the scene.
    pub attempts_per_object: usize,
    /// Failures in a row that end the episode.
    pub max_failure_streak: usize,
    /// A planner that predicts quality stops instead of trying a grasp it predicts at or above
    /// this share of `F_N` (every candidate predicted unsealed), unless `give_up_share_of`
    /// gives it its own.
    pub give_up_share: f64,
    /// A `give_up_share` of a planner's own, by its name as `--planners` spells it: a stop rule
    /// suits a planner by how its scores read (a calibrated CNN seldom predicts `F_N`; the
    /// patch metric's observed-patch score often lifts past `F_N / 2`; `docs/picking.md`).
    /// Planners it does not name use `give_up_share`. The default names every CNN planner, at
    /// [`MODEL_GIVE_UP_SHARE`]; an empty table gives every planner `give_up_share`.
    pub give_up_share_of: BTreeMap<String, f64>,
}

/// The default stop share of the CNN planners (those that need a model): half of `F_N`, 17.5 N,
/// at best even odds that the cup seals at the wrist's rotation. A planner scoring with a
/// calibrated regression model seldom predicts 98 % of `F_N`, so under the others' 0.98 it
/// goes on trying grasps it predicts to leak (`docs/picking.md`, "Episodes and planners").
pub const MODEL_GIVE_UP_SHARE: f64 = 0.5;

impl Default for EpisodeConfig {
    fn default() -> Self {
        Self {
            plan: PlanConfig::default(),
            exec: ExecConfig::default(),
            render: RenderConfig::default(),
            camera_height_m: 1.0,
            physics: PhysicsConfig::default(),
            attempts_per_object: 2,
            max_failure_streak: 5,
            give_up_share: 0.98,
            give_up_share_of: PlannerKind::ALL
                .iter()
                .filter(|p| p.needs_model())
                .map(|p| (p.name().to_string(), MODEL_GIVE_UP_SHARE))
                .collect(),
        }
    }
}

impl EpisodeConfig {
    /// The `give_up_share` that `kind` plays under.
    pub fn give_up_share_for(&self, kind: PlannerKind) -> f64 {
        self.give_up_share_of.get(kind.name()).copied().unwrap_or(self.give_up_share)
    }

    /// The first setting a benchmark cannot run with, in words.
    pub fn problem(&self) -> Option<String> {
        let shares = std::iter::once(("give_up_share".to_string(), self.give_up_share)).chain(
            self.give_up_share_of.iter().map(|(k, &v)| (format!("give_up_share_of.{k}"), v)),
        );
        for (name, share) in shares {
            if !(share > 0.0 && share <= 1.0) {
                return Some(format!("{name} = {share}: a share of F_N, in (0, 1]"));
            }
        }
        let e = self.exec.position_error_mm;
        if !(e.is_finite() && (0.0..=50.0).contains(&e)) {
            return Some(format!(
                "exec.position_error_mm = {e}: a standard deviation in mm, 0 to 50"
            ));
        }
        self.give_up_share_of.keys().find(|k| PlannerKind::parse(k).is_none()).map(|k| {
            let names: Vec<&str> = PlannerKind::ALL.iter().map(|p| p.name()).collect();
            format!("give_up_share_of: no planner {k:?} (planners: {})", names.join(", "))
        })
    }
}

/// One attempt.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Attempt {
    /// The strategy the plan used.
    pub strategy: String,
    /// Where the grasp was (world, m).
    pub position: [f64; 3],
    /// The object it landed on (scene index).
    pub object: Option<usize>,
    /// Whether it lifted the object.
    pub success: bool,
    /// Why not.
    pub failure: Option<Failure>,
    /// Predicted quality (N).
    pub predicted: f32,
    /// True quality at the executed rotation (N).
    pub quality_true: f64,
    /// Lift speed share (Eq. 4).
    pub speed_scale: f64,
    /// Planning time (ms).
    pub plan_ms: f64,
}

/// Why an episode ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Stop {
    /// Every object was picked.
    Cleared,
    /// `attempts_per_object × N` attempts.
    AttemptLimit,
    /// `max_failure_streak` failures in a row.
    FailureStreak,
    /// The planner found no candidate, or the camera no object above the table (nothing it
    /// could see).
    NoCandidates,
    /// The planner's own best prediction says no grasp left seals (a quality planner only).
    NothingGraspable,
}

/// A finished episode.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EpisodeRecord {
    /// Clutter level.
    pub level: u8,
    /// The planner.
    pub planner: PlannerKind,
    /// Episode number within its (level, planner) cell.
    pub episode: u64,
    /// The scene's seed.
    pub scene_seed: u64,
    /// Objects at the start.
    pub objects: usize,
    /// Objects picked.
    pub picked: usize,
    /// Every attempt, in order.
    pub attempts: Vec<Attempt>,
    /// Why it ended.
    pub stop: Stop,
}

/// Collision shapes by mesh name, computed once per process (V-HACD is the slow part).
#[derive(Default)]
pub struct ShapeCache(HashMap<String, rapier3d_f64::prelude::SharedShape>);

impl ShapeCache {
    fn bodies<'a>(&'a mut self, scene: &LoadedScene, cfg: &PhysicsConfig) -> Vec<Body<'a>> {
        for o in &scene.objects {
            self.0
                .entry(o.model.mesh.name.clone())
                .or_insert_with(|| collision_shape(&o.model, cfg));
        }
        scene
            .objects
            .iter()
            .map(|o| Body { shape: &self.0[&o.model.mesh.name], pose: o.pose, mass_kg: o.mass_kg })
            .collect()
    }
}

/// What the episode produced besides its record: the first plan, for the report's picture.
pub struct EpisodeOutput {
    /// The record.
    pub record: EpisodeRecord,
    /// The first attempt's plan.
    pub first_plan: Option<Planned>,
}

/// Runs one episode of `planner` on `scene`. `model` is the trained network for the CNN
/// planners.
pub fn run_episode(
    scene: &SceneFile,
    episode: u64,
    kind: PlannerKind,
    mut model: Option<&mut dyn Scorer>,
    shapes: &mut ShapeCache,
    cfg: &EpisodeConfig,
) -> Result<EpisodeOutput, PickError> {
    let (mut loaded, mut physics) = settled(scene, shapes, cfg)?;
    let n = loaded.objects.len();
    let mut ids: Vec<usize> = (0..n).collect();
    let plan_cfg = kind.plan_config(&PlanConfig { seed: scene.seed ^ episode, ..cfg.plan.clone() });
    let camera = Camera::overhead(cfg.camera_height_m);
    // The crest refinement of the episode's plan config, which the ceiling's own plan leaves off.
    let crest_fit = cfg.plan.crest_fit();
    let mut state = FeedbackState::new(plan_cfg.strategies.clone());
    let mut attempts = Vec::new();
    let mut streak = 0;
    let mut first_plan = None;
    let stop = loop {
        if loaded.objects.is_empty() {
            break Stop::Cleared;
        }
        if attempts.len() >= cfg.attempts_per_object * n {
            break Stop::AttemptLimit;
        }
        if streak >= cfg.max_failure_streak {
            break Stop::FailureStreak;
        }
        let a = attempts.len() as u64;
        let render_cfg = RenderConfig { seed: render_seed(cfg, scene, episode, a), ..cfg.render };
        let rendered = render(&loaded, &camera, &render_cfg)?;
        let objects: Vec<TrueObject> = loaded
            .objects
            .iter()
            .zip(&ids)
            .map(|(o, &k)| TrueObject::new(k, &o.model, o.pose, o.mass_kg))
            .collect();
        let field = SceneField { objects, table: loaded.table };
        let (planned, position, predicted, trial) = {
            let reborrow: Option<&mut dyn Scorer> = match model.as_mut() {
                Some(m) => Some(&mut **m),
                None => None,
            };
            let mut s = scorer(
                kind,
                &plan_cfg,
                &cfg.exec.metric,
                scene.seed ^ episode ^ a,
                &field,
                reborrow,
            )?;
            let planned = match plan(
                &rendered.cloud,
                Some(&camera.pose),
                s.as_mut(),
                &mut state,
                &plan_cfg,
            ) {
                Ok(p) => p,
                Err(suction_plan::PlanError::NoCandidates { .. }) => break Stop::NoCandidates,
                // What is left shows too few points to be an object (a thin part seen edge-on,
                // an object pushed behind another): the camera sees nothing to grasp either.
                Err(suction_plan::PlanError::Sensor(suction_plan::SensorError::NoObjects {
                    ..
                })) => break Stop::NoCandidates,
                Err(e) => return Err(e.into()),
            };
            let rotation = rotation_at(scene.seed ^ episode, a, cfg.exec.metric.rotations);
            // Where the robot lands: the aimed centre, off by its positioning error.
            let off = position_offset(cfg.exec.position_error_mm, scene.seed ^ episode, a);
            let support = |k: usize| physics.support_points(k);
            // The ceiling executes the oracle's candidates in its order on the true scene and
            // takes the first that succeeds.
            // Each also at its crest, where the other planners may aim (rule 8).
            let crest = crest_fit.map(|fit| (&planned.pre.scene[..], fit));
            let ceiling = (kind == PlannerKind::Ceiling)
                .then(|| {
                    first_success(
                        &planned.scored,
                        crest,
                        &field,
                        &support,
                        rotation,
                        off,
                        &cfg.exec,
                    )
                })
                .flatten();
            // A classifier predicts a level, not newtons: it never gives up.
            let in_newtons = kind.predicts_quality() && !s.name().contains("classifier");
            if ceiling.is_none()
                && in_newtons
                && f64::from(planned.plan.selected.quality)
                    >= cfg.give_up_share_for(kind) * plan_cfg.f_n
            {
                break Stop::NothingGraspable;
            }
            let (position, predicted, trial) = match ceiling {
                Some((i, at, trial)) => (at.to_array(), planned.scored.quality[i], trial),
                None => {
                    let sel = &planned.plan.selected;
                    let p = sel.position_world;
                    let xy = Vec2::new(p[0], p[1]) + off;
                    let trial = execute(&field, &support, xy, rotation, kind.feedback(), &cfg.exec);
                    (p, sel.quality, trial)
                }
            };
            (planned, position, predicted, trial)
        };
        attempts.push(Attempt {
            strategy: planned.plan.strategy.name().into(),
            position,
            object: trial.object,
            success: trial.success(),
            failure: trial.failure.clone(),
            predicted,
            quality_true: trial.quality_true,
            speed_scale: trial.speed_scale,
            plan_ms: planned.plan.timings_ms.total,
        });
        if first_plan.is_none() {
            first_plan = Some(planned);
        }
        state.record_at(
            if trial.success() { Outcome::Success } else { Outcome::Failed },
            Some(position),
        );
        if trial.success() {
            streak = 0;
            let k = trial.object.expect("a success has an object");
            let pos = ids.iter().position(|&i| i == k).expect("picked object is present");
            ids.remove(pos);
            loaded.objects.remove(pos);
            physics.remove(k);
            resettle(&mut physics, &mut loaded, &ids);
        } else {
            streak += 1;
        }
    };
    let picked = n - loaded.objects.len();
    Ok(EpisodeOutput {
        record: EpisodeRecord {
            level: scene.level,
            planner: kind,
            episode,
            scene_seed: scene.seed,
            objects: n,
            picked,
            attempts,
            stop,
        },
        first_plan,
    })
}

/// The ceiling's choice: the first of `scored`'s candidates, in order of their (oracle)
/// quality, that succeeds when executed at `rotation` with force–torque feedback and the
/// attempt's positioning error `offset` (the same robot, wherever it aims), with where it was
/// aimed and its trial; `None` when none does. With `crest` (the cloud's points and the fit of
/// [`suction_plan::PlanConfig::refine_crest_mm`]) a candidate whose centre fails is tried
/// again where the crest refinement would move it, so the ceiling bounds the planners that
/// refine too.
pub fn first_success(
    scored: &Scored,
    crest: Option<(&[DVec3], CrestFit)>,
    field: &SceneField<'_>,
    support: &dyn Fn(usize) -> Vec<Vec2>,
    rotation: u32,
    offset: Vec2,
    exec: &ExecConfig,
) -> Option<(usize, DVec3, crate::Trial)> {
    let mut order: Vec<usize> = (0..scored.candidates.len()).collect();
    order.sort_by(|&a, &b| scored.quality[a].total_cmp(&scored.quality[b]).then(a.cmp(&b)));
    let attempt = |p: DVec3| {
        let trial = execute(field, support, Vec2::new(p.x, p.y) + offset, rotation, true, exec);
        trial.success().then_some((p, trial))
    };
    order.into_iter().find_map(|i| {
        let p = scored.candidates[i].position;
        attempt(p)
            .or_else(|| {
                let (points, fit) = crest?;
                to_crest(points, p, &fit).and_then(attempt)
            })
            .map(|(at, trial)| (i, at, trial))
    })
}

/// The scene loaded and settled on the table, with its physics (object `k` of the scene is
/// body `k`). Settling also finds the contacts the support rule reads.
pub(crate) fn settled(
    scene: &SceneFile,
    shapes: &mut ShapeCache,
    cfg: &EpisodeConfig,
) -> Result<(LoadedScene, Physics), PickError> {
    let mut loaded = scene.load(None)?;
    let ids: Vec<usize> = (0..loaded.objects.len()).collect();
    let mut physics =
        Physics::new(loaded.table, &shapes.bodies(&loaded, &cfg.physics), &cfg.physics);
    resettle(&mut physics, &mut loaded, &ids);
    Ok((loaded, physics))
}

/// The sensor noise's seed at attempt `a` of an episode.
pub(crate) fn render_seed(cfg: &EpisodeConfig, scene: &SceneFile, episode: u64, a: u64) -> u64 {
    cfg.render.seed ^ scene.seed ^ (episode << 32) ^ (a << 16)
}

/// Lets the physics settle and copies the poses back into the scene the camera renders.
fn resettle(physics: &mut Physics, loaded: &mut LoadedScene, ids: &[usize]) {
    physics.settle();
    for (o, &k) in loaded.objects.iter_mut().zip(ids) {
        if let Some(p) = physics.pose(k) {
            o.pose = p;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_planner_named_in_give_up_share_of_plays_under_its_own_share() {
        let cfg: EpisodeConfig = toml::from_str("[give_up_share_of]\ncnnb-cl = 0.6\n").unwrap();
        assert_eq!(cfg.give_up_share_for(PlannerKind::CnnbCl), 0.6);
        // The file's table replaces the default's: the other CNN planners take give_up_share.
        assert_eq!(cfg.give_up_share_for(PlannerKind::CnnbClLoad), 0.98);
        assert_eq!(cfg.give_up_share_for(PlannerKind::PatchMetric), 0.98);
        assert_eq!(cfg.problem(), None);
        let uniform: EpisodeConfig = toml::from_str("[give_up_share_of]\n").unwrap();
        assert!(PlannerKind::ALL.iter().all(|&p| uniform.give_up_share_for(p) == 0.98));
    }

    #[test]
    fn by_default_the_cnn_planners_stop_at_even_odds_and_the_others_at_98_percent() {
        let cfg = EpisodeConfig::default();
        for p in PlannerKind::ALL {
            let want = if p.needs_model() { MODEL_GIVE_UP_SHARE } else { 0.98 };
            assert_eq!(cfg.give_up_share_for(p), want, "{}", p.name());
        }
        // The settings file states the table, and reads back as the same settings.
        let text = toml::to_string(&cfg).unwrap();
        assert!(text.contains("[give_up_share_of]") && text.contains("cnnb-cl = 0.5"), "{text}");
        assert_eq!(toml::from_str::<EpisodeConfig>(&text).unwrap(), cfg);
        assert_eq!(toml::from_str::<EpisodeConfig>("").unwrap(), cfg);
    }

    #[test]
    fn an_unknown_planner_or_a_share_out_of_range_is_named() {
        let cfg: EpisodeConfig = toml::from_str("[give_up_share_of]\ncnnbcl = 0.5\n").unwrap();
        assert!(cfg.problem().unwrap().contains("no planner \"cnnbcl\""), "{:?}", cfg.problem());
        let cfg: EpisodeConfig = toml::from_str("[give_up_share_of]\ncnnb-cl = 1.5\n").unwrap();
        assert!(cfg.problem().unwrap().contains("give_up_share_of.cnnb-cl = 1.5"));
        let cfg = EpisodeConfig { give_up_share: 0.0, ..Default::default() };
        assert!(cfg.problem().unwrap().starts_with("give_up_share = 0"));
        let cfg: EpisodeConfig = toml::from_str("[exec]\nposition_error_mm = -1.0\n").unwrap();
        assert!(cfg.problem().unwrap().contains("position_error_mm = -1"), "{:?}", cfg.problem());
    }

    #[test]
    fn the_positioning_error_is_seeded_per_attempt_and_has_its_spread() {
        assert_eq!(position_offset(0.0, 7, 3), Vec2::ZERO, "0 aims exactly");
        assert_eq!(position_offset(1.0, 7, 3), position_offset(1.0, 7, 3));
        assert_ne!(position_offset(1.0, 7, 3), position_offset(1.0, 7, 4));
        assert_ne!(position_offset(1.0, 7, 3), position_offset(1.0, 8, 3));
        let n = 4000;
        let var: f64 =
            (0..n).map(|a| position_offset(2.0, 1, a).length_squared()).sum::<f64>() / n as f64;
        // x and y each of σ = 2 mm: a mean square of 2σ² = 8 mm².
        assert!((var * 1e6 - 8.0).abs() < 0.6, "mean square {} mm²", var * 1e6);
        // Unset, a config reads as before and writes no key.
        let cfg = EpisodeConfig::default();
        assert!(!toml::to_string(&cfg).unwrap().contains("position_error_mm"));
    }
}
