//! The finished dataset's records: `_manifest.json` ([`Manifest`]), the mesh records of
//! `_meshes.json` ([`MeshRecord`]), and reading a folder's `_config.toml` back.

use crate::{DatasetConfig, DatasetError, ShardSummary};
use serde::{Deserialize, Serialize};
use std::path::Path;
use suction_schema::layout;

/// A mesh as recorded in `_meshes.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MeshRecord {
    /// Name.
    pub name: String,
    /// Content hash.
    pub sha256: String,
    /// Triangles.
    pub triangles: usize,
    /// Held out (`split.by = "mesh"`).
    pub test: bool,
}

/// `_manifest.json`: the finished dataset.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Manifest {
    /// Schema version of the rows.
    pub schema_version: String,
    /// Dataset name.
    pub name: String,
    /// SHA-256 of `_config.toml`.
    pub config_sha256: String,
    /// Examples in all shards.
    pub examples: u64,
    /// Total bytes of the shards.
    pub bytes: u64,
    /// The meshes.
    pub meshes: Vec<MeshRecord>,
    /// Every shard.
    pub shards: Vec<ShardSummary>,
    /// The label physics (`[metric]` of the config): a reader gets F_N
    /// (`metric.normal_force()`) and the other constants without parsing the config. `None`
    /// in manifests written before it was recorded.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub metric: Option<suction_grasp::MetricConfig>,
}

impl Manifest {
    /// Reads the manifest of a finished dataset folder (either layout), with its raw bytes
    /// (their SHA-256 identifies the dataset).
    pub fn read(dir: &Path) -> Result<(Self, Vec<u8>), DatasetError> {
        let path = layout::side_file(dir, layout::MANIFEST);
        let bytes =
            std::fs::read(&path).map_err(|e| DatasetError::Io { path: path.clone(), source: e })?;
        let m = serde_json::from_slice(&bytes)
            .map_err(|source| DatasetError::NotAManifest { path: path.clone(), source })?;
        Ok((m, bytes))
    }
}

/// Reads the config of a dataset folder (either layout).
pub fn read_config(dir: &Path) -> Result<DatasetConfig, DatasetError> {
    let path = layout::side_file(dir, layout::CONFIG);
    let text = std::fs::read_to_string(&path)
        .map_err(|e| DatasetError::Io { path: path.clone(), source: e })?;
    DatasetConfig::from_toml(&text).map_err(|source| DatasetError::ConfigFile { path, source })
}
