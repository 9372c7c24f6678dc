//! The paper's premise, checked: its clutter levels assume "the gripper's size and payload are
//! suitable to grasp the objects". Before a benchmark draws its scenes, each object is put
//! alone on the table in each of its stable resting poses, and the execution model
//! ([`crate::execute`]) tries grasps on a grid over its top view: a pose passes when at least
//! one grasp succeeds at **every** wrist rotation the executor may draw (seal, tool clearance,
//! support, and the lift at the object's true mass and full speed, no force–torque slowdown).
//!
//! The poses are the hull's resting facets, most likely first, until they cover
//! [`COVERED_SHARE`] of the resting probability (at most [`MAX_POSES`]: a round side is many
//! thin facets). An object passes when the poses that pass hold at least [`PASSING_SHARE`] of
//! the checked probability: a box that has no grasp when it lies on a narrow side still lands
//! on a graspable face most of the time, and a planner can take it when it does. Objects that
//! fail are listed with the rule that fails them and kept out of the headline scenes
//! (`premise = true` in `bench.toml`); every object with a failing pose is listed.

use crate::execute::{ExecConfig, Failure, execute};
use crate::field::{SceneField, TrueObject};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use suction_grasp::math::{Quat, Vec2, Vector};
use suction_grasp::{MeshModel, Pose};
use suction_scene::Table;
use suction_scene::physics::SUPPORT_GAP_M;

/// The resting probability the checked poses cover.
pub const COVERED_SHARE: f64 = 0.95;

/// The most poses checked per object.
pub const MAX_POSES: usize = 16;

/// The share of the checked resting probability whose poses must pass for the object to pass.
pub const PASSING_SHARE: f64 = 0.5;

/// Spacing of the grasp grid over the object's top view (m).
pub const GRID_M: f64 = 0.003;

/// One object's verdict (a row of `premise.csv`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PremiseRow {
    /// The mesh name.
    pub object: String,
    /// Its mass (kg).
    pub mass_kg: f64,
    /// Resting poses checked.
    pub poses: usize,
    /// Poses with a grasp that succeeds at every rotation.
    pub poses_passing: usize,
    /// The passing poses' share of the checked resting probability.
    pub passing_share: f64,
    /// Whether that share is at least [`PASSING_SHARE`].
    pub passes: bool,
    /// The rule that fails the most likely failing pose: the furthest any grasp got through
    /// the execution model there ("no seal (check 2)", "dropped (vacuum)", …); `None` when
    /// every pose passes.
    pub failing_rule: Option<String>,
}

/// How far through the execution model a failure got (higher is further).
fn stage(f: &Failure) -> u8 {
    match f {
        Failure::Missed => 0,
        Failure::Collision { .. } => 1,
        Failure::NoSeal { .. } => 2,
        Failure::BadlySupported { .. } => 3,
        Failure::Dropped { .. } => 4,
    }
}

/// Checks `model` of mass `mass_kg` in each of its likely resting poses.
pub fn check_object(model: &MeshModel, mass_kg: f64, exec: &ExecConfig) -> PremiseRow {
    let total: f64 = model.facets.iter().map(|f| f.solid_angle).sum();
    let mut facets: Vec<_> = model.facets.iter().collect();
    facets.sort_by(|a, b| b.solid_angle.total_cmp(&a.solid_angle));
    let mut covered = 0.0;
    let mut checked = Vec::new();
    for f in facets {
        if covered >= COVERED_SHARE * total || checked.len() >= MAX_POSES {
            break;
        }
        covered += f.solid_angle;
        checked.push(f);
    }
    let (mut passing, mut passing_weight) = (0, 0.0);
    let mut failing_rule = None;
    for f in &checked {
        let pose = model.rest_on_table(Quat::from_rotation_arc(f.normal, Vector::NEG_Z));
        match check_pose(model, pose, mass_kg, exec) {
            None => {
                passing += 1;
                passing_weight += f.solid_angle;
            }
            Some(rule) => {
                failing_rule.get_or_insert(rule);
            }
        }
    }
    let passing_share = if covered > 0.0 { passing_weight / covered } else { 0.0 };
    PremiseRow {
        object: model.mesh.name.clone(),
        mass_kg,
        poses: checked.len(),
        poses_passing: passing,
        passing_share,
        passes: passing_share >= PASSING_SHARE,
        failing_rule,
    }
}

/// `None` when a grasp on the grid succeeds at every rotation of the object alone at `pose`;
/// else the cause of the failure that got furthest.
pub fn check_pose(
    model: &MeshModel,
    pose: Pose,
    mass_kg: f64,
    exec: &ExecConfig,
) -> Option<String> {
    let field = SceneField {
        objects: vec![TrueObject::new(0, model, pose, mass_kg)],
        table: Table { size_m: [1.0, 1.0] },
    };
    let world: Vec<Vector> = model.hull_vertices.iter().map(|v| pose.apply(*v)).collect();
    let support: Vec<Vec2> =
        world.iter().filter(|v| v.z <= SUPPORT_GAP_M).map(|v| v.truncate()).collect();
    let (lo, hi) = world
        .iter()
        .fold((Vec2::splat(f64::INFINITY), Vec2::splat(f64::NEG_INFINITY)), |(lo, hi), v| {
            (lo.min(v.truncate()), hi.max(v.truncate()))
        });
    let n = ((hi - lo) / GRID_M).ceil();
    let com = pose.apply(model.center_of_mass).truncate();
    let mut grid: Vec<Vec2> = (0..=n.x as i64)
        .flat_map(|i| (0..=n.y as i64).map(move |j| lo + Vec2::new(i as f64, j as f64) * GRID_M))
        .collect();
    // Nearest the centre of mass first: where a lift is likeliest to hold, so a graspable
    // pose is usually settled by the first chunk.
    grid.sort_by(|a, b| (*a - com).length().total_cmp(&(*b - com).length()));
    let supports = |_: usize| support.clone();
    let rotations = exec.metric.rotations.max(1);
    // Per grasp: Ok when every rotation lifts, else the first rotation's failure.
    let try_grasp = |xy: &Vec2| -> Result<(), Failure> {
        for r in 0..rotations {
            if let Some(f) = execute(&field, &supports, *xy, r, false, exec).failure {
                return Err(f);
            }
        }
        Ok(())
    };
    let mut furthest: Option<Failure> = None;
    for chunk in grid.chunks(256) {
        let tries: Vec<Result<(), Failure>> = chunk.par_iter().map(try_grasp).collect();
        for t in tries {
            match t {
                Ok(()) => return None,
                Err(f) => {
                    if furthest.as_ref().is_none_or(|b| stage(&f) > stage(b)) {
                        furthest = Some(f);
                    }
                }
            }
        }
    }
    Some(furthest.map_or_else(|| "missed".into(), |f| f.cause()))
}

/// The rows as `premise.csv` (object, mass, poses, poses passing, their share, passes, the
/// failing rule of the most likely failing pose).
pub fn csv(rows: &[PremiseRow]) -> Vec<u8> {
    let mut w = csv::Writer::from_writer(Vec::new());
    let header =
        ["object", "mass_kg", "poses", "poses_passing", "passing_share", "passes", "failing_rule"];
    w.write_record(header).expect("in memory");
    for r in rows {
        w.write_record([
            r.object.clone(),
            format!("{:.4}", r.mass_kg),
            r.poses.to_string(),
            r.poses_passing.to_string(),
            format!("{:.3}", r.passing_share),
            r.passes.to_string(),
            r.failing_rule.clone().unwrap_or_default(),
        ])
        .expect("in memory");
    }
    w.into_inner().expect("in memory")
}
