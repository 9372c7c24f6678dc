//! Eq. 4: the robot's speed scaled down by the force–torque reading.
//!
//! The gripper slows when the wrench on it grows: torque about the cup's x and y axes (the
//! object hangs off-centre and peels the lip) and force along its axis. The shared docs do not
//! spell the paper's Eq. 4 out, so this is the toolkit's reading of it, with the paper's
//! constants: a linear penalty of each normalised reading,
//!
//! `v = v_max · clamp(1 − k_x |τ_x|/τ_ref − k_y |τ_y|/τ_ref − k_f |f_z|/f_ref, s_min, 1)`,
//!
//! `k = 0.3 / 0.3 / 0.05`, `τ_ref = 0.3 N·m`, `f_ref = 9 N`. The lift's dynamic wrench scales
//! with the acceleration, which scales with the speed, so a lower speed lowers it.

use serde::{Deserialize, Serialize};

pub use suction_grasp::hold::Wrench;

/// Eq. 4's constants.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SpeedConfig {
    /// Weight of |τ_x| / τ_ref.
    pub k_tx: f64,
    /// Weight of |τ_y| / τ_ref.
    pub k_ty: f64,
    /// Weight of |f_z| / f_ref.
    pub k_f: f64,
    /// Reference torque (N·m).
    pub tau_ref: f64,
    /// Reference force (N).
    pub f_ref: f64,
    /// The speed never drops below this share of the maximum.
    pub min_scale: f64,
}

impl Default for SpeedConfig {
    fn default() -> Self {
        Self { k_tx: 0.3, k_ty: 0.3, k_f: 0.05, tau_ref: 0.3, f_ref: 9.0, min_scale: 0.1 }
    }
}

/// Eq. 4: the share of the maximum speed (in `[min_scale, 1]`) for a reading.
pub fn speed_scale(reading: &Wrench, cfg: &SpeedConfig) -> f64 {
    let s = 1.0
        - cfg.k_tx * reading.torque[0].abs() / cfg.tau_ref
        - cfg.k_ty * reading.torque[1].abs() / cfg.tau_ref
        - cfg.k_f * reading.force[2].abs() / cfg.f_ref;
    s.clamp(cfg.min_scale, 1.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn no_load_is_full_speed_and_load_slows_down() {
        let cfg = SpeedConfig::default();
        assert_eq!(speed_scale(&Wrench::default(), &cfg), 1.0);
        let tilted = Wrench { force: [0.0, 0.0, 9.0], torque: [0.3, 0.0, 0.0] };
        assert!((speed_scale(&tilted, &cfg) - (1.0 - 0.3 - 0.05)).abs() < 1e-12);
        let both = Wrench { force: [0.0, 0.0, 9.0], torque: [0.3, -0.3, 0.0] };
        assert!(speed_scale(&both, &cfg) < speed_scale(&tilted, &cfg));
        let huge = Wrench { force: [0.0; 3], torque: [10.0, 10.0, 0.0] };
        assert_eq!(speed_scale(&huge, &cfg), cfg.min_scale);
    }
}
