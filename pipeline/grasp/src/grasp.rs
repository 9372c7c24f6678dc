//! One grasp, evaluated: the seal of every octagon rotation, the QP of every sealed one, and
//! the label (spec §4–5).

use crate::config::MetricConfig;
use crate::math::{GraspCenter, Radius, Vec2, Vector};
use crate::qp::{QpSolution, solve};
use crate::raycast::HeightField;
use crate::seal::{Interior, Ring, SealFailure, test_seal};
use crate::wrench::WrenchProblem;
use serde::Serialize;
use std::f64::consts::FRAC_PI_4;

/// The seal verdicts of all rotations of one grasp, before any QP is solved.
#[derive(Debug, Clone)]
pub struct SealScan {
    /// The grasp centre (on the surface).
    pub center: GraspCenter,
    /// The cup radius.
    pub radius: Radius,
    /// One verdict per rotation `φ_m = m · (π/4) / M`.
    pub seals: Vec<Result<Ring, SealFailure>>,
}

impl SealScan {
    /// Number of sealed rotations.
    pub fn sealed(&self) -> usize {
        self.seals.iter().filter(|s| s.is_ok()).count()
    }
}

/// The outcome of one rotation.
#[derive(Debug, Clone, Serialize)]
pub struct RotationOutcome {
    /// Octagon rotation (radians).
    pub phi: f64,
    /// The sealed ring, when it sealed.
    pub ring: Option<Ring>,
    /// The failing check, when it did not.
    pub failure: Option<SealFailure>,
    /// The QP optimum of a sealed rotation.
    pub qp: Option<QpSolution>,
    /// `q_φ` (N): the QP quality, or `F_N` when unsealed.
    pub quality: f64,
    /// Sealed, and every slack below the tolerance.
    pub feasible: bool,
}

/// A fully evaluated grasp.
#[derive(Debug, Clone, Serialize)]
pub struct GraspEvaluation {
    /// The grasp centre.
    pub center: GraspCenter,
    /// The cup radius.
    pub radius: Radius,
    /// One outcome per rotation.
    pub rotations: Vec<RotationOutcome>,
    /// The label: mean of `q_φ` over rotations (N, lower is better).
    pub quality: f64,
    /// Share of rotations that sealed.
    pub sealed_fraction: f64,
    /// Share of rotations that sealed and were feasible.
    pub feasible_fraction: f64,
}

/// The grasp centre over `xy`: `None` where the line misses the mesh.
pub fn center_at(field: &dyn HeightField, xy: Vec2) -> Option<GraspCenter> {
    field.probe(xy.x, xy.y).map(|h| GraspCenter([xy.x, xy.y, h.height]))
}

/// The rotations `φ_m` of a config.
pub fn rotations(cfg: &MetricConfig) -> impl Iterator<Item = f64> {
    let m = cfg.rotations;
    (0..m).map(move |k| k as f64 * FRAC_PI_4 / m as f64)
}

/// Runs the seal test for every rotation.
pub fn scan_seals(
    field: &dyn HeightField,
    center: GraspCenter,
    radius: Radius,
    cfg: &MetricConfig,
) -> SealScan {
    let mut interior = Interior::default();
    let c = center.xy();
    let seals = rotations(cfg)
        .map(|phi| test_seal(field, c, radius.m(), phi, cfg, &mut interior))
        .collect();
    SealScan { center, radius, seals }
}

/// Solves the QP of each sealed rotation and forms the label.
pub fn finish(scan: SealScan, cfg: &MetricConfig) -> GraspEvaluation {
    let f_n = cfg.normal_force();
    let m = scan.seals.len() as f64;
    let mut rotations = Vec::with_capacity(scan.seals.len());
    for (seal, phi) in scan.seals.into_iter().zip(self::rotations(cfg)) {
        rotations.push(match seal {
            Ok(ring) => {
                let qp = solve(&WrenchProblem::new(&ring, scan.radius.m(), cfg), cfg.solver);
                // The QP value never exceeds ||A|| = F_N (W uniform on a flat ring is 0; any
                // W is at most F_N away on the force rows); clamp rounding only.
                let quality = qp.quality.min(f_n);
                let feasible = qp.feasible(cfg.feasible_tol_n);
                RotationOutcome {
                    phi,
                    ring: Some(ring),
                    failure: None,
                    qp: Some(qp),
                    quality,
                    feasible,
                }
            }
            Err(f) => RotationOutcome {
                phi,
                ring: None,
                failure: Some(f),
                qp: None,
                quality: f_n,
                feasible: false,
            },
        });
    }
    let quality = rotations.iter().map(|r| r.quality).sum::<f64>() / m;
    let sealed_fraction = rotations.iter().filter(|r| r.ring.is_some()).count() as f64 / m;
    let feasible_fraction = rotations.iter().filter(|r| r.feasible).count() as f64 / m;
    GraspEvaluation {
        center: scan.center,
        radius: scan.radius,
        rotations,
        quality,
        sealed_fraction,
        feasible_fraction,
    }
}

/// Evaluates the grasp at `xy` with radius `radius`; `None` where the centre line misses.
pub fn evaluate(
    field: &dyn HeightField,
    xy: Vec2,
    radius: Radius,
    cfg: &MetricConfig,
) -> Option<GraspEvaluation> {
    let center = center_at(field, xy)?;
    Some(finish(scan_seals(field, center, radius, cfg), cfg))
}

/// `F_N ||mean n − e_z||`: the quality when the optimal weights are uniform and the torques
/// vanish (a plane or a sphere; spec §8). For tests and sanity checks.
pub fn uniform_weight_quality(normals: &[Vector], f_n: f64) -> f64 {
    let mean = normals.iter().copied().sum::<Vector>() / normals.len() as f64;
    f_n * (mean - Vector::Z).length()
}
