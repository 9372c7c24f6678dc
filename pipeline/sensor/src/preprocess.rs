//! Step 2.1: the cloud in the world frame, the table removed, downsampled and segmented.
//!
//! - [`fit_table_plane`]: RANSAC for the dominant plane (seeded), refined by least squares on
//!   its inliers, its normal turned toward the camera.
//! - [`frame_from_table`]: a world frame with z up along that normal and the table at z = 0.
//! - [`voxel_downsample`]: one centroid per occupied voxel, in first-seen order.
//! - [`euclidean_clusters`]: connected components under a distance threshold (k-d tree),
//!   small ones dropped, largest first.
//! - [`preprocess`]: all of it, as the planner runs it.

use crate::CropConfig;
use crate::camera::Rigid;
use crate::cloud::PointCloud;
use crate::error::SensorError;
use kiddo::{ImmutableKdTree, SquaredEuclidean};
use parry3d_f64::glamx::{DMat3, DSymmetricEigen3, DVec3};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::collections::HashMap;

/// A plane `normal · p = offset` with a unit normal.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Plane {
    /// Unit normal.
    pub normal: DVec3,
    /// Signed distance of the plane from the origin along the normal.
    pub offset: f64,
}

impl Plane {
    /// Signed distance of `p` from the plane (positive on the normal's side).
    #[inline]
    pub fn distance(&self, p: DVec3) -> f64 {
        self.normal.dot(p) - self.offset
    }
}

/// The table plane found in a camera-frame cloud, and how many points lie on it.
#[derive(Debug, Clone, Copy)]
pub struct TableFit {
    /// The plane, its normal toward the camera.
    pub plane: Plane,
    /// Points within the threshold of it.
    pub inliers: usize,
}

/// RANSAC for the plane with the most points within `threshold` metres, then a least-squares
/// refit on those points. The normal is oriented toward the origin (the camera). Needs at least
/// `min_fraction` of the points on the plane.
pub fn fit_table_plane(
    points: &[DVec3],
    threshold: f64,
    iterations: usize,
    min_fraction: f64,
    seed: u64,
    source: &str,
) -> Result<TableFit, SensorError> {
    let n = points.len();
    // Scoring a hypothesis on every point is wasted work: a fixed, seeded subsample decides.
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x7AB1E);
    let probe: Vec<DVec3> = if n > 4000 {
        (0..4000).map(|_| points[rng.random_range(0..n)]).collect()
    } else {
        points.to_vec()
    };
    let needed = ((min_fraction * n as f64).ceil() as usize).max(3);
    let mut best: Option<(Plane, usize)> = None;
    if n >= 3 {
        for _ in 0..iterations {
            let [a, b, c] = [0; 3].map(|_| points[rng.random_range(0..n)]);
            let normal = (b - a).cross(c - a);
            if normal.length() < 1e-12 {
                continue;
            }
            let normal = normal.normalize();
            let plane = Plane { normal, offset: normal.dot(a) };
            let count = probe.iter().filter(|p| plane.distance(**p).abs() < threshold).count();
            if best.is_none_or(|(_, c)| count > c) {
                best = Some((plane, count));
            }
        }
    }
    let fail = |inliers| SensorError::NoTable {
        source_name: source.to_string(),
        inliers,
        points: n,
        needed,
    };
    let Some((rough, _)) = best else { return Err(fail(0)) };
    let inliers: Vec<DVec3> =
        points.iter().copied().filter(|p| rough.distance(*p).abs() < threshold).collect();
    if inliers.len() < needed {
        return Err(fail(inliers.len()));
    }
    let mut plane = least_squares_plane(&inliers).unwrap_or(rough);
    if plane.offset > 0.0 {
        // The camera (origin) must be on the positive side: distance(0) = −offset > 0.
        plane = Plane { normal: -plane.normal, offset: -plane.offset };
    }
    let count = points.iter().filter(|p| plane.distance(**p).abs() < threshold).count();
    Ok(TableFit { plane, inliers: count })
}

/// The total-least-squares plane of some points (the eigenvector of least variance).
pub fn least_squares_plane(points: &[DVec3]) -> Option<Plane> {
    if points.len() < 3 {
        return None;
    }
    let mean = points.iter().copied().sum::<DVec3>() / points.len() as f64;
    let mut cov = DMat3::ZERO;
    for p in points {
        let d = *p - mean;
        cov += DMat3::from_cols(d * d.x, d * d.y, d * d.z);
    }
    let eig = DSymmetricEigen3::new(cov);
    let k = (0..3).min_by(|&i, &j| eig.eigenvalues[i].total_cmp(&eig.eigenvalues[j]))?;
    let normal = eig.eigenvectors.col(k).normalize();
    normal.is_finite().then(|| Plane { normal, offset: normal.dot(mean) })
}

