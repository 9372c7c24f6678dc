//! The lift's load, estimated from the cloud: which grasps the cup can hold an object by.
//!
//! The grasp metric (the label, and so every scorer trained on it) judges the seal and the
//! contact's wrench space, not the object: its mass and centre of mass are not in it. Lifting
//! at a point off the centre of mass bends the cup's lip with a torque `m (g + a) d` (`d` the
//! horizontal lever), and the lip lets go past its elastic limit `π r_mm k` (0.19 N·m at
//! r = 20 mm): a 0.3 kg object then holds only within about 3.5 cm of its centre of mass.
//! A scorer that ranks closer to the label concentrates its top k on the best *seal*, wherever
//! that lies, and the simulated benchmark drops more of those lifts (`docs/picking.md`,
//! "Ranking the planner's candidates").
//!
//! The bending limit is not the only one: a heavy object lifted by a tilted face slides out of
//! the cup (friction) or pulls off it (vacuum) with the lever at zero. [`SealLimits`] is the
//! one statement of what a sealed cup holds (the picking simulator's rule 5 applies it to the
//! true load, this check to the estimated one).
//!
//! [`estimate`] gives each object (cluster) a mass and centre of mass from its visible
//! points as a 2.5D solid: every [`COLUMN_M`]-wide column under the highest point seen in it
//! is full, at an assumed density. [`LoadCheck::lift`] predicts the lift's load at a contact,
//! with Eq. 4's speed scaling from the predicted static reading as the force–torque loop
//! would apply it, and the first of the cup's limits it would break on the surface the patch
//! shows (its plane fit's normal) at the predicted quality; the planner ranks first the
//! candidates whose lift holds and that are predicted to seal
//! ([`crate::config::PlanConfig::load_check`]).
//!
//! The estimate is crude where the cloud is: a lying cylinder's 2.5D solid is 14 % too large,
//! hollow or light objects are heavier than assumed, and touching objects that cluster as one
//! are one heavy object whose centre lies between them. An over-estimate only makes the check
//! stricter, and when no candidate passes the planner ranks as without it.

use crate::speed::{SpeedConfig, Wrench, speed_scale};
use parry3d_f64::glamx::DVec3;
use serde::{Deserialize, Serialize};
use std::collections::HashMap;
use suction_grasp::{MetricConfig, Radius};

pub use suction_grasp::hold::{G, LIFT_SHARE_CAP, Limit, SealLimits, lift_load};

/// Side of the columns of [`estimate`]'s 2.5D solid (m): about two pixels of a Kinect v2 at
/// 1 m, so every column of a visible surface holds a point.
pub const COLUMN_M: f64 = 0.005;

/// An object's estimated mass properties.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Load {
    /// Estimated mass (kg).
    pub mass_kg: f64,
    /// Estimated centre of mass, world frame (m).
    pub centre_of_mass: DVec3,
}

/// The mass and centre of mass of the 2.5D solid under `points` (world frame, the table at
/// z = 0) at `density_kg_m3`: each [`COLUMN_M`] column holding points is full from the table
/// to its highest point. `None` without points above the table.
pub fn estimate(points: &[DVec3], density_kg_m3: f64) -> Option<Load> {
    let mut top: HashMap<(i64, i64), f64> = HashMap::new();
    for p in points.iter().filter(|p| p.z > 0.0) {
        let key = ((p.x / COLUMN_M).floor() as i64, (p.y / COLUMN_M).floor() as i64);
        let z = top.entry(key).or_insert(p.z);
        *z = z.max(p.z);
    }
    let area = COLUMN_M * COLUMN_M;
    let (mut volume, mut moment) = (0.0, DVec3::ZERO);
    for (&(i, j), &h) in &top {
        let centre = DVec3::new((i as f64 + 0.5) * COLUMN_M, (j as f64 + 0.5) * COLUMN_M, h / 2.0);
        volume += area * h;
        moment += centre * (area * h);
    }
    (volume > 0.0)
        .then(|| Load { mass_kg: volume * density_kg_m3, centre_of_mass: moment / volume })
}

/// What the load check predicts for one lift ([`LoadCheck::lift`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Lift {
    /// The bending torque (N·m) at the contact.
    pub torque_nm: f64,
    /// The first limit the estimated load breaks, `None` when the cup holds it.
    pub breaks: Option<Limit>,
}

/// The horizontal part of a vertical lift's torque: the bending of a cup held upright.
fn bending(w: &Wrench) -> f64 {
    w.torque[0].hypot(w.torque[1])
}

/// What the load check assumes about the objects and the robot.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LoadCheck {
    /// Assumed density of the objects (kg/m³); 400 is light packaging and household goods
    /// (about the median of the YCB objects' published mass over their mesh volume).
    pub density_kg_m3: f64,
    /// The lift's peak acceleration at full speed (m/s²).
    pub lift_accel_m_s2: f64,
    /// The cup's bending stiffness `k` (the metric's `elastic_k`): the limit is `π r_mm k`.
    pub elastic_k: f64,
    /// The vacuum force `F_V` of a perfect seal (N; the metric's `vacuum_force_n`).
    pub vacuum_force_n: f64,
    /// The lip's friction coefficient `μ` (the metric's `friction`).
    pub friction: f64,
    /// A candidate passes when the cup holds its estimated load divided by this: at 0.5 the
    /// load may use half of each limit.
    pub margin: f64,
    /// Eq. 4, as the force–torque loop slows the lift.
    pub speed: SpeedConfig,
}

