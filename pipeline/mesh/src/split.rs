//! The fixed object-disjoint split behind the picking benchmark's *unseen* objects.
//!
//! The paper picks *unknown* objects. To measure that, the objects of each class are split
//! once, by hand, into two halves of the same kinds of shapes: the **benchmark half** the
//! picking benchmark draws its scenes from, and the **training half** a model that must not
//! see them trains on (`suction generate --hold-out-benchmark`, which adds the benchmark half
//! to `meshes.exclude`). Each half has boxes, cans or cylinders, round fruit or balls and
//! irregular tools, so that neither half is easier by construction:
//!
//! | class | benchmark half | training half |
//! |---|---|---|
//! | YCB (Levels 4–6) | 002 master chef can, 004 sugar box, 006 mustard bottle, 008 pudding box, 010 potted meat can, 011 banana, 014 lemon, 016 pear, 018 plum, 021 bleach cleanser, 025 mug, 035 power drill, 054 softball, 057 racquetball, 077 Rubik's cube | 003 cracker box, 005 tomato soup can, 007 tuna fish can, 009 gelatin box, 013 apple, 015 peach, 017 orange, 019 pitcher base, 024 bowl, 029 plate, 036 wood block, 053 mini soccer ball, 055 baseball, 062 dice, 065-a cups |
//! | built-in (Levels 1–3) | box 120×80×30, box 200×40×40, cylinder r60 h20, sphere r60, capsule r25 l120, rounded box | box 60³, box 50×50×150, cylinder r35 h100, sphere r40, ellipsoid, cone, and the bumpy and dented variants |
//!
//! Whether a model has seen an object is decided by the mesh's SHA-256 against its
//! dataset's `_meshes.json`, not by these names: the split is how to get an unseen model, the
//! hash is how the benchmark checks it.

use crate::library::scan_folder;
use crate::{MeshError, MeshSet, procedural};

/// The YCB objects of the benchmark half (all in [`crate::ycb::PAPER_OBJECTS`]).
pub const BENCHMARK_YCB: [&str; 15] = [
    "002_master_chef_can",
    "004_sugar_box",
    "006_mustard_bottle",
    "008_pudding_box",
    "010_potted_meat_can",
    "011_banana",
    "014_lemon",
    "016_pear",
    "018_plum",
    "021_bleach_cleanser",
    "025_mug",
    "035_power_drill",
    "054_softball",
    "057_racquetball",
    "077_rubiks_cube",
];

/// The built-in shapes of the benchmark half (basic shapes of Levels 1–3).
pub const BENCHMARK_BUILTIN: [&str; 6] = [
    "box_120x80x30",
    "box_200x40x40",
    "cylinder_r60_h20",
    "sphere_r60",
    "capsule_r25_l120",
    "rounded_box_100x70x50_r12",
];

/// Which objects a benchmark draws or a dataset keeps.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Half {
    /// Every object.
    #[default]
    All,
    /// The benchmark half.
    Benchmark,
    /// The training half (everything not in the benchmark half).
    Training,
}

impl Half {
    /// Its name in configs and on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Half::All => "all",
            Half::Benchmark => "benchmark",
            Half::Training => "training",
        }
    }

    /// The half of a name.
    pub fn parse(s: &str) -> Option<Self> {
        [Half::All, Half::Benchmark, Half::Training].into_iter().find(|h| h.name() == s)
    }

    /// Whether the mesh called `name` belongs to this half.
    pub fn contains(self, name: &str) -> bool {
        match self {
            Half::All => true,
            Half::Benchmark => in_benchmark_half(name),
            Half::Training => !in_benchmark_half(name),
        }
    }
}

/// Whether the mesh called `name` is in the benchmark half (by its
/// [`base_name`](crate::library::base_name): `procedural/capsule_r25_l120` is).
pub fn in_benchmark_half(name: &str) -> bool {
    let name = crate::library::base_name(name);
    BENCHMARK_YCB.contains(&name) || BENCHMARK_BUILTIN.contains(&name)
}

/// The names a dataset excludes to keep the benchmark half unseen (`meshes.exclude`).
pub fn benchmark_exclusions() -> Vec<String> {
    BENCHMARK_YCB.iter().chain(BENCHMARK_BUILTIN.iter()).map(|s| s.to_string()).collect()
}

/// The names a dataset of the mesh source `set` excludes to keep only the benchmark half
/// (`suction generate --benchmark-objects-only`): every mesh of the source outside that half.
/// A fresh dataset of these objects measures a held-out model on objects it never saw.
pub fn training_half_exclusions(set: &MeshSet) -> Result<Vec<String>, MeshError> {
    let names: Vec<String> = match set {
        MeshSet::Builtin => procedural::builtin_names().into_iter().map(String::from).collect(),
        MeshSet::Folder(dir) => scan_folder(dir)?.into_iter().map(|e| e.name).collect(),
    };
    Ok(names.into_iter().filter(|n| !in_benchmark_half(n)).collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keeping_the_benchmark_half_excludes_every_other_built_in_shape() {
        let excluded = training_half_exclusions(&MeshSet::Builtin).unwrap();
        for name in procedural::builtin_names() {
            assert_eq!(
                excluded.iter().any(|e| e == name),
                !BENCHMARK_BUILTIN.contains(&name),
                "{name}"
            );
        }
        assert!(in_benchmark_half("procedural/capsule_r25_l120"));
        assert!(!in_benchmark_half("procedural/box_60x60x60"));
        let missing = training_half_exclusions(&MeshSet::Folder("/no/such/folder".into()));
        assert!(matches!(missing, Err(MeshError::MissingFolder { .. })));
    }

    #[test]
    fn the_halves_split_each_class_in_two() {
        for o in BENCHMARK_YCB {
            assert!(crate::ycb::PAPER_OBJECTS.contains(&o), "{o} is not a paper object");
        }
        let training: Vec<_> =
            crate::ycb::PAPER_OBJECTS.iter().filter(|o| Half::Training.contains(o)).collect();
        assert_eq!(training.len(), 15);
        for o in BENCHMARK_BUILTIN {
            assert!(crate::procedural::builtin(o).is_some(), "{o} is not a built-in shape");
        }
        let basic: Vec<_> = crate::procedural::builtin_set()
            .into_iter()
            .filter(|m| !m.name.starts_with("bumpy_") && !m.name.starts_with("dented_"))
            .collect();
        assert_eq!(basic.len(), 12);
        assert_eq!(basic.iter().filter(|m| Half::Training.contains(&m.name)).count(), 6);
        assert_eq!(Half::parse("benchmark"), Some(Half::Benchmark));
        assert_eq!(benchmark_exclusions().len(), 21);
    }
}
