//! The pinhole camera: intrinsics, extrinsics, depth images and their deprojection.
//!
//! One definition serves the planner's depth input and the scene renderer's output, so a depth
//! image and the PLY rendered with it deproject to the same points, bit for bit: depth is
//! stored in whole millimetres (16-bit PNG), and [`depth_to_cloud`] turns each valid pixel
//! into an `f32` camera-frame point exactly as the renderer writes its PLY.
//!
//! Frames: the camera frame is OpenCV's (x right, y down, z forward along the optical axis,
//! metres). Extrinsics map camera to world, with world z up and the table below the objects.

use crate::cloud::PointCloud;
use crate::error::SensorError;
use parry3d_f64::glamx::{DMat3, DMat4, DVec3};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// Pinhole intrinsics in pixels. Reads the plain keys or the autolab `.intr` names
/// (`_fx`, `_fy`, `_cx`, `_cy`, `_width`, `_height`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Intrinsics {
    /// Focal length along x (pixels).
    #[serde(alias = "_fx")]
    pub fx: f64,
    /// Focal length along y (pixels).
    #[serde(alias = "_fy")]
    pub fy: f64,
    /// Principal point x (pixels).
    #[serde(alias = "_cx")]
    pub cx: f64,
    /// Principal point y (pixels).
    #[serde(alias = "_cy")]
    pub cy: f64,
    /// Image width (pixels).
    #[serde(alias = "_width")]
    pub width: u32,
    /// Image height (pixels).
    #[serde(alias = "_height")]
    pub height: u32,
}

impl Intrinsics {
    /// A Kinect v2 depth camera (512 × 424, about 70° × 60°), the paper's sensor class.
    pub const KINECT_V2: Self =
        Self { fx: 365.0, fy: 365.0, cx: 255.5, cy: 211.5, width: 512, height: 424 };

    /// An Intel RealSense D435's depth stream at 640 × 480 (about 80° × 64°; its factory
    /// calibration is within a few pixels of these).
    pub const REALSENSE_D435: Self =
        Self { fx: 385.0, fy: 385.0, cx: 319.5, cy: 239.5, width: 640, height: 480 };

    /// Reads intrinsics JSON and checks the values.
    pub fn read(path: &Path) -> Result<Self, SensorError> {
        let text = std::fs::read(path).map_err(|e| SensorError::io(path, e))?;
        let intr: Self = serde_json::from_slice(&text).map_err(|e| {
            SensorError::format(
                path,
                format!(
                    "not intrinsics JSON {{\"fx\",\"fy\",\"cx\",\"cy\",\"width\",\"height\"}}: {e}"
                ),
            )
        })?;
        intr.check().map_err(|p| SensorError::format(path, p))?;
        Ok(intr)
    }

    fn check(&self) -> Result<(), String> {
        let finite = [self.fx, self.fy, self.cx, self.cy].iter().all(|v| v.is_finite());
        if !finite || self.fx <= 0.0 || self.fy <= 0.0 {
            return Err(format!(
                "focal lengths must be positive and finite, got fx {} fy {}",
                self.fx, self.fy
            ));
        }
        if self.width == 0 || self.height == 0 {
            return Err(format!("image size {}×{} is empty", self.width, self.height));
        }
        Ok(())
    }

    /// The camera-frame point of pixel `(u, v)` (column, row) at depth `z` metres.
    #[inline]
    pub fn deproject(&self, u: usize, v: usize, z: f64) -> [f32; 3] {
        let x = (u as f64 - self.cx) / self.fx * z;
        let y = (v as f64 - self.cy) / self.fy * z;
        [x as f32, y as f32, z as f32]
    }

    /// The ray direction (not normalised, z = 1) through pixel `(u, v)`.
    #[inline]
    pub fn ray(&self, u: usize, v: usize) -> DVec3 {
        DVec3::new((u as f64 - self.cx) / self.fx, (v as f64 - self.cy) / self.fy, 1.0)
    }

