//! The noise study's grasps: held-out rows that span the sealed qualities, re-rendered with
//! new sensor noise at each σ, and the models' predictions on them.
//!
//! Re-rendering needs the noise-free patch. The sensor model (`suction_grasp::patch`) adds
//! independent Gaussian noise of standard deviation `σ · r_mm` to every value, drawn from the
//! row's stored `noise_seed`, so the clean patch is the stored patch minus that same noise
//! (exact up to f32 rounding, about 10⁻⁶ mm; a test checks it against the stored patch). The
//! new noise for grasp `e` is drawn from `(noise.seed, e)`, one seed per grasp shared by all σ
//! (common random numbers): between two noise levels only the noise's magnitude changes, so
//! a ranking change is the effect of the level and not of a fresh draw.

use crate::EvalError;
use crate::config::NoiseConfig;
use rand::{Rng, SeedableRng};
use std::path::{Path, PathBuf};
use suction_grasp::patch::{PATCH_LEN, add_noise};
use suction_schema::col;

/// One held-out grasp with what re-rendering it needs.
#[derive(Debug, Clone, PartialEq)]
pub struct HeldOutGrasp {
    /// Its `example_id`.
    pub example_id: u64,
    /// True quality (N).
    pub quality: f32,
    /// Cup radius (mm).
    pub radius_mm: f32,
    /// The stored patch's noise level.
    pub noise_sigma: f32,
    /// The stored patch's noise seed.
    pub noise_seed: u64,
    /// The stored patch (`363` values, mm).
    pub patch: Vec<f32>,
}

impl HeldOutGrasp {
    /// The noise-free patch: the stored one minus its own noise.
    pub fn clean_patch(&self) -> [f64; PATCH_LEN] {
        let noise = add_noise(
            &[0.0; PATCH_LEN],
            self.noise_sigma as f64,
            self.radius_mm as f64,
            self.noise_seed,
        );
        let mut out = [0.0; PATCH_LEN];
        for ((o, p), n) in out.iter_mut().zip(&self.patch).zip(&noise) {
            *o = *p as f64 - *n as f64;
        }
        out
    }

    /// The patch re-rendered with noise level `sigma` from noise seed `seed`.
    pub fn with_noise(&self, sigma: f64, seed: u64) -> [f32; PATCH_LEN] {
        add_noise(&self.clean_patch(), sigma, self.radius_mm as f64, seed)
    }
}

/// Reads test rows with quality below `below` from `files` in order, scanning at most
/// `scan_limit` test rows (`0`: all).
pub fn read_test_grasps(
    files: &[PathBuf],
    below: f32,
    scan_limit: u64,
) -> Result<Vec<HeldOutGrasp>, EvalError> {
    let mut out = Vec::new();
    let mut scanned = 0u64;
    for file in files {
        if scan_limit > 0 && scanned >= scan_limit {
            break;
        }
        read_file(file, below, scan_limit, &mut scanned, &mut out)?;
    }
    Ok(out)
}

fn read_file(
    file: &Path,
    below: f32,
    limit: u64,
    scanned: &mut u64,
    out: &mut Vec<HeldOutGrasp>,
) -> Result<(), EvalError> {
    let cols = [
        col::EXAMPLE_ID,
        col::SPLIT,
        col::QUALITY,
        col::RADIUS_MM,
        col::NOISE_SIGMA,
        col::NOISE_SEED,
        col::PATCH,
    ];
    for batch in suction_schema::read::ShardReader::open(file, &cols, 8192)? {
        let b = batch?;
        let (ids, splits, quality) = (b.u64(col::EXAMPLE_ID)?, b.splits()?, b.f32(col::QUALITY)?);
        let (radius, sigma, seed) =
            (b.f32(col::RADIUS_MM)?, b.f32(col::NOISE_SIGMA)?, b.u64(col::NOISE_SEED)?);
        let patches = b.patches()?;
        for i in 0..b.len() {
            if splits[i] != suction_schema::Split::Test {
                continue;
            }
            if limit > 0 && *scanned >= limit {
                return Ok(());
            }
            *scanned += 1;
            if quality[i] >= below {
                continue;
            }
            out.push(HeldOutGrasp {
                example_id: ids[i],
                quality: quality[i],
                radius_mm: radius[i],
                noise_sigma: sigma[i],
                noise_seed: seed[i],
                patch: patches[i * PATCH_LEN..(i + 1) * PATCH_LEN].to_vec(),
            });
        }
    }
    Ok(())
}

