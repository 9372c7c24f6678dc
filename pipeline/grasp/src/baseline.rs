//! Analytic scorers of an **observed** patch: what a planner without learning does with the
//! camera's data. They are the baselines a learned model must beat (and the planner's
//! `--scorer plane-fit|patch-metric`).
//!
//! Both read only what a camera gives: the noisy 11×11×3 patch (mm, relative to the grasp
//! centre, the [`crate::patch`] layout), the cup radius and the table height relative to the
//! centre (empty cells of a cropped point cloud sit at the table height). A cell counts as a
//! **miss** (table, not object) when it is closer to the table than to the centre's height.
//!
//! - [`plane_fit_quality`]: `2 F_N sin(α/2)` for the tilt `α` of the least-squares plane
//!   through the cells inside the cup — the metric's exact answer on a tilted plane — and
//!   `F_N` when a cell inside the ring is a miss.
//! - [`patch_metric_quality`]: the project's own seal test and wrench QP run on the patch
//!   taken as the height field ([`PatchHeightField`]: bilinear between the grid points,
//!   normals from its gradient).

use crate::config::MetricConfig;
use crate::grasp::evaluate;
use crate::math::{Radius, Vec2, Vector};
use crate::patch::{GRID, HALF, PATCH_LEN, index};
use crate::raycast::{HeightField, SurfaceHit};

/// An observed patch with what the observer knows besides it.
#[derive(Debug, Clone, Copy)]
pub struct Observation<'a> {
    /// The patch, `[channel][row][column]`, mm relative to the centre.
    pub patch: &'a [f32],
    /// The cup radius.
    pub radius: Radius,
    /// Height of the table relative to the centre (mm, negative: the table is below).
    pub table_mm: f32,
}

impl Observation<'_> {
    /// Whether cell `(row, col)` shows the table rather than the object.
    pub fn is_miss(&self, row: usize, col: usize) -> bool {
        let z = self.patch[index(2, row, col)];
        // Closer to the table than to the centre; a table at the centre's height has no misses.
        self.table_mm < 0.0 && z < 0.5 * self.table_mm
    }
}

impl Observation<'_> {
    /// Whether a grid point strictly inside the ring shows the table: a hole under the cup
    /// (the metric's interior check, the paper's leaky grasp). Planners exclude such
    /// candidates.
    pub fn is_leaky(&self) -> bool {
        (0..GRID).any(|row| (0..GRID).any(|col| inside(row, col) && self.is_miss(row, col)))
    }
}

/// Grid points strictly inside the lip circle, decided on the integer grid as the seal test
/// does (`Δi² + Δj² < 25`).
fn inside(row: usize, col: usize) -> bool {
    let (di, dj) = (row as i64 - HALF as i64, col as i64 - HALF as i64);
    di * di + dj * dj < (HALF * HALF) as i64
}

/// The plane-fit baseline (N, lower is better): `F_N ||n − e_z||` for the fitted plane's unit
/// normal `n`, which is `2 F_N sin(α/2)` at tilt `α` (grasp-metric.md §8, the tilted-plane
/// reference case).
pub fn plane_fit_quality(obs: &Observation, f_n: f64) -> f64 {
    fitted_normal(obs).map_or(f_n, |n| f_n * (n - Vector::Z).length())
}

/// The unit normal (z up) of the least-squares plane through the observed cells inside the
/// cup: the surface the cup meets as the camera sees it. `None` when a cell inside the ring
/// is a miss (a hole under the cup) or the fit is degenerate.
pub fn fitted_normal(obs: &Observation) -> Option<Vector> {
    assert_eq!(obs.patch.len(), PATCH_LEN, "a patch has {PATCH_LEN} values");
    // Least squares z = a x + b y + c on the observed points inside the cup.
    let mut m = nalgebra::Matrix3::<f64>::zeros();
    let mut v = nalgebra::Vector3::<f64>::zeros();
    for row in 0..GRID {
        for col in 0..GRID {
            if !inside(row, col) {
                continue;
            }
            if obs.is_miss(row, col) {
                return None;
            }
            let p = |c| obs.patch[index(c, row, col)] as f64;
            let u = nalgebra::Vector3::new(p(0), p(1), 1.0);
            m += u * u.transpose();
            v += u * p(2);
        }
    }
    let coef = m.lu().solve(&v)?;
    Some(Vector::new(-coef[0], -coef[1], 1.0).normalize())
}

