//! The trees' hand features of one patch: plane and quadratic fits over the cells inside the
//! cup, extremes, the rim, misses, and the 121 heights.

use crate::input::{CELLS, GRID, Z_CLIP, estimate_radius_mm};
use std::sync::OnceLock;
use suction_schema::PATCH_LEN;

/// Features per patch ([`features`]): 23 summaries and the 121 heights.
pub const FEATURES: usize = SUMMARY_FEATURES + CELLS;
const SUMMARY_FEATURES: usize = 23;

/// The fixed least-squares machinery over the cells inside the cup.
struct Fits {
    /// Indices (into a channel) of the cells within one cup radius of the centre.
    inside: Vec<usize>,
    /// Of `inside`, the positions on the outer ring (beyond 0.75 r).
    ring: Vec<usize>,
    /// `[gx, gy, 1]` per inside cell (grid in cup radii).
    plane_basis: Vec<[f64; 3]>,
    /// The plane fit's pseudo-inverse, `3 × inside`.
    plane_pinv: Vec<[f64; 3]>,
    /// `[gx², gy², gx gy, gx, gy, 1]` per inside cell.
    quad_basis: Vec<[f64; 6]>,
    /// The quadratic fit's pseudo-inverse, `6 × inside`.
    quad_pinv: Vec<[f64; 6]>,
}

fn pinv<const K: usize>(basis: &[[f64; K]]) -> Vec<[f64; K]> {
    let a = nalgebra::DMatrix::from_fn(basis.len(), K, |i, j| basis[i][j]);
    let p =
        (a.transpose() * &a).try_inverse().expect("the cup's cells span the basis") * a.transpose();
    (0..basis.len()).map(|i| std::array::from_fn(|k| p[(k, i)])).collect()
}

/// Least-squares coefficients of heights `z` from a fit's pseudo-inverse.
fn solve<const K: usize>(pinv: &[[f64; K]], z: &[f64]) -> [f64; K] {
    std::array::from_fn(|k| pinv.iter().zip(z).map(|(p, v)| p[k] * v).sum())
}

/// What is left of heights `z` after the fit `c` over `basis`.
fn residuals<const K: usize>(basis: &[[f64; K]], c: &[f64; K], z: &[f64]) -> Vec<f64> {
    basis.iter().zip(z).map(|(b, v)| v - b.iter().zip(c).map(|(x, y)| x * y).sum::<f64>()).collect()
}

fn fits() -> &'static Fits {
    static FITS: OnceLock<Fits> = OnceLock::new();
    FITS.get_or_init(|| {
        let half = (GRID / 2) as f64;
        let (mut inside, mut ring, mut plane_basis, mut quad_basis) =
            (vec![], vec![], vec![], vec![]);
        for row in 0..GRID {
            for col in 0..GRID {
                let (gx, gy) = ((col as f64 - half) / half, (row as f64 - half) / half);
                let rad = gx.hypot(gy);
                if rad > 1.0 + 1e-9 {
                    continue;
                }
                if rad > 0.75 {
                    ring.push(inside.len());
                }
                inside.push(row * GRID + col);
                plane_basis.push([gx, gy, 1.0]);
                quad_basis.push([gx * gx, gy * gy, gx * gy, gx, gy, 1.0]);
            }
        }
        let (plane_pinv, quad_pinv) = (pinv(&plane_basis), pinv(&quad_basis));
        Fits { inside, ring, plane_basis, plane_pinv, quad_basis, quad_pinv }
    })
}

