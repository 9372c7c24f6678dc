//! Scene examples: what the camera sees on the table, labelled on the true scene.
//!
//! The dataset's object source renders one object alone with the generator's orthographic
//! ray grid. This module makes examples the way the robot meets them, one scene at a time:
//!
//! 1. a seeded scene at a clutter level drawn from [`ScenesConfig::level_weights`], among the
//!    dataset's meshes prepared once ([`crate::generate_among`]; piles are settled there);
//! 2. rendered by a camera whose model, height, tilt, noise, dropouts and depth unit are drawn
//!    from [`CameraRanges`] ([`crate::render`]);
//! 3. candidates drawn and cropped by the planner's own code
//!    ([`suction_sensor::crop_candidates`], with the camera's pose as the extrinsics): a
//!    training patch is byte for byte the patch `suction plan` scores at that candidate;
//! 4. each candidate labelled on the **true** scene ([`crate::field::SceneField`]: every
//!    object and the table): the metric's seal test and QP at every rotation, and the lift of
//!    the object under the centre line at its mass ([`SceneExample::lift_share`],
//!    [`SceneExample::lifted_fraction`]), and whether the cup's push tips it
//!    ([`SceneExample::tips`]: [`crate::support`] on the contacts the scene's physics finds
//!    where the objects lie).
//!
//! A candidate whose centre line meets the table on the true scene (cropped at an object's
//! edge from a noisy cloud) lifts nothing; it is labelled as unsealed (`F_N`, share 0) and
//! belongs to no object.
//!
//! Every draw derives from the scene's seed ([`scene_seed`]), so a scene's examples are a pure
//! function of (dataset seed, scene index): the thread count and resumes do not change them.

use crate::field::{Hit, SceneField, TrueObject};
use crate::{Camera, GenerateConfig, Level, Prepared, RenderConfig, SceneError, render};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use std::sync::Arc;
use suction_grasp::hold::{LIFT_SHARE_CAP, SealLimits, lift_load};
use suction_grasp::math::{Vec2, Vector};
use suction_grasp::{MeshModel, MetricConfig, Pose, Radius, evaluate};
use suction_sensor::{CropConfig, Intrinsics, SensorError, crop_candidates};

/// A camera model the ranges may draw.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum CameraModel {
    /// [`Intrinsics::KINECT_V2`] (the picking benchmark's camera).
    KinectV2,
    /// [`Intrinsics::REALSENSE_D435`].
    RealsenseD435,
}

impl CameraModel {
    /// Its intrinsics.
    pub fn intrinsics(self) -> Intrinsics {
        match self {
            Self::KinectV2 => Intrinsics::KINECT_V2,
            Self::RealsenseD435 => Intrinsics::REALSENSE_D435,
        }
    }

    /// The name in configs and rows.
    pub fn name(self) -> &'static str {
        match self {
            Self::KinectV2 => "kinect-v2",
            Self::RealsenseD435 => "realsense-d435",
        }
    }
}

/// The ranges a scene's camera is drawn from (uniformly; each range inclusive, `[a, a]` for a
/// fixed value). The defaults cover the picking benchmark's camera (a Kinect v2 1 m overhead,
/// 1.5 mm noise at 1 m, dropouts from 70° to 85°, whole millimetres), a Kinect-v2-like and a
/// RealSense-D435-like one (whose noise at 1 m is several millimetres).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CameraRanges {
    /// The models, one drawn per scene with equal odds.
    pub models: Vec<CameraModel>,
    /// Height of the camera above the table (m).
    pub height_m: [f64; 2],
    /// Angle of the optical axis from the vertical (degrees); it meets the table's centre.
    pub tilt_deg: [f64; 2],
    /// Depth noise standard deviation at 1 m (mm), growing with the square of the depth.
    pub noise_mm_at_1m: [f64; 2],
    /// Angle between ray and normal where dropouts start (degrees).
    pub dropout_start_deg: [f64; 2],
    /// Angle where every reading is lost (degrees).
    pub dropout_full_deg: [f64; 2],
    /// Depth unit (whole millimetres).
    pub depth_step_mm: [u16; 2],
}

