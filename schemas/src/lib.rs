//! The Arrow schema of one suction-grasp example: the single source of truth for column
//! names, types and units, shared by the shard writer, the trainer and the evaluator.
//!
//! [`GraspRow`] is the typed view of one row; [`rows_to_batch`] and [`batch_to_rows`]
//! convert between rows and Arrow record batches, and [`schema`] is the schema they use.
//! `schemas/README.md` documents every column for Python users; the same text travels in
//! every shard's key-value metadata under [`META_SCHEMA_DOC`].

#![deny(missing_docs)]

use arrow_array::builder::{FixedSizeListBuilder, Float32Builder, Float64Builder};
use arrow_array::cast::AsArray;
use arrow_array::types::{Float32Type, Float64Type, UInt32Type, UInt64Type};
use arrow_array::{
    ArrayRef, BooleanArray, FixedSizeListArray, Float32Array, RecordBatch, StringArray,
    UInt32Array, UInt64Array,
};
use arrow_schema::{DataType, Field, Schema, SchemaRef};
use std::sync::Arc;

mod file;
mod invalid;
pub mod layout;
pub mod preset;
pub mod read;
mod report;
pub use file::{FileError, sha256_file, sha256_hex, write_atomic};
pub use invalid::InvalidConfig;
pub use report::describe_error;

/// Version of this schema; bumped on any change to columns or their meaning.
pub const SCHEMA_VERSION: &str = "1";

/// Grid points per side of a patch.
pub const GRID: usize = 11;
/// Channels of a patch: x, y, z.
pub const CHANNELS: usize = 3;
/// Values in a patch: 3 channels × 11 rows × 11 columns.
pub const PATCH_LEN: usize = CHANNELS * GRID * GRID;

/// The tensor shape of `batch` patches, `[batch, 3, 11, 11]` (what the CNN reads).
pub fn patch_shape(batch: i64) -> [i64; 4] {
    [batch, CHANNELS as i64, GRID as i64, GRID as i64]
}

/// Key-value metadata key: the schema version.
pub const META_SCHEMA_VERSION: &str = "suction.schema_version";
/// Key-value metadata key: the column documentation (Markdown, `schemas/README.md`).
pub const META_SCHEMA_DOC: &str = "suction.schema_doc";
/// Key-value metadata key: the dataset config (TOML) that generated the file.
pub const META_CONFIG: &str = "suction.config";
/// Key-value metadata key: SHA-256 of that config text.
pub const META_CONFIG_SHA256: &str = "suction.config_sha256";
/// Key-value metadata key: the shard index and count, `"<index>/<count>"`.
pub const META_SHARD: &str = "suction.shard";

/// The column documentation, embedded in every shard.
pub const SCHEMA_DOC: &str = include_str!("../README.md");

/// Column names.
pub mod col {
    /// `u64`: global example index (0-based, unique in the dataset).
    pub const EXAMPLE_ID: &str = "example_id";
    /// `u32`: index of the shard holding the row.
    pub const SHARD: &str = "shard";
    /// `string`: mesh name.
    pub const MESH: &str = "mesh";
    /// `string`: hex SHA-256 of the mesh content.
    pub const MESH_SHA256: &str = "mesh_sha256";
    /// `u32`: index of the mesh in the dataset's sorted mesh list.
    pub const MESH_INDEX: &str = "mesh_index";
    /// `string`: `train` or `test`.
    pub const SPLIT: &str = "split";
    /// `4 × f64`: pose rotation quaternion `w, x, y, z`.
    pub const POSE_QUAT: &str = "pose_quat";
    /// `3 × f64`: pose translation (m).
    pub const POSE_TRANSLATION: &str = "pose_translation";
    /// `f64`: the scale applied to the mesh file's coordinates.
    pub const MESH_SCALE: &str = "mesh_scale";
    /// `3 × f64`: grasp centre in the posed frame (m).
    pub const CENTER: &str = "center";
    /// `f32`: cup radius (mm).
    pub const RADIUS_MM: &str = "radius_mm";
    /// `f32`: noise factor σ (fraction of the radius).
    pub const NOISE_SIGMA: &str = "noise_sigma";
    /// `u64`: seed of the patch noise.
    pub const NOISE_SEED: &str = "noise_seed";
    /// `f32`: sampling weight (1 / keep probability).
    pub const WEIGHT: &str = "weight";
    /// `363 × f32`: the noisy patch, `[channel][row][column]`, mm.
    pub const PATCH: &str = "patch";
    /// `f32`: the label (N, lower is better).
    pub const QUALITY: &str = "quality";
    /// `M × f32`: quality per octagon rotation (N).
    pub const QUALITY_PER_ROTATION: &str = "quality_per_rotation";
    /// `f32`: share of sealed rotations.
    pub const SEALED_FRACTION: &str = "sealed_fraction";
    /// `f32`: share of sealed and feasible rotations.
    pub const FEASIBLE_FRACTION: &str = "feasible_fraction";
    /// `u32`: candidates drawn before this example was kept.
    pub const ATTEMPTS: &str = "attempts";
}

