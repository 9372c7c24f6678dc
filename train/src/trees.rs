//! Gradient-boosted trees on hand features of the patch: the second half of the scorer.
//!
//! Measured on the same fresh rows (train/README.md, sessions 25–26), trees on plane and
//! quadratic fits of the patch make fewer *confident leaks* than the CNN (grasps predicted to
//! seal well that do not seal, which is what a planner's regret@1 is made of), and the CNN
//! ranks the best sealed grasps better (top-10, fully sealed Spearman). A weighted mean of
//! the two on the log scale, `q = exp(w ln(1 + q_cnn) + (1 − w) ln(1 + q_trees)) − 1`, keeps
//! most of both. `suction-train trees` fits them beside a trained model (`trees.json` in its
//! run folder) and [`crate::Scorer::load`] then scores with the mix. On the labels the mix
//! meets issue 9's targets where the network alone misses regret@1 on about half the fresh
//! datasets; on the planner's own candidates it ranks as well or better, and in simulated
//! picking the two are within noise (train/README.md, "Session 30"). So the `default`
//! training preset fits them (`[trees]` in its config, [`fit_and_record`] after the network);
//! `make train TREES=0` leaves them out.
//!
//! The trees copy the CNN's decomposition of the label `(1 − s) F_N + s q_s`: a classifier
//! with the logistic loss on the sealed share `s`, and a regressor on `ln(1 + q_s)` over the
//! rows that seal (weighted by `s`), combined as `(1 − p̂) F_N + p̂ q̂_s`. The booster is
//! `forust-ml` (XGBoost's algorithm in pure Rust, deterministic for any thread count): no
//! C++ library to build, and it fits 100,000 rows in under a minute on 2 cores.

use crate::TrainError;
use crate::data::{Examples, seal_probability, sealed_quality};
use crate::input::{CELLS, GRID, Z_CLIP, estimate_radius_mm};
use forust_ml::gradientbooster::GrowPolicy;
use forust_ml::objective::ObjectiveType;
use forust_ml::{GradientBooster, Matrix};
use serde::{Deserialize, Serialize};
use std::path::Path;
use std::sync::OnceLock;
use suction_schema::PATCH_LEN;

/// Features per patch ([`features`]): 23 summaries and the 121 heights.
pub const FEATURES: usize = SUMMARIES + CELLS;
const SUMMARIES: usize = 23;

/// The file in a run folder that holds a model's trees.
pub const TREES_FILE: &str = "trees.json";

/// What `trees.json` says it is (checked on load).
const FORMAT: &str = "suction-trees/1";

/// How the trees are fitted and mixed, written into `trees.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TreeSettings {
    /// Training rows: every 2nd row of the training split (the CNN's, validation rows left
    /// out), up to this many.
    pub rows: usize,
    /// Boosting rounds per model.
    pub iterations: usize,
    /// Shrinkage per round.
    pub learning_rate: f32,
    /// Leaves per tree (grown best-first).
    pub max_leaves: usize,
    /// The CNN's weight `w` in the mix (`1`: the CNN alone, `0`: the trees alone). 0.8 was
    /// chosen on fresh sets 13 and 14 (train/README.md, "Session 26").
    pub weight: f32,
}

impl Default for TreeSettings {
    fn default() -> Self {
        Self { rows: 100_000, iterations: 150, learning_rate: 0.05, max_leaves: 255, weight: 0.8 }
    }
}

impl TreeSettings {
    /// Checks the ranges.
    pub fn validate(&self) -> Result<(), suction_schema::InvalidConfig> {
        let bad =
            |field: &'static str, why: String| Err(suction_schema::InvalidConfig::new(field, why));
        if self.rows < 100 {
            return bad("trees.rows", format!("must be at least 100, got {}", self.rows));
        }
        if self.iterations == 0 {
            return bad("trees.iterations", "must be at least 1".into());
        }
        if !(self.learning_rate > 0.0 && self.learning_rate <= 1.0) {
            return bad(
                "trees.learning_rate",
                format!("must be in (0, 1], got {}", self.learning_rate),
            );
        }
        if self.max_leaves < 2 {
            return bad("trees.max_leaves", format!("must be at least 2, got {}", self.max_leaves));
        }
        if !(0.0..=1.0).contains(&self.weight) {
            return bad("trees.weight", format!("must be in [0, 1], got {}", self.weight));
        }
        Ok(())
    }
}

