//! The execution model: what happens when the robot tries the planner's grasp on the **true**
//! scene. Each rule is one function; [`execute`] applies them in the order a robot meets them.
//! `docs/picking.md` explains the rules and their constants.
//!
//! 1. [`grasped_object`]: the cup's centre line must land on an object, not the table.
//! 2. [`tool_collision`]: the tool (a cylinder around the cup, above its lip) must not hit
//!    anything on the way down; the F/T sensor's force passes the abort threshold if it does.
//! 3. [`seal`]: the metric's seal test and QP at the rotation the gripper happens to have, on
//!    the whole scene's height field, so a neighbour or the table under the ring breaks it.
//! 4. [`tips`]: the approach force, with the object's weight, must fall inside the object's
//!    support polygon (its settled contacts with what lies below, from the rigid-body
//!    simulation), or the object tips before the seal forms.
//! 5. [`holds`]: lifting, the cup must hold the object's weight plus the lift's inertial load,
//!    applied at its centre of mass, within the metric's vacuum, friction, elastic-torque and
//!    torsion limits, the vacuum derated by the QP's quality.
//!
//! Eq. 4 ([`suction_plan::speed`]) enters at step 5: with force–torque feedback the static
//! reading after lift-off scales the lift speed, and so its acceleration, down.

use crate::field::{Hit, SceneField};
use serde::{Deserialize, Serialize};
use suction_grasp::grasp::rotations;
use suction_grasp::math::{Vec2, Vector};
use suction_grasp::qp::{QpSolution, solve};
use suction_grasp::raycast::HeightField;
use suction_grasp::seal::{Interior, Ring, test_seal};
use suction_grasp::wrench::WrenchProblem;
use suction_grasp::{MetricConfig, Radius};
use suction_plan::load::{Limit, SealLimits};
use suction_plan::speed::{SpeedConfig, Wrench, speed_scale};

/// Gravity (m/s²): the planner's load check uses the same constant.
pub use suction_plan::load::G;

/// The robot and gripper constants of the execution model.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ExecConfig {
    /// The metric's constants (seal, forces, limits).
    pub metric: MetricConfig,
    /// Cup radius (mm).
    pub radius_mm: f64,
    /// Radius of the tool body above the cup (m).
    pub tool_radius_m: f64,
    /// Height of the cup from its lip to the tool body (m).
    pub cup_height_m: f64,
    /// Peak lift acceleration at full speed (m/s²).
    pub lift_accel_max: f64,
    /// The load must fall at least this far inside the support polygon (m).
    pub support_margin_m: f64,
    /// Eq. 4.
    pub speed: SpeedConfig,
    /// The robot's positioning error (mm): each attempt's grasp centre is moved in the table
    /// plane by a Gaussian offset of this standard deviation in x and in y
    /// ([`position_offset`], seeded by the episode and the attempt) before it is executed. 0,
    /// the default, executes exactly where the planner aimed; a hand–eye calibration is
    /// seldom better than a millimetre, and some grasps hold only within one
    /// (`docs/experiments.md`, "Why CNNB-CL fails on the capsule").
    #[serde(skip_serializing_if = "is_zero")]
    pub position_error_mm: f64,
}

fn is_zero(x: &f64) -> bool {
    *x == 0.0
}

/// The offset (m, table plane) [`ExecConfig::position_error_mm`] gives attempt `attempt` of
/// the episode seeded `seed`; zero when the error is 0.
pub fn position_offset(sigma_mm: f64, seed: u64, attempt: u64) -> Vec2 {
    use rand::SeedableRng;
    use rand_distr::{Distribution, Normal};
    if sigma_mm <= 0.0 {
        return Vec2::ZERO;
    }
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(
        seed ^ 0x0FF5_E7E5 ^ (attempt + 1).wrapping_mul(0x9E37_79B9_7F4A_7C15),
    );
    let n = Normal::new(0.0, sigma_mm / 1000.0).expect("a positive standard deviation");
    Vec2::new(n.sample(&mut rng), n.sample(&mut rng))
}

impl Default for ExecConfig {
    fn default() -> Self {
        Self {
            metric: MetricConfig::default(),
            radius_mm: 20.0,
            tool_radius_m: 0.025,
            cup_height_m: 0.03,
            lift_accel_max: 10.0,
            support_margin_m: suction_scene::support::SUPPORT_MARGIN_M,
            speed: SpeedConfig::default(),
            position_error_mm: 0.0,
        }
    }
}

