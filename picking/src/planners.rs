//! The planners the benchmark compares, all driven through `suction_plan::plan` (the same
//! sampling, cropping, smoothing and top-k path `suction plan` runs); they differ in the
//! scorer, the strategy list and whether the lift uses force–torque feedback.

use crate::field::SceneField;
use parry3d_f64::glamx::DVec3;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use suction_grasp::baseline::{Observation, plane_fit_quality};
use suction_grasp::patch::PATCH_LEN;
use suction_grasp::{MetricConfig, Radius, evaluate};
use suction_plan::PlanError;
use suction_plan::candidates::Candidate;
use suction_plan::config::CHECK_BELOW_N;
use suction_plan::load::LoadCheck;
use suction_plan::preprocess::Preprocessed;
use suction_plan::score::{PatchMetric, PlaneFit, RandomScorer, Scorer};
use suction_plan::{PlanConfig, Strategy};

/// A planner of Table 4 (and the baselines and ceiling around it).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum PlannerKind {
    /// A uniformly random candidate: the floor.
    Random,
    /// The highest candidate point.
    Highest,
    /// Pickit-like: on the highest object, the point nearest its centroid whose local plane
    /// is within 20° of horizontal.
    Pickit,
    /// The plane-fit baseline scorer.
    PlaneFit,
    /// The metric on the observed patch.
    PatchMetric,
    /// The trained CNN, one fixed strategy (nearest-centre), full lift speed.
    CnnNoFeedback,
    /// CNNB-CL: the CNN with strategy switching on failure and Eq. 4 speed scaling.
    CnnbCl,
    /// CNNB-CL that first picks the top-10 grasp its seal head is surest of
    /// ([`Strategy::Surest`]), then the paper's three strategies on failure.
    CnnbClSurest,
    /// [`PlannerKind::CnnbClSurest`] choosing only among the top-10 grasps the analytic metric
    /// on their observed patch scores below [`CHECK_BELOW_N`] ([`PlanConfig::check_below_n`]).
    CnnbClChecked,
    /// CNNB-CL with the load check ([`PlanConfig::load_check`]): the top-10 grasps are those
    /// whose lift the cup's lip holds by an estimate of each object's mass and centre of mass
    /// from its points, where any do.
    CnnbClLoad,
    /// The true label (the metric on the true scene, averaged over the cup's rotations) at
    /// each candidate: a perfect grasp-quality network.
    Oracle,
    /// The execution ceiling: the oracle's candidates in its order, each executed on a copy of
    /// the true scene at the wrist's actual rotation, the first that succeeds taken. What any
    /// planner could reach with these candidates in this simulator.
    Ceiling,
}

impl PlannerKind {
    /// Every planner, in report order.
    pub const ALL: [PlannerKind; 12] = [
        PlannerKind::Random,
        PlannerKind::Highest,
        PlannerKind::Pickit,
        PlannerKind::PlaneFit,
        PlannerKind::PatchMetric,
        PlannerKind::CnnNoFeedback,
        PlannerKind::CnnbCl,
        PlannerKind::CnnbClSurest,
        PlannerKind::CnnbClChecked,
        PlannerKind::CnnbClLoad,
        PlannerKind::Oracle,
        PlannerKind::Ceiling,
    ];

