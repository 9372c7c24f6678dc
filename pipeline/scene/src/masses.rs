//! Object masses: what each object of a scene weighs, and where the number comes from.
//!
//! In this order, the first that has the mesh wins:
//! 1. **given**: a user's table (`suction scene generate --masses FILE`, JSON or TOML, mesh
//!    name → kg; the picking benchmark's `bench.toml` `[masses]`);
//! 2. **published**: the YCB object set's published mass ([`PUBLISHED_YCB_G`]);
//! 3. **density**: the mesh's volume × a density by class: [`SOLID_DENSITY`] for the
//!    built-in shapes (solid blocks, as heavy as wood), [`HOLLOW_DENSITY`] for any other mesh
//!    (household objects: the YCB set's own median of mass over volume).

use crate::SceneError;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::Path;
use suction_grasp::MeshModel;
use suction_schema::FileError;

/// The published masses (grams) of the 30 paper objects, as sold (filled cans and bottles):
/// B. Calli et al., "Benchmarking in Manipulation Research: Using the Yale-CMU-Berkeley Object
/// and Model Set", IEEE Robotics & Automation Magazine 22(3), 2015, the object set's mass
/// table (also carried in DeepMind's dm_robotics YCB props). Other sources disagree for a few
/// objects (re-weighed sets: the pitcher base 200 g, the power drill 1,710 g, the Rubik's cube
/// 106 g, the mustard bottle 404 g); give a table to use those.
pub const PUBLISHED_YCB_G: [(&str, f64); 30] = [
    ("002_master_chef_can", 414.0),
    ("003_cracker_box", 411.0),
    ("004_sugar_box", 514.0),
    ("005_tomato_soup_can", 349.0),
    ("006_mustard_bottle", 603.0),
    ("007_tuna_fish_can", 171.0),
    ("008_pudding_box", 187.0),
    ("009_gelatin_box", 97.0),
    ("010_potted_meat_can", 370.0),
    ("011_banana", 66.0),
    ("013_apple", 68.0),
    ("014_lemon", 29.0),
    ("015_peach", 33.0),
    ("016_pear", 49.0),
    ("017_orange", 47.0),
    ("018_plum", 25.0),
    ("019_pitcher_base", 178.0),
    ("021_bleach_cleanser", 1131.0),
    ("024_bowl", 147.0),
    ("025_mug", 118.0),
    ("029_plate", 279.0),
    ("035_power_drill", 895.0),
    ("036_wood_block", 729.0),
    ("053_mini_soccer_ball", 123.0),
    ("054_softball", 191.0),
    ("055_baseball", 148.0),
    ("057_racquetball", 41.0),
    ("062_dice", 5.2),
    ("065-a_cups", 13.0),
    ("077_rubiks_cube", 94.0),
];

/// Density of the built-in shapes (kg/m³): they are solid blocks, and this is the density of
/// the one solid YCB object, the wood block (its published 729 g over its 1,578.5 cm³ mesh
/// volume: 462 kg/m³), so a basic shape weighs what a wooden block of its shape would.
pub const SOLID_DENSITY: f64 = 460.0;

/// Density of any other mesh with no published mass (kg/m³): household objects are shells,
/// boxes, bottles and plastic fruit, whose published mass over mesh volume spans 70 kg/m³ (the
/// pitcher base) to 1,200 kg/m³ (the bleach bottle, the die); this is the median of the 29
/// paper objects other than the wood block (`cargo test -p suction-scene
/// effective_densities -- --ignored --nocapture` prints them). That it comes out near solid
/// wood is a coincidence of the set: the spread, not the median, is what a prior gets wrong.
pub const HOLLOW_DENSITY: f64 = 450.0;

/// Where a mass came from.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case", tag = "source")]
pub enum MassSource {
    /// The user's table.
    Given,
    /// [`PUBLISHED_YCB_G`].
    Published,
    /// Volume × this density (kg/m³).
    Density {
        /// kg/m³.
        kg_m3: f64,
    },
}

/// The published mass of a YCB object (kg), if it has one.
pub fn published_kg(name: &str) -> Option<f64> {
    PUBLISHED_YCB_G.iter().find(|(n, _)| *n == name).map(|(_, g)| g / 1000.0)
}

