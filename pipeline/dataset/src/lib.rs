//! Sharded, resumable Parquet datasets of suction grasps.
//!
//! The fourth and fifth stage of the data flow (grasps → **rows → shards**): a
//! [`DatasetConfig`] names meshes, size and physics; [`Dataset`] owns an output folder and
//! generates, resumes, verifies and finalizes its shards.
//!
//! Folder layout ([`suction_schema::layout`]; side files start with `_`, so Parquet readers
//! read the folder as it is):
//! - `_config.toml`: the resolved config (a folder never mixes configs).
//! - `_meshes.json`: the meshes used, with their hashes (a changed mesh is refused).
//! - `part-00000-of-00230.parquet` and its summary `_summaries/part-00000-of-00230.parquet.json`.
//! - `_manifest.json` and `_SUCCESS`, once every shard is present and verified.
//!
//! Every shard is a pure function of (config, meshes, shard index): byte-identical whether
//! written in one run, after a crash and resume, with any thread count, or by separate jobs.

#![deny(missing_docs)]

pub mod config;
mod error;
mod manifest;
pub mod shard;
pub mod slurm;
pub mod stats;
pub mod testing;
mod verify;

pub use config::{ConfigError, DatasetConfig, MeshesConfig, PRESETS, Source, SplitBy, SplitConfig};
pub use error::DatasetError;
pub use manifest::{Manifest, MeshRecord, read_config};
pub use shard::{ShardProblem, ShardSummary, ShardWriterOptions};
pub use verify::{Fault, Problem, VerifyDepth, verify};

use parquet::file::metadata::KeyValue;
use rand::RngExt;
use rayon::prelude::*;
use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use suction_grasp::rng::{Domain, Streams};
use suction_grasp::{Generator, GraspExample, MeshModel};
use suction_mesh::{LoadOptions, MeshLibrary, MeshSet};
use suction_scene::examples::{SceneExample, SceneSource};
use suction_schema::{GraspRow, InvalidConfig, SceneColumns, Split, layout};

/// Progress of a generation run (implemented by the CLI's progress display).
pub trait Progress: Sync {
    /// A shard was found complete and skipped.
    fn skipped(&self, _index: u64, _rows: u64) {}
    /// `n` more examples were generated.
    fn examples(&self, _n: u64) {}
    /// A shard was written.
    fn written(&self, _summary: &ShardSummary) {}
}

/// No progress reporting.
pub struct Quiet;
impl Progress for Quiet {}

/// What makes the examples: the object source's generator, or the scene source.
enum Engine {
    Objects(Box<Generator>),
    /// The scene source, with the object source's generator when `object_share > 0`.
    Scenes(Box<SceneSource>, Option<Box<Generator>>),
}

/// A dataset folder with its config and meshes.
pub struct Dataset {
    /// The folder.
    pub dir: PathBuf,
    /// The config.
    pub config: DatasetConfig,
    config_text: String,
    engine: Engine,
    meshes: Vec<MeshRecord>,
    test_meshes: Vec<bool>,
    split_streams: Streams,
}

fn io(path: &Path) -> impl Fn(std::io::Error) -> DatasetError + '_ {
    move |source| DatasetError::Io { path: path.to_path_buf(), source }
}

