//! The noise study's fits: least-squares polynomial fits and their monotonicity (Fig. 10),
//! top-k overlap and bias (how much a ranking changes under noise). The general statistics
//! (Kendall's τ-b, Spearman, quantiles, intervals) are `suction_stats`'.

use nalgebra::{DMatrix, DVector};

/// A polynomial fitted on `[x_min, x_max]`, stored in the scaled variable
/// `t = (2x − x_min − x_max) / (x_max − x_min) ∈ [−1, 1]` (well conditioned at degree 5).
#[derive(Debug, Clone, PartialEq)]
pub struct PolyFit {
    /// Coefficients of `t⁰, t¹, …`.
    pub coefficients: Vec<f64>,
    /// Lower end of the fitted range.
    pub x_min: f64,
    /// Upper end of the fitted range.
    pub x_max: f64,
}

impl PolyFit {
    /// Least-squares fit of degree `degree` to `(x, y)`. `None` with fewer than `degree + 1`
    /// points or a zero-width range.
    pub fn fit(x: &[f64], y: &[f64], degree: usize) -> Option<Self> {
        let n = x.len().min(y.len());
        let x_min = x.iter().copied().fold(f64::INFINITY, f64::min);
        let x_max = x.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        if n < degree + 1 || x_max.partial_cmp(&x_min) != Some(std::cmp::Ordering::Greater) {
            return None;
        }
        let scale = |v: f64| (2.0 * v - x_min - x_max) / (x_max - x_min);
        let a = DMatrix::from_fn(n, degree + 1, |i, j| scale(x[i]).powi(j as i32));
        let b = DVector::from_column_slice(&y[..n]);
        let c = a.svd(true, true).solve(&b, 1e-12).ok()?;
        Some(Self { coefficients: c.iter().copied().collect(), x_min, x_max })
    }

    fn t(&self, x: f64) -> f64 {
        (2.0 * x - self.x_min - self.x_max) / (self.x_max - self.x_min)
    }

    /// The fitted value at `x`.
    pub fn eval(&self, x: f64) -> f64 {
        let t = self.t(x);
        self.coefficients.iter().rev().fold(0.0, |acc, c| acc * t + c)
    }

    /// The derivative `dy/dx` at `x`.
    pub fn slope(&self, x: f64) -> f64 {
        let t = self.t(x);
        let dt = self
            .coefficients
            .iter()
            .enumerate()
            .skip(1)
            .rev()
            .fold(0.0, |acc, (j, c)| acc * t + j as f64 * c);
        dt * 2.0 / (self.x_max - self.x_min)
    }

    /// The smallest slope over the fitted range, on a grid of `samples` points (ends included).
    pub fn min_slope(&self, samples: usize) -> f64 {
        let n = samples.max(2);
        (0..n)
            .map(|i| self.slope(self.x_min + (self.x_max - self.x_min) * i as f64 / (n - 1) as f64))
            .fold(f64::INFINITY, f64::min)
    }

    /// Whether the fit is increasing over the whole range: its slope is positive at every one
    /// of 10,001 points across it (a degree-5 fit has at most 4 turning points, far coarser
    /// than this grid).
    pub fn is_increasing(&self) -> bool {
        self.min_slope(10_001) > 0.0
    }
}

/// The share of the best `k` (lowest scores) under `reference` that stay among the best `k`
/// under `other`, averaged over the given groups of item indices.
pub fn top_k_overlap(reference: &[f32], other: &[f32], k: usize, groups: &[Vec<usize>]) -> f64 {
    let best = |v: &[f32], g: &[usize]| {
        let mut idx = g.to_vec();
        idx.sort_by(|&x, &y| v[x].total_cmp(&v[y]).then(x.cmp(&y)));
        idx.truncate(k.min(idx.len()));
        idx
    };
    let mut total = 0.0;
    for g in groups {
        let (r, o) = (best(reference, g), best(other, g));
        total += r.iter().filter(|i| o.contains(i)).count() as f64 / r.len().max(1) as f64;
    }
    total / groups.len().max(1) as f64
}

/// Mean of `pred − truth`.
pub fn mean_bias(pred: &[f32], truth: &[f32]) -> f64 {
    let n = pred.len().min(truth.len()).max(1) as f64;
    pred.iter().zip(truth).map(|(p, t)| (p - t) as f64).sum::<f64>() / n
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_polynomial_is_recovered_exactly() {
        // y = 2 − x + 0.5 x³ on [−2, 3]: the degree-5 fit reproduces it everywhere.
        let f = |x: f64| 2.0 - x + 0.5 * x.powi(3);
        let x: Vec<f64> = (0..50).map(|i| -2.0 + 5.0 * i as f64 / 49.0).collect();
        let y: Vec<f64> = x.iter().map(|&v| f(v)).collect();
        let p = PolyFit::fit(&x, &y, 5).unwrap();
        for v in [-2.0, -0.3, 1.7, 3.0] {
            assert!((p.eval(v) - f(v)).abs() < 1e-9, "{v}");
            let slope = -1.0 + 1.5 * v * v;
            assert!((p.slope(v) - slope).abs() < 1e-8, "slope at {v}");
        }
        // Its slope is −1 at 0: not increasing over the range.
        assert!(!p.is_increasing());
        assert!((p.min_slope(10_001) + 1.0).abs() < 1e-6);
    }

    #[test]
    fn monotonicity_on_noisy_synthetic_data() {
        use rand::{RngExt, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let x: Vec<f64> = (0..2000).map(|i| i as f64 / 100.0).collect();
        // Increasing with noise: y = x + 0.02 x² + N-ish(0, 0.5).
        let up: Vec<f64> =
            x.iter().map(|&v| v + 0.02 * v * v + rng.random_range(-0.5..0.5)).collect();
        assert!(PolyFit::fit(&x, &up, 5).unwrap().is_increasing());
        // Rises then falls (a parabola peaking at x = 12): not increasing.
        let hump: Vec<f64> =
            x.iter().map(|&v| -(v - 12.0).powi(2) + rng.random_range(-0.5..0.5)).collect();
        assert!(!PolyFit::fit(&x, &hump, 5).unwrap().is_increasing());
        // Flat plus noise has no systematic trend: near-zero slope, likely negative somewhere.
        assert!(PolyFit::fit(&x[..5], &up[..5], 5).is_none(), "too few points");
        assert!(PolyFit::fit(&[1.0; 10], &up[..10], 2).is_none(), "zero-width range");
    }

    #[test]
    fn top_k_overlap_counts_kept_members() {
        let r = [0.0, 1.0, 2.0, 3.0, 4.0, 5.0];
        let o = [0.0, 9.0, 2.0, 3.0, 4.0, 5.0]; // item 1 leaves the best 2
        let groups = vec![(0..6).collect::<Vec<_>>()];
        assert_eq!(top_k_overlap(&r, &r, 2, &groups), 1.0);
        assert_eq!(top_k_overlap(&r, &o, 2, &groups), 0.5);
        assert_eq!(mean_bias(&[2.0, 4.0], &[1.0, 1.0]), 2.0);
    }
}