/// Why a trial failed.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "failure", rename_all = "kebab-case")]
pub enum Failure {
    /// The centre line hit the table or nothing.
    Missed,
    /// The tool hit a surface above the cup: the F/T force passed the abort threshold.
    Collision {
        /// How far above the lip the obstacle rises (mm).
        rise_mm: f64,
    },
    /// The cup did not seal (the check that failed).
    NoSeal {
        /// The seal check that failed (spec §4 numbering).
        check: u8,
    },
    /// The object tipped under the approach force before the seal formed.
    BadlySupported {
        /// How far outside the support polygon (shrunk by the margin) the load fell (mm);
        /// `None` when nothing holds the object from below.
        outside_mm: Option<f64>,
    },
    /// The object dropped during the lift.
    Dropped {
        /// The limit the load exceeded.
        limit: String,
    },
}

impl Failure {
    /// The failure's cause as the reports word it: "no seal (check 2)", "tipped", "dropped
    /// (elastic torque)"…
    pub fn cause(&self) -> String {
        match self {
            Failure::Missed => "missed".into(),
            Failure::Collision { .. } => "collision".into(),
            Failure::NoSeal { check } => format!("no seal (check {check})"),
            Failure::BadlySupported { .. } => "tipped".into(),
            Failure::Dropped { limit } => format!("dropped ({limit})"),
        }
    }
}

/// The outcome of one executed grasp.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Trial {
    /// The object the cup landed on (scene index), if any.
    pub object: Option<usize>,
    /// `None` on success.
    pub failure: Option<Failure>,
    /// The octagon rotation the gripper had (radians).
    pub phi: f64,
    /// The true quality of the grasp at that rotation (N, `F_N` unsealed).
    pub quality_true: f64,
    /// The F/T reading after lift-off (static), when the lift started.
    pub reading: Option<Wrench>,
    /// The lift speed's share of the maximum (Eq. 4 with feedback, 1 without).
    pub speed_scale: f64,
}

impl Trial {
    /// Whether the object was lifted.
    pub fn success(&self) -> bool {
        self.failure.is_none()
    }
}

/// Rule 1: the object under the grasp centre.
pub fn grasped_object(field: &SceneField<'_>, xy: Vec2) -> Option<usize> {
    match field.probe_hit(xy.x, xy.y) {
        Some((_, Hit::Object(k))) => Some(k),
        _ => None,
    }
}

/// Rule 2: how far (m) the highest surface within the tool's radius rises above the cup's
/// top (lip height + cup height) when the lip reaches `c_z`; `None` when it is clear.
pub fn tool_collision(field: &SceneField<'_>, xy: Vec2, c_z: f64, cfg: &ExecConfig) -> Option<f64> {
    let r = cfg.tool_radius_m;
    let step = r / 8.0;
    let mut highest = f64::NEG_INFINITY;
    for i in -8i32..=8 {
        for j in -8i32..=8 {
            let d = Vec2::new(i as f64 * step, j as f64 * step);
            if d.length() <= r
                && let Some((h, _)) = field.probe_hit(xy.x + d.x, xy.y + d.y)
            {
                highest = highest.max(h.height);
            }
        }
    }
    let rise = highest - (c_z + cfg.cup_height_m);
    (rise > 0.0).then_some(rise)
}

/// Rule 3: the seal test and QP of rotation `phi` on the true scene.
pub fn seal(
    field: &SceneField<'_>,
    xy: Vec2,
    phi: f64,
    cfg: &ExecConfig,
) -> Result<(Ring, QpSolution), u8> {
    let r = Radius::from_mm(cfg.radius_mm).m();
    let ring = test_seal(field, xy, r, phi, &cfg.metric, &mut Interior::default())
        .map_err(|f| f.check())?;
    let qp = solve(&WrenchProblem::new(&ring, r, &cfg.metric), cfg.metric.solver);
    Ok((ring, qp))
}

pub use suction_scene::support::{convex_hull_2d, inside_distance};