impl Default for LoadCheck {
    fn default() -> Self {
        Self {
            density_kg_m3: 400.0,
            lift_accel_m_s2: 10.0,
            elastic_k: MetricConfig::default().elastic_k,
            vacuum_force_n: MetricConfig::default().vacuum_force_n,
            friction: MetricConfig::default().friction,
            margin: 1.0,
            speed: SpeedConfig::default(),
        }
    }
}

impl LoadCheck {
    /// The cup's limits as this check assumes them, for a cup of radius `radius_mm` and the
    /// quality scale `f_n` (N).
    fn limits(&self, radius_mm: f64, f_n: f64) -> SealLimits {
        SealLimits {
            vacuum_force_n: self.vacuum_force_n,
            normal_force_n: f_n,
            friction: self.friction,
            elastic_k: self.elastic_k,
            radius: Radius::from_mm(radius_mm),
        }
    }

    /// The cup's elastic bending limit (N·m) at cup radius `radius_mm`.
    pub fn limit(&self, radius_mm: f64) -> f64 {
        self.limits(radius_mm, MetricConfig::default().normal_force()).elastic_limit_nm()
    }

    /// The load on the cup (N, N·m about the contact) of lifting `load` by a contact at
    /// `contact`: the weight and the inertial load at the centre of mass, the acceleration
    /// scaled by Eq. 4 from the static reading (straight-down approach, vertical lift).
    pub fn wrench(&self, load: &Load, contact: DVec3) -> Wrench {
        let lever = load.centre_of_mass - contact;
        let at = |accel: f64| {
            let force = DVec3::new(0.0, 0.0, -load.mass_kg * (G + accel));
            Wrench { force: force.to_array(), torque: lever.cross(force).to_array() }
        };
        let scale = speed_scale(&at(0.0), &self.speed);
        at(self.lift_accel_m_s2 * scale)
    }

    /// The bending torque (N·m) of lifting `load` by a contact at `contact` ([`Self::wrench`];
    /// the lever is horizontal).
    pub fn torque(&self, load: &Load, contact: DVec3) -> f64 {
        bending(&self.wrench(load, contact))
    }

    /// The lift of `load` by a cup of radius `radius_mm` at `contact` on a surface of unit
    /// normal `normal`, sealed with predicted quality `q` on the scale `f_n` (N): its torque,
    /// and the first of the cup's limits ([`SealLimits`]) the load over the margin breaks.
    pub fn lift(
        &self,
        load: &Load,
        contact: DVec3,
        normal: DVec3,
        q: f64,
        radius_mm: f64,
        f_n: f64,
    ) -> Lift {
        let w = self.wrench(load, contact);
        let over = |v: [f64; 3]| (DVec3::from_array(v) / self.margin).to_array();
        let scaled = Wrench { force: over(w.force), torque: over(w.torque) };
        let breaks = self.limits(radius_mm, f_n).check(&scaled, normal, q).err();
        Lift { torque_nm: bending(&w), breaks }
    }

