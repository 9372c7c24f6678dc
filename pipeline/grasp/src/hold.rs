//! What a sealed cup holds: the limits a load on the cup must stay within (`docs/picking.md`,
//! rule 5), shared by the planner's load check (an estimated load), the picking benchmark's
//! execution model (the true load) and the scene source's lift labels.

use crate::{MetricConfig, Radius};
use parry3d_f64::glamx::DVec3;
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

/// Gravity (m/s²).
pub const G: f64 = 9.81;

/// A force–torque reading in the gripper frame (N, N·m).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Wrench {
    /// Force (N).
    pub force: [f64; 3],
    /// Torque (N·m).
    pub torque: [f64; 3],
}

/// The limit of a sealed cup a load breaks ([`SealLimits::check`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Limit {
    /// The pull along the cup's axis exceeds the vacuum force the seal transmits.
    Vacuum,
    /// The force across the lip exceeds friction on what the vacuum still presses down.
    Friction,
    /// The bending torque exceeds the lip's elastic limit `π r_mm k`.
    ElasticTorque,
    /// The twist about the cup's axis exceeds friction over the lip's radius.
    Torsion,
}

impl Limit {
    /// The name the picking reports use.
    pub const fn name(self) -> &'static str {
        match self {
            Limit::Vacuum => "vacuum",
            Limit::Friction => "friction",
            Limit::ElasticTorque => "elastic torque",
            Limit::Torsion => "torsion",
        }
    }
}

impl std::fmt::Display for Limit {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// What a sealed cup holds (`docs/picking.md`, rule 5): the vacuum force `F_V`, derated to
/// `F_V (1 − q/F_N)` by the seal's quality `q` (a worse seal geometry transmits less of it),
/// must carry the pull along the seal's normal; the force across it must stay within friction
/// `μ N` of the normal force `N` left; the bending torque within the elastic limit
/// `π r_mm k`; the twist within `μ r N`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SealLimits {
    /// Vacuum force `F_V` of a perfect seal (N).
    pub vacuum_force_n: f64,
    /// The metric's `F_N` (N), the scale of the quality.
    pub normal_force_n: f64,
    /// Friction coefficient `μ` of the lip.
    pub friction: f64,
    /// The lip's bending stiffness `k` (the metric's `elastic_k`).
    pub elastic_k: f64,
    /// Cup radius.
    pub radius: Radius,
}

impl SealLimits {
    /// The metric's limits for a cup of `radius`.
    pub fn of(metric: &MetricConfig, radius: Radius) -> Self {
        Self {
            vacuum_force_n: metric.vacuum_force_n,
            normal_force_n: metric.normal_force(),
            friction: metric.friction,
            elastic_k: metric.elastic_k,
            radius,
        }
    }

    /// The lip's elastic bending limit `π r_mm k` (N·m).
    pub fn elastic_limit_nm(&self) -> f64 {
        PI * self.radius.mm() * self.elastic_k
    }

    /// The first limit the load `wrench` on the cup (force and torque about the contact) breaks
    /// on a seal of quality `q` (N) whose surface has the unit normal `normal`.
    pub fn check(&self, wrench: &Wrench, normal: DVec3, q: f64) -> Result<(), Limit> {
        let (f, t, n) = (DVec3::from_array(wrench.force), DVec3::from_array(wrench.torque), normal);
        let capacity = self.vacuum_force_n * (1.0 - q / self.normal_force_n).clamp(0.0, 1.0);
        let pull = -f.dot(n);
        if pull > capacity {
            return Err(Limit::Vacuum);
        }
        let pressed = capacity - pull;
        if (f - n * f.dot(n)).length() > self.friction * pressed {
            return Err(Limit::Friction);
        }
        if (t - n * t.dot(n)).length() > self.elastic_limit_nm() {
            return Err(Limit::ElasticTorque);
        }
        if t.dot(n).abs() > self.friction * self.radius.m() * pressed {
            return Err(Limit::Torsion);
        }
        Ok(())
    }

    /// The load's share of the cup's capacity: the largest of the four demands of
    /// [`check`](Self::check) over its limit (pull over the derated vacuum force, the force
    /// across the lip over friction, bending over the elastic limit, twist over torsional
    /// friction). At most 1 exactly when `check` passes; [`LIFT_SHARE_CAP`] when nothing is
    /// left to hold the load (no seal: `q = F_N`).
    pub fn share(&self, wrench: &Wrench, normal: DVec3, q: f64) -> f64 {
        let (f, t, n) = (DVec3::from_array(wrench.force), DVec3::from_array(wrench.torque), normal);
        let capacity = self.vacuum_force_n * (1.0 - q / self.normal_force_n).clamp(0.0, 1.0);
        let pull = -f.dot(n);
        let pressed = capacity - pull;
        let ratio = |demand: f64, limit: f64| {
            if demand <= 0.0 {
                0.0
            } else if limit <= 0.0 {
                LIFT_SHARE_CAP
            } else {
                (demand / limit).min(LIFT_SHARE_CAP)
            }
        };
        let vacuum = ratio(pull, capacity);
        if vacuum > 1.0 {
            return vacuum;
        }
        let friction = ratio((f - n * f.dot(n)).length(), self.friction * pressed);
        let bending = ratio((t - n * t.dot(n)).length(), self.elastic_limit_nm());
        let torsion = ratio(t.dot(n).abs(), self.friction * self.radius.m() * pressed);
        vacuum.max(friction).max(bending).max(torsion)
    }
}

