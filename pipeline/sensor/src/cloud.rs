//! Point clouds in and out: PLY (ASCII and binary, via `ply-rs-bw`, the crate the mesh loader
//! uses) and PCD (ASCII and binary, via `pcd-rs`). Points are `f32` metres, as sensors give
//! them; anything not finite is dropped on the way in.

use crate::error::SensorError;
use std::path::Path;

/// A point cloud in one frame (metres).
#[derive(Debug, Clone, PartialEq)]
pub struct PointCloud {
    /// The points, in the order read.
    pub points: Vec<[f32; 3]>,
    /// Where they came from (a path or a name), for messages.
    pub source: String,
}

impl PointCloud {
    /// Keeps the finite points; an empty result is an error naming `source`.
    pub fn new(points: Vec<[f32; 3]>, source: String) -> Result<Self, SensorError> {
        let points: Vec<[f32; 3]> =
            points.into_iter().filter(|p| p.iter().all(|v| v.is_finite())).collect();
        if points.is_empty() {
            return Err(SensorError::EmptyCloud { source_name: source });
        }
        Ok(Self { points, source })
    }

    /// Reads `.ply` or `.pcd`, multiplying coordinates by `scale` (1 for metres, 0.001 for mm).
    pub fn read(path: &Path, scale: f64) -> Result<Self, SensorError> {
        if !(scale.is_finite() && scale > 0.0) {
            return Err(SensorError::Setting {
                name: "scale",
                value: scale.to_string(),
                problem: "must be positive (0.001 for a cloud in mm)",
            });
        }
        let mut points = match crate::extension(path).as_str() {
            "ply" => read_ply(path)?,
            "pcd" => read_pcd(path)?,
            _ => return Err(SensorError::format(path, "a point cloud must be .ply or .pcd")),
        };
        if scale != 1.0 {
            for p in &mut points {
                for v in p.iter_mut() {
                    *v = (*v as f64 * scale) as f32;
                }
            }
        }
        Self::new(points, path.display().to_string())
    }

    /// Writes a binary little-endian PLY of `x y z` floats, atomically.
    pub fn write_ply(&self, path: &Path) -> Result<(), SensorError> {
        let header = format!(
            "ply\nformat binary_little_endian 1.0\ncomment suction: camera-frame points, metres\n\
             element vertex {}\nproperty float x\nproperty float y\nproperty float z\nend_header\n",
            self.points.len()
        );
        let mut bytes = Vec::with_capacity(header.len() + 12 * self.points.len());
        bytes.extend_from_slice(header.as_bytes());
        for p in &self.points {
            for v in p {
                bytes.extend_from_slice(&v.to_le_bytes());
            }
        }
        crate::write_file(path, &bytes)
    }
}

fn read_ply(path: &Path) -> Result<Vec<[f32; 3]>, SensorError> {
    use ply_rs_bw::parser::Parser;
    use ply_rs_bw::ply::{DefaultElement, Property};
    let bytes = std::fs::read(path).map_err(|e| SensorError::io(path, e))?;
    let ply = Parser::<DefaultElement>::new()
        .read_ply(&mut std::io::Cursor::new(bytes))
        .map_err(|e| SensorError::format(path, format!("not a readable PLY: {e}")))?;
    let Some(vertices) = ply.payload.get("vertex") else {
        return Err(SensorError::format(path, "no `vertex` element"));
    };
    let scalar = |p: &Property| -> Option<f32> {
        Some(match *p {
            Property::Float(v) => v,
            Property::Double(v) => v as f32,
            Property::Short(v) => v as f32,
            Property::UShort(v) => v as f32,
            Property::Int(v) => v as f32,
            Property::UInt(v) => v as f32,
            _ => return None,
        })
    };
    let mut points = Vec::with_capacity(vertices.len());
    for (i, v) in vertices.iter().enumerate() {
        let c = |k: &str| {
            v.get(k).and_then(scalar).ok_or_else(|| {
                SensorError::format(path, format!("vertex {i} has no numeric `{k}`"))
            })
        };
        points.push([c("x")?, c("y")?, c("z")?]);
    }
    Ok(points)
}