/// The camera-to-world transform that puts `table` at z = 0 with z along its normal: x is the
/// camera's x axis projected on the table, the origin the camera's foot on the table.
pub fn frame_from_table(table: &Plane) -> Rigid {
    let z = table.normal;
    let x = (DVec3::X - z * z.x).try_normalize().unwrap_or_else(|| z.any_orthonormal_vector());
    let y = z.cross(x);
    let rotation = DMat3::from_cols(x, y, z).transpose();
    // The camera's foot on the plane maps to the world origin.
    let foot = z * table.offset;
    Rigid { rotation, translation: -(rotation * foot) }
}

/// One centroid per occupied voxel of side `voxel` metres, in order of first occupation.
pub fn voxel_downsample(points: &[DVec3], voxel: f64) -> Vec<DVec3> {
    if voxel <= 0.0 {
        return points.to_vec();
    }
    let mut index: HashMap<[i64; 3], usize> = HashMap::with_capacity(points.len());
    let mut sums: Vec<(DVec3, u32)> = Vec::new();
    for p in points {
        let key = [
            (p.x / voxel).floor() as i64,
            (p.y / voxel).floor() as i64,
            (p.z / voxel).floor() as i64,
        ];
        let k = *index.entry(key).or_insert_with(|| {
            sums.push((DVec3::ZERO, 0));
            sums.len() - 1
        });
        sums[k].0 += *p;
        sums[k].1 += 1;
    }
    sums.into_iter().map(|(s, c)| s / c as f64).collect()
}

/// Connected components of `points` where neighbours are closer than `tolerance` metres;
/// components under `min_points` are dropped. Returns the point indices of each cluster,
/// largest first (ties: lowest first index).
pub fn euclidean_clusters(points: &[DVec3], tolerance: f64, min_points: usize) -> Vec<Vec<usize>> {
    if points.is_empty() {
        return Vec::new();
    }
    let coords: Vec<[f64; 3]> = points.iter().map(|p| p.to_array()).collect();
    let tree: ImmutableKdTree<f64, 3> =
        ImmutableKdTree::new_from_slice(&coords).expect("non-empty");
    let r2 = tolerance * tolerance;
    let mut label = vec![usize::MAX; points.len()];
    let mut clusters = Vec::new();
    let mut stack = Vec::new();
    for seed in 0..points.len() {
        if label[seed] != usize::MAX {
            continue;
        }
        let id = clusters.len();
        let mut members = vec![seed];
        label[seed] = id;
        stack.push(seed);
        while let Some(i) = stack.pop() {
            for nb in
                tree.query(&coords[i]).within::<SquaredEuclidean<f64>>(r2).unsorted().execute()
            {
                let j = nb.item as usize;
                if label[j] == usize::MAX {
                    label[j] = id;
                    members.push(j);
                    stack.push(j);
                }
            }
        }
        members.sort_unstable();
        clusters.push(members);
    }
    clusters.retain(|c| c.len() >= min_points);
    clusters.sort_by(|a, b| b.len().cmp(&a.len()).then(a[0].cmp(&b[0])));
    clusters
}

/// One segmented object.
#[derive(Debug, Clone)]
pub struct Cluster {
    /// Its rank by size (0 = largest).
    pub id: usize,
    /// Its downsampled points (world frame).
    pub points: Vec<DVec3>,
    /// Mean of its points.
    pub centroid: DVec3,
    /// Its highest point's z.
    pub top_z: f64,
}

/// The result of step 2.1.
#[derive(Debug, Clone)]
pub struct Preprocessed {
    /// Camera to world.
    pub camera_to_world: Rigid,
    /// Every point at or above the table (within the tolerance below it), world frame: what
    /// patches are cropped from, table points included.
    pub scene: Vec<DVec3>,
    /// Objects above the table, largest first.
    pub clusters: Vec<Cluster>,
    /// Points above the table before downsampling.
    pub object_points: usize,
    /// Whether the table came from RANSAC (false: from `--extrinsics`).
    pub table_fitted: bool,
}