/// Whether a mesh with this hash is one of the built-in shapes (by content, so a user's file
/// that happens to share a built-in's name is not one). The set is built once per process.
fn is_builtin(sha256: &str) -> bool {
    static HASHES: std::sync::OnceLock<Vec<String>> = std::sync::OnceLock::new();
    HASHES
        .get_or_init(|| {
            suction_mesh::procedural::builtin_set().into_iter().map(|m| m.sha256).collect()
        })
        .iter()
        .any(|h| h == sha256)
}

/// A user's masses (mesh name → kg), consulted before the published table.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(transparent)]
pub struct Masses(pub BTreeMap<String, f64>);

impl Masses {
    /// Reads a mass table: JSON (`{"mesh": kg, …}`) for a `.json` file, TOML (`mesh = kg`)
    /// otherwise. Every mass must be a positive number of kilograms.
    pub fn read(path: &Path) -> Result<Self, SceneError> {
        let text = std::fs::read_to_string(path).map_err(|source| FileError::io(path, source))?;
        let is_json = path.extension().is_some_and(|e| e.eq_ignore_ascii_case("json"));
        let map: BTreeMap<String, f64> = if is_json {
            serde_json::from_str(&text).map_err(|e| {
                FileError::format(path, format!("not a JSON mass table (mesh name → kg): {e}"))
            })?
        } else {
            toml::from_str(&text).map_err(|e| {
                FileError::format(path, format!("not a TOML mass table (mesh = kg): {e}"))
            })?
        };
        if let Some((name, kg)) = map.iter().find(|(_, kg)| !(kg.is_finite() && **kg > 0.0)) {
            return Err(FileError::format(
                path,
                format!("{name}: mass {kg} kg; masses are positive kilograms"),
            )
            .into());
        }
        Ok(Self(map))
    }

    /// The mass of `model` (kg) and where it came from: given, published or by density.
    pub fn of(&self, model: &MeshModel) -> (f64, MassSource) {
        let name = model.mesh.name.as_str();
        if let Some(&kg) = self.0.get(name) {
            return (kg, MassSource::Given);
        }
        if let Some(kg) = published_kg(suction_mesh::library::base_name(name)) {
            return (kg, MassSource::Published);
        }
        let kg_m3 = if is_builtin(&model.mesh.sha256) { SOLID_DENSITY } else { HOLLOW_DENSITY };
        (crate::volume(model) * kg_m3, MassSource::Density { kg_m3 })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use suction_mesh::{LoadOptions, MeshLibrary, MeshSet};

    #[test]
    fn every_paper_object_has_a_published_mass() {
        for o in suction_mesh::ycb::PAPER_OBJECTS {
            let kg = published_kg(o).unwrap_or_else(|| panic!("{o} has no published mass"));
            assert!(kg > 0.004 && kg < 1.2, "{o}: {kg} kg");
        }
        assert_eq!(published_kg("019_pitcher_base"), Some(0.178));
        assert_eq!(published_kg("box_60x60x60"), None);
    }

    /// Prints the published mass over the mesh volume of each YCB object (the densities'
    /// source); run with `--ignored --nocapture` (stderr) where `../shared/meshes/ycb` exists.
    #[test]
    #[ignore]
    fn effective_densities_of_the_ycb_objects() {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/meshes/ycb");
        let lib = MeshLibrary::load(&MeshSet::Folder(dir), LoadOptions::default(), &[]).unwrap();
        let mut ratios = Vec::new();
        for m in lib.meshes {
            let Some(kg) = published_kg(&m.name) else { continue };
            let model = MeshModel::new(m).unwrap();
            let v = crate::volume(&model);
            eprintln!(
                "{:<24} {:>7.1} g {:>9.1} cm³ {:>7.0} kg/m³",
                model.mesh.name,
                kg * 1e3,
                v * 1e6,
                kg / v
            );
            ratios.push(kg / v);
        }
        ratios.sort_by(f64::total_cmp);
        eprintln!("median {:.0} kg/m³ over {}", ratios[ratios.len() / 2], ratios.len());
    }
}
