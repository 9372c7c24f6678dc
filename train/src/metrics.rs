//! Held-out metrics, chosen for what a planner does with a model: rank ~2,000 candidates and
//! execute the best.
//!
//! - error: MSE, RMSE, absolute error (Eq. 5), relative error (Eq. 6);
//! - ranking: Spearman over all rows, over sealed rows (`q < F_N`) and over fully sealed rows
//!   (`sealed_fraction = 1`), where the planner's choice is actually made;
//! - planning: top-10-of-2,000 precision (tie-aware) and regret@1 over groups of 2,000
//!   ([`groups`]: disjoint when the rows allow at least 50 groups, else 50 seeded draws);
//! - sealing: seal AUC, how well the predicted quality separates sealed from unsealed rows.
//!
//! - the sure pick ([`SurePick`], seal-head models): regret@1 of a planner that executes the
//!   surest seal among the candidates predicted within [`SURE_PICK_TOLERANCE_N`] of the best
//!   (`suction_plan::select::sure_order`, the rule the planner's `surest` strategy executes).
//!
//! The planning figures come with a 90 % bootstrap interval over the groups
//! ([`suction_stats::bootstrap_mean_interval`]): at 50 groups one catastrophic pick (a partial seal ranked
//! first, 10–20 N of regret) moves the regret@1 mean by 0.2–0.4 N, and the interval says how
//! far another draw of as many groups could take it.

use rand::SeedableRng;
use rand::seq::index::sample;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

/// Metrics of predictions against truth (both in N, lower is better).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Metrics {
    /// Rows scored.
    #[serde(default)]
    pub rows: u64,
    /// Mean squared error (N²).
    pub mse: f64,
    /// Root of [`Metrics::mse`] (N).
    #[serde(default)]
    pub rmse: f64,
    /// Mean absolute error (N), Eq. 5.
    pub abs_error: f64,
    /// Mean of `|pred − true| / true` over examples with `true >= floor`, Eq. 6.
    pub rel_error: f64,
    /// Spearman rank correlation over all rows (ties get their average rank).
    pub spearman: f64,
    /// Spearman over sealed rows (`quality < F_N`).
    #[serde(default)]
    pub spearman_sealed: f64,
    /// Spearman over fully sealed rows (`sealed_fraction = 1`).
    #[serde(default)]
    pub spearman_fully_sealed: f64,
    /// Top-10-of-2,000 precision, tie-aware: a predicted top-10 row is a hit when its true
    /// quality is at most the group's 10th-best true quality. Mean over [`Metrics::groups`].
    pub top10_precision: f64,
    /// Regret@1 (N): true quality of the best-ranked row of a group minus the group's best,
    /// mean over groups.
    #[serde(default)]
    pub regret_at_1: f64,
    /// 90th percentile of regret@1 over groups (N).
    #[serde(default)]
    pub regret_at_1_p90: f64,
    /// 90 % bootstrap interval of [`Metrics::regret_at_1`] over the groups (N); `[0, 0]` in
    /// files written before it was measured.
    #[serde(default)]
    pub regret_at_1_ci90: [f64; 2],
    /// 90 % bootstrap interval of [`Metrics::top10_precision`] over the groups; `[0, 0]` in
    /// files written before it was measured.
    #[serde(default)]
    pub top10_ci90: [f64; 2],
    /// Groups of 2,000 behind the top-10 and regret figures.
    #[serde(default)]
    pub groups: u64,
    /// Area under the ROC curve of the predicted quality as a test of "sealed" (`q < F_N`).
    #[serde(default)]
    pub seal_auc: f64,
    /// MSE of always predicting the mean of the truth (the baseline to beat).
    pub mse_of_mean: f64,
    /// For a classifier (predictions and truth are levels): the share predicted exactly.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub accuracy: Option<f64>,
    /// Regret@1 of the sure pick ([`surest_within`]), for a model with a seal head; `None`
    /// for the baselines, the other heads and files written before it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sure_pick: Option<SurePick>,
}

