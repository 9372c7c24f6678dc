//! Monotone calibration of a regressor's predictions, fitted on the validation split once
//! training ends (`[recipe] calibrate`).
//!
//! The ranking term orders the good grasps better and pulls the predictions off the labels'
//! scale (relative error 0.19 → 0.21 in `docs/experiments.md`). A planner uses only the order; a
//! person reading "0.8 N" uses the value. The calibration is a strictly increasing
//! piecewise-linear map from the network's prediction to newtons, fitted by isotonic
//! regression of the validation labels on the predictions under the paper's relative error
//! (Eq. 6). Because it is strictly increasing, every ranking metric (Spearman, top-10,
//! regret@1, seal AUC) is unchanged by construction; only the errors move.

use serde::{Deserialize, Serialize};

/// Rows per initial block of the isotonic fit: the map has at most one knot per this many
/// validation rows, so one odd label cannot bend it. Fewer on a small split, which still
/// gets [`MIN_BLOCKS`] blocks.
pub const BLOCK_ROWS: usize = 64;

/// Initial blocks the fit starts from at least (when the split has that many rows).
pub const MIN_BLOCKS: usize = 50;

/// A strictly increasing map from predicted to calibrated quality (N).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Calibration {
    /// Knots `[prediction, calibrated]` (N), both coordinates strictly increasing; linear
    /// between knots.
    pub knots: Vec<[f32; 2]>,
    /// `F_N` (N): above the last knot the map runs to `(F_N, F_N)`.
    pub f_n: f32,
}

/// A block of the pool-adjacent-violators fit: rows contiguous in prediction order.
struct Block {
    /// `(label, weight)`, sorted by label.
    labels: Vec<(f32, f32)>,
    pred_sum: f64,
    value: f32,
}

impl Block {
    fn new(mut labels: Vec<(f32, f32)>, pred_sum: f64) -> Self {
        labels.sort_by(|a, b| a.0.total_cmp(&b.0));
        let value = weighted_median(&labels);
        Self { labels, pred_sum, value }
    }

    fn x(&self) -> f64 {
        self.pred_sum / self.labels.len() as f64
    }

    fn merge(self, other: Block) -> Block {
        let mut labels = self.labels;
        labels.extend(other.labels);
        Block::new(labels, self.pred_sum + other.pred_sum)
    }
}

/// The lower weighted median of `(value, weight)` sorted by value: the constant that
/// minimises `Σ w |v − c|`.
fn weighted_median(sorted: &[(f32, f32)]) -> f32 {
    let total: f64 = sorted.iter().map(|&(_, w)| w as f64).sum();
    let mut acc = 0.0;
    for &(v, w) in sorted {
        acc += w as f64;
        if acc >= total / 2.0 {
            return v;
        }
    }
    sorted.last().map_or(0.0, |&(v, _)| v)
}

impl Calibration {
    /// Fits the map on predictions `pred` and labels `truth` (N): the monotone function of the
    /// prediction with the least mean relative error `|ĉ − q| / max(q, floor)` (Eq. 6 with
    /// its floor), by pool-adjacent violators over blocks of [`BLOCK_ROWS`] rows (at most) with weighted
    /// medians. `None` when fewer than two knots remain (too few rows, or predictions that
    /// carry no order), where a calibration could only flatten the ranking.
    pub fn fit(pred: &[f32], truth: &[f32], floor: f32, f_n: f32) -> Option<Self> {
        let mut rows: Vec<(f32, f32)> = pred
            .iter()
            .zip(truth)
            .filter(|(p, t)| p.is_finite() && t.is_finite())
            .map(|(&p, &t)| (p, t))
            .collect();
        rows.sort_by(|a, b| a.0.total_cmp(&b.0));
        let floor = floor.max(1e-3);
        let mut stack: Vec<Block> = Vec::new();
        for chunk in rows.chunks((rows.len() / MIN_BLOCKS).clamp(1, BLOCK_ROWS)) {
            let labels = chunk.iter().map(|&(_, t)| (t, 1.0 / t.max(floor))).collect();
            let mut block = Block::new(labels, chunk.iter().map(|&(p, _)| p as f64).sum());
            // Merge while the order is violated (or tied: the knots must rise strictly).
            while let Some(prev) = stack.pop() {
                if prev.value >= block.value || prev.x() >= block.x() {
                    block = prev.merge(block);
                } else {
                    stack.push(prev);
                    break;
                }
            }
            stack.push(block);
        }
        let knots: Vec<[f32; 2]> = stack.iter().map(|b| [b.x() as f32, b.value]).collect();
        // f32 rounding of the block means could tie two knots; keep the map strictly rising.
        let rising = knots.windows(2).all(|w| w[1][0] > w[0][0] && w[1][1] > w[0][1]);
        (knots.len() >= 2 && rising).then_some(Self { knots, f_n })
    }