impl Dataset {
    /// Opens (or starts) the dataset `config` in `dir`. Loads and checks the meshes, and
    /// refuses a folder that holds a dataset of another config or mesh set. `base` resolves
    /// a relative mesh folder.
    pub fn create(dir: &Path, config: DatasetConfig, base: &Path) -> Result<Self, DatasetError> {
        config.validate()?;
        let set = match MeshSet::parse(&config.meshes.source) {
            MeshSet::Folder(p) if p.is_relative() => MeshSet::Folder(base.join(p)),
            s => s,
        };
        let lib = MeshLibrary::load(
            &set,
            LoadOptions { scale: config.meshes.scale },
            &config.meshes.exclude,
        )?;
        let test_meshes = choose_test_meshes(
            &config,
            &lib.meshes.iter().map(|m| m.name.clone()).collect::<Vec<_>>(),
        )?;
        let meshes: Vec<MeshRecord> = lib
            .meshes
            .iter()
            .zip(&test_meshes)
            .map(|(m, &test)| MeshRecord {
                name: m.name.clone(),
                sha256: m.sha256.clone(),
                triangles: m.triangles.len(),
                test,
            })
            .collect();
        let prepare = |meshes: &[suction_mesh::Mesh]| {
            meshes.iter().cloned().map(MeshModel::new).collect::<Result<Vec<_>, _>>()
        };
        let models = prepare(&lib.meshes)?;
        let engine = match config.source {
            Source::Objects => {
                Engine::Objects(Box::new(Generator::new(models, config.generator())?))
            }
            Source::Scenes => {
                let scenes = config.scenes_config();
                let radius = suction_grasp::Radius::from_mm(scenes.crop.radius_mm);
                let objects = match config.object_share > 0.0 {
                    true => {
                        Some(Box::new(Generator::new(prepare(&lib.meshes)?, config.generator())?))
                    }
                    false => None,
                };
                let models = models.into_iter().map(std::sync::Arc::new).collect();
                Engine::Scenes(
                    Box::new(
                        SceneSource::new(
                            models,
                            &config.meshes.source,
                            scenes,
                            config.metric.clone(),
                            radius,
                        )
                        .map_err(|e| DatasetError::Scenes(e.to_string()))?,
                    ),
                    objects,
                )
            }
        };
        let config_text = config.to_toml();

        if layout::is_legacy(dir) {
            return Err(DatasetError::Legacy { dir: dir.into() });
        }
        std::fs::create_dir_all(dir).map_err(io(dir))?;
        claim(dir, layout::CONFIG, &config_text, "config", |old| {
            first_difference(old, &config_text)
        })?;
        let meshes_json = serde_json::to_string_pretty(&meshes).expect("serializable");
        claim(dir, layout::MESHES, &meshes_json, "mesh set", |old| {
            mesh_difference(
                &serde_json::from_str::<Vec<MeshRecord>>(old).unwrap_or_default(),
                &meshes,
            )
        })?;
        let split_streams = Streams::new(config.seed);
        Ok(Self {
            dir: dir.into(),
            config,
            config_text,
            engine,
            meshes,
            test_meshes,
            split_streams,
        })
    }

    /// Reads the config of an existing dataset folder and opens it.
    pub fn open(dir: &Path, base: &Path) -> Result<Self, DatasetError> {
        if layout::is_legacy(dir) {
            return Err(DatasetError::Legacy { dir: dir.into() });
        }
        let cfg_path = dir.join(layout::CONFIG);
        let text = std::fs::read_to_string(&cfg_path).map_err(io(&cfg_path))?;
        let config = DatasetConfig::from_toml(&text)
            .map_err(|source| DatasetError::ConfigFile { path: cfg_path.clone(), source })?;
        Self::create(dir, config, base)
    }

    /// The meshes.
    pub fn meshes(&self) -> &[MeshRecord] {
        &self.meshes
    }

    /// Number of shards.
    pub fn shard_count(&self) -> u64 {
        self.config.shard_count()
    }

    fn split_of(&self, e: &GraspExample) -> Split {
        let test = match self.config.split.by {
            SplitBy::Mesh => self.test_meshes[e.mesh_index as usize],
            SplitBy::Example => {
                let mut rng = self.split_streams.stream(Domain::Split, e.example_id);
                rng.random::<f64>() < self.config.split.test_fraction
            }
        };
        if test { Split::Test } else { Split::Train }
    }

    fn row(&self, shard: u64, e: GraspExample) -> GraspRow {
        let split = self.split_of(&e);
        GraspRow {
            example_id: e.example_id,
            shard: shard as u32,
            mesh: e.mesh,
            mesh_sha256: e.mesh_sha256,
            mesh_index: e.mesh_index,
            split,
            pose_quat: e.pose.quat_wxyz,
            pose_translation: e.pose.translation,
            mesh_scale: self.config.meshes.scale,
            center: e.center.0,
            radius_mm: e.radius.mm() as f32,
            noise_sigma: e.noise_sigma as f32,
            noise_seed: e.noise_seed,
            weight: e.weight as f32,
            patch: e.patch.to_vec(),
            quality: e.quality as f32,
            quality_per_rotation: e.quality_per_rotation.iter().map(|&q| q as f32).collect(),
            sealed_fraction: e.sealed_fraction as f32,
            feasible_fraction: e.feasible_fraction as f32,
            attempts: e.attempts,
        }
    }

