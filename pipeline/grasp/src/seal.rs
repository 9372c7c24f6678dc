//! The seal test: does an octagonal cup at this centre, radius and rotation seal? (spec §4)
//!
//! The cup is a conical spring system: a regular octagon of circumradius `r` (perimeter and
//! flexion springs) with an apex at `h_c = cone_ratio · r` above the ring centre (cone
//! springs). Pressed on the surface, the octagon's vertices land on the height field; the seal
//! fails when a vertex misses, a spring is strained past `ε`, an edge of the octagon bridges
//! a gap, or the surface inside the ring has a hole or pokes into the cup.

use crate::config::MetricConfig;
use crate::math::{Vec2, Vector};
use crate::patch::{GRID, HALF, grid_offset};
use crate::raycast::HeightField;
use serde::Serialize;
use std::f64::consts::{FRAC_PI_4, FRAC_PI_8, SQRT_2};

/// The octagon pressed on the surface: contacts, normals, ring centre and apex.
#[derive(Debug, Clone, Serialize)]
pub struct Ring {
    /// Rotation `φ` of the octagon (radians).
    pub phi: f64,
    /// Contact points `p_j = (u_j, h(u_j))` (metres).
    pub contacts: [[f64; 3]; 8],
    /// Surface normals `n_j` at the contacts (`n_z >= 0`).
    pub normals: [[f64; 3]; 8],
    /// Ring centre `o = (c_x, c_y, mean_j h(u_j))`.
    pub center: [f64; 3],
    /// Apex `a = o + (0, 0, h_c)`.
    pub apex: [f64; 3],
}

/// The first check that failed, in the order of spec §4 (and by index within a check).
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(tag = "check", rename_all = "snake_case")]
pub enum SealFailure {
    /// Check 1: the vertical line through vertex `j` misses the mesh.
    VertexMiss {
        /// Vertex index.
        vertex: usize,
    },
    /// Check 2: perimeter spring `j → j+1` strained by `strain` (`|strain| > ε`).
    Perimeter {
        /// First vertex of the edge.
        vertex: usize,
        /// Signed strain.
        strain: f64,
    },
    /// Check 3: flexion spring `j → j+2`.
    Flexion {
        /// First vertex.
        vertex: usize,
        /// Signed strain.
        strain: f64,
    },
    /// Check 4: cone spring `j → apex`.
    Cone {
        /// Vertex.
        vertex: usize,
        /// Signed strain.
        strain: f64,
    },
    /// Check 5: the line through the midpoint of edge `j → j+1` misses.
    EdgeMidpointMiss {
        /// First vertex of the edge.
        vertex: usize,
    },
    /// Check 5: the surface under the midpoint of edge `j → j+1` is `gap_m` away from the
    /// edge's straight line (limit `limit_m`).
    EdgeGap {
        /// First vertex of the edge.
        vertex: usize,
        /// `|h(m_j) − (h_j + h_{j+1}) / 2|` (metres).
        gap_m: f64,
        /// `ε · 2r sin(π/8)` (metres).
        limit_m: f64,
    },
    /// Check 6: an interior grid point misses the mesh (a hole).
    InteriorMiss {
        /// Patch row.
        row: usize,
        /// Patch column.
        col: usize,
    },
    /// Check 6: an interior grid point lies above the apex (the object pokes into the cup).
    InteriorAboveApex {
        /// Patch row.
        row: usize,
        /// Patch column.
        col: usize,
        /// Its height (metres).
        height: f64,
        /// The apex height (metres).
        apex: f64,
    },
}

impl SealFailure {
    /// The spec's check number (1–6).
    pub fn check(&self) -> u8 {
        match self {
            Self::VertexMiss { .. } => 1,
            Self::Perimeter { .. } => 2,
            Self::Flexion { .. } => 3,
            Self::Cone { .. } => 4,
            Self::EdgeMidpointMiss { .. } | Self::EdgeGap { .. } => 5,
            Self::InteriorMiss { .. } | Self::InteriorAboveApex { .. } => 6,
        }
    }
}

impl std::fmt::Display for SealFailure {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::VertexMiss { vertex } => write!(f, "check 1: vertex {vertex} misses the mesh"),
            Self::Perimeter { vertex, strain } => {
                write!(
                    f,
                    "check 2: perimeter spring {vertex}-{} strain {strain:+.4}",
                    (vertex + 1) % 8
                )
            }
            Self::Flexion { vertex, strain } => {
                write!(
                    f,
                    "check 3: flexion spring {vertex}-{} strain {strain:+.4}",
                    (vertex + 2) % 8
                )
            }
            Self::Cone { vertex, strain } => {
                write!(f, "check 4: cone spring {vertex}-apex strain {strain:+.4}")
            }
            Self::EdgeMidpointMiss { vertex } => {
                write!(f, "check 5: midpoint of edge {vertex}-{} misses the mesh", (vertex + 1) % 8)
            }
            Self::EdgeGap { vertex, gap_m, limit_m } => write!(
                f,
                "check 5: edge {vertex}-{} gap {:.3} mm > {:.3} mm",
                (vertex + 1) % 8,
                gap_m * 1e3,
                limit_m * 1e3
            ),
            Self::InteriorMiss { row, col } => {
                write!(f, "check 6: interior point ({row}, {col}) misses (a hole)")
            }
            Self::InteriorAboveApex { row, col, height, apex } => write!(
                f,
                "check 6: interior point ({row}, {col}) at {:.2} mm is above the apex at {:.2} mm",
                height * 1e3,
                apex * 1e3
            ),
        }
    }
}