    /// The pixel (fractional column, row) a camera-frame point projects to.
    pub fn project(&self, p: DVec3) -> (f64, f64) {
        (self.fx * p.x / p.z + self.cx, self.fy * p.y / p.z + self.cy)
    }
}

/// A rigid transform `p ↦ R p + t` (camera to world, or any frame to another).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rigid {
    /// Rotation.
    pub rotation: DMat3,
    /// Translation (metres).
    pub translation: DVec3,
}

impl Rigid {
    /// The identity.
    pub const IDENTITY: Self = Self { rotation: DMat3::IDENTITY, translation: DVec3::ZERO };

    /// Applies the transform to a point.
    #[inline]
    pub fn point(&self, p: DVec3) -> DVec3 {
        self.rotation * p + self.translation
    }

    /// Applies the rotation to a direction.
    #[inline]
    pub fn direction(&self, d: DVec3) -> DVec3 {
        self.rotation * d
    }

    /// The inverse transform.
    pub fn inverse(&self) -> Self {
        let rt = self.rotation.transpose();
        Self { rotation: rt, translation: -(rt * self.translation) }
    }

    /// The 4 × 4 matrix, rows first.
    pub fn to_rows(&self) -> [[f64; 4]; 4] {
        let m = DMat4::from_mat3_translation(self.rotation, self.translation);
        let c = m.to_cols_array_2d();
        std::array::from_fn(|r| std::array::from_fn(|k| c[k][r]))
    }

    /// From a 4 × 4 matrix given rows first; the rotation part must be orthonormal.
    pub fn from_rows(rows: [[f64; 4]; 4]) -> Result<Self, NotARigidMotion> {
        if rows.iter().flatten().any(|v| !v.is_finite()) {
            return Err(NotARigidMotion::NonFinite);
        }
        if rows[3] != [0.0, 0.0, 0.0, 1.0] {
            return Err(NotARigidMotion::LastRow(rows[3]));
        }
        let col = |k: usize| DVec3::new(rows[0][k], rows[1][k], rows[2][k]);
        let rotation = DMat3::from_cols(col(0), col(1), col(2));
        let err = (rotation.transpose() * rotation - DMat3::IDENTITY).to_cols_array();
        if err.iter().any(|e| e.abs() > 1e-4) || rotation.determinant() < 0.0 {
            return Err(NotARigidMotion::NotARotation);
        }
        Ok(Self { rotation, translation: col(3) })
    }

    /// Reads a camera-to-world 4 × 4 JSON matrix: `[[…],[…],[…],[…]]` rows first, 16 numbers,
    /// or `{"matrix": …}` holding either.
    pub fn read(path: &Path) -> Result<Self, SensorError> {
        #[derive(Deserialize)]
        #[serde(untagged)]
        enum Form {
            Rows([[f64; 4]; 4]),
            Flat([f64; 16]),
            Wrapped { matrix: Box<Form> },
        }
        fn rows(f: Form) -> [[f64; 4]; 4] {
            match f {
                Form::Rows(r) => r,
                Form::Flat(v) => std::array::from_fn(|r| std::array::from_fn(|k| v[4 * r + k])),
                Form::Wrapped { matrix } => rows(*matrix),
            }
        }
        let text = std::fs::read(path).map_err(|e| SensorError::io(path, e))?;
        let form: Form = serde_json::from_slice(&text).map_err(|e| {
            SensorError::format(path, format!("not a 4×4 camera-to-world matrix (rows first): {e}"))
        })?;
        Self::from_rows(rows(form)).map_err(|p| SensorError::format(path, p.to_string()))
    }
}

/// Why a 4 × 4 matrix is not a camera pose (a rotation and a translation).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum NotARigidMotion {
    /// A NaN or infinite entry.
    #[error("the matrix has a non-finite entry")]
    NonFinite,
    /// The last row is not `[0, 0, 0, 1]`.
    #[error("the last row must be [0, 0, 0, 1], got {0:?}")]
    LastRow([f64; 4]),
    /// The upper-left block is not orthonormal with determinant +1.
    #[error("the upper-left 3×3 block is not a rotation (orthonormal, det +1)")]
    NotARotation,
}

