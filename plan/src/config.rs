//! The planner's settings, with the paper's values as defaults.

use crate::error::PlanError;
use crate::load::LoadCheck;
use serde::{Deserialize, Serialize};
use std::path::Path;
use suction_sensor::CropConfig;

/// How the grasp is chosen among the top k (step 2.10).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Strategy {
    /// The top-k candidate closest (in the top view) to its object's centroid: least torque.
    NearestCenter,
    /// The highest top-k candidate: least likely blocked by its neighbours.
    Highest,
    /// A random top-k candidate: breaks a loop of repeated failures on one spot.
    Random,
    /// The sure pick ([`crate::select::sure_order`]): among the top-k candidates scored within
    /// [`PlanConfig::sure_tolerance_n`] of the best, the one the scorer's seal head is surest
    /// of (the best-ranked one for a scorer without a seal head). Not one of the paper's: the
    /// network's seal probability is calibrated among good grasps but misses leaks it cannot
    /// see, and among equally good grasps the surest seal is the better bet (`docs/experiments.md`,
    /// "the sure pick"; the same rule as the metric `suction-train` reports).
    Surest,
}

impl Strategy {
    /// The paper's priority order.
    pub const ORDER: [Strategy; 3] = [Strategy::NearestCenter, Strategy::Highest, Strategy::Random];

    /// Every strategy: the paper's three, then [`Strategy::Surest`].
    pub const ALL: [Strategy; 4] =
        [Strategy::NearestCenter, Strategy::Highest, Strategy::Random, Strategy::Surest];

    /// The command-line name.
    pub fn name(self) -> &'static str {
        match self {
            Strategy::NearestCenter => "nearest-center",
            Strategy::Highest => "highest",
            Strategy::Random => "random",
            Strategy::Surest => "surest",
        }
    }
}

/// The sure pick's tolerance (N): candidates scored within this of the best are treated as
/// equally good, and [`Strategy::Surest`] executes the surest seal among them. Chosen in
/// the 2026-12-18 run on fresh sets of seeds 9, 7 and 8 and held to on sets made after it was fixed
/// (`docs/experiments.md`, "the sure pick"); the metric `suction-train` reports uses it too.
pub const SURE_PICK_TOLERANCE_N: f64 = 0.2;

/// The crest refinement's largest step (mm, [`PlanConfig::refine_crest_mm`]): under a patch
/// cell (4 mm), so that it corrects where within its cell the network's pick lands and never
/// moves it to a spot the network did not score; the one value measured in picking.
pub const REFINE_CREST_MM: f64 = 3.0;

/// The bar of the patch check ([`PlanConfig::check_below_n`]) the project measured (N): a
/// candidate whose observed patch the analytic metric scores at or above it is passed over.
/// Chosen in the 2026-12-18 run on fresh sets of seeds 9, 7 and 8 (of 2, 3, 5, 8 and 10 N) and held
/// to on seeds 10, 11 and 12 (`docs/experiments.md`, "the checked sure pick").
pub const CHECK_BELOW_N: f64 = 3.0;