/// Columns only the scene source writes (`source = "scenes"`), after the common ones.
pub mod scene_col {
    /// `u32`: the scene's clutter level (1–6).
    pub const LEVEL: &str = "level";
    /// `u64`: the scene's seed (top bit set).
    pub const SCENE_SEED: &str = "scene_seed";
    /// `u32`: the object under the true centre line (index in the scene), `u32::MAX` on the table.
    pub const OBJECT: &str = "object";
    /// `f32`: that object's mass (kg; 0 on the table).
    pub const OBJECT_MASS_KG: &str = "object_mass_kg";
    /// `3 × f32`: its centre of mass relative to the grasp centre, cup frame (m).
    pub const COM_CUP: &str = "com_cup";
    /// `f32`: the lift's load over the cup's capacity (≤ 1 lifts).
    pub const LIFT_SHARE: &str = "lift_share";
    /// `f32`: share of rotations that seal and hold the lift.
    pub const LIFTED_FRACTION: &str = "lifted_fraction";
    /// `3 × f64`: the centre the planner cropped the patch at (world frame, m).
    pub const CANDIDATE: &str = "candidate";
    /// `string`: the camera model.
    pub const CAMERA: &str = "camera";
    /// `f32`: the camera's height above the table (m).
    pub const CAMERA_HEIGHT_M: &str = "camera_height_m";
    /// `f32`: its tilt from the vertical (degrees).
    pub const CAMERA_TILT_DEG: &str = "camera_tilt_deg";
    /// `f32`: its depth noise at 1 m (mm).
    pub const NOISE_MM_AT_1M: &str = "noise_mm_at_1m";
    /// `f32`: how far inside the object's support polygon the resultant of its weight and the
    /// cup's push at the candidate falls (mm; negative outside, −∞ unsupported, NaN on the
    /// table). Scene datasets made before it lack the column.
    pub const SUPPORT_MM: &str = "support_mm";
    /// `bool`: the push tips the object before the seal forms (`support_mm` short of the
    /// config's margin). Scene datasets made before it lack the column.
    pub const TIPS: &str = "tips";
    /// `f32`: `quality` averaged over the centre and four points `scenes.robust_offset_mm`
    /// around it (N; NaN when that is 0): the label under a robot's positioning error.
    /// Scene datasets made before it lack the column.
    pub const ROBUST_QUALITY: &str = "robust_quality";
    /// `f32`: `sealed_fraction` averaged over the same points (NaN when off). Scene datasets
    /// made before it lack the column.
    pub const ROBUST_SEALED_FRACTION: &str = "robust_sealed_fraction";
}

/// The scene source's columns of one row.
#[derive(Debug, Clone, PartialEq)]
pub struct SceneColumns {
    /// See [`scene_col::LEVEL`].
    pub level: u32,
    /// See [`scene_col::SCENE_SEED`].
    pub scene_seed: u64,
    /// See [`scene_col::OBJECT`].
    pub object: u32,
    /// See [`scene_col::OBJECT_MASS_KG`].
    pub object_mass_kg: f32,
    /// See [`scene_col::COM_CUP`].
    pub com_cup: [f32; 3],
    /// See [`scene_col::LIFT_SHARE`].
    pub lift_share: f32,
    /// See [`scene_col::LIFTED_FRACTION`].
    pub lifted_fraction: f32,
    /// See [`scene_col::CANDIDATE`].
    pub candidate: [f64; 3],
    /// See [`scene_col::CAMERA`].
    pub camera: String,
    /// See [`scene_col::CAMERA_HEIGHT_M`].
    pub camera_height_m: f32,
    /// See [`scene_col::CAMERA_TILT_DEG`].
    pub camera_tilt_deg: f32,
    /// See [`scene_col::NOISE_MM_AT_1M`].
    pub noise_mm_at_1m: f32,
    /// See [`scene_col::SUPPORT_MM`] (NaN when the dataset predates it).
    pub support_mm: f32,
    /// See [`scene_col::TIPS`] (`false` when the dataset predates it).
    pub tips: bool,
    /// See [`scene_col::ROBUST_QUALITY`] (NaN when off or the dataset predates it).
    pub robust_quality: f32,
    /// See [`scene_col::ROBUST_SEALED_FRACTION`] (NaN when off or the dataset predates it).
    pub robust_sealed_fraction: f32,
}

