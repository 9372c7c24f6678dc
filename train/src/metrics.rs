//! Held-out metrics: MSE, absolute error (Eq. 5), relative error (Eq. 6), Spearman rank
//! correlation and the precision of the top 10 of 2,000.

use serde::{Deserialize, Serialize};

/// Metrics of predictions against truth (both in N).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Metrics {
    /// Mean squared error (N²).
    pub mse: f64,
    /// Mean absolute error (N), Eq. 5.
    pub abs_error: f64,
    /// Mean of `|pred − true| / true` over examples with `true >= floor`, Eq. 6.
    pub rel_error: f64,
    /// Spearman rank correlation (ties get their average rank).
    pub spearman: f64,
    /// How many of the 10 truly best (lowest-quality) grasps of 2,000 are among the 10 the
    /// model ranks best, averaged over disjoint groups of 2,000 (a smaller set is one group).
    pub top10_precision: f64,
    /// MSE of always predicting the mean of the truth (the baseline to beat).
    pub mse_of_mean: f64,
    /// For a classifier (predictions and truth are levels): the share predicted exactly.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub accuracy: Option<f64>,
}

fn ranks(v: &[f32]) -> Vec<f64> {
    let mut idx: Vec<usize> = (0..v.len()).collect();
    idx.sort_by(|&a, &b| v[a].total_cmp(&v[b]));
    let mut r = vec![0.0; v.len()];
    let mut i = 0;
    while i < idx.len() {
        let mut j = i;
        while j + 1 < idx.len() && v[idx[j + 1]] == v[idx[i]] {
            j += 1;
        }
        let avg = (i + j) as f64 / 2.0 + 1.0;
        for &k in &idx[i..=j] {
            r[k] = avg;
        }
        i = j + 1;
    }
    r
}

/// Pearson correlation.
fn pearson(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len() as f64;
    let (ma, mb) = (a.iter().sum::<f64>() / n, b.iter().sum::<f64>() / n);
    let (mut sab, mut saa, mut sbb) = (0.0, 0.0, 0.0);
    for (x, y) in a.iter().zip(b) {
        sab += (x - ma) * (y - mb);
        saa += (x - ma).powi(2);
        sbb += (y - mb).powi(2);
    }
    if saa == 0.0 || sbb == 0.0 { 0.0 } else { sab / (saa * sbb).sqrt() }
}

/// Spearman rank correlation.
pub fn spearman(pred: &[f32], truth: &[f32]) -> f64 {
    pearson(&ranks(pred), &ranks(truth))
}

/// Top-`k` precision in groups of `group`: the share of the true best `k` (lowest quality)
/// that the prediction also puts in its best `k`.
pub fn top_k_precision(pred: &[f32], truth: &[f32], k: usize, group: usize) -> f64 {
    let n = pred.len();
    if n == 0 {
        return 0.0;
    }
    let groups = (n / group).max(1);
    let mut total = 0.0;
    for g in 0..groups {
        let range = if groups == 1 { 0..n } else { g * group..(g + 1) * group };
        let best = |v: &[f32]| {
            let mut idx: Vec<usize> = range.clone().collect();
            idx.sort_by(|&a, &b| v[a].total_cmp(&v[b]).then(a.cmp(&b)));
            idx.truncate(k.min(idx.len()));
            idx
        };
        let (t, p) = (best(truth), best(pred));
        let hit = t.iter().filter(|i| p.contains(i)).count();
        total += hit as f64 / t.len().max(1) as f64;
    }
    total / groups as f64
}

/// All metrics.
pub fn evaluate(pred: &[f32], truth: &[f32], floor: f32) -> Metrics {
    let n = truth.len().max(1) as f64;
    let mse = pred.iter().zip(truth).map(|(p, t)| ((p - t) as f64).powi(2)).sum::<f64>() / n;
    let abs_error = pred.iter().zip(truth).map(|(p, t)| ((p - t) as f64).abs()).sum::<f64>() / n;
    let rel: Vec<f64> = pred
        .iter()
        .zip(truth)
        .filter(|(_, t)| **t >= floor)
        .map(|(p, t)| ((p - t) / t).abs() as f64)
        .collect();
    let mean = truth.iter().map(|&t| t as f64).sum::<f64>() / n;
    let mse_of_mean = truth.iter().map(|&t| (t as f64 - mean).powi(2)).sum::<f64>() / n;
    Metrics {
        mse,
        abs_error,
        rel_error: rel.iter().sum::<f64>() / rel.len().max(1) as f64,
        spearman: spearman(pred, truth),
        top10_precision: top_k_precision(pred, truth, 10, 2000),
        mse_of_mean,
        accuracy: None,
    }
}

/// Metrics of a classifier: predicted and true levels (as `f32`); [`evaluate`]'s fields are
/// then in levels, and `accuracy` is set.
pub fn evaluate_levels(pred: &[f32], truth: &[f32]) -> Metrics {
    let hits = pred.iter().zip(truth).filter(|(p, t)| p == t).count();
    Metrics {
        accuracy: Some(hits as f64 / truth.len().max(1) as f64),
        ..evaluate(pred, truth, f32::INFINITY)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn perfect_and_reversed_rankings() {
        let t: Vec<f32> = (0..100).map(|i| i as f32).collect();
        let r: Vec<f32> = t.iter().map(|x| -x).collect();
        assert!((spearman(&t, &t) - 1.0).abs() < 1e-12);
        assert!((spearman(&r, &t) + 1.0).abs() < 1e-12);
        assert_eq!(top_k_precision(&t, &t, 10, 2000), 1.0);
        assert_eq!(top_k_precision(&r, &t, 10, 2000), 0.0);
        let m = evaluate(&t, &t, 1.0);
        assert_eq!((m.mse, m.abs_error, m.rel_error), (0.0, 0.0, 0.0));
    }

    #[test]
    fn ties_get_average_ranks_and_the_floor_filters() {
        assert_eq!(ranks(&[3.0, 1.0, 3.0, 2.0]), vec![3.5, 1.0, 3.5, 2.0]);
        let m = evaluate(&[0.5, 2.0], &[0.0, 1.0], 1.0);
        assert_eq!(m.rel_error, 1.0); // only the second example counts: |2 − 1| / 1
    }
}