/// Every setting of Algorithm 2.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PlanConfig {
    /// Cup radius (mm); the patch spans `[−r, r]²`.
    pub radius_mm: f64,
    /// Candidates to sample (2.2).
    pub candidates: usize,
    /// Seed of every random draw of one plan (RANSAC, sampling, the random strategy).
    pub seed: u64,
    /// Points within this distance of the table plane are table (mm).
    pub table_tolerance_mm: f64,
    /// With extrinsics: the table's height in the world frame (metres).
    pub table_z_m: f64,
    /// RANSAC inlier distance (mm).
    pub ransac_threshold_mm: f64,
    /// RANSAC hypotheses.
    pub ransac_iterations: usize,
    /// The table must hold at least this share of the points.
    pub table_min_fraction: f64,
    /// Voxel side for downsampling (mm); 0 keeps every point.
    pub voxel_mm: f64,
    /// Neighbour distance of Euclidean clustering (mm).
    pub cluster_tolerance_mm: f64,
    /// Clusters with fewer (downsampled) points are dropped.
    pub min_cluster_points: usize,
    /// Smoothing radius (mm, 2.8); `None`: half the cup radius; 0 disables.
    pub smoothing_radius_mm: Option<f64>,
    /// How many top candidates are reported and selected from (2.9).
    pub top_k: usize,
    /// Patches per scorer call.
    pub batch: usize,
    /// The metric's normal force F_N (N): the worst quality, the SuctionNet score's scale.
    pub f_n: f64,
    /// The strategies in priority order; a failure moves to the next.
    pub strategies: Vec<Strategy>,
    /// Not the paper's: when set, the analytic metric (the label's seal test and QP) runs on
    /// the observed patch of each top-k candidate, and the strategy chooses only among those
    /// it scores below this (N); among all of them when none passes. The network cannot see
    /// some leaks the analytic test on the same patch does (`docs/experiments.md`, "the checked
    /// sure pick", where 3 N was chosen); it costs about 0.05 ms of one core per candidate
    /// checked.
    pub check_below_n: Option<f64>,
    /// [`Strategy::Surest`] chooses among the top-k candidates whose (smoothed) score is
    /// within this of the best (N; [`SURE_PICK_TOLERANCE_N`]); `f_n` or more: the whole top k
    /// (every score is in `[0, F_N]`).
    pub sure_tolerance_n: f64,
    /// Whether each patch's heights are relative to the surface under the candidate (the
    /// median of the centre cells, [`crate::candidates::Cropper::crop_on_surface`]), as the
    /// generator's are relative to the true surface; `false`: relative to the one cloud point
    /// the candidate was drawn at, with that point's noise (the planner before the 2026-12-18 run).
    /// On the planner's candidates in 240 simulated scenes the network's sealed Spearman is
    /// 0.75 with it and about 0.58 without; simulated picking success was 2.8 points lower
    /// with it (`docs/picking.md`, "Ranking the planner's candidates").
    pub centre_on_surface: bool,
    /// Not the paper's: when set, each object's mass and centre of mass are estimated from its
    /// points ([`crate::load`]), and the top k is drawn first from the candidates predicted to
    /// seal (smoothed score below F_N / 2) whose lift stays within the cup's elastic limit
    /// (as without the check when none does). The
    /// label has no mass in it, so a scorer ranks grasps the cup seals on but cannot lift by.
    /// `[load_check]` in a config file; `suction plan --load-check`.
    pub load_check: Option<LoadCheck>,
    /// Not the paper's: the failure memory. Candidates within this distance (mm, 3-D) of a
    /// remembered failed grasp ([`crate::FeedbackState::failed_at`] and, by
    /// [`PlanConfig::forget_failures`], `failed_before`) rank after every other candidate
    /// predicted to seal, and the strategy chooses among the
    /// others while any is in the top k. `None`: the cup radius; 0 turns it off. The paper's
    /// strategies alone retry the same spot: the top k of a smoothed ranking lie within a few
    /// millimetres of each other (`docs/experiments.md`, "the failure memory").
    pub avoid_failed_mm: Option<f64>,
    /// With the failure memory on: candidates near a failure rank after every candidate away
    /// from the failures, predicted to seal or not, so that a planner whose only grasps
    /// predicted to seal lie where it just failed chooses elsewhere, and a stop rule on the
    /// chosen score ends the episode, instead of trying the same spot again (in the picking
    /// benchmark 3 of CNNB-CL's 18 such retries succeeded, and none of the patch metric's 7).
    /// `false`: they rank after the others predicted to seal only (`docs/experiments.md`,
    /// "Retrying where a grasp failed").
    pub failed_rank_last: bool,
    /// Not the paper's: when the failure memory forgets a failed grasp.
    /// [`ForgetFailures::WhereMoved`] (the default) keeps each until the surface at it moves,
    /// so that a spot that failed before another object was picked is not tried again while it
    /// lies as it did (in the picking benchmark 138 of 153 such retries failed);
    /// [`ForgetFailures::OnSuccess`] forgets every failure at the next success anywhere
    /// (`docs/experiments.md`, "Remembering a failure past a success").
    pub forget_failures: ForgetFailures,
    /// Not the paper's: the selected grasp moves onto the crest of the convex surface its
    /// cloud points show (a quadric fitted under the cup, [`crate::refine::to_crest`]) when
    /// that crest is at most this far (mm; [`REFINE_CREST_MM`]; 0 turns it off). A cup on a
    /// lying cylinder seals on a ridge about a millimetre wide, finer than the patch's 4 mm
    /// cells and the 10 mm smoothing (`docs/experiments.md`, "Moving the grasp onto the
    /// crest").
    pub refine_crest_mm: f64,
}