    /// The command-line and report name.
    pub fn name(self) -> &'static str {
        match self {
            PlannerKind::Random => "random",
            PlannerKind::Highest => "highest",
            PlannerKind::Pickit => "pickit",
            PlannerKind::PlaneFit => "plane-fit",
            PlannerKind::PatchMetric => "patch-metric",
            PlannerKind::CnnNoFeedback => "cnn-no-feedback",
            PlannerKind::CnnbCl => "cnnb-cl",
            PlannerKind::CnnbClSurest => "cnnb-cl-surest",
            PlannerKind::CnnbClChecked => "cnnb-cl-checked",
            PlannerKind::CnnbClLoad => "cnnb-cl-load",
            PlannerKind::Oracle => "oracle",
            PlannerKind::Ceiling => "ceiling",
        }
    }

    /// The planner of a name.
    pub fn parse(s: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|p| p.name() == s)
    }

    /// Whether it needs the trained model.
    pub fn needs_model(self) -> bool {
        matches!(
            self,
            PlannerKind::CnnNoFeedback
                | PlannerKind::CnnbCl
                | PlannerKind::CnnbClSurest
                | PlannerKind::CnnbClChecked
                | PlannerKind::CnnbClLoad
        )
    }

    /// Whether its scores are predicted grasp quality (N), so that "every candidate predicted
    /// unsealed" means something: not for random, highest and Pickit-like.
    pub fn predicts_quality(self) -> bool {
        !matches!(self, PlannerKind::Random | PlannerKind::Highest | PlannerKind::Pickit)
    }

    /// Whether the lift speed follows the F/T reading (Eq. 4) and failures switch strategy.
    pub fn feedback(self) -> bool {
        matches!(
            self,
            PlannerKind::CnnbCl
                | PlannerKind::CnnbClSurest
                | PlannerKind::CnnbClChecked
                | PlannerKind::CnnbClLoad
                | PlannerKind::Ceiling
        )
    }

    /// Its planner settings, from the common ones: strategies, and no smoothing for the
    /// geometric rules (smoothing a height or a distance would blur the rule itself).
    pub fn plan_config(self, base: &PlanConfig) -> PlanConfig {
        let mut cfg = base.clone();
        cfg.strategies = match self {
            PlannerKind::CnnbCl | PlannerKind::CnnbClLoad => Strategy::ORDER.to_vec(),
            PlannerKind::CnnbClSurest | PlannerKind::CnnbClChecked => {
                [Strategy::Surest].into_iter().chain(Strategy::ORDER).collect()
            }
            PlannerKind::CnnNoFeedback => vec![Strategy::ORDER[0]],
            _ => vec![Strategy::Highest],
        };
        if self == PlannerKind::CnnbClChecked {
            cfg.check_below_n = Some(CHECK_BELOW_N);
        }
        if self == PlannerKind::CnnbClLoad && cfg.load_check.is_none() {
            cfg.load_check = Some(LoadCheck::default());
        }
        if matches!(
            self,
            PlannerKind::Highest | PlannerKind::Pickit | PlannerKind::Oracle | PlannerKind::Ceiling
        ) {
            cfg.smoothing_radius_mm = Some(0.0);
        }
        // The ceiling stops only when every candidate is truly unsealed: ranked after those,
        // the spots where it failed would end an episode that another rotation still clears.
        if self == PlannerKind::Ceiling {
            cfg.failed_rank_last = false;
        }
        // The oracle's and the ceiling's grasps are the candidates whose true label they know:
        // moved, they would execute a grasp nobody labelled.
        if matches!(self, PlannerKind::Oracle | PlannerKind::Ceiling) {
            cfg.refine_crest_mm = 0.0;
        }
        cfg
    }
}

/// Builds the scorer of a planner; `model` makes the trained network's (the torch-linked
/// binary passes it), `field` is the true scene for the oracle.
pub fn scorer<'a>(
    kind: PlannerKind,
    cfg: &PlanConfig,
    metric: &MetricConfig,
    seed: u64,
    field: &'a SceneField<'a>,
    model: Option<&'a mut dyn Scorer>,
) -> Result<Box<dyn Scorer + 'a>, PlanError> {
    Ok(match kind {
        PlannerKind::Random => Box::new(RandomScorer::new(seed, cfg.f_n)),
        PlannerKind::Highest => Box::new(HighestPoint),
        PlannerKind::Pickit => Box::new(PickitLike::new(cfg.f_n)),
        PlannerKind::PlaneFit => Box::new(PlaneFit { f_n: cfg.f_n }),
        PlannerKind::PatchMetric => Box::new(PatchMetric { metric: metric.clone() }),
        PlannerKind::Oracle | PlannerKind::Ceiling => Box::new(Oracle::new(field, metric, None)),
        PlannerKind::CnnNoFeedback
        | PlannerKind::CnnbCl
        | PlannerKind::CnnbClSurest
        | PlannerKind::CnnbClChecked
        | PlannerKind::CnnbClLoad => match model {
            Some(m) => Box::new(Borrowed(m)),
            None => {
                return Err(PlanError::Scorer {
                    scorer: kind.name().into(),
                    problem: "needs a trained model (--model RUN)".into(),
                });
            }
        },
    })
}

struct Borrowed<'a>(&'a mut dyn Scorer);