/// The fixed least-squares machinery over the cells inside the cup.
struct Fits {
    /// Indices (into a channel) of the cells within one cup radius of the centre.
    inside: Vec<usize>,
    /// Of `inside`, the positions on the outer ring (beyond 0.75 r).
    ring: Vec<usize>,
    /// `[gx, gy, 1]` per inside cell (grid in cup radii).
    plane_basis: Vec<[f64; 3]>,
    /// The plane fit's pseudo-inverse, `3 × inside`.
    plane_pinv: Vec<[f64; 3]>,
    /// `[gx², gy², gx gy, gx, gy, 1]` per inside cell.
    quad_basis: Vec<[f64; 6]>,
    /// The quadratic fit's pseudo-inverse, `6 × inside`.
    quad_pinv: Vec<[f64; 6]>,
}

fn pinv<const K: usize>(basis: &[[f64; K]]) -> Vec<[f64; K]> {
    let a = nalgebra::DMatrix::from_fn(basis.len(), K, |i, j| basis[i][j]);
    let p =
        (a.transpose() * &a).try_inverse().expect("the cup's cells span the basis") * a.transpose();
    (0..basis.len()).map(|i| std::array::from_fn(|k| p[(k, i)])).collect()
}

/// Least-squares coefficients of heights `z` from a fit's pseudo-inverse.
fn solve<const K: usize>(pinv: &[[f64; K]], z: &[f64]) -> [f64; K] {
    std::array::from_fn(|k| pinv.iter().zip(z).map(|(p, v)| p[k] * v).sum())
}

/// What is left of heights `z` after the fit `c` over `basis`.
fn residuals<const K: usize>(basis: &[[f64; K]], c: &[f64; K], z: &[f64]) -> Vec<f64> {
    basis.iter().zip(z).map(|(b, v)| v - b.iter().zip(c).map(|(x, y)| x * y).sum::<f64>()).collect()
}

fn fits() -> &'static Fits {
    static FITS: OnceLock<Fits> = OnceLock::new();
    FITS.get_or_init(|| {
        let half = (GRID / 2) as f64;
        let (mut inside, mut ring, mut plane_basis, mut quad_basis) =
            (vec![], vec![], vec![], vec![]);
        for row in 0..GRID {
            for col in 0..GRID {
                let (gx, gy) = ((col as f64 - half) / half, (row as f64 - half) / half);
                let rad = gx.hypot(gy);
                if rad > 1.0 + 1e-9 {
                    continue;
                }
                if rad > 0.75 {
                    ring.push(inside.len());
                }
                inside.push(row * GRID + col);
                plane_basis.push([gx, gy, 1.0]);
                quad_basis.push([gx * gx, gy * gy, gx * gy, gx, gy, 1.0]);
            }
        }
        let (plane_pinv, quad_pinv) = (pinv(&plane_basis), pinv(&quad_basis));
        Fits { inside, ring, plane_basis, plane_pinv, quad_basis, quad_pinv }
    })
}