/// When the failure memory forgets a failed grasp ([`PlanConfig::forget_failures`]).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ForgetFailures {
    /// At the next success, anywhere: a success means the scene has changed.
    OnSuccess,
    /// Where the observed surface has moved since: no cloud point within
    /// [`UNMOVED_TOLERANCE_MM`] of the failed grasp ([`crate::FeedbackState::forget_moved`]).
    /// A success elsewhere leaves the spots where it failed as they were.
    #[default]
    WhereMoved,
}

/// How close (mm, 3-D) a cloud point must lie to a failed grasp for
/// [`ForgetFailures::WhereMoved`] to count the surface there as unmoved: about the depth
/// noise and quantisation of a camera a metre away, and under the 4 mm patch cell.
pub const UNMOVED_TOLERANCE_MM: f64 = 4.0;

impl Default for PlanConfig {
    fn default() -> Self {
        let c = CropConfig::default();
        Self {
            radius_mm: c.radius_mm,
            candidates: c.candidates,
            seed: c.seed,
            table_tolerance_mm: c.table_tolerance_mm,
            table_z_m: c.table_z_m,
            ransac_threshold_mm: c.ransac_threshold_mm,
            ransac_iterations: c.ransac_iterations,
            table_min_fraction: c.table_min_fraction,
            voxel_mm: c.voxel_mm,
            cluster_tolerance_mm: c.cluster_tolerance_mm,
            min_cluster_points: c.min_cluster_points,
            smoothing_radius_mm: None,
            top_k: 10,
            batch: 2048,
            f_n: suction_grasp::MetricConfig::default().normal_force(),
            strategies: Strategy::ORDER.to_vec(),
            check_below_n: None,
            sure_tolerance_n: SURE_PICK_TOLERANCE_N,
            centre_on_surface: c.centre_on_surface,
            load_check: None,
            avoid_failed_mm: None,
            failed_rank_last: true,
            forget_failures: ForgetFailures::WhereMoved,
            refine_crest_mm: REFINE_CREST_MM,
        }
    }
}

impl PlanConfig {
    /// The crest refinement's fit for this cup ([`Self::refine_crest_mm`]); `None` when off.
    pub fn crest_fit(&self) -> Option<crate::refine::CrestFit> {
        (self.refine_crest_mm > 0.0)
            .then(|| crate::refine::CrestFit::new(self.radius_mm, self.refine_crest_mm))
    }

    /// The settings of steps 2.1–2.4 ([`suction_sensor::crop_candidates`]).
    pub fn crop(&self) -> CropConfig {
        CropConfig {
            radius_mm: self.radius_mm,
            candidates: self.candidates,
            seed: self.seed,
            table_tolerance_mm: self.table_tolerance_mm,
            table_z_m: self.table_z_m,
            ransac_threshold_mm: self.ransac_threshold_mm,
            ransac_iterations: self.ransac_iterations,
            table_min_fraction: self.table_min_fraction,
            voxel_mm: self.voxel_mm,
            cluster_tolerance_mm: self.cluster_tolerance_mm,
            min_cluster_points: self.min_cluster_points,
            centre_on_surface: self.centre_on_surface,
        }
    }

    /// The smoothing radius in metres.
    pub fn smoothing_radius_m(&self) -> f64 {
        self.smoothing_radius_mm.unwrap_or(self.radius_mm / 2.0) / 1000.0
    }

    /// The failure memory's radius in metres (0: off).
    pub fn avoid_failed_m(&self) -> f64 {
        self.avoid_failed_mm.unwrap_or(self.radius_mm) / 1000.0
    }

