//! Reading training data from the shards: the held-out split into memory, the training split
//! as a shuffled stream assembled on a background thread.
//!
//! The stream reads the shards in an order shuffled per epoch, passes rows through a shuffle
//! buffer, and hands finished batches over a bounded channel, so Parquet decoding overlaps
//! the optimisation step and memory stays at one buffer however large the dataset is. The
//! order depends only on (seed, epoch): a resumed run sees the same batches.

use crate::TrainError;
use crate::config::{Head, InputMode, Recipe, Target};
use crate::input::{CELLS, apply_symmetry, to_cup_radii};
use rand::seq::SliceRandom;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::sync::mpsc::{Receiver, sync_channel};
use suction_schema::{PATCH_LEN, Split, col};

/// The shard files of a finished dataset, from its manifest.
#[derive(Debug, Clone)]
pub struct ShardSet {
    /// The shard files, in order.
    pub files: Vec<PathBuf>,
    /// SHA-256 of the manifest (recorded in the model card).
    pub manifest_sha256: String,
    /// Rows in all shards.
    pub examples: u64,
    /// The label physics the dataset was made with (from the manifest): `F_N`, for the seal
    /// head and the metrics, and the patch-metric baseline.
    pub metric: suction_grasp::MetricConfig,
}

impl ShardSet {
    /// Opens the finished dataset folder `dir` (either folder layout).
    pub fn open(dir: &Path) -> Result<Self, TrainError> {
        let (m, bytes) = suction_dataset::Manifest::read(dir).map_err(TrainError::NoDataset)?;
        let metric = match m.metric {
            Some(metric) => metric,
            None => suction_dataset::read_config(dir)?.metric,
        };
        Ok(Self {
            files: m.shards.iter().map(|s| dir.join(&s.file)).collect(),
            manifest_sha256: suction_schema::sha256_hex(&bytes),
            examples: m.examples,
            metric,
        })
    }
}

/// Which rows to read: the dataset's `split` column, with the validation split carved from
/// the training rows by example id ([`is_validation`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Rows {
    /// The test split.
    Test,
    /// Training rows outside the validation split.
    Train {
        /// The validation share left out.
        validation_fraction: f64,
    },
    /// The validation split: training rows chosen by [`is_validation`].
    Validation {
        /// Its share of the training rows.
        fraction: f64,
    },
    /// Every row (a dataset never trained on, such as one made with another seed).
    All,
}

/// Whether training row `example_id` belongs to the validation split of share `fraction`:
/// a hash of the id, so the choice is the same for every run and epoch and independent of
/// the training seed.
pub fn is_validation(example_id: u64, fraction: f64) -> bool {
    // splitmix64
    let mut z = example_id.wrapping_add(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^= z >> 31;
    ((z >> 11) as f64 / (1u64 << 53) as f64) < fraction
}

impl Rows {
    fn keeps(&self, test: bool, example_id: u64) -> bool {
        match *self {
            Rows::Test => test,
            Rows::Train { validation_fraction } => {
                !test && !is_validation(example_id, validation_fraction)
            }
            Rows::Validation { fraction } => !test && is_validation(example_id, fraction),
            Rows::All => true,
        }
    }
}

/// Which label the trainer learns for a row ([`Recipe::tipped_as_unsealed`],
/// [`Recipe::robust_labels`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Labels {
    /// The metric's `quality` and `sealed_fraction`, as stored.
    Metric,
    /// The metric's, except that a grasp whose push tips the object (the scene source's
    /// `tips`) counts as unsealed (`F_N`, sealed fraction 0): the object tips before the seal
    /// forms, so the robot lifts nothing, however good the seal would have been.
    TippedUnsealed {
        /// The labels' normal force (N).
        f_n: f32,
    },
    /// On scene rows, the metric averaged over a robot's positioning error (the scene
    /// source's `robust_quality` and `robust_sealed_fraction`); the metric's elsewhere.
    Robust,
}

impl Labels {
    /// The labels `recipe` trains on, for a dataset whose normal force is `f_n`.
    pub fn of(recipe: &Recipe, f_n: f32) -> Self {
        if recipe.robust_labels {
            Self::Robust
        } else if recipe.tipped_as_unsealed {
            Self::TippedUnsealed { f_n }
        } else {
            Self::Metric
        }
    }
}

