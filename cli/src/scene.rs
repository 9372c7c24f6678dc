//! `suction scene`: make a picking scene and render it to the planner's inputs.

use anyhow::{Result, bail};
use std::io::Write;
use std::path::PathBuf;
use suction_scene::{
    Camera, GenerateConfig, Level, Masses, RenderConfig, SceneFile, generate, render, write_render,
};

#[derive(clap::Subcommand)]
pub enum Command {
    /// A seeded scene at one of the paper's clutter levels (Table 2): 1–3 basic shapes, 4–6
    /// YCB objects; 1 and 4 independent (stable poses, none touching), 2 and 5 single layer
    /// (touching, none on another), 3 and 6 multi layer (dropped and settled by rigid-body
    /// physics into a pile). Same seed, same bytes (on one build and platform).
    ///
    /// Example: suction scene generate --level 6 --seed 1 --out s.json
    Generate(GenerateArgs),
    /// Render a scene file from a Kinect-v2-like camera 1 m above the table: depth.png (16-bit
    /// mm), intrinsics.json, extrinsics.json (camera to world) and cloud.ply (camera frame).
    ///
    /// Example: suction scene render s.json --out s/
    Render(RenderArgs),
}

#[derive(clap::Args)]
pub struct GenerateArgs {
    /// Clutter level 1–6 (the paper's Table 2).
    #[arg(long)]
    level: u8,
    /// The seed.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// `builtin` (basic shapes) or a mesh folder. Default: builtin for levels 1–3; for 4–6
    /// meshes/ycb (what `make meshes` writes) when present, else ../shared/meshes/ycb.
    #[arg(long)]
    meshes: Option<String>,
    /// Masses of your own objects (kg by mesh name), JSON (`{"box": 0.3}`) or TOML
    /// (`box = 0.3`). Meshes it does not name weigh their published YCB mass, else volume ×
    /// 460 kg/m³ (built-in shapes: solid wood) or 450 kg/m³ (other meshes: the YCB objects'
    /// median). The scene file
    /// records each object's mass and its source.
    #[arg(long, value_name = "FILE")]
    masses: Option<PathBuf>,
    /// Objects per scene, `MIN-MAX` (default by level: 5-8 independent, 8-12 single layer,
    /// 10-15 multi layer); fewer when they do not fit.
    #[arg(long)]
    objects: Option<String>,
    /// The scene file to write.
    #[arg(long)]
    out: PathBuf,
}

#[derive(clap::Args)]
pub struct RenderArgs {
    /// The scene file.
    scene: PathBuf,
    /// The folder to write into.
    #[arg(long)]
    out: PathBuf,
    /// Read the meshes from this folder instead of the one the scene records.
    #[arg(long)]
    meshes: Option<PathBuf>,
    /// Camera height above the table (metres).
    #[arg(long, default_value_t = 1.0)]
    height: f64,
    /// Depth noise at 1 m (mm RMS); 0 renders exact depths (still rounded to whole mm).
    #[arg(long, default_value_t = 1.5)]
    noise_mm: f64,
    /// Seed of the sensor noise.
    #[arg(long, default_value_t = 0)]
    seed: u64,
}

pub fn run(c: Command) -> Result<()> {
    match c {
        Command::Generate(a) => {
            let Some(level) = Level::from_number(a.level) else {
                bail!("--level {}: levels are 1–6", a.level)
            };
            let meshes = a.meshes.unwrap_or_else(|| match level.typical() {
                false => "builtin".into(),
                true if std::path::Path::new("meshes/ycb").is_dir() => "meshes/ycb".into(),
                true => "../shared/meshes/ycb".into(),
            });
            let mut cfg = GenerateConfig::new(level, a.seed, &meshes);
            if let Some(objects) = &a.objects {
                let Some((lo, hi)) = objects.split_once('-') else {
                    bail!("--objects {objects:?}: expected MIN-MAX, e.g. 5-8")
                };
                let (lo, hi): (usize, usize) = (lo.trim().parse()?, hi.trim().parse()?);
                if lo == 0 || lo > hi {
                    bail!("--objects {lo}-{hi}: need 1 ≤ MIN ≤ MAX");
                }
                cfg.objects = [lo, hi];
            }
            if let Some(path) = &a.masses {
                cfg.masses = Masses::read(path)?;
            }
            let scene = generate(&cfg)?;
            scene.write(&a.out)?;
            let kg: f64 = scene.objects.iter().map(|o| o.mass_kg).sum();
            writeln!(
                std::io::stdout(),
                "{}: level {}, {} objects ({}), {kg:.3} kg in all",
                a.out.display(),
                scene.level,
                scene.objects.len(),
                scene.meshes
            )?;
        }
        Command::Render(a) => {
            let file = SceneFile::read(&a.scene)?;
            let scene = file.load(a.meshes.as_deref())?;
            let cfg =
                RenderConfig { noise_mm_at_1m: a.noise_mm, seed: a.seed, ..Default::default() };
            let r = render(&scene, &Camera::overhead(a.height), &cfg)?;
            write_render(&r, &a.out)?;
            writeln!(
                std::io::stdout(),
                "{}: depth.png, intrinsics.json, extrinsics.json, cloud.ply ({} points)",
                a.out.display(),
                r.cloud.points.len()
            )?;
        }
    }
    Ok(())
}
