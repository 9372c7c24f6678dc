//! Not the paper's: the selected grasp moved onto the crest of a convex surface
//! ([`PlanConfig::refine_crest_mm`](crate::PlanConfig::refine_crest_mm), up to 3 mm by default).
//!
//! A cup on a cylinder lying on its side seals on a ridge about a millimetre wide: the ring's
//! two sides must sit at the same height (`docs/experiments.md`, "Why CNNB-CL fails on the
//! capsule"). The network reads 4 mm cells and the smoothing averages over 10 mm, so neither
//! places a grasp that finely; the cloud can. [`to_crest`] fits the quadric
//! `z = a + b u + c v + d u² + e uv + f v²` to the cloud points under the cup and moves the
//! grasp to the quadric's highest point along each direction in which the surface curves down
//! more tightly than [`CrestFit::max_radius_mm`]: across a ridge only (along it the surface
//! is flat), to the top of a dome in both. A flat, concave or saddle surface, too few points,
//! or a crest farther than the allowed step keeps the grasp where it is.

use nalgebra::{Matrix6, Vector6};
use parry3d_f64::glamx::DVec3;

/// What [`to_crest`] fits and when it moves.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CrestFit {
    /// Points within this horizontal distance of the grasp are fitted (mm; the cup radius).
    pub radius_mm: f64,
    /// Points more than this below the grasp are left out (mm): another surface (a
    /// neighbour, the table) or the far flank of a tight curve.
    pub depth_mm: f64,
    /// The surface must curve down at least as tightly as a cylinder of this radius (mm)
    /// for the grasp to move in that direction.
    pub max_radius_mm: f64,
    /// The grasp moves only when the crest is at most this far (mm).
    pub max_step_mm: f64,
    /// Fewer points than this fit nothing.
    pub min_points: usize,
}

impl CrestFit {
    /// The defaults for a cup of `radius_mm` that may move up to `max_step_mm`: points within
    /// the cup radius and half of it below the grasp, curvature radius up to 100 mm (a
    /// 200 mm-wide cylinder), at least 30 points.
    pub fn new(radius_mm: f64, max_step_mm: f64) -> Self {
        CrestFit {
            radius_mm,
            depth_mm: radius_mm / 2.0,
            max_radius_mm: 100.0,
            max_step_mm,
            min_points: 30,
        }
    }
}

/// The grasp at `at` moved onto the crest of the surface `points` show under it, or `None`
/// where it stays (see the module docs). `points` are world-frame cloud points (m); the
/// returned position's height is the quadric's there.
pub fn to_crest(points: &[DVec3], at: DVec3, fit: &CrestFit) -> Option<DVec3> {
    let (r, depth) = (fit.radius_mm / 1000.0, fit.depth_mm / 1000.0);
    // Normal equations of the least-squares quadric, in mm about the grasp (well scaled).
    let mut ata = Matrix6::<f64>::zeros();
    let mut atz = Vector6::<f64>::zeros();
    let mut n = 0usize;
    for p in points {
        let (du, dv) = (p.x - at.x, p.y - at.y);
        if du * du + dv * dv > r * r || p.z < at.z - depth {
            continue;
        }
        let (u, v, z) = (1000.0 * du, 1000.0 * dv, 1000.0 * (p.z - at.z));
        let row = Vector6::new(1.0, u, v, u * u, u * v, v * v);
        ata += row * row.transpose();
        atz += row * z;
        n += 1;
    }
    if n < fit.min_points {
        return None;
    }
    let q = ata.cholesky()?.solve(&atz);
    let (a, g) = (q[0], [q[1], q[2]]);
    // The Hessian [[2d, e], [e, 2f]] and its eigenpairs, the most negative first.
    let (hxx, hxy, hyy) = (2.0 * q[3], q[4], 2.0 * q[5]);
    let mean = 0.5 * (hxx + hyy);
    let half = (0.25 * (hxx - hyy).powi(2) + hxy * hxy).sqrt();
    let (l1, l2) = (mean - half, mean + half);
    let e1 = normalise_eigen(hxx, hxy, hyy, l1).unwrap_or([1.0, 0.0]);
    let e2 = [-e1[1], e1[0]];
    let bend = -1.0 / fit.max_radius_mm;
    let mut step = [0.0, 0.0];
    for (l, e) in [(l1, e1), (l2, e2)] {
        if l <= bend {
            // Along e the height is a + (g·e) t + l t² / 2: highest at t = −(g·e) / l.
            let t = -(g[0] * e[0] + g[1] * e[1]) / l;
            step = [step[0] + t * e[0], step[1] + t * e[1]];
        }
    }
    let len = (step[0] * step[0] + step[1] * step[1]).sqrt();
    if len == 0.0 || len > fit.max_step_mm {
        return None;
    }
    let (u, v) = (step[0], step[1]);
    let z = a + g[0] * u + g[1] * v + q[3] * u * u + q[4] * u * v + q[5] * v * v;
    Some(DVec3::new(at.x + u / 1000.0, at.y + v / 1000.0, at.z + z / 1000.0))
}