    /// Rejects settings the steps cannot work with.
    pub fn validate(&self) -> Result<(), PlanError> {
        self.crop().validate()?;
        let bad = |name, value: String, problem| Err(PlanError::Setting { name, value, problem });
        if self.top_k == 0 {
            return bad("top-k", "0".into(), "must be at least 1");
        }
        if self.batch == 0 {
            return bad("batch", "0".into(), "must be at least 1");
        }
        if let Some(c) = self.check_below_n
            && !(c.is_finite() && c > 0.0)
        {
            return bad("check-below", c.to_string(), "must be a positive quality in N");
        }
        if !(self.sure_tolerance_n.is_finite() && self.sure_tolerance_n >= 0.0) {
            return bad(
                "sure-tolerance",
                self.sure_tolerance_n.to_string(),
                "must be 0 or a positive quality in N (F_N takes in the whole top k)",
            );
        }
        if let Some(s) = self.smoothing_radius_mm
            && !(s.is_finite() && s >= 0.0)
        {
            return bad("smoothing-mm", s.to_string(), "must be 0 (off) or positive");
        }
        if let Some(a) = self.avoid_failed_mm
            && !(a.is_finite() && a >= 0.0)
        {
            return bad("avoid-failed-mm", a.to_string(), "must be 0 (off) or positive");
        }
        let m = self.refine_crest_mm;
        if !(m.is_finite() && (0.0..=self.radius_mm).contains(&m)) {
            return bad(
                "refine-crest",
                m.to_string(),
                "must be a step in mm from 0 (off) to the cup radius",
            );
        }
        if let Some((name, v, problem)) = self.load_check.as_ref().and_then(LoadCheck::invalid) {
            return bad(name, v.to_string(), problem);
        }
        if self.strategies.is_empty() {
            return bad("strategies", "[]".into(), "needs at least one strategy");
        }
        Ok(())
    }
}

/// The settings a caller changes on top of a config file or the defaults (what `suction plan`'s
/// flags fill in); `None` keeps the config's value. [`PlanConfig::with`] applies and
/// validates them: one settings type between the command line and the planner.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Overrides {
    /// [`PlanConfig::radius_mm`].
    pub radius_mm: Option<f64>,
    /// [`PlanConfig::candidates`].
    pub candidates: Option<usize>,
    /// [`PlanConfig::seed`].
    pub seed: Option<u64>,
    /// [`PlanConfig::smoothing_radius_mm`] (0 disables the smoothing).
    pub smoothing_mm: Option<f64>,
    /// [`PlanConfig::top_k`].
    pub top_k: Option<usize>,
    /// [`PlanConfig::check_below_n`]: turns the patch check on at this bar.
    pub check_below_n: Option<f64>,
    /// [`PlanConfig::sure_tolerance_n`].
    pub sure_tolerance_n: Option<f64>,
    /// [`PlanConfig::table_z_m`].
    pub table_z_m: Option<f64>,
    /// Centre each patch on the cloud point the candidate was drawn at
    /// ([`PlanConfig::centre_on_surface`] off).
    pub centre_on_point: bool,
    /// Turn on the load check ([`PlanConfig::load_check`]) with its defaults, unless the config
    /// already sets it.
    pub load_check: bool,
    /// [`PlanConfig::avoid_failed_mm`] (0 turns the failure memory off).
    pub avoid_failed_mm: Option<f64>,
    /// Rank the spots near a failure after the others predicted to seal only
    /// ([`PlanConfig::failed_rank_last`] off).
    pub retry_near_failure: bool,
    /// [`PlanConfig::forget_failures`].
    pub forget_failures: Option<ForgetFailures>,
    /// [`PlanConfig::refine_crest_mm`] (0 turns the crest refinement off).
    pub refine_crest_mm: Option<f64>,
}

impl PlanConfig {
    /// The planner config in `path` (TOML, the keys of this struct; absent keys take the
    /// defaults), or the defaults without a file.
    pub fn read(path: Option<&Path>) -> Result<Self, PlanError> {
        let Some(path) = path else { return Ok(Self::default()) };
        let text = std::fs::read_to_string(path).map_err(|e| PlanError::io(path, e))?;
        toml::from_str(&text)
            .map_err(|e| PlanError::format(path, format!("not a planner config: {e}")))
    }

