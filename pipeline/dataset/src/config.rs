//! Dataset configs (TOML) and the named presets.
//!
//! A config says which meshes, how many examples, how they are sharded and split, and the
//! generator's physics and sampling (every constant of the metric). The resolved config is
//! written beside the shards as `_config.toml`; a folder never mixes two configs.

use serde::{Deserialize, Serialize};
use suction_schema::InvalidConfig;

/// Why a config text was refused.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// Not TOML, an unknown key, or a value of the wrong type.
    #[error(transparent)]
    Parse(#[from] toml::de::Error),
    /// A value out of range.
    #[error(transparent)]
    Invalid(#[from] InvalidConfig),
}
use suction_grasp::{GeneratorConfig, MetricConfig, PatchConfig, SamplingConfig};
use suction_mesh::ycb;
use suction_scene::examples::ScenesConfig;

/// A dataset: what to generate and how to store it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DatasetConfig {
    /// Dataset name (the default output folder is `shards/<name>`).
    pub name: String,
    /// Dataset seed: every random draw derives from (seed, example index).
    pub seed: u64,
    /// Number of examples.
    pub examples: u64,
    /// Rows per shard (the last shard may hold fewer).
    pub rows_per_shard: u64,
    /// Rows per Parquet row group.
    pub row_group_rows: u64,
    /// Where the meshes come from.
    pub meshes: MeshesConfig,
    /// The train/test assignment.
    #[serde(default)]
    pub split: SplitConfig,
    /// Label physics.
    #[serde(default)]
    pub metric: MetricConfig,
    /// Patch rendering.
    #[serde(default)]
    pub patch: PatchConfig,
    /// Example sampling.
    #[serde(default)]
    pub sampling: SamplingConfig,
    /// Where examples come from: one object alone (`objects`, the default) or rendered scenes
    /// of the planner's candidates (`scenes`; `sampling` and `patch` then do not apply).
    #[serde(default, skip_serializing_if = "Source::is_objects")]
    pub source: Source,
    /// With `source = "scenes"`: the share of slots (of `scenes.examples_per_scene` examples
    /// each, drawn per slot from the seed) the object source fills instead, with the examples
    /// of the same ids an object dataset of this config would hold: one folder, one schema,
    /// both sources (the `scenes-mix` preset: a half).
    #[serde(default, skip_serializing_if = "is_zero")]
    pub object_share: f64,
    /// The scene source's settings (`source = "scenes"`; its defaults when absent).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub scenes: Option<ScenesConfig>,
}

fn is_zero(x: &f64) -> bool {
    *x == 0.0
}

/// Where a dataset's examples come from.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Source {
    /// One object alone under the generator's orthographic ray grid (Algorithm 1).
    #[default]
    Objects,
    /// The planner's candidates on rendered scenes, labelled on the true scene
    /// ([`suction_scene::examples`]).
    Scenes,
}

impl Source {
    fn is_objects(&self) -> bool {
        *self == Self::Objects
    }
}

/// The mesh library of a dataset.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MeshesConfig {
    /// `"builtin"` for the procedural set, or a folder of mesh files or YCB objects.
    pub source: String,
    /// Factor applied to file coordinates (0.001 for millimetres).
    #[serde(default = "one")]
    pub scale: f64,
    /// Meshes left out, by name or id prefix (`"012"` drops `012_strawberry`), of the whole
    /// name or its last part (`"box_60x60x60"` drops `procedural/box_60x60x60`).
    #[serde(default)]
    pub exclude: Vec<String>,
}

fn one() -> f64 {
    1.0
}

/// How rows are split into train and test.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SplitConfig {
    /// `example`: each example independently; `mesh`: whole meshes held out.
    pub by: SplitBy,
    /// Share of test examples (or meshes).
    pub test_fraction: f64,
    /// With `by = "mesh"`: the test meshes; empty means a deterministic choice of about
    /// `test_fraction` of them.
    pub test_meshes: Vec<String>,
}

impl Default for SplitConfig {
    fn default() -> Self {
        Self { by: SplitBy::Example, test_fraction: 0.09, test_meshes: Vec::new() }
    }
}

/// The unit of the train/test split.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum SplitBy {
    /// Per example.
    Example,
    /// Per mesh.
    Mesh,
}

/// The names of the presets.
pub const PRESETS: [&str; 5] = ["paper", "default", "tiny", "scenes", "scenes-mix"];