fn read_pcd(path: &Path) -> Result<Vec<[f32; 3]>, SensorError> {
    let reader = pcd_rs::DynReader::open(path)
        .map_err(|e| SensorError::format(path, format!("not a readable PCD: {e}")))?;
    let names: Vec<String> =
        reader.meta().field_defs.iter().map(|f| f.name.to_ascii_lowercase()).collect();
    let at = |k: &str| names.iter().position(|n| n == k);
    let (Some(ix), Some(iy), Some(iz)) = (at("x"), at("y"), at("z")) else {
        return Err(SensorError::format(
            path,
            format!("needs fields x y z, has {}", names.join(" ")),
        ));
    };
    let mut points = Vec::new();
    for (i, rec) in reader.enumerate() {
        let rec = rec.map_err(|e| SensorError::format(path, format!("point {i}: {e}")))?;
        let get = |k: usize| rec.0.get(k).and_then(|f| f.to_value::<f32>()).unwrap_or(f32::NAN);
        points.push([get(ix), get(iy), get(iz)]);
    }
    Ok(points)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ply_round_trip_and_non_finite_points_are_dropped() {
        let d = tempfile::tempdir().unwrap();
        let path = d.path().join("c.ply");
        let c = PointCloud::new(
            vec![[0.0, 1.0, 2.0], [f32::NAN, 0.0, 0.0], [0.5, -0.25, 1.0]],
            "t".into(),
        )
        .unwrap();
        assert_eq!(c.points.len(), 2);
        c.write_ply(&path).unwrap();
        let back = PointCloud::read(&path, 1.0).unwrap();
        assert_eq!(back.points, c.points);
        let mm = PointCloud::read(&path, 0.001).unwrap();
        assert!((mm.points[0][2] - 0.002).abs() < 1e-9);
    }

    #[test]
    fn ascii_ply_and_ascii_pcd_are_read() {
        let d = tempfile::tempdir().unwrap();
        let ply = d.path().join("a.ply");
        std::fs::write(&ply, "ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nproperty float y\nproperty float z\nproperty float nx\nproperty float ny\nproperty float nz\nend_header\n0 0 1 0 0 1\n0.1 0 1 0 0 1\n").unwrap();
        assert_eq!(
            PointCloud::read(&ply, 1.0).unwrap().points,
            vec![[0.0, 0.0, 1.0], [0.1, 0.0, 1.0]]
        );
        let pcd = d.path().join("a.pcd");
        std::fs::write(&pcd, "VERSION .7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 2\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS 2\nDATA ascii\n0 0 1\n0.1 0 1\n").unwrap();
        assert_eq!(
            PointCloud::read(&pcd, 1.0).unwrap().points,
            vec![[0.0, 0.0, 1.0], [0.1, 0.0, 1.0]]
        );
    }

    #[test]
    fn bad_clouds_get_errors_naming_the_file() {
        let d = tempfile::tempdir().unwrap();
        let junk = d.path().join("junk.ply");
        std::fs::write(&junk, "not a ply").unwrap();
        let e = PointCloud::read(&junk, 1.0).unwrap_err().to_string();
        assert!(e.contains("junk.ply"), "{e}");
        let nan = d.path().join("nan.ply");
        PointCloud { points: vec![[f32::NAN; 3]], source: String::new() }.write_ply(&nan).unwrap();
        let e = PointCloud::read(&nan, 1.0).unwrap_err();
        assert!(matches!(e, SensorError::EmptyCloud { .. }), "{e}");
        assert!(
            PointCloud::read(&d.path().join("x.xyz"), 1.0)
                .unwrap_err()
                .to_string()
                .contains(".ply or .pcd")
        );
    }
}