impl Scorer for Borrowed<'_> {
    fn name(&self) -> String {
        self.0.name()
    }
    fn prepare(&mut self, pre: &Preprocessed, candidates: &[Candidate]) {
        self.0.prepare(pre, candidates)
    }
    fn score(&mut self, p: &[f32], r: Radius, t: &[f32]) -> Result<Vec<f32>, PlanError> {
        self.0.score(p, r, t)
    }
    fn score_with_seal(
        &mut self,
        p: &[f32],
        r: Radius,
        t: &[f32],
    ) -> Result<(Vec<f32>, Option<Vec<f32>>), PlanError> {
        self.0.score_with_seal(p, r, t)
    }
}

/// Lower is higher: the score is minus the candidate's height (mm), which the patch carries
/// as the table's height relative to its centre.
pub struct HighestPoint;

impl Scorer for HighestPoint {
    fn name(&self) -> String {
        "highest".into()
    }
    fn score(&mut self, _: &[f32], _: Radius, table_mm: &[f32]) -> Result<Vec<f32>, PlanError> {
        Ok(table_mm.to_vec())
    }
}

/// Pickit-like: objects by height (highest first), then distance to the object's centroid
/// (mm); a candidate whose patch plane tilts more than [`PickitLike::MAX_TILT_DEG`] ranks
/// after every flat one.
pub struct PickitLike {
    f_n: f64,
    key: Vec<f32>,
    next: usize,
}

impl PickitLike {
    /// The steepest local plane it accepts (degrees).
    pub const MAX_TILT_DEG: f64 = 20.0;

    /// A Pickit-like scorer (`f_n`: the metric's normal force, for the plane fit).
    pub fn new(f_n: f64) -> Self {
        Self { f_n, key: Vec::new(), next: 0 }
    }
}

impl Scorer for PickitLike {
    fn name(&self) -> String {
        "pickit".into()
    }
    fn prepare(&mut self, pre: &Preprocessed, candidates: &[Candidate]) {
        let mut by_height: Vec<usize> = (0..pre.clusters.len()).collect();
        by_height.sort_by(|&a, &b| pre.clusters[b].top_z.total_cmp(&pre.clusters[a].top_z));
        let mut rank = vec![0usize; pre.clusters.len()];
        for (r, &c) in by_height.iter().enumerate() {
            rank[c] = r;
        }
        self.key = candidates
            .iter()
            .map(|c| {
                let centroid = pre.clusters[c.cluster].centroid;
                let d = (c.position - centroid).truncate().length() * 1000.0;
                (rank[c.cluster] as f64 * 1000.0 + d) as f32
            })
            .collect();
        self.next = 0;
    }
    fn score(
        &mut self,
        patches: &[f32],
        radius: Radius,
        table_mm: &[f32],
    ) -> Result<Vec<f32>, PlanError> {
        // plane_fit_quality = 2 F_N sin(α/2) for a clean plane of tilt α.
        let limit = 2.0 * self.f_n * (Self::MAX_TILT_DEG.to_radians() / 2.0).sin();
        let out = patches
            .chunks_exact(PATCH_LEN)
            .zip(table_mm)
            .map(|(patch, &t)| {
                let q = plane_fit_quality(&Observation { patch, radius, table_mm: t }, self.f_n);
                let key = self.key.get(self.next).copied().unwrap_or(f32::MAX);
                self.next += 1;
                if q <= limit { key } else { key + 1.0e6 }
            })
            .collect();
        Ok(out)
    }
}

/// The true label (the metric on the true scene, every rotation) at each candidate's centre,
/// or, made with a robust offset, the robust label there
/// (`suction_scene::examples::robust_label`: the mean over the centre and four points that far
/// away) — a scorer that knows the true scene but not where within that distance the cup lands.
pub struct Oracle<'a> {
    field: &'a SceneField<'a>,
    metric: MetricConfig,
    /// `(offset m, lift acceleration m/s²)` of the robust label.
    robust: Option<(f64, f64)>,
    at: Vec<DVec3>,
    next: usize,
}

impl<'a> Oracle<'a> {
    /// The oracle on `field`; `robust = Some((offset_m, lift_accel))` scores the robust label.
    pub fn new(
        field: &'a SceneField<'a>,
        metric: &MetricConfig,
        robust: Option<(f64, f64)>,
    ) -> Self {
        Oracle { field, metric: metric.clone(), robust, at: Vec::new(), next: 0 }
    }

