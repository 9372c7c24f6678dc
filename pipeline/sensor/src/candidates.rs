//! Steps 2.2 and 2.4: sampling grasp candidates on the objects and cropping each into the
//! dataset's 11×11×3 patch.
//!
//! The crop is the generator's observation (`suction_grasp::patch`, grasp-metric.md §6) with
//! the camera's points in place of the generator's `s × s` vertical rays: each grid cell (side
//! `r/5`, centred on its grid point) averages the heights of the scene points that fall in it,
//! table points included, and a cell no point falls in sees the table (z = 0). The layout and
//! units come from [`suction_grasp::patch::assemble`], the function the generator ends in.

use crate::preprocess::Preprocessed;
use parry3d_f64::glamx::DVec3;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use suction_grasp::Radius;
use suction_grasp::baseline::Observation;
use suction_grasp::patch::{GRID, HALF, PATCH_LEN, Patch, assemble};

/// A grasp candidate: a point on an object, approached straight down (the dataset's cup axis).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Candidate {
    /// The grasp centre (world frame, metres).
    pub position: DVec3,
    /// The object (cluster id) it lies on.
    pub cluster: usize,
}

/// Step 2.2: `n` candidates spread over the clusters in proportion to their (downsampled)
/// sizes, each cluster's share drawn uniformly from its points without replacement (with
/// replacement only when a cluster has fewer points than its share), returned in a seeded
/// random order, so that any prefix is itself spread over the clusters in proportion.
pub fn sample_candidates(pre: &Preprocessed, n: usize, seed: u64) -> Vec<Candidate> {
    let sizes: Vec<usize> = pre.clusters.iter().map(|c| c.points.len()).collect();
    let total: usize = sizes.iter().sum();
    // Largest-remainder apportionment: the shares sum to n exactly.
    let exact: Vec<f64> = sizes.iter().map(|&s| n as f64 * s as f64 / total as f64).collect();
    let mut share: Vec<usize> = exact.iter().map(|e| e.floor() as usize).collect();
    let mut order: Vec<usize> = (0..sizes.len()).collect();
    order.sort_by(|&a, &b| {
        (exact[b] - exact[b].floor()).total_cmp(&(exact[a] - exact[a].floor())).then(a.cmp(&b))
    });
    let missing = n - share.iter().sum::<usize>();
    for &k in order.iter().take(missing) {
        share[k] += 1;
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x5A3B1E);
    let mut out = Vec::with_capacity(n);
    for (cluster, &m) in pre.clusters.iter().zip(&share) {
        let pts = &cluster.points;
        if m <= pts.len() {
            // Partial Fisher–Yates: m distinct points.
            let mut idx: Vec<usize> = (0..pts.len()).collect();
            for k in 0..m {
                let j = rng.random_range(k..idx.len());
                idx.swap(k, j);
                out.push(Candidate { position: pts[idx[k]], cluster: cluster.id });
            }
        } else {
            for _ in 0..m {
                out.push(Candidate {
                    position: pts[rng.random_range(0..pts.len())],
                    cluster: cluster.id,
                });
            }
        }
    }
    for k in (1..out.len()).rev() {
        out.swap(k, rng.random_range(0..=k));
    }
    out
}

/// The scene's points binned on a top-view grid, for cropping many patches.
#[derive(Debug, Clone)]
pub struct Cropper {
    radius: f64,
    bin: f64,
    origin: [f64; 2],
    dims: [usize; 2],
    /// Start of each bin's points in `points` (CSR), `dims[0]·dims[1] + 1` entries.
    starts: Vec<u32>,
    /// `(x, y, z)` sorted by bin.
    points: Vec<[f64; 3]>,
}

impl Cropper {
    /// Bins `scene` (world frame, table at z = 0) for patches of cup radius `radius`.
    pub fn new(scene: &[DVec3], radius: Radius) -> Self {
        let r = radius.m();
        let bin = r / HALF as f64;
        let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
        for p in scene {
            lo = [lo[0].min(p.x), lo[1].min(p.y)];
            hi = [hi[0].max(p.x), hi[1].max(p.y)];
        }
        if scene.is_empty() {
            (lo, hi) = ([0.0; 2], [0.0; 2]);
        }
        let dims = [((hi[0] - lo[0]) / bin) as usize + 1, ((hi[1] - lo[1]) / bin) as usize + 1];
        let key = |p: &DVec3| {
            let i = (((p.x - lo[0]) / bin) as usize).min(dims[0] - 1);
            let j = (((p.y - lo[1]) / bin) as usize).min(dims[1] - 1);
            j * dims[0] + i
        };
        let mut counts = vec![0u32; dims[0] * dims[1] + 1];
        for p in scene {
            counts[key(p) + 1] += 1;
        }
        for k in 1..counts.len() {
            counts[k] += counts[k - 1];
        }
        let mut fill = counts.clone();
        let mut points = vec![[0.0; 3]; scene.len()];
        for p in scene {
            let k = key(p);
            points[fill[k] as usize] = p.to_array();
            fill[k] += 1;
        }
        Self { radius: r, bin, origin: lo, dims, starts: counts, points }
    }