    /// Generates the rows of shard `k` (in parallel over pose groups or scenes; the result
    /// does not depend on the thread count), with the scene columns of a scene source.
    pub fn shard_rows(
        &self,
        k: u64,
        progress: &dyn Progress,
    ) -> Result<(Vec<GraspRow>, Option<Vec<SceneColumns>>), DatasetError> {
        let range = self.config.shard_rows(k);
        let generator = match &self.engine {
            Engine::Objects(g) => g,
            Engine::Scenes(source, objects) => {
                return self.scene_rows(k, range, source, objects.as_deref(), progress);
            }
        };
        let per_pose = self.config.sampling.examples_per_pose as u64;
        // Chunks aligned to pose groups, so each group's scene is built once.
        let mut bounds = vec![range.start];
        let mut i = range.start;
        while i < range.end {
            i = ((i / per_pose + 1) * per_pose).min(range.end);
            bounds.push(i);
        }
        let chunks: Vec<Vec<GraspExample>> = bounds
            .par_windows(2)
            .map(|w| {
                let examples = generator.generate(w[0]..w[1])?;
                progress.examples(examples.len() as u64);
                Ok(examples)
            })
            .collect::<Result<_, suction_grasp::SampleError>>()?;
        Ok((chunks.into_iter().flatten().map(|e| self.row(k, e)).collect(), None))
    }

    /// The scene source's rows of shard `k`: example `i` is example `i mod K` of slot
    /// `i div K` (`K` examples per scene; shards hold whole slots). A slot is a scene, or,
    /// with `object_share`, drawn per slot, the object source's examples of the same ids.
    fn scene_rows(
        &self,
        k: u64,
        range: std::ops::Range<u64>,
        source: &SceneSource,
        objects: Option<&Generator>,
        progress: &dyn Progress,
    ) -> Result<(Vec<GraspRow>, Option<Vec<SceneColumns>>), DatasetError> {
        let per = source.config().examples_per_scene as u64;
        let radius_mm = source.config().crop.radius_mm as f32;
        let scenes: Vec<u64> = (range.start / per..range.end.div_ceil(per)).collect();
        let made: Vec<Vec<(GraspRow, SceneColumns)>> = scenes
            .par_iter()
            .map(|&s| {
                if let Some(generator) = objects.filter(|_| self.slot_is_objects(s)) {
                    let ids = (s * per).max(range.start)..((s + 1) * per).min(range.end);
                    let rows: Vec<_> = generator
                        .generate(ids)?
                        .into_iter()
                        .map(|e| {
                            let row = self.row(k, e);
                            let scene = SceneColumns::of_object_row(row.center);
                            (row, scene)
                        })
                        .collect();
                    progress.examples(rows.len() as u64);
                    return Ok(rows);
                }
                let examples = source
                    .scene(self.config.seed, s)
                    .map_err(|e| DatasetError::Scenes(format!("scene {s}: {e}")))?;
                let rows: Vec<_> = examples
                    .into_iter()
                    .enumerate()
                    .map(|(j, e)| (s * per + j as u64, e))
                    .filter(|(i, _)| range.contains(i))
                    .map(|(i, e)| self.scene_row(k, i, e, radius_mm))
                    .collect();
                progress.examples(rows.len() as u64);
                Ok(rows)
            })
            .collect::<Result<_, DatasetError>>()?;
        let (rows, scene) = made.into_iter().flatten().unzip();
        Ok((rows, Some(scene)))
    }

    /// Whether slot `s` of a mixed dataset holds object-source examples (drawn from
    /// (seed, slot), with probability `object_share`).
    fn slot_is_objects(&self, s: u64) -> bool {
        let mut rng = self.split_streams.stream(Domain::Slot, s);
        rng.random::<f64>() < self.config.object_share
    }

