//! Reading training data from the shards: the held-out split into memory, the training split
//! as a shuffled stream assembled on a background thread.
//!
//! The stream reads the shards in an order shuffled per epoch, passes rows through a shuffle
//! buffer, and hands finished batches over a bounded channel, so Parquet decoding overlaps
//! the optimisation step and memory stays at one buffer however large the dataset is. The
//! order depends only on (seed, epoch): a resumed run sees the same batches.

use crate::TrainError;
use arrow_array::cast::AsArray;
use arrow_array::types::Float32Type;
use parquet::arrow::ProjectionMask;
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
use rand::seq::SliceRandom;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::sync::mpsc::{Receiver, sync_channel};
use suction_schema::{PATCH_LEN, col};

/// The shard files of a finished dataset, from its `manifest.json`.
#[derive(Debug, Clone)]
pub struct ShardSet {
    /// The shard files, in order.
    pub files: Vec<PathBuf>,
    /// SHA-256 of `manifest.json` (recorded in the model card).
    pub manifest_sha256: String,
}

impl ShardSet {
    /// Opens the dataset folder `dir` (it must hold `manifest.json`).
    pub fn open(dir: &Path) -> Result<Self, TrainError> {
        let path = dir.join("manifest.json");
        let text = std::fs::read(&path).map_err(|e| {
            TrainError::Data(format!(
                "{}: {e}\nhint: generate the dataset first (`make dataset`), or finalize it",
                path.display()
            ))
        })?;
        #[derive(Deserialize)]
        struct Shard {
            file: String,
        }
        #[derive(Deserialize)]
        struct Manifest {
            shards: Vec<Shard>,
        }
        let m: Manifest = serde_json::from_slice(&text)
            .map_err(|e| TrainError::Data(format!("{}: {e}", path.display())))?;
        use sha2::Digest;
        let sha: String = sha2::Sha256::digest(&text).iter().map(|b| format!("{b:02x}")).collect();
        Ok(Self {
            files: m.shards.into_iter().map(|s| dir.join(s.file)).collect(),
            manifest_sha256: sha,
        })
    }
}

/// Rows in memory: patches (`n × 363`, mm) and qualities (N).
#[derive(Debug, Clone, Default)]
pub struct Examples {
    /// Flattened patches.
    pub patches: Vec<f32>,
    /// Labels.
    pub quality: Vec<f32>,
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
}

/// Calls `f(patch, quality)` for every row of `file` in `split`.
fn for_each_row(
    file: &Path,
    split: &str,
    mut f: impl FnMut(&[f32], f32) -> bool,
) -> Result<bool, TrainError> {
    let err = |e: String| TrainError::Data(format!("{}: {e}", file.display()));
    let handle = std::fs::File::open(file).map_err(|e| err(e.to_string()))?;
    let builder =
        ParquetRecordBatchReaderBuilder::try_new(handle).map_err(|e| err(e.to_string()))?;
    let mask =
        ProjectionMask::columns(builder.parquet_schema(), [col::PATCH, col::QUALITY, col::SPLIT]);
    let reader = builder
        .with_projection(mask)
        .with_batch_size(2048)
        .build()
        .map_err(|e| err(e.to_string()))?;
    for batch in reader {
        let batch = batch.map_err(|e| err(e.to_string()))?;
        let get = |n: &str| batch.column_by_name(n).ok_or_else(|| err(format!("no column {n}")));
        let patch = get(col::PATCH)?.as_fixed_size_list().clone();
        let values = patch.values().as_primitive::<Float32Type>().clone();
        let quality = get(col::QUALITY)?.as_primitive::<Float32Type>().clone();
        let splits = get(col::SPLIT)?.as_string::<i32>().clone();
        for i in 0..batch.num_rows() {
            if splits.value(i) != split {
                continue;
            }
            let off = patch.value_offset_at(i);
            if !f(&values.values()[off..off + PATCH_LEN], quality.value(i)) {
                return Ok(false);
            }
        }
    }
    Ok(true)
}

/// Reads up to `limit` rows of `split` (`0`: all), in shard order.
pub fn read_split(files: &[PathBuf], split: &str, limit: u64) -> Result<Examples, TrainError> {
    let mut ex = Examples::default();
    for file in files {
        let more = for_each_row(file, split, |p, q| {
            ex.patches.extend_from_slice(p);
            ex.quality.push(q);
            limit == 0 || (ex.len() as u64) < limit
        })?;
        if !more {
            break;
        }
    }
    Ok(ex)
}

