//! The virtual depth camera.

use crate::{LoadedScene, SceneError};
use parry3d_f64::bounding_volume::{Aabb, BoundingVolume};
use parry3d_f64::glamx::{DMat3, DVec3};
use parry3d_f64::query::{Ray, RayCast};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::path::Path;
use suction_sensor::{DepthImage, Intrinsics, PointCloud, Rigid, depth_to_cloud};

/// A camera: intrinsics and its pose (camera to world).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Camera {
    /// Pinhole intrinsics.
    pub intrinsics: Intrinsics,
    /// Camera to world (OpenCV camera axes).
    pub pose: Rigid,
}

impl Camera {
    /// A Kinect v2 looking straight down from `height` metres above the table's centre
    /// (image x along world x, image y along world −y).
    pub fn overhead(height: f64) -> Self {
        Self::looking_at_centre(Intrinsics::KINECT_V2, height, 0.0, 0.0)
    }

    /// A camera `height` metres above the table whose optical axis meets the table's centre
    /// at `tilt` radians from the vertical, seen from azimuth `azimuth` (radians from world
    /// x): the overhead camera turned about the horizontal axis across that azimuth.
    pub fn looking_at_centre(intrinsics: Intrinsics, height: f64, tilt: f64, azimuth: f64) -> Self {
        let overhead = DMat3::from_cols(DVec3::X, DVec3::NEG_Y, DVec3::NEG_Z);
        let axis = DVec3::new(-azimuth.sin(), azimuth.cos(), 0.0);
        let rotation = DMat3::from_axis_angle(axis, tilt) * overhead;
        let back = DVec3::new(tilt.sin() * azimuth.cos(), tilt.sin() * azimuth.sin(), tilt.cos());
        Self { intrinsics, pose: Rigid { rotation, translation: back * (height / tilt.cos()) } }
    }
}

/// The sensor model.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RenderConfig {
    /// Depth noise standard deviation at 1 m (mm); it grows with the square of the depth.
    pub noise_mm_at_1m: f64,
    /// Readings are lost with a probability rising linearly from 0 at this angle between
    /// the ray and the surface normal (degrees)…
    pub dropout_start_deg: f64,
    /// …to 1 at this one.
    pub dropout_full_deg: f64,
    /// Seed of the noise and dropouts.
    pub seed: u64,
    /// Depth unit (whole millimetres): depths are rounded to multiples of it.
    #[serde(skip_serializing_if = "is_one_mm")]
    pub depth_step_mm: u16,
}

fn is_one_mm(step: &u16) -> bool {
    *step == 1
}

impl Default for RenderConfig {
    fn default() -> Self {
        Self {
            noise_mm_at_1m: 1.5,
            dropout_start_deg: 70.0,
            dropout_full_deg: 85.0,
            seed: 0,
            depth_step_mm: 1,
        }
    }
}

/// A rendered view.
#[derive(Debug, Clone)]
pub struct Rendered {
    /// The camera.
    pub camera: Camera,
    /// Depth in whole millimetres (as the PNG stores it), metres.
    pub depth: DepthImage,
    /// The camera-frame cloud of `depth`: the same points the PNG deprojects to.
    pub cloud: PointCloud,
    /// Per pixel, the object hit (`Some(index)`), or `None` (table, background, dropout).
    pub object_of_pixel: Vec<Option<u32>>,
}

