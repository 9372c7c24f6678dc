//! Steps 2.8–2.10: smoothing the scores, the top k, and choosing one grasp with the paper's
//! three strategies, switched by the result of the previous trial, or with the sure pick
//! ([`sure_order`]: the one definition the planner and `suction-train`'s metric share).
//!
//! The feedback loop lives in [`FeedbackState`], a small JSON file a robot loop or script keeps
//! between calls: `suction plan --state s.json` plans with its current strategy, `suction plan
//! --feedback failed --state s.json` records a failure and moves to the next strategy in
//! priority order (a success keeps the strategy that worked). It also remembers where grasps
//! failed ([`FeedbackState::failed_at`] since the last success, [`FeedbackState::failed_before`]
//! before it, kept while the surface there stays put), so that the next plan tries elsewhere
//! first ([`near_failure`], [`crate::config::PlanConfig::avoid_failed_mm`],
//! [`crate::config::PlanConfig::forget_failures`]).

use crate::config::Strategy;
use crate::error::PlanError;
use crate::preprocess::Cluster;
use kiddo::{ImmutableKdTree, SquaredEuclidean};
use parry3d_f64::glamx::DVec3;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// Step 2.8: each score replaced by the mean over the candidates within `radius` metres of it
/// (itself included). A lone good spot among bad ones is a worse bet than a good region: the
/// robot lands within a few millimetres of its target, not on it. The planner passes the
/// leaky candidates in too, at the worst quality. `radius = 0` returns the
/// scores unchanged.
pub fn smooth(positions: &[DVec3], scores: &[f32], radius: f64) -> Vec<f32> {
    if radius <= 0.0 || positions.is_empty() {
        return scores.to_vec();
    }
    let coords: Vec<[f64; 3]> = positions.iter().map(|p| p.to_array()).collect();
    let tree: ImmutableKdTree<f64, 3> =
        ImmutableKdTree::new_from_slice(&coords).expect("non-empty");
    // Each mean is its own (the tree's answer order is fixed): every core takes a share.
    coords
        .par_iter()
        .map(|q| {
            let near =
                tree.query(q).within::<SquaredEuclidean<f64>>(radius * radius).unsorted().execute();
            let sum: f64 = near.iter().map(|n| scores[n.item as usize] as f64).sum();
            (sum / near.len().max(1) as f64) as f32
        })
        .collect()
}

/// Step 2.9: indices of the `k` best (lowest) smoothed scores; ties by the raw score, then by
/// index, so the order is deterministic.
pub fn top_k(smoothed: &[f32], raw: &[f32], k: usize) -> Vec<usize> {
    top_k_tiered(smoothed, raw, &vec![0; smoothed.len()], k)
}

/// [`top_k`] by tier first (lower first), then by smoothed score: the planner's gates (the load
/// check, the seal threshold, the failure memory) each move a candidate behind those that pass.
pub fn top_k_tiered(smoothed: &[f32], raw: &[f32], tier: &[u8], k: usize) -> Vec<usize> {
    let mut idx: Vec<usize> = (0..smoothed.len()).collect();
    idx.sort_by(|&a, &b| {
        tier[a]
            .cmp(&tier[b])
            .then(smoothed[a].total_cmp(&smoothed[b]))
            .then(raw[a].total_cmp(&raw[b]))
            .then(a.cmp(&b))
    });
    idx.truncate(k);
    idx
}

/// The candidates of `top` the strategy chooses among: those that pass the load check
/// (`heavy[i]` false) while any of `top` does, and of those the ones away from the failures
/// (`near[i]` false) while any is. The ranking's gates order the top k; this keeps a
/// strategy that does not take the first (nearest-centre, highest, random) from choosing a
/// candidate a gate moved back while one that passes it is there.
pub fn strategy_pool(top: &[usize], heavy: &[bool], near: &[bool]) -> Vec<usize> {
    let keep = |pool: Vec<usize>, out: &dyn Fn(usize) -> bool| {
        let kept: Vec<usize> = pool.iter().copied().filter(|&i| !out(i)).collect();
        if kept.is_empty() { pool } else { kept }
    };
    let light = keep(top.to_vec(), &|i| heavy[i]);
    keep(light, &|i| near[i])
}

