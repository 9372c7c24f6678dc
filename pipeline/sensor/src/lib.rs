//! What a depth camera gives the planner: the sensor half of Algorithm 2, shared by the
//! planner (`suction-plan`) and the dataset's scene source (`suction-scene`), so that a
//! training patch is the patch the planner scores.
//!
//! - [`camera`]: intrinsics, extrinsics (camera to world), depth images and masks;
//! - [`cloud`]: point clouds (PLY, PCD);
//! - [`preprocess`] (step 2.1): the world frame, table removal, voxels, object clusters;
//! - [`candidates`] (2.2 sampling, 2.4 cropping the dataset's 11×11×3 patch from the cloud);
//! - [`crop_candidates`]: steps 2.1–2.4 of one plan, with [`CropConfig`] (the planner's
//!   `PlanConfig::crop`).

pub mod camera;
pub mod candidates;
pub mod cloud;
pub mod error;
pub mod preprocess;

pub use camera::{DepthImage, Intrinsics, NotARigidMotion, Rigid, depth_to_cloud};
pub use cloud::PointCloud;
pub use error::SensorError;

use candidates::{Candidate, Cropper, is_leaky, sample_candidates};
use parry3d_f64::glamx::DVec3;
use preprocess::{Preprocessed, preprocess};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::time::Instant;
use suction_grasp::Radius;
use suction_grasp::patch::{PATCH_LEN, Patch};

/// The settings of steps 2.1, 2.2 and 2.4 (the planner's `PlanConfig` holds them under the
/// same names and gives them with `PlanConfig::crop`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CropConfig {
    /// Cup radius (mm); the patch spans `[−r, r]²`.
    pub radius_mm: f64,
    /// Candidates to sample (2.2).
    pub candidates: usize,
    /// Seed of the draws (RANSAC, sampling).
    pub seed: u64,
    /// Points within this distance of the table plane are table (mm).
    pub table_tolerance_mm: f64,
    /// With extrinsics: the table's height in the world frame (metres).
    pub table_z_m: f64,
    /// RANSAC inlier distance (mm).
    pub ransac_threshold_mm: f64,
    /// RANSAC hypotheses.
    pub ransac_iterations: usize,
    /// The table must hold at least this share of the points.
    pub table_min_fraction: f64,
    /// Voxel side for downsampling (mm); 0 keeps every point.
    pub voxel_mm: f64,
    /// Neighbour distance of Euclidean clustering (mm).
    pub cluster_tolerance_mm: f64,
    /// Clusters with fewer (downsampled) points are dropped.
    pub min_cluster_points: usize,
    /// Whether each patch's heights are relative to the surface under the candidate
    /// ([`Cropper::crop_on_surface`]) rather than to the one cloud point it was drawn at.
    pub centre_on_surface: bool,
}

impl Default for CropConfig {
    fn default() -> Self {
        Self {
            radius_mm: 20.0,
            candidates: 2000,
            seed: 0,
            table_tolerance_mm: 5.0,
            table_z_m: 0.0,
            ransac_threshold_mm: 4.0,
            ransac_iterations: 300,
            table_min_fraction: 0.2,
            voxel_mm: 2.0,
            cluster_tolerance_mm: 6.0,
            min_cluster_points: 30,
            centre_on_surface: true,
        }
    }
}

impl CropConfig {
    /// Rejects settings the steps cannot work with (names as the planner's flags).
    pub fn validate(&self) -> Result<(), SensorError> {
        let bad = |name, value: String, problem| Err(SensorError::Setting { name, value, problem });
        if !(self.radius_mm.is_finite() && self.radius_mm > 0.0 && self.radius_mm < 500.0) {
            return bad("radius-mm", self.radius_mm.to_string(), "must be in (0, 500) mm");
        }
        if self.candidates == 0 {
            return bad("candidates", "0".into(), "must be at least 1");
        }
        for (name, v) in [
            ("table-tolerance-mm", self.table_tolerance_mm),
            ("ransac-threshold-mm", self.ransac_threshold_mm),
            ("cluster-tolerance-mm", self.cluster_tolerance_mm),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return bad(name, v.to_string(), "must be positive");
            }
        }
        if !(self.voxel_mm.is_finite() && self.voxel_mm >= 0.0) {
            return bad("voxel-mm", self.voxel_mm.to_string(), "must be 0 (off) or positive");
        }
        if !(0.0..=1.0).contains(&self.table_min_fraction) {
            return bad(
                "table-min-fraction",
                self.table_min_fraction.to_string(),
                "must be in [0, 1]",
            );
        }
        Ok(())
    }
}