/// Ray-casts `scene` from `camera`: each pixel's nearest hit among the objects and the table
/// rectangle, then noise and dropouts (seeded per image row, so threads do not matter).
pub fn render(
    scene: &LoadedScene,
    camera: &Camera,
    cfg: &RenderConfig,
) -> Result<Rendered, SceneError> {
    let intr = camera.intrinsics;
    let (w, h) = (intr.width as usize, intr.height as usize);
    let origin = camera.pose.translation;
    let poses: Vec<_> = scene.objects.iter().map(|o| o.pose.to_parry()).collect();
    // Each object's world box, loosened far past rounding: a ray that misses it misses the
    // mesh, so most rays (those that only meet the table) skip the mesh's own query.
    let boxes: Vec<Aabb> = scene
        .objects
        .iter()
        .zip(&poses)
        .map(|(o, pose)| o.trimesh().aabb(pose).loosened(1e-6))
        .collect();
    let half = [scene.table.size_m[0] / 2.0, scene.table.size_m[1] / 2.0];
    let (start, full) = (cfg.dropout_start_deg.to_radians(), cfg.dropout_full_deg.to_radians());
    let rows: Vec<(Vec<f32>, Vec<Option<u32>>)> = (0..h)
        .into_par_iter()
        .map(|v| {
            let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed ^ 0xDE97_0000 ^ ((v as u64) << 20));
            let mut depth = vec![0f32; w];
            let mut which = vec![None; w];
            for u in 0..w {
                let ray_cam = intr.ray(u, v);
                let dir = camera.pose.direction(ray_cam);
                let ray = Ray::new(origin, dir);
                // Time of impact is in units of `dir`, whose camera-frame z is 1: it is the depth.
                let mut best: Option<(f64, DVec3, Option<u32>)> = None;
                for (k, (o, pose)) in scene.objects.iter().zip(&poses).enumerate() {
                    let nearest = best.map_or(f64::MAX, |b| b.0);
                    if !boxes[k].intersects_local_ray(&ray, nearest) {
                        continue;
                    }
                    if let Some(hit) =
                        o.trimesh().cast_ray_and_get_normal(pose, &ray, nearest, false)
                        && best.is_none_or(|b| hit.time_of_impact < b.0)
                    {
                        best = Some((hit.time_of_impact, hit.normal, Some(k as u32)));
                    }
                }
                if dir.z < 0.0 {
                    let t = -origin.z / dir.z;
                    let p = origin + dir * t;
                    if p.x.abs() <= half[0] && p.y.abs() <= half[1] && best.is_none_or(|b| t < b.0)
                    {
                        best = Some((t, DVec3::Z, None));
                    }
                }
                let Some((t, normal, obj)) = best else { continue };
                let angle = normal.normalize().dot(-dir.normalize()).abs().clamp(0.0, 1.0).acos();
                let drop_p = ((angle - start) / (full - start)).clamp(0.0, 1.0);
                let dropped = rng.random::<f64>() < drop_p;
                let noise: f64 = StandardNormal.sample(&mut rng);
                if dropped {
                    continue;
                }
                let sd = cfg.noise_mm_at_1m / 1000.0 * t * t;
                depth[u] = (t + sd * noise) as f32;
                which[u] = obj;
            }
            (depth, which)
        })
        .collect();
    let mut metres = Vec::with_capacity(w * h);
    let mut object_of_pixel = Vec::with_capacity(w * h);
    for (d, o) in rows {
        metres.extend(d);
        object_of_pixel.extend(o);
    }
    let mut depth = DepthImage { width: intr.width, height: intr.height, metres };
    depth.quantize(cfg.depth_step_mm);
    let cloud = depth_to_cloud(&depth, &intr, None, Path::new("rendered depth"))?;
    Ok(Rendered { camera: *camera, depth, cloud, object_of_pixel })
}

/// Writes `depth.png` (16-bit, mm), `intrinsics.json`, `extrinsics.json` (camera to world, 4 ×
/// 4 rows first) and `cloud.ply` (camera frame, metres) into `dir`.
pub fn write_render(r: &Rendered, dir: &Path) -> Result<(), SceneError> {
    std::fs::create_dir_all(dir)
        .map_err(|source| SceneError::File(suction_schema::FileError::io(dir, source)))?;
    let json = |name: &str, text: String| {
        let path = dir.join(name);
        suction_schema::write_atomic(&path, (text + "\n").as_bytes())
            .map_err(|source| SceneError::File(suction_schema::FileError::io(path, source)))
    };
    r.depth.write_png_mm(&dir.join("depth.png"))?;
    json(
        "intrinsics.json",
        serde_json::to_string_pretty(&r.camera.intrinsics).expect("serializable"),
    )?;
    json(
        "extrinsics.json",
        serde_json::to_string_pretty(&r.camera.pose.to_rows()).expect("serializable"),
    )?;
    r.cloud.write_ply(&dir.join("cloud.ply"))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_tilted_camera_looks_at_the_table_centre_from_its_height() {
        for (tilt, azimuth) in [(0.0f64, 0.0f64), (0.3, 0.0), (0.4, 2.0), (0.2, -1.0)] {
            let c = Camera::looking_at_centre(Intrinsics::REALSENSE_D435, 0.9, tilt, azimuth);
            assert!((c.pose.translation.z - 0.9).abs() < 1e-12);
            let axis = c.pose.direction(DVec3::Z);
            let to_centre = (-c.pose.translation).normalize();
            assert!((axis - to_centre).length() < 1e-12, "{tilt} {azimuth}: {axis:?}");
            assert!((axis.dot(DVec3::NEG_Z) - tilt.cos()).abs() < 1e-12);
            // A proper rotation (no mirror): the image stays upright.
            assert!((c.pose.rotation.determinant() - 1.0).abs() < 1e-12);
        }
        assert_eq!(Camera::overhead(1.0).pose.rotation, {
            DMat3::from_cols(DVec3::X, DVec3::NEG_Y, DVec3::NEG_Z)
        });
    }
}
