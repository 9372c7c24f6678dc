//! Steps 2.8–2.10: smoothing the scores, the top k, and choosing one grasp with the paper's
//! three strategies, switched by the result of the previous trial.
//!
//! The feedback loop lives in [`FeedbackState`], a small JSON file a robot loop or script keeps
//! between calls: `suction plan --state s.json` plans with its current strategy, `suction plan
//! --feedback failed --state s.json` records a failure and moves to the next strategy in
//! priority order (a success keeps the strategy that worked).

use crate::config::Strategy;
use crate::error::PlanError;
use crate::preprocess::Cluster;
use kiddo::{ImmutableKdTree, SquaredEuclidean};
use parry3d_f64::glamx::DVec3;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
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
    coords
        .iter()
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
    let mut idx: Vec<usize> = (0..smoothed.len()).collect();
    idx.sort_by(|&a, &b| {
        smoothed[a].total_cmp(&smoothed[b]).then(raw[a].total_cmp(&raw[b])).then(a.cmp(&b))
    });
    idx.truncate(k);
    idx
}

/// Step 2.10: the position in `top` (indices into `positions`) that `strategy` picks.
/// `random_seed` seeds the random strategy; `seal` holds each candidate's seal probability
/// when the scorer has one (for [`Strategy::Surest`], which without it takes the first).
pub fn select(
    strategy: Strategy,
    top: &[usize],
    positions: &[DVec3],
    clusters_of: &[usize],
    clusters: &[Cluster],
    seal: Option<&[f32]>,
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
        // Ties (and a scorer without a seal head) keep the ranking's order.
        Strategy::Surest => seal.map_or(0, |p| best_by(&|i| -f64::from(p[i]))),
    }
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
}

impl FeedbackState {
    /// A fresh state starting at the first strategy of `order`.
    pub fn new(order: Vec<Strategy>) -> Self {
        Self { order, current: 0, attempts: 0, history: Vec::new() }
    }

    /// The strategy the next plan uses.
    pub fn strategy(&self) -> Strategy {
        self.order[self.current % self.order.len()]
    }

    /// Records a trial's result: a failure moves to the next strategy in priority order
    /// (wrapping around); a success keeps the current one.
    pub fn record(&mut self, outcome: Outcome) {
        let attempt = self.attempts.saturating_sub(1);
        self.history.push(Trial { attempt, strategy: self.strategy(), outcome });
        if outcome == Outcome::Failed {
            self.current = (self.current + 1) % self.order.len();
        }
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
    fn strategies_pick_what_they_say() {
        let pos = [
            DVec3::new(0.05, 0.0, 0.10),
            DVec3::new(0.001, 0.0, 0.02),
            DVec3::new(0.03, 0.0, 0.05),
        ];
        let cluster = Cluster { id: 0, points: vec![], centroid: DVec3::ZERO, top_z: 0.1 };
        let top = [0, 1, 2];
        let clusters = [cluster];
        let pick = |s: Strategy, seal: Option<&[f32]>, seed: u64| {
            select(s, &top, &pos, &[0; 3], &clusters, seal, seed)
        };
        assert_eq!(pick(Strategy::Highest, None, 0), 0);
        assert_eq!(pick(Strategy::NearestCenter, None, 0), 1);
        let r = pick(Strategy::Random, None, 9);
        assert!(r < 3);
        assert_eq!(r, pick(Strategy::Random, None, 9), "seeded");
        // The surest seal, whatever its rank; the first of equals; the first without p̂.
        assert_eq!(pick(Strategy::Surest, Some(&[0.98, 0.95, 0.999]), 0), 2);
        assert_eq!(pick(Strategy::Surest, Some(&[0.99, 0.999, 0.999]), 0), 1);
        assert_eq!(pick(Strategy::Surest, None, 0), 0);
    }
}