/// The trees' features of one raw patch (363 values, mm; the schema's layout), from the patch
/// alone: the cup radius (mm, [`estimate_radius_mm`]), then over the heights inside the cup
/// in cup radii (clipped to ±[`Z_CLIP`], as the CNN sees them) the least-squares plane
/// (3 coefficients, slope, tilt, residual rms / max / min), the quadratic fit (6
/// coefficients, residual rms and largest magnitude), min / max / standard deviation, the
/// range of the plane residual over the outer ring (a raised rim), the cells more than 1 r
/// below the centre (a miss) and the plane-fit baseline's answer over `F_N` (2 for a miss);
/// then the 121 heights.
pub fn features(patch: &[f32]) -> [f32; FEATURES] {
    let f = fits();
    let r = estimate_radius_mm(patch).max(1e-3);
    let mut out = [0f32; FEATURES];
    let z: Vec<f64> =
        (0..CELLS).map(|k| (patch[2 * CELLS + k] / r).clamp(-Z_CLIP, Z_CLIP) as f64).collect();
    let zi: Vec<f64> = f.inside.iter().map(|&k| z[k]).collect();
    let n = zi.len() as f64;
    let (c1, c2) = (solve(&f.plane_pinv, &zi), solve(&f.quad_pinv, &zi));
    let (res1, res2) = (residuals(&f.plane_basis, &c1, &zi), residuals(&f.quad_basis, &c2, &zi));
    let rms = |v: &[f64]| (v.iter().map(|x| x * x).sum::<f64>() / n).sqrt();
    let max = |v: &[f64]| v.iter().copied().fold(f64::MIN, f64::max);
    let min = |v: &[f64]| v.iter().copied().fold(f64::MAX, f64::min);
    let slope = c1[0].hypot(c1[1]);
    let tilt = slope.atan();
    let mean = zi.iter().sum::<f64>() / n;
    let std = (zi.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n).sqrt();
    let ring: Vec<f64> = f.ring.iter().map(|&i| res1[i]).collect();
    let misses = zi.iter().filter(|&&v| v < -1.0).count() as f64;
    let plane_fit = if misses > 0.0 { 2.0 } else { 2.0 * (tilt / 2.0).sin() };
    let summaries: [f64; SUMMARIES] = [
        r as f64,
        c1[0],
        c1[1],
        c1[2],
        slope,
        tilt,
        rms(&res1),
        max(&res1),
        min(&res1),
        c2[0],
        c2[1],
        c2[2],
        c2[3],
        c2[4],
        c2[5],
        rms(&res2),
        res2.iter().fold(0.0, |m, v| m.max(v.abs())),
        min(&zi),
        max(&zi),
        std,
        max(&ring) - min(&ring),
        misses,
        plane_fit,
    ];
    for (o, s) in out.iter_mut().zip(summaries) {
        *o = s as f32;
    }
    for (o, v) in out[SUMMARIES..].iter_mut().zip(&z) {
        *o = *v as f32;
    }
    out
}

/// The features of flattened raw patches, column-major (`FEATURES` columns of `n` rows), as
/// the booster reads them.
fn feature_columns(patches: &[f32]) -> (Vec<f64>, usize) {
    let n = patches.len() / PATCH_LEN;
    let rows: Vec<[f32; FEATURES]> = {
        use rayon::prelude::*;
        patches.par_chunks_exact(PATCH_LEN).map(features).collect()
    };
    let mut cols = vec![0f64; n * FEATURES];
    for (i, f) in rows.iter().enumerate() {
        for (j, v) in f.iter().enumerate() {
            cols[j * n + i] = *v as f64;
        }
    }
    (cols, n)
}

/// The serialised form (`trees.json`).
#[derive(Serialize, Deserialize)]
struct TreesFile {
    format: String,
    settings: TreeSettings,
    /// `F_N` of the training data (N): what a leak costs.
    f_n: f32,
    /// The dataset the trees were fitted on.
    dataset: String,
    /// SHA-256 of its manifest.
    dataset_manifest_sha256: String,
    seal: GradientBooster,
    quality: GradientBooster,
}

/// A fitted pair of tree models (seal classifier, sealed-quality regressor).
pub struct Trees {
    file: TreesFile,
}

fn booster(objective: ObjectiveType, s: &TreeSettings, min_leaf_weight: f32) -> GradientBooster {
    let mut b = GradientBooster::default()
        .set_objective_type(objective)
        .set_iterations(s.iterations)
        .set_learning_rate(s.learning_rate)
        .set_max_leaves(s.max_leaves)
        .set_max_depth(32)
        .set_min_leaf_weight(min_leaf_weight)
        .set_colsample_bytree(0.8)
        .set_seed(0)
        .set_allow_missing_splits(false);
    b.grow_policy = GrowPolicy::LossGuide;
    b
}

