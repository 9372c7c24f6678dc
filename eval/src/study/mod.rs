//! The two studies on the picking benchmark's scenes, as library calls the `suction-eval`
//! binary makes: [`picking`] (every planner picks every scene; Table 4) and [`ranking`] (how
//! each scorer ranks the planner's own candidates against their labels on the true scene).
//! [`note`] says how to read the CNN rows (the model, its convergence, its target).

pub mod note;
pub mod picking;
pub mod ranking;

use crate::EvalError;
use std::path::{Path, PathBuf};
use suction_picking::{Bench, BenchConfig};
use suction_train::Scorer;

/// A new benchmark folder's scenes: which levels, how many per level, their seed and where
/// the YCB meshes of Levels 4–6 are.
#[derive(Debug, Clone)]
pub struct Scenes {
    /// Clutter levels (1–6).
    pub levels: Vec<u8>,
    /// Scenes (episodes) per level.
    pub per_level: u64,
    /// Seed of the scenes.
    pub seed: u64,
    /// The YCB mesh folder of Levels 4–6.
    pub typical_meshes: PathBuf,
    /// Which half of the objects the scenes draw from.
    pub objects: suction_mesh::split::Half,
    /// Whether objects failing the premise check are left out.
    pub premise: bool,
}

impl Scenes {
    /// The benchmark config of these scenes for `planners`: the YCB folder checked when a
    /// level needs it, and recorded as an absolute path.
    pub fn config(
        &self,
        planners: Vec<suction_picking::PlannerKind>,
    ) -> Result<BenchConfig, EvalError> {
        if self.levels.iter().any(|&l| l >= 4) && !self.typical_meshes.is_dir() {
            return Err(EvalError::Usage(format!(
                "levels 4–6 use the YCB meshes at {}, which is absent: run `make meshes` (it \
                 writes meshes/ycb, the default), pass --typical-meshes DIR, or choose --levels 1-3",
                self.typical_meshes.display()
            )));
        }
        let mut cfg = BenchConfig::new(self.levels.clone(), planners, self.per_level);
        cfg.seed = self.seed;
        cfg.objects = self.objects;
        cfg.premise = self.premise;
        cfg.typical_meshes = absolute(&self.typical_meshes).display().to_string();
        Ok(cfg)
    }
}

/// `path` made absolute, or as given when it does not exist.
fn absolute(path: &Path) -> PathBuf {
    std::fs::canonicalize(path).unwrap_or_else(|_| path.to_path_buf())
}

/// The meshes the model was trained on, from its dataset's `_meshes.json`, or why not.
pub fn trained_meshes(m: &Scorer) -> Result<suction_picking::seen::TrainedMeshes, String> {
    let dir = Path::new(&m.card.dataset);
    suction_picking::seen::TrainedMeshes::read(dir).map_err(|e| {
        format!(
            "whether the model saw the objects is unknown: its dataset {} cannot be read ({e})",
            dir.display()
        )
    })
}

/// Loads the model in `run` with `load` (the network alone, or with its trees), naming the run
/// when it cannot.
fn load_model(
    run: &Path,
    device: tch::Device,
    load: fn(&Path, tch::Device) -> Result<Scorer, suction_train::TrainError>,
) -> Result<Scorer, EvalError> {
    load(run, device).map_err(|e| EvalError::Model { run: run.into(), source: Box::new(e) })
}

/// Opens the benchmark folder `out`, or creates it with `cfg` when it holds none.
fn open_or_create(
    out: &Path,
    cfg: impl FnOnce() -> Result<BenchConfig, EvalError>,
) -> Result<Bench, EvalError> {
    if out.join(suction_picking::bench::CONFIG_FILE).exists() {
        Ok(Bench::open(out)?)
    } else {
        Ok(Bench::create(out, cfg()?)?)
    }
}
