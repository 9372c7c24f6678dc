//! The fast height field: posed triangles binned into a uniform 2D grid.
//!
//! Building costs one pass over the triangles per pose, so a scene is built once and probed
//! for many grasps. Each cell lists the triangles whose top-view bounding box overlaps it,
//! sorted by their highest point, so a query stops as soon as no remaining triangle can lie
//! above the best hit.

use super::{HeightField, SurfaceHit, upward};
use crate::math::{Pose, Vector};

/// Slack on barycentric coordinates, so that a ray through a shared edge or vertex hits one
/// of the triangles that meet there (the surface is watertight under vertical rays).
const INSIDE_EPS: f64 = 1e-12;

#[derive(Debug, Clone, Copy)]
struct Tri {
    ax: f64,
    ay: f64,
    az: f64,
    // Inverse of the 2×2 matrix [b − a, c − a] in xy, row-major.
    i00: f64,
    i01: f64,
    i10: f64,
    i11: f64,
    dbz: f64,
    dcz: f64,
    zmax: f64,
    normal: Vector,
}

/// A posed mesh as a grid of triangle lists over its top-view bounding box.
pub struct VerticalGrid {
    min_x: f64,
    min_y: f64,
    inv_cell: f64,
    nx: usize,
    ny: usize,
    cell_start: Vec<u32>,
    cell_tris: Vec<u32>,
    tris: Vec<Tri>,
}

impl VerticalGrid {
    /// Bins the triangles of a mesh placed at `pose`.
    pub fn new(vertices: &[Vector], triangles: &[[u32; 3]], pose: &Pose) -> Self {
        let rot = pose.rotation();
        let t = pose.translation();
        let posed: Vec<Vector> = vertices.iter().map(|v| rot * *v + t).collect();
        let mut tris = Vec::with_capacity(triangles.len());
        // Top-view bounding box of each kept triangle.
        let mut boxes: Vec<[f64; 4]> = Vec::with_capacity(triangles.len());
        let mut lo = Vector::splat(f64::INFINITY);
        let mut hi = Vector::splat(f64::NEG_INFINITY);
        for tri in triangles {
            let [a, b, c] = tri.map(|i| posed[i as usize]);
            let (e1, e2) = (b - a, c - a);
            let det = e1.x * e2.y - e2.x * e1.y;
            // A triangle seen edge-on from above covers no area a vertical ray can hit.
            if det.abs() <= 1e-14 * (e1.length_squared() + e2.length_squared()) {
                continue;
            }
            let n = e1.cross(e2).normalize();
            let (tlo, thi) = (a.min(b).min(c), a.max(b).max(c));
            boxes.push([tlo.x, tlo.y, thi.x, thi.y]);
            tris.push(Tri {
                ax: a.x,
                ay: a.y,
                az: a.z,
                i00: e2.y / det,
                i01: -e2.x / det,
                i10: -e1.y / det,
                i11: e1.x / det,
                dbz: e1.z,
                dcz: e2.z,
                zmax: thi.z,
                normal: upward(n),
            });
            lo = lo.min(tlo);
            hi = hi.max(thi);
        }
        // Cells of about four triangles' area: a handful of triangles per cell on each sheet.
        let area = ((hi.x - lo.x) * (hi.y - lo.y)).max(1e-12);
        let cell = (area * 4.0 / tris.len().max(1) as f64).sqrt().max(1e-5);
        let nx = (((hi.x - lo.x) / cell).ceil() as usize).clamp(1, 4096);
        let ny = (((hi.y - lo.y) / cell).ceil() as usize).clamp(1, 4096);
        let inv_cell = 1.0 / cell;
        let ix = |x: f64| (((x - lo.x) * inv_cell).max(0.0) as usize).min(nx - 1);
        let iy = |y: f64| (((y - lo.y) * inv_cell).max(0.0) as usize).min(ny - 1);
        let ranges: Vec<[u16; 4]> = boxes
            .iter()
            .map(|b| {
                [ix(b[0] - 1e-9), ix(b[2] + 1e-9), iy(b[1] - 1e-9), iy(b[3] + 1e-9)]
                    .map(|v| v as u16)
            })
            .collect();
        // Insert highest triangles first, so every cell's list is sorted by height (ties by
        // index: the order is fully determined).
        let mut order: Vec<u32> = (0..tris.len() as u32).collect();
        order.sort_unstable_by(|&a, &b| {
            tris[b as usize].zmax.total_cmp(&tris[a as usize].zmax).then(a.cmp(&b))
        });
        let mut counts = vec![0u32; nx * ny + 1];
        for r in &ranges {
            for y in r[2] as usize..=r[3] as usize {
                for x in r[0] as usize..=r[1] as usize {
                    counts[y * nx + x + 1] += 1;
                }
            }
        }
        for i in 1..counts.len() {
            counts[i] += counts[i - 1];
        }
        let mut fill = counts.clone();
        let mut cell_tris = vec![0u32; *counts.last().unwrap() as usize];
        for &ti in &order {
            let r = ranges[ti as usize];
            for y in r[2] as usize..=r[3] as usize {
                for x in r[0] as usize..=r[1] as usize {
                    let slot = &mut fill[y * nx + x];
                    cell_tris[*slot as usize] = ti;
                    *slot += 1;
                }
            }
        }
        Self { min_x: lo.x, min_y: lo.y, inv_cell, nx, ny, cell_start: counts, cell_tris, tris }
    }
}

impl HeightField for VerticalGrid {
    #[inline]
    fn probe(&self, x: f64, y: f64) -> Option<SurfaceHit> {
        let fx = (x - self.min_x) * self.inv_cell;
        let fy = (y - self.min_y) * self.inv_cell;
        if !(fx >= 0.0 && fy >= 0.0) {
            return None;
        }
        let (ix, iy) = (fx as usize, fy as usize);
        if ix >= self.nx || iy >= self.ny {
            return None;
        }
        let c = iy * self.nx + ix;
        let list = &self.cell_tris[self.cell_start[c] as usize..self.cell_start[c + 1] as usize];
        let mut best: Option<(f64, u32)> = None;
        for &ti in list {
            let t = &self.tris[ti as usize];
            if let Some((bz, _)) = best
                && t.zmax <= bz
            {
                break;
            }
            let (px, py) = (x - t.ax, y - t.ay);
            let u = t.i00 * px + t.i01 * py;
            let v = t.i10 * px + t.i11 * py;
            if u >= -INSIDE_EPS && v >= -INSIDE_EPS && u + v <= 1.0 + INSIDE_EPS {
                let z = t.az + u * t.dbz + v * t.dcz;
                if best.is_none_or(|(bz, _)| z > bz) {
                    best = Some((z, ti));
                }
            }
        }
        best.map(|(z, ti)| SurfaceHit { height: z, normal: self.tris[ti as usize].normal })
    }
}