/// One stored row, as the trainer and the baselines read it.
#[derive(Debug, Clone, Copy)]
pub struct Row<'a> {
    /// Global example index.
    pub example_id: u64,
    /// The raw patch (363 values, mm).
    pub patch: &'a [f32],
    /// The label (N).
    pub quality: f32,
    /// Share of rotations that sealed.
    pub sealed_fraction: f32,
    /// Cup radius (mm).
    pub radius_mm: f32,
    /// Height of the table relative to the grasp centre (mm): `−1000 c_z`.
    pub table_mm: f32,
    /// Whether the cup's push tips the object (the scene source's `tips`; `false` for the
    /// object source's rows).
    pub tips: bool,
}

/// Rows in memory: patches (`n × 363`, mm) and what the metrics and baselines need.
#[derive(Debug, Clone, Default)]
pub struct Examples {
    /// Flattened patches.
    pub patches: Vec<f32>,
    /// Labels (N).
    pub quality: Vec<f32>,
    /// `sealed_fraction`.
    pub sealed_fraction: Vec<f32>,
    /// Cup radii (mm).
    pub radius_mm: Vec<f32>,
    /// Table height relative to the centre (mm).
    pub table_mm: Vec<f32>,
}

impl Examples {
    /// Number of rows.
    pub fn len(&self) -> usize {
        self.quality.len()
    }
    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.quality.is_empty()
    }
    fn push(&mut self, r: &Row) {
        self.patches.extend_from_slice(r.patch);
        self.quality.push(r.quality);
        self.sealed_fraction.push(r.sealed_fraction);
        self.radius_mm.push(r.radius_mm);
        self.table_mm.push(r.table_mm);
    }
    /// Mean label (N): the mean predictor's answer.
    pub fn mean_quality(&self) -> f32 {
        (self.quality.iter().map(|&q| q as f64).sum::<f64>() / self.len().max(1) as f64) as f32
    }
    /// The truth for [`crate::metrics::evaluate`].
    pub fn truth(&self) -> crate::metrics::Truth<'_> {
        crate::metrics::Truth { quality: &self.quality, sealed_fraction: &self.sealed_fraction }
    }
}

/// Calls `f(row)` for every row of `file` that `rows` selects, until `f` returns false;
/// returns whether it read to the end. The rows carry the metric's labels as stored.
pub fn for_each_row(
    file: &Path,
    rows: Rows,
    f: impl FnMut(&Row) -> bool,
) -> Result<bool, TrainError> {
    for_each_labelled_row(file, rows, Labels::Metric, f)
}