impl suction_schema::preset::Preset for DatasetConfig {
    const KIND: &'static str = "dataset";
    const PRESETS: &'static [&'static str] = &PRESETS;
    fn preset(name: &str) -> Option<Self> {
        Self::preset(name)
    }
    fn parse(text: &str) -> Result<Self, Box<dyn std::error::Error + Send + Sync>> {
        Ok(Self::from_toml(text)?)
    }
}

impl DatasetConfig {
    /// A named preset: `paper` (2.3 M examples from the paper-like YCB list in
    /// `meshes/ycb`), `default` (the same on the built-in procedural meshes), `tiny` (the
    /// same physics, 3,000 examples in shards of 1,000 rows, for tests) or `scenes` (2.3 M
    /// scene examples of the paper's meshes: the planner's candidates on rendered scenes at
    /// Levels 1–6, [`ScenesConfig`]'s defaults) or `scenes-mix` (the same with half of its
    /// slots the `paper` preset's object examples and robust labels of a 1 mm positioning
    /// error on the scene rows: the training mix).
    pub fn preset(name: &str) -> Option<Self> {
        let base = Self {
            name: name.into(),
            seed: 0,
            examples: 2_300_000,
            rows_per_shard: 10_000,
            row_group_rows: 2_500,
            meshes: MeshesConfig { source: "builtin".into(), scale: 1.0, exclude: Vec::new() },
            split: SplitConfig::default(),
            metric: MetricConfig::default(),
            patch: PatchConfig::default(),
            sampling: SamplingConfig::default(),
            source: Source::Objects,
            object_share: 0.0,
            scenes: None,
        };
        match name {
            "paper" => Some(Self {
                meshes: MeshesConfig {
                    source: "meshes/ycb".into(),
                    scale: 1.0,
                    exclude: ycb::PAPER_EXCLUDED.iter().map(|s| s.to_string()).collect(),
                },
                ..base
            }),
            "default" => Some(base),
            "tiny" => {
                Some(Self { examples: 3_000, rows_per_shard: 1_000, row_group_rows: 500, ..base })
            }

            "scenes" => Some(Self {
                meshes: MeshesConfig {
                    source: "meshes/ycb".into(),
                    scale: 1.0,
                    exclude: ycb::PAPER_EXCLUDED.iter().map(|s| s.to_string()).collect(),
                },
                source: Source::Scenes,
                scenes: Some(ScenesConfig::default()),
                ..base
            }),
            // Half scenes, half the `paper` preset's object examples, and the scene rows'
            // robust labels: with random primitives among the meshes they raised the picking
            // benchmark's success per attempt in three trainings (train/README.md, "Robust
            // labels, with more shapes"). They cost a third of the scene source's speed, so
            // the `scenes` preset leaves them out.
            "scenes-mix" => Some(Self {
                name: name.into(),
                object_share: 0.5,
                scenes: Some(ScenesConfig { robust_offset_mm: 1.0, ..ScenesConfig::default() }),
                ..Self::preset("scenes").expect("a preset")
            }),
            _ => None,
        }
    }

    /// Parses a TOML config.
    pub fn from_toml(text: &str) -> Result<Self, ConfigError> {
        let c: Self = toml::from_str(text)?;
        c.validate()?;
        Ok(c)
    }

    /// The config as TOML (the form written beside the shards).
    pub fn to_toml(&self) -> String {
        toml::to_string(self).expect("a config always serializes")
    }

    /// Checks every field; the message names the field.
    pub fn validate(&self) -> Result<(), InvalidConfig> {
        if self.examples == 0 {
            return Err(InvalidConfig::new("examples", "must be >= 1"));
        }
        if self.rows_per_shard == 0 || self.row_group_rows == 0 {
            return Err(InvalidConfig::new("rows_per_shard and row_group_rows", "must be >= 1"));
        }
        if self.shard_count() > 99_999 {
            return Err(InvalidConfig::new(
                "rows_per_shard",
                format!("gives {} shards, too many (at most 99,999): raise it", self.shard_count()),
            ));
        }
        if !(self.meshes.scale.is_finite() && self.meshes.scale > 0.0) {
            return Err(InvalidConfig::new(
                "meshes.scale",
                format!("must be > 0, got {}", self.meshes.scale),
            ));
        }
        if !(0.0..1.0).contains(&self.split.test_fraction) {
            return Err(InvalidConfig::new(
                "split.test_fraction",
                format!("must be in [0, 1), got {}", self.split.test_fraction),
            ));
        }
        if let Some((name, problem)) = self.scenes.as_ref().and_then(|c| c.problem()) {
            return Err(InvalidConfig::new(format!("scenes.{name}"), problem));
        }
        if !(0.0..=1.0).contains(&self.object_share)
            || (self.object_share > 0.0 && self.source != Source::Scenes)
        {
            return Err(InvalidConfig::new(
                "object_share",
                format!(
                    "must be in [0, 1], and only with source = \"scenes\"; got {}",
                    self.object_share
                ),
            ));
        }
        if self.source == Source::Scenes {
            let per = self.scenes_config().examples_per_scene as u64;
            if !self.rows_per_shard.is_multiple_of(per) {
                return Err(InvalidConfig::new(
                    "rows_per_shard",
                    format!(
                        "must be a multiple of scenes.examples_per_scene ({per}), so no scene is split between shards; got {}",
                        self.rows_per_shard
                    ),
                ));
            }
        }
        self.generator().validate()
    }

