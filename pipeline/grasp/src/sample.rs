//! Drawing labelled examples (spec §2, §3, §6, §7).
//!
//! Examples come in pose groups: example `i` belongs to group `i / examples_per_pose`, whose
//! stream picks the mesh and the pose. The example's own stream then draws the cup radius,
//! the centre (rejected until its line hits), the keep decision for a grasp that seals in no
//! rotation, the noise level and the noise seed. Everything an example holds therefore
//! depends only on (seed, index), never on threads, batching or resumption.

use crate::config::{MetricConfig, PatchConfig, SamplingConfig};
use crate::grasp::{center_at, finish, scan_seals};
use crate::math::{GraspCenter, Pose, Radius, Vec2};
use crate::patch::{Patch, add_noise, render_clean};
use crate::raycast::{HeightField, SurfaceHit};
use crate::rng::{Domain, Streams};
use crate::scene::{MeshModel, RaycastBackend, Scene};
use rand::{Rng, RngExt};
use serde::{Deserialize, Serialize};
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Instant;
use suction_schema::InvalidConfig;

/// Everything that determines the examples of a dataset besides the meshes.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GeneratorConfig {
    /// Dataset seed.
    pub seed: u64,
    /// Label physics.
    pub metric: MetricConfig,
    /// Patch rendering.
    pub patch: PatchConfig,
    /// Example sampling.
    pub sampling: SamplingConfig,
}

impl GeneratorConfig {
    /// Checks every section; the message names the field.
    pub fn validate(&self) -> Result<(), InvalidConfig> {
        self.metric.validate()?;
        self.sampling.validate()?;
        if !(1..=16).contains(&self.patch.supersample) {
            return Err(InvalidConfig::new(
                "patch.supersample",
                format!("must be in 1..=16, got {}", self.patch.supersample),
            ));
        }
        Ok(())
    }
}

/// One labelled example, with everything needed to recompute it.
#[derive(Debug, Clone)]
pub struct GraspExample {
    /// Global example index.
    pub example_id: u64,
    /// Index of the mesh in the library.
    pub mesh_index: u32,
    /// The mesh's name.
    pub mesh: String,
    /// The mesh's content hash.
    pub mesh_sha256: String,
    /// The mesh's placement.
    pub pose: Pose,
    /// Grasp centre in the posed frame.
    pub center: GraspCenter,
    /// Cup radius.
    pub radius: Radius,
    /// Noise factor `σ` (fraction of the radius).
    pub noise_sigma: f64,
    /// Seed of the patch noise.
    pub noise_seed: u64,
    /// Sampling weight (1 / keep probability).
    pub weight: f64,
    /// The noisy observation.
    pub patch: Patch,
    /// The label (N, lower is better).
    pub quality: f64,
    /// `q_φ` per rotation (N).
    pub quality_per_rotation: Vec<f64>,
    /// Share of sealed rotations.
    pub sealed_fraction: f64,
    /// Share of feasible rotations.
    pub feasible_fraction: f64,
    /// Candidates drawn (centre draws included) before this one was kept.
    pub attempts: u32,
}

/// Why an example could not be drawn.
#[derive(Debug, thiserror::Error)]
pub enum SampleError {
    /// The config is invalid.
    #[error("invalid config: {0}")]
    Config(#[from] suction_schema::InvalidConfig),
    /// The library is empty.
    #[error("the mesh library is empty")]
    NoMeshes,
    /// No candidate was kept within `max_attempts` (a broken or tiny mesh).
    #[error(
        "example {example}: no grasp on mesh {mesh} was kept after {attempts} candidates \
         (is the mesh smaller than the cup, or broken?)"
    )]
    NothingKept {
        /// Example index.
        example: u64,
        /// Mesh name.
        mesh: String,
        /// Candidates tried.
        attempts: u32,
    },
}

/// Draws examples from a mesh library.
pub struct Generator {
    models: Vec<MeshModel>,
    cfg: GeneratorConfig,
    streams: Streams,
    backend: RaycastBackend,
}

impl Generator {
    /// A generator over prepared meshes (in library order).
    pub fn new(models: Vec<MeshModel>, cfg: GeneratorConfig) -> Result<Self, SampleError> {
        cfg.validate()?;
        if models.is_empty() {
            return Err(SampleError::NoMeshes);
        }
        let streams = Streams::new(cfg.seed);
        Ok(Self { models, cfg, streams, backend: RaycastBackend::Grid })
    }

    /// Uses another height-field backend (results agree; this is for checks and timing).
    pub fn with_backend(mut self, backend: RaycastBackend) -> Self {
        self.backend = backend;
        self
    }

    /// The config.
    pub fn config(&self) -> &GeneratorConfig {
        &self.cfg
    }

    /// The prepared meshes.
    pub fn models(&self) -> &[MeshModel] {
        &self.models
    }

    /// The pose group of an example.
    pub fn group_of(&self, example: u64) -> u64 {
        example / self.cfg.sampling.examples_per_pose as u64
    }

    /// The mesh index and pose of a group.
    pub fn group_pose(&self, group: u64) -> (usize, Pose) {
        let mut rng = self.streams.stream(Domain::Pose, group);
        let mesh = rng.random_range(0..self.models.len());
        (mesh, self.models[mesh].sample_pose(&self.cfg.sampling, &mut rng))
    }

    /// The scene of a group.
    pub fn scene(&self, group: u64) -> (usize, Scene<'_>) {
        let (mesh, pose) = self.group_pose(group);
        (mesh, Scene::new(&self.models[mesh], pose, self.backend))
    }

    /// Draws example `index`, which must belong to the group `scene` was built for.
    pub fn example(
        &self,
        mesh_index: usize,
        scene: &Scene<'_>,
        index: u64,
    ) -> Result<GraspExample, SampleError> {
        self.draw(mesh_index, scene, index, None)
    }