/// Heights of the patch grid points strictly inside the ring, probed once per grasp and
/// shared by all rotations (they do not depend on `φ`).
#[derive(Debug, Default)]
pub struct Interior {
    points: Option<Vec<(usize, usize, Option<f64>)>>,
}

impl Interior {
    /// The interior points `(row, col, h)`, probing them on first use.
    pub fn get(
        &mut self,
        field: &dyn HeightField,
        c: Vec2,
        r: f64,
    ) -> &[(usize, usize, Option<f64>)] {
        self.points.get_or_insert_with(|| {
            let mut out = Vec::with_capacity(81);
            for row in 0..GRID {
                for col in 0..GRID {
                    // Strictly inside the circle `|xy − c| < r`, decided exactly on the
                    // integer grid: (Δi² + Δj²)·(r/5)² < r² ⇔ Δi² + Δj² < 25.
                    let (di, dj) = (row as i64 - HALF as i64, col as i64 - HALF as i64);
                    if di * di + dj * dj < (HALF * HALF) as i64 {
                        let (x, y) = (c.x + grid_offset(col, r), c.y + grid_offset(row, r));
                        out.push((row, col, field.probe(x, y).map(|h| h.height)));
                    }
                }
            }
            out
        })
    }
}

/// Runs checks 1–6 for one octagon rotation `phi` at centre `c` (xy) and radius `r`.
pub fn test_seal(
    field: &dyn HeightField,
    c: Vec2,
    r: f64,
    phi: f64,
    cfg: &MetricConfig,
    interior: &mut Interior,
) -> Result<Ring, SealFailure> {
    let eps = cfg.strain_limit;
    let hc = cfg.cone_ratio * r;
    let mut xy = [Vec2::ZERO; 8];
    let mut p = [Vector::ZERO; 8];
    let mut n = [Vector::ZERO; 8];
    // Check 1: every vertex line hits.
    for j in 0..8 {
        let th = phi + j as f64 * FRAC_PI_4;
        xy[j] = Vec2::new(c.x + r * th.cos(), c.y + r * th.sin());
        let hit = field.probe(xy[j].x, xy[j].y).ok_or(SealFailure::VertexMiss { vertex: j })?;
        p[j] = Vector::new(xy[j].x, xy[j].y, hit.height);
        n[j] = hit.normal;
    }
    let o = Vector::new(c.x, c.y, p.iter().map(|q| q.z).sum::<f64>() / 8.0);
    let a = o + Vector::new(0.0, 0.0, hc);
    // Check 2: perimeter springs.
    let edge = 2.0 * r * FRAC_PI_8.sin();
    for j in 0..8 {
        let strain = (p[(j + 1) % 8] - p[j]).length() / edge - 1.0;
        if strain.abs() > eps {
            return Err(SealFailure::Perimeter { vertex: j, strain });
        }
    }
    // Check 3: flexion springs.
    for j in 0..8 {
        let strain = (p[(j + 2) % 8] - p[j]).length() / (r * SQRT_2) - 1.0;
        if strain.abs() > eps {
            return Err(SealFailure::Flexion { vertex: j, strain });
        }
    }
    // Check 4: cone springs.
    let cone = (r * r + hc * hc).sqrt();
    for (j, pj) in p.iter().enumerate() {
        let strain = (*pj - a).length() / cone - 1.0;
        if strain.abs() > eps {
            return Err(SealFailure::Cone { vertex: j, strain });
        }
    }
    // Check 5: edge gaps.
    let limit_m = eps * edge;
    for j in 0..8 {
        let k = (j + 1) % 8;
        let m = (xy[j] + xy[k]) * 0.5;
        let hm = field.probe(m.x, m.y).ok_or(SealFailure::EdgeMidpointMiss { vertex: j })?.height;
        let gap_m = (hm - (p[j].z + p[k].z) / 2.0).abs();
        if gap_m > limit_m {
            return Err(SealFailure::EdgeGap { vertex: j, gap_m, limit_m });
        }
    }
    // Check 6: interior holes and intrusions.
    for &(row, col, h) in interior.get(field, c, r) {
        match h {
            None => return Err(SealFailure::InteriorMiss { row, col }),
            Some(height) if height > a.z => {
                return Err(SealFailure::InteriorAboveApex { row, col, height, apex: a.z });
            }
            Some(_) => {}
        }
    }
    Ok(Ring {
        phi,
        contacts: p.map(|q| q.to_array()),
        normals: n.map(|q| q.to_array()),
        center: o.to_array(),
        apex: a.to_array(),
    })
}