fn forust_error(what: &str, e: forust_ml::errors::ForustError) -> TrainError {
    TrainError::Trees(format!("{what}: {e}"))
}

impl Trees {
    /// Fits both models on the rows `ex` (every row; pick them beforehand) whose labels were
    /// made with normal force `f_n` (N).
    pub fn fit(
        ex: &Examples,
        f_n: f32,
        settings: TreeSettings,
        dataset: String,
        dataset_manifest_sha256: String,
    ) -> Result<Self, TrainError> {
        settings.validate()?;
        let (cols, n) = feature_columns(&ex.patches);
        let x = Matrix::new(&cols, n, FEATURES);
        let s: Vec<f64> = ex.sealed_fraction.iter().map(|&v| v as f64).collect();
        // The logistic loss's hessian is p(1 − p) ≤ 1/4 per row; the squared loss's is 1.
        let mut seal = booster(ObjectiveType::LogLoss, &settings, 5.0);
        seal.fit(&x, &s, &vec![1.0; n], None)
            .map_err(|e| forust_error("fitting the seal trees", e))?;
        let sealing: Vec<usize> = (0..n).filter(|&i| s[i] > 0.0).collect();
        if sealing.len() < 2 {
            return Err(TrainError::Trees(format!(
                "{} of {n} training rows seal: too few to fit the quality trees",
                sealing.len()
            )));
        }
        let mut qcols = Vec::with_capacity(sealing.len() * FEATURES);
        for j in 0..FEATURES {
            qcols.extend(sealing.iter().map(|&i| cols[j * n + i]));
        }
        let xq = Matrix::new(&qcols, sealing.len(), FEATURES);
        let yq: Vec<f64> = sealing
            .iter()
            .map(|&i| (sealed_quality(ex.quality[i], ex.sealed_fraction[i], f_n) as f64).ln_1p())
            .collect();
        let wq: Vec<f64> = sealing.iter().map(|&i| s[i]).collect();
        let mut quality = booster(ObjectiveType::SquaredLoss, &settings, 50.0);
        quality
            .fit(&xq, &yq, &wq, None)
            .map_err(|e| forust_error("fitting the quality trees", e))?;
        let format = FORMAT.into();
        Ok(Self {
            file: TreesFile {
                format,
                settings,
                f_n,
                dataset,
                dataset_manifest_sha256,
                seal,
                quality,
            },
        })
    }

    /// The settings they were fitted with.
    pub fn settings(&self) -> &TreeSettings {
        &self.file.settings
    }

    /// Changes the CNN's weight in [`Trees::mix`].
    pub fn set_weight(&mut self, weight: f32) -> Result<(), TrainError> {
        let s = TreeSettings { weight, ..self.file.settings.clone() };
        s.validate()?;
        self.file.settings = s;
        Ok(())
    }

    /// The dataset the trees were fitted on.
    pub fn dataset(&self) -> &str {
        &self.file.dataset
    }

    /// Predicted quality (N) and seal probability of each flattened raw patch.
    pub fn predict(&self, patches: &[f32]) -> (Vec<f32>, Vec<f32>) {
        let (cols, n) = feature_columns(patches);
        if n == 0 {
            return (vec![], vec![]);
        }
        let x = Matrix::new(&cols, n, FEATURES);
        let logit = self.file.seal.predict(&x, true);
        let q_s = self.file.quality.predict(&x, true);
        let f_n = self.file.f_n;
        logit
            .iter()
            .zip(&q_s)
            .map(|(&l, &y)| {
                let p = seal_probability(l as f32);
                let q = (y as f32).exp_m1().clamp(0.0, f_n);
                ((1.0 - p) * f_n + p * q, p)
            })
            .unzip()
    }

