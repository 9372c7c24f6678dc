//! The statistics every stage reports with, defined once: the training metrics
//! (`suction-train`), the sweeps and noise study (`suction-eval`) and the picking benchmark's
//! tables (`suction-picking`) all take their quantiles, rank correlations and intervals from
//! here, so a number with one name means one thing everywhere.

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// The `q`-quantile of `v` (`q` clamped to `[0, 1]`) by linear interpolation between the
/// order statistics; `None` for an empty slice (the caller says what an empty set reports).
pub fn quantile(v: &[f64], q: f64) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    let x = q.clamp(0.0, 1.0) * (s.len() - 1) as f64;
    let (lo, hi) = (x.floor() as usize, x.ceil() as usize);
    Some(s[lo] + (s[hi] - s[lo]) * (x - lo as f64))
}

/// The mean of `v`, 0 for an empty slice.
pub fn mean(v: &[f64]) -> f64 {
    v.iter().sum::<f64>() / v.len().max(1) as f64
}

/// The ranks of `v` (1-based; ties get the mean of their ranks), as Spearman's correlation
/// takes them.
pub fn ranks(v: &[f32]) -> Vec<f64> {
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

/// Pearson's correlation of `a` and `b`; 0 when either is empty or constant.
pub fn pearson(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len() as f64;
    if a.is_empty() {
        return 0.0;
    }
    let (ma, mb) = (a.iter().sum::<f64>() / n, b.iter().sum::<f64>() / n);
    let (mut sab, mut saa, mut sbb) = (0.0, 0.0, 0.0);
    for (x, y) in a.iter().zip(b) {
        sab += (x - ma) * (y - mb);
        saa += (x - ma).powi(2);
        sbb += (y - mb).powi(2);
    }
    if saa == 0.0 || sbb == 0.0 { 0.0 } else { sab / (saa * sbb).sqrt() }
}

/// Spearman's rank correlation: Pearson's of the [`ranks`].
pub fn spearman(a: &[f32], b: &[f32]) -> f64 {
    pearson(&ranks(a), &ranks(b))
}

/// Kendall's τ-b between two scorings of the same items (ties on either side handled), in
/// `[−1, 1]`; 0 when either side is constant. O(n²): fine for thousands of items.
pub fn kendall_tau_b(a: &[f32], b: &[f32]) -> f64 {
    let n = a.len().min(b.len());
    let (mut concordant, mut discordant, mut tie_a, mut tie_b) = (0i64, 0i64, 0i64, 0i64);
    for i in 0..n {
        for j in i + 1..n {
            let da = a[i].total_cmp(&a[j]) as i32;
            let db = b[i].total_cmp(&b[j]) as i32;
            match (da, db) {
                (0, 0) => {}
                (0, _) => tie_a += 1,
                (_, 0) => tie_b += 1,
                _ if da == db => concordant += 1,
                _ => discordant += 1,
            }
        }
    }
    let denom = (((concordant + discordant + tie_a) as f64)
        * ((concordant + discordant + tie_b) as f64))
        .sqrt();
    if denom == 0.0 { 0.0 } else { (concordant - discordant) as f64 / denom }
}

/// The 95 % Wilson score interval of `k` successes in `n` trials, as fractions; `[0, 1]` for
/// no trials.
pub fn wilson(k: usize, n: usize) -> [f64; 2] {
    if n == 0 {
        return [0.0, 1.0];
    }
    let (z, n_f) = (1.959_964, n as f64);
    let p = k as f64 / n_f;
    let denom = 1.0 + z * z / n_f;
    let centre = (p + z * z / (2.0 * n_f)) / denom;
    let half = z * (p * (1.0 - p) / n_f + z * z / (4.0 * n_f * n_f)).sqrt() / denom;
    [(centre - half).max(0.0), (centre + half).min(1.0)]
}

/// Percentile-bootstrap interval of the mean of `v` at `level` (0.9: the 5th and 95th
/// percentiles of the means of `resamples` resamples of `v` with replacement, drawn from
/// `seed`). `[mean, mean]` for fewer than two values.
///
/// Read it as the spread of the mean over another draw of as many values. Where the values
/// overlap (seeded draws from a small set) it is too narrow, and a tail event that no value
/// caught cannot widen it.
pub fn bootstrap_mean_interval(v: &[f64], level: f64, resamples: usize, seed: u64) -> [f64; 2] {
    let m = mean(v);
    if v.len() < 2 || resamples == 0 {
        return [m, m];
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let means: Vec<f64> = (0..resamples)
        .map(|_| {
            (0..v.len()).map(|_| v[rng.random_range(0..v.len())]).sum::<f64>() / v.len() as f64
        })
        .collect();
    let tail = (1.0 - level.clamp(0.0, 1.0)) / 2.0;
    let q = |p| quantile(&means, p).expect("resamples > 0");
    [q(tail), q(1.0 - tail)]
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn quantiles_interpolate_and_an_empty_set_has_none() {
        assert_eq!(quantile(&[0.0, 5.0], 0.9), Some(4.5));
        assert_eq!(quantile(&[3.0, 1.0, 2.0], 0.5), Some(2.0));
        assert_eq!(quantile(&[1.0, 2.0], 7.0), Some(2.0));
        assert_eq!(quantile(&[], 0.5), None);
    }

    #[test]
    fn ties_share_their_mean_rank() {
        assert_eq!(ranks(&[3.0, 1.0, 3.0, 2.0]), vec![3.5, 1.0, 3.5, 2.0]);
        assert_eq!(spearman(&[1.0, 2.0, 3.0], &[10.0, 20.0, 30.0]), 1.0);
        assert_eq!(spearman(&[1.0, 2.0, 3.0], &[5.0, 5.0, 5.0]), 0.0);
    }

    #[test]
    fn kendall_on_known_cases() {
        let a = [1.0, 2.0, 3.0, 4.0, 5.0];
        assert_eq!(kendall_tau_b(&a, &a), 1.0);
        assert_eq!(kendall_tau_b(&a, &[5.0, 4.0, 3.0, 2.0, 1.0]), -1.0);
        assert!((kendall_tau_b(&a, &[1.0, 2.0, 3.0, 5.0, 4.0]) - 0.8).abs() < 1e-12);
        let t = kendall_tau_b(&[1.0, 2.0, 3.0, 4.0], &[1.0, 1.0, 2.0, 2.0]);
        assert!((t - 4.0 / 24f64.sqrt()).abs() < 1e-12, "{t}");
        assert_eq!(kendall_tau_b(&a, &[2.0; 5]), 0.0);
    }

    #[test]
    fn wilson_interval_brackets_the_rate_and_narrows_with_n() {
        let [lo, hi] = wilson(8, 10);
        assert!(lo < 0.8 && 0.8 < hi);
        let [lo2, hi2] = wilson(80, 100);
        assert!(hi2 - lo2 < hi - lo);
        assert_eq!(wilson(0, 0), [0.0, 1.0]);
        let [lo3, hi3] = wilson(10, 10);
        assert!(hi3 > 0.9999 && lo3 > 0.6, "{lo3} {hi3}");
    }

    #[test]
    fn the_bootstrap_interval_brackets_the_mean_and_is_reproducible() {
        let v: Vec<f64> = (0..50).map(|i| (i % 7) as f64).collect();
        let [lo, hi] = bootstrap_mean_interval(&v, 0.9, 1000, 3);
        assert!(lo < mean(&v) && mean(&v) < hi);
        assert_eq!(bootstrap_mean_interval(&v, 0.9, 1000, 3), [lo, hi]);
        assert_eq!(bootstrap_mean_interval(&[2.0], 0.9, 1000, 3), [2.0, 2.0]);
    }

    proptest! {
        /// τ-b is symmetric, in [−1, 1], and unchanged by a monotone map of either side.
        #[test]
        fn kendall_is_symmetric_bounded_and_rank_based(
            a in prop::collection::vec(-100i32..100, 2..40),
            b in prop::collection::vec(-100i32..100, 2..40),
        ) {
            let n = a.len().min(b.len());
            let a: Vec<f32> = a[..n].iter().map(|&x| x as f32).collect();
            let b: Vec<f32> = b[..n].iter().map(|&x| x as f32).collect();
            let t = kendall_tau_b(&a, &b);
            prop_assert!((-1.0..=1.0).contains(&t));
            prop_assert!((t - kendall_tau_b(&b, &a)).abs() < 1e-12);
            let a3: Vec<f32> = a.iter().map(|x| x * 3.0 + 1.0).collect();
            prop_assert!((t - kendall_tau_b(&a3, &b)).abs() < 1e-12);
        }
    }
}