impl SceneColumns {
    /// The scene columns of an object-source row in a mixed dataset: level 0, no scene, no
    /// camera (`""`), the masses, lift and support unknown (NaN), `candidate` the grasp
    /// centre, and not tipping (the object source has no neighbours and no push).
    pub fn of_object_row(center: [f64; 3]) -> Self {
        Self {
            level: 0,
            scene_seed: 0,
            object: u32::MAX,
            object_mass_kg: f32::NAN,
            com_cup: [f32::NAN; 3],
            lift_share: f32::NAN,
            lifted_fraction: f32::NAN,
            candidate: center,
            camera: String::new(),
            camera_height_m: f32::NAN,
            camera_tilt_deg: f32::NAN,
            noise_mm_at_1m: f32::NAN,
            support_mm: f32::NAN,
            tips: false,
            robust_quality: f32::NAN,
            robust_sealed_fraction: f32::NAN,
        }
    }
}

/// The scene source's fields, in order.
pub fn scene_fields() -> Vec<Field> {
    use scene_col::*;
    vec![
        Field::new(LEVEL, DataType::UInt32, false),
        Field::new(SCENE_SEED, DataType::UInt64, false),
        Field::new(OBJECT, DataType::UInt32, false),
        Field::new(OBJECT_MASS_KG, DataType::Float32, false),
        Field::new(COM_CUP, list(DataType::Float32, 3), false),
        Field::new(LIFT_SHARE, DataType::Float32, false),
        Field::new(LIFTED_FRACTION, DataType::Float32, false),
        Field::new(CANDIDATE, list(DataType::Float64, 3), false),
        Field::new(CAMERA, DataType::Utf8, false),
        Field::new(CAMERA_HEIGHT_M, DataType::Float32, false),
        Field::new(CAMERA_TILT_DEG, DataType::Float32, false),
        Field::new(NOISE_MM_AT_1M, DataType::Float32, false),
        Field::new(SUPPORT_MM, DataType::Float32, false),
        Field::new(TIPS, DataType::Boolean, false),
        Field::new(ROBUST_QUALITY, DataType::Float32, false),
        Field::new(ROBUST_SEALED_FRACTION, DataType::Float32, false),
    ]
}

/// The scene columns a dataset made before them lacks; reading gives their defaults.
const LATER_SCENE_FIELDS: [&str; 4] = [
    scene_col::SUPPORT_MM,
    scene_col::TIPS,
    scene_col::ROBUST_QUALITY,
    scene_col::ROBUST_SEALED_FRACTION,
];