/// Steps 2.1–2.4 of one plan: the candidates and the patches the scorer is given, exactly as
/// `suction_plan::plan` makes them. The dataset's scene source crops its training patches with this
/// function, so a training patch is the patch the planner scores.
#[derive(Debug, Clone)]
pub struct Cropped {
    /// Step 2.1's output (world-frame scene, clusters).
    pub pre: Preprocessed,
    /// The valid candidates (leaky ones excluded), in the order they were drawn.
    pub candidates: Vec<Candidate>,
    /// Their patches, `PATCH_LEN` values each.
    pub patches: Vec<f32>,
    /// The table's height relative to each candidate's centre (mm).
    pub table_mm: Vec<f32>,
    /// Every drawn candidate's (possibly re-centred) position, leaky ones included.
    pub drawn_positions: Vec<DVec3>,
    /// Whether each drawn candidate is valid (not leaky).
    pub valid: Vec<bool>,
    /// Drawn candidates that were leaky.
    pub leaky: usize,
    /// The objects' points (downsampled) candidates could be drawn from.
    pub points: usize,
    /// The seed this attempt's draws derive from.
    pub seed: u64,
    /// Milliseconds of steps 2.1, 2.2 and 2.4.
    pub ms: [f64; 3],
}

/// Pool candidates cropped together on every core ([`crop_candidates`]): large enough to
/// share out, small enough that the crops past the last one needed stay few.
const CROP_BLOCK: usize = 256;

/// Runs steps 2.1 (preprocessing), 2.2 (sampling) and 2.4 (cropping, leaky candidates
/// excluded) for attempt `attempt` of `cfg`: see [`Cropped`].
pub fn crop_candidates(
    cloud: &PointCloud,
    extrinsics: Option<&Rigid>,
    attempt: u64,
    cfg: &CropConfig,
) -> Result<Cropped, SensorError> {
    cfg.validate()?;
    let step = Instant::now();
    let pre = preprocess(cloud, extrinsics, cfg)?;
    let t_pre = ms(step);

    let step = Instant::now();
    // One plan's draws derive from (seed, attempt): a retry on the same cloud samples anew.
    let seed = cfg.seed.wrapping_add(attempt.wrapping_mul(0x9E37_79B9_7F4A_7C15));
    // Leaky candidates are skipped, so draw a pool of up to POOL × N (never more than the
    // objects have points) and take it in order until N candidates are valid.
    const POOL: usize = 5;
    let points: usize = pre.clusters.iter().map(|c| c.points.len()).sum();
    let pool =
        sample_candidates(&pre, (cfg.candidates * POOL).min(points).max(cfg.candidates), seed);
    let t_sample = ms(step);

    let step = Instant::now();
    let radius = Radius::from_mm(cfg.radius_mm);
    let cropper = Cropper::new(&pre.scene, radius);
    let mut candidates = Vec::with_capacity(cfg.candidates);
    let mut patches: Vec<f32> = Vec::with_capacity(cfg.candidates * PATCH_LEN);
    let mut table_mm = Vec::with_capacity(cfg.candidates);
    let mut leaky = 0;
    let mut valid = Vec::with_capacity(pool.len());
    let mut drawn_positions = Vec::with_capacity(pool.len());
    // Crops are independent: each block of the pool is cropped on every core, then taken in
    // the pool's order as before, so the result is the sequential loop's; at most one block
    // is cropped beyond the last candidate needed. Called on a rayon worker (the dataset's
    // scene source, which crops a view per task on every core), the cores are already busy:
    // one candidate at a time, none cropped beyond the last.
    let parallel = rayon::current_thread_index().is_none();
    let crop_one = |c: &Candidate| {
        let (patch, centre) = if cfg.centre_on_surface {
            cropper.crop_on_surface(c.position)
        } else {
            (cropper.crop(c.position), c.position)
        };
        let hole = is_leaky(&patch, centre, radius);
        (patch, centre, hole)
    };
    for block in pool.chunks(if parallel { CROP_BLOCK } else { 1 }) {
        if candidates.len() == cfg.candidates {
            break;
        }
        let cropped: Vec<(Patch, DVec3, bool)> = if parallel {
            block.par_iter().map(crop_one).collect()
        } else {
            block.iter().map(crop_one).collect()
        };
        for (c, (patch, centre, hole)) in block.iter().zip(cropped) {
            if candidates.len() == cfg.candidates {
                break;
            }
            let c = Candidate { position: centre, ..*c };
            drawn_positions.push(centre);
            valid.push(!hole);
            if hole {
                leaky += 1;
                continue;
            }
            candidates.push(c);
            patches.extend_from_slice(&patch);
            table_mm.push((-c.position.z * 1000.0) as f32);
        }
    }
    let t_crop = ms(step);
    Ok(Cropped {
        pre,
        candidates,
        patches,
        table_mm,
        drawn_positions,
        valid,
        leaky,
        points,
        seed,
        ms: [t_pre, t_sample, t_crop],
    })
}

