//! The one typed reader of shard columns: open a shard with the columns a stage needs, then
//! read each batch's columns as typed slices. Every reader of the project (training,
//! statistics, the noise study) goes through it, so a column's type and layout is checked in
//! one place, and every error names the file.

use crate::{PATCH_LEN, Split, col};
use arrow_array::cast::AsArray;
use arrow_array::types::{Float32Type, Float64Type, UInt32Type, UInt64Type};
use arrow_array::{Array, RecordBatch};
use parquet::arrow::ProjectionMask;
use parquet::arrow::arrow_reader::{ParquetRecordBatchReader, ParquetRecordBatchReaderBuilder};
use std::path::{Path, PathBuf};

/// Why a shard could not be read.
#[derive(Debug, thiserror::Error)]
#[error("{}: {problem}", path.display())]
pub struct ReadError {
    /// The shard.
    pub path: PathBuf,
    /// What went wrong.
    pub problem: String,
}

/// Batches of some columns of one shard.
pub struct ShardReader {
    path: PathBuf,
    inner: ParquetRecordBatchReader,
}

impl ShardReader {
    /// Opens `path`, reading only `columns` (names from [`col`]), `batch_size` rows at a time.
    pub fn open(path: &Path, columns: &[&str], batch_size: usize) -> Result<Self, ReadError> {
        let fail = |problem: String| ReadError { path: path.into(), problem };
        let file = std::fs::File::open(path).map_err(|e| fail(e.to_string()))?;
        let builder = ParquetRecordBatchReaderBuilder::try_new(file)
            .map_err(|e| fail(format!("not a Parquet shard: {e}")))?;
        let mask = ProjectionMask::columns(builder.parquet_schema(), columns.iter().copied());
        let inner = builder
            .with_projection(mask)
            .with_batch_size(batch_size.max(1))
            .build()
            .map_err(|e| fail(e.to_string()))?;
        Ok(Self { path: path.into(), inner })
    }
}

impl Iterator for ShardReader {
    type Item = Result<Columns, ReadError>;

    fn next(&mut self) -> Option<Self::Item> {
        let batch = self.inner.next()?;
        Some(
            batch
                .map(|batch| Columns { batch, path: self.path.clone() })
                .map_err(|e| ReadError { path: self.path.clone(), problem: e.to_string() }),
        )
    }
}

/// One batch's columns, typed.
pub struct Columns {
    batch: RecordBatch,
    path: PathBuf,
}

impl Columns {
    /// Rows in the batch.
    pub fn len(&self) -> usize {
        self.batch.num_rows()
    }

    /// Whether the batch is empty.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    fn fail(&self, name: &str, problem: &str) -> ReadError {
        ReadError { path: self.path.clone(), problem: format!("column {name:?}: {problem}") }
    }

    fn column(&self, name: &str) -> Result<&dyn Array, ReadError> {
        self.batch
            .column_by_name(name)
            .map(|c| c.as_ref())
            .ok_or_else(|| self.fail(name, "missing (not read, or not a suction shard)"))
    }

    /// Whether the batch has the column `name` (one a stage asked for may be absent from an
    /// older dataset).
    pub fn has(&self, name: &str) -> bool {
        self.batch.column_by_name(name).is_some()
    }

    /// A `bool` column, one value per row.
    pub fn bools(&self, name: &str) -> Result<Vec<bool>, ReadError> {
        let c = self.column(name)?;
        let a = c.as_boolean_opt().ok_or_else(|| self.fail(name, "not bool"))?;
        Ok((0..a.len()).map(|i| a.value(i)).collect())
    }

    /// A `float32` column.
    pub fn f32(&self, name: &str) -> Result<&[f32], ReadError> {
        let c = self.column(name)?;
        c.as_primitive_opt::<Float32Type>()
            .map(|a| &a.values()[..])
            .ok_or_else(|| self.fail(name, "not float32"))
    }

    /// A `uint32` column.
    pub fn u32(&self, name: &str) -> Result<&[u32], ReadError> {
        let c = self.column(name)?;
        c.as_primitive_opt::<UInt32Type>()
            .map(|a| &a.values()[..])
            .ok_or_else(|| self.fail(name, "not uint32"))
    }

    /// A `float32` column, `None` when the batch lacks it (a column added to a format later).
    pub fn f32_opt(&self, name: &str) -> Result<Option<&[f32]>, ReadError> {
        if self.has(name) { self.f32(name).map(Some) } else { Ok(None) }
    }

    /// A `uint64` column.
    pub fn u64(&self, name: &str) -> Result<&[u64], ReadError> {
        let c = self.column(name)?;
        c.as_primitive_opt::<UInt64Type>()
            .map(|a| &a.values()[..])
            .ok_or_else(|| self.fail(name, "not uint64"))
    }

    /// A string column, one `&str` per row.
    pub fn strings(&self, name: &str) -> Result<Vec<&str>, ReadError> {
        let c = self.column(name)?;
        let a = c.as_string_opt::<i32>().ok_or_else(|| self.fail(name, "not a string column"))?;
        Ok((0..a.len()).map(|i| a.value(i)).collect())
    }

    /// The `split` column, parsed.
    pub fn splits(&self) -> Result<Vec<Split>, ReadError> {
        self.strings(col::SPLIT)?
            .into_iter()
            .map(|s| {
                Split::parse(s)
                    .ok_or_else(|| self.fail(col::SPLIT, &format!("{s:?} is not train or test")))
            })
            .collect()
    }

    fn fixed_list<T: arrow_array::ArrowPrimitiveType>(
        &self,
        name: &str,
        n: usize,
    ) -> Result<&[T::Native], ReadError> {
        let c = self.column(name)?;
        let list =
            c.as_fixed_size_list_opt().ok_or_else(|| self.fail(name, "not a fixed-size list"))?;
        if list.value_length() as usize != n {
            return Err(self.fail(name, &format!("lists of {}, expected {n}", list.value_length())));
        }
        let values = list
            .values()
            .as_primitive_opt::<T>()
            .ok_or_else(|| self.fail(name, "wrong item type"))?;
        let start = list.offset() * n;
        Ok(&values.values()[start..start + list.len() * n])
    }

    /// The patches, `rows × 363` values in the schema's layout (mm).
    pub fn patches(&self) -> Result<&[f32], ReadError> {
        self.fixed_list::<Float32Type>(col::PATCH, PATCH_LEN)
    }

    /// The grasp centres, `rows × 3` (m).
    pub fn centers(&self) -> Result<&[f64], ReadError> {
        self.fixed_list::<Float64Type>(col::CENTER, 3)
    }
}