    fn scene_row(
        &self,
        shard: u64,
        example_id: u64,
        e: SceneExample,
        radius_mm: f32,
    ) -> (GraspRow, SceneColumns) {
        let mesh = e.mesh.map(|m| &self.meshes[m as usize]);
        let test = match (self.config.split.by, e.mesh) {
            (SplitBy::Mesh, Some(m)) => self.test_meshes[m as usize],
            // On the table (no mesh), or split by example: by the example's own draw.
            _ => {
                let mut rng = self.split_streams.stream(Domain::Split, example_id);
                rng.random::<f64>() < self.config.split.test_fraction
            }
        };
        let row = GraspRow {
            example_id,
            shard: shard as u32,
            mesh: mesh.map_or(String::new(), |m| m.name.clone()),
            mesh_sha256: mesh.map_or(String::new(), |m| m.sha256.clone()),
            mesh_index: e.mesh.unwrap_or(u32::MAX),
            split: if test { Split::Test } else { Split::Train },
            pose_quat: e.object_pose.quat_wxyz,
            pose_translation: e.object_pose.translation,
            mesh_scale: self.config.meshes.scale,
            center: e.center,
            radius_mm,
            noise_sigma: 0.0,
            noise_seed: e.camera.render.seed,
            weight: 1.0,
            patch: e.patch,
            quality: e.quality as f32,
            quality_per_rotation: e.quality_per_rotation.iter().map(|&q| q as f32).collect(),
            sealed_fraction: e.sealed_fraction as f32,
            feasible_fraction: e.feasible_fraction as f32,
            attempts: 0,
        };
        let scene = SceneColumns {
            level: u32::from(e.level),
            scene_seed: e.scene_seed,
            object: e.object.unwrap_or(u32::MAX),
            object_mass_kg: e.object_mass_kg as f32,
            com_cup: e.com_cup.map(|v| v as f32),
            lift_share: e.lift_share as f32,
            lifted_fraction: e.lifted_fraction as f32,
            candidate: e.candidate,
            camera: e.camera.model.name().into(),
            camera_height_m: e.camera.height_m as f32,
            camera_tilt_deg: e.camera.tilt_deg as f32,
            noise_mm_at_1m: e.camera.render.noise_mm_at_1m as f32,
            support_mm: e.support_mm as f32,
            tips: e.tips,
            robust_quality: e.robust_quality as f32,
            robust_sealed_fraction: e.robust_sealed_fraction as f32,
        };
        (row, scene)
    }

    fn metadata(&self, k: u64) -> Vec<KeyValue> {
        use suction_schema::*;
        vec![
            KeyValue::new(META_SCHEMA_VERSION.into(), SCHEMA_VERSION.to_string()),
            KeyValue::new(META_SCHEMA_DOC.into(), SCHEMA_DOC.to_string()),
            KeyValue::new(META_CONFIG.into(), self.config_text.clone()),
            KeyValue::new(
                META_CONFIG_SHA256.into(),
                suction_mesh::sha256_hex(self.config_text.as_bytes()),
            ),
            KeyValue::new(META_SHARD.into(), format!("{k}/{}", self.shard_count())),
        ]
    }

    /// Generates every shard in `shards` that is not already present and verified;
    /// shards run in parallel. Returns the summaries of the range, in order.
    pub fn generate(
        &self,
        shards: std::ops::Range<u64>,
        progress: &dyn Progress,
    ) -> Result<Vec<ShardSummary>, DatasetError> {
        let count = self.shard_count();
        if shards.start > shards.end || shards.end > count {
            return Err(DatasetError::ShardRange { start: shards.start, end: shards.end, count });
        }
        let opts = ShardWriterOptions {
            row_group_rows: self.config.row_group_rows as usize,
            ..Default::default()
        };
        shards
            .into_par_iter()
            .map(|k| {
                if let Ok(s) = shard::check_shard(&self.dir, k, count) {
                    progress.skipped(k, s.rows);
                    return Ok(s);
                }
                self.remove_partial(k)?;
                let (rows, scene) = self.shard_rows(k, progress)?;
                let s = shard::write_shard(
                    &self.dir,
                    shard::ShardContent {
                        index: k,
                        count,
                        rows: &rows,
                        scene: scene.as_deref(),
                        rotations: self.config.metric.rotations as usize,
                        metadata: self.metadata(k),
                    },
                    &opts,
                )?;
                progress.written(&s);
                Ok(s)
            })
            .collect()
    }

    /// Removes leftovers of an interrupted write of shard `k` (only that shard's, so jobs
    /// writing other shards of the same folder are never disturbed).
    fn remove_partial(&self, k: u64) -> Result<(), DatasetError> {
        let name = shard::shard_file_name(k, self.shard_count());
        for entry in std::fs::read_dir(&self.dir).map_err(io(&self.dir))? {
            let entry = entry.map_err(io(&self.dir))?;
            let f = entry.file_name().to_string_lossy().into_owned();
            // The shard, its summary and any temporary file of it.
            if f.starts_with(&name) {
                let _ = std::fs::remove_file(entry.path());
            }
        }
        Ok(())
    }