/// Writes a file atomically (temporary file, then rename), naming it on failure.
pub(crate) fn write_file(path: &std::path::Path, bytes: &[u8]) -> Result<(), SensorError> {
    suction_schema::write_atomic(path, bytes).map_err(|e| SensorError::io(path, e))
}

/// A file's extension, lower-cased (`""` without one): the sensor formats are chosen by it.
pub(crate) fn extension(path: &std::path::Path) -> String {
    path.extension().map(|e| e.to_string_lossy().to_ascii_lowercase()).unwrap_or_default()
}

fn ms(t: Instant) -> f64 {
    t.elapsed().as_secs_f64() * 1000.0
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A camera 1 m above a 300 × 300 mm table (a point every 2 mm), looking straight down at
    /// a 100 × 100 × 50 mm box and a 16 × 16 × 30 mm block narrower than the cup, where most
    /// candidates are leaky.
    fn table_with_two_boxes() -> PointCloud {
        let mut points = Vec::new();
        for i in -75..=75 {
            for j in -75..=75 {
                let (x, y) = (i as f32 * 0.002, j as f32 * 0.002);
                let h = if x.abs() <= 0.05 && y.abs() <= 0.05 {
                    0.05
                } else if (x - 0.1).abs() <= 0.008 && (y - 0.1).abs() <= 0.008 {
                    0.03
                } else {
                    0.0
                };
                points.push([x, -y, 1.0 - h]);
            }
        }
        PointCloud { points, source: "two boxes".into() }
    }

    #[test]
    fn the_crop_is_the_same_in_blocks_on_every_core_and_one_by_one_and_keeps_the_pool_order() {
        let cloud = table_with_two_boxes();
        let cfg = CropConfig { candidates: 300, ..CropConfig::default() };
        let run = |threads| {
            let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
            pool.install(|| crop_candidates(&cloud, None, 3, &cfg).unwrap())
        };
        // `install` runs the call on a worker of the pool, which crops one candidate at a
        // time; called from outside a pool, it crops in blocks on every core.
        let (one, three) = (run(1), run(3));
        let blocks = crop_candidates(&cloud, None, 3, &cfg).unwrap();
        assert_eq!(blocks.patches, one.patches);
        assert_eq!(blocks.drawn_positions, one.drawn_positions);
        assert_eq!(one.candidates.len(), 300, "{} points, {} leaky", one.points, one.leaky);
        assert!(one.leaky > 0, "the narrow block gives leaky candidates");
        assert!(blocks.drawn_positions.len() > CROP_BLOCK, "the pool is cropped in several blocks");
        assert_eq!(one.valid.len(), one.drawn_positions.len());
        assert_eq!(one.valid.iter().filter(|v| !**v).count(), one.leaky);
        // The valid drawn candidates, in the order drawn, are the candidates.
        let kept: Vec<DVec3> = one
            .drawn_positions
            .iter()
            .zip(&one.valid)
            .filter(|(_, v)| **v)
            .map(|(p, _)| *p)
            .collect();
        assert_eq!(kept, one.candidates.iter().map(|c| c.position).collect::<Vec<_>>());
        assert_eq!(one.candidates, three.candidates);
        assert_eq!(one.patches, three.patches);
        assert_eq!(one.table_mm, three.table_mm);
        assert_eq!((one.drawn_positions, one.valid), (three.drawn_positions, three.valid));
    }
}
