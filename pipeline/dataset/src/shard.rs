//! Shard files: naming, writing (temporary file, then rename), summaries and verification.
//!
//! A shard `part-00007-of-00230.parquet` holds a fixed range of examples. Once it is complete,
//! its summary `_summaries/part-00007-of-00230.parquet.json` (rows, bytes, SHA-256, label
//! statistics) is written. A shard counts as present only when its file's SHA-256 matches its
//! summary; anything else (missing, truncated, altered) is regenerated or reported.

use crate::DatasetError;
use parquet::arrow::ArrowWriter;
use parquet::basic::{Compression, Encoding, ZstdLevel};
use parquet::file::metadata::KeyValue;
use parquet::file::properties::{EnabledStatistics, WriterProperties};
use parquet::file::reader::{FileReader, SerializedFileReader};
use parquet::schema::types::ColumnPath;
use serde::{Deserialize, Serialize};
use std::path::Path;
use suction_schema::{GraspRow, col};

pub use suction_schema::layout::shard_file_name;

/// Label statistics of a shard (unweighted and sampling-weighted).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LabelStats {
    /// Rows with at least one sealed rotation.
    pub sealed_rows: u64,
    /// Sum of weights.
    pub weight_sum: f64,
    /// Sum of weights of sealed rows.
    pub sealed_weight_sum: f64,
    /// Smallest quality.
    pub quality_min: f32,
    /// Largest quality.
    pub quality_max: f32,
    /// Mean quality.
    pub quality_mean: f64,
    /// Rows per split: `[train, test]`.
    pub split_rows: [u64; 2],
}

impl LabelStats {
    /// Statistics of rows.
    pub fn of(rows: &[GraspRow]) -> Self {
        let mut s = Self {
            sealed_rows: 0,
            weight_sum: 0.0,
            sealed_weight_sum: 0.0,
            quality_min: f32::INFINITY,
            quality_max: f32::NEG_INFINITY,
            quality_mean: 0.0,
            split_rows: [0, 0],
        };
        for r in rows {
            s.weight_sum += r.weight as f64;
            if r.sealed_fraction > 0.0 {
                s.sealed_rows += 1;
                s.sealed_weight_sum += r.weight as f64;
            }
            s.quality_min = s.quality_min.min(r.quality);
            s.quality_max = s.quality_max.max(r.quality);
            s.quality_mean += r.quality as f64;
            s.split_rows[(r.split == suction_schema::Split::Test) as usize] += 1;
        }
        s.quality_mean /= rows.len().max(1) as f64;
        s
    }
}

/// What is known about a complete shard.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ShardSummary {
    /// Shard index.
    pub index: u64,
    /// File name.
    pub file: String,
    /// First example id.
    pub first_example: u64,
    /// Rows.
    pub rows: u64,
    /// File size.
    pub bytes: u64,
    /// Hex SHA-256 of the file.
    pub sha256: String,
    /// Label statistics.
    pub stats: LabelStats,
}

/// How shards are encoded.
#[derive(Debug, Clone)]
pub struct ShardWriterOptions {
    /// Rows per row group.
    pub row_group_rows: usize,
    /// zstd level.
    pub zstd_level: i32,
}

impl Default for ShardWriterOptions {
    fn default() -> Self {
        Self { row_group_rows: 2_500, zstd_level: 3 }
    }
}

/// The writer properties: zstd, explicit row groups, and byte-stream-split for the float
/// columns (noisy floats compress far better split into byte planes).
fn properties(opts: &ShardWriterOptions, metadata: Vec<KeyValue>) -> WriterProperties {
    let mut b = WriterProperties::builder()
        .set_compression(Compression::ZSTD(ZstdLevel::try_new(opts.zstd_level).unwrap_or_default()))
        .set_max_row_group_row_count(Some(opts.row_group_rows.max(1)))
        .set_statistics_enabled(EnabledStatistics::Chunk)
        .set_key_value_metadata(Some(metadata));
    for name in [col::PATCH, col::QUALITY_PER_ROTATION] {
        let path = ColumnPath::new(vec![name.into(), "list".into(), "item".into()]);
        b = b
            .set_column_dictionary_enabled(path.clone(), false)
            .set_column_encoding(path, Encoding::BYTE_STREAM_SPLIT);
    }
    for name in [col::POSE_QUAT, col::POSE_TRANSLATION, col::CENTER] {
        let path = ColumnPath::new(vec![name.into(), "list".into(), "item".into()]);
        b = b
            .set_column_dictionary_enabled(path.clone(), false)
            .set_column_encoding(path, Encoding::BYTE_STREAM_SPLIT);
    }
    for name in [
        col::QUALITY,
        col::RADIUS_MM,
        col::NOISE_SIGMA,
        col::SEALED_FRACTION,
        col::FEASIBLE_FRACTION,
    ] {
        let path = ColumnPath::new(vec![name.into()]);
        b = b
            .set_column_dictionary_enabled(path.clone(), false)
            .set_column_encoding(path, Encoding::BYTE_STREAM_SPLIT);
    }
    b.build()
}