/// Regret@1 when the planner executes, of the candidates predicted within `tolerance_n` of
/// the best prediction, the one the seal head is surest of ([`surest_within`]), over the
/// same groups as [`Metrics::regret_at_1`].
///
/// Why: the seal head is calibrated among good grasps, but on a few objects it cannot tell
/// the leaking grasps from the sealing ones (the Rubik's cube's grooves; `docs/experiments.md`,
/// the 2026-12-18 run), and the best-predicted grasp of a group is then, about once in 50 groups, a
/// partial seal costing 10–20 N. Among near-equal predictions a failed seal costs far more
/// than the quality given up, so the surest of them is the better bet.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SurePick {
    /// The tolerance (N) on the predicted quality.
    pub tolerance_n: f64,
    /// Mean regret (N) of the sure pick over the groups.
    pub regret_at_1: f64,
    /// Its 90th percentile over groups (N).
    pub regret_at_1_p90: f64,
    /// Its 90 % bootstrap interval ([`suction_stats::bootstrap_mean_interval`], N).
    pub regret_at_1_ci90: [f64; 2],
    /// Groups whose sure pick's regret is above [`CATASTROPHIC_ABOVE`] N.
    pub catastrophic: u64,
    /// Groups whose best-ranked row's regret is above [`CATASTROPHIC_ABOVE`] N (the same count
    /// for [`Metrics::regret_at_1`], to compare).
    pub best_ranked_catastrophic: u64,
    /// The sure pick checked by the analytic metric on the observed patch
    /// ([`surest_checked`]), where that metric's scores were at hand (`suction-train
    /// evaluate`, the model card, the per-epoch logs and the sweep's members since the 2026-12-18 run).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub checked: Option<CheckedPick>,
}

/// Regret@1 of the sure pick checked by the patch metric ([`surest_checked`]).
///
/// Why: the CNN reads the patch at the cup's scale and cannot see the grooves that make a
/// confident grasp leak; the project's own seal test and QP run on the same observed patch
/// (the `patch-metric` baseline) see some of them. It ranks poorly on its own but, asked only
/// about the few candidates the sure pick chooses among, it vetoes a share of the partial
/// seals for well under a millisecond (`docs/experiments.md`, 2026-12-18).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CheckedPick {
    /// A candidate passes the check when the patch metric scores it below this (N).
    pub check_below_n: f64,
    /// Mean regret (N) over the groups.
    pub regret_at_1: f64,
    /// Its 90th percentile over groups (N).
    pub regret_at_1_p90: f64,
    /// Its 90 % bootstrap interval (N).
    pub regret_at_1_ci90: [f64; 2],
    /// Groups whose pick's regret is above [`CATASTROPHIC_ABOVE`] N.
    pub catastrophic: u64,
    /// Groups where no candidate passed the check (the sure pick itself is taken).
    pub unchecked_groups: u64,
}

pub use suction_plan::config::{CHECK_BELOW_N, SURE_PICK_TOLERANCE_N};
use suction_plan::select::{first_passing, sure_order};
use suction_stats::{bootstrap_mean_interval, quantile, ranks, spearman};

/// A regret above this (N) is a catastrophic pick: a partial seal where a good grasp was
/// promised (a sealed grasp costs at most a few N, an unsealed one `F_N`).
pub const CATASTROPHIC_ABOVE: f64 = 5.0;

/// The sure pick of one group: among the rows of `idx` whose prediction is within
/// `tolerance` of the group's best prediction, the one with the highest seal probability
/// `seal`; ties to the lower prediction, then the lower index. `tolerance = 0` is
/// [`best_ranked`] up to ties of the prediction.
pub fn surest_within(pred: &[f32], seal: &[f32], idx: &[usize], tolerance: f32) -> Option<usize> {
    sure_order(pred, seal, idx, tolerance).first().copied()
}

/// The checked sure pick of one group: the candidates [`surest_within`] chooses among, in its
/// order, and the first whose `check` (N; the patch metric on the observed patch) is below
/// `check_below`; `surest_within`'s pick when none passes. The `bool` says whether one passed.
pub fn surest_checked(
    pred: &[f32],
    seal: &[f32],
    check: &[f32],
    idx: &[usize],
    tolerance: f32,
    check_below: f32,
) -> Option<(usize, bool)> {
    first_passing(&sure_order(pred, seal, idx, tolerance), |i| check[i] < check_below)
}

