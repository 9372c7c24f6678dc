//! The patch as the network sees it: one definition for training, the scorer and the planner.
//!
//! A raw patch is the schema's `patch` column (`[channel][row][column]`, channels x, y, z in
//! mm relative to the grasp centre, grid point `(j − 5, i − 5) · r / 5`). Two transforms act
//! on it before standardisation:
//!
//! - [`to_cup_radii`]: divide by the cup radius, estimated from the patch's own x and y
//!   channels, so the scorer needs nothing but the patch;
//! - [`apply_symmetry`]: one of the 8 symmetries of the square grid (quarter turns and
//!   mirrors). The octagon's rotations `φ_m = m · 45° / 8` are mapped onto themselves by a
//!   quarter turn (a shift of the vertex index by 2) and by the mirror `x → −x`
//!   (`φ_m → φ_{8−m}`), and every limit of the metric is symmetric in `|f_x|, |f_y|, |T_x|,
//!   |T_y|, |T_z|`; so the label is unchanged. `tests/symmetry.rs` checks it on the metric.

use suction_schema::PATCH_LEN;

/// Grid points per side.
pub const GRID: usize = 11;
/// Values per channel.
pub const CELLS: usize = GRID * GRID;
const HALF: f32 = 5.0;
/// z in cup radii is clipped to `±Z_CLIP`: anything further is "far off the lip" (the cone's
/// apex is 1 r above the ring; a table 10 r below says no more than one 3 r below).
pub const Z_CLIP: f32 = 3.0;

/// The cup radius (mm) from a patch's x and y channels: the least-squares slope of the
/// observed offsets against the grid index (their noise, `σ r` per value, averages out over
/// 242 values to well under 1 %).
pub fn estimate_radius_mm(patch: &[f32]) -> f32 {
    let (mut num, mut den) = (0.0f64, 0.0f64);
    for row in 0..GRID {
        for col in 0..GRID {
            let (gx, gy) = (col as f64 - 5.0, row as f64 - 5.0);
            num +=
                gx * patch[row * GRID + col] as f64 + gy * patch[CELLS + row * GRID + col] as f64;
            den += gx * gx + gy * gy;
        }
    }
    (num / den) as f32 * HALF
}

/// Rescales a raw patch to cup radii in place (z clipped to `±Z_CLIP`).
pub fn to_cup_radii(patch: &mut [f32]) {
    let r = estimate_radius_mm(patch).max(1e-3);
    for (k, v) in patch.iter_mut().enumerate() {
        *v /= r;
        if k >= 2 * CELLS {
            *v = v.clamp(-Z_CLIP, Z_CLIP);
        }
    }
}

/// Applies symmetry `g` ∈ 0..8 of the square grid to a raw patch: `g % 4` quarter turns
/// counter-clockwise after a mirror `x → −x` when `g >= 4`. Cells move and the x, y values
/// turn with them, so the result is the patch of the transformed scene.
pub fn apply_symmetry(patch: &[f32], g: u8) -> [f32; PATCH_LEN] {
    let mut out = [0f32; PATCH_LEN];
    out.copy_from_slice(&patch[..PATCH_LEN]);
    if g >= 4 {
        out = mirror_x(&out);
    }
    for _ in 0..g % 4 {
        out = quarter_turn(&out);
    }
    out
}

/// A point at offset (dx, dy) moves to (−dy, dx): `new[row][col] = old[10 − col][row]`.
fn quarter_turn(p: &[f32; PATCH_LEN]) -> [f32; PATCH_LEN] {
    let mut out = [0f32; PATCH_LEN];
    for row in 0..GRID {
        for col in 0..GRID {
            let src = (GRID - 1 - col) * GRID + row;
            let dst = row * GRID + col;
            out[dst] = -p[CELLS + src];
            out[CELLS + dst] = p[src];
            out[2 * CELLS + dst] = p[2 * CELLS + src];
        }
    }
    out
}

/// `(dx, dy) → (−dx, dy)`: `new[row][col] = old[row][10 − col]`.
fn mirror_x(p: &[f32; PATCH_LEN]) -> [f32; PATCH_LEN] {
    let mut out = [0f32; PATCH_LEN];
    for row in 0..GRID {
        for col in 0..GRID {
            let src = row * GRID + (GRID - 1 - col);
            let dst = row * GRID + col;
            out[dst] = -p[src];
            out[CELLS + dst] = p[CELLS + src];
            out[2 * CELLS + dst] = p[2 * CELLS + src];
        }
    }
    out
}

/// The view counts a model can average its predictions over ([`symmetry_views`]).
pub const VIEW_COUNTS: [u8; 4] = [1, 2, 4, 8];

/// The symmetries ([`apply_symmetry`]) a prediction averaged over `n` views
/// uses: 2 the mirror, 4 the quarter turns, 8 all; anything else one view.
pub fn symmetry_views(n: u8) -> &'static [u8] {
    match n {
        2 => &[0, 4],
        4 => &[0, 1, 2, 3],
        8 => &[0, 1, 2, 3, 4, 5, 6, 7],
        _ => &[0],
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A noise-free patch of radius `r` with z = f(dx, dy).
    fn patch(r: f32, f: impl Fn(f32, f32) -> f32) -> Vec<f32> {
        let mut p = vec![0f32; PATCH_LEN];
        for row in 0..GRID {
            for col in 0..GRID {
                let (x, y) = ((col as f32 - 5.0) * r / 5.0, (row as f32 - 5.0) * r / 5.0);
                p[row * GRID + col] = x;
                p[CELLS + row * GRID + col] = y;
                p[2 * CELLS + row * GRID + col] = f(x, y);
            }
        }
        p
    }

    #[test]
    fn the_radius_is_read_off_the_grid() {
        for r in [10.0, 17.3, 30.0] {
            assert!((estimate_radius_mm(&patch(r, |_, _| 0.0)) - r).abs() < 1e-4);
        }
        let mut p = patch(20.0, |x, _| x * 0.5 - 100.0);
        to_cup_radii(&mut p);
        assert!((p[10] - 1.0).abs() < 1e-6, "x of the last column is r");
        assert_eq!(p[2 * CELLS], -Z_CLIP, "the table far below is clipped");
    }

    #[test]
    fn symmetries_move_the_surface_with_the_grid() {
        // z = 2x + 3y + 0.1xy: each symmetry must give the patch of the transformed function.
        let f = |x: f32, y: f32| 2.0 * x + 3.0 * y + 0.1 * x * y;
        let p = patch(20.0, f);
        // Quarter turn: the new surface at (x, y) is the old one at (y, −x).
        let q = apply_symmetry(&p, 1);
        assert_eq!(q.to_vec(), patch(20.0, |x, y| f(y, -x)).to_vec());
        // Mirror: at (x, y) the old one at (−x, y).
        let m = apply_symmetry(&p, 4);
        assert_eq!(m.to_vec(), patch(20.0, |x, y| f(-x, y)).to_vec());
        assert_eq!(apply_symmetry(&p, 0).to_vec(), p);
        // Four quarter turns are the identity, and all 8 elements are distinct.
        let four = (0..4).fold(p.clone(), |acc, _| apply_symmetry(&acc, 1).to_vec());
        assert_eq!(four, p);
        let all: Vec<Vec<u32>> =
            (0..8).map(|g| apply_symmetry(&p, g).iter().map(|v| v.to_bits()).collect()).collect();
        for i in 0..8 {
            for j in 0..i {
                assert_ne!(all[i], all[j], "symmetries {i} and {j} coincide");
            }
        }
    }
}
