//! `suction meshes …`: list and check a mesh library, export the built-in set, write a family of
//! random primitives, fetch YCB.

use anyhow::{Context, Result, bail};
use clap::Subcommand;
use std::io::Write;
use std::path::{Path, PathBuf};
use suction_mesh::{LoadOptions, MeshLibrary, MeshSet, procedural, ycb};

#[derive(Subcommand)]
pub enum Command {
    /// Load and validate every mesh of a library; print one line per mesh (and warnings).
    List {
        /// `builtin` (the procedural set) or a folder of OBJ/STL/PLY files or YCB objects.
        #[arg(long, default_value = "builtin")]
        meshes: String,
        /// Multiply coordinates by this (0.001 for files in millimetres).
        #[arg(long, default_value_t = 1.0)]
        scale: f64,
    },
    /// Write the built-in procedural meshes as OBJ files (the exact geometry and hashes the
    /// dataset uses).
    Export {
        /// Destination folder.
        dir: PathBuf,
    },
    /// Write COUNT primitives of random kind and size as OBJ files: boxes, cylinders, capsules,
    /// spheres, ellipsoids, cones and rounded boxes of 12–150 mm, each drawn from (seed, index),
    /// named `family<seed>_<index>_<kind and size>`. Put them in a mesh folder beside others to
    /// train on more shapes than the fixed built-in set (the benchmark's basic levels use the
    /// built-ins, never a family). `make meshes` writes the defaults' 60 into meshes/family,
    /// the family the `scenes-mix` recipe was measured with.
    ///
    /// Example: suction meshes family meshes/family --count 60 --seed 1
    Family {
        /// Destination folder.
        dir: PathBuf,
        /// How many primitives.
        #[arg(long, default_value_t = 60)]
        count: usize,
        /// The family's seed.
        #[arg(long, default_value_t = 1)]
        seed: u64,
    },
    /// Download the YCB google_16k meshes of the paper-like list (30 objects) from the
    /// official YCB source into DEST (skips objects already there).
    FetchYcb {
        /// Destination folder.
        #[arg(long, default_value = "meshes/ycb")]
        dest: PathBuf,
        /// Base URL of the YCB data.
        #[arg(long, default_value = ycb::YCB_BASE_URL)]
        base_url: String,
    },
}

pub fn run(cmd: Command) -> Result<()> {
    match cmd {
        Command::List { meshes, scale } => {
            let lib = MeshLibrary::load(&MeshSet::parse(&meshes), LoadOptions { scale }, &[])?;
            let mut out = std::io::stdout().lock();
            writeln!(
                out,
                "{:<36} {:>9} {:>9}  {:<26} sha256",
                "mesh", "vertices", "triangles", "extent (mm)"
            )?;
            for m in &lib.meshes {
                let (lo, hi) = m.bounds();
                let e = (hi - lo) * 1000.0;
                let extent = format!("{:.1}x{:.1}x{:.1}", e.x, e.y, e.z);
                writeln!(
                    out,
                    "{:<36} {:>9} {:>9}  {:<26} {}",
                    m.name,
                    m.vertices.len(),
                    m.triangles.len(),
                    extent,
                    &m.sha256[..16]
                )?;
                for w in &m.warnings {
                    eprintln!("warning: {}: {w}", m.name);
                }
            }
            Ok(())
        }
        Command::Export { dir } => write_objs(&dir, procedural::builtin_set(), true),
        Command::Family { dir, count, seed } => {
            if count == 0 {
                bail!("--count 0: a family needs at least one primitive");
            }
            write_objs(&dir, procedural::family(seed, count), false)?;
            eprintln!("wrote {count} primitives of family {seed} into {}", dir.display());
            Ok(())
        }
        Command::FetchYcb { dest, base_url } => {
            eprintln!(
                "downloading {} YCB objects from {base_url} into {}",
                ycb::PAPER_OBJECTS.len(),
                dest.display()
            );
            ycb::download(&base_url, &ycb::PAPER_OBJECTS, &dest, |id, fetched| {
                eprintln!("{} {id}", if fetched { "fetched" } else { "present" });
            })
            .context("hint: the YCB server must be reachable; on an offline machine use the built-in meshes")?;
            Ok(())
        }
    }
}

/// Writes each mesh as `dir/<name>.obj` (to a temporary file, then renamed).
fn write_objs(dir: &Path, meshes: Vec<suction_mesh::Mesh>, each: bool) -> Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    for m in meshes {
        let path = dir.join(format!("{}.obj", m.name));
        let tmp = path.with_extension("obj.tmp");
        std::fs::write(&tmp, m.to_obj()).with_context(|| format!("writing {}", tmp.display()))?;
        std::fs::rename(&tmp, &path).with_context(|| format!("writing {}", path.display()))?;
        if each {
            eprintln!("wrote {}", path.display());
        }
    }
    Ok(())
}