    /// What the examples are, in a sentence (the model card's `data`): the sources, their
    /// shares and why the mix.
    pub fn sources(&self) -> String {
        let objects = "the object source (one object alone under the generator's ray grid, the paper's Algorithm 1)";
        let robust = match self.scenes_config().robust_offset_mm {
            d if d > 0.0 => format!(", and again {d} mm around each for the robust labels"),
            _ => String::new(),
        };
        let scenes = format!(
            "the scene source (the planner's own candidates and patches on rendered scenes at Levels 1-6, camera drawn per scene, labelled on the true scene with the lift{robust})"
        );
        match (self.source, self.object_share) {
            (Source::Objects, _) => format!("{objects}, 100 %"),
            (Source::Scenes, s) if s <= 0.0 => format!("{scenes}, 100 %"),
            (Source::Scenes, s) => format!(
                "{scenes}, {:.0} %, and {objects}, {:.0} %: the scenes teach the camera, the clutter and the neighbours the planner meets; the object rows keep what the object source alone reaches on fresh object rows",
                100.0 * (1.0 - s),
                100.0 * s
            ),
        }
    }

    /// The scene source's settings (its defaults when the config has none).
    pub fn scenes_config(&self) -> ScenesConfig {
        self.scenes.clone().unwrap_or_default()
    }

    /// The generator's part of the config.
    pub fn generator(&self) -> GeneratorConfig {
        GeneratorConfig {
            seed: self.seed,
            metric: self.metric.clone(),
            patch: self.patch.clone(),
            sampling: self.sampling.clone(),
        }
    }

    /// Number of shards.
    pub fn shard_count(&self) -> u64 {
        self.examples.div_ceil(self.rows_per_shard)
    }

    /// The examples of shard `k`.
    pub fn shard_rows(&self, k: u64) -> std::ops::Range<u64> {
        let start = k * self.rows_per_shard;
        start..(start + self.rows_per_shard).min(self.examples)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn presets_round_trip_through_toml() {
        for p in PRESETS {
            let c = DatasetConfig::preset(p).unwrap();
            c.validate().unwrap();
            assert_eq!(DatasetConfig::from_toml(&c.to_toml()).unwrap(), c);
        }
        assert_eq!(DatasetConfig::preset("paper").unwrap().shard_count(), 230);
        assert!(DatasetConfig::preset("nope").is_none());
    }

    #[test]
    fn the_training_mix_makes_robust_labels_and_the_card_sentence_says_so() {
        let c = DatasetConfig::preset("scenes-mix").unwrap();
        assert_eq!(c.scenes_config().robust_offset_mm, 1.0);
        assert!(c.to_toml().contains("robust_offset_mm = 1.0"));
        assert!(c.sources().contains("1 mm around each for the robust labels"));
        let plain = DatasetConfig::preset("scenes").unwrap();
        assert!(!plain.sources().contains("robust") && !plain.to_toml().contains("robust"));
    }

    #[test]
    fn bad_configs_name_the_field() {
        let mut c = DatasetConfig::preset("tiny").unwrap();
        c.sampling.radius_mm = [30.0, 10.0];
        assert_eq!(c.validate().unwrap_err().field, "sampling.radius_mm");
        let t = DatasetConfig::preset("tiny")
            .unwrap()
            .to_toml()
            .replace("seed = 0", "seed = 0\nsed = 1");
        assert!(
            DatasetConfig::from_toml(&t).unwrap_err().to_string().contains("sed"),
            "unknown keys are refused"
        );
    }

    #[test]
    fn shards_cover_the_examples() {
        let c = DatasetConfig { examples: 2_500, ..DatasetConfig::preset("tiny").unwrap() };
        assert_eq!(c.shard_count(), 3);
        assert_eq!(c.shard_rows(2), 2_000..2_500);
    }
}
