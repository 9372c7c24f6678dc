//! Seeded scene generation at the paper's clutter levels.

use crate::physics::{Body, Physics, PhysicsConfig, collision_shape};
use crate::{Masses, SCENE_FORMAT, SceneError, SceneFile, SceneObject, Table};
use parry3d_f64::query;
use parry3d_f64::shape::ConvexPolyhedron;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rapier3d_f64::prelude::SharedShape;
use suction_grasp::math::{Quat, Vector};
use suction_grasp::scene::uniform_rotation;
use suction_grasp::{MeshModel, Pose, SamplingConfig};
use suction_mesh::{LoadOptions, Mesh, MeshLibrary, MeshSet};

/// The paper's clutter levels (Table 2).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Level {
    /// 1: basic objects, independent.
    BasicIndependent,
    /// 2: basic objects, single layer (touching).
    BasicSingleLayer,
    /// 3: basic objects, multi-layer piles.
    BasicMultiLayer,
    /// 4: typical objects, independent.
    TypicalIndependent,
    /// 5: typical objects, single layer.
    TypicalSingleLayer,
    /// 6: typical objects, multi-layer.
    TypicalMultiLayer,
}

impl Level {
    /// The level of a number 1–6.
    pub fn from_number(n: u8) -> Option<Self> {
        use Level::*;
        [
            BasicIndependent,
            BasicSingleLayer,
            BasicMultiLayer,
            TypicalIndependent,
            TypicalSingleLayer,
            TypicalMultiLayer,
        ]
        .get((n as usize).wrapping_sub(1))
        .copied()
    }

    /// Its number.
    pub fn number(self) -> u8 {
        self as u8 + 1
    }

    /// Whether it uses the typical (YCB) objects rather than the basic shapes.
    pub fn typical(self) -> bool {
        self.number() >= 4
    }

    /// How the objects are arranged.
    pub fn arrangement(self) -> Arrangement {
        match (self.number() - 1) % 3 {
            0 => Arrangement::Independent,
            1 => Arrangement::SingleLayer,
            _ => Arrangement::MultiLayer,
        }
    }
}

/// The arrangements of Table 2.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Arrangement {
    /// Stable poses on the table, no two touching.
    Independent,
    /// Stable poses on the table, each touching another, none on another.
    SingleLayer,
    /// Dropped from above and settled by rigid-body physics into a pile.
    MultiLayer,
}

/// Whether a mesh of the set belongs to a level's object class: *basic* levels use every
/// mesh of the set but the bumpy and dented variants, which exist to texture the dataset
/// (for `builtin`, the primitives: boxes, cylinders, spheres, ellipsoid, capsule, cone,
/// rounded box; a folder's other meshes, YCB objects included, count as basic too);
/// *typical* levels use the 30 paper-like YCB objects ([`suction_mesh::ycb::PAPER_OBJECTS`])
/// when the folder has them, and every mesh of the folder otherwise (a user's own objects).
pub fn in_class(level: Level, mesh: &Mesh, folder_has_paper_objects: bool) -> bool {
    let name = suction_mesh::library::base_name(&mesh.name);
    if level.typical() {
        !folder_has_paper_objects || suction_mesh::ycb::is_paper_object(name)
    } else {
        !(name.starts_with("bumpy_") || name.starts_with("dented_"))
    }
}

/// The meshes of `meshes` (`builtin` or a folder) in `level`'s class ([`in_class`]).
pub fn class_meshes(level: Level, meshes: &str) -> Result<Vec<Mesh>, SceneError> {
    let lib = MeshLibrary::load(&MeshSet::parse(meshes), LoadOptions::default(), &[])?;
    let has_paper = lib.meshes.iter().any(|m| suction_mesh::ycb::is_paper_object(&m.name));
    Ok(lib.meshes.into_iter().filter(|m| in_class(level, m, has_paper)).collect())
}

/// What [`generate`] may vary.
#[derive(Debug, Clone)]
pub struct GenerateConfig {
    /// The level.
    pub level: Level,
    /// The seed.
    pub seed: u64,
    /// The mesh set: `builtin` for basic levels, a folder (YCB) for typical ones.
    pub meshes: String,
    /// Objects per scene, inclusive range (fewer when they do not fit).
    pub objects: [usize; 2],
    /// The table.
    pub table: Table,
    /// Smallest top-view gap between independent objects (metres).
    pub gap_m: f64,
    /// Piles and settling.
    pub physics: PhysicsConfig,
    /// Masses the user gives (mesh name → kg), before the published ones and the density
    /// ([`crate::masses`]).
    pub masses: Masses,
    /// Meshes of the level's class left out (by name): the picking benchmark's other object
    /// half, or objects its premise check fails.
    pub exclude: Vec<String>,
}