/// Input and target normalisation, fitted on training rows and stored with the model:
/// `x' = (x − mean_c) / std_c` per channel c of the patch, `y' = (q − mean) / std`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Normalization {
    /// Per-channel mean of the patch (mm).
    pub patch_mean: [f32; 3],
    /// Per-channel standard deviation of the patch (mm).
    pub patch_std: [f32; 3],
    /// Mean quality (N).
    pub quality_mean: f32,
    /// Standard deviation of the quality (N).
    pub quality_std: f32,
}

impl Normalization {
    /// Fits on rows.
    pub fn fit(ex: &Examples) -> Self {
        let n = ex.len().max(1) as f64;
        let mut mean = [0f64; 3];
        let mut sq = [0f64; 3];
        for p in ex.patches.chunks_exact(PATCH_LEN) {
            for c in 0..3 {
                for v in &p[c * 121..(c + 1) * 121] {
                    mean[c] += *v as f64;
                    sq[c] += (*v as f64) * (*v as f64);
                }
            }
        }
        let cnt = n * 121.0;
        let ch = |c: usize| {
            let m = mean[c] / cnt;
            (m as f32, ((sq[c] / cnt - m * m).max(1e-12).sqrt()) as f32)
        };
        let qm = ex.quality.iter().map(|&q| q as f64).sum::<f64>() / n;
        let qv = ex.quality.iter().map(|&q| (q as f64 - qm).powi(2)).sum::<f64>() / n;
        Self {
            patch_mean: [ch(0).0, ch(1).0, ch(2).0],
            patch_std: [ch(0).1, ch(1).1, ch(2).1],
            quality_mean: qm as f32,
            quality_std: qv.sqrt().max(1e-6) as f32,
        }
    }

    /// Normalises patches in place.
    pub fn patches(&self, flat: &mut [f32]) {
        for p in flat.chunks_exact_mut(PATCH_LEN) {
            for c in 0..3 {
                for v in &mut p[c * 121..(c + 1) * 121] {
                    *v = (*v - self.patch_mean[c]) / self.patch_std[c];
                }
            }
        }
    }

    /// The normalised target.
    pub fn target(&self, q: f32) -> f32 {
        (q - self.quality_mean) / self.quality_std
    }

    /// A prediction back in newtons.
    pub fn quality(&self, y: f32) -> f32 {
        y * self.quality_std + self.quality_mean
    }
}

/// One batch: normalised patches and targets.
pub struct Batch {
    /// `len × 363`.
    pub x: Vec<f32>,
    /// `len`.
    pub y: Vec<f32>,
}

/// Starts the background reader of one epoch's training batches. Targets are the normalised
/// quality, or the level index (as `f32`) when `class_thresholds` is not empty.
#[allow(clippy::too_many_arguments)]
pub fn train_batches(
    files: Vec<PathBuf>,
    norm: Normalization,
    class_thresholds: Vec<f32>,
    seed: u64,
    epoch: u32,
    batch_size: usize,
    buffer: usize,
    limit: u64,
) -> Receiver<Result<Batch, TrainError>> {
    let (tx, rx) = sync_channel(8);
    std::thread::spawn(move || {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        rng.set_stream(epoch as u64);
        let mut order = files;
        order.shuffle(&mut rng);
        let mut pool: Vec<(Vec<f32>, f32)> = Vec::with_capacity(buffer);
        let mut out = Batch {
            x: Vec::with_capacity(batch_size * PATCH_LEN),
            y: Vec::with_capacity(batch_size),
        };
        let mut emitted = 0u64;
        let mut emit = |row: (Vec<f32>, f32), out: &mut Batch| -> bool {
            let mut p = row.0;
            norm.patches(&mut p);
            out.x.extend_from_slice(&p);
            out.y.push(if class_thresholds.is_empty() {
                norm.target(row.1)
            } else {
                crate::config::level(row.1, &class_thresholds) as f32
            });
            emitted += 1;
            if out.y.len() == batch_size {
                let full = std::mem::replace(
                    out,
                    Batch {
                        x: Vec::with_capacity(batch_size * PATCH_LEN),
                        y: Vec::with_capacity(batch_size),
                    },
                );
                if tx.send(Ok(full)).is_err() {
                    return false;
                }
            }
            limit == 0 || emitted < limit
        };
        let mut going = true;
        for file in &order {
            let r = for_each_row(file, "train", |p, q| {
                let row = (p.to_vec(), q);
                if pool.len() < buffer {
                    pool.push(row);
                    return true;
                }
                let k = rng.random_range(0..pool.len());
                let old = std::mem::replace(&mut pool[k], row);
                going = emit(old, &mut out);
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
            for row in pool.drain(..) {
                if !emit(row, &mut out) {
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