/// [`for_each_row`], with the labels `labels` says the trainer learns. An error when they
/// need the scene source's `tips` column and `file` is a scene shard made before it.
pub fn for_each_labelled_row(
    file: &Path,
    rows: Rows,
    labels: Labels,
    mut f: impl FnMut(&Row) -> bool,
) -> Result<bool, TrainError> {
    use suction_schema::scene_col;
    let cols = [
        col::EXAMPLE_ID,
        col::SPLIT,
        col::CENTER,
        col::RADIUS_MM,
        col::PATCH,
        col::QUALITY,
        col::SEALED_FRACTION,
        scene_col::LEVEL,
        scene_col::TIPS,
        scene_col::ROBUST_QUALITY,
        scene_col::ROBUST_SEALED_FRACTION,
    ];
    for batch in suction_schema::read::ShardReader::open(file, &cols, 2048)? {
        let b = batch?;
        let (ids, splits, centers) = (b.u64(col::EXAMPLE_ID)?, b.splits()?, b.centers()?);
        let (patches, quality) = (b.patches()?, b.f32(col::QUALITY)?);
        let (sealed, radius) = (b.f32(col::SEALED_FRACTION)?, b.f32(col::RADIUS_MM)?);
        let tips = if b.has(scene_col::TIPS) { Some(b.bools(scene_col::TIPS)?) } else { None };
        let untipped = matches!(labels, Labels::TippedUnsealed { .. });
        if untipped && tips.is_none() && b.has(scene_col::LEVEL) {
            return Err(TrainError::NoTips { path: file.into() });
        }
        let robust = match labels {
            Labels::Robust if b.has(scene_col::LEVEL) => Some((
                b.u32(scene_col::LEVEL)?,
                b.f32_opt(scene_col::ROBUST_QUALITY)?,
                b.f32_opt(scene_col::ROBUST_SEALED_FRACTION)?,
            )),
            _ => None,
        };
        for i in 0..b.len() {
            let id = ids[i];
            if !rows.keeps(splits[i] == Split::Test, id) {
                continue;
            }
            let tipped = tips.as_ref().is_some_and(|t| t[i]);
            let (quality, sealed_fraction) = match (labels, &robust) {
                (Labels::TippedUnsealed { f_n }, _) if tipped => (f_n, 0.0),
                // Level 0: an object-source row of a mixed dataset.
                (Labels::Robust, Some((level, rq, rs))) if level[i] > 0 => {
                    match (rq.map(|c| c[i]), rs.map(|c| c[i])) {
                        (Some(q), Some(s)) if q.is_finite() && s.is_finite() => (q, s),
                        _ => return Err(TrainError::NoRobust { path: file.into() }),
                    }
                }
                _ => (quality[i], sealed[i]),
            };
            let row = Row {
                example_id: id,
                patch: &patches[i * PATCH_LEN..(i + 1) * PATCH_LEN],
                quality,
                sealed_fraction,
                radius_mm: radius[i],
                table_mm: (-1000.0 * centers[3 * i + 2]) as f32,
                tips: tipped,
            };
            if !f(&row) {
                return Ok(false);
            }
        }
    }
    Ok(true)
}

/// Reads up to `limit` selected rows (`0`: all), in shard order, with the metric's labels.
pub fn read_rows(files: &[PathBuf], rows: Rows, limit: u64) -> Result<Examples, TrainError> {
    read_labelled(files, rows, limit, Labels::Metric)
}

/// [`read_rows`] with the labels `labels` says the trainer learns.
pub fn read_labelled(
    files: &[PathBuf],
    rows: Rows,
    limit: u64,
    labels: Labels,
) -> Result<Examples, TrainError> {
    let mut ex = Examples::default();
    for file in files {
        let more = for_each_labelled_row(file, rows, labels, |r| {
            ex.push(r);
            limit == 0 || (ex.len() as u64) < limit
        })?;
        if !more {
            break;
        }
    }
    Ok(ex)
}

/// The object (`mesh` column) of each row [`read_rows`] selects with the same `rows` and
/// `limit`, in the same order: what a per-object breakdown of a model's errors needs beside
/// the rows, read separately so that training never reads the strings.
pub fn read_meshes(files: &[PathBuf], rows: Rows, limit: u64) -> Result<Vec<String>, TrainError> {
    let mut out = Vec::new();
    for file in files {
        let cols = [col::EXAMPLE_ID, col::SPLIT, col::MESH];
        for batch in suction_schema::read::ShardReader::open(file, &cols, 2048)? {
            let b = batch?;
            let (ids, splits, meshes) =
                (b.u64(col::EXAMPLE_ID)?, b.splits()?, b.strings(col::MESH)?);
            for i in 0..b.len() {
                if limit != 0 && out.len() as u64 >= limit {
                    return Ok(out);
                }
                if rows.keeps(splits[i] == Split::Test, ids[i]) {
                    out.push(meshes[i].to_owned());
                }
            }
        }
    }
    Ok(out)
}

/// Reads up to `limit` rows of the test split (`0`: all), in shard order.
pub fn read_test(files: &[PathBuf], limit: u64) -> Result<Examples, TrainError> {
    read_rows(files, Rows::Test, limit)
}