/// A depth image in metres, row-major; `0` or NaN marks a pixel without a reading.
#[derive(Debug, Clone, PartialEq)]
pub struct DepthImage {
    /// Width (pixels).
    pub width: u32,
    /// Height (pixels).
    pub height: u32,
    /// Depth along the optical axis (metres), `width × height` values.
    pub metres: Vec<f32>,
}

impl DepthImage {
    /// Reads a 16-bit grayscale PNG (value × `depth_scale` = metres; 0.001 for millimetres)
    /// or a float32 `.npy` in metres, by extension.
    pub fn read(path: &Path, depth_scale: f64) -> Result<Self, SensorError> {
        let ext = crate::extension(path);
        match ext.as_str() {
            "png" => read_depth_png(path, depth_scale),
            "npy" => read_depth_npy(path),
            _ => Err(SensorError::format(
                path,
                "a depth image must be .png (16-bit, mm) or .npy (float32, metres)",
            )),
        }
    }

    /// Writes a 16-bit PNG of whole millimetres (0: no reading), atomically.
    pub fn write_png_mm(&self, path: &Path) -> Result<(), SensorError> {
        let mut data = Vec::with_capacity(self.metres.len() * 2);
        for &m in &self.metres {
            let mm = whole_mm(m);
            data.extend_from_slice(&mm.to_be_bytes());
        }
        let mut bytes = Vec::new();
        {
            let mut enc = png::Encoder::new(&mut bytes, self.width, self.height);
            enc.set_color(png::ColorType::Grayscale);
            enc.set_depth(png::BitDepth::Sixteen);
            let mut w = enc.write_header().map_err(|e| SensorError::format(path, e.to_string()))?;
            w.write_image_data(&data).map_err(|e| SensorError::format(path, e.to_string()))?;
        }
        crate::write_file(path, &bytes)
    }

    /// Rounds every depth to whole millimetres, as the PNG stores it.
    pub fn quantize_mm(&mut self) {
        self.quantize(1);
    }

    /// Rounds every depth to a multiple of `step_mm` whole millimetres (a coarser sensor's
    /// depth unit; still exactly what the 16-bit PNG stores).
    pub fn quantize(&mut self, step_mm: u16) {
        let step = u32::from(step_mm.max(1));
        for m in &mut self.metres {
            let mm = u32::from(whole_mm(*m));
            let q = ((mm + step / 2) / step * step).min(65535);
            *m = (q as f64 / 1000.0) as f32;
        }
    }
}

/// A depth in metres as the 16-bit PNG stores it: whole millimetres, 0 for no reading.
fn whole_mm(m: f32) -> u16 {
    if m.is_finite() && m > 0.0 { (m as f64 * 1000.0).round().min(65535.0) as u16 } else { 0 }
}

/// A decoded PNG: size, bit depth, colour type and samples widened to u16.
struct Gray {
    width: u32,
    height: u32,
    samples: Vec<u16>,
}

fn read_gray_png(path: &Path, want16: bool) -> Result<Gray, SensorError> {
    let bytes = std::fs::read(path).map_err(|e| SensorError::io(path, e))?;
    let dec = png::Decoder::new(std::io::Cursor::new(bytes));
    let mut reader =
        dec.read_info().map_err(|e| SensorError::format(path, format!("not a PNG: {e}")))?;
    let size =
        reader.output_buffer_size().ok_or_else(|| SensorError::format(path, "image too large"))?;
    let mut buf = vec![0; size];
    let info = reader
        .next_frame(&mut buf)
        .map_err(|e| SensorError::format(path, format!("corrupt PNG: {e}")))?;
    if info.color_type != png::ColorType::Grayscale {
        return Err(SensorError::format(
            path,
            format!("expected a single-channel (grayscale) image, found {:?}", info.color_type),
        ));
    }
    let samples: Vec<u16> = match info.bit_depth {
        png::BitDepth::Sixteen => buf[..info.line_size * info.height as usize]
            .chunks_exact(info.line_size)
            .flat_map(|row| {
                row[..2 * info.width as usize]
                    .chunks_exact(2)
                    .map(|b| u16::from_be_bytes([b[0], b[1]]))
            })
            .collect(),
        png::BitDepth::Eight if !want16 => buf[..info.line_size * info.height as usize]
            .chunks_exact(info.line_size)
            .flat_map(|row| row[..info.width as usize].iter().map(|&b| b as u16))
            .collect(),
        d => {
            let need = if want16 { "16-bit (depth in mm)" } else { "8- or 16-bit" };
            return Err(SensorError::format(
                path,
                format!("expected a {need} grayscale PNG, found {d:?}-bit"),
            ));
        }
    };
    Ok(Gray { width: info.width, height: info.height, samples })
}

