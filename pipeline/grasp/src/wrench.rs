//! The wrench problem of a sealed rotation (spec §5): the grasp matrix `G`, the limits
//! `C ŵ <= d` and the ideal wrench `A`.
//!
//! Rows of `ŵ = G W` are `[f_x, f_y, f_z, T_x / r, T_y / r, T_z / r]`: torques divided by the
//! radius so that every row, and every limit row, is in newtons.

use crate::config::MetricConfig;
use crate::math::Vector;
use crate::seal::Ring;
use nalgebra::{SMatrix, SVector};
use std::f64::consts::PI;

/// Number of limit rows.
pub const LIMITS: usize = 11;

/// Names of the limit rows, in order (for reports).
pub const LIMIT_NAMES: [&str; LIMITS] = [
    "friction +x",
    "friction -x",
    "friction +y",
    "friction -y",
    "vacuum z",
    "elastic +Tx",
    "elastic -Tx",
    "elastic +Ty",
    "elastic -Ty",
    "torsion +Tz",
    "torsion -Tz",
];

/// One sealed rotation's QP data.
#[derive(Debug, Clone)]
pub struct WrenchProblem {
    /// Grasp wrench matrix `G` (6 × 8), newtons.
    pub g: SMatrix<f64, 6, 8>,
    /// Limit matrix `C` (11 × 6): `C ŵ <= d`.
    pub c: SMatrix<f64, LIMITS, 6>,
    /// Limit bounds `d` (newtons).
    pub d: SVector<f64, LIMITS>,
    /// Ideal wrench `A = (0, 0, F_N, 0, 0, 0)`.
    pub target: SVector<f64, 6>,
}

impl WrenchProblem {
    /// Builds the problem of a sealed ring of radius `r` (metres).
    pub fn new(ring: &Ring, r: f64, cfg: &MetricConfig) -> Self {
        let f_n = cfg.normal_force();
        let o = Vector::from_array(ring.center);
        let mut g = SMatrix::<f64, 6, 8>::zeros();
        for j in 0..8 {
            let p = Vector::from_array(ring.contacts[j]);
            let n = Vector::from_array(ring.normals[j]);
            let t = (p - o).cross(n) / r;
            for (k, v) in [n.x, n.y, n.z, t.x, t.y, t.z].into_iter().enumerate() {
                g[(k, j)] = f_n * v;
            }
        }
        let (s2, s3) = (2f64.sqrt(), 3f64.sqrt());
        let mu_fn = cfg.friction * f_n;
        // √2 |T| <= π r_mm k (N·m) with T = r ŵ  ⇒  √2 |ŵ| <= π r_mm k / r (N).
        let elastic = PI * (r * 1000.0) * cfg.elastic_k / r;
        // √3 |T_z| <= μ r F_N  ⇒  √3 |ŵ_6| <= μ F_N.
        let rows: [(usize, f64, f64); LIMITS] = [
            (0, s3, mu_fn),
            (0, -s3, mu_fn),
            (1, s3, mu_fn),
            (1, -s3, mu_fn),
            (2, -1.0, -cfg.vacuum_force_n),
            (3, s2, elastic),
            (3, -s2, elastic),
            (4, s2, elastic),
            (4, -s2, elastic),
            (5, s3, mu_fn),
            (5, -s3, mu_fn),
        ];
        let mut c = SMatrix::<f64, LIMITS, 6>::zeros();
        let mut d = SVector::<f64, LIMITS>::zeros();
        for (i, (col, coef, bound)) in rows.into_iter().enumerate() {
            c[(i, col)] = coef;
            d[i] = bound;
        }
        let target = SVector::<f64, 6>::from([0.0, 0.0, f_n, 0.0, 0.0, 0.0]);
        Self { g, c, d, target }
    }
}