/// Input and target normalisation, fitted on training rows and stored with the model:
/// the input transform of [`crate::input`] for `input`, then `x' = (x − mean_c) / std_c`
/// per channel c; the target `y' = (t(q) − mean) / std` for the head's quantity `q` and the
/// recipe's transform `t`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Normalization {
    /// Per-channel mean of the (transformed) patch.
    pub patch_mean: [f32; 3],
    /// Per-channel standard deviation of the (transformed) patch.
    pub patch_std: [f32; 3],
    /// Mean of the transformed target.
    pub quality_mean: f32,
    /// Standard deviation of the transformed target.
    pub quality_std: f32,
    /// The input transform.
    #[serde(default)]
    pub input: InputMode,
    /// The head the target belongs to.
    #[serde(default)]
    pub head: Head,
    /// The target transform.
    #[serde(default)]
    pub target: Target,
    /// `F_N` (N), the quality of an unsealed rotation.
    #[serde(default = "default_f_n")]
    pub f_n: f32,
}

fn default_f_n() -> f32 {
    35.0
}

/// The seal head's probability that a row seals, from its logit.
pub fn seal_probability(logit: f32) -> f32 {
    1.0 / (1.0 + (-logit).exp())
}

/// The mean quality of the sealed rotations, from the label and the sealed share: the label
/// is `(1 − s) F_N + s q_s`. `F_N` when nothing sealed.
pub fn sealed_quality(q: f32, sealed_fraction: f32, f_n: f32) -> f32 {
    if sealed_fraction <= 0.0 {
        return f_n;
    }
    ((q - (1.0 - sealed_fraction) * f_n) / sealed_fraction).clamp(0.0, f_n)
}

fn forward(t: Target, q: f32) -> f32 {
    match t {
        Target::Linear => q,
        Target::Log => q.max(0.0).ln_1p(),
    }
}

fn inverse(t: Target, y: f32) -> f32 {
    match t {
        Target::Linear => y,
        Target::Log => y.exp_m1(),
    }
}

impl Normalization {
    /// Fits on training rows for `recipe`, with `F_N` of the dataset.
    pub fn fit(ex: &Examples, recipe: &Recipe, f_n: f32) -> Self {
        let mut stats = Self {
            patch_mean: [0.0; 3],
            patch_std: [1.0; 3],
            quality_mean: 0.0,
            quality_std: 1.0,
            input: recipe.input,
            head: recipe.head,
            target: recipe.target,
            f_n,
        };
        let mut x = ex.patches.clone();
        stats.transform(&mut x);
        let n = ex.len().max(1) as f64;
        let mut mean = [0f64; 3];
        let mut sq = [0f64; 3];
        for p in x.chunks_exact(PATCH_LEN) {
            for c in 0..3 {
                for v in &p[c * CELLS..(c + 1) * CELLS] {
                    mean[c] += *v as f64;
                    sq[c] += (*v as f64) * (*v as f64);
                }
            }
        }
        let cnt = n * CELLS as f64;
        let ch = |c: usize| {
            let m = mean[c] / cnt;
            (m as f32, ((sq[c] / cnt - m * m).max(1e-12).sqrt()) as f32)
        };
        stats.patch_mean = [ch(0).0, ch(1).0, ch(2).0];
        stats.patch_std = [ch(0).1, ch(1).1, ch(2).1];
        // The head's quantity: the quality, or for the seal head the sealed rows' q_s.
        let t: Vec<f64> = (0..ex.len())
            .filter(|&i| recipe.head == Head::Quality || ex.sealed_fraction[i] > 0.0)
            .map(|i| {
                forward(recipe.target, stats.head_quantity(ex.quality[i], ex.sealed_fraction[i]))
                    as f64
            })
            .collect();
        let tn = t.len().max(1) as f64;
        let qm = t.iter().sum::<f64>() / tn;
        let qv = t.iter().map(|&q| (q - qm).powi(2)).sum::<f64>() / tn;
        stats.quality_mean = qm as f32;
        stats.quality_std = qv.sqrt().max(1e-6) as f32;
        stats
    }

    fn transform(&self, flat: &mut [f32]) {
        if self.input == InputMode::CupRadii {
            for p in flat.chunks_exact_mut(PATCH_LEN) {
                to_cup_radii(p);
            }
        }
    }

    /// Turns raw patches (mm) into the network's input in place.
    pub fn patches(&self, flat: &mut [f32]) {
        self.transform(flat);
        for p in flat.chunks_exact_mut(PATCH_LEN) {
            for c in 0..3 {
                for v in &mut p[c * CELLS..(c + 1) * CELLS] {
                    *v = (*v - self.patch_mean[c]) / self.patch_std[c];
                }
            }
        }
    }