/// What [`Strategy::Surest`] needs: each candidate's score (N, lower is better; the planner's
/// smoothed score), its seal probability, and the tolerance (N) within which two scores count
/// as equally good.
#[derive(Debug, Clone, Copy)]
pub struct SureScores<'a> {
    /// Per candidate (indexed like `positions`).
    pub score: &'a [f32],
    /// Per candidate.
    pub seal: &'a [f32],
    /// [`crate::config::PlanConfig::sure_tolerance_n`].
    pub tolerance: f32,
}

/// The sure pick's order: the candidates of `idx` scored within `tolerance` of the best
/// (lowest) score among them, the highest seal probability first (ties: the lower score, then
/// the lower index). Its first is the sure pick; `tolerance = 0` gives the best-ranked
/// candidate up to ties of the score. The planner's [`Strategy::Surest`] takes it over the
/// top k, `suction-train`'s metric over a group of 2,000 rows.
pub fn sure_order(score: &[f32], seal: &[f32], idx: &[usize], tolerance: f32) -> Vec<usize> {
    let Some(best) = idx.iter().map(|&i| score[i]).min_by(f32::total_cmp) else {
        return Vec::new();
    };
    let mut within: Vec<usize> =
        idx.iter().copied().filter(|&i| score[i] <= best + tolerance).collect();
    within.sort_by(|&a, &b| {
        seal[b].total_cmp(&seal[a]).then(score[a].total_cmp(&score[b])).then(a.cmp(&b))
    });
    within
}

/// The first of `order` that `passes` (and `true`), else the first of all (and `false`);
/// `None` for an empty order. The checked sure pick is `first_passing(&sure_order(..), check)`.
pub fn first_passing(order: &[usize], passes: impl Fn(usize) -> bool) -> Option<(usize, bool)> {
    let passed = order.iter().copied().find(|&i| passes(i));
    passed.map(|i| (i, true)).or_else(|| order.first().map(|&i| (i, false)))
}

/// Step 2.10: the position in `top` (indices into `positions`) that `strategy` picks.
/// `random_seed` seeds the random strategy; `sure` holds the scores and seal probabilities
/// when the scorer has a seal head (for [`Strategy::Surest`], which without it takes the
/// first).
pub fn select(
    strategy: Strategy,
    top: &[usize],
    positions: &[DVec3],
    clusters_of: &[usize],
    clusters: &[Cluster],
    sure: Option<SureScores<'_>>,
    random_seed: u64,
) -> usize {
    assert!(!top.is_empty(), "select needs at least one candidate");
    let best_by = |key: &dyn Fn(usize) -> f64| {
        (0..top.len())
            .min_by(|&a, &b| key(top[a]).total_cmp(&key(top[b])).then(a.cmp(&b)))
            .expect("non-empty")
    };
    match strategy {
        Strategy::NearestCenter => best_by(&|i| {
            let c = clusters[clusters_of[i]].centroid;
            (positions[i] - c).truncate().length()
        }),
        Strategy::Highest => best_by(&|i| -positions[i].z),
        Strategy::Random => {
            ChaCha8Rng::seed_from_u64(random_seed ^ 0x5E1EC7).random_range(0..top.len())
        }
        // A scorer without a seal head keeps the ranking's order.
        Strategy::Surest => sure
            .and_then(|s| sure_order(s.score, s.seal, top, s.tolerance).first().copied())
            .and_then(|i| top.iter().position(|&j| j == i))
            .unwrap_or(0),
    }
}

/// Which of `positions` lie within `radius` metres (3-D) of a grasp in `failed` (world frame,
/// metres): the spots the failure memory ranks last. A seal that broke or an object that tipped
/// at one spot usually does so again a few millimetres away, whatever the strategy (in the
/// picking benchmark most repeated failures landed within 15 mm of the one before,
/// `docs/experiments.md`, "the failure memory"). `radius <= 0` marks none.
pub fn near_failure(positions: &[DVec3], failed: &[[f64; 3]], radius: f64) -> Vec<bool> {
    let r2 = radius * radius;
    positions
        .iter()
        .map(|p| {
            radius > 0.0 && failed.iter().any(|f| p.distance_squared(DVec3::from_array(*f)) < r2)
        })
        .collect()
}