impl Default for CameraRanges {
    fn default() -> Self {
        Self {
            models: vec![CameraModel::KinectV2, CameraModel::RealsenseD435],
            height_m: [0.8, 1.2],
            tilt_deg: [0.0, 20.0],
            noise_mm_at_1m: [1.0, 5.0],
            dropout_start_deg: [60.0, 75.0],
            dropout_full_deg: [80.0, 88.0],
            depth_step_mm: [1, 1],
        }
    }
}

/// What the scene source draws and how it labels.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ScenesConfig {
    /// Relative weight of clutter levels 1–6 in the mix.
    pub level_weights: [f64; 6],
    /// Examples taken from each scene (the planner's valid candidates, in its order; a scene
    /// with fewer is followed by another until this many are made).
    pub examples_per_scene: usize,
    /// Camera views of each scene (each its own camera draw, render and candidates), taken in
    /// order until the scene's examples are made: one scene's generation (a pile's physics
    /// takes about a second) serves several views.
    pub views_per_scene: u32,
    /// The camera.
    pub camera: CameraRanges,
    /// The planner's settings candidates are drawn and cropped with (its defaults: voxels,
    /// clusters, the re-centring on the surface; `radius_mm` is the cup's; `candidates` and
    /// `seed` are set per view).
    pub crop: CropConfig,
    /// Upward acceleration of the lift the labels load the cup with (m/s²): the picking
    /// benchmark's full speed.
    pub lift_accel_m_s2: f64,
    /// How far inside the object's support polygon the resultant of its weight and the
    /// cup's push must fall for it not to tip (m; [`crate::support`]): the picking
    /// benchmark's `support_margin_m`.
    pub support_margin_m: f64,
    /// A robot's positioning error the `robust_*` labels average over (mm; 0: off, the
    /// columns NaN). Each candidate is then labelled again at [`ROBUST_OFFSETS`] points
    /// this far from its centre, on the diagonals (a ring at `√2 σ` has the second moment
    /// of a Gaussian error of `σ` per axis); `robust_quality` and `robust_sealed_fraction`
    /// are the means over the centre and them. A ridge that seals only within a millimetre
    /// of its crest gets the label a robot that misses by a millimetre meets. Costs
    /// `ROBUST_OFFSETS` more labels per candidate.
    #[serde(skip_serializing_if = "is_zero")]
    pub robust_offset_mm: f64,
}

/// Points around each candidate the `robust_*` labels add ([`ScenesConfig::robust_offset_mm`]).
pub const ROBUST_OFFSETS: usize = 4;

fn is_zero(v: &f64) -> bool {
    *v == 0.0
}

impl Default for ScenesConfig {
    fn default() -> Self {
        Self {
            level_weights: [1.0; 6],
            examples_per_scene: 1000,
            views_per_scene: 4,
            camera: CameraRanges::default(),
            crop: CropConfig::default(),
            lift_accel_m_s2: 10.0,
            support_margin_m: crate::support::SUPPORT_MARGIN_M,
            robust_offset_mm: 0.0,
        }
    }
}

