//! An account of one grasp that a user can check by hand: every rotation's seal verdict with
//! the failing check, the QP weights, wrench and slacks, and the label.
//!
//! The scene is probed with the parry3d reference height field, and every sealed rotation's
//! QP is solved by both solvers so that their agreement is visible.

use crate::config::MetricConfig;
use crate::grasp::{GraspEvaluation, evaluate};
use crate::math::{Pose, Radius, Vec2};
use crate::qp::solve_clarabel;
use crate::scene::{MeshModel, RaycastBackend, Scene};
use crate::wrench::{LIMIT_NAMES, WrenchProblem};
use serde::Serialize;
use std::fmt::Write;

/// The explanation of one grasp.
#[derive(Debug, Clone, Serialize)]
pub struct Explanation {
    /// Mesh name.
    pub mesh: String,
    /// Mesh content hash.
    pub mesh_sha256: String,
    /// The pose used.
    pub pose: Pose,
    /// Cup radius (mm).
    pub radius_mm: f64,
    /// The evaluation (centre, rotations, label).
    pub evaluation: GraspEvaluation,
    /// Clarabel's `q_φ` for each sealed rotation (`None` for unsealed ones).
    pub clarabel_quality: Vec<Option<f64>>,
}

/// Why a grasp cannot be explained.
#[derive(Debug, thiserror::Error)]
#[error(
    "the vertical line through ({x:.4}, {y:.4}) m misses the posed mesh (its top view spans x {x0:.4}..{x1:.4}, y {y0:.4}..{y1:.4})"
)]
pub struct CenterMisses {
    /// Requested x.
    pub x: f64,
    /// Requested y.
    pub y: f64,
    /// Top-view bounds.
    pub x0: f64,
    /// Top-view bounds.
    pub x1: f64,
    /// Top-view bounds.
    pub y0: f64,
    /// Top-view bounds.
    pub y1: f64,
}

/// Evaluates and explains the grasp at `xy` (posed frame, metres).
pub fn explain(
    model: &MeshModel,
    pose: Pose,
    xy: Vec2,
    radius: Radius,
    cfg: &MetricConfig,
) -> Result<Explanation, CenterMisses> {
    let scene = Scene::new(model, pose, RaycastBackend::Parry);
    let [x0, y0, x1, y1] = scene.top_bounds;
    let evaluation = evaluate(&scene, xy, radius, cfg).ok_or(CenterMisses {
        x: xy.x,
        y: xy.y,
        x0,
        x1,
        y0,
        y1,
    })?;
    let clarabel_quality = evaluation
        .rotations
        .iter()
        .map(|r| {
            r.ring
                .as_ref()
                .map(|ring| solve_clarabel(&WrenchProblem::new(ring, radius.m(), cfg)).quality)
        })
        .collect();
    Ok(Explanation {
        mesh: model.mesh.name.clone(),
        mesh_sha256: model.mesh.sha256.clone(),
        pose,
        radius_mm: radius.mm(),
        evaluation,
        clarabel_quality,
    })
}

impl Explanation {
    /// A plain-text report.
    pub fn to_text(&self) -> String {
        let e = &self.evaluation;
        let mut s = String::new();
        let c = e.center.0;
        let _ = writeln!(s, "mesh      {} (sha256 {})", self.mesh, self.mesh_sha256);
        let _ = writeln!(
            s,
            "pose      quat (w x y z) {:?}, translation {:?} m",
            self.pose.quat_wxyz, self.pose.translation
        );
        let _ = writeln!(
            s,
            "centre    ({:.5}, {:.5}, {:.5}) m, radius {:.2} mm",
            c[0], c[1], c[2], self.radius_mm
        );
        let _ = writeln!(
            s,
            "quality   {:.6} N  (lower is better; sealed {:.3}, feasible {:.3})",
            e.quality, e.sealed_fraction, e.feasible_fraction
        );
        for (r, cq) in e.rotations.iter().zip(&self.clarabel_quality) {
            let _ =
                write!(s, "\nrotation  phi = {:.4} rad ({:.2} deg): ", r.phi, r.phi.to_degrees());
            match (&r.failure, &r.qp) {
                (Some(f), _) => {
                    let _ = writeln!(s, "NOT SEALED, {f}; q = F_N = {:.4} N", r.quality);
                }
                (None, Some(qp)) => {
                    let _ = writeln!(
                        s,
                        "sealed, q = {:.6} N (Clarabel {:.6} N), residual ||GW - A|| = {:.6} N, {}",
                        r.quality,
                        cq.unwrap_or(f64::NAN),
                        qp.residual,
                        if r.feasible { "feasible" } else { "limits violated" }
                    );
                    let w: Vec<String> = qp.weights.iter().map(|w| format!("{w:.4}")).collect();
                    let _ = writeln!(s, "  weights  {}", w.join(" "));
                    let _ = writeln!(
                        s,
                        "  wrench   f = ({:.4}, {:.4}, {:.4}) N, T/r = ({:.4}, {:.4}, {:.4}) N",
                        qp.wrench[0],
                        qp.wrench[1],
                        qp.wrench[2],
                        qp.wrench[3],
                        qp.wrench[4],
                        qp.wrench[5]
                    );
                    let viol: Vec<String> = qp
                        .slacks
                        .iter()
                        .zip(LIMIT_NAMES)
                        .filter(|(v, _)| **v > 0.0)
                        .map(|(v, n)| format!("{n} {v:.4} N"))
                        .collect();
                    let _ = writeln!(
                        s,
                        "  slacks   {}",
                        if viol.is_empty() { "none".to_string() } else { viol.join(", ") }
                    );
                }
                (None, None) => {}
            }
        }
        s
    }
}