    /// The patch of a grasp centred at `c` (world frame), in the dataset's layout and units.
    pub fn crop(&self, c: DVec3) -> Patch {
        self.patch_of(&self.cell_heights(c), c.z)
    }

    /// The patch of a grasp at `c`'s x and y, centred as the dataset centres its patches: on
    /// the surface under the centre, here the median of the mean heights of the
    /// `(2 CENTRE_CELLS + 1)²` cells around it (where they have points), instead of the one
    /// cloud point the candidate was drawn at. That point carries the sensor's noise whole
    /// (about 1.3 mm on the rendered camera at 1 m, plus the depth image's whole-millimetre
    /// steps), so every height of a patch centred on it is offset by that noise; the
    /// generator centres on the true surface (`suction-eval ranking`: the offset cost the
    /// network 0.16 of sealed Spearman on the planner's candidates). Returns the patch and
    /// the centre it is relative to.
    pub fn crop_on_surface(&self, c: DVec3) -> (Patch, DVec3) {
        let cells = self.cell_heights(c);
        let c = DVec3::new(c.x, c.y, surface_height(&cells).unwrap_or(c.z));
        (self.patch_of(&cells, c.z), c)
    }

    /// The patch of cell heights relative to `c_z`, an empty cell at the table's height (as a
    /// generator's ray that misses the object sees the table), in f32.
    fn patch_of(&self, cells: &[Option<f64>; GRID * GRID], c_z: f64) -> Patch {
        let patch = assemble(&cells.map(|h| h.unwrap_or(0.0)), c_z, self.radius);
        let mut out = [0f32; PATCH_LEN];
        for (o, v) in out.iter_mut().zip(&patch) {
            *o = *v as f32;
        }
        out
    }

    /// The mean height (m) of the points in each grid cell around `c`, row-major; `None`
    /// where a cell has none.
    fn cell_heights(&self, c: DVec3) -> [Option<f64>; GRID * GRID] {
        let r = self.radius;
        let cell = r / HALF as f64;
        let mut sum = [0.0f64; GRID * GRID];
        let mut count = [0u32; GRID * GRID];
        let reach = r + cell / 2.0;
        let range = |v: f64, o: f64, d: usize| {
            let a = ((v - reach - o) / self.bin).floor().max(0.0) as usize;
            let b = (((v + reach - o) / self.bin).floor().max(0.0) as usize).min(d - 1);
            a..=b
        };
        for j in range(c.y, self.origin[1], self.dims[1]) {
            let row_start = j * self.dims[0];
            let cols = range(c.x, self.origin[0], self.dims[0]);
            let (a, b) =
                (self.starts[row_start + cols.start()], self.starts[row_start + cols.end() + 1]);
            for p in &self.points[a as usize..b as usize] {
                // Cell (row, col) covers grid offset ± cell/2 around (col − 5)·cell.
                let u = ((p[0] - c.x) / cell + HALF as f64 + 0.5).floor();
                let v = ((p[1] - c.y) / cell + HALF as f64 + 0.5).floor();
                if (0.0..GRID as f64).contains(&u) && (0.0..GRID as f64).contains(&v) {
                    let k = v as usize * GRID + u as usize;
                    sum[k] += p[2];
                    count[k] += 1;
                }
            }
        }
        std::array::from_fn(|k| (count[k] > 0).then(|| sum[k] / count[k] as f64))
    }

    /// The cup radius patches are cropped for.
    pub fn radius(&self) -> Radius {
        Radius(self.radius)
    }
}

/// How many cells on each side of the centre cell [`Cropper::crop_on_surface`] estimates
/// the surface height from: 2, a 5 × 5 block (cell centres within ±8 mm for a 20 mm cup).
/// Measured with `suction-eval ranking` on 60 scenes (levels 1–6): the model's sealed
/// Spearman on the planner's candidates 0.572 centred on the drawn point, 0.731 on a 3 × 3
/// block, 0.741 on 5 × 5 (0.788 on the generator's patches at the same centres).
pub const CENTRE_CELLS: usize = 2;