/// The result of a trial, as the robot reports it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Outcome {
    /// The object was lifted and placed.
    Success,
    /// The seal did not form, or the object dropped.
    Failed,
}

/// One recorded trial.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Trial {
    /// Attempt number (from 0).
    pub attempt: u64,
    /// The strategy the plan used.
    pub strategy: Strategy,
    /// What happened.
    pub outcome: Outcome,
    /// Where (world frame, m): the grasp the plan selected, or the one the caller executed.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub position_world: Option<[f64; 3]>,
}

/// The planner's memory between trials (`--state FILE`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FeedbackState {
    /// The strategies in priority order.
    pub order: Vec<Strategy>,
    /// Index into `order` of the strategy the next plan uses.
    pub current: usize,
    /// Plans made so far (the next plan's attempt number).
    pub attempts: u64,
    /// Results reported so far.
    pub history: Vec<Trial>,
    /// The grasp the last plan selected (world frame, m): where the result reported next
    /// happened, unless [`FeedbackState::record_at`] names another.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub last_selected: Option<[f64; 3]>,
    /// Where the grasps that failed since the last success were (world frame, m). A success
    /// moves them to [`FeedbackState::failed_before`].
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub failed_at: Vec<[f64; 3]>,
    /// Where the grasps that failed before the last success were (world frame, m): what
    /// [`crate::config::ForgetFailures::WhereMoved`] keeps remembering while the surface there
    /// stays put ([`FeedbackState::forget_moved`]).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub failed_before: Vec<[f64; 3]>,
}

impl FeedbackState {
    /// A fresh state starting at the first strategy of `order`.
    pub fn new(order: Vec<Strategy>) -> Self {
        Self {
            order,
            current: 0,
            attempts: 0,
            history: Vec::new(),
            last_selected: None,
            failed_at: Vec::new(),
            failed_before: Vec::new(),
        }
    }

    /// The strategy the next plan uses.
    pub fn strategy(&self) -> Strategy {
        self.order[self.current % self.order.len()]
    }

    /// Records a trial's result at the last plan's selected grasp: a failure moves to the next
    /// strategy in priority order (wrapping around) and is remembered where it happened; a
    /// success keeps the current strategy and moves the failures since the last success to
    /// [`FeedbackState::failed_before`].
    pub fn record(&mut self, outcome: Outcome) {
        let at = self.last_selected;
        self.record_at(outcome, at);
    }

    /// [`FeedbackState::record`] of a trial at `position_world` (world frame, m; `None`:
    /// nowhere known, so nothing is remembered).
    pub fn record_at(&mut self, outcome: Outcome, position_world: Option<[f64; 3]>) {
        let attempt = self.attempts.saturating_sub(1);
        self.history.push(Trial { attempt, strategy: self.strategy(), outcome, position_world });
        self.last_selected = None;
        match outcome {
            Outcome::Failed => {
                self.current = (self.current + 1) % self.order.len();
                self.failed_at.extend(position_world);
            }
            Outcome::Success => self.failed_before.append(&mut self.failed_at),
        }
    }

    /// Forgets every remembered failure, since the last success or before it, where the
    /// observed surface has moved: no point of `scene` (world frame, m) lies within
    /// `tolerance` metres of the failed grasp. The object there was picked, pushed or fell
    /// when another was picked, and its new pose is worth a new try.
    pub fn forget_moved(&mut self, scene: &[DVec3], tolerance: f64) {
        let t2 = tolerance * tolerance;
        let stays = |f: &[f64; 3]| {
            let f = DVec3::from_array(*f);
            scene.iter().any(|p| p.distance_squared(f) <= t2)
        };
        self.failed_at.retain(stays);
        self.failed_before.retain(stays);
    }