    /// Mixes the CNN's (calibrated) predictions `pred` (N) and seal probabilities `seal` of the
    /// same patches with the trees': `exp(w ln(1 + q_cnn) + (1 − w) ln(1 + q_trees)) − 1`, and
    /// `w p_cnn + (1 − w) p_trees`.
    pub fn mix(&self, patches: &[f32], pred: &mut [f32], seal: Option<&mut Vec<f32>>) {
        let w = self.file.settings.weight;
        if w >= 1.0 {
            return;
        }
        let (q, p) = self.predict(patches);
        for (c, t) in pred.iter_mut().zip(&q) {
            *c = (w * c.max(0.0).ln_1p() + (1.0 - w) * t.max(0.0).ln_1p()).exp_m1();
        }
        if let Some(seal) = seal {
            for (c, t) in seal.iter_mut().zip(&p) {
                *c = w * *c + (1.0 - w) * t;
            }
        }
    }

    /// Writes `path` (JSON; through a temporary file).
    pub fn save(&self, path: &Path) -> Result<(), TrainError> {
        let bytes = serde_json::to_vec(&self.file)
            .map_err(|source| TrainError::Json { path: path.into(), source })?;
        suction_schema::write_atomic(path, &bytes).map_err(|e| TrainError::io(path, e))
    }

    /// Reads trees written by [`Trees::save`].
    pub fn load(path: &Path) -> Result<Self, TrainError> {
        let text = std::fs::read(path).map_err(|e| TrainError::io(path, e))?;
        let file: TreesFile = serde_json::from_slice(&text)
            .map_err(|source| TrainError::Json { path: path.into(), source })?;
        if file.format != FORMAT {
            return Err(TrainError::Trees(format!(
                "{}: format {:?}, expected {FORMAT:?}",
                path.display(),
                file.format
            )));
        }
        file.settings.validate()?;
        Ok(Self { file })
    }

    /// Loads `run/trees.json` if the run folder has one.
    pub fn load_from_run(run: &Path) -> Result<Option<Self>, TrainError> {
        let path = run.join(TREES_FILE);
        if path.exists() { Self::load(&path).map(Some) } else { Ok(None) }
    }
}

/// Fits trees beside the trained model in `run` on its own training data `data` (every 2nd
/// row of the training split, the validation rows left out, up to `settings.rows`) and writes
/// them to `run/trees.json`, from where [`crate::Scorer::load`] mixes them in. `data` must be
/// the dataset the model was trained on (by manifest), so that both halves of the mix hold out
/// the same rows.
pub fn fit_for_run(run: &Path, data: &Path, settings: TreeSettings) -> Result<Trees, TrainError> {
    settings.validate()?;
    let card = crate::ModelCard::read(run)?;
    let shards = crate::data::ShardSet::open(data)?;
    if shards.manifest_sha256 != card.dataset_manifest_sha256 {
        return Err(TrainError::Trees(format!(
            "{} is not the dataset {} was trained on ({}): fit the trees on the model's own \
             training data, so that both hold out the same test rows",
            data.display(),
            run.display(),
            card.dataset
        )));
    }
    let rows =
        crate::data::Rows::Train { validation_fraction: card.config.recipe.validation_fraction };
    let all = crate::data::read_rows(&shards.files, rows, 2 * settings.rows as u64)?;
    let mut ex = Examples::default();
    for i in (0..all.len()).step_by(2) {
        ex.patches.extend_from_slice(&all.patches[i * PATCH_LEN..(i + 1) * PATCH_LEN]);
        ex.quality.push(all.quality[i]);
        ex.sealed_fraction.push(all.sealed_fraction[i]);
        ex.radius_mm.push(all.radius_mm[i]);
        ex.table_mm.push(all.table_mm[i]);
    }
    if ex.len() < 100 {
        return Err(TrainError::NoRows { data: data.into(), what: "fewer than 200 training rows" });
    }
    let f_n = shards.metric.normal_force() as f32;
    let trees = Trees::fit(&ex, f_n, settings, data.display().to_string(), shards.manifest_sha256)?;
    trees.save(&run.join(TREES_FILE))?;
    Ok(trees)
}