/// The median of the non-empty cells' heights within [`CENTRE_CELLS`] of the centre cell
/// (the mean of the middle two for an even count); `None` when all are empty.
fn surface_height(cells: &[Option<f64>; GRID * GRID]) -> Option<f64> {
    let (lo, hi) = (HALF - CENTRE_CELLS, HALF + CENTRE_CELLS);
    let mut h: Vec<f64> = (lo..=hi)
        .flat_map(|row| (lo..=hi).filter_map(move |col| cells[row * GRID + col]))
        .collect();
    if h.is_empty() {
        return None;
    }
    h.sort_by(f64::total_cmp);
    let n = h.len();
    Some(if n % 2 == 1 { h[n / 2] } else { (h[n / 2 - 1] + h[n / 2]) / 2.0 })
}

/// Whether a candidate's patch has a hole inside the ring (it cannot seal; excluded).
pub fn is_leaky(patch: &Patch, c: DVec3, radius: Radius) -> bool {
    Observation { patch, radius, table_mm: (-c.z * 1000.0) as f32 }.is_leaky()
}

#[cfg(test)]
mod tests {
    use super::*;
    use suction_grasp::patch::index;

    #[test]
    fn a_patch_on_the_surface_ignores_the_noise_of_the_drawn_point() {
        // A flat top at 50 mm, points every 1 mm, and the drawn point 3 mm above it (its
        // depth reading's noise), alone at the centre.
        let mut scene = Vec::new();
        for i in -40..=40 {
            for j in -40..=40 {
                if (i, j) != (0, 0) {
                    scene.push(DVec3::new(i as f64 * 0.001, j as f64 * 0.001, 0.05));
                }
            }
        }
        let drawn = DVec3::new(0.0, 0.0, 0.053);
        scene.push(drawn);
        let crop = Cropper::new(&scene, Radius::from_mm(20.0));
        let offset = crop.crop(drawn);
        assert!((offset[index(2, 0, 0)] + 3.0).abs() < 1e-4, "centred on the point: 3 mm below");
        let (p, centre) = crop.crop_on_surface(drawn);
        assert!((centre.z - 0.05).abs() < 1e-9 && centre.truncate() == drawn.truncate());
        for row in 0..GRID {
            for col in 0..GRID {
                let z = p[index(2, row, col)];
                // The centre cell keeps the spike, averaged with its cell's other points.
                let bound = if (row, col) == (HALF, HALF) { 3.0 / 16.0 + 1e-4 } else { 1e-4 };
                assert!(z.abs() <= bound, "cell ({row}, {col}): {z}");
            }
        }
        // With no point near the centre the drawn point's height is kept.
        let far = DVec3::new(0.5, 0.5, 0.02);
        assert_eq!(crop.crop_on_surface(far).1, far);
    }

    #[test]
    fn the_surface_height_is_the_median_of_the_occupied_centre_cells() {
        let mut cells = [None; GRID * GRID];
        assert_eq!(surface_height(&cells), None);
        // Outside the block: ignored.
        cells[0] = Some(9.0);
        assert_eq!(surface_height(&cells), None);
        let at = |d_row: usize, d_col: usize| (HALF - 2 + d_row) * GRID + HALF - 2 + d_col;
        cells[at(0, 0)] = Some(1.0);
        cells[at(4, 4)] = Some(3.0);
        assert_eq!(surface_height(&cells), Some(2.0), "the middle two of an even count");
        cells[at(2, 2)] = Some(10.0);
        assert_eq!(surface_height(&cells), Some(3.0), "an outlier moves the median one place");
    }

    #[test]
    fn a_flat_top_crops_to_a_flat_patch_and_its_edge_is_leaky() {
        // A 100 × 100 mm top at 50 mm on a table, points every 1 mm.
        let mut scene = Vec::new();
        for i in -100..=100 {
            for j in -100..=100 {
                let (x, y) = (i as f64 * 0.001, j as f64 * 0.001);
                let z = if x.abs() <= 0.05 && y.abs() <= 0.05 { 0.05 } else { 0.0 };
                scene.push(DVec3::new(x, y, z));
            }
        }
        let r = Radius::from_mm(20.0);
        let crop = Cropper::new(&scene, r);
        let c = DVec3::new(0.0, 0.0, 0.05);
        let p = crop.crop(c);
        for row in 0..GRID {
            for col in 0..GRID {
                assert!(p[index(2, row, col)].abs() < 1e-9);
                assert!((p[index(0, row, col)] as f64 - (col as f64 - 5.0) * 4.0).abs() < 1e-5);
            }
        }
        assert!(!is_leaky(&p, c, r));
        let edge = DVec3::new(0.045, 0.0, 0.05);
        assert!(is_leaky(&crop.crop(edge), edge, r));
    }
}