/// [`SurePick`] of predictions `pred` with seal probabilities `seal` over [`evaluate`]'s
/// groups; with `check` (the patch metric's score of each row, N) also the checked pick
/// ([`CheckedPick`]).
pub fn sure_pick(
    pred: &[f32],
    seal: &[f32],
    check: Option<&[f32]>,
    truth: &Truth,
    opts: &EvalOptions,
) -> SurePick {
    let q = truth.quality;
    assert_eq!((pred.len(), seal.len()), (q.len(), q.len()), "one prediction per row");
    let gs = groups(q.len(), opts.group, opts.min_groups, opts.seed);
    // Each group's candidates, surest first, serve both picks.
    let orders: Vec<Vec<usize>> =
        gs.iter().map(|g| sure_order(pred, seal, g, SURE_PICK_TOLERANCE_N as f32)).collect();
    let sure: Vec<f64> =
        orders.iter().zip(&gs).map(|(o, g)| regret_of(q, o.first().copied(), g)).collect();
    let best: Vec<f64> = gs.iter().map(|g| regret_at_1(pred, q, g)).collect();
    let over = |v: &[f64]| v.iter().filter(|&&r| r > CATASTROPHIC_ABOVE).count() as u64;
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len().max(1) as f64;
    let checked = check.map(|check| {
        assert_eq!(check.len(), q.len(), "one check per row");
        let picks: Vec<Option<(usize, bool)>> =
            orders.iter().map(|o| first_passing(o, |i| check[i] < CHECK_BELOW_N as f32)).collect();
        let regrets: Vec<f64> =
            picks.iter().zip(&gs).map(|(p, g)| regret_of(q, p.map(|(i, _)| i), g)).collect();
        CheckedPick {
            check_below_n: CHECK_BELOW_N,
            regret_at_1: mean(&regrets),
            regret_at_1_p90: quantile(&regrets, 0.9).unwrap_or(0.0),
            regret_at_1_ci90: bootstrap_mean_interval(
                &regrets,
                0.9,
                BOOTSTRAP_RESAMPLES,
                opts.seed,
            ),
            catastrophic: over(&regrets),
            unchecked_groups: picks.iter().filter(|p| matches!(p, Some((_, false)))).count() as u64,
        }
    });
    SurePick {
        tolerance_n: SURE_PICK_TOLERANCE_N,
        regret_at_1: mean(&sure),
        regret_at_1_p90: quantile(&sure, 0.9).unwrap_or(0.0),
        regret_at_1_ci90: bootstrap_mean_interval(&sure, 0.9, BOOTSTRAP_RESAMPLES, opts.seed),
        catastrophic: over(&sure),
        best_ranked_catastrophic: over(&best),
        checked,
    }
}

/// The truth the metrics compare with.
#[derive(Debug, Clone, Copy)]
pub struct Truth<'a> {
    /// Quality (N).
    pub quality: &'a [f32],
    /// `sealed_fraction` of each row.
    pub sealed_fraction: &'a [f32],
}

/// How the metrics are taken.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct EvalOptions {
    /// Eq. 6 is taken over rows whose true quality is at least this (N).
    pub rel_floor: f32,
    /// The unsealed quality `F_N` (N): rows below it are sealed.
    pub f_n: f32,
    /// Candidates per group (2,000, as a planner samples).
    pub group: usize,
    /// Groups at the least: drawn with replacement across groups when the rows are fewer
    /// than `group × min_groups`.
    pub min_groups: usize,
    /// The top-k of the precision (10).
    pub k: usize,
    /// Seed of the group draws.
    pub seed: u64,
}

impl Default for EvalOptions {
    fn default() -> Self {
        Self { rel_floor: 1.0, f_n: 35.0, group: 2000, min_groups: 50, k: 10, seed: 0 }
    }
}

/// Spearman over the rows where `keep` holds.
fn spearman_where(pred: &[f32], truth: &[f32], keep: impl Fn(usize) -> bool) -> f64 {
    let (p, t): (Vec<f32>, Vec<f32>) =
        (0..truth.len()).filter(|&i| keep(i)).map(|i| (pred[i], truth[i])).unzip();
    spearman(&p, &t)
}