impl GenerateConfig {
    /// The defaults of a level on a 0.5 × 0.4 m table: 5–8 independent objects 1 cm apart,
    /// 8–12 touching ones, or 10–15 in a pile.
    pub fn new(level: Level, seed: u64, meshes: &str) -> Self {
        let objects = match level.arrangement() {
            Arrangement::Independent => [5, 8],
            Arrangement::SingleLayer => [8, 12],
            Arrangement::MultiLayer => [10, 15],
        };
        Self {
            level,
            seed,
            meshes: meshes.into(),
            objects,
            table: Table::default(),
            gap_m: 0.01,
            physics: PhysicsConfig::default(),
            masses: Masses::default(),
            exclude: Vec::new(),
        }
    }
}

/// Hull vertices within this distance (m) count as touching.
pub const TOUCH_M: f64 = 1.5e-3;

/// The longest step (m) of a touching object's slide towards its neighbour.
const SLIDE_STEP_M: f64 = 1e-3;

/// How far (m) GJK's distance may be off and the slide still skip a query: far above its
/// error, far below a step.
const GAP_SLACK_M: f64 = 1e-6;

struct Candidate {
    pose: Pose,
    /// Top-view bounding-circle radius around the pose's translation (the centre of mass).
    radius: f64,
}

/// A seeded scene at the level's arrangement (see [`Arrangement`]):
/// - independent: each object in a stable, untilted pose (a resting facet by solid angle, a
///   random yaw), placed by rejection so that no two top-view bounding circles come closer
///   than the gap;
/// - single layer: the same poses, each new object slid along a random direction towards an
///   object already placed until their convex hulls are within [`TOUCH_M`], rejected if it
///   would overlap another or leave the table;
/// - multi layer: random orientations stacked in a column over a 7 cm disc, dropped and
///   settled with rapier ([`crate::physics`]); objects that roll off the table are left out.
///
/// Objects that do not fit after 200 tries are left out.
pub fn generate(cfg: &GenerateConfig) -> Result<SceneFile, SceneError> {
    let level = cfg.level;
    if level.typical() && cfg.meshes == "builtin" {
        return Err(SceneError::Level {
            level: level.number(),
            problem: "typical objects are the YCB meshes: pass --meshes ../shared/meshes/ycb (or run `make meshes`)".into(),
        });
    }
    let all = class_meshes(level, &cfg.meshes)?;
    let class: Vec<&Mesh> = all.iter().filter(|m| !cfg.exclude.contains(&m.name)).collect();
    if class.is_empty() {
        return Err(SceneError::Level {
            level: level.number(),
            problem: format!(
                "the mesh set {:?} has no mesh of this level's class{}",
                cfg.meshes,
                if cfg.exclude.is_empty() { "" } else { " that is not excluded" }
            ),
        });
    }
    let (picks, mut rng) = draw_picks(cfg, class.len());
    // Only the meshes drawn are prepared (a YCB folder holds large meshes).
    let mut models: Vec<Option<Prepared>> = class.iter().map(|_| None).collect();
    for &k in &picks {
        if models[k].is_none() {
            models[k] = Some(Prepared::new(class[k].clone())?);
        }
    }
    let model = |k: usize| {
        let p = models[k].as_ref().expect("built above");
        (&*p.model, &p.hull)
    };
    let shape = |k: usize| models[k].as_ref().expect("built above").collision_shape(&cfg.physics);
    Ok(arrange(cfg, &picks, &model, &shape, &mut rng))
}

/// A mesh prepared once for many scenes: its model (BVH, mass properties, resting facets)
/// and convex hull.
pub struct Prepared {
    /// The model.
    pub model: std::sync::Arc<MeshModel>,
    hull: ConvexPolyhedron,
    /// Its collision shapes by physics settings: a decomposition (V-HACD) takes a good part
    /// of a second, and a pile would redo it for every scene.
    shapes: std::sync::Mutex<Vec<(PhysicsConfig, SharedShape)>>,
}

impl Prepared {
    /// Prepares `mesh`.
    pub fn new(mesh: Mesh) -> Result<Self, SceneError> {
        Self::from_model(MeshModel::new(mesh)?.into())
    }

    /// A model already prepared, with its hull.
    pub fn from_model(model: std::sync::Arc<MeshModel>) -> Result<Self, SceneError> {
        let hull = ConvexPolyhedron::from_convex_hull(&model.hull_vertices).ok_or_else(|| {
            SceneError::File(suction_schema::FileError::format(
                model.mesh.name.clone(),
                "degenerate convex hull",
            ))
        })?;
        Ok(Self { model, hull, shapes: Default::default() })
    }