    /// Reads a state file; a missing file is a fresh state with `order`.
    pub fn load(path: &Path, order: Vec<Strategy>) -> Result<Self, PlanError> {
        match std::fs::read(path) {
            Ok(bytes) => {
                let s: Self = serde_json::from_slice(&bytes).map_err(|e| {
                    PlanError::format(path, format!("not a planner state file: {e}"))
                })?;
                if s.order.is_empty() {
                    return Err(PlanError::format(path, "the state lists no strategies"));
                }
                Ok(s)
            }
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(Self::new(order)),
            Err(e) => Err(PlanError::io(path, e)),
        }
    }

    /// Writes the state atomically.
    pub fn save(&self, path: &Path) -> Result<(), PlanError> {
        crate::write_file(
            path,
            serde_json::to_string_pretty(self).expect("serializable").as_bytes(),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_strategy_chooses_among_the_candidates_that_pass_the_gates_while_any_does() {
        let top = [0, 1, 2, 3];
        let (heavy, near) = ([false, false, true, true], [true, false, false, false]);
        assert_eq!(strategy_pool(&top, &heavy, &near), vec![1], "light and fresh");
        assert_eq!(strategy_pool(&top, &heavy, &[true, true, false, false]), vec![0, 1]);
        assert_eq!(strategy_pool(&top, &[true; 4], &near), vec![1, 2, 3], "all heavy");
        assert_eq!(strategy_pool(&top, &[false; 4], &[false; 4]), top.to_vec());
    }

    #[test]
    fn smoothing_averages_neighbours_and_zero_disables_it() {
        let pos = [DVec3::ZERO, DVec3::new(0.001, 0.0, 0.0), DVec3::new(1.0, 0.0, 0.0)];
        let s = [0.0, 2.0, 5.0];
        assert_eq!(smooth(&pos, &s, 0.005), vec![1.0, 1.0, 5.0]);
        assert_eq!(smooth(&pos, &s, 0.0), s.to_vec());
    }

    #[test]
    fn top_k_is_lowest_first_and_deterministic() {
        assert_eq!(top_k(&[3.0, 1.0, 1.0, 0.5], &[0.0, 2.0, 1.0, 0.0], 3), vec![3, 2, 1]);
    }

    #[test]
    fn a_failure_switches_to_the_next_strategy_and_a_success_keeps_it() {
        let mut s = FeedbackState::new(Strategy::ORDER.to_vec());
        assert_eq!(s.strategy(), Strategy::NearestCenter);
        s.attempts = 1;
        s.record(Outcome::Failed);
        assert_eq!(s.strategy(), Strategy::Highest);
        s.attempts = 2;
        s.record(Outcome::Success);
        assert_eq!(s.strategy(), Strategy::Highest);
        s.record(Outcome::Failed);
        s.record(Outcome::Failed);
        assert_eq!(s.strategy(), Strategy::NearestCenter, "wraps around");
        assert_eq!(s.history.len(), 4);
    }

    #[test]
    fn failures_are_remembered_where_they_happened_until_a_success() {
        let mut s = FeedbackState::new(Strategy::ORDER.to_vec());
        s.last_selected = Some([0.1, 0.0, 0.05]);
        s.record(Outcome::Failed);
        s.record_at(Outcome::Failed, Some([0.2, 0.0, 0.05]));
        s.record(Outcome::Failed); // no plan since: nowhere known
        assert_eq!(s.failed_at, vec![[0.1, 0.0, 0.05], [0.2, 0.0, 0.05]]);
        assert_eq!(s.history[0].position_world, Some([0.1, 0.0, 0.05]));
        let pos = [DVec3::new(0.105, 0.0, 0.05), DVec3::new(0.15, 0.0, 0.05)];
        assert_eq!(near_failure(&pos, &s.failed_at, 0.01), vec![true, false]);
        assert_eq!(near_failure(&pos, &s.failed_at, 0.0), vec![false, false], "0 is off");
        // A state file written before the memory existed still reads.
        let old = r#"{"order":["highest"],"current":0,"attempts":3,"history":[{"attempt":2,"strategy":"highest","outcome":"failed"}]}"#;
        let o: FeedbackState = serde_json::from_str(old).unwrap();
        assert!(o.failed_at.is_empty() && o.history[0].position_world.is_none());
        s.last_selected = Some([0.3, 0.0, 0.05]);
        s.record(Outcome::Success);
        assert!(s.failed_at.is_empty() && s.last_selected.is_none(), "a success forgets");
        assert_eq!(s.failed_before, vec![[0.1, 0.0, 0.05], [0.2, 0.0, 0.05]], "...for now");
        // The surface still at the first spot, 2 mm off, and gone from the second.
        let scene = [DVec3::new(0.1, 0.002, 0.05), DVec3::new(0.2, 0.0, 0.02)];
        s.failed_at.push([0.2, 0.0, 0.051]);
        s.forget_moved(&scene, 0.004);
        assert_eq!((s.failed_before, s.failed_at), (vec![[0.1, 0.0, 0.05]], vec![]));
    }

    #[test]
    fn tiers_rank_before_scores() {
        let smoothed = [0.1, 0.2, 0.3, 0.4];
        assert_eq!(top_k_tiered(&smoothed, &smoothed, &[1, 0, 2, 0], 4), vec![1, 3, 0, 2]);
        assert_eq!(top_k_tiered(&smoothed, &smoothed, &[0; 4], 2), top_k(&smoothed, &smoothed, 2));
    }

    #[test]
    fn strategies_pick_what_they_say() {
        let pos = [
            DVec3::new(0.05, 0.0, 0.10),
            DVec3::new(0.001, 0.0, 0.02),
            DVec3::new(0.03, 0.0, 0.05),
        ];
        let cluster = Cluster { id: 0, points: vec![], centroid: DVec3::ZERO, top_z: 0.1 };
        let top = [0, 1, 2];
        let clusters = [cluster];
        let score = [0.30, 0.42, 0.55];
        let pick = |s: Strategy, seal: Option<&[f32]>, seed: u64| {
            let sure = seal.map(|seal| SureScores { score: &score, seal, tolerance: 0.2 });
            select(s, &top, &pos, &[0; 3], &clusters, sure, seed)
        };
        assert_eq!(pick(Strategy::Highest, None, 0), 0);
        assert_eq!(pick(Strategy::NearestCenter, None, 0), 1);
        let r = pick(Strategy::Random, None, 9);
        assert!(r < 3);
        assert_eq!(r, pick(Strategy::Random, None, 9), "seeded");
        // The surest seal within 0.2 N of the best score; the better score of equals; the
        // first without p̂. Candidate 2 (0.55 N) is 0.05 N too far to be chosen, however sure.
        assert_eq!(pick(Strategy::Surest, Some(&[0.98, 0.95, 0.9999]), 0), 0);
        assert_eq!(pick(Strategy::Surest, Some(&[0.98, 0.99, 0.9999]), 0), 1);
        assert_eq!(pick(Strategy::Surest, Some(&[0.99, 0.99, 0.999]), 0), 0);
        assert_eq!(pick(Strategy::Surest, None, 0), 0);
    }

    #[test]
    fn the_sure_order_keeps_the_candidates_within_the_tolerance_surest_first() {
        let score = [0.48, 0.30, 0.45, 0.31, 2.0];
        let seal = [0.999, 0.98, 0.9999, 0.999, 1.0];
        let all = [0, 1, 2, 3, 4];
        assert_eq!(sure_order(&score, &seal, &all, 0.2), vec![2, 3, 0, 1]);
        assert_eq!(sure_order(&score, &seal, &all, 0.0), vec![1], "the best-ranked alone");
        assert_eq!(sure_order(&score, &seal, &all, f32::INFINITY)[0], 4, "the whole set");
        // Over a subset the best is the subset's own; equal seals go to the lower score.
        assert_eq!(sure_order(&score, &seal, &[0, 3], 0.2), vec![3, 0]);
        assert!(sure_order(&score, &seal, &[], 0.2).is_empty());
        assert_eq!(first_passing(&[2, 0, 3], |i| i != 2), Some((0, true)));
        assert_eq!(first_passing(&[2, 0], |_| false), Some((2, false)));
        assert_eq!(first_passing(&[], |_| true), None);
    }
}
