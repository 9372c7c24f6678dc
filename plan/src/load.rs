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
//! [`estimate`] gives each object (cluster) a mass and centre of mass from its visible
//! points as a 2.5D solid: every [`COLUMN_M`]-wide column under the highest point seen in it
//! is full, at an assumed density. [`LoadCheck::torque`] predicts the bending torque of a
//! lift at a contact, with Eq. 4's speed scaling from the predicted static reading as the
//! force–torque loop would apply it; the planner ranks first the candidates whose torque is
//! within the limit and that are predicted to seal ([`crate::config::PlanConfig::load_check`]).
//!
//! The estimate is crude where the cloud is: a lying cylinder's 2.5D solid is 14 % too large,
//! hollow or light objects are heavier than assumed, and touching objects that cluster as one
//! are one heavy object whose centre lies between them. An over-estimate only makes the check
//! stricter, and when no candidate passes the planner ranks as without it.

use crate::speed::{SpeedConfig, Wrench, speed_scale};
use parry3d_f64::glamx::DVec3;
use serde::{Deserialize, Serialize};
use std::collections::HashMap;
use std::f64::consts::PI;

/// Gravity (m/s²).
pub const G: f64 = 9.81;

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

/// What the load check assumes about the objects and the robot.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LoadCheck {
    /// Assumed density of the objects (kg/m³); 400 is light packaging and household goods
    /// (the simulated scenes' `DEFAULT_DENSITY`).
    pub density_kg_m3: f64,
    /// The lift's peak acceleration at full speed (m/s²).
    pub lift_accel_m_s2: f64,
    /// The cup's bending stiffness `k` (the metric's `elastic_k`): the limit is `π r_mm k`.
    pub elastic_k: f64,
    /// A candidate passes when its predicted torque is at most this share of the limit.
    pub margin: f64,
    /// Eq. 4, as the force–torque loop slows the lift.
    pub speed: SpeedConfig,
}

impl Default for LoadCheck {
    fn default() -> Self {
        Self {
            density_kg_m3: 400.0,
            lift_accel_m_s2: 10.0,
            elastic_k: suction_grasp::MetricConfig::default().elastic_k,
            margin: 1.0,
            speed: SpeedConfig::default(),
        }
    }
}

impl LoadCheck {
    /// The cup's elastic bending limit (N·m) at cup radius `radius_mm`.
    pub fn limit(&self, radius_mm: f64) -> f64 {
        PI * radius_mm * self.elastic_k
    }

    /// The bending torque (N·m) of lifting `load` by a contact at `contact`: the weight and
    /// the inertial load at the centre of mass, the acceleration scaled by Eq. 4 from the
    /// static reading (straight-down approach, so the lever is horizontal).
    pub fn torque(&self, load: &Load, contact: DVec3) -> f64 {
        let lever = load.centre_of_mass - contact;
        let at = |accel: f64| {
            let force = DVec3::new(0.0, 0.0, -load.mass_kg * (G + accel));
            Wrench { force: force.to_array(), torque: lever.cross(force).to_array() }
        };
        let scale = speed_scale(&at(0.0), &self.speed);
        let t = at(self.lift_accel_m_s2 * scale).torque;
        t[0].hypot(t[1])
    }

    /// Whether a lift whose bending torque is `torque` (N·m) stays within the margin of the
    /// limit at cup radius `radius_mm`.
    pub fn fits(&self, torque: f64, radius_mm: f64) -> bool {
        torque <= self.margin * self.limit(radius_mm)
    }

    /// The first setting out of range, named as in a config file, with what it must be.
    pub(crate) fn invalid(&self) -> Option<(&'static str, f64, &'static str)> {
        let positive = [
            ("density-kg-m3", self.density_kg_m3),
            ("elastic-k", self.elastic_k),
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
        // 0.3 kg holds near the centre and not 6 cm off it (limit 0.19 N·m at r = 20 mm).
        assert!(check.fits(t(0.02), 20.0));
        assert!(!check.fits(t(0.06), 20.0));
        // Twice the mass, half the reach or less.
        let heavy = Load { mass_kg: 0.6, ..load };
        assert!(!check.fits(check.torque(&heavy, DVec3::new(0.03, 0.0, 0.06)), 20.0));
        assert!(
            !LoadCheck { margin: 0.5, ..check }.fits(t(0.03), 20.0) && check.fits(t(0.03), 20.0)
        );
        assert!((check.limit(20.0) - PI * 20.0 * 0.003).abs() < 1e-12);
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
    }
}