/// The trees' features of one raw patch (363 values, mm; the schema's layout), from the patch
/// alone: the cup radius (mm, [`estimate_radius_mm`]), then over the heights inside the cup
/// in cup radii (clipped to ±[`Z_CLIP`], as the CNN sees them) the least-squares plane
/// (3 coefficients, slope, tilt, residual rms / max / min), the quadratic fit (6
/// coefficients, residual rms and largest magnitude), min / max / standard deviation, the
/// range of the plane residual over the outer ring (a raised rim), the cells more than 1 r
/// below the centre (a miss) and the plane-fit baseline's answer over `F_N` (2 for a miss);
/// then the 121 heights.
pub fn features(patch: &[f32]) -> [f32; FEATURES] {
    let f = fits();
    let r = estimate_radius_mm(patch).max(1e-3);
    let mut out = [0f32; FEATURES];
    let z: Vec<f64> =
        (0..CELLS).map(|k| (patch[2 * CELLS + k] / r).clamp(-Z_CLIP, Z_CLIP) as f64).collect();
    let zi: Vec<f64> = f.inside.iter().map(|&k| z[k]).collect();
    let n = zi.len() as f64;
    let (c1, c2) = (solve(&f.plane_pinv, &zi), solve(&f.quad_pinv, &zi));
    let (res1, res2) = (residuals(&f.plane_basis, &c1, &zi), residuals(&f.quad_basis, &c2, &zi));
    let rms = |v: &[f64]| (v.iter().map(|x| x * x).sum::<f64>() / n).sqrt();
    let max = |v: &[f64]| v.iter().copied().fold(f64::MIN, f64::max);
    let min = |v: &[f64]| v.iter().copied().fold(f64::MAX, f64::min);
    let slope = c1[0].hypot(c1[1]);
    let tilt = slope.atan();
    let mean = zi.iter().sum::<f64>() / n;
    let std = (zi.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n).sqrt();
    let ring: Vec<f64> = f.ring.iter().map(|&i| res1[i]).collect();
    let misses = zi.iter().filter(|&&v| v < -1.0).count() as f64;
    let plane_fit = if misses > 0.0 { 2.0 } else { 2.0 * (tilt / 2.0).sin() };
    let summaries: [f64; SUMMARY_FEATURES] = [
        r as f64,
        c1[0],
        c1[1],
        c1[2],
        slope,
        tilt,
        rms(&res1),
        max(&res1),
        min(&res1),
        c2[0],
        c2[1],
        c2[2],
        c2[3],
        c2[4],
        c2[5],
        rms(&res2),
        res2.iter().fold(0.0, |m, v| m.max(v.abs())),
        min(&zi),
        max(&zi),
        std,
        max(&ring) - min(&ring),
        misses,
        plane_fit,
    ];
    for (o, s) in out.iter_mut().zip(summaries) {
        *o = s as f32;
    }
    for (o, v) in out[SUMMARY_FEATURES..].iter_mut().zip(&z) {
        *o = *v as f32;
    }
    out
}

/// The features of each of the flattened raw patches.
pub(super) fn feature_rows(patches: &[f32]) -> Vec<[f32; FEATURES]> {
    use rayon::prelude::*;
    patches.par_chunks_exact(PATCH_LEN).map(features).collect()
}

