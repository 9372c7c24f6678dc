//! Reading one mesh file (OBJ, STL ascii or binary, PLY ascii or binary) with maintained
//! parsers, then validating it ([`crate::validate`]).
//!
//! Polygons with more than three corners are fan-triangulated by the parsers (OBJ) or here
//! (PLY). All objects or groups in a file become one mesh.

use crate::MeshError;
use crate::validate::{validate, weld_exact};
use crate::{Mesh, Point, sha256_hex};
use std::path::Path;

/// How to read a file.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LoadOptions {
    /// Multiplies every coordinate: 1.0 for files in metres, 0.001 for millimetres.
    pub scale: f64,
}

impl Default for LoadOptions {
    fn default() -> Self {
        Self { scale: 1.0 }
    }
}

/// Reads, triangulates and validates the mesh file at `path`, naming it `name`.
///
/// The content hash is the SHA-256 of the file's bytes.
pub fn load_mesh_file(path: &Path, name: &str, opts: LoadOptions) -> Result<Mesh, MeshError> {
    let bytes =
        std::fs::read(path).map_err(|source| MeshError::Io { path: path.into(), source })?;
    let ext = path.extension().and_then(|e| e.to_str()).unwrap_or("").to_ascii_lowercase();
    let (vertices, triangles) = match ext.as_str() {
        "obj" => parse_obj(path, &bytes)?,
        "stl" => parse_stl(path, &bytes)?,
        "ply" => parse_ply(path, &bytes)?,
        _ => return Err(MeshError::UnsupportedFormat { path: path.into(), ext }),
    };
    let vertices = vertices.into_iter().map(|v| v * opts.scale).collect();
    validate(path.into(), name.into(), sha256_hex(&bytes), vertices, triangles, opts.scale)
}

type Raw = (Vec<Point>, Vec<[u64; 3]>);

fn parse_obj(path: &Path, bytes: &[u8]) -> Result<Raw, MeshError> {
    let opts = tobj::LoadOptions {
        triangulate: true,
        single_index: false,
        ignore_points: true,
        ignore_lines: true,
    };
    let mut reader = std::io::BufReader::new(bytes);
    // Materials are irrelevant to geometry: never open .mtl files.
    let (models, _) =
        tobj::load_obj_buf(&mut reader, &opts, |_| Ok(Default::default())).map_err(|e| {
            MeshError::Parse { path: path.into(), format: "OBJ", message: e.to_string() }
        })?;
    let mut vertices = Vec::new();
    let mut triangles = Vec::new();
    for m in &models {
        let base = vertices.len() as u64;
        vertices.extend(m.mesh.positions.chunks_exact(3).map(|p| Point::new(p[0], p[1], p[2])));
        triangles.extend(
            m.mesh.indices.chunks_exact(3).map(|t| [t[0], t[1], t[2]].map(|i| base + i as u64)),
        );
    }
    Ok((vertices, triangles))
}

fn parse_stl(path: &Path, bytes: &[u8]) -> Result<Raw, MeshError> {
    let mut cursor = std::io::Cursor::new(bytes);
    let mesh = stl_io::read_stl(&mut cursor).map_err(|e| MeshError::Parse {
        path: path.into(),
        format: "STL",
        message: e.to_string(),
    })?;
    let vertices =
        mesh.vertices.iter().map(|v| Point::new(v[0] as f64, v[1] as f64, v[2] as f64)).collect();
    let triangles = mesh.faces.iter().map(|f| f.vertices.map(|i| i as u64)).collect();
    // STL readers index corners by exact value; weld again in case a writer jittered nothing
    // but repeated vertices (it is idempotent).
    Ok(weld_exact(vertices, triangles))
}

