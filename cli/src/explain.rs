//! `suction explain`: one grasp, every number behind its label.

use anyhow::{Context, Result, bail};
use std::io::Write;
use std::path::{Path, PathBuf};
use suction_grasp::MetricConfig;
use suction_grasp::explain::explain;
use suction_grasp::math::{Pose, Quat, Radius, Vec2, Vector};
use suction_grasp::scene::MeshModel;
use suction_mesh::{LoadOptions, load_mesh_file, procedural};

#[derive(clap::Args)]
pub struct Args {
    /// A mesh file (OBJ, STL, PLY) or the name of a built-in shape (see `suction meshes list`).
    #[arg(long)]
    mesh: String,
    /// Multiply the file's coordinates by this (0.001 for millimetres).
    #[arg(long, default_value_t = 1.0)]
    scale: f64,
    /// Rotation of the mesh as a unit quaternion `w,x,y,z` (a row's `pose_quat`).
    #[arg(long, value_parser = floats::<4>, default_value = "1,0,0,0")]
    quat: [f64; 4],
    /// Translation `x,y,z` in metres (a row's `pose_translation`). Default: the translation
    /// that rests the rotated mesh on the table, centre of mass over the origin.
    #[arg(long, value_parser = floats::<3>)]
    translation: Option<[f64; 3]>,
    /// Grasp centre `x,y` in metres, in the posed (gripper) frame.
    #[arg(long, value_parser = floats::<2>)]
    center: [f64; 2],
    /// Cup radius in millimetres.
    #[arg(long)]
    radius_mm: f64,
    /// A TOML file whose `[metric]` table overrides the metric constants (a dataset's
    /// `_config.toml` works).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Print JSON instead of text.
    #[arg(long)]
    json: bool,
}

fn floats<const N: usize>(s: &str) -> Result<[f64; N], String> {
    let v: Vec<f64> = s
        .split(',')
        .map(|x| x.trim().parse::<f64>().map_err(|e| format!("{x:?}: {e}")))
        .collect::<Result<_, _>>()?;
    v.try_into()
        .map_err(|v: Vec<f64>| format!("expected {N} comma-separated numbers, got {}", v.len()))
}

fn metric_config(path: Option<&Path>) -> Result<MetricConfig> {
    let Some(path) = path else { return Ok(MetricConfig::default()) };
    #[derive(serde::Deserialize)]
    struct File {
        #[serde(default)]
        metric: MetricConfig,
    }
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    // Other tables (the dataset's) are allowed; only [metric] is read.
    let value: toml::Table =
        text.parse().with_context(|| format!("{}: invalid TOML", path.display()))?;
    let metric = value.get("metric").cloned().unwrap_or(toml::Value::Table(Default::default()));
    let file: File = toml::Value::Table([("metric".to_string(), metric)].into_iter().collect())
        .try_into()
        .with_context(|| format!("{}: invalid [metric] table", path.display()))?;
    file.metric
        .validate()
        .map_err(anyhow::Error::msg)
        .with_context(|| path.display().to_string())?;
    Ok(file.metric)
}

pub fn run(a: Args) -> Result<()> {
    let cfg = metric_config(a.config.as_deref())?;
    let path = Path::new(&a.mesh);
    let mesh = if path.is_file() {
        let name = path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
        load_mesh_file(path, &name, LoadOptions { scale: a.scale })?
    } else if let Some(m) = procedural::builtin(&a.mesh) {
        m
    } else {
        bail!(
            "{:?} is neither a mesh file nor a built-in shape\nhint: built-in shapes are: {}",
            a.mesh,
            procedural::builtin_names().join(", ")
        );
    };
    for w in &mesh.warnings {
        eprintln!("warning: {}: {w}", mesh.name);
    }
    if !(a.radius_mm.is_finite() && a.radius_mm > 0.0) {
        bail!("--radius-mm must be a positive number, got {}", a.radius_mm);
    }
    let model = MeshModel::new(mesh)?;
    let [w, x, y, z] = a.quat;
    let q = Quat::from_xyzw(x, y, z, w);
    if (q.length() - 1.0).abs() > 1e-6 {
        bail!("--quat must be a unit quaternion (w,x,y,z); its norm is {}", q.length());
    }
    let pose = match a.translation {
        Some(t) => Pose::new(q, Vector::from_array(t)),
        None => model.rest_on_table(q),
    };
    let e = explain(&model, pose, Vec2::from_array(a.center), Radius::from_mm(a.radius_mm), &cfg)?;
    let mut out = std::io::stdout().lock();
    if a.json {
        serde_json::to_writer_pretty(&mut out, &e)?;
        writeln!(out)?;
    } else {
        write!(out, "{}", e.to_text())?;
    }
    Ok(())
}
