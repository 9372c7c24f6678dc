//! The checks every mesh passes before it is used, and the warnings they give.
//!
//! Broken input is refused with an error that names the file and says what is wrong
//! ([`crate::MeshError`]); a surface that can still be ray cast but whose centre of mass or stable
//! poses are unreliable (open or non-manifold) is accepted with a [`MeshWarning`].

use crate::{Mesh, MeshError, Point};
use std::collections::HashMap;
use std::fmt;
use std::path::PathBuf;

/// Largest extent (metres) a mesh may have before it is taken for a file in millimetres.
/// The largest YCB object is about 0.3 m; a 2 m object is not something a suction cup picks.
pub const MAX_EXTENT_M: f64 = 2.0;

/// Smallest extent (metres) in every direction: a mesh flatter than this in some direction
/// has no volume and cannot rest on a table.
pub const MIN_EXTENT_M: f64 = 1e-6;

/// Something validation noticed but accepted.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum MeshWarning {
    /// Some edges belong to only one triangle: the surface has holes.
    Open {
        /// Number of boundary edges.
        boundary_edges: usize,
    },
    /// Some edges belong to more than two triangles.
    NonManifold {
        /// Number of such edges.
        edges: usize,
    },
    /// Triangles with zero area (or a repeated vertex) were dropped.
    DroppedDegenerateTriangles {
        /// How many.
        count: usize,
    },
}

impl fmt::Display for MeshWarning {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Open { boundary_edges } => write!(
                f,
                "open surface ({boundary_edges} boundary edges): the centre of mass and the \
                 stable poses need a closed mesh and are approximate"
            ),
            Self::NonManifold { edges } => write!(
                f,
                "non-manifold surface ({edges} edges shared by more than two triangles): the \
                 centre of mass and the stable poses are approximate"
            ),
            Self::DroppedDegenerateTriangles { count } => {
                write!(f, "{count} zero-area triangles were dropped")
            }
        }
    }
}

/// Checks raw geometry and builds a [`Mesh`].
///
/// `path` names the source in messages; `vertices` are already multiplied by `scale`;
/// `triangles` may hold out-of-range indices (they are reported, not trusted).
pub fn validate(
    path: PathBuf,
    name: String,
    sha256: String,
    vertices: Vec<Point>,
    triangles: Vec<[u64; 3]>,
    scale: f64,
) -> Result<Mesh, MeshError> {
    if triangles.is_empty() {
        return Err(MeshError::Empty { path, vertices: vertices.len() });
    }
    if let Some((index, v)) = vertices.iter().enumerate().find(|(_, v)| !v.is_finite()) {
        return Err(MeshError::NonFinite { path, index, x: v.x, y: v.y, z: v.z });
    }
    let n = vertices.len();
    let mut tris = Vec::with_capacity(triangles.len());
    let mut dropped = 0usize;
    for (ti, t) in triangles.iter().enumerate() {
        if let Some(&bad) = t.iter().find(|&&i| i >= n as u64) {
            return Err(MeshError::IndexOutOfRange { path, triangle: ti, index: bad, vertices: n });
        }
        let [a, b, c] = t.map(|i| i as u32);
        let (pa, pb, pc) = (vertices[a as usize], vertices[b as usize], vertices[c as usize]);
        if a == b || b == c || a == c || (pb - pa).cross(pc - pa).length() == 0.0 {
            dropped += 1;
            continue;
        }
        tris.push([a, b, c]);
    }
    if tris.is_empty() {
        return Err(MeshError::Degenerate {
            path,
            reason: format!("all {} triangles have zero area", triangles.len()),
        });
    }
    let (lo, hi) = bounds_of(&vertices, &tris);
    let extent = hi - lo;
    if extent.max_element() > MAX_EXTENT_M {
        return Err(MeshError::LooksLikeMillimetres { path, extent: extent.max_element() });
    }
    if extent.min_element() < MIN_EXTENT_M {
        return Err(MeshError::Degenerate {
            path,
            reason: format!(
                "it is flat: its extent is {:.3e} x {:.3e} x {:.3e} m, so it has no volume",
                extent.x, extent.y, extent.z
            ),
        });
    }

    let mut warnings = Vec::new();
    if dropped > 0 {
        warnings.push(MeshWarning::DroppedDegenerateTriangles { count: dropped });
    }
    let (boundary, nonmanifold) = edge_topology(&tris);
    if boundary > 0 {
        warnings.push(MeshWarning::Open { boundary_edges: boundary });
    }
    if nonmanifold > 0 {
        warnings.push(MeshWarning::NonManifold { edges: nonmanifold });
    }
    Ok(Mesh { name, sha256, vertices, triangles: tris, scale, warnings })
}

fn bounds_of(vertices: &[Point], tris: &[[u32; 3]]) -> (Point, Point) {
    let mut lo = Point::splat(f64::INFINITY);
    let mut hi = Point::splat(f64::NEG_INFINITY);
    for t in tris {
        for &i in t {
            lo = lo.min(vertices[i as usize]);
            hi = hi.max(vertices[i as usize]);
        }
    }
    (lo, hi)
}

/// Counts boundary edges (used once) and non-manifold edges (used more than twice).
///
/// Edges are keyed by vertex index, so a mesh whose faces are not welded (every triangle with
/// its own three vertices, as many STL files are) is first welded by exact position.
fn edge_topology(tris: &[[u32; 3]]) -> (usize, usize) {
    let mut uses: HashMap<(u32, u32), u32> = HashMap::with_capacity(tris.len() * 2);
    for t in tris {
        for k in 0..3 {
            let (a, b) = (t[k], t[(k + 1) % 3]);
            *uses.entry((a.min(b), a.max(b))).or_insert(0) += 1;
        }
    }
    let boundary = uses.values().filter(|&&c| c == 1).count();
    let nonmanifold = uses.values().filter(|&&c| c > 2).count();
    (boundary, nonmanifold)
}