impl ScenesConfig {
    /// The first setting out of range, as `(name, problem)`.
    pub fn problem(&self) -> Option<(&'static str, String)> {
        let range = |r: [f64; 2], lo: f64, hi: f64| r[0] <= r[1] && r[0] >= lo && r[1] <= hi;
        let c = &self.camera;
        if self.level_weights.iter().any(|w| !(w.is_finite() && *w >= 0.0))
            || self.level_weights.iter().sum::<f64>() <= 0.0
        {
            return Some(("level_weights", "non-negative, not all zero".into()));
        }
        if self.views_per_scene == 0 {
            return Some(("views_per_scene", "at least 1".into()));
        }
        if self.examples_per_scene == 0 {
            return Some(("examples_per_scene", "at least 1".into()));
        }
        if c.models.is_empty() {
            return Some(("camera.models", "at least one camera model".into()));
        }
        let checks = [
            ("camera.height_m", range(c.height_m, 0.3, 3.0), "within [0.3, 3] m, low ≤ high"),
            ("camera.tilt_deg", range(c.tilt_deg, 0.0, 45.0), "within [0, 45]°, low ≤ high"),
            ("camera.noise_mm_at_1m", range(c.noise_mm_at_1m, 0.0, 50.0), "within [0, 50] mm"),
            (
                "camera.dropout_start_deg",
                range(c.dropout_start_deg, 0.0, 90.0),
                "within [0, 90]°, low ≤ high",
            ),
            (
                "camera.dropout_full_deg",
                range(c.dropout_full_deg, c.dropout_start_deg[1] + 1e-9, 90.0),
                "within (dropout_start_deg's high, 90]°",
            ),
            (
                "camera.depth_step_mm",
                c.depth_step_mm[0] >= 1 && c.depth_step_mm[0] <= c.depth_step_mm[1],
                "whole millimetres, at least 1, low ≤ high",
            ),
            (
                "lift_accel_m_s2",
                self.lift_accel_m_s2.is_finite() && self.lift_accel_m_s2 >= 0.0,
                "non-negative",
            ),
            (
                "support_margin_m",
                self.support_margin_m.is_finite() && self.support_margin_m.abs() <= 0.05,
                "within [-0.05, 0.05] m",
            ),
            (
                "robust_offset_mm",
                (0.0..=10.0).contains(&self.robust_offset_mm),
                "within [0, 10] mm (0: off)",
            ),
        ];
        checks.into_iter().find(|(_, ok, _)| !ok).map(|(name, _, p)| (name, p.to_string()))
    }
}

/// The camera a scene was rendered with.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CameraDraw {
    /// Its model.
    pub model: CameraModel,
    /// Height above the table (m).
    pub height_m: f64,
    /// Tilt of the optical axis (degrees).
    pub tilt_deg: f64,
    /// Azimuth it looks from (degrees from world x).
    pub azimuth_deg: f64,
    /// The sensor settings (noise, dropouts, depth unit, seed).
    pub render: RenderConfig,
}

impl CameraDraw {
    /// The camera.
    pub fn camera(&self) -> Camera {
        Camera::looking_at_centre(
            self.model.intrinsics(),
            self.height_m,
            self.tilt_deg.to_radians(),
            self.azimuth_deg.to_radians(),
        )
    }
}

/// One example of the scene source.
#[derive(Debug, Clone)]
pub struct SceneExample {
    /// The seed of the scene it came from (top bit set: never a picking benchmark's seed).
    pub scene_seed: u64,
    /// The scene's clutter level (1–6).
    pub level: u8,
    /// The camera.
    pub camera: CameraDraw,
    /// The object under the true centre line (index into the scene's objects), `None` on
    /// the table.
    pub object: Option<u32>,
    /// Its mesh (index into the prepared meshes given), when on an object.
    pub mesh: Option<u32>,
    /// Its pose, when on an object (identity otherwise).
    pub object_pose: Pose,
    /// Its mass (kg; 0 on the table).
    pub object_mass_kg: f64,
    /// The grasp centre on the true surface (world frame, m).
    pub center: [f64; 3],
    /// The centre the planner cropped the patch at (world frame, m): on the noisy cloud.
    pub candidate: [f64; 3],
    /// The patch, as the planner crops it.
    pub patch: Vec<f32>,
    /// The metric's label on the true scene (N).
    pub quality: f64,
    /// Per rotation (N).
    pub quality_per_rotation: Vec<f64>,
    /// Share of rotations that seal.
    pub sealed_fraction: f64,
    /// Share of rotations that seal and whose QP is feasible.
    pub feasible_fraction: f64,
    /// The object's centre of mass relative to the grasp centre, in the cup's frame (world
    /// axes: the cup is vertical), m.
    pub com_cup: [f64; 3],
    /// The lift's load (mass × (g + lift acceleration) at the centre of mass) over what the
    /// cup holds at the label's quality on the sealed rings' mean normal
    /// ([`SealLimits::share`]): at most 1 lifts; [`LIFT_SHARE_CAP`] without a seal.
    pub lift_share: f64,
    /// Share of rotations that seal and hold that load at their own quality and ring.
    pub lifted_fraction: f64,
    /// How far inside the object's support polygon the resultant of its weight and the cup's
    /// approach force at the candidate falls (mm; [`crate::support::support_inside`]):
    /// negative outside, minus infinity when nothing holds it from below, NaN on the table.
    pub support_mm: f64,
    /// Whether that push tips the object before the seal forms (`support_mm` short of
    /// [`ScenesConfig::support_margin_m`]): the grasp fails whatever its quality.
    pub tips: bool,
    /// `quality` averaged over the centre and [`ROBUST_OFFSETS`] points
    /// [`ScenesConfig::robust_offset_mm`] away (N; NaN when that is 0).
    pub robust_quality: f64,
    /// `sealed_fraction` averaged over the same points (NaN when off).
    pub robust_sealed_fraction: f64,
}