    fn label(&self, p: &DVec3, radius: Radius) -> f32 {
        true_label(self.field, p.truncate(), radius, &self.metric, self.robust).0
    }
}

/// The label of a grasp at `xy` on the true scene, `(quality, sealed fraction)`: the metric's
/// (every rotation; `F_N` and 0 where the cup seals nothing), or with `robust = Some((offset m,
/// lift acceleration m/s²))` the robust label (`suction_scene::examples::robust_label`).
pub(crate) fn true_label(
    field: &SceneField<'_>,
    xy: suction_grasp::math::Vec2,
    radius: Radius,
    metric: &MetricConfig,
    robust: Option<(f64, f64)>,
) -> (f32, f32) {
    match robust {
        None => evaluate(field, xy, radius, metric)
            .map_or((metric.normal_force() as f32, 0.0), |e| {
                (e.quality as f32, e.sealed_fraction as f32)
            }),
        Some((offset, accel)) => {
            use suction_scene::examples::{label, robust_label};
            let centre = label(field, xy, radius, metric, accel);
            let (q, s) = robust_label(field, xy, &centre, offset, radius, metric, accel);
            (q as f32, s as f32)
        }
    }
}

impl Scorer for Oracle<'_> {
    fn name(&self) -> String {
        match self.robust {
            None => "oracle".into(),
            Some((offset, _)) => format!("oracle-robust-{}mm", offset * 1000.0),
        }
    }
    fn prepare(&mut self, _: &Preprocessed, candidates: &[Candidate]) {
        self.at = candidates.iter().map(|c| c.position).collect();
        self.next = 0;
    }
    fn score(&mut self, patches: &[f32], radius: Radius, _: &[f32]) -> Result<Vec<f32>, PlanError> {
        let n = patches.len() / PATCH_LEN;
        let end = (self.next + n).min(self.at.len());
        let q: Vec<f32> =
            self.at[self.next..end].par_iter().map(|p| self.label(p, radius)).collect();
        self.next = end;
        Ok(q)
    }
}

/// The seeded rotation index the gripper has at an attempt (its wrist angle is not planned).
pub fn rotation_at(seed: u64, attempt: u64, rotations: u32) -> u32 {
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x0C7A_6011 ^ attempt.wrapping_mul(0x9E37_79B9));
    rng.random_range(0..rotations.max(1))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_load_planner_is_cnnb_cl_with_the_load_check() {
        let base = PlanConfig::default();
        let plain = PlannerKind::CnnbCl.plan_config(&base);
        let load = PlannerKind::CnnbClLoad.plan_config(&base);
        assert_eq!(plain.load_check, None);
        assert_eq!(load.load_check, Some(LoadCheck::default()));
        assert_eq!(PlanConfig { load_check: None, ..load }, plain);
        assert!(PlannerKind::CnnbClLoad.feedback() && PlannerKind::CnnbClLoad.needs_model());
        // A check set in the benchmark's own planner settings is kept.
        let dense = LoadCheck { density_kg_m3: 800.0, ..LoadCheck::default() };
        let base = PlanConfig { load_check: Some(dense), ..base };
        assert_eq!(PlannerKind::CnnbClLoad.plan_config(&base).load_check, Some(dense));
    }

    #[test]
    fn every_planner_but_the_ceiling_ranks_the_spots_where_it_failed_last() {
        for kind in PlannerKind::ALL {
            let cfg = kind.plan_config(&PlanConfig::default());
            assert_eq!(cfg.failed_rank_last, kind != PlannerKind::Ceiling, "{}", kind.name());
        }
    }

    #[test]
    fn every_planner_but_the_label_oracles_refines_its_grasp_onto_the_crest() {
        for kind in PlannerKind::ALL {
            let cfg = kind.plan_config(&PlanConfig::default());
            let knows_labels = matches!(kind, PlannerKind::Oracle | PlannerKind::Ceiling);
            let want = if knows_labels { 0.0 } else { suction_plan::config::REFINE_CREST_MM };
            assert_eq!(cfg.refine_crest_mm, want, "{}", kind.name());
        }
    }
}