/// `batch` (of [`rows_to_batch`]) with the scene columns of its rows appended.
pub fn with_scene_columns(
    batch: RecordBatch,
    scene: &[SceneColumns],
) -> Result<RecordBatch, SchemaError> {
    if scene.len() != batch.num_rows() {
        return Err(SchemaError::Value {
            name: scene_col::LEVEL.into(),
            row: scene.len().min(batch.num_rows()),
            message: format!("{} scene rows for {} rows", scene.len(), batch.num_rows()),
        });
    }
    let f32s = |f: fn(&SceneColumns) -> f32| {
        Arc::new(Float32Array::from_iter_values(scene.iter().map(f))) as ArrayRef
    };
    let u32s = |f: fn(&SceneColumns) -> u32| {
        Arc::new(UInt32Array::from_iter_values(scene.iter().map(f))) as ArrayRef
    };
    let mut com = FixedSizeListBuilder::with_capacity(Float32Builder::new(), 3, scene.len())
        .with_field(Arc::new(Field::new("item", DataType::Float32, false)));
    let mut cand = FixedSizeListBuilder::with_capacity(Float64Builder::new(), 3, scene.len())
        .with_field(Arc::new(Field::new("item", DataType::Float64, false)));
    for r in scene {
        com.values().append_slice(&r.com_cup);
        com.append(true);
        cand.values().append_slice(&r.candidate);
        cand.append(true);
    }
    let extra: Vec<ArrayRef> = vec![
        u32s(|r| r.level),
        Arc::new(UInt64Array::from_iter_values(scene.iter().map(|r| r.scene_seed))),
        u32s(|r| r.object),
        f32s(|r| r.object_mass_kg),
        Arc::new(com.finish()),
        f32s(|r| r.lift_share),
        f32s(|r| r.lifted_fraction),
        Arc::new(cand.finish()),
        Arc::new(StringArray::from_iter_values(scene.iter().map(|r| r.camera.as_str()))),
        f32s(|r| r.camera_height_m),
        f32s(|r| r.camera_tilt_deg),
        f32s(|r| r.noise_mm_at_1m),
        f32s(|r| r.support_mm),
        Arc::new(BooleanArray::from_iter(scene.iter().map(|r| Some(r.tips)))),
        f32s(|r| r.robust_quality),
        f32s(|r| r.robust_sealed_fraction),
    ];
    let mut fields: Vec<Field> =
        batch.schema().fields().iter().map(|f| f.as_ref().clone()).collect();
    fields.extend(scene_fields());
    let mut columns = batch.columns().to_vec();
    columns.extend(extra);
    Ok(RecordBatch::try_new(Arc::new(Schema::new(fields)), columns)?)
}

/// The scene columns of `batch`, `None` when it has none (the object source's rows).
pub fn batch_to_scene_columns(
    batch: &RecordBatch,
) -> Result<Option<Vec<SceneColumns>>, SchemaError> {
    use scene_col::*;
    if batch.column_by_name(LEVEL).is_none() {
        return Ok(None);
    }
    let s = batch.schema();
    for f in scene_fields() {
        match s.field_with_name(f.name()) {
            Ok(g) if g.data_type() == f.data_type() => {}
            Err(_) if LATER_SCENE_FIELDS.contains(&f.name().as_str()) => {}
            other => {
                return Err(SchemaError::Column {
                    name: f.name().clone(),
                    expected: format!("{}", f.data_type()),
                    found: other.map_or("no such column".into(), |g| format!("{}", g.data_type())),
                });
            }
        }
    }
    let u32c = |n| column(batch, n).map(|c| c.as_primitive::<UInt32Type>().clone());
    let f32c = |n| column(batch, n).map(|c| c.as_primitive::<Float32Type>().clone());
    let (level, object) = (u32c(LEVEL)?, u32c(OBJECT)?);
    let seed = column(batch, SCENE_SEED)?.as_primitive::<UInt64Type>().clone();
    let (mass, share, lifted, height, tilt, noise) = (
        f32c(OBJECT_MASS_KG)?,
        f32c(LIFT_SHARE)?,
        f32c(LIFTED_FRACTION)?,
        f32c(CAMERA_HEIGHT_M)?,
        f32c(CAMERA_TILT_DEG)?,
        f32c(NOISE_MM_AT_1M)?,
    );
    let (com, cand) = (
        column(batch, COM_CUP)?.as_fixed_size_list().clone(),
        column(batch, CANDIDATE)?.as_fixed_size_list().clone(),
    );
    let camera = column(batch, CAMERA)?.as_string::<i32>().clone();
    let support = batch.column_by_name(SUPPORT_MM).map(|c| c.as_primitive::<Float32Type>());
    let tips = batch.column_by_name(TIPS).map(|c| c.as_boolean());
    let later = |n| batch.column_by_name(n).map(|c| c.as_primitive::<Float32Type>());
    let (robust_q, robust_s) = (later(ROBUST_QUALITY), later(ROBUST_SEALED_FRACTION));
    Ok(Some(
        (0..batch.num_rows())
            .map(|i| SceneColumns {
                level: level.value(i),
                scene_seed: seed.value(i),
                object: object.value(i),
                object_mass_kg: mass.value(i),
                com_cup: fixed::<3, Float32Type>(&com, i),
                lift_share: share.value(i),
                lifted_fraction: lifted.value(i),
                candidate: fixed::<3, Float64Type>(&cand, i),
                camera: camera.value(i).to_string(),
                camera_height_m: height.value(i),
                camera_tilt_deg: tilt.value(i),
                noise_mm_at_1m: noise.value(i),
                support_mm: support.map_or(f32::NAN, |c| c.value(i)),
                tips: tips.is_some_and(|c| c.value(i)),
                robust_quality: robust_q.map_or(f32::NAN, |c| c.value(i)),
                robust_sealed_fraction: robust_s.map_or(f32::NAN, |c| c.value(i)),
            })
            .collect(),
    ))
}