/// Seed of scene `index` of a dataset with seed `dataset_seed` (its `attempt`-th draw, when
/// earlier ones gave fewer examples than asked). The top bit is set; the picking benchmark's
/// scene seeds (seed × 1,000,003 ^ level ≪ 40 ^ episode) never have it for seeds below 2⁴³,
/// so training scenes are never benchmark scenes.
pub fn scene_seed(dataset_seed: u64, index: u64, attempt: u64) -> u64 {
    let mut rng = ChaCha8Rng::seed_from_u64(dataset_seed ^ 0x0005_CE7E_0000_0000);
    rng.set_stream(index.wrapping_mul(64).wrapping_add(attempt));
    rng.random::<u64>() | (1 << 63)
}

/// A generated scene: its level, objects and their meshes.
struct TrueScene {
    seed: u64,
    level: u8,
    loaded: crate::LoadedScene,
    mesh_of: Vec<usize>,
    /// Per object, its support polygon: the hull of where it is held from below
    /// ([`crate::physics::Physics::support_points`]).
    support: Vec<Vec<Vec2>>,
}

/// One view of a scene as the source sees it before labelling.
pub struct SceneView {
    /// Its seed.
    pub seed: u64,
    /// Its clutter level.
    pub level: u8,
    /// The camera drawn for it.
    pub camera: CameraDraw,
    /// The true scene.
    pub loaded: crate::LoadedScene,
    /// Each object's mesh (index into the source's meshes).
    pub mesh_of: Vec<usize>,
    /// Each object's support polygon (top view, world xy; [`crate::support`]).
    pub support: Vec<Vec<Vec2>>,
    /// The camera's view.
    pub rendered: crate::Rendered,
    /// The settings the candidates were cropped with (`suction plan` with a config whose
    /// `crop()` is this, on `rendered.cloud` and the camera's pose, crops the same patches).
    pub crop: CropConfig,
    /// The planner's candidates and patches.
    pub cropped: suction_sensor::Cropped,
}

/// The dataset's meshes prepared once, grouped by the levels' classes.
pub struct SceneSource {
    meshes: Vec<Prepared>,
    /// Per level 1–6, the indices (into `meshes`) of its class.
    classes: [Vec<usize>; 6],
    names: String,
    cfg: ScenesConfig,
    metric: MetricConfig,
    radius: Radius,
}

impl SceneSource {
    /// A source over `meshes` (the dataset's, in its order; `set` names them in scene
    /// records), with the labels' `metric` and the cup `radius`. Levels whose class has no
    /// mesh get weight 0; an error when no weighted level has one.
    pub fn new(
        meshes: Vec<Arc<MeshModel>>,
        set: &str,
        cfg: ScenesConfig,
        metric: MetricConfig,
        radius: Radius,
    ) -> Result<Self, SceneError> {
        if let Some((name, problem)) = cfg.problem() {
            return Err(SceneError::Source(format!("scenes.{name}: {problem}")));
        }
        let has_paper = meshes.iter().any(|m| suction_mesh::ycb::is_paper_object(&m.mesh.name));
        let classes = std::array::from_fn(|l| {
            let level = Level::from_number(l as u8 + 1).expect("1–6");
            (0..meshes.len())
                .filter(|&k| crate::in_class(level, &meshes[k].mesh, has_paper))
                .collect::<Vec<_>>()
        });
        let prepared =
            meshes.into_iter().map(Prepared::from_model).collect::<Result<Vec<_>, _>>()?;
        let usable = |l: usize, c: &[Vec<usize>; 6]| cfg.level_weights[l] > 0.0 && !c[l].is_empty();
        if !(0..6).any(|l| usable(l, &classes)) {
            return Err(SceneError::Source(format!(
                "no level with a weight has a mesh of its class in {set:?}"
            )));
        }
        Ok(Self { meshes: prepared, classes, names: set.into(), cfg, metric, radius })
    }