pub use suction_schema::sha256_file as file_sha256;

/// One shard to write: its place in the dataset, its rows and its footer metadata.
#[derive(Debug)]
pub struct ShardContent<'a> {
    /// The shard's index, 0-based.
    pub index: u64,
    /// The dataset's shard count (part of the file name).
    pub count: u64,
    /// The rows, in example order.
    pub rows: &'a [GraspRow],
    /// The scene source's columns of the same rows (`None` for the object source).
    pub scene: Option<&'a [suction_schema::SceneColumns]>,
    /// Rotations per row (the width of the per-rotation columns).
    pub rotations: usize,
    /// The key-value metadata of the Parquet footer.
    pub metadata: Vec<KeyValue>,
}

/// Writes a shard into `dir`: to a temporary file, synced, then renamed; then the summary
/// beside it, the same way. Returns the summary.
pub fn write_shard(
    dir: &Path,
    shard: ShardContent<'_>,
    opts: &ShardWriterOptions,
) -> Result<ShardSummary, DatasetError> {
    let ShardContent { index, count, rows, scene, rotations, metadata } = shard;
    let name = shard_file_name(index, count);
    let path = dir.join(&name);
    let bad = |e: suction_schema::SchemaError| DatasetError::Parquet {
        path: path.clone(),
        source: e.into(),
    };
    let mut batch = suction_schema::rows_to_batch(rows, rotations).map_err(bad)?;
    if let Some(scene) = scene {
        batch = suction_schema::with_scene_columns(batch, scene).map_err(bad)?;
    }
    let batch = &batch;
    // Hidden while it is written: readers of the folder skip names starting with `.`.
    let tmp = dir.join(format!(".{name}.tmp-{}", std::process::id()));
    let io = |p: &Path| {
        let p = p.to_path_buf();
        move |e: std::io::Error| DatasetError::Io { path: p, source: e }
    };
    {
        let file = std::fs::File::create(&tmp).map_err(io(&tmp))?;
        let mut w = ArrowWriter::try_new(file, batch.schema(), Some(properties(opts, metadata)))
            .map_err(|e| DatasetError::Parquet { path: tmp.clone(), source: e.into() })?;
        w.write(batch)
            .map_err(|e| DatasetError::Parquet { path: tmp.clone(), source: e.into() })?;
        let file = w
            .into_inner()
            .map_err(|e| DatasetError::Parquet { path: tmp.clone(), source: e.into() })?;
        file.sync_all().map_err(io(&tmp))?;
    }
    let bytes = std::fs::metadata(&tmp).map_err(io(&tmp))?.len();
    let sha256 = file_sha256(&tmp).map_err(io(&tmp))?;
    std::fs::rename(&tmp, &path).map_err(io(&path))?;
    let summary = ShardSummary {
        index,
        file: name,
        first_example: rows.first().map_or(0, |r| r.example_id),
        rows: rows.len() as u64,
        bytes,
        sha256,
        stats: LabelStats::of(rows),
    };
    let summary_path = suction_schema::layout::summary_path(dir, &summary.file);
    let summaries = summary_path.parent().expect("inside the summaries folder");
    std::fs::create_dir_all(summaries).map_err(io(summaries))?;
    write_file(
        &summary_path,
        serde_json::to_string_pretty(&summary).expect("serializable").as_bytes(),
    )?;
    Ok(summary)
}

/// Writes a small file atomically ([`suction_schema::write_atomic`]), naming it on failure.
pub fn write_file(path: &Path, bytes: &[u8]) -> Result<(), DatasetError> {
    suction_schema::write_atomic(path, bytes)
        .map_err(|e| DatasetError::Io { path: path.to_path_buf(), source: e })
}