    /// Its collision shape under `cfg` ([`collision_shape`]), made once.
    pub fn collision_shape(&self, cfg: &PhysicsConfig) -> SharedShape {
        let mut shapes = self.shapes.lock().unwrap_or_else(|e| e.into_inner());
        if let Some((_, s)) = shapes.iter().find(|(c, _)| c == cfg) {
            return s.clone();
        }
        let s = collision_shape(&self.model, cfg);
        shapes.push((*cfg, s.clone()));
        s
    }
}

/// [`generate`] among meshes prepared once (`class`: the level's class, exclusions already
/// left out; `cfg.meshes` only names the set in the scene file): the same scene `generate`
/// makes from the same class, without loading or preparing a mesh.
pub fn generate_among(cfg: &GenerateConfig, class: &[&Prepared]) -> Result<SceneFile, SceneError> {
    if class.is_empty() {
        return Err(SceneError::Level {
            level: cfg.level.number(),
            problem: format!("the mesh set {:?} has no mesh of this level's class", cfg.meshes),
        });
    }
    let (picks, mut rng) = draw_picks(cfg, class.len());
    let model = |k: usize| (&*class[k].model, &class[k].hull);
    let shape = |k: usize| class[k].collision_shape(&cfg.physics);
    Ok(arrange(cfg, &picks, &model, &shape, &mut rng))
}

/// The scene's random stream and its first draws: how many objects, and which of the class's
/// `len` meshes each is.
fn draw_picks(cfg: &GenerateConfig, len: usize) -> (Vec<usize>, ChaCha8Rng) {
    let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed ^ 0x5CE4E);
    let n = rng.random_range(cfg.objects[0]..=cfg.objects[1].max(cfg.objects[0]));
    let picks = (0..n).map(|_| rng.random_range(0..len)).collect();
    (picks, rng)
}

fn arrange<'a>(
    cfg: &GenerateConfig,
    picks: &[usize],
    model: &dyn Fn(usize) -> (&'a MeshModel, &'a ConvexPolyhedron),
    shape: &dyn Fn(usize) -> SharedShape,
    rng: &mut ChaCha8Rng,
) -> SceneFile {
    let level = cfg.level;
    let placed: Vec<(usize, Pose)> = match level.arrangement() {
        Arrangement::Independent => place_apart(cfg, picks, model, rng),
        Arrangement::SingleLayer => place_touching(cfg, picks, model, rng),
        Arrangement::MultiLayer => drop_pile(cfg, picks, model, shape, rng),
    };
    let objects = placed
        .into_iter()
        .map(|(k, pose)| {
            let (m, _) = model(k);
            let (mass_kg, source) = cfg.masses.of(m);
            SceneObject {
                mesh: m.mesh.name.clone(),
                pose,
                mass_kg,
                mass_source: Some(source),
                sha256: m.mesh.sha256.clone(),
            }
        })
        .collect();
    SceneFile {
        format: SCENE_FORMAT.into(),
        level: level.number(),
        seed: cfg.seed,
        meshes: cfg.meshes.clone(),
        table: cfg.table,
        objects,
    }
}

fn stable_pose(model: &MeshModel, rng: &mut ChaCha8Rng) -> Candidate {
    let pose_cfg = SamplingConfig { tilt_max_deg: 0.0, ..Default::default() };
    let pose = model.sample_pose(&pose_cfg, rng);
    let radius =
        model.hull_vertices.iter().map(|v| pose.apply(*v).truncate().length()).fold(0.0, f64::max);
    Candidate { pose, radius }
}

fn moved(pose: Pose, xy: Vector) -> Pose {
    Pose::new(pose.rotation(), pose.translation() + xy)
}

fn on_table(cfg: &GenerateConfig, xy: Vector, radius: f64) -> bool {
    xy.x.abs() + radius <= cfg.table.size_m[0] / 2.0
        && xy.y.abs() + radius <= cfg.table.size_m[1] / 2.0
}

fn place_apart<'a>(
    cfg: &GenerateConfig,
    picks: &[usize],
    model: &dyn Fn(usize) -> (&'a MeshModel, &'a ConvexPolyhedron),
    rng: &mut ChaCha8Rng,
) -> Vec<(usize, Pose)> {
    let mut circles: Vec<(Vector, f64)> = Vec::new();
    let mut out = Vec::new();
    for &k in picks {
        let (m, _) = model(k);
        let c = stable_pose(m, rng);
        let half = [cfg.table.size_m[0] / 2.0 - c.radius, cfg.table.size_m[1] / 2.0 - c.radius];
        if half[0] <= 0.0 || half[1] <= 0.0 {
            continue;
        }
        for _ in 0..200 {
            let xy = Vector::new(
                rng.random_range(-half[0]..half[0]),
                rng.random_range(-half[1]..half[1]),
                0.0,
            );
            if circles.iter().all(|(p, r)| (*p - xy).length() >= r + c.radius + cfg.gap_m) {
                circles.push((xy, c.radius));
                out.push((k, moved(c.pose, xy)));
                break;
            }
        }
    }
    out
}