/// Step 2.1: world frame (from `extrinsics`, or from the fitted table plane), table and
/// background removed, voxel downsampling, Euclidean clustering.
pub fn preprocess(
    cloud: &PointCloud,
    extrinsics: Option<&Rigid>,
    cfg: &CropConfig,
) -> Result<Preprocessed, SensorError> {
    let camera: Vec<DVec3> =
        cloud.points.iter().map(|p| DVec3::new(p[0] as f64, p[1] as f64, p[2] as f64)).collect();
    let (camera_to_world, table_fitted) = match extrinsics {
        Some(e) => {
            let mut e = *e;
            e.translation.z -= cfg.table_z_m;
            (e, false)
        }
        None => {
            let fit = fit_table_plane(
                &camera,
                cfg.ransac_threshold_mm / 1000.0,
                cfg.ransac_iterations,
                cfg.table_min_fraction,
                cfg.seed,
                &cloud.source,
            )?;
            (frame_from_table(&fit.plane), true)
        }
    };
    let tol = cfg.table_tolerance_mm / 1000.0;
    let scene: Vec<DVec3> =
        camera.iter().map(|p| camera_to_world.point(*p)).filter(|p| p.z > -tol).collect();
    let above: Vec<DVec3> = scene.iter().copied().filter(|p| p.z > tol).collect();
    let down = voxel_downsample(&above, cfg.voxel_mm / 1000.0);
    let groups =
        euclidean_clusters(&down, cfg.cluster_tolerance_mm / 1000.0, cfg.min_cluster_points);
    if groups.is_empty() {
        return Err(SensorError::NoObjects {
            source_name: cloud.source.clone(),
            points: above.len(),
            min_points: cfg.min_cluster_points,
        });
    }
    let clusters = groups
        .into_iter()
        .enumerate()
        .map(|(id, idx)| {
            let points: Vec<DVec3> = idx.iter().map(|&i| down[i]).collect();
            let centroid = points.iter().copied().sum::<DVec3>() / points.len() as f64;
            let top_z = points.iter().map(|p| p.z).fold(f64::NEG_INFINITY, f64::max);
            Cluster { id, points, centroid, top_z }
        })
        .collect();
    Ok(Preprocessed { camera_to_world, scene, clusters, object_points: above.len(), table_fitted })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn table_and_box() -> Vec<DVec3> {
        // A tilted camera 1 m above a table; the table as seen from it, plus a box on it.
        let mut pts = Vec::new();
        for i in 0..60 {
            for j in 0..60 {
                let w = DVec3::new(i as f64 * 0.005 - 0.15, j as f64 * 0.005 - 0.15, 0.0);
                let in_box = w.x.abs() < 0.03 && w.y.abs() < 0.03;
                pts.push(if in_box { w + DVec3::Z * 0.05 } else { w });
            }
        }
        let cam = tilted_camera();
        let inv = cam.inverse();
        pts.into_iter().map(|p| inv.point(p)).collect()
    }

    fn tilted_camera() -> Rigid {
        // Camera to world: looking down, tilted 20° about x, 1 m up.
        let a = 20f64.to_radians();
        let down = DMat3::from_cols(DVec3::X, -DVec3::Y, -DVec3::Z);
        let tilt = DMat3::from_rotation_x(a);
        Rigid { rotation: tilt * down, translation: DVec3::new(0.0, 0.0, 1.0) }
    }

    #[test]
    fn ransac_finds_the_table_and_the_frame_puts_it_at_zero() {
        let pts = table_and_box();
        let fit = fit_table_plane(&pts, 0.002, 200, 0.3, 1, "t").unwrap();
        let frame = frame_from_table(&fit.plane);
        let world: Vec<DVec3> = pts.iter().map(|p| frame.point(*p)).collect();
        let on_table = world.iter().filter(|p| p.z.abs() < 1e-6).count();
        let on_box = world.iter().filter(|p| (p.z - 0.05).abs() < 1e-6).count();
        assert_eq!(on_table + on_box, world.len());
        assert_eq!(on_box, 11 * 11, "the box top: x, y in (−30, 30) mm every 5 mm");
    }

    #[test]
    fn no_plane_is_an_error() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let pts: Vec<DVec3> =
            (0..500).map(|_| DVec3::new(rng.random(), rng.random(), rng.random())).collect();
        let e = fit_table_plane(&pts, 0.001, 100, 0.3, 1, "cloud.ply").unwrap_err();
        assert!(
            matches!(e, SensorError::NoTable { .. }) && e.to_string().contains("cloud.ply"),
            "{e}"
        );
    }

    #[test]
    fn clusters_are_separated_by_gaps_and_small_ones_dropped() {
        let mut pts = Vec::new();
        for k in 0..30 {
            pts.push(DVec3::new(k as f64 * 0.002, 0.0, 0.0));
            pts.push(DVec3::new(1.0 + k as f64 * 0.002, 0.0, 0.0));
        }
        pts.truncate(50); // the second cluster keeps 20 points... first 25... interleaved
        pts.push(DVec3::new(5.0, 5.0, 5.0));
        let c = euclidean_clusters(&pts, 0.003, 2);
        assert_eq!(c.len(), 2);
        assert_eq!(c[0].len() + c[1].len(), 50);
        assert!(c.iter().all(|m| m.iter().all(|&i| (pts[i].x < 0.5) == (pts[m[0]].x < 0.5))));
    }

    #[test]
    fn voxels_average_their_points() {
        let pts = [
            DVec3::new(0.0001, 0.0, 0.0),
            DVec3::new(0.0009, 0.0, 0.0),
            DVec3::new(0.0021, 0.0, 0.0),
        ];
        let d = voxel_downsample(&pts, 0.002);
        assert_eq!(d.len(), 2);
        assert!((d[0].x - 0.0005).abs() < 1e-12);
    }
}