    /// This config with `o` applied, validated.
    pub fn with(mut self, o: &Overrides) -> Result<Self, PlanError> {
        self.radius_mm = o.radius_mm.unwrap_or(self.radius_mm);
        self.candidates = o.candidates.unwrap_or(self.candidates);
        self.seed = o.seed.unwrap_or(self.seed);
        if o.smoothing_mm.is_some() {
            self.smoothing_radius_mm = o.smoothing_mm;
        }
        self.top_k = o.top_k.unwrap_or(self.top_k);
        if o.check_below_n.is_some() {
            self.check_below_n = o.check_below_n;
        }
        self.sure_tolerance_n = o.sure_tolerance_n.unwrap_or(self.sure_tolerance_n);
        self.table_z_m = o.table_z_m.unwrap_or(self.table_z_m);
        if o.centre_on_point {
            self.centre_on_surface = false;
        }
        if o.load_check && self.load_check.is_none() {
            self.load_check = Some(LoadCheck::default());
        }
        if o.avoid_failed_mm.is_some() {
            self.avoid_failed_mm = o.avoid_failed_mm;
        }
        if o.retry_near_failure {
            self.failed_rank_last = false;
        }
        self.forget_failures = o.forget_failures.unwrap_or(self.forget_failures);
        self.refine_crest_mm = o.refine_crest_mm.unwrap_or(self.refine_crest_mm);
        self.validate()?;
        Ok(self)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn overrides_replace_only_what_they_name_and_are_validated() {
        let base = PlanConfig { table_z_m: 0.7, ..PlanConfig::default() };
        let same = base.clone().with(&Overrides::default()).unwrap();
        assert_eq!(same, base, "no override keeps every value, the config's table height too");
        let o = Overrides {
            radius_mm: Some(15.0),
            smoothing_mm: Some(0.0),
            centre_on_point: true,
            load_check: true,
            retry_near_failure: true,
            forget_failures: Some(ForgetFailures::OnSuccess),
            refine_crest_mm: Some(0.0),
            ..Overrides::default()
        };
        let c = base.clone().with(&o).unwrap();
        assert_eq!((c.radius_mm, c.smoothing_radius_mm), (15.0, Some(0.0)));
        assert!(!c.centre_on_surface && c.load_check.is_some());
        assert!(base.failed_rank_last && !c.failed_rank_last);
        assert_eq!(c.forget_failures, ForgetFailures::OnSuccess);
        assert_eq!((base.refine_crest_mm, c.refine_crest_mm), (REFINE_CREST_MM, 0.0));
        let far = Overrides { refine_crest_mm: Some(25.0), ..Overrides::default() };
        assert!(matches!(
            base.clone().with(&far),
            Err(PlanError::Setting { name: "refine-crest", .. })
        ));
        assert_eq!((c.candidates, c.table_z_m), (base.candidates, 0.7));
        let bad = Overrides { radius_mm: Some(-1.0), ..Overrides::default() };
        assert!(matches!(
            base.with(&bad),
            Err(PlanError::Sensor(suction_sensor::SensorError::Setting { .. }))
        ));
    }

    #[test]
    fn a_config_file_is_read_and_a_bad_one_is_named() {
        let d = tempfile::tempdir().unwrap();
        let good = d.path().join("plan.toml");
        std::fs::write(&good, "radius_mm = 12.5\n").unwrap();
        assert_eq!(PlanConfig::read(Some(&good)).unwrap().radius_mm, 12.5);
        let bad = d.path().join("bad.toml");
        std::fs::write(&bad, "radius = 12.5\n").unwrap();
        let e = PlanConfig::read(Some(&bad)).unwrap_err().to_string();
        assert!(e.contains("bad.toml") && e.contains("not a planner config"), "{e}");
        assert_eq!(PlanConfig::read(None).unwrap(), PlanConfig::default());
    }
}