/// The groups of `group` row indices the planning metrics average over: disjoint groups in
/// row order when there are rows for at least `min_groups` of them, else `min_groups` groups
/// each drawn without replacement by a seeded sampler (one group of all rows when there are
/// fewer rows than `group`).
pub fn groups(n: usize, group: usize, min_groups: usize, seed: u64) -> Vec<Vec<usize>> {
    if n == 0 {
        return Vec::new();
    }
    if n < group {
        return vec![(0..n).collect()];
    }
    if n / group >= min_groups {
        return (0..n / group).map(|g| (g * group..(g + 1) * group).collect()).collect();
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..min_groups).map(|_| sample(&mut rng, n, group).into_vec()).collect()
}

/// Indices of the `k` lowest values of `v` among `idx`, ties broken by index.
fn best_k(v: &[f32], idx: &[usize], k: usize) -> Vec<usize> {
    let mut s = idx.to_vec();
    s.sort_by(|&a, &b| v[a].total_cmp(&v[b]).then(a.cmp(&b)));
    s.truncate(k.min(s.len()));
    s
}

/// Tie-aware top-`k` precision of one group: the share of the predicted best `k` whose true
/// quality is at most the group's `k`-th best true quality.
pub fn top_k_hits(pred: &[f32], truth: &[f32], idx: &[usize], k: usize) -> f64 {
    let (hits, picked) = top_k_counts(pred, truth, idx, k);
    if picked == 0 { 0.0 } else { hits as f64 / picked as f64 }
}

/// [`top_k_hits`] as counts: the hits among the predicted best `k`, and how many were picked
/// (`k`, or the group's size when smaller).
fn top_k_counts(pred: &[f32], truth: &[f32], idx: &[usize], k: usize) -> (usize, usize) {
    let t = best_k(truth, idx, k);
    let Some(&kth) = t.last() else { return (0, 0) };
    let bar = truth[kth];
    let p = best_k(pred, idx, k);
    (p.iter().filter(|&&i| truth[i] <= bar).count(), p.len())
}

/// Regret@1 of one group: the true quality of the predicted best minus the group's best (N).
pub fn regret_at_1(pred: &[f32], truth: &[f32], idx: &[usize]) -> f64 {
    regret_of(truth, best_ranked(pred, idx), idx)
}

/// The true quality of row `pick` minus the best of `idx` (N); 0 without a pick.
fn regret_of(truth: &[f32], pick: Option<usize>, idx: &[usize]) -> f64 {
    match (pick, best_ranked(truth, idx)) {
        (Some(p), Some(t)) => (truth[p] - truth[t]) as f64,
        _ => 0.0,
    }
}

/// The row of `idx` a planner would execute: the lowest of `v`, ties to the lowest index.
pub fn best_ranked(v: &[f32], idx: &[usize]) -> Option<usize> {
    best_k(v, idx, 1).first().copied()
}

/// Area under the ROC curve of `score` (lower means "positive") for the rows where
/// `positive` holds: the probability that a random positive scores lower than a random
/// negative, ties counting one half. 0.5 when either class is empty.
pub fn auc_lower_is_positive(score: &[f32], positive: &[bool]) -> f64 {
    let r = ranks(score);
    let n_pos = positive.iter().filter(|&&p| p).count() as f64;
    let n_neg = positive.len() as f64 - n_pos;
    if n_pos == 0.0 || n_neg == 0.0 {
        return 0.5;
    }
    // Mann–Whitney: the rank sum of the negatives among all (ascending scores).
    let neg_rank_sum: f64 = r.iter().zip(positive).filter(|(_, p)| !**p).map(|(r, _)| r).sum();
    (neg_rank_sum - n_neg * (n_neg + 1.0) / 2.0) / (n_pos * n_neg)
}

/// Resamples behind [`suction_stats::bootstrap_mean_interval`]'s intervals in [`evaluate`].
pub const BOOTSTRAP_RESAMPLES: usize = 1000;