fn read_depth_png(path: &Path, depth_scale: f64) -> Result<DepthImage, SensorError> {
    if !(depth_scale.is_finite() && depth_scale > 0.0) {
        return Err(SensorError::Setting {
            name: "depth-scale",
            value: depth_scale.to_string(),
            problem: "must be positive (0.001 for a PNG in mm)",
        });
    }
    let g = read_gray_png(path, true)?;
    let metres = g.samples.iter().map(|&v| (v as f64 * depth_scale) as f32).collect();
    Ok(DepthImage { width: g.width, height: g.height, metres })
}

fn read_depth_npy(path: &Path) -> Result<DepthImage, SensorError> {
    let bytes = std::fs::read(path).map_err(|e| SensorError::io(path, e))?;
    let npy = npyz::NpyFile::new(&bytes[..])
        .map_err(|e| SensorError::format(path, format!("not a .npy file: {e}")))?;
    let shape = npy.shape().to_vec();
    let [h, w] = shape[..] else {
        return Err(SensorError::format(
            path,
            format!("expected a 2-D (height, width) array, found shape {shape:?}"),
        ));
    };
    if npy.order() != npyz::Order::C {
        return Err(SensorError::format(
            path,
            "Fortran-order arrays are not supported; save with np.ascontiguousarray",
        ));
    }
    let metres: Vec<f32> = npy
        .into_vec::<f32>()
        .map_err(|e| SensorError::format(path, format!("expected float32 depth in metres: {e}")))?;
    Ok(DepthImage { width: w as u32, height: h as u32, metres })
}

/// Reads a mask PNG (8- or 16-bit grayscale, nonzero keeps the pixel) of the given size.
pub fn read_mask(path: &Path, width: u32, height: u32) -> Result<Vec<bool>, SensorError> {
    let g = read_gray_png(path, false)?;
    if (g.width, g.height) != (width, height) {
        return Err(SensorError::format(
            path,
            format!("mask is {}×{}, the depth image {width}×{height}", g.width, g.height),
        ));
    }
    Ok(g.samples.iter().map(|&v| v != 0).collect())
}

/// The camera-frame cloud of a depth image: one point per pixel with a positive, finite depth
/// (and a set mask bit), in row-major pixel order.
pub fn depth_to_cloud(
    depth: &DepthImage,
    intr: &Intrinsics,
    mask: Option<&[bool]>,
    source: &Path,
) -> Result<PointCloud, SensorError> {
    if (depth.width, depth.height) != (intr.width, intr.height) {
        return Err(SensorError::format(
            source,
            format!(
                "depth image is {}×{} but the intrinsics say {}×{}",
                depth.width, depth.height, intr.width, intr.height
            ),
        ));
    }
    let w = depth.width as usize;
    let mut points = Vec::with_capacity(depth.metres.len());
    for (k, &z) in depth.metres.iter().enumerate() {
        if !(z.is_finite() && z > 0.0) || mask.is_some_and(|m| !m[k]) {
            continue;
        }
        points.push(intr.deproject(k % w, k / w, z as f64));
    }
    PointCloud::new(points, source.display().to_string())
}