/// The load on the cup when it holds a mass `m` (kg) with centre of mass `com` at the contact
/// `contact`, accelerating upward at `accel` (m/s²): the force (downward) and its torque about
/// the contact, as the wrist's F/T sensor reads them (gripper frame = world axes, cup
/// vertical). The picking benchmark's execution model and the scene source's labels share it.
pub fn lift_load(m: f64, com: DVec3, contact: DVec3, accel: f64) -> Wrench {
    let force = DVec3::new(0.0, 0.0, -m * (G + accel));
    let torque = (com - contact).cross(force);
    Wrench { force: force.to_array(), torque: torque.to_array() }
}

/// The largest [`SealLimits::share`] reported: a load this many times the capacity, or a cup
/// with no capacity left, counts the same (a label for training, not a force).
pub const LIFT_SHARE_CAP: f64 = 10.0;

#[cfg(test)]
mod tests {
    use super::*;

    fn tilted(deg: f64) -> DVec3 {
        let a = deg.to_radians();
        DVec3::new(a.sin(), 0.0, a.cos())
    }

    #[test]
    fn the_seal_limits_name_the_first_one_a_load_breaks() {
        let limits = SealLimits::of(&MetricConfig::default(), Radius::from_mm(20.0));
        let down = |n: f64| Wrench { force: [0.0, 0.0, -n], torque: [0.0; 3] };
        // Level: the perfect seal carries up to F_V = 25 N, a leakier one (q = 17.5 N, half of
        // F_N) half of that.
        assert_eq!(limits.check(&down(24.0), DVec3::Z, 0.0), Ok(()));
        assert_eq!(limits.check(&down(26.0), DVec3::Z, 0.0), Err(Limit::Vacuum));
        assert_eq!(limits.check(&down(13.0), DVec3::Z, 17.5), Err(Limit::Vacuum));
        // Tilted by 30°: 10 N pulls 8.7 N along the normal and slides 5 N across it, within
        // μ (25 − 8.7) = 8.2 N; 20 N slides 10 N across against μ (25 − 17.3) = 3.8 N.
        assert_eq!(limits.check(&down(10.0), tilted(30.0), 0.0), Ok(()));
        assert_eq!(limits.check(&down(20.0), tilted(30.0), 0.0), Err(Limit::Friction));
        // Bending past π r_mm k = 0.188 N·m, and twisting past μ r N.
        let bent = Wrench { force: [0.0, 0.0, -5.0], torque: [0.2, 0.0, 0.0] };
        assert_eq!(limits.check(&bent, DVec3::Z, 0.0), Err(Limit::ElasticTorque));
        let twisted = Wrench { force: [0.0, 0.0, -5.0], torque: [0.0, 0.0, 0.3] };
        assert_eq!(limits.check(&twisted, DVec3::Z, 0.0), Err(Limit::Torsion));
        assert_eq!(Limit::ElasticTorque.to_string(), "elastic torque");
    }

    #[test]
    fn the_share_is_at_most_one_exactly_when_the_check_passes() {
        let limits = SealLimits::of(&MetricConfig::default(), Radius::from_mm(20.0));
        let mut checked = [0usize; 2];
        for kg in [0.05, 0.3, 0.8, 1.5, 3.0] {
            for lever_mm in [0.0, 5.0, 20.0, 60.0] {
                for deg in [0.0, 15.0, 35.0] {
                    for q in [0.0, 5.0, 20.0, 35.0] {
                        let w = Wrench {
                            force: [0.0, 0.0, -kg * 20.0],
                            torque: [0.0, kg * 20.0 * lever_mm / 1000.0, 0.0],
                        };
                        let (share, ok) =
                            (limits.share(&w, tilted(deg), q), limits.check(&w, tilted(deg), q));
                        assert_eq!(
                            share <= 1.0,
                            ok.is_ok(),
                            "{kg} kg {lever_mm} mm {deg}° q {q}: {share} {ok:?}"
                        );
                        assert!((0.0..=LIFT_SHARE_CAP).contains(&share));
                        checked[usize::from(ok.is_ok())] += 1;
                    }
                }
            }
        }
        assert!(checked[0] > 20 && checked[1] > 20, "{checked:?}");
        // No seal, no capacity: the cap.
        let light = Wrench { force: [0.0, 0.0, -1.0], torque: [0.0; 3] };
        assert_eq!(limits.share(&light, DVec3::Z, 35.0), LIFT_SHARE_CAP);
        assert!((limits.share(&light, DVec3::Z, 0.0) - 1.0 / 25.0).abs() < 1e-12);
    }
}