    /// The first setting out of range, named as in a config file, with what it must be.
    pub(crate) fn invalid(&self) -> Option<(&'static str, f64, &'static str)> {
        let positive = [
            ("density-kg-m3", self.density_kg_m3),
            ("elastic-k", self.elastic_k),
            ("vacuum-force-n", self.vacuum_force_n),
            ("friction", self.friction),
            ("margin", self.margin),
        ];
        positive
            .into_iter()
            .find(|(_, v)| !(v.is_finite() && *v > 0.0))
            .map(|(name, v)| (name, v, "must be positive"))
            .or_else(|| {
                let a = self.lift_accel_m_s2;
                (!(a.is_finite() && a >= 0.0)).then_some((
                    "lift-accel-m-s2",
                    a,
                    "must be 0 or positive",
                ))
            })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The visible top of a box `[x0, x1] × [y0, y1]` of height `h`, 2 mm apart.
    fn box_top(x0: f64, x1: f64, y0: f64, y1: f64, h: f64) -> Vec<DVec3> {
        let mut out = Vec::new();
        let (nx, ny) = (((x1 - x0) / 0.002) as usize, ((y1 - y0) / 0.002) as usize);
        for i in 0..nx {
            for j in 0..ny {
                out.push(DVec3::new(
                    x0 + 0.001 + i as f64 * 0.002,
                    y0 + 0.001 + j as f64 * 0.002,
                    h,
                ));
            }
        }
        out
    }

    #[test]
    fn a_box_top_gives_the_box_mass_and_centre() {
        // 10 × 6 cm, 4 cm high, on column boundaries: 240 cm³ → 96 g at 400 kg/m³.
        let load = estimate(&box_top(0.0, 0.10, 0.0, 0.06, 0.04), 400.0).unwrap();
        assert!((load.mass_kg - 0.096).abs() < 1e-9, "{load:?}");
        let c = load.centre_of_mass;
        assert!((c - DVec3::new(0.05, 0.03, 0.02)).length() < 1e-9, "{c:?}");
        assert!(estimate(&[DVec3::new(0.0, 0.0, -0.001)], 400.0).is_none());
    }

    #[test]
    fn the_torque_grows_with_the_lever_and_the_check_has_a_reach() {
        let check = LoadCheck::default();
        let load = Load { mass_kg: 0.3, centre_of_mass: DVec3::new(0.0, 0.0, 0.03) };
        // Straight above the centre of mass: no bending at all.
        assert!(check.torque(&load, DVec3::new(0.0, 0.0, 0.06)) < 1e-12);
        let t = |d: f64| check.torque(&load, DVec3::new(d, 0.0, 0.06));
        assert!(t(0.01) < t(0.02) && t(0.02) < t(0.04));
        // Static lever torque m g d, then the slowed lift adds to it: between the two bounds.
        let d = 0.02;
        assert!(t(d) > 0.3 * G * d && t(d) < 0.3 * (G + 10.0) * d);
        // On a level face, 0.3 kg holds near the centre and not 6 cm off it (the bending limit,
        // 0.19 N·m at r = 20 mm).
        let holds = |check: &LoadCheck, load: &Load, d: f64| {
            let lift = check.lift(load, DVec3::new(d, 0.0, 0.06), DVec3::Z, 1.0, 20.0, 35.0);
            lift.breaks.is_none()
        };
        assert!(holds(&check, &load, 0.02));
        assert!(!holds(&check, &load, 0.06));
        // Twice the mass, half the reach or less.
        let heavy = Load { mass_kg: 0.6, ..load };
        assert!(!holds(&check, &heavy, 0.03));
        assert!(!holds(&LoadCheck { margin: 0.5, ..check }, &load, 0.03));
        assert!(holds(&check, &load, 0.03));
        assert!((check.limit(20.0) - std::f64::consts::PI * 20.0 * 0.003).abs() < 1e-12);
    }

    fn tilted(deg: f64) -> DVec3 {
        let a = deg.to_radians();
        DVec3::new(a.sin(), 0.0, a.cos())
    }

    #[test]
    fn a_heavy_object_slides_off_a_tilted_face_with_no_lever() {
        let check = LoadCheck::default();
        // 1 kg straight under the contact: no bending, about 19 N of load at the slowed lift.
        let load = Load { mass_kg: 1.0, centre_of_mass: DVec3::new(0.0, 0.0, 0.03) };
        let at = DVec3::new(0.0, 0.0, 0.06);
        let level = check.lift(&load, at, DVec3::Z, 1.0, 20.0, 35.0);
        assert!(level.torque_nm < 1e-12 && level.breaks.is_none(), "{level:?}");
        let steep = check.lift(&load, at, tilted(25.0), 1.0, 20.0, 35.0);
        assert_eq!(steep.breaks, Some(Limit::Friction), "{steep:?}");
        // A light one holds there; with half the capacity it does not.
        let light = Load { mass_kg: 0.3, ..load };
        assert_eq!(check.lift(&light, at, tilted(25.0), 1.0, 20.0, 35.0).breaks, None);
        let strict = LoadCheck { margin: 0.25, ..check };
        assert!(strict.lift(&light, at, tilted(25.0), 1.0, 20.0, 35.0).breaks.is_some());
        // The predicted quality derates the vacuum: a poor seal does not carry the 1 kg.
        assert_eq!(check.lift(&load, at, DVec3::Z, 20.0, 20.0, 35.0).breaks, Some(Limit::Vacuum));
        // Off the centre of mass, the bending limit as before.
        let off = check.lift(&light, DVec3::new(0.06, 0.0, 0.06), DVec3::Z, 1.0, 20.0, 35.0);
        assert_eq!(off.breaks, Some(Limit::ElasticTorque));
        assert!((off.torque_nm - check.torque(&light, DVec3::new(0.06, 0.0, 0.06))).abs() < 1e-12);
    }

    #[test]
    fn only_positive_settings_are_valid() {
        assert_eq!(LoadCheck::default().invalid(), None);
        let bad = LoadCheck { density_kg_m3: 0.0, ..LoadCheck::default() };
        assert_eq!(bad.invalid().map(|b| b.0), Some("density-kg-m3"));
        let bad = LoadCheck { margin: f64::NAN, ..LoadCheck::default() };
        assert_eq!(bad.invalid().map(|b| b.0), Some("margin"));
        let zero_accel = LoadCheck { lift_accel_m_s2: 0.0, ..LoadCheck::default() };
        assert_eq!(zero_accel.invalid(), None);
        let bad = LoadCheck { lift_accel_m_s2: -1.0, ..LoadCheck::default() };
        assert_eq!(bad.invalid().map(|b| b.0), Some("lift-accel-m-s2"));
        let bad = LoadCheck { friction: 0.0, ..LoadCheck::default() };
        assert_eq!(bad.invalid().map(|b| b.0), Some("friction"));
    }
}