/// `n` grasps picked evenly by rank over `candidates` sorted by true quality (both ends
/// included), so they span the range and follow its distribution. Returned sorted by quality
/// (ties by example id).
pub fn pick_by_rank(mut candidates: Vec<HeldOutGrasp>, n: usize) -> Vec<HeldOutGrasp> {
    candidates
        .sort_by(|a, b| a.quality.total_cmp(&b.quality).then(a.example_id.cmp(&b.example_id)));
    if candidates.len() <= n {
        return candidates;
    }
    let last = candidates.len() - 1;
    let mut picked: Vec<usize> = (0..n)
        .map(|i| ((i as f64 * last as f64) / (n - 1).max(1) as f64).round() as usize)
        .collect();
    picked.dedup();
    picked.into_iter().map(|i| candidates[i].clone()).collect()
}

/// The new noise seed of grasp `example_id` in the study.
pub fn study_seed(seed: u64, example_id: u64) -> u64 {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(example_id);
    rng.next_u64()
}

/// The study's inputs: the grasps and their patches at every σ.
#[derive(Debug, Clone)]
pub struct NoiseSet {
    /// The grasps, sorted by true quality.
    pub grasps: Vec<HeldOutGrasp>,
    /// The noise levels.
    pub sigmas: Vec<f64>,
    /// Per σ: the flattened patches (`grasps.len() × 363`).
    pub patches: Vec<Vec<f32>>,
    /// Sealed test rows the grasps were picked from.
    pub candidates: usize,
}

impl NoiseSet {
    /// Picks the grasps from the dataset's shards (`quality < f_n`: at least one rotation
    /// sealed) and renders them at every σ.
    pub fn build(files: &[PathBuf], f_n: f32, cfg: &NoiseConfig) -> Result<Self, EvalError> {
        let all = read_test_grasps(files, f_n, cfg.scan_limit)?;
        let candidates = all.len();
        if candidates <= cfg.degree + 1 {
            return Err(EvalError::TooFewSealed { found: candidates, needed: cfg.degree + 1 });
        }
        let grasps = pick_by_rank(all, cfg.examples);
        let patches = cfg
            .sigmas
            .iter()
            .map(|&s| {
                grasps
                    .iter()
                    .flat_map(|g| g.with_noise(s, study_seed(cfg.seed, g.example_id)))
                    .collect()
            })
            .collect();
        Ok(Self { grasps, sigmas: cfg.sigmas.clone(), patches, candidates })
    }

    /// True qualities, in grasp order.
    pub fn truth(&self) -> Vec<f32> {
        self.grasps.iter().map(|g| g.quality).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn grasp(q: f32, id: u64) -> HeldOutGrasp {
        let clean: Vec<f64> = (0..PATCH_LEN).map(|i| (i % 11) as f64 - 5.0).collect();
        let mut c = [0.0; PATCH_LEN];
        c.copy_from_slice(&clean);
        HeldOutGrasp {
            example_id: id,
            quality: q,
            radius_mm: 20.0,
            noise_sigma: 0.03,
            noise_seed: 77 + id,
            patch: add_noise(&c, 0.03, 20.0, 77 + id).to_vec(),
        }
    }

    #[test]
    fn the_clean_patch_is_recovered_and_renoised() {
        let g = grasp(3.0, 1);
        let clean = g.clean_patch();
        for (i, v) in clean.iter().enumerate() {
            assert!((v - ((i % 11) as f64 - 5.0)).abs() < 1e-5, "value {i}: {v}");
        }
        // Same σ and seed gives the stored patch back; σ = 0 the clean patch.
        let again = g.with_noise(0.03, g.noise_seed);
        for (a, b) in again.iter().zip(&g.patch) {
            assert!((a - b).abs() < 1e-5);
        }
        let zero = g.with_noise(0.0, 5);
        assert!(zero.iter().zip(&clean).all(|(a, b)| (*a as f64 - b).abs() < 1e-5));
        // A larger σ from the same seed scales the same draw.
        let (n1, n5) = (g.with_noise(0.01, 9), g.with_noise(0.05, 9));
        for i in 0..PATCH_LEN {
            let (d1, d5) = (n1[i] as f64 - clean[i], n5[i] as f64 - clean[i]);
            assert!((d5 - 5.0 * d1).abs() < 1e-4, "value {i}: {d1} vs {d5}");
        }
    }

    #[test]
    fn picking_by_rank_spans_the_range() {
        let c: Vec<HeldOutGrasp> = (0..101).rev().map(|i| grasp(i as f32 * 0.1, i)).collect();
        let p = pick_by_rank(c.clone(), 11);
        let q: Vec<f32> = p.iter().map(|g| g.quality).collect();
        assert_eq!(q.len(), 11);
        assert_eq!(q[0], 0.0);
        assert!((q[10] - 10.0).abs() < 1e-6 && (q[5] - 5.0).abs() < 1e-6, "{q:?}");
        assert_eq!(pick_by_rank(c, 500).len(), 101);
        assert_ne!(study_seed(1, 5), study_seed(1, 6));
        assert_ne!(study_seed(1, 5), study_seed(2, 5));
    }
}