/// One example as stored.
#[derive(Debug, Clone, PartialEq)]
pub struct GraspRow {
    /// See [`col::EXAMPLE_ID`].
    pub example_id: u64,
    /// See [`col::SHARD`].
    pub shard: u32,
    /// See [`col::MESH`].
    pub mesh: String,
    /// See [`col::MESH_SHA256`].
    pub mesh_sha256: String,
    /// See [`col::MESH_INDEX`].
    pub mesh_index: u32,
    /// See [`col::SPLIT`].
    pub split: Split,
    /// See [`col::POSE_QUAT`].
    pub pose_quat: [f64; 4],
    /// See [`col::POSE_TRANSLATION`].
    pub pose_translation: [f64; 3],
    /// See [`col::MESH_SCALE`].
    pub mesh_scale: f64,
    /// See [`col::CENTER`].
    pub center: [f64; 3],
    /// See [`col::RADIUS_MM`].
    pub radius_mm: f32,
    /// See [`col::NOISE_SIGMA`].
    pub noise_sigma: f32,
    /// See [`col::NOISE_SEED`].
    pub noise_seed: u64,
    /// See [`col::WEIGHT`].
    pub weight: f32,
    /// See [`col::PATCH`].
    pub patch: Vec<f32>,
    /// See [`col::QUALITY`].
    pub quality: f32,
    /// See [`col::QUALITY_PER_ROTATION`].
    pub quality_per_rotation: Vec<f32>,
    /// See [`col::SEALED_FRACTION`].
    pub sealed_fraction: f32,
    /// See [`col::FEASIBLE_FRACTION`].
    pub feasible_fraction: f32,
    /// See [`col::ATTEMPTS`].
    pub attempts: u32,
}

/// The train/test assignment of a row.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Split {
    /// Training data.
    Train,
    /// Held-out data.
    Test,
}

impl Split {
    /// `"train"` or `"test"`.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Train => "train",
            Self::Test => "test",
        }
    }

    /// The split named `s` (`"train"` or `"test"`), or `None`.
    pub fn parse(s: &str) -> Option<Self> {
        match s {
            "train" => Some(Self::Train),
            "test" => Some(Self::Test),
            _ => None,
        }
    }
}