    /// The source over the built-in procedural meshes
    /// ([`suction_mesh::procedural::builtin_set`]; each level's class by
    /// [`crate::in_class`]: the basic levels leave out the bumpy and dented variants).
    pub fn builtin(
        cfg: ScenesConfig,
        metric: MetricConfig,
        radius: Radius,
    ) -> Result<Self, SceneError> {
        let meshes = suction_mesh::procedural::builtin_set()
            .into_iter()
            .map(|m| MeshModel::new(m).map(Arc::new))
            .collect::<Result<Vec<_>, _>>()?;
        Self::new(meshes, "builtin", cfg, metric, radius)
    }

    /// The config.
    pub fn config(&self) -> &ScenesConfig {
        &self.cfg
    }

    fn level_of(&self, rng: &mut ChaCha8Rng) -> u8 {
        let w: Vec<f64> = (0..6)
            .map(|l| if self.classes[l].is_empty() { 0.0 } else { self.cfg.level_weights[l] })
            .collect();
        let mut x = rng.random::<f64>() * w.iter().sum::<f64>();
        for (l, &wl) in w.iter().enumerate() {
            if x < wl {
                return l as u8 + 1;
            }
            x -= wl;
        }
        (w.iter().rposition(|&wl| wl > 0.0).expect("a level has weight") + 1) as u8
    }

    fn camera_of(&self, rng: &mut ChaCha8Rng, seed: u64) -> CameraDraw {
        let c = &self.cfg.camera;
        let mut uniform =
            |r: [f64; 2]| if r[1] > r[0] { rng.random_range(r[0]..=r[1]) } else { r[0] };
        let (height_m, tilt_deg, noise, start, full) = (
            uniform(c.height_m),
            uniform(c.tilt_deg),
            uniform(c.noise_mm_at_1m),
            uniform(c.dropout_start_deg),
            uniform(c.dropout_full_deg),
        );
        let azimuth_deg = rng.random_range(0.0..360.0);
        let model = c.models[rng.random_range(0..c.models.len())];
        let step = rng.random_range(c.depth_step_mm[0]..=c.depth_step_mm[1]);
        CameraDraw {
            model,
            height_m,
            tilt_deg,
            azimuth_deg,
            render: RenderConfig {
                noise_mm_at_1m: noise,
                dropout_start_deg: start,
                dropout_full_deg: full.max(start + 1e-6),
                seed: seed ^ 0xCA3E_AA00,
                depth_step_mm: step,
            },
        }
    }

    /// The [`ScenesConfig::examples_per_scene`] examples of scene `index` (see the module
    /// docs), in the planner's order.
    pub fn scene(&self, dataset_seed: u64, index: u64) -> Result<Vec<SceneExample>, SceneError> {
        let want = self.cfg.examples_per_scene;
        let mut out = Vec::with_capacity(want);
        for attempt in 0..64 {
            let seed = scene_seed(dataset_seed, index, attempt);
            let true_scene = self.true_scene(seed)?;
            for v in 0..self.cfg.views_per_scene {
                if let Some(view) = self.view_of(&true_scene, v, want - out.len())? {
                    self.label_view(&view, &mut out);
                }
                if out.len() == want {
                    return Ok(out);
                }
            }
        }
        Err(SceneError::Source(format!(
            "scene {index}: 64 scenes in a row gave fewer than {want} candidates in all (meshes too small for the cup?)"
        )))
    }