    /// [`Calibration::apply`] to every prediction in place.
    pub fn apply_all(&self, pred: &mut [f32]) {
        pred.iter_mut().for_each(|p| *p = self.apply(*p));
    }

    /// The calibrated quality (N) of prediction `p` (N).
    pub fn apply(&self, p: f32) -> f32 {
        let k = &self.knots;
        let slope = |a: [f32; 2], b: [f32; 2]| (b[1] - a[1]) / (b[0] - a[0]);
        let (first, last) = (k[0], k[k.len() - 1]);
        if p <= first[0] {
            // Toward (0, 0) when the first knot is positive, so a prediction of 0 stays 0.
            return if first[0] > 0.0 && first[1] > 0.0 {
                first[1] * p / first[0]
            } else {
                first[1] + (p - first[0]) * slope(first, k[1])
            };
        }
        if p >= last[0] {
            let s = if last[0] < self.f_n && last[1] < self.f_n {
                slope(last, [self.f_n, self.f_n])
            } else {
                slope(k[k.len() - 2], last)
            };
            return last[1] + (p - last[0]) * s;
        }
        let i = k.partition_point(|knot| knot[0] <= p); // k[i - 1][0] <= p < k[i][0]
        let (a, b) = (k[i - 1], k[i]);
        a[1] + (p - a[0]) * slope(a, b)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn a_prediction_off_by_a_factor_is_put_back_on_scale() {
        // Labels are twice the predictions: the calibrated value is the label again.
        let pred: Vec<f32> = (0..2000).map(|i| 0.01 + i as f32 * 0.0085).collect();
        let truth: Vec<f32> = pred.iter().map(|p| 2.0 * p).collect();
        let c = Calibration::fit(&pred, &truth, 1.0, 35.0).unwrap();
        for &p in &[0.5f32, 3.0, 10.0, 16.0] {
            let got = c.apply(p);
            assert!((got - 2.0 * p).abs() < 0.05 * 2.0 * p, "{p} -> {got}");
        }
    }

    #[test]
    fn the_fit_is_the_weighted_median_of_a_block_under_relative_error() {
        // A block of rows with one prediction and labels 1, 2 and 10 N (weights 1, 1/2 and
        // 1/10): its relative error is least at 1 N, the weighted median, not at the mean.
        // A second block above it, as one block alone gives no map.
        let n = BLOCK_ROWS * MIN_BLOCKS / 2;
        let mut pred = vec![1.0f32; n];
        let mut truth: Vec<f32> = (0..n).map(|i| [1.0, 2.0, 10.0][i % 3]).collect();
        pred.extend(vec![30.0f32; n]);
        truth.extend(vec![35.0f32; n]);
        let c = Calibration::fit(&pred, &truth, 1.0, 35.0).unwrap();
        assert_eq!(c.knots, vec![[1.0, 1.0], [30.0, 35.0]]);
        assert_eq!(c.apply(0.5), 0.5);
        assert!((c.apply(15.5) - 18.0).abs() < 1e-4);
    }

    #[test]
    fn no_map_from_predictions_that_carry_no_order() {
        let pred = vec![3.0f32; 500];
        let truth: Vec<f32> = (0..500).map(|i| (i % 35) as f32).collect();
        assert!(Calibration::fit(&pred, &truth, 1.0, 35.0).is_none());
        assert!(Calibration::fit(&[], &[], 1.0, 35.0).is_none());
    }

    proptest! {
        /// Whatever it is fitted on, the map never reverses two predictions (and strictly
        /// separates any two that are not within f32 rounding of each other), so it leaves
        /// every ranking metric as it was.
        #[test]
        fn the_map_keeps_the_order_of_predictions(
            rows in prop::collection::vec((0.0f32..35.0, 0.0f32..35.0), 0..600),
            probes in prop::collection::vec(-1.0f32..40.0, 2..50),
        ) {
            let (pred, truth): (Vec<f32>, Vec<f32>) = rows.into_iter().unzip();
            if let Some(c) = Calibration::fit(&pred, &truth, 1.0, 35.0) {
                let mut probes = probes;
                probes.sort_by(f32::total_cmp);
                for w in probes.windows(2) {
                    prop_assert!(c.apply(w[0]) <= c.apply(w[1]), "{:?} -> {} {}", w, c.apply(w[0]), c.apply(w[1]));
                }
                for w in c.knots.windows(2) {
                    prop_assert!(w[0][0] < w[1][0] && w[0][1] < w[1][1], "knots {:?}", c.knots);
                }
            }
        }
    }
}