/// Why a batch does not match the schema.
#[derive(Debug, thiserror::Error)]
pub enum SchemaError {
    /// A column is missing or has another type.
    #[error("column {name:?}: expected {expected}, found {found}")]
    Column {
        /// Column name.
        name: String,
        /// Expected type.
        expected: String,
        /// What the batch has.
        found: String,
    },
    /// A value is invalid (null, or a bad `split`).
    #[error("column {name:?}, row {row}: {message}")]
    Value {
        /// Column name.
        name: String,
        /// Row in the batch.
        row: usize,
        /// What is wrong.
        message: String,
    },
    /// Building the batch failed.
    #[error("cannot build the record batch: {0}")]
    Arrow(#[from] arrow_schema::ArrowError),
}

fn list(item: DataType, n: usize) -> DataType {
    DataType::FixedSizeList(Arc::new(Field::new("item", item, false)), n as i32)
}

/// The schema, for `rotations` octagon rotations per example.
pub fn schema(rotations: usize) -> SchemaRef {
    use col::*;
    Arc::new(Schema::new(vec![
        Field::new(EXAMPLE_ID, DataType::UInt64, false),
        Field::new(SHARD, DataType::UInt32, false),
        Field::new(MESH, DataType::Utf8, false),
        Field::new(MESH_SHA256, DataType::Utf8, false),
        Field::new(MESH_INDEX, DataType::UInt32, false),
        Field::new(SPLIT, DataType::Utf8, false),
        Field::new(POSE_QUAT, list(DataType::Float64, 4), false),
        Field::new(POSE_TRANSLATION, list(DataType::Float64, 3), false),
        Field::new(MESH_SCALE, DataType::Float64, false),
        Field::new(CENTER, list(DataType::Float64, 3), false),
        Field::new(RADIUS_MM, DataType::Float32, false),
        Field::new(NOISE_SIGMA, DataType::Float32, false),
        Field::new(NOISE_SEED, DataType::UInt64, false),
        Field::new(WEIGHT, DataType::Float32, false),
        Field::new(PATCH, list(DataType::Float32, PATCH_LEN), false),
        Field::new(QUALITY, DataType::Float32, false),
        Field::new(QUALITY_PER_ROTATION, list(DataType::Float32, rotations), false),
        Field::new(SEALED_FRACTION, DataType::Float32, false),
        Field::new(FEASIBLE_FRACTION, DataType::Float32, false),
        Field::new(ATTEMPTS, DataType::UInt32, false),
    ]))
}

fn f64_list<const N: usize>(rows: &[GraspRow], get: impl Fn(&GraspRow) -> [f64; N]) -> ArrayRef {
    let mut b = FixedSizeListBuilder::with_capacity(
        Float64Builder::with_capacity(rows.len() * N),
        N as i32,
        rows.len(),
    )
    .with_field(Arc::new(Field::new("item", DataType::Float64, false)));
    for r in rows {
        b.values().append_slice(&get(r));
        b.append(true);
    }
    Arc::new(b.finish())
}

fn f32_list(rows: &[GraspRow], n: usize, get: impl Fn(&GraspRow) -> &[f32]) -> ArrayRef {
    let mut b = FixedSizeListBuilder::with_capacity(
        Float32Builder::with_capacity(rows.len() * n),
        n as i32,
        rows.len(),
    )
    .with_field(Arc::new(Field::new("item", DataType::Float32, false)));
    for r in rows {
        b.values().append_slice(get(r));
        b.append(true);
    }
    Arc::new(b.finish())
}

/// Builds a record batch from rows (all with `rotations` per-rotation qualities).
pub fn rows_to_batch(rows: &[GraspRow], rotations: usize) -> Result<RecordBatch, SchemaError> {
    for (i, r) in rows.iter().enumerate() {
        if r.patch.len() != PATCH_LEN || r.quality_per_rotation.len() != rotations {
            return Err(SchemaError::Value {
                name: col::PATCH.into(),
                row: i,
                message: format!(
                    "patch has {} values (want {PATCH_LEN}), quality_per_rotation {} (want {rotations})",
                    r.patch.len(),
                    r.quality_per_rotation.len()
                ),
            });
        }
    }
    let u64s = |f: fn(&GraspRow) -> u64| {
        Arc::new(UInt64Array::from_iter_values(rows.iter().map(f))) as ArrayRef
    };
    let u32s = |f: fn(&GraspRow) -> u32| {
        Arc::new(UInt32Array::from_iter_values(rows.iter().map(f))) as ArrayRef
    };
    let f32s = |f: fn(&GraspRow) -> f32| {
        Arc::new(Float32Array::from_iter_values(rows.iter().map(f))) as ArrayRef
    };
    let strs = |f: fn(&GraspRow) -> &str| {
        Arc::new(StringArray::from_iter_values(rows.iter().map(f))) as ArrayRef
    };
    let columns: Vec<ArrayRef> = vec![
        u64s(|r| r.example_id),
        u32s(|r| r.shard),
        strs(|r| &r.mesh),
        strs(|r| &r.mesh_sha256),
        u32s(|r| r.mesh_index),
        strs(|r| r.split.as_str()),
        f64_list(rows, |r| r.pose_quat),
        f64_list(rows, |r| r.pose_translation),
        Arc::new(arrow_array::Float64Array::from_iter_values(rows.iter().map(|r| r.mesh_scale))),
        f64_list(rows, |r| r.center),
        f32s(|r| r.radius_mm),
        f32s(|r| r.noise_sigma),
        u64s(|r| r.noise_seed),
        f32s(|r| r.weight),
        f32_list(rows, PATCH_LEN, |r| &r.patch),
        f32s(|r| r.quality),
        f32_list(rows, rotations, |r| &r.quality_per_rotation),
        f32s(|r| r.sealed_fraction),
        f32s(|r| r.feasible_fraction),
        u32s(|r| r.attempts),
    ];
    Ok(RecordBatch::try_new(schema(rotations), columns)?)
}

fn column<'a>(batch: &'a RecordBatch, name: &str) -> Result<&'a ArrayRef, SchemaError> {
    batch.column_by_name(name).ok_or_else(|| SchemaError::Column {
        name: name.into(),
        expected: "a column".into(),
        found: "none".into(),
    })
}