    fn head_quantity(&self, q: f32, sealed_fraction: f32) -> f32 {
        match self.head {
            Head::Quality => q,
            Head::SealQuality => sealed_quality(q, sealed_fraction, self.f_n),
        }
    }

    /// The normalised target of the quality head for a row.
    pub fn target(&self, q: f32, sealed_fraction: f32) -> f32 {
        (forward(self.target, self.head_quantity(q, sealed_fraction)) - self.quality_mean)
            / self.quality_std
    }

    /// The quality head's output back in newtons.
    pub fn quality(&self, y: f32) -> f32 {
        inverse(self.target, y * self.quality_std + self.quality_mean)
    }

    /// [`Normalization::quality`] on a tensor, differentiable (the training loss uses it).
    pub fn quality_tensor(&self, y: &tch::Tensor) -> tch::Tensor {
        let t = y * f64::from(self.quality_std) + f64::from(self.quality_mean);
        match self.target {
            Target::Linear => t,
            Target::Log => t.expm1(),
        }
    }

    /// The prediction (N) from the network's outputs for one row: the quality head alone,
    /// or `(1 − p̂) F_N + p̂ q̂_s` with `p̂ = sigmoid(logit)` for the seal head.
    pub fn predict(&self, out: &[f32]) -> f32 {
        match self.head {
            Head::Quality => self.quality(out[0]),
            Head::SealQuality => self.combine(seal_probability(out[0]), out[1]),
        }
    }

    /// The seal head's quality `(1 − s) F_N + s q_s` (N) from a sealed share `s` and the
    /// quality head's normalised value `y`: the prediction with `s = p̂`, the label with the
    /// row's own `sealed_fraction` and target. The one definition the prediction, the
    /// ranking term and the ranking pool share.
    pub fn combine(&self, s: f32, y: f32) -> f32 {
        (1.0 - s) * self.f_n + s * self.quality(y).clamp(0.0, self.f_n)
    }

    /// [`Normalization::combine`] on tensors, differentiable (the ranking term uses it).
    pub fn combine_tensor(&self, s: &tch::Tensor, y: &tch::Tensor) -> tch::Tensor {
        let f_n = f64::from(self.f_n);
        (1.0 - s) * f_n + s * self.quality_tensor(y).clamp(0.0, f_n)
    }
}

/// One batch: network inputs, targets and sealed shares.
pub struct Batch {
    /// `len × 363`.
    pub x: Vec<f32>,
    /// `len`: the normalised target, or the quality class for a classifier.
    pub y: Vec<f32>,
    /// `len`: `sealed_fraction` (the seal head's target and the quality head's weight).
    pub s: Vec<f32>,
}

impl Batch {
    fn with_capacity(n: usize) -> Self {
        Self {
            x: Vec::with_capacity(n * PATCH_LEN),
            y: Vec::with_capacity(n),
            s: Vec::with_capacity(n),
        }
    }
}

/// One epoch of the training stream.
#[derive(Debug, Clone)]
pub struct Stream {
    /// The shard files.
    pub files: Vec<PathBuf>,
    /// Input and target normalisation.
    pub norm: Normalization,
    /// A classifier's thresholds (empty for regression).
    pub class_thresholds: Vec<f32>,
    /// Training seed.
    pub seed: u64,
    /// Epoch (1-based): with the seed, it fixes the order.
    pub epoch: u32,
    /// Rows per batch.
    pub batch_size: usize,
    /// Rows in the shuffle buffer.
    pub buffer: usize,
    /// Rows in the epoch (`0`: every training row).
    pub limit: u64,
    /// The validation share, skipped.
    pub validation_fraction: f64,
    /// Apply a random symmetry to each row.
    pub augment: bool,
    /// The labels learnt.
    pub labels: Labels,
}