/// A model's trees in its card ([`crate::ModelCard::trees`]): their network weight and the
/// mix's metrics on the run's test rows, beside the network's own (`ModelCard::metrics`).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct TreesCard {
    /// The network's weight `w` in the mix.
    pub weight: f32,
    /// The mix on the test rows of the card's `metrics` (calibrated network, then the mix).
    pub metrics: crate::metrics::Metrics,
}

/// Fits a trained run's trees ([`fit_for_run`]), scores the mix on the run's own test rows
/// (the rows of its card's metrics) and records it in the card (`model.json`), which it
/// returns. `make train` runs this after the network when the config has `[trees]`;
/// `suction-train trees` on any trained run.
pub fn fit_and_record(
    run: &Path,
    data: &Path,
    settings: TreeSettings,
    device: tch::Device,
    progress: bool,
) -> Result<crate::ModelCard, TrainError> {
    let spinner = spinner(progress, format!("fitting trees ({} rows)", settings.rows));
    let trees = fit_for_run(run, data, settings)?;
    spinner.set_message("scoring the model with its trees on the test split");
    let mut card = crate::ModelCard::read(run)?;
    let ev = crate::evaluation::evaluate_run(
        run,
        data,
        crate::data::Rows::Test,
        card.config.eval_examples,
        device,
        None,
        false,
        true,
    )?;
    spinner.finish_and_clear();
    card.trees = Some(TreesCard { weight: trees.settings().weight, metrics: ev.metrics });
    let path = run.join("model.json");
    let bytes = serde_json::to_vec_pretty(&card)
        .map_err(|source| TrainError::Json { path: path.clone(), source })?;
    suction_schema::write_atomic(&path, &bytes).map_err(|e| TrainError::io(&path, e))?;
    Ok(card)
}

fn spinner(on: bool, message: String) -> indicatif::ProgressBar {
    use std::io::IsTerminal;
    if !on || !std::io::stderr().is_terminal() {
        return indicatif::ProgressBar::hidden();
    }
    let bar = indicatif::ProgressBar::new_spinner().with_message(message);
    bar.enable_steady_tick(std::time::Duration::from_millis(200));
    bar
}

/// The trees alone as a planner's scorer (for comparisons: `suction-eval ranking`); the
/// model's `Scorer` mixes them with the network instead.
impl suction_plan::score::Scorer for Trees {
    fn name(&self) -> String {
        "trees alone".into()
    }

    fn score(
        &mut self,
        patches: &[f32],
        _: suction_grasp::Radius,
        _: &[f32],
    ) -> Result<Vec<f32>, suction_plan::PlanError> {
        Ok(self.predict(patches).0)
    }