/// Rule 4 ([`suction_scene::support`], the rule the scene source's `tips` labels share):
/// whether pressing object `k` at `xy` with the approach force tips it, given its support
/// contacts `support` (`suction_scene::physics::Physics::support_points`). Returns how far
/// outside (m) when it tips (infinite when nothing supports it).
pub fn tips(
    field: &SceneField<'_>,
    k: usize,
    support: &[Vec2],
    xy: Vec2,
    cfg: &ExecConfig,
) -> Option<f64> {
    let obj = field.object(k)?;
    suction_scene::support::tips(
        obj,
        support,
        xy,
        cfg.metric.approach_force_n,
        cfg.support_margin_m,
    )
}

/// The load on the cup when it holds a mass `m` with centre of mass `com` at the contact
/// `contact`, accelerating upward at `accel`: the force (downward) and its torque about the
/// contact, as the wrist's F/T sensor reads them (gripper frame = world axes, cup vertical).
pub fn load(m: f64, com: Vector, contact: Vector, accel: f64) -> Wrench {
    suction_plan::load::lift_load(m, com, contact, accel)
}

/// The limit [`holds`] names when the bending torque exceeds the cup's elastic limit (the
/// report counts these drops per strategy).
pub const ELASTIC_TORQUE: &str = Limit::ElasticTorque.name();

/// Rule 5: whether the sealed `ring` (with QP quality `q`) holds `load`: the cup's limits
/// ([`SealLimits`], the definition the planner's load check shares) on the ring's mean normal.
/// Returns the name of the first limit exceeded.
pub fn holds(load: &Wrench, ring: &Ring, q: f64, cfg: &ExecConfig) -> Result<(), &'static str> {
    let n = ring.normals.iter().map(|v| Vector::from_array(*v)).sum::<Vector>().normalize();
    SealLimits::of(&cfg.metric, Radius::from_mm(cfg.radius_mm))
        .check(load, n, q)
        .map_err(Limit::name)
}

/// Executes the grasp at `xy` with the gripper at rotation index `rotation` (of the metric's
/// `M`), with or without force–torque speed scaling (Eq. 4); `support(k)` gives object `k`'s
/// support contacts (rule 4).
pub fn execute(
    field: &SceneField<'_>,
    support: &dyn Fn(usize) -> Vec<Vec2>,
    xy: Vec2,
    rotation: u32,
    feedback: bool,
    cfg: &ExecConfig,
) -> Trial {
    let phi = rotations(&cfg.metric)
        .nth(rotation as usize % cfg.metric.rotations as usize)
        .unwrap_or(0.0);
    let f_n = cfg.metric.normal_force();
    let mut trial = Trial {
        object: None,
        failure: None,
        phi,
        quality_true: f_n,
        reading: None,
        speed_scale: 1.0,
    };
    let fail = |mut t: Trial, f: Failure| {
        t.failure = Some(f);
        t
    };
    let Some(k) = grasped_object(field, xy) else { return fail(trial, Failure::Missed) };
    trial.object = Some(k);
    let c_z = field.probe(xy.x, xy.y).map_or(0.0, |h| h.height);
    // The F/T force jumps past the abort threshold when the tool meets an obstacle.
    if let Some(rise) = tool_collision(field, xy, c_z, cfg) {
        return fail(trial, Failure::Collision { rise_mm: rise * 1000.0 });
    }
    let (ring, qp) = match seal(field, xy, phi, cfg) {
        Ok(s) => s,
        // No vacuum builds up: the F/T reading shows no pull when the lift starts.
        Err(check) => return fail(trial, Failure::NoSeal { check }),
    };
    trial.quality_true = qp.quality.min(f_n);
    if let Some(out) = tips(field, k, &support(k), xy, cfg) {
        let outside_mm = out.is_finite().then_some(out * 1000.0);
        return fail(trial, Failure::BadlySupported { outside_mm });
    }
    let obj = field.object(k).expect("grasped object is in the field");
    let contact = Vector::from_array(ring.center);
    let com = obj.center_of_mass();
    let reading = load(obj.mass_kg, com, contact, 0.0);
    trial.reading = Some(reading);
    trial.speed_scale = if feedback { speed_scale(&reading, &cfg.speed) } else { 1.0 };
    let dynamic = load(obj.mass_kg, com, contact, cfg.lift_accel_max * trial.speed_scale);
    if let Err(limit) = holds(&dynamic, &ring, trial.quality_true, cfg) {
        return fail(trial, Failure::Dropped { limit: limit.into() });
    }
    trial
}