/// The features of flattened raw patches, column-major (`FEATURES` columns of `n` rows), as
/// the booster reads them.
pub(super) fn feature_columns(patches: &[f32]) -> (Vec<f64>, usize) {
    let n = patches.len() / PATCH_LEN;
    let rows = feature_rows(patches);
    let mut cols = vec![0f64; n * FEATURES];
    for (i, f) in rows.iter().enumerate() {
        for (j, v) in f.iter().enumerate() {
            cols[j * n + i] = *v as f64;
        }
    }
    (cols, n)
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        /// Any finite patch gives finite features (a NaN would silently take the booster's
        /// missing-value branch), and lifting the surface by less than the clip margin moves
        /// only the plane's offset, the quadratic's constant and the extremes: the fit
        /// residuals, slopes and the rim feature the trees read are unchanged.
        #[test]
        fn features_are_finite_and_the_residuals_ignore_a_lift(
            r in 5.0f32..30.0,
            noise in prop::collection::vec(-0.05f32..0.05, 242),
            z in prop::collection::vec(-1.5f32..1.5, CELLS),
            lift in -0.5f32..0.5,
        ) {
            let base = patch(r, |_, _| 0.0);
            let mut p = base.clone();
            for k in 0..2 * CELLS {
                p[k] += noise[k] * r;
            }
            for k in 0..CELLS {
                p[2 * CELLS + k] = z[k] * r;
            }
            let f = features(&p);
            prop_assert!(f.iter().all(|v| v.is_finite()), "{f:?}");
            let mut lifted = p.clone();
            for k in 0..CELLS {
                lifted[2 * CELLS + k] += lift * r;
            }
            let g = features(&lifted);
            for i in [1, 2, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 15, 16, 19, 20] {
                prop_assert!((f[i] - g[i]).abs() < 2e-3, "feature {i}: {} against {}", f[i], g[i]);
            }
            // In radii of the estimated radius `f[0]`, which the x, y noise moves off `r`.
            prop_assert!((g[3] - f[3] - lift * r / f[0]).abs() < 2e-3, "plane offset");
        }
    }

    /// A raw patch of radius `r` mm whose heights are `h(gx, gy)` (grid in cup radii) in mm.
    /// A raw patch of cup radius `r` (mm) whose heights are `h` of the grid coordinates.
    pub(crate) fn patch(r: f32, h: impl Fn(f32, f32) -> f32) -> Vec<f32> {
        let mut p = vec![0f32; PATCH_LEN];
        for row in 0..GRID {
            for col in 0..GRID {
                let (gx, gy) = ((col as f32 - 5.0) / 5.0, (row as f32 - 5.0) / 5.0);
                let k = row * GRID + col;
                p[k] = gx * r;
                p[CELLS + k] = gy * r;
                p[2 * CELLS + k] = h(gx, gy) * r;
            }
        }
        p
    }

    #[test]
    fn a_tilted_plane_reads_as_its_slope_with_no_residual() {
        let f = features(&patch(10.0, |gx, gy| 0.3 * gx - 0.1 * gy + 0.05));
        assert!((f[0] - 10.0).abs() < 1e-4, "radius {}", f[0]);
        assert!(
            (f[1] - 0.3).abs() < 1e-5 && (f[2] + 0.1).abs() < 1e-5 && (f[3] - 0.05).abs() < 1e-5
        );
        let slope = 0.1f32.hypot(0.3);
        assert!((f[4] - slope).abs() < 1e-5);
        assert!((f[5] - slope.atan()).abs() < 1e-5);
        assert!(f[6].abs() < 1e-5 && f[7].abs() < 1e-5 && f[8].abs() < 1e-5, "{:?}", &f[6..9]);
        assert!(f[20].abs() < 1e-5, "ring range {}", f[20]);
        assert_eq!(f[21], 0.0);
        assert!((f[22] - 2.0 * (slope.atan() / 2.0).sin()).abs() < 1e-5);
        assert!(
            (f[SUMMARY_FEATURES + 60] - 0.05).abs() < 1e-5,
            "centre height {}",
            f[SUMMARY_FEATURES + 60]
        );
    }

    #[test]
    fn a_bowl_is_read_by_the_quadratic_fit_and_a_raised_rim_by_the_ring() {
        let f = features(&patch(8.0, |gx, gy| 0.2 * (gx * gx + gy * gy)));
        assert!((f[9] - 0.2).abs() < 1e-5 && (f[10] - 0.2).abs() < 1e-5 && f[11].abs() < 1e-5);
        assert!(f[15] < 1e-5, "quadratic residual {}", f[15]);
        assert!(f[6] > 0.01, "the plane misses the bowl: {}", f[6]);
        let rim = features(&patch(8.0, |gx, gy| if gx.hypot(gy) > 0.9 { 0.3 } else { 0.0 }));
        assert!(rim[20] > 0.2, "ring range {}", rim[20]);
    }

    #[test]
    fn a_miss_is_counted_and_heights_are_clipped() {
        let f = features(&patch(10.0, |gx, _| if gx > 0.5 { -10.0 } else { 0.0 }));
        assert!(f[21] > 0.0);
        assert_eq!(f[22], 2.0);
        assert_eq!(f[SUMMARY_FEATURES + 10], -Z_CLIP, "the rightmost cell of row 0");
    }
}