/// Checks that `batch` has this schema's columns (by name and type, any order; extra
/// columns are allowed) and returns the number of rotations.
pub fn check_schema(s: &Schema) -> Result<usize, SchemaError> {
    let rotations =
        match s.field_with_name(col::QUALITY_PER_ROTATION).map(|f| f.data_type().clone()) {
            Ok(DataType::FixedSizeList(_, n)) => n as usize,
            other => {
                return Err(SchemaError::Column {
                    name: col::QUALITY_PER_ROTATION.into(),
                    expected: "FixedSizeList<Float32>".into(),
                    found: format!("{other:?}"),
                });
            }
        };
    for f in schema(rotations).fields() {
        match s.field_with_name(f.name()) {
            Ok(g) if g.data_type() == f.data_type() => {}
            Ok(g) => {
                return Err(SchemaError::Column {
                    name: f.name().clone(),
                    expected: format!("{}", f.data_type()),
                    found: format!("{}", g.data_type()),
                });
            }
            Err(_) => {
                return Err(SchemaError::Column {
                    name: f.name().clone(),
                    expected: format!("{}", f.data_type()),
                    found: "no such column".into(),
                });
            }
        }
    }
    Ok(rotations)
}

fn fixed<const N: usize, T: arrow_array::ArrowPrimitiveType>(
    a: &FixedSizeListArray,
    i: usize,
) -> [T::Native; N] {
    let v = a.value(i);
    let p = v.as_primitive::<T>();
    std::array::from_fn(|k| p.value(k))
}