/// All metrics.
pub fn evaluate(pred: &[f32], truth: &Truth, opts: &EvalOptions) -> Metrics {
    let q = truth.quality;
    assert_eq!(pred.len(), q.len(), "one prediction per row");
    let n = q.len().max(1) as f64;
    let mse = pred.iter().zip(q).map(|(p, t)| ((p - t) as f64).powi(2)).sum::<f64>() / n;
    let abs_error = pred.iter().zip(q).map(|(p, t)| ((p - t) as f64).abs()).sum::<f64>() / n;
    let rel: Vec<f64> = pred
        .iter()
        .zip(q)
        .filter(|(_, t)| **t >= opts.rel_floor)
        .map(|(p, t)| ((p - t) / t).abs() as f64)
        .collect();
    let mean = q.iter().map(|&t| t as f64).sum::<f64>() / n;
    let mse_of_mean = q.iter().map(|&t| (t as f64 - mean).powi(2)).sum::<f64>() / n;
    // Unsealed rows are exactly F_N; anything below it sealed at least once.
    let sealed: Vec<bool> = q.iter().map(|&t| t < opts.f_n - 1e-4).collect();
    let gs = groups(q.len(), opts.group, opts.min_groups, opts.seed);
    // Hits over picks, both counted, rather than the mean of the groups' shares: the same
    // number (the groups are all one size), but exact, so 675 hits of 1,500 read 0.45 and
    // not 0.44999999999999978 against a 0.45 target.
    let counts: Vec<(usize, usize)> = gs.iter().map(|g| top_k_counts(pred, q, g, opts.k)).collect();
    let (hits, picked) = counts.iter().fold((0, 0), |(h, n), (gh, gn)| (h + gh, n + gn));
    let shares: Vec<f64> =
        counts.iter().map(|&(h, n)| if n == 0 { 0.0 } else { h as f64 / n as f64 }).collect();
    let regrets: Vec<f64> = gs.iter().map(|g| regret_at_1(pred, q, g)).collect();
    let interval = |v: &[f64]| bootstrap_mean_interval(v, 0.9, BOOTSTRAP_RESAMPLES, opts.seed);
    let mean_of = |v: &[f64]| v.iter().sum::<f64>() / v.len().max(1) as f64;
    Metrics {
        rows: q.len() as u64,
        mse,
        rmse: mse.sqrt(),
        abs_error,
        rel_error: mean_of(&rel),
        spearman: spearman(pred, q),
        spearman_sealed: spearman_where(pred, q, |i| sealed[i]),
        spearman_fully_sealed: spearman_where(pred, q, |i| truth.sealed_fraction[i] >= 1.0),
        top10_precision: hits as f64 / picked.max(1) as f64,
        regret_at_1: mean_of(&regrets),
        regret_at_1_p90: quantile(&regrets, 0.9).unwrap_or(0.0),
        regret_at_1_ci90: interval(&regrets),
        top10_ci90: interval(&shares),
        groups: gs.len() as u64,
        seal_auc: auc_lower_is_positive(pred, &sealed),
        mse_of_mean,
        accuracy: None,
        sure_pick: None,
    }
}