/// The unit eigenvector of the symmetric `[[hxx, hxy], [hxy, hyy]]` for eigenvalue `l`, from
/// the better conditioned of `(H − l) e = 0`'s two rows; `None` for a multiple of the identity.
fn normalise_eigen(hxx: f64, hxy: f64, hyy: f64, l: f64) -> Option<[f64; 2]> {
    // Row 1: (hxx − l) x + hxy y = 0 → e ∝ (hxy, l − hxx); row 2: hxy x + (hyy − l) y = 0 →
    // e ∝ (l − hyy, hxy).
    let r1 = [hxy, l - hxx];
    let r2 = [l - hyy, hxy];
    let n1 = r1[0] * r1[0] + r1[1] * r1[1];
    let n2 = r2[0] * r2[0] + r2[1] * r2[1];
    let (e, n): ([f64; 2], f64) = if n1 >= n2 { (r1, n1) } else { (r2, n2) };
    (n > 1e-24).then(|| [e[0] / n.sqrt(), e[1] / n.sqrt()])
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// Points of `z(x, y)` (m) on a 2.5 mm grid around the origin with depth noise `sigma`
    /// (mm), rounded to whole millimetres like the benchmark's camera.
    fn cloud(z: impl Fn(f64, f64) -> Option<f64>, sigma: f64, seed: u64) -> Vec<DVec3> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut out = Vec::new();
        for i in -16..=16 {
            for j in -16..=16 {
                let (x, y) = (i as f64 * 0.0025, j as f64 * 0.0025);
                if let Some(h) = z(x, y) {
                    let noise: f64 = (0..12).map(|_| rng.random::<f64>()).sum::<f64>() - 6.0;
                    let mm = (1000.0 * h + sigma * noise).round();
                    out.push(DVec3::new(x, y, mm / 1000.0));
                }
            }
        }
        out
    }

    /// A cylinder of radius 25 mm lying along `axis` (unit, horizontal) through `(0, c, h)`
    /// rotated with it: its top at height `0.05`.
    fn cylinder(offset_m: f64, angle: f64) -> impl Fn(f64, f64) -> Option<f64> {
        move |x, y| {
            // Distance across the axis, which runs at `angle` through (offset across it).
            let across = -x * angle.sin() + y * angle.cos() - offset_m;
            let r = 0.025;
            (across.abs() < r).then(|| 0.025 + (r * r - across * across).sqrt())
        }
    }

    #[test]
    fn a_grasp_beside_a_ridge_moves_onto_it_across_the_ridge_only() {
        let fit = CrestFit::new(20.0, 3.0);
        for (k, angle) in [0.0, 0.4, 1.2].into_iter().enumerate() {
            let z = cylinder(0.0015, angle);
            let points = cloud(&z, 1.0, k as u64);
            let at = DVec3::new(0.0, 0.0, z(0.0, 0.0).unwrap());
            let moved = to_crest(&points, at, &fit).expect("1.5 mm off a 25 mm ridge moves");
            let across = -moved.x * angle.sin() + moved.y * angle.cos() - 0.0015;
            let along = moved.x * angle.cos() + moved.y * angle.sin();
            assert!(
                across.abs() < 0.0004,
                "angle {angle}: {:.2} mm off the crest",
                1000.0 * across
            );
            assert!(along.abs() < 1e-9 + 0.0001, "angle {angle}: moved {along} m along it");
        }
    }

    #[test]
    fn a_grasp_near_a_dome_moves_to_its_top() {
        let sphere = |x: f64, y: f64| {
            let (cx, cy, r) = (0.002, -0.001, 0.04);
            let d2 = (x - cx).powi(2) + (y - cy).powi(2);
            (d2 < r * r).then(|| (r * r - d2).sqrt())
        };
        let points = cloud(sphere, 1.0, 3);
        let at = DVec3::new(0.0, 0.0, sphere(0.0, 0.0).unwrap());
        let moved = to_crest(&points, at, &CrestFit::new(20.0, 3.0)).expect("moves");
        assert!((moved.x - 0.002).abs() < 0.0006 && (moved.y + 0.001).abs() < 0.0006, "{moved}");
    }

    #[test]
    fn flat_concave_sparse_and_far_surfaces_keep_the_grasp() {
        let fit = CrestFit::new(20.0, 3.0);
        let at = DVec3::new(0.0, 0.0, 0.03);
        let tilted = cloud(|x, y| Some(0.03 + 0.2 * x - 0.1 * y), 1.0, 4);
        assert_eq!(to_crest(&tilted, at, &fit), None, "a tilted plane has no crest");
        let bowl = cloud(|x, y| Some(0.03 + 8.0 * (x * x + y * y)), 1.0, 5);
        assert_eq!(to_crest(&bowl, at, &fit), None, "a bowl's lowest point is no crest");
        assert_eq!(to_crest(&tilted[..20], at, &fit), None, "20 points fit nothing");
        // 8 mm off the ridge of a 25 mm cylinder: farther than the 3 mm allowed.
        let z = cylinder(0.008, 0.0);
        let far = cloud(&z, 1.0, 6);
        assert_eq!(to_crest(&far, DVec3::new(0.0, 0.0, z(0.0, 0.0).unwrap()), &fit), None);
        // A ridge wider than 100 mm of radius counts as flat.
        let wide = cloud(|x, y| Some(0.03 - (x * x) / (2.0 * 0.3) + 0.0 * y), 0.0, 7);
        assert_eq!(to_crest(&wide, at, &fit), None);
    }
}