    /// Checks every shard and, if all are present and verified, writes `_manifest.json` and
    /// `_SUCCESS`. Returns the problems found (empty on success).
    pub fn finalize(&self) -> Result<Vec<(u64, ShardProblem)>, DatasetError> {
        let count = self.shard_count();
        let results: Vec<_> =
            (0..count).into_par_iter().map(|k| shard::check_shard(&self.dir, k, count)).collect();
        let mut shards = Vec::with_capacity(results.len());
        let mut problems = Vec::new();
        for (k, r) in results.into_iter().enumerate() {
            match r {
                Ok(s) => shards.push(s),
                Err(p) => problems.push((k as u64, p)),
            }
        }
        if !problems.is_empty() {
            return Ok(problems);
        }
        // Every shard is complete: temporary files left by killed writers are garbage now.
        for entry in std::fs::read_dir(&self.dir).map_err(io(&self.dir))?.flatten() {
            let f = entry.file_name().to_string_lossy().into_owned();
            if (f.starts_with("part-") || f.starts_with(".part-")) && f.contains(".tmp-") {
                let _ = std::fs::remove_file(entry.path());
            }
        }
        let manifest = Manifest {
            schema_version: suction_schema::SCHEMA_VERSION.into(),
            name: self.config.name.clone(),
            config_sha256: suction_mesh::sha256_hex(self.config_text.as_bytes()),
            examples: shards.iter().map(|s| s.rows).sum(),
            bytes: shards.iter().map(|s| s.bytes).sum(),
            meshes: self.meshes.clone(),
            shards,
            metric: Some(self.config.metric.clone()),
        };
        shard::write_file(
            &self.dir.join(layout::MANIFEST),
            serde_json::to_string_pretty(&manifest).expect("serializable").as_bytes(),
        )?;
        shard::write_file(&self.dir.join(layout::SUCCESS), b"")?;
        Ok(Vec::new())
    }
}

/// Writes `dir/name` with `text` unless it exists; refuses a folder whose file differs
/// (`detail` describes the first difference).
fn claim(
    dir: &Path,
    name: &str,
    text: &str,
    what: &'static str,
    detail: impl FnOnce(&str) -> String,
) -> Result<(), DatasetError> {
    let path = dir.join(name);
    match std::fs::read_to_string(&path) {
        Ok(existing) if existing != text => {
            Err(DatasetError::Mismatch { dir: dir.into(), what, detail: detail(&existing) })
        }
        Ok(_) => Ok(()),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            shard::write_file(&path, text.as_bytes())
        }
        Err(e) => Err(DatasetError::Io { path, source: e }),
    }
}

fn choose_test_meshes(config: &DatasetConfig, names: &[String]) -> Result<Vec<bool>, DatasetError> {
    if config.split.by != SplitBy::Mesh {
        return Ok(vec![false; names.len()]);
    }
    let listed: BTreeSet<&str> = config.split.test_meshes.iter().map(String::as_str).collect();
    if !listed.is_empty() {
        if let Some(missing) = listed.iter().find(|n| !names.iter().any(|m| m == *n)) {
            return Err(InvalidConfig::new(
                "split.test_meshes",
                format!("names {missing:?}, which is not in the mesh set"),
            )
            .into());
        }
        return Ok(names.iter().map(|n| listed.contains(n.as_str())).collect());
    }
    // About test_fraction of the meshes, chosen by the seed; at least one of each kind.
    let streams = Streams::new(config.seed);
    let mut keyed: Vec<(f64, usize)> = names
        .iter()
        .enumerate()
        .map(|(i, n)| {
            let h = suction_mesh::sha256_hex(n.as_bytes());
            let id = u64::from_str_radix(&h[..16], 16).unwrap_or(0);
            (streams.stream(Domain::Split, id).random::<f64>(), i)
        })
        .collect();
    keyed.sort_by(|a, b| a.0.total_cmp(&b.0));
    let k = ((names.len() as f64 * config.split.test_fraction).round() as usize)
        .clamp(1, names.len().saturating_sub(1).max(1));
    let mut test = vec![false; names.len()];
    for &(_, i) in keyed.iter().take(k) {
        test[i] = true;
    }
    Ok(test)
}

fn first_difference(a: &str, b: &str) -> String {
    for (x, y) in a.lines().zip(b.lines()) {
        if x != y {
            return format!("the folder has `{x}` where this run has `{y}`");
        }
    }
    "the configs differ in length".into()
}

fn mesh_difference(old: &[MeshRecord], new: &[MeshRecord]) -> String {
    for n in new {
        match old.iter().find(|o| o.name == n.name) {
            None => return format!("mesh {} is new", n.name),
            Some(o) if o.sha256 != n.sha256 => {
                return format!("mesh {} changed (sha256 {} -> {})", n.name, o.sha256, n.sha256);
            }
            _ => {}
        }
    }
    for o in old {
        if !new.iter().any(|n| n.name == o.name) {
            return format!("mesh {} is gone", o.name);
        }
    }
    "the mesh records differ".into()
}