/// Metrics of a classifier: predicted and true levels (as `f32`); [`evaluate`]'s error and
/// ranking fields are then in levels, and `accuracy` is set.
pub fn evaluate_classes(pred: &[f32], truth: &[f32], sealed_fraction: &[f32]) -> Metrics {
    let hits = pred.iter().zip(truth).filter(|(p, t)| p == t).count();
    let opts = EvalOptions { rel_floor: f32::INFINITY, f_n: f32::INFINITY, ..Default::default() };
    Metrics {
        accuracy: Some(hits as f64 / truth.len().max(1) as f64),
        ..evaluate(pred, &Truth { quality: truth, sealed_fraction }, &opts)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ones(n: usize) -> Vec<f32> {
        vec![1.0; n]
    }

    #[test]
    fn perfect_and_reversed_rankings() {
        let t: Vec<f32> = (0..100).map(|i| i as f32 * 0.3).collect();
        let r: Vec<f32> = t.iter().map(|x| -x).collect();
        let sf = ones(100);
        let truth = Truth { quality: &t, sealed_fraction: &sf };
        let o = EvalOptions::default();
        let m = evaluate(&t, &truth, &o);
        assert!((m.spearman - 1.0).abs() < 1e-12);
        assert_eq!((m.top10_precision, m.regret_at_1), (1.0, 0.0));
        assert_eq!((m.mse, m.abs_error, m.rel_error), (0.0, 0.0, 0.0));
        let m = evaluate(&r, &truth, &o);
        assert!((m.spearman + 1.0).abs() < 1e-12);
        assert_eq!(m.top10_precision, 0.0);
        assert!((m.regret_at_1 - 99.0 * 0.3).abs() < 1e-4); // picks the worst row
    }

    #[test]
    fn ties_get_average_ranks_and_the_floor_filters() {
        assert_eq!(ranks(&[3.0, 1.0, 3.0, 2.0]), vec![3.5, 1.0, 3.5, 2.0]);
        let sf = ones(2);
        let m = evaluate(
            &[0.5, 2.0],
            &Truth { quality: &[0.0, 1.0], sealed_fraction: &sf },
            &EvalOptions::default(),
        );
        assert_eq!(m.rel_error, 1.0); // only the second example counts: |2 − 1| / 1
    }

    #[test]
    fn top_k_counts_tied_rows_as_hits() {
        // Twelve rows share the best true quality: any 10 of them are a perfect answer.
        let mut truth = vec![0.0f32; 12];
        truth.extend((0..88).map(|i| 1.0 + i as f32));
        let idx: Vec<usize> = (0..100).collect();
        let mut pred = truth.clone();
        pred[0] = 50.0; // row 0 ranked poorly; rows 1..=11 remain, ten of them chosen
        assert_eq!(top_k_hits(&pred, &truth, &idx, 10), 1.0);
        // Ranking two non-tied rows first costs two hits.
        pred[20] = -2.0;
        pred[30] = -1.0;
        assert_eq!(top_k_hits(&pred, &truth, &idx, 10), 0.8);
        // Regret: the predicted best (row 20, truth 9) minus the best (0).
        assert_eq!(regret_at_1(&pred, &truth, &idx), 9.0);
    }

    #[test]
    fn the_sure_pick_takes_the_surest_seal_within_the_tolerance() {
        // Row 0 is predicted best but the seal head doubts it (a partial seal, 13 N); row 1
        // is predicted 0.1 N worse and surer; row 2 is surer still but 0.5 N worse.
        let pred = [0.2f32, 0.3, 0.7, 2.0];
        let seal = [0.985f32, 0.995, 0.999, 0.9];
        let idx = [0, 1, 2, 3];
        assert_eq!(surest_within(&pred, &seal, &idx, 0.2), Some(1));
        assert_eq!(surest_within(&pred, &seal, &idx, 0.0), Some(0)); // the best-ranked row
        assert_eq!(surest_within(&pred, &seal, &idx, 1.0), Some(2));
        assert_eq!(surest_within(&pred, &seal, &[], 0.2), None);
        // Equal seal probabilities: the lower prediction, then the lower index.
        assert_eq!(surest_within(&[0.3, 0.2, 0.2], &[0.99; 3], &[0, 1, 2], 0.2), Some(1));

        // Over groups: two groups of 4 with that pattern in the first.
        let quality = [13.0f32, 0.4, 0.6, 2.1, 0.1, 0.5, 0.9, 3.0];
        let pred = [0.2f32, 0.3, 0.7, 2.0, 0.1, 0.25, 0.8, 3.0];
        let seal = [0.985f32, 0.995, 0.999, 0.9, 0.99, 0.999, 0.999, 0.9];
        let sf = ones(8);
        let truth = Truth { quality: &quality, sealed_fraction: &sf };
        let o = EvalOptions { group: 4, min_groups: 2, ..EvalOptions::default() };
        let m = evaluate(&pred, &truth, &o);
        assert!((m.regret_at_1 - (13.0 - 0.4) / 2.0).abs() < 1e-5); // group 1: its best row
        let p = sure_pick(&pred, &seal, None, &truth, &o);
        // Group 0 picks row 1 (0.4 − 0.4 = 0); group 1 row 5 (0.5 − 0.1 = 0.4): 0.2 N mean.
        assert!((p.regret_at_1 - 0.2).abs() < 1e-5, "{p:?}");
        assert_eq!((p.catastrophic, p.best_ranked_catastrophic), (0, 1));
        assert_eq!(p.tolerance_n, SURE_PICK_TOLERANCE_N);
        assert!(p.regret_at_1_ci90[0] <= p.regret_at_1 && p.regret_at_1 <= p.regret_at_1_ci90[1]);
        assert_eq!(p.checked, None);

        // The check: group 0's candidates within 0.2 N are rows 1 and 0 (surest first); the
        // patch metric refuses row 1, so row 0 (13 N) is taken. Group 1's are rows 5 and 4;
        // none passes, so the sure pick (row 5) stays.
        let check = [1.0f32, 4.0, 0.0, 0.0, 9.0, 3.0, 0.0, 0.0];
        let idx = [0, 1, 2, 3];
        assert_eq!(surest_checked(&pred, &seal, &check, &idx, 0.2, 3.0), Some((0, true)));
        assert_eq!(surest_checked(&pred, &seal, &check, &[4, 5, 6, 7], 0.2, 3.0), Some((5, false)));
        assert_eq!(surest_checked(&pred, &seal, &check, &[], 0.2, 3.0), None);
        let c = sure_pick(&pred, &seal, Some(&check), &truth, &o).checked.expect("checked");
        assert!((c.regret_at_1 - (12.6 + 0.4) / 2.0).abs() < 1e-5, "{c:?}");
        assert_eq!((c.catastrophic, c.unchecked_groups, c.check_below_n), (1, 1, CHECK_BELOW_N));
    }

    #[test]
    fn top_k_precision_is_hits_over_picks_exactly() {
        // 150 groups of 20 rows, k = 10: half the groups hit 5 of 10, half 4, so 675 of 1,500.
        // The mean of 150 shares of 0.5 and 0.4 does not sum to 0.45 in floating point.
        let truth: Vec<f32> = (0..3000).map(|i| (i % 20) as f32).collect();
        let pred: Vec<f32> = (0..3000)
            .map(|i| {
                let (g, r) = (i / 20, i % 20);
                let first_miss = if g % 2 == 0 { 5 } else { 4 };
                if (first_miss..10).contains(&r) { 100.0 } else { r as f32 }
            })
            .collect();
        let sf = ones(3000);
        let o = EvalOptions { group: 20, ..Default::default() };
        let m = evaluate(&pred, &Truth { quality: &truth, sealed_fraction: &sf }, &o);
        assert_eq!(m.groups, 150);
        assert_eq!(m.top10_precision, 0.45);
        let shares: Vec<f64> = (0..150).map(|g| if g % 2 == 0 { 0.5 } else { 0.4 }).collect();
        assert_ne!(shares.iter().sum::<f64>() / 150.0, 0.45, "the float trap this avoids");
    }

    #[test]
    fn groups_are_disjoint_when_rows_allow_else_seeded_draws() {
        let g = groups(100_000, 2000, 50, 1);
        assert_eq!(g.len(), 50);
        assert_eq!(g[1][0], 2000);
        let g = groups(5000, 2000, 50, 1);
        assert_eq!(g.len(), 50);
        for grp in &g {
            let mut s = grp.clone();
            s.sort();
            s.dedup();
            assert_eq!(s.len(), 2000, "no row twice within a group");
            assert!(s.iter().all(|&i| i < 5000));
        }
        assert_eq!(g, groups(5000, 2000, 50, 1), "seeded");
        assert_ne!(g, groups(5000, 2000, 50, 2));
        assert_eq!(groups(30, 2000, 50, 1), vec![(0..30).collect::<Vec<_>>()]);
    }

    #[test]
    fn regret_quantile_and_group_mean_on_a_known_case() {
        // 4,000 rows = 2 groups when min_groups is 2; the model is right in the first group
        // and picks a row 5 N worse than the best in the second.
        let truth: Vec<f32> = (0..4000).map(|i| (i % 2000) as f32 * 0.01).collect();
        let mut pred = truth.clone();
        pred[2500] = -1.0; // truth 5.0 in group 2
        let sf = ones(4000);
        let o = EvalOptions { min_groups: 2, ..Default::default() };
        let m = evaluate(&pred, &Truth { quality: &truth, sealed_fraction: &sf }, &o);
        assert_eq!(m.groups, 2);
        assert!((m.regret_at_1 - 2.5).abs() < 1e-5, "{}", m.regret_at_1);
        assert!((m.top10_precision - 0.95).abs() < 1e-12);
    }

    #[test]
    fn bootstrap_interval_brackets_the_mean_and_widens_with_one_outlier() {
        // 50 groups with regret 0.2 N: no spread, so the interval is the point.
        let flat = vec![0.2; 50];
        let [lo, hi] = bootstrap_mean_interval(&flat, 0.9, 1000, 0);
        assert!((lo - 0.2).abs() < 1e-12 && (hi - 0.2).abs() < 1e-12);
        // One catastrophic pick of 13 N among them (mean 0.456): a resample holds it zero
        // times (mean 0.2) about e^-1 of the time, so the lower end is the flat groups' mean,
        // and the upper end holds it at least thrice (0.2 + 3 × 12.8 / 50 = 0.968).
        let mut tail = flat.clone();
        tail[7] = 13.0;
        let [lo, hi] = bootstrap_mean_interval(&tail, 0.9, 1000, 0);
        let mean = tail.iter().sum::<f64>() / 50.0;
        assert!(lo < mean && mean < hi, "{lo} {mean} {hi}");
        assert!((lo - 0.2).abs() < 1e-9, "{lo}");
        assert!(hi >= 0.2 + 3.0 * 12.8 / 50.0 - 1e-9, "{hi}");
        assert_eq!([lo, hi], bootstrap_mean_interval(&tail, 0.9, 1000, 0), "seeded");
        assert_eq!(bootstrap_mean_interval(&[3.0], 0.9, 1000, 0), [3.0, 3.0]);
        // evaluate() fills both intervals, around their means.
        let truth: Vec<f32> = (0..4000).map(|i| (i % 2000) as f32 * 0.01).collect();
        let mut pred = truth.clone();
        pred[2500] = -1.0;
        let sf = ones(4000);
        let o = EvalOptions { min_groups: 2, ..Default::default() };
        let m = evaluate(&pred, &Truth { quality: &truth, sealed_fraction: &sf }, &o);
        let close = |a: [f64; 2], b: [f64; 2]| (a[0] - b[0]).abs() + (a[1] - b[1]).abs() < 1e-5;
        assert!(close(m.regret_at_1_ci90, [0.0, 5.0]), "{:?}", m.regret_at_1_ci90);
        assert!(close(m.top10_ci90, [0.9, 1.0]), "{:?}", m.top10_ci90);
    }

    #[test]
    fn seal_auc_and_subset_spearman() {
        let truth = [35.0, 35.0, 1.0, 2.0, 3.0];
        let sf = [0.0, 0.0, 1.0, 1.0, 0.5];
        let o = EvalOptions::default();
        let t = Truth { quality: &truth, sealed_fraction: &sf };
        let perfect = evaluate(&[30.0, 31.0, 1.0, 2.0, 3.0], &t, &o);
        assert_eq!(perfect.seal_auc, 1.0);
        assert!((perfect.spearman_sealed - 1.0).abs() < 1e-12);
        // Sealed rows ordered backwards, but still below the unsealed ones.
        let m = evaluate(&[30.0, 31.0, 3.0, 2.0, 1.0], &t, &o);
        assert_eq!(m.seal_auc, 1.0);
        assert!((m.spearman_sealed + 1.0).abs() < 1e-12);
        assert!((m.spearman_fully_sealed + 1.0).abs() < 1e-12);
        // One unsealed row predicted best: 3 of 6 pairs lost.
        assert_eq!(evaluate(&[0.0, 31.0, 1.0, 2.0, 3.0], &t, &o).seal_auc, 0.5);
        assert_eq!(auc_lower_is_positive(&[1.0, 1.0], &[true, false]), 0.5);
    }
}