/// Why a shard file is not the finished shard its summary or the manifest records. Shown
/// after the file's name: `part-00001-of-00003.parquet: missing`.
#[derive(Debug, thiserror::Error)]
pub enum ShardProblem {
    /// No such file.
    #[error("missing")]
    Missing,
    /// The file exists but its summary does not: the write was interrupted.
    #[error("no summary (incomplete write)")]
    NoSummary,
    /// The summary file does not parse.
    #[error("unreadable summary: {0}")]
    BadSummary(#[source] serde_json::Error),
    /// The file could not be read.
    #[error("{0}")]
    Io(#[source] std::io::Error),
    /// Another size than recorded.
    #[error("{bytes} bytes, {source_name} says {expected} (truncated or altered)")]
    Size {
        /// The file's size.
        bytes: u64,
        /// The recorded size.
        expected: u64,
        /// Where it was recorded: `the summary` or `the manifest`.
        source_name: &'static str,
    },
    /// Another SHA-256 than recorded.
    #[error("SHA-256 {actual} does not match {source_name}'s {recorded}")]
    Hash {
        /// The file's hash.
        actual: String,
        /// The recorded hash.
        recorded: String,
        /// Where it was recorded.
        source_name: &'static str,
    },
    /// Not a Parquet file (or a damaged footer).
    #[error("not a readable Parquet file: {0}")]
    NotParquet(#[source] parquet::errors::ParquetError),
    /// Another row count in the footer than the manifest's.
    #[error("{rows} rows, the manifest says {expected}")]
    Rows {
        /// The footer's row count.
        rows: u64,
        /// The manifest's.
        expected: u64,
    },
    /// The footer's config hash is not the dataset's.
    #[error("written with another config")]
    OtherConfig,
    /// The footer names another shard index or count.
    #[error("its footer names another shard")]
    OtherShard,
    /// Rows whose example ids or shard column are not the shard's range.
    #[error("example ids are not {first}..{end}")]
    Ids {
        /// The first id expected.
        first: u64,
        /// One past the last.
        end: u64,
    },
    /// The rows could not be decoded.
    #[error("{0}")]
    Decode(String),
}

/// The summary of a shard whose file matches it, or why not.
pub fn check_shard(dir: &Path, index: u64, count: u64) -> Result<ShardSummary, ShardProblem> {
    let path = dir.join(shard_file_name(index, count));
    if !path.exists() {
        return Err(ShardProblem::Missing);
    }
    let text = std::fs::read_to_string(suction_schema::layout::summary_path(
        dir,
        &shard_file_name(index, count),
    ))
    .map_err(|_| ShardProblem::NoSummary)?;
    let summary: ShardSummary = serde_json::from_str(&text).map_err(ShardProblem::BadSummary)?;
    let bytes = std::fs::metadata(&path).map_err(ShardProblem::Io)?.len();
    if bytes != summary.bytes {
        return Err(ShardProblem::Size {
            bytes,
            expected: summary.bytes,
            source_name: "the summary",
        });
    }
    let actual = file_sha256(&path).map_err(ShardProblem::Io)?;
    if actual != summary.sha256 {
        return Err(ShardProblem::Hash {
            actual,
            recorded: summary.sha256,
            source_name: "the summary",
        });
    }
    Ok(summary)
}

/// Reads the key-value metadata and row count of a Parquet file.
pub fn read_footer(path: &Path) -> Result<(u64, Vec<KeyValue>), ShardProblem> {
    let file = std::fs::File::open(path).map_err(ShardProblem::Io)?;
    let reader = SerializedFileReader::new(file).map_err(ShardProblem::NotParquet)?;
    let meta = reader.metadata().file_metadata();
    Ok((meta.num_rows() as u64, meta.key_value_metadata().cloned().unwrap_or_default()))
}

/// Reads every row of a shard.
pub fn read_rows(path: &Path) -> Result<Vec<GraspRow>, DatasetError> {
    let err = |e: Box<dyn std::error::Error + Send + Sync>| DatasetError::Parquet {
        path: path.to_path_buf(),
        source: e,
    };
    let file =
        std::fs::File::open(path).map_err(|e| DatasetError::Io { path: path.into(), source: e })?;
    let reader = parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder::try_new(file)
        .map_err(|e| err(e.into()))?
        .build()
        .map_err(|e| err(e.into()))?;
    let mut rows = Vec::new();
    for batch in reader {
        let batch = batch.map_err(|e| err(e.into()))?;
        rows.extend(suction_schema::batch_to_rows(&batch).map_err(|e| err(e.into()))?);
    }
    Ok(rows)
}
