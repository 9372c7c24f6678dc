//! Configuration of the metric and of example sampling, with the spec's defaults.
//!
//! Every constant of `grasp-metric.md` is a field here. The structs deserialize from TOML
//! (unknown keys are refused, missing keys take the default), so a dataset config can
//! override any of them, and the config written beside a dataset records all of them.

use serde::{Deserialize, Serialize};
use suction_schema::InvalidConfig;

/// The label's physics: seal model, forces and the QP (spec §4–5).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MetricConfig {
    /// Apex height over the octagon, as a multiple of the radius (`h_c = cone_ratio · r`).
    pub cone_ratio: f64,
    /// Strain limit `ε` of the seal springs (0.15: a bellows cup).
    pub strain_limit: f64,
    /// Approach force `F_z` (N).
    pub approach_force_n: f64,
    /// Vacuum force `F_V` (N).
    pub vacuum_force_n: f64,
    /// Friction coefficient `μ`.
    pub friction: f64,
    /// Elastic limit constant `k` (torque limit `π r_mm k` in N·m).
    pub elastic_k: f64,
    /// Number of octagon rotations `M` (`φ_m = m · (π/4) / M`).
    pub rotations: u32,
    /// A rotation is feasible when every slack is below this (N).
    pub feasible_tol_n: f64,
    /// Which QP solver computes the label.
    pub solver: QpSolverKind,
}

impl Default for MetricConfig {
    fn default() -> Self {
        Self {
            cone_ratio: 1.0,
            strain_limit: 0.15,
            approach_force_n: 10.0,
            vacuum_force_n: 25.0,
            friction: 0.5,
            elastic_k: 0.003,
            rotations: 8,
            feasible_tol_n: 1e-6,
            solver: QpSolverKind::ActiveSet,
        }
    }
}

impl MetricConfig {
    /// Normal force `F_N = F_z + F_V` (N): also the quality of an unsealed rotation.
    pub fn normal_force(&self) -> f64 {
        self.approach_force_n + self.vacuum_force_n
    }

    /// Checks ranges; the message names the field.
    pub fn validate(&self) -> Result<(), InvalidConfig> {
        let pos = |v: f64, name: &str| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(InvalidConfig::new(format!("metric.{name}"), format!("must be > 0, got {v}")))
            }
        };
        pos(self.cone_ratio, "cone_ratio")?;
        pos(self.strain_limit, "strain_limit")?;
        pos(self.approach_force_n + self.vacuum_force_n, "approach_force_n + vacuum_force_n")?;
        pos(self.friction, "friction")?;
        pos(self.elastic_k, "elastic_k")?;
        pos(self.feasible_tol_n, "feasible_tol_n")?;
        if self.vacuum_force_n < 0.0 || self.approach_force_n < 0.0 {
            return Err(InvalidConfig::new("metric forces", "must be >= 0"));
        }
        if self.rotations == 0 || self.rotations > 1024 {
            return Err(InvalidConfig::new(
                "metric.rotations",
                format!("must be in 1..=1024, got {}", self.rotations),
            ));
        }
        Ok(())
    }
}

/// The QP solver behind each sealed rotation's quality.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum QpSolverKind {
    /// The dedicated active-set solver (fast; checked against Clarabel in tests, and falls
    /// back to Clarabel if it ever fails to certify optimality).
    ActiveSet,
    /// Clarabel's interior-point solver (reference; about 40× slower).
    Clarabel,
}

/// Rendering of the observation patch (spec §6).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PatchConfig {
    /// Rays per cell side (`s`, so `s × s` rays per cell).
    pub supersample: u32,
}

impl Default for PatchConfig {
    fn default() -> Self {
        Self { supersample: 3 }
    }
}

/// How poses are drawn (spec §2).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum PoseMode {
    /// A stable resting pose, then a clutter tilt and a yaw.
    Stable,
    /// A rotation uniform on SO(3).
    Uniform,
}

/// How examples are drawn (spec §2, §3, §6, §7).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SamplingConfig {
    /// Pose distribution.
    pub pose_mode: PoseMode,
    /// Largest clutter tilt (degrees) in `stable` mode.
    pub tilt_max_deg: f64,
    /// Consecutive examples that share one pose ("views per pose").
    pub examples_per_pose: u32,
    /// Cup radius range `[lo, hi]` (mm), drawn uniformly.
    pub radius_mm: [f64; 2],
    /// Noise factor range `[lo, hi]` (fraction of the radius), drawn uniformly.
    pub noise_sigma: [f64; 2],
    /// Probability of keeping a grasp that seals in no rotation.
    pub unsealed_keep: f64,
    /// Give up on a pose after this many rejected candidates (a pose where nothing is ever
    /// kept means a broken mesh).
    pub max_attempts: u32,
}

impl Default for SamplingConfig {
    fn default() -> Self {
        Self {
            pose_mode: PoseMode::Stable,
            tilt_max_deg: 20.0,
            examples_per_pose: 16,
            radius_mm: [10.0, 30.0],
            noise_sigma: [0.01, 0.07],
            unsealed_keep: 0.1,
            max_attempts: 100_000,
        }
    }
}

impl SamplingConfig {
    /// Checks ranges; the message names the field.
    pub fn validate(&self) -> Result<(), InvalidConfig> {
        let [r0, r1] = self.radius_mm;
        if !(r0.is_finite() && r1.is_finite() && 0.0 < r0 && r0 <= r1) {
            return Err(InvalidConfig::new(
                "sampling.radius_mm",
                format!("must be [lo, hi] with 0 < lo <= hi, got {:?}", self.radius_mm),
            ));
        }
        let [s0, s1] = self.noise_sigma;
        if !(s0.is_finite() && s1.is_finite() && 0.0 <= s0 && s0 <= s1) {
            return Err(InvalidConfig::new(
                "sampling.noise_sigma",
                format!("must be [lo, hi] with 0 <= lo <= hi, got {:?}", self.noise_sigma),
            ));
        }
        if !(self.unsealed_keep > 0.0 && self.unsealed_keep <= 1.0) {
            return Err(InvalidConfig::new(
                "sampling.unsealed_keep",
                format!("must be in (0, 1], got {}", self.unsealed_keep),
            ));
        }
        if !(0.0..=180.0).contains(&self.tilt_max_deg) {
            return Err(InvalidConfig::new(
                "sampling.tilt_max_deg",
                format!("must be in [0, 180], got {}", self.tilt_max_deg),
            ));
        }
        if self.examples_per_pose == 0 {
            return Err(InvalidConfig::new("sampling.examples_per_pose", "must be >= 1"));
        }
        if self.max_attempts == 0 {
            return Err(InvalidConfig::new("sampling.max_attempts", "must be >= 1"));
        }
        Ok(())
    }
}