    /// The scene with seed `seed`: its level and the objects on the table.
    fn true_scene(&self, seed: u64) -> Result<TrueScene, SceneError> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let level = self.level_of(&mut rng);
        let lv = Level::from_number(level).expect("1–6");
        let scene_cfg = GenerateConfig::new(lv, seed, &self.names);
        let class_idx = &self.classes[level as usize - 1];
        let class: Vec<&Prepared> = class_idx.iter().map(|&k| &self.meshes[k]).collect();
        let scene = crate::generate_among(&scene_cfg, &class)?;
        let mesh_of: Vec<usize> = scene
            .objects
            .iter()
            .map(|o| {
                class_idx
                    .iter()
                    .copied()
                    .find(|&k| self.meshes[k].model.mesh.name == o.mesh)
                    .expect("a scene names meshes of its class")
            })
            .collect();
        let loaded = crate::LoadedScene {
            table: scene.table,
            objects: scene
                .objects
                .iter()
                .zip(&mesh_of)
                .map(|(o, &k)| crate::PlacedObject {
                    model: self.meshes[k].model.clone(),
                    pose: o.pose,
                    mass_kg: o.mass_kg,
                })
                .collect(),
        };
        // The objects where they lie, stepped once: the contacts say what holds each one up.
        let shapes: Vec<_> =
            mesh_of.iter().map(|&k| self.meshes[k].collision_shape(&scene_cfg.physics)).collect();
        let bodies: Vec<crate::physics::Body> = loaded
            .objects
            .iter()
            .zip(&shapes)
            .map(|(o, shape)| crate::physics::Body { shape, pose: o.pose, mass_kg: o.mass_kg })
            .collect();
        let mut physics = crate::physics::Physics::new(loaded.table, &bodies, &scene_cfg.physics);
        physics.find_contacts();
        let support = (0..loaded.objects.len())
            .map(|k| crate::support::convex_hull_2d(&physics.support_points(k)))
            .collect();
        Ok(TrueScene { seed, level, loaded, mesh_of, support })
    }

    /// View `v` of the scene with seed `seed`, rendered, with up to `want` of the planner's
    /// candidates cropped; `None` when the view holds nothing to grasp.
    pub fn view(&self, seed: u64, v: u32, want: usize) -> Result<Option<SceneView>, SceneError> {
        self.view_of(&self.true_scene(seed)?, v, want)
    }

    fn view_of(&self, s: &TrueScene, v: u32, want: usize) -> Result<Option<SceneView>, SceneError> {
        if s.loaded.objects.is_empty() {
            return Ok(None);
        }
        let view_seed = s.seed ^ (u64::from(v) + 1).wrapping_mul(0x9E37_79B9_7F4A_7C15);
        let camera = self.camera_of(&mut ChaCha8Rng::seed_from_u64(view_seed), view_seed);
        let cam = camera.camera();
        let rendered = render(&s.loaded, &cam, &camera.render)?;
        let crop = CropConfig {
            seed: view_seed,
            candidates: want,
            radius_mm: self.radius.mm(),
            ..self.cfg.crop.clone()
        };
        let cropped = match crop_candidates(&rendered.cloud, Some(&cam.pose), 0, &crop) {
            Ok(c) => c,
            // Every object hidden or dropped out: nothing to grasp in this view.
            Err(SensorError::NoObjects { .. } | SensorError::EmptyCloud { .. }) => return Ok(None),
            Err(e) => return Err(e.into()),
        };
        Ok(Some(SceneView {
            seed: s.seed,
            level: s.level,
            camera,
            loaded: crate::LoadedScene {
                table: s.loaded.table,
                objects: s
                    .loaded
                    .objects
                    .iter()
                    .map(|o| crate::PlacedObject {
                        model: o.model.clone(),
                        pose: o.pose,
                        mass_kg: o.mass_kg,
                    })
                    .collect(),
            },
            mesh_of: s.mesh_of.clone(),
            support: s.support.clone(),
            rendered,
            crop,
            cropped,
        }))
    }

    /// Appends the examples of view `v` of the scene with seed `seed` (up to `want`).
    pub fn examples_of(
        &self,
        seed: u64,
        v: u32,
        want: usize,
        out: &mut Vec<SceneExample>,
    ) -> Result<(), SceneError> {
        if let Some(view) = self.view(seed, v, want)? {
            self.label_view(&view, out);
        }
        Ok(())
    }

    /// Labels every candidate of `v` on its true scene.
    fn label_view(&self, v: &SceneView, out: &mut Vec<SceneExample>) {
        use rayon::prelude::*;
        use suction_grasp::patch::PATCH_LEN;
        let objects: Vec<TrueObject> = v
            .loaded
            .objects
            .iter()
            .enumerate()
            .map(|(k, o)| TrueObject::new(k, &o.model, o.pose, o.mass_kg))
            .collect();
        let field = SceneField { objects, table: v.loaded.table };
        let made: Vec<SceneExample> = v
            .cropped
            .candidates
            .par_iter()
            .enumerate()
            .map(|(i, c)| {
                let at = c.position;
                let l = label(
                    &field,
                    Vec2::new(at.x, at.y),
                    self.radius,
                    &self.metric,
                    self.cfg.lift_accel_m_s2,
                );
                let object = l.object.map(|k| &v.loaded.objects[k]);
                let support_mm = match l.object.and_then(|k| field.object(k)) {
                    Some(o) => {
                        let xy = Vec2::new(at.x, at.y);
                        let f = self.metric.approach_force_n;
                        1000.0 * crate::support::support_inside(o, &v.support[o.index], xy, f)
                    }
                    None => f64::NAN,
                };
                let (robust_quality, robust_sealed_fraction) =
                    self.robust(&field, Vec2::new(at.x, at.y), &l);
                SceneExample {
                    scene_seed: v.seed,
                    level: v.level,
                    camera: v.camera,
                    object: l.object.map(|k| k as u32),
                    mesh: l.object.map(|k| v.mesh_of[k] as u32),
                    object_pose: object.map_or(Pose::IDENTITY, |o| o.pose),
                    object_mass_kg: l.mass_kg,
                    center: l.center,
                    candidate: at.to_array(),
                    patch: v.cropped.patches[i * PATCH_LEN..(i + 1) * PATCH_LEN].to_vec(),
                    quality: l.quality,
                    quality_per_rotation: l.quality_per_rotation,
                    sealed_fraction: l.sealed_fraction,
                    feasible_fraction: l.feasible_fraction,
                    com_cup: l.com_cup,
                    lift_share: l.lift_share,
                    lifted_fraction: l.lifted_fraction,
                    support_mm,
                    tips: support_mm < 1000.0 * self.cfg.support_margin_m,
                    robust_quality,
                    robust_sealed_fraction,
                }
            })
            .collect();
        out.extend(made);
    }

    /// The `robust_*` labels of the candidate at `xy` whose own label is `centre`
    /// ([`robust_label`]); NaN when [`ScenesConfig::robust_offset_mm`] is 0.
    fn robust(&self, field: &SceneField<'_>, xy: Vec2, centre: &Label) -> (f64, f64) {
        let d = self.cfg.robust_offset_mm / 1000.0;
        if d <= 0.0 {
            return (f64::NAN, f64::NAN);
        }
        robust_label(field, xy, centre, d, self.radius, &self.metric, self.cfg.lift_accel_m_s2)
    }
}