/// Merges vertices with bit-identical coordinates (STL stores each triangle's corners
/// separately) and rewrites the triangles to use the merged indices.
pub fn weld_exact(vertices: Vec<Point>, triangles: Vec<[u64; 3]>) -> (Vec<Point>, Vec<[u64; 3]>) {
    let mut map: HashMap<[u64; 3], u64> = HashMap::with_capacity(vertices.len());
    let mut out = Vec::with_capacity(vertices.len() / 2);
    let mut remap = Vec::with_capacity(vertices.len());
    for v in &vertices {
        // +0.0 and -0.0 are the same point.
        let key = [v.x + 0.0, v.y + 0.0, v.z + 0.0].map(f64::to_bits);
        let id = *map.entry(key).or_insert_with(|| {
            out.push(*v);
            (out.len() - 1) as u64
        });
        remap.push(id);
    }
    let tris = triangles
        .into_iter()
        .map(|t| t.map(|i| remap.get(i as usize).copied().unwrap_or(u64::MAX)))
        .collect();
    (out, tris)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tetra() -> (Vec<Point>, Vec<[u64; 3]>) {
        let v = vec![
            Point::new(0.0, 0.0, 0.0),
            Point::new(0.1, 0.0, 0.0),
            Point::new(0.0, 0.1, 0.0),
            Point::new(0.0, 0.0, 0.1),
        ];
        let t = vec![[0, 2, 1], [0, 1, 3], [1, 2, 3], [0, 3, 2]];
        (v, t)
    }

    fn check(v: Vec<Point>, t: Vec<[u64; 3]>) -> Result<Mesh, MeshError> {
        validate("t.obj".into(), "t".into(), String::new(), v, t, 1.0)
    }

    #[test]
    fn closed_tetrahedron_is_clean() {
        let (v, t) = tetra();
        let m = check(v, t).unwrap();
        assert!(m.warnings.is_empty(), "{:?}", m.warnings);
        assert!(m.is_closed());
    }

    #[test]
    fn open_surface_warns() {
        let (v, mut t) = tetra();
        t.pop();
        let m = check(v, t).unwrap();
        assert_eq!(m.warnings, vec![MeshWarning::Open { boundary_edges: 3 }]);
    }

    #[test]
    fn non_manifold_edge_warns() {
        let (mut v, mut t) = tetra();
        v.push(Point::new(0.05, -0.1, 0.05));
        t.push([0, 1, 4]);
        let m = check(v, t).unwrap();
        assert!(m.warnings.iter().any(|w| matches!(w, MeshWarning::NonManifold { edges: 1 })));
    }

    #[test]
    fn nan_vertex_is_refused_with_its_index() {
        let (mut v, t) = tetra();
        v[2].y = f64::NAN;
        let e = check(v, t).unwrap_err();
        assert!(matches!(e, MeshError::NonFinite { index: 2, .. }), "{e}");
        assert!(e.to_string().starts_with("t.obj: vertex 2"), "{e}");
    }

    #[test]
    fn infinite_vertex_is_refused() {
        let (mut v, t) = tetra();
        v[0].x = f64::INFINITY;
        assert!(matches!(check(v, t), Err(MeshError::NonFinite { index: 0, .. })));
    }

    #[test]
    fn millimetre_sized_mesh_is_refused_with_a_hint() {
        let (v, t) = tetra();
        let v = v.into_iter().map(|p| p * 1000.0).collect();
        let e = check(v, t).unwrap_err();
        assert!(matches!(e, MeshError::LooksLikeMillimetres { .. }));
        assert!(e.to_string().contains("scale = 0.001"), "{e}");
    }

    #[test]
    fn flat_and_zero_area_meshes_are_degenerate() {
        let (mut v, t) = tetra();
        v[3].z = 0.0; // all four points in z = 0
        let e = check(v, t).unwrap_err();
        assert!(matches!(e, MeshError::Degenerate { .. }), "{e}");

        let v = vec![Point::ZERO, Point::X * 0.1, Point::X * 0.2];
        let e = check(v, vec![[0, 1, 2]]).unwrap_err();
        assert!(e.to_string().contains("zero area"), "{e}");
    }

    #[test]
    fn zero_area_triangles_are_dropped_with_a_warning() {
        let (v, mut t) = tetra();
        t.push([0, 0, 1]);
        let m = check(v, t).unwrap();
        assert_eq!(m.triangles.len(), 4);
        assert!(m.warnings.contains(&MeshWarning::DroppedDegenerateTriangles { count: 1 }));
    }

    #[test]
    fn empty_and_out_of_range_are_refused() {
        assert!(matches!(check(vec![], vec![]), Err(MeshError::Empty { .. })));
        let (v, mut t) = tetra();
        t[1][2] = 9;
        let e = check(v, t).unwrap_err();
        assert!(matches!(e, MeshError::IndexOutOfRange { triangle: 1, index: 9, .. }), "{e}");
    }

    #[test]
    fn welding_merges_identical_corners() {
        let (v, t) = tetra();
        // Unweld: every triangle gets its own corners, like STL.
        let mut uv = Vec::new();
        let mut ut = Vec::new();
        for tri in &t {
            let base = uv.len() as u64;
            for &i in tri {
                uv.push(v[i as usize]);
            }
            ut.push([base, base + 1, base + 2]);
        }
        let (wv, wt) = weld_exact(uv, ut);
        assert_eq!(wv.len(), 4);
        assert!(check(wv, wt).unwrap().is_closed());
    }
}