fn parse_ply(path: &Path, bytes: &[u8]) -> Result<Raw, MeshError> {
    use ply_rs_bw::parser::Parser;
    use ply_rs_bw::ply::{DefaultElement, Property};
    let err = |message: String| MeshError::Parse { path: path.into(), format: "PLY", message };
    let parser = Parser::<DefaultElement>::new();
    let mut cursor = std::io::Cursor::new(bytes);
    let ply = parser.read_ply(&mut cursor).map_err(|e| err(e.to_string()))?;

    let scalar = |p: &Property| -> Option<f64> {
        Some(match *p {
            Property::Char(v) => v as f64,
            Property::UChar(v) => v as f64,
            Property::Short(v) => v as f64,
            Property::UShort(v) => v as f64,
            Property::Int(v) => v as f64,
            Property::UInt(v) => v as f64,
            Property::Float(v) => v as f64,
            Property::Double(v) => v,
            _ => return None,
        })
    };
    let list = |p: &Property| -> Option<Vec<i64>> {
        Some(match p {
            Property::ListChar(v) => v.iter().map(|&x| x as i64).collect(),
            Property::ListUChar(v) => v.iter().map(|&x| x as i64).collect(),
            Property::ListShort(v) => v.iter().map(|&x| x as i64).collect(),
            Property::ListUShort(v) => v.iter().map(|&x| x as i64).collect(),
            Property::ListInt(v) => v.iter().map(|&x| x as i64).collect(),
            Property::ListUInt(v) => v.iter().map(|&x| x as i64).collect(),
            _ => return None,
        })
    };

    let mut vertices = Vec::new();
    if let Some(vs) = ply.payload.get("vertex") {
        for (i, v) in vs.iter().enumerate() {
            let c = |k: &str| {
                v.get(k)
                    .and_then(scalar)
                    .ok_or_else(|| err(format!("vertex {i} has no numeric `{k}` property")))
            };
            vertices.push(Point::new(c("x")?, c("y")?, c("z")?));
        }
    }
    let mut triangles = Vec::new();
    if let Some(fs) = ply.payload.get("face") {
        for (i, f) in fs.iter().enumerate() {
            let idx = f
                .get("vertex_indices")
                .or_else(|| f.get("vertex_index"))
                .and_then(list)
                .ok_or_else(|| err(format!("face {i} has no `vertex_indices` list")))?;
            if idx.iter().any(|&x| x < 0) {
                return Err(err(format!("face {i} has a negative vertex index")));
            }
            // Fan-triangulate polygons (exact for the convex faces PLY writers emit).
            for k in 1..idx.len().saturating_sub(1) {
                triangles.push([idx[0], idx[k], idx[k + 1]].map(|x| x as u64));
            }
        }
    }
    Ok((vertices, triangles))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::MeshWarning;
    use std::io::Write;

    const CUBE_OBJ: &str = "\
v 0 0 0\nv 0.1 0 0\nv 0.1 0.1 0\nv 0 0.1 0\nv 0 0 0.1\nv 0.1 0 0.1\nv 0.1 0.1 0.1\nv 0 0.1 0.1\n\
f 1 4 3 2\nf 5 6 7 8\nf 1 2 6 5\nf 2 3 7 6\nf 3 4 8 7\nf 4 1 5 8\n";

    fn write(dir: &Path, name: &str, bytes: &[u8]) -> std::path::PathBuf {
        let p = dir.join(name);
        std::fs::File::create(&p).unwrap().write_all(bytes).unwrap();
        p
    }

    #[test]
    fn obj_quads_are_triangulated_and_hashed_by_bytes() {
        let d = tempfile::tempdir().unwrap();
        let p = write(d.path(), "cube.obj", CUBE_OBJ.as_bytes());
        let m = load_mesh_file(&p, "cube", LoadOptions::default()).unwrap();
        assert_eq!(m.triangles.len(), 12);
        assert!(m.is_closed(), "{:?}", m.warnings);
        assert_eq!(m.sha256, sha256_hex(CUBE_OBJ.as_bytes()));
    }

    #[test]
    fn scale_is_applied() {
        let d = tempfile::tempdir().unwrap();
        let mm = CUBE_OBJ.replace("0.1", "100");
        let p = write(d.path(), "cube_mm.obj", mm.as_bytes());
        let e = load_mesh_file(&p, "c", LoadOptions::default()).unwrap_err();
        assert!(matches!(e, MeshError::LooksLikeMillimetres { .. }), "{e}");
        let m = load_mesh_file(&p, "c", LoadOptions { scale: 0.001 }).unwrap();
        assert!((m.bounds().1.x - 0.1).abs() < 1e-12);
        assert_eq!(m.scale, 0.001);
    }

    fn stl_triangles() -> Vec<stl_io::Triangle> {
        let m = {
            let d = tempfile::tempdir().unwrap();
            let p = write(d.path(), "cube.obj", CUBE_OBJ.as_bytes());
            load_mesh_file(&p, "cube", LoadOptions::default()).unwrap()
        };
        m.triangles
            .iter()
            .map(|t| stl_io::Triangle {
                normal: stl_io::Normal::new([0.0, 0.0, 0.0]),
                vertices: t.map(|i| {
                    let v = m.vertices[i as usize];
                    stl_io::Vertex::new([v.x as f32, v.y as f32, v.z as f32])
                }),
            })
            .collect()
    }

    #[test]
    fn binary_stl_is_welded_and_closed() {
        let mut buf = Vec::new();
        stl_io::write_stl(&mut buf, stl_triangles().iter()).unwrap();
        let d = tempfile::tempdir().unwrap();
        let p = write(d.path(), "cube.stl", &buf);
        let m = load_mesh_file(&p, "cube", LoadOptions::default()).unwrap();
        assert_eq!(m.vertices.len(), 8);
        assert_eq!(m.triangles.len(), 12);
        assert!(m.is_closed(), "{:?}", m.warnings);
    }

    #[test]
    fn ascii_stl_is_read() {
        use std::fmt::Write as _;
        let mut s = String::from("solid cube\n");
        for t in stl_triangles() {
            s.push_str(" facet normal 0 0 0\n  outer loop\n");
            for v in t.vertices {
                let _ = writeln!(s, "   vertex {} {} {}", v[0], v[1], v[2]);
            }
            s.push_str("  endloop\n endfacet\n");
        }
        s.push_str("endsolid cube\n");
        let d = tempfile::tempdir().unwrap();
        let p = write(d.path(), "cube.stl", s.as_bytes());
        let m = load_mesh_file(&p, "cube", LoadOptions::default()).unwrap();
        assert_eq!((m.vertices.len(), m.triangles.len()), (8, 12));
    }

    #[test]
    fn ascii_ply_with_quads_is_read() {
        let mut s = String::from(
            "ply\nformat ascii 1.0\nelement vertex 8\nproperty float x\nproperty float y\n\
             property float z\nelement face 6\nproperty list uchar int vertex_indices\nend_header\n",
        );
        for l in CUBE_OBJ.lines().filter(|l| l.starts_with("v ")) {
            s.push_str(&l[2..]);
            s.push('\n');
        }
        for l in CUBE_OBJ.lines().filter(|l| l.starts_with("f ")) {
            let idx: Vec<i64> = l[2..].split(' ').map(|x| x.parse::<i64>().unwrap() - 1).collect();
            s.push_str(&format!("4 {} {} {} {}\n", idx[0], idx[1], idx[2], idx[3]));
        }
        let d = tempfile::tempdir().unwrap();
        let p = write(d.path(), "cube.ply", s.as_bytes());
        let m = load_mesh_file(&p, "cube", LoadOptions::default()).unwrap();
        assert_eq!(m.triangles.len(), 12);
        assert!(m.is_closed());
    }

    #[test]
    fn bad_files_name_the_file() {
        let d = tempfile::tempdir().unwrap();
        let missing = d.path().join("nope.obj");
        let e = load_mesh_file(&missing, "n", LoadOptions::default()).unwrap_err();
        assert!(matches!(e, MeshError::Io { .. }));
        assert!(e.to_string().contains("nope.obj"), "{e}");

        let p = write(d.path(), "empty.obj", b"");
        let e = load_mesh_file(&p, "e", LoadOptions::default()).unwrap_err();
        assert!(matches!(e, MeshError::Empty { .. }), "{e}");
        assert!(e.to_string().contains("empty.obj"), "{e}");

        let p = write(d.path(), "junk.stl", b"\x00\x01garbage");
        let e = load_mesh_file(&p, "j", LoadOptions::default()).unwrap_err();
        assert!(e.to_string().contains("junk.stl"), "{e}");

        let p = write(d.path(), "junk.ply", b"not a ply file\n");
        let e = load_mesh_file(&p, "j", LoadOptions::default()).unwrap_err();
        assert!(matches!(e, MeshError::Parse { format: "PLY", .. }), "{e}");

        let p = write(d.path(), "a.gltf", b"{}");
        let e = load_mesh_file(&p, "a", LoadOptions::default()).unwrap_err();
        assert!(matches!(e, MeshError::UnsupportedFormat { .. }), "{e}");

        let p = write(d.path(), "nan.obj", b"v 0 0 0\nv nan 0 0\nv 0 1 0\nf 1 2 3\n");
        let e = load_mesh_file(&p, "n", LoadOptions::default()).unwrap_err();
        assert!(matches!(e, MeshError::NonFinite { index: 1, .. }), "{e}");
    }

    #[test]
    fn open_obj_warns() {
        let open: String = CUBE_OBJ.lines().take(13).map(|l| format!("{l}\n")).collect();
        let d = tempfile::tempdir().unwrap();
        let p = write(d.path(), "open.obj", open.as_bytes());
        let m = load_mesh_file(&p, "o", LoadOptions::default()).unwrap();
        assert!(m.warnings.iter().any(|w| matches!(w, MeshWarning::Open { .. })));
    }
}