/// The means of `quality` and `sealed_fraction` over the grasp at `xy` (whose [`label`] is
/// `centre`) and the [`ROBUST_OFFSETS`] grasps `offset_m` from it on the diagonals: the
/// label a robot meets that misses `xy` by about that much
/// ([`ScenesConfig::robust_offset_mm`]).
pub fn robust_label(
    field: &SceneField<'_>,
    xy: Vec2,
    centre: &Label,
    offset_m: f64,
    radius: Radius,
    metric: &MetricConfig,
    lift_accel: f64,
) -> (f64, f64) {
    let (mut q, mut s) = (centre.quality, centre.sealed_fraction);
    for k in 0..ROBUST_OFFSETS {
        let a =
            std::f64::consts::FRAC_PI_4 + k as f64 * std::f64::consts::TAU / ROBUST_OFFSETS as f64;
        let l =
            label(field, xy + offset_m * Vec2::new(a.cos(), a.sin()), radius, metric, lift_accel);
        q += l.quality;
        s += l.sealed_fraction;
    }
    let n = (ROBUST_OFFSETS + 1) as f64;
    (q / n, s / n)
}

/// A grasp's label on the true scene ([`label`]).
#[derive(Debug, Clone, PartialEq)]
pub struct Label {
    /// The object under the true centre line (its scene index), `None` on the table.
    pub object: Option<usize>,
    /// The grasp centre on the true surface (world frame, m).
    pub center: [f64; 3],
    /// The metric's label (N): `F_N` on the table.
    pub quality: f64,
    /// Per rotation (N).
    pub quality_per_rotation: Vec<f64>,
    /// Share of rotations that seal.
    pub sealed_fraction: f64,
    /// Share of rotations that seal and whose QP is feasible.
    pub feasible_fraction: f64,
    /// The object's mass (kg; 0 on the table).
    pub mass_kg: f64,
    /// See [`SceneExample::com_cup`].
    pub com_cup: [f64; 3],
    /// See [`SceneExample::lift_share`].
    pub lift_share: f64,
    /// See [`SceneExample::lifted_fraction`].
    pub lifted_fraction: f64,
}