/// The observed patch as a height field in metres, the grasp centre at the origin: bilinear
/// between grid points, `None` over a cell with a missed corner or outside `[−r, r]²`.
#[derive(Debug, Clone)]
pub struct PatchHeightField {
    z: [f64; GRID * GRID],
    miss: [bool; GRID * GRID],
    cell: f64,
}

impl PatchHeightField {
    /// Builds the field of an observation.
    pub fn new(obs: &Observation) -> Self {
        assert_eq!(obs.patch.len(), PATCH_LEN, "a patch has {PATCH_LEN} values");
        let mut z = [0.0; GRID * GRID];
        let mut miss = [false; GRID * GRID];
        for row in 0..GRID {
            for col in 0..GRID {
                z[row * GRID + col] = obs.patch[index(2, row, col)] as f64 / 1000.0;
                miss[row * GRID + col] = obs.is_miss(row, col);
            }
        }
        Self { z, miss, cell: obs.radius.m() / HALF as f64 }
    }
}

impl HeightField for PatchHeightField {
    fn probe(&self, x: f64, y: f64) -> Option<SurfaceHit> {
        let last = (GRID - 1) as f64;
        // Grid coordinates; a hair of slack so vertices exactly on the border are inside.
        let (u, v) = (x / self.cell + HALF as f64, y / self.cell + HALF as f64);
        if !(-1e-9..=last + 1e-9).contains(&u) || !(-1e-9..=last + 1e-9).contains(&v) {
            return None;
        }
        let (u, v) = (u.clamp(0.0, last), v.clamp(0.0, last));
        let (c0, r0) = ((u.floor() as usize).min(GRID - 2), (v.floor() as usize).min(GRID - 2));
        let (fu, fv) = (u - c0 as f64, v - r0 as f64);
        let at = |r: usize, c: usize| r * GRID + c;
        let corners = [at(r0, c0), at(r0, c0 + 1), at(r0 + 1, c0), at(r0 + 1, c0 + 1)];
        if corners.iter().any(|&k| self.miss[k]) {
            return None;
        }
        let [z00, z01, z10, z11] = corners.map(|k| self.z[k]);
        let height =
            (1.0 - fv) * ((1.0 - fu) * z00 + fu * z01) + fv * ((1.0 - fu) * z10 + fu * z11);
        let dzdx = ((1.0 - fv) * (z01 - z00) + fv * (z11 - z10)) / self.cell;
        let dzdy = ((1.0 - fu) * (z10 - z00) + fu * (z11 - z01)) / self.cell;
        Some(SurfaceHit { height, normal: Vector::new(-dzdx, -dzdy, 1.0).normalize() })
    }
}

