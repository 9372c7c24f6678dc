//! Picking scenes and a virtual depth camera: the planner's inputs without a robot.
//!
//! - [`SceneFile`]: a scene on disk (JSON): the mesh set, each object's mesh, pose and mass.
//! - [`masses`]: what each object weighs: a user's table, YCB's published masses, or its
//!   volume × a density by class.
//! - [`generate`]: a seeded scene at one of the paper's clutter levels (Table 2). Levels 1 and
//!   4 (*independent*: stable poses, no two objects touching) are built here; the touching and
//!   piled levels need the picking benchmark's physics and are refused with a message.
//! - [`render`]: a Kinect-v2-like camera 1 m above the table ray-casts the scene into a depth
//!   image with the sensor's noise (Gaussian, 1.5 mm at 1 m growing with the square of the
//!   distance) and dropouts at grazing angles; [`write_render`] writes `depth.png`,
//!   `intrinsics.json`, `extrinsics.json` and the matching `cloud.ply`.
//! - [`field`]: the true scene seen from above as the metric's height field (what labels and
//!   the picking benchmark's execution model probe).
//! - [`examples`]: the dataset's scene source: a seeded scene, rendered by a camera drawn from
//!   configured ranges, the planner's own candidates and patches, each labelled on the true
//!   scene with the metric, the lift at the object's mass and whether the push tips it.
//! - [`support`]: the support rule: whether the cup's push tips the object it lands on.
//!
//! Every draw derives from the scene's seed, so the same seed gives the same bytes.

mod error;
pub mod examples;
pub mod field;
mod generate;
pub mod masses;
pub mod physics;
mod render;
pub mod support;

pub use error::SceneError;
pub use generate::{
    Arrangement, GenerateConfig, Level, Prepared, TOUCH_M, class_meshes, generate, generate_among,
    in_class,
};
pub use masses::{MassSource, Masses};
pub use render::{Camera, RenderConfig, Rendered, render, write_render};

use parry3d_f64::shape::TriMesh;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use suction_grasp::{MeshModel, Pose};
use suction_mesh::{LoadOptions, MeshLibrary, MeshSet};

/// The scene file's format tag.
pub const SCENE_FORMAT: &str = "suction-scene/1";

/// Where the table is: a rectangle centred on the world origin at z = 0.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Table {
    /// Extent along x and y (metres).
    pub size_m: [f64; 2],
}

impl Default for Table {
    fn default() -> Self {
        Self { size_m: [0.5, 0.4] }
    }
}

/// One object of a scene.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SceneObject {
    /// The mesh's name in the scene's mesh set.
    pub mesh: String,
    /// Its placement (world frame, table at z = 0).
    pub pose: Pose,
    /// Its mass (kg), by [`Masses::of`].
    pub mass_kg: f64,
    /// Where the mass came from (absent in scene files written before it was recorded).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mass_source: Option<MassSource>,
    /// The mesh's SHA-256 (what tells the picking benchmark whether a model has seen the
    /// object; absent in scene files written before it was recorded).
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub sha256: String,
}

/// A scene on disk.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SceneFile {
    /// [`SCENE_FORMAT`].
    pub format: String,
    /// The clutter level (1–6, the paper's Table 2).
    pub level: u8,
    /// The seed it was generated from.
    pub seed: u64,
    /// `builtin`, or the folder the meshes come from.
    pub meshes: String,
    /// The table.
    pub table: Table,
    /// The objects.
    pub objects: Vec<SceneObject>,
}

impl SceneFile {
    /// Reads and checks a scene file.
    pub fn read(path: &Path) -> Result<Self, SceneError> {
        let bytes = std::fs::read(path)
            .map_err(|source| SceneError::File(suction_schema::FileError::io(path, source)))?;
        let s: Self = serde_json::from_slice(&bytes).map_err(|e| {
            SceneError::File(suction_schema::FileError::format(
                path,
                format!("not a scene file: {e}"),
            ))
        })?;
        if s.format != SCENE_FORMAT {
            return Err(SceneError::File(suction_schema::FileError::format(
                path,
                format!("format {:?}, expected {SCENE_FORMAT:?}", s.format),
            )));
        }
        Ok(s)
    }

    /// Writes the scene file atomically (pretty JSON: the same scene gives the same bytes).
    pub fn write(&self, path: &Path) -> Result<(), SceneError> {
        let text = serde_json::to_string_pretty(self).expect("serializable") + "\n";
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir)
                .map_err(|source| SceneError::File(suction_schema::FileError::io(dir, source)))?;
        }
        suction_schema::write_atomic(path, text.as_bytes())
            .map_err(|source| SceneError::File(suction_schema::FileError::io(path, source)))
    }

    /// Loads the meshes the objects name. `mesh_dir` overrides the recorded mesh set (a
    /// scene made on another machine).
    pub fn load(&self, mesh_dir: Option<&Path>) -> Result<LoadedScene, SceneError> {
        let set = match mesh_dir {
            Some(d) => MeshSet::Folder(d.to_path_buf()),
            None => MeshSet::parse(&self.meshes),
        };
        let lib = MeshLibrary::load(&set, LoadOptions::default(), &[])?;
        let mut objects = Vec::with_capacity(self.objects.len());
        for o in &self.objects {
            let mesh = lib.get(&o.mesh).ok_or_else(|| {
                SceneError::File(suction_schema::FileError::format(
                    PathBuf::from(&self.meshes),
                    format!("the scene names mesh {:?}, which this mesh set does not have", o.mesh),
                ))
            })?;
            objects.push(PlacedObject {
                model: std::sync::Arc::new(MeshModel::new(mesh.clone())?),
                pose: o.pose,
                mass_kg: o.mass_kg,
            });
        }
        Ok(LoadedScene { table: self.table, objects })
    }
}

/// An object with its prepared mesh.
pub struct PlacedObject {
    /// The mesh, its BVH and mass properties (shared: many scenes place the same mesh).
    pub model: std::sync::Arc<MeshModel>,
    /// Its placement.
    pub pose: Pose,
    /// Its mass (kg).
    pub mass_kg: f64,
}

impl PlacedObject {
    /// The BVH.
    pub fn trimesh(&self) -> &TriMesh {
        &self.model.trimesh
    }
}

/// A scene ready to render.
pub struct LoadedScene {
    /// The table.
    pub table: Table,
    /// The objects.
    pub objects: Vec<PlacedObject>,
}

/// Volume of a closed mesh (m³), or of its convex hull when it is open.
pub fn volume(model: &MeshModel) -> f64 {
    use parry3d_f64::mass_properties::MassProperties;
    let m = &model.mesh;
    let v = MassProperties::from_trimesh(1.0, &m.vertices, &m.triangles).mass();
    if m.is_closed() && v > 0.0 {
        v
    } else {
        let (hv, ht) = parry3d_f64::transformation::convex_hull(&model.hull_vertices);
        MassProperties::from_trimesh(1.0, &hv, &ht).mass()
    }
}