/// The label of the grasp at `xy` on the true scene `field`: the metric (seal test and QP
/// at every rotation, neighbours and table included) with cup `radius`, and the lift of the
/// object under the centre line at its mass, accelerating at `lift_accel` (m/s²).
pub fn label(
    field: &SceneField<'_>,
    xy: Vec2,
    radius: Radius,
    metric: &MetricConfig,
    lift_accel: f64,
) -> Label {
    let f_n = metric.normal_force();
    let m = metric.rotations as usize;
    let hit = field.probe_hit(xy.x, xy.y);
    let base = Label {
        object: None,
        center: [xy.x, xy.y, hit.map_or(0.0, |(h, _)| h.height)],
        quality: f_n,
        quality_per_rotation: vec![f_n; m],
        sealed_fraction: 0.0,
        feasible_fraction: 0.0,
        mass_kg: 0.0,
        com_cup: [0.0; 3],
        lift_share: 0.0,
        lifted_fraction: 0.0,
    };
    let Some((_, Hit::Object(k))) = hit else { return base };
    let (Some(o), Some(e)) = (field.object(k), evaluate(field, xy, radius, metric)) else {
        return base;
    };
    let centre = Vector::from_array(e.center.0);
    let com = o.center_of_mass();
    let load = lift_load(o.mass_kg, com, centre, lift_accel);
    let limits = SealLimits::of(metric, radius);
    let ring_normal = |r: &suction_grasp::seal::Ring| {
        r.normals.iter().map(|v| Vector::from_array(*v)).sum::<Vector>().normalize()
    };
    let sealed: Vec<Vector> =
        e.rotations.iter().filter_map(|r| r.ring.as_ref()).map(ring_normal).collect();
    let lift_share = if sealed.is_empty() {
        LIFT_SHARE_CAP
    } else {
        let n = sealed.iter().copied().sum::<Vector>().normalize();
        limits.share(&load, n, e.quality)
    };
    let holds = |r: &suction_grasp::grasp::RotationOutcome| {
        r.ring
            .as_ref()
            .is_some_and(|ring| limits.check(&load, ring_normal(ring), r.quality).is_ok())
    };
    let lifted = e.rotations.iter().filter(|r| holds(r)).count();
    Label {
        object: Some(k),
        center: e.center.0,
        quality: e.quality,
        quality_per_rotation: e.rotations.iter().map(|r| r.quality).collect(),
        sealed_fraction: e.sealed_fraction,
        feasible_fraction: e.feasible_fraction,
        mass_kg: o.mass_kg,
        com_cup: (com - centre).to_array(),
        lift_share,
        lifted_fraction: lifted as f64 / m as f64,
    }
}