/// The patch-metric baseline (N, lower is better): the label's own seal test and QP on the
/// observed patch. `F_N` when the centre itself is a miss.
pub fn patch_metric_quality(obs: &Observation, cfg: &MetricConfig) -> f64 {
    let field = PatchHeightField::new(obs);
    evaluate(&field, Vec2::new(0.0, 0.0), obs.radius, cfg).map_or(cfg.normal_force(), |e| e.quality)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::patch::grid_offset;

    /// The noise-free patch of the plane `z = a x + b y` through the centre, table far below.
    fn plane_patch(a: f64, b: f64, r_mm: f64) -> Vec<f32> {
        let mut p = vec![0f32; PATCH_LEN];
        for row in 0..GRID {
            for col in 0..GRID {
                let (x, y) = (grid_offset(col, r_mm), grid_offset(row, r_mm));
                p[index(0, row, col)] = x as f32;
                p[index(1, row, col)] = y as f32;
                p[index(2, row, col)] = (a * x + b * y) as f32;
            }
        }
        p
    }

    #[test]
    fn plane_fit_on_a_tilted_plane_is_2_fn_sin_half_alpha() {
        for (deg, r_mm) in [(0.0, 20.0), (5.0, 10.0), (15.0, 30.0)] {
            let t = f64::to_radians(deg).tan();
            let patch = plane_patch(t * 0.6, t * 0.8, r_mm);
            let obs = Observation { patch: &patch, radius: Radius::from_mm(r_mm), table_mm: -80.0 };
            let exact = 2.0 * 35.0 * (f64::to_radians(deg) / 2.0).sin();
            let q = plane_fit_quality(&obs, 35.0);
            assert!((q - exact).abs() < 1e-3, "{deg}°: {q} vs {exact}");
        }
    }

    #[test]
    fn the_fitted_normal_is_the_tilted_plane_s() {
        let t = f64::to_radians(20.0).tan();
        let patch = plane_patch(t, 0.0, 20.0);
        let obs = Observation { patch: &patch, radius: Radius::from_mm(20.0), table_mm: -80.0 };
        let n = fitted_normal(&obs).unwrap();
        let want = Vector::new(-f64::to_radians(20.0).sin(), 0.0, f64::to_radians(20.0).cos());
        assert!((n - want).length() < 1e-6, "{n:?}");
        // A table cell inside the ring: no surface to fit.
        let mut holed = patch.clone();
        holed[index(2, HALF, HALF + 1)] = -80.0;
        let obs = Observation { patch: &holed, ..obs };
        assert!(fitted_normal(&obs).is_none());
    }

    #[test]
    fn patch_metric_on_a_tilted_plane_matches_the_reference_case() {
        let cfg = MetricConfig::default();
        for (deg, r_mm) in [(0.0, 20.0), (5.0, 10.0), (10.0, 30.0)] {
            let t = f64::to_radians(deg).tan();
            let patch = plane_patch(t, 0.0, r_mm);
            let obs = Observation { patch: &patch, radius: Radius::from_mm(r_mm), table_mm: -80.0 };
            let exact = 2.0 * 35.0 * (f64::to_radians(deg) / 2.0).sin();
            let q = patch_metric_quality(&obs, &cfg);
            assert!((q - exact).abs() < 1e-3, "{deg}°: {q} vs {exact}");
        }
    }

    #[test]
    fn a_table_cell_inside_the_ring_is_a_miss() {
        let mut patch = plane_patch(0.0, 0.0, 20.0);
        patch[index(2, 5, 8)] = -40.0; // inside the lip circle, at the table
        let obs = Observation { patch: &patch, radius: Radius::from_mm(20.0), table_mm: -40.0 };
        assert_eq!(plane_fit_quality(&obs, 35.0), 35.0);
        assert_eq!(patch_metric_quality(&obs, &MetricConfig::default()), 35.0);
        // The same cell a little below the centre is object, not table.
        patch[index(2, 5, 8)] = -1.0;
        let obs = Observation { patch: &patch, radius: Radius::from_mm(20.0), table_mm: -40.0 };
        assert!(plane_fit_quality(&obs, 35.0) < 35.0);
    }

    #[test]
    fn the_field_interpolates_between_grid_points() {
        let patch = plane_patch(0.5, -0.25, 20.0);
        let obs = Observation { patch: &patch, radius: Radius::from_mm(20.0), table_mm: -80.0 };
        let f = PatchHeightField::new(&obs);
        let h = f.probe(0.0071, -0.0133).unwrap();
        assert!((h.height - (0.5 * 0.0071 + 0.25 * 0.0133)).abs() < 1e-9);
        assert!((h.normal - Vector::new(-0.5, 0.25, 1.0).normalize()).length() < 1e-9);
        assert!(f.probe(0.0201, 0.0).is_none(), "outside [−r, r]²");
    }
}
