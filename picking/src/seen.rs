//! Whether the model behind a benchmark has seen the objects it picks: each scene object's
//! mesh SHA-256 (recorded in the scene file) against the meshes of the model's training set
//! (its dataset's `_meshes.json`, less the meshes held out for its test split).

use crate::BenchError;
use serde::{Deserialize, Serialize};
use std::collections::BTreeSet;
use std::path::Path;
use suction_dataset::MeshRecord;
use suction_scene::SceneFile;
use suction_schema::{FileError, layout};

/// A scene's objects, as the model knows them.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Familiarity {
    /// Every object's mesh was in the model's training set.
    Seen,
    /// No object's mesh was.
    Unseen,
    /// Some were.
    Mixed,
    /// Not known: no model, its dataset is not on this machine, or the scene file predates
    /// the recorded hashes.
    Unknown,
}

impl Familiarity {
    /// Its name in the reports.
    pub fn name(self) -> &'static str {
        match self {
            Familiarity::Seen => "seen",
            Familiarity::Unseen => "unseen",
            Familiarity::Mixed => "mixed",
            Familiarity::Unknown => "unknown",
        }
    }
}

/// The meshes a model was trained on, by SHA-256.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct TrainedMeshes {
    hashes: BTreeSet<String>,
    /// Their names, which an evaluation's per-object rows carry (empty from
    /// [`TrainedMeshes::from_hashes`]).
    names: BTreeSet<String>,
}

impl TrainedMeshes {
    /// The training meshes of the dataset folder `dataset` (its `_meshes.json`; meshes marked
    /// `test` were held out of training and do not count).
    pub fn read(dataset: &Path) -> Result<Self, BenchError> {
        let path = layout::side_file(dataset, layout::MESHES);
        let bytes = std::fs::read(&path).map_err(|e| BenchError::File(FileError::io(&path, e)))?;
        let records: Vec<MeshRecord> = serde_json::from_slice(&bytes).map_err(|e| {
            BenchError::File(FileError::format(&path, format!("not a mesh list: {e}")))
        })?;
        let trained: Vec<MeshRecord> = records.into_iter().filter(|r| !r.test).collect();
        Ok(Self {
            names: trained.iter().map(|r| r.name.clone()).collect(),
            ..Self::from_hashes(trained.into_iter().map(|r| r.sha256))
        })
    }

    /// A set of training-mesh hashes.
    pub fn from_hashes(hashes: impl IntoIterator<Item = String>) -> Self {
        Self { hashes: hashes.into_iter().collect(), names: BTreeSet::new() }
    }

    /// Whether a mesh of this name was trained on (known only for a set [`TrainedMeshes::read`]
    /// from a dataset).
    pub fn contains_name(&self, name: &str) -> bool {
        self.names.contains(name)
    }

    /// Whether the mesh with this hash was trained on.
    pub fn contains(&self, sha256: &str) -> bool {
        self.hashes.contains(sha256)
    }

    /// How the model knows `scene`'s objects.
    pub fn familiarity(&self, scene: &SceneFile) -> Familiarity {
        if scene.objects.is_empty() || scene.objects.iter().any(|o| o.sha256.is_empty()) {
            return Familiarity::Unknown;
        }
        let seen = scene.objects.iter().filter(|o| self.contains(&o.sha256)).count();
        match seen {
            0 => Familiarity::Unseen,
            n if n == scene.objects.len() => Familiarity::Seen,
            _ => Familiarity::Mixed,
        }
    }
}