/// Reads rows back from a batch (the inverse of [`rows_to_batch`]).
pub fn batch_to_rows(batch: &RecordBatch) -> Result<Vec<GraspRow>, SchemaError> {
    let rotations = check_schema(&batch.schema())?;
    use col::*;
    let u64c = |n| column(batch, n).map(|c| c.as_primitive::<UInt64Type>().clone());
    let u32c = |n| column(batch, n).map(|c| c.as_primitive::<UInt32Type>().clone());
    let f32c = |n| column(batch, n).map(|c| c.as_primitive::<Float32Type>().clone());
    let strc = |n| column(batch, n).map(|c| c.as_string::<i32>().clone());
    let listc = |n| column(batch, n).map(|c| c.as_fixed_size_list().clone());
    let (example_id, noise_seed) = (u64c(EXAMPLE_ID)?, u64c(NOISE_SEED)?);
    let (shard, mesh_index, attempts) = (u32c(SHARD)?, u32c(MESH_INDEX)?, u32c(ATTEMPTS)?);
    let (mesh, sha, split) = (strc(MESH)?, strc(MESH_SHA256)?, strc(SPLIT)?);
    let (quat, trans, center, patch, qpr) = (
        listc(POSE_QUAT)?,
        listc(POSE_TRANSLATION)?,
        listc(CENTER)?,
        listc(PATCH)?,
        listc(QUALITY_PER_ROTATION)?,
    );
    let scale = column(batch, MESH_SCALE)?.as_primitive::<Float64Type>().clone();
    let (radius, sigma, weight, quality, sealed, feasible) = (
        f32c(RADIUS_MM)?,
        f32c(NOISE_SIGMA)?,
        f32c(WEIGHT)?,
        f32c(QUALITY)?,
        f32c(SEALED_FRACTION)?,
        f32c(FEASIBLE_FRACTION)?,
    );
    let mut out = Vec::with_capacity(batch.num_rows());
    for i in 0..batch.num_rows() {
        let split = match Split::parse(split.value(i)) {
            Some(s) => s,
            None => {
                let other = split.value(i);
                return Err(SchemaError::Value {
                    name: SPLIT.into(),
                    row: i,
                    message: format!("{other:?} is not train or test"),
                });
            }
        };
        let floats =
            |a: &FixedSizeListArray| a.value(i).as_primitive::<Float32Type>().values().to_vec();
        out.push(GraspRow {
            example_id: example_id.value(i),
            shard: shard.value(i),
            mesh: mesh.value(i).to_string(),
            mesh_sha256: sha.value(i).to_string(),
            mesh_index: mesh_index.value(i),
            split,
            pose_quat: fixed::<4, Float64Type>(&quat, i),
            pose_translation: fixed::<3, Float64Type>(&trans, i),
            mesh_scale: scale.value(i),
            center: fixed::<3, Float64Type>(&center, i),
            radius_mm: radius.value(i),
            noise_sigma: sigma.value(i),
            noise_seed: noise_seed.value(i),
            weight: weight.value(i),
            patch: floats(&patch),
            quality: quality.value(i),
            quality_per_rotation: floats(&qpr),
            sealed_fraction: sealed.value(i),
            feasible_fraction: feasible.value(i),
            attempts: attempts.value(i),
        });
        debug_assert_eq!(out[i].quality_per_rotation.len(), rotations);
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(i: u64) -> GraspRow {
        GraspRow {
            example_id: i,
            shard: 2,
            mesh: format!("mesh_{i}"),
            mesh_sha256: "ab".repeat(32),
            mesh_index: i as u32 % 3,
            split: if i.is_multiple_of(2) { Split::Train } else { Split::Test },
            pose_quat: [1.0, 0.0, 0.0, 0.0],
            pose_translation: [0.1, -0.2, 0.3 + i as f64],
            mesh_scale: 1.0,
            center: [0.01, 0.02, 0.03],
            radius_mm: 12.5,
            noise_sigma: 0.03,
            noise_seed: u64::MAX - i,
            weight: 10.0,
            patch: (0..PATCH_LEN).map(|k| k as f32 * 0.5 - i as f32).collect(),
            quality: 3.25,
            quality_per_rotation: vec![1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 35.0],
            sealed_fraction: 0.875,
            feasible_fraction: 0.5,
            attempts: 7,
        }
    }

    #[test]
    fn rows_round_trip_through_a_batch() {
        let rows: Vec<_> = (0..5).map(row).collect();
        let batch = rows_to_batch(&rows, 8).unwrap();
        assert_eq!(batch.num_rows(), 5);
        assert_eq!(batch_to_rows(&batch).unwrap(), rows);
        assert_eq!(batch_to_scene_columns(&batch).unwrap(), None);
        let scene: Vec<SceneColumns> = (0..5)
            .map(|i| SceneColumns {
                level: i + 1,
                scene_seed: 1 << 63 | u64::from(i),
                object: if i == 2 { u32::MAX } else { i },
                object_mass_kg: 0.1 * i as f32,
                com_cup: [0.01, -0.02, -0.03 * i as f32],
                lift_share: 0.5 * i as f32,
                lifted_fraction: 0.125 * i as f32,
                candidate: [0.1, 0.2, 0.03],
                camera: "kinect-v2".into(),
                camera_height_m: 1.0,
                camera_tilt_deg: 5.0,
                noise_mm_at_1m: 1.5,
                support_mm: 4.0 - 3.0 * i as f32,
                tips: i >= 1,
                robust_quality: 2.0 + i as f32,
                robust_sealed_fraction: 0.2 * i as f32,
            })
            .collect();
        let both = with_scene_columns(batch, &scene).unwrap();
        assert_eq!(batch_to_rows(&both).unwrap(), rows, "the common columns read as before");
        assert_eq!(batch_to_scene_columns(&both).unwrap(), Some(scene.clone()));
        assert!(with_scene_columns(rows_to_batch(&rows, 8).unwrap(), &scene[..4]).is_err());
        // A scene dataset made before the support columns reads them as unknown.
        let mut older = both.clone();
        for name in LATER_SCENE_FIELDS {
            let k = older.schema().index_of(name).unwrap();
            older.remove_column(k);
        }
        let read = batch_to_scene_columns(&older).unwrap().unwrap();
        assert!(read.iter().all(|r| r.support_mm.is_nan() && !r.tips));
        assert!(
            read.iter().all(|r| r.robust_quality.is_nan() && r.robust_sealed_fraction.is_nan())
        );
        assert_eq!(read[3].lift_share, scene[3].lift_share);
    }

    #[test]
    fn wrong_lengths_and_types_are_reported() {
        let mut r = row(0);
        r.patch.pop();
        assert!(rows_to_batch(&[r], 8).unwrap_err().to_string().contains("362"));
        let s = Schema::new(vec![Field::new(
            col::QUALITY_PER_ROTATION,
            list(DataType::Float32, 8),
            false,
        )]);
        let e = check_schema(&s).unwrap_err().to_string();
        assert!(e.contains("example_id") && e.contains("no such column"), "{e}");
    }

    #[test]
    fn the_doc_names_every_column() {
        for f in schema(8).fields().iter().map(|f| f.as_ref().clone()).chain(scene_fields()) {
            assert!(SCHEMA_DOC.contains(&format!("`{}`", f.name())), "{} undocumented", f.name());
        }
    }
}