/// Starts the background reader of one epoch's training batches.
pub fn train_batches(st: Stream) -> Receiver<Result<Batch, TrainError>> {
    let (tx, rx) = sync_channel(8);
    std::thread::spawn(move || {
        let mut rng = ChaCha8Rng::seed_from_u64(st.seed);
        rng.set_stream(st.epoch as u64);
        let mut order = st.files.clone();
        order.shuffle(&mut rng);
        type Kept = (Vec<f32>, f32, f32);
        let mut pool: Vec<Kept> = Vec::with_capacity(st.buffer);
        let mut out = Batch::with_capacity(st.batch_size);
        let mut emitted = 0u64;
        let norm = st.norm;
        let mut emit = |row: Kept, out: &mut Batch, rng: &mut ChaCha8Rng| -> bool {
            let mut p = if st.augment {
                apply_symmetry(&row.0, rng.random_range(0..8u8)).to_vec()
            } else {
                row.0
            };
            norm.patches(&mut p);
            out.x.extend_from_slice(&p);
            out.y.push(if st.class_thresholds.is_empty() {
                norm.target(row.1, row.2)
            } else {
                crate::config::quality_class(row.1, &st.class_thresholds) as f32
            });
            out.s.push(row.2);
            emitted += 1;
            if out.y.len() == st.batch_size {
                let full = std::mem::replace(out, Batch::with_capacity(st.batch_size));
                if tx.send(Ok(full)).is_err() {
                    return false;
                }
            }
            st.limit == 0 || emitted < st.limit
        };
        let mut going = true;
        let rows = Rows::Train { validation_fraction: st.validation_fraction };
        for file in &order {
            let r = for_each_labelled_row(file, rows, st.labels, |r| {
                let row = (r.patch.to_vec(), r.quality, r.sealed_fraction);
                if pool.len() < st.buffer {
                    pool.push(row);
                    return true;
                }
                let k = rng.random_range(0..pool.len());
                let old = std::mem::replace(&mut pool[k], row);
                going = emit(old, &mut out, &mut rng);
                going
            });
            match r {
                Err(e) => {
                    let _ = tx.send(Err(e));
                    return;
                }
                Ok(_) if !going => break,
                Ok(_) => {}
            }
        }
        if going {
            pool.shuffle(&mut rng);
            for row in std::mem::take(&mut pool) {
                if !emit(row, &mut out, &mut rng) {
                    break;
                }
            }
        }
        if !out.y.is_empty() {
            let _ = tx.send(Ok(out));
        }
    });
    rx
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_label_splits_into_seal_and_sealed_quality() {
        // Six of eight rotations sealed with mean 2 N: q = 0.25 · 35 + 0.75 · 2.
        let q = 0.25 * 35.0 + 0.75 * 2.0;
        assert!((sealed_quality(q, 0.75, 35.0) - 2.0).abs() < 1e-5);
        assert_eq!(sealed_quality(35.0, 0.0, 35.0), 35.0);
        assert_eq!(sealed_quality(1.5, 1.0, 35.0), 1.5);
    }

    #[test]
    fn the_seal_head_prediction_recombines_like_the_label() {
        let recipe = Recipe::ranking();
        let ex = Examples {
            patches: vec![0.0; 2 * PATCH_LEN],
            quality: vec![1.0, 35.0],
            sealed_fraction: vec![1.0, 0.0],
            radius_mm: vec![20.0; 2],
            table_mm: vec![-50.0; 2],
        };
        let n = Normalization::fit(&ex, &recipe, 35.0);
        // Targets round-trip through the log transform and the standardisation.
        let y = n.target(1.0, 1.0);
        assert!((n.quality(y) - 1.0).abs() < 1e-5);
        // A certain seal gives the quality head's value; a certain miss gives F_N.
        assert!((n.predict(&[30.0, y]) - 1.0).abs() < 1e-4);
        assert!((n.predict(&[-30.0, y]) - 35.0).abs() < 1e-4);
        // Even odds: halfway between.
        assert!((n.predict(&[0.0, y]) - 18.0).abs() < 1e-4);
        // A row's own share and target give back its label (the head diagnostic's truth).
        let q = 0.25 * 35.0 + 0.75 * 2.0;
        assert!((n.combine(0.75, n.target(q, 0.75)) - q).abs() < 1e-4);
    }
}