    /// [`Generator::example`], also reporting where the time went (for benchmarks).
    pub fn example_profiled(
        &self,
        mesh_index: usize,
        scene: &Scene<'_>,
        index: u64,
    ) -> Result<(GraspExample, Profile), SampleError> {
        let mut p = Profile::default();
        let e = self.draw(mesh_index, scene, index, Some(&mut p))?;
        Ok((e, p))
    }

    fn draw(
        &self,
        mesh_index: usize,
        scene: &Scene<'_>,
        index: u64,
        profile: Option<&mut Profile>,
    ) -> Result<GraspExample, SampleError> {
        let s = &self.cfg.sampling;
        let metric = &self.cfg.metric;
        let counted = Counted { inner: scene, probes: AtomicU64::new(0) };
        let field: &dyn HeightField = if profile.is_some() { &counted } else { scene };
        let clock = |on: bool| on.then(Instant::now);
        let mut rng = self.streams.stream(Domain::Example, index);
        let [x0, y0, x1, y1] = scene.top_bounds;
        let mut attempts = 0u32;
        let t_seal = clock(profile.is_some());
        let (scan, weight) = loop {
            let radius = Radius::from_mm(uniform(&mut rng, s.radius_mm));
            let center = loop {
                attempts += 1;
                if attempts > s.max_attempts {
                    return Err(SampleError::NothingKept {
                        example: index,
                        mesh: scene.model.mesh.name.clone(),
                        attempts: s.max_attempts,
                    });
                }
                let xy = Vec2::new(uniform(&mut rng, [x0, x1]), uniform(&mut rng, [y0, y1]));
                if let Some(c) = center_at(field, xy) {
                    break c;
                }
            };
            let scan = scan_seals(field, center, radius, metric);
            if scan.sealed() > 0 {
                break (scan, 1.0);
            }
            if rng.random::<f64>() < s.unsealed_keep {
                break (scan, 1.0 / s.unsealed_keep);
            }
        };
        let seal_probes = counted.probes.load(Ordering::Relaxed);
        let t_qp = clock(profile.is_some());
        let noise_sigma = uniform(&mut rng, s.noise_sigma);
        let noise_seed = rng.next_u64();
        let (center, radius) = (scan.center, scan.radius);
        let eval = finish(scan, metric);
        let t_patch = clock(profile.is_some());
        let clean =
            render_clean(field, center.xy(), center.0[2], radius.m(), self.cfg.patch.supersample);
        let t_noise = clock(profile.is_some());
        let patch = add_noise(&clean, noise_sigma, radius.mm(), noise_seed);
        if let (Some(p), Some(t0), Some(t1), Some(t2), Some(t3)) =
            (profile, t_seal, t_qp, t_patch, t_noise)
        {
            p.seal = t1 - t0;
            p.qp = t2 - t1;
            p.render = t3 - t2;
            p.noise = t3.elapsed();
            p.seal_probes = seal_probes;
            p.patch_probes = counted.probes.load(Ordering::Relaxed) - seal_probes;
            p.qps = eval.rotations.iter().filter(|r| r.qp.is_some()).count() as u64;
        }
        let model = &self.models[mesh_index];
        Ok(GraspExample {
            example_id: index,
            mesh_index: mesh_index as u32,
            mesh: model.mesh.name.clone(),
            mesh_sha256: model.mesh.sha256.clone(),
            pose: scene.pose,
            center,
            radius,
            noise_sigma,
            noise_seed,
            weight,
            patch,
            quality: eval.quality,
            quality_per_rotation: eval.rotations.iter().map(|r| r.quality).collect(),
            sealed_fraction: eval.sealed_fraction,
            feasible_fraction: eval.feasible_fraction,
            attempts,
        })
    }

    /// Draws the examples `range` in order, building each pose group's scene once.
    pub fn generate(&self, range: std::ops::Range<u64>) -> Result<Vec<GraspExample>, SampleError> {
        let mut out = Vec::with_capacity((range.end - range.start) as usize);
        let mut i = range.start;
        while i < range.end {
            let group = self.group_of(i);
            let group_end =
                ((group + 1) * self.cfg.sampling.examples_per_pose as u64).min(range.end);
            let (mesh, scene) = self.scene(group);
            for k in i..group_end {
                out.push(self.example(mesh, &scene, k)?);
            }
            i = group_end;
        }
        Ok(out)
    }
}

/// Where one example's time went (see [`Generator::example_profiled`]).
#[derive(Debug, Clone, Default)]
pub struct Profile {
    /// Drawing candidates and their seal tests, probes included.
    pub seal: std::time::Duration,
    /// The QPs of the kept example's sealed rotations.
    pub qp: std::time::Duration,
    /// Rendering the clean patch, probes included.
    pub render: std::time::Duration,
    /// Adding the patch noise.
    pub noise: std::time::Duration,
    /// Height-field probes made while drawing candidates and testing seals.
    pub seal_probes: u64,
    /// Height-field probes made while rendering the patch.
    pub patch_probes: u64,
    /// QPs solved.
    pub qps: u64,
}

/// A height field that counts its probes.
struct Counted<'a> {
    inner: &'a Scene<'a>,
    probes: AtomicU64,
}

impl HeightField for Counted<'_> {
    fn probe(&self, x: f64, y: f64) -> Option<SurfaceHit> {
        self.probes.fetch_add(1, Ordering::Relaxed);
        self.inner.probe(x, y)
    }
}

fn uniform(rng: &mut impl Rng, [lo, hi]: [f64; 2]) -> f64 {
    lo + (hi - lo) * rng.random::<f64>()
}