fn hull_distance(a: &ConvexPolyhedron, pa: &Pose, b: &ConvexPolyhedron, pb: &Pose) -> f64 {
    query::distance(&pa.to_parry(), a, &pb.to_parry(), b).map_or(0.0, |d| d.distance)
}

fn place_touching<'a>(
    cfg: &GenerateConfig,
    picks: &[usize],
    model: &dyn Fn(usize) -> (&'a MeshModel, &'a ConvexPolyhedron),
    rng: &mut ChaCha8Rng,
) -> Vec<(usize, Pose)> {
    let mut placed: Vec<(usize, Pose, f64)> = Vec::new();
    for &k in picks {
        let (m, h) = model(k);
        let c = stable_pose(m, rng);
        if placed.is_empty() {
            let xy = Vector::new(rng.random_range(-0.05..0.05), rng.random_range(-0.04..0.04), 0.0);
            if on_table(cfg, xy, c.radius) {
                placed.push((k, moved(c.pose, xy), c.radius));
            }
            continue;
        }
        'tries: for _ in 0..200 {
            let (ka, pa, ra) = placed[rng.random_range(0..placed.len())];
            let theta = rng.random_range(0.0..std::f64::consts::TAU);
            let dir = Vector::new(theta.cos(), theta.sin(), 0.0);
            let anchor = pa.translation() * Vector::new(1.0, 1.0, 0.0);
            let (_, ha) = model(ka);
            // Slide in from beyond contact, 1 mm at a time, until the hulls touch.
            let mut d = ra + c.radius + 0.01;
            // A lower bound on the gap at `d`: moving a hull by `s` changes the hulls' distance
            // by at most `s`, so while the bound keeps the step at its full millimetre the slide
            // takes it without a distance query (the same steps, fewer GJK runs).
            let mut known = f64::NEG_INFINITY;
            while d > 0.0 {
                if known - TOUCH_M / 2.0 >= SLIDE_STEP_M + GAP_SLACK_M {
                    d -= SLIDE_STEP_M;
                    known -= SLIDE_STEP_M;
                    continue;
                }
                let xy = anchor + dir * d;
                let pose = moved(c.pose, xy);
                let gap = hull_distance(h, &pose, ha, &pa);
                if gap <= TOUCH_M {
                    if gap <= 0.0 || !on_table(cfg, xy, c.radius) {
                        continue 'tries;
                    }
                    let clear = placed
                        .iter()
                        .all(|(kb, pb, _)| hull_distance(h, &pose, model(*kb).1, pb) > 0.0);
                    if clear {
                        placed.push((k, pose, c.radius));
                        break 'tries;
                    }
                    continue 'tries;
                }
                let step = (gap - TOUCH_M / 2.0).clamp(2e-4, SLIDE_STEP_M);
                d -= step;
                known = gap - step;
            }
        }
    }
    placed.into_iter().map(|(k, p, _)| (k, p)).collect()
}

fn drop_pile<'a>(
    cfg: &GenerateConfig,
    picks: &[usize],
    model: &dyn Fn(usize) -> (&'a MeshModel, &'a ConvexPolyhedron),
    shape: &dyn Fn(usize) -> SharedShape,
    rng: &mut ChaCha8Rng,
) -> Vec<(usize, Pose)> {
    let mut shapes = std::collections::HashMap::new();
    let mut spawn: Vec<(usize, Pose)> = Vec::new();
    let mut z = 0.0;
    for &k in picks {
        let (m, _) = model(k);
        let rotation: Quat = uniform_rotation(rng);
        let r =
            m.hull_vertices.iter().map(|v| (*v - m.center_of_mass).length()).fold(0.0, f64::max);
        z += r + 0.002;
        let (rho, phi) =
            (0.07 * rng.random::<f64>().sqrt(), rng.random_range(0.0..std::f64::consts::TAU));
        let com = Vector::new(rho * phi.cos(), rho * phi.sin(), z);
        spawn.push((k, Pose::new(rotation, com - rotation * m.center_of_mass)));
        z += r;
        shapes.entry(k).or_insert_with(|| shape(k));
    }
    let bodies: Vec<Body> = spawn
        .iter()
        .map(|(k, pose)| Body {
            shape: &shapes[k],
            pose: *pose,
            mass_kg: cfg.masses.of(model(*k).0).0,
        })
        .collect();
    let mut world = Physics::new(cfg.table, &bodies, &cfg.physics);
    world.settle();
    let off = world.off_table();
    spawn
        .iter()
        .enumerate()
        .filter(|(i, _)| !off.contains(i))
        .filter_map(|(i, (k, _))| world.pose(i).map(|p| (*k, p)))
        .collect()
}