    fn score_with_seal(
        &mut self,
        patches: &[f32],
        _: suction_grasp::Radius,
        _: &[f32],
    ) -> Result<(Vec<f32>, Option<Vec<f32>>), suction_plan::PlanError> {
        let (q, p) = self.predict(patches);
        Ok((q, Some(p)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        /// Any finite patch gives finite features (a NaN would silently take the booster's
        /// missing-value branch), and lifting the surface by less than the clip margin moves
        /// only the plane's offset, the quadratic's constant and the extremes: the fit
        /// residuals, slopes and the rim feature the trees read are unchanged.
        #[test]
        fn features_are_finite_and_the_residuals_ignore_a_lift(
            r in 5.0f32..30.0,
            noise in prop::collection::vec(-0.05f32..0.05, 242),
            z in prop::collection::vec(-1.5f32..1.5, CELLS),
            lift in -0.5f32..0.5,
        ) {
            let base = patch(r, |_, _| 0.0);
            let mut p = base.clone();
            for k in 0..2 * CELLS {
                p[k] += noise[k] * r;
            }
            for k in 0..CELLS {
                p[2 * CELLS + k] = z[k] * r;
            }
            let f = features(&p);
            prop_assert!(f.iter().all(|v| v.is_finite()), "{f:?}");
            let mut lifted = p.clone();
            for k in 0..CELLS {
                lifted[2 * CELLS + k] += lift * r;
            }
            let g = features(&lifted);
            for i in [1, 2, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 15, 16, 19, 20] {
                prop_assert!((f[i] - g[i]).abs() < 2e-3, "feature {i}: {} against {}", f[i], g[i]);
            }
            // In radii of the estimated radius `f[0]`, which the x, y noise moves off `r`.
            prop_assert!((g[3] - f[3] - lift * r / f[0]).abs() < 2e-3, "plane offset");
        }
    }

    /// A raw patch of radius `r` mm whose heights are `h(gx, gy)` (grid in cup radii) in mm.
    fn patch(r: f32, h: impl Fn(f32, f32) -> f32) -> Vec<f32> {
        let mut p = vec![0f32; PATCH_LEN];
        for row in 0..GRID {
            for col in 0..GRID {
                let (gx, gy) = ((col as f32 - 5.0) / 5.0, (row as f32 - 5.0) / 5.0);
                let k = row * GRID + col;
                p[k] = gx * r;
                p[CELLS + k] = gy * r;
                p[2 * CELLS + k] = h(gx, gy) * r;
            }
        }
        p
    }

    #[test]
    fn a_tilted_plane_reads_as_its_slope_with_no_residual() {
        let f = features(&patch(10.0, |gx, gy| 0.3 * gx - 0.1 * gy + 0.05));
        assert!((f[0] - 10.0).abs() < 1e-4, "radius {}", f[0]);
        assert!(
            (f[1] - 0.3).abs() < 1e-5 && (f[2] + 0.1).abs() < 1e-5 && (f[3] - 0.05).abs() < 1e-5
        );
        let slope = 0.1f32.hypot(0.3);
        assert!((f[4] - slope).abs() < 1e-5);
        assert!((f[5] - slope.atan()).abs() < 1e-5);
        assert!(f[6].abs() < 1e-5 && f[7].abs() < 1e-5 && f[8].abs() < 1e-5, "{:?}", &f[6..9]);
        assert!(f[20].abs() < 1e-5, "ring range {}", f[20]);
        assert_eq!(f[21], 0.0);
        assert!((f[22] - 2.0 * (slope.atan() / 2.0).sin()).abs() < 1e-5);
        assert!((f[SUMMARIES + 60] - 0.05).abs() < 1e-5, "centre height {}", f[SUMMARIES + 60]);
    }

    #[test]
    fn a_bowl_is_read_by_the_quadratic_fit_and_a_raised_rim_by_the_ring() {
        let f = features(&patch(8.0, |gx, gy| 0.2 * (gx * gx + gy * gy)));
        assert!((f[9] - 0.2).abs() < 1e-5 && (f[10] - 0.2).abs() < 1e-5 && f[11].abs() < 1e-5);
        assert!(f[15] < 1e-5, "quadratic residual {}", f[15]);
        assert!(f[6] > 0.01, "the plane misses the bowl: {}", f[6]);
        let rim = features(&patch(8.0, |gx, gy| if gx.hypot(gy) > 0.9 { 0.3 } else { 0.0 }));
        assert!(rim[20] > 0.2, "ring range {}", rim[20]);
    }

    #[test]
    fn a_miss_is_counted_and_heights_are_clipped() {
        let f = features(&patch(10.0, |gx, _| if gx > 0.5 { -10.0 } else { 0.0 }));
        assert!(f[21] > 0.0);
        assert_eq!(f[22], 2.0);
        assert_eq!(f[SUMMARIES + 10], -Z_CLIP, "the rightmost cell of row 0");
    }

    /// Rows whose label follows the plane's tilt: sealed below 0.4, the quality rising with it.
    fn tilted_rows(n: usize) -> Examples {
        let mut ex = Examples::default();
        for i in 0..n {
            let t = (i % 97) as f32 / 97.0 * 0.8;
            let phase = (i % 13) as f32 / 13.0;
            let p = patch(10.0, |gx, gy| t * (gx * phase.cos() + gy * phase.sin()));
            let sealed = if t < 0.4 { 1.0 } else { 0.0 };
            ex.patches.extend_from_slice(&p);
            ex.quality.push(if sealed > 0.0 { 10.0 * t } else { 35.0 });
            ex.sealed_fraction.push(sealed);
            ex.radius_mm.push(10.0);
            ex.table_mm.push(-100.0);
        }
        ex
    }

    fn small() -> TreeSettings {
        TreeSettings { rows: 100, iterations: 30, learning_rate: 0.3, max_leaves: 8, weight: 0.5 }
    }

    #[test]
    fn trees_learn_a_tilt_rule_and_survive_a_round_trip() {
        let ex = tilted_rows(600);
        let trees = Trees::fit(&ex, 35.0, small(), "d".into(), "sha".into()).unwrap();
        let (q, p) = trees.predict(&ex.patches);
        let wrong =
            (0..ex.len()).filter(|&i| (p[i] > 0.5) != (ex.sealed_fraction[i] > 0.5)).count();
        assert!(wrong < 12, "{wrong} of 600 seal calls wrong");
        let sealed_err: f32 = (0..ex.len())
            .filter(|&i| ex.sealed_fraction[i] > 0.0)
            .map(|i| (q[i] - ex.quality[i]).abs())
            .fold(0.0, f32::max);
        assert!(sealed_err < 2.0, "largest error on sealed rows {sealed_err} N");
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join(TREES_FILE);
        trees.save(&path).unwrap();
        let back = Trees::load(&path).unwrap();
        assert_eq!(back.predict(&ex.patches), (q, p));
        assert_eq!(back.settings(), &small());
    }

    #[test]
    fn the_fit_does_not_depend_on_the_thread_count() {
        let ex = tilted_rows(300);
        let fit = |threads| {
            let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
            pool.install(|| {
                let t = Trees::fit(&ex, 35.0, small(), "d".into(), "s".into()).unwrap();
                serde_json::to_string(&t.file).unwrap()
            })
        };
        assert_eq!(fit(1), fit(3));
    }

    #[test]
    fn the_mix_is_a_weighted_mean_on_the_log_scale() {
        let ex = tilted_rows(300);
        let mut trees = Trees::fit(&ex, 35.0, small(), "d".into(), "s".into()).unwrap();
        let (tq, tp) = trees.predict(&ex.patches[..PATCH_LEN]);
        let (mut pred, mut seal) = (vec![3.0f32], vec![0.9f32]);
        trees.mix(&ex.patches[..PATCH_LEN], &mut pred, Some(&mut seal));
        let want = (0.5 * 4f32.ln() + 0.5 * tq[0].ln_1p()).exp_m1();
        assert!((pred[0] - want).abs() < 1e-4, "{} against {want}", pred[0]);
        assert!((seal[0] - (0.45 + 0.5 * tp[0])).abs() < 1e-6);
        trees.set_weight(1.0).unwrap();
        let mut same = vec![3.0f32];
        trees.mix(&ex.patches[..PATCH_LEN], &mut same, None);
        assert_eq!(same, [3.0]);
        assert!(trees.set_weight(1.5).is_err());
    }

    #[test]
    fn a_file_of_another_format_is_refused_by_name() {
        let ex = tilted_rows(200);
        let mut trees = Trees::fit(&ex, 35.0, small(), "d".into(), "s".into()).unwrap();
        trees.file.format = "something/9".into();
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join(TREES_FILE);
        trees.save(&path).unwrap();
        let err = Trees::load(&path).err().unwrap().to_string();
        assert!(err.contains("trees.json") && err.contains("something/9"), "{err}");
        std::fs::write(&path, b"{not json").unwrap();
        let err = Trees::load(&path).err().unwrap().to_string();
        assert!(err.contains("trees.json"), "{err}");
    }
}
