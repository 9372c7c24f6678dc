//! What a benchmark runs (`bench.toml`), and the version of the planners' rules its
//! episodes were played with.

use crate::episode::EpisodeConfig;
use crate::planners::PlannerKind;
use serde::{Deserialize, Serialize};
use suction_mesh::split::Half;
use suction_scene::Masses;

/// The config file inside a benchmark folder.
pub const CONFIG_FILE: &str = "bench.toml";

/// The version of the planners' rules: raised whenever a planner of this build would play a
/// finished episode differently (1: `cnnb-cl-surest` and `cnnb-cl-checked` take the sure
/// pick's 0.2 N tolerance instead of the surest of the whole top 10; 2: every planner centres
/// its patches on the surface's median height around the candidate,
/// `suction_plan::candidates::Cropper::crop_on_surface`; 3: `cnnb-cl-load`'s check adds the
/// cup's vacuum, friction and torsion limits on the patch's surface to the bending limit,
/// `suction_plan::load::LoadCheck::lift`; 4: the CNN planners stop at half of `F_N` by
/// default, [`crate::episode::MODEL_GIVE_UP_SHARE`]; 5: every planner remembers where its grasps
/// failed since the last success and tries elsewhere first,
/// [`suction_plan::PlanConfig::avoid_failed_mm`]; 6: the strategy chooses among the top k's
/// candidates that pass the load check while any does, `suction_plan::select::strategy_pool`,
/// which changes `cnnb-cl-load` alone; 7: a candidate near a failure ranks after every
/// candidate away from the failures, predicted to seal or not,
/// [`suction_plan::PlanConfig::failed_rank_last`]; 8: every planner but the oracle and the
/// ceiling moves its selected grasp onto the crest its cloud shows,
/// [`suction_plan::PlanConfig::refine_crest_mm`], and the ceiling tries each candidate whose
/// centre fails there too, [`crate::episode::first_success`]; 9: the failure memory keeps a
/// failed grasp past a success elsewhere until the surface there moves,
/// [`suction_plan::PlanConfig::forget_failures`]). A folder of another version is refused, so
/// its episodes never mix with this build's.
pub const PLANNER_RULES: u32 = 9;

/// The first rule version whose `bench.toml` states `[episode.give_up_share_of]`: an older
/// file without the table ran every planner at `give_up_share`.
const STATES_GIVE_UP_TABLE: u32 = 4;

/// What a benchmark runs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BenchConfig {
    /// Clutter levels (1–6).
    pub levels: Vec<u8>,
    /// Planners.
    pub planners: Vec<PlannerKind>,
    /// Episodes per (level, planner).
    pub episodes: u64,
    /// Seed of the scenes (and so of everything).
    pub seed: u64,
    /// Mesh set of the basic levels.
    pub basic_meshes: String,
    /// Mesh set of the typical levels.
    pub typical_meshes: String,
    /// The trained model's run folder, for the CNN planners.
    pub model: Option<String>,
    /// Per-episode settings.
    pub episode: EpisodeConfig,
    /// [`PLANNER_RULES`] of the build that ran it (0: before the field existed).
    #[serde(default)]
    pub planner_rules: u32,
    /// Which half of the objects the scenes draw from (`suction_mesh::split`): `benchmark`
    /// (the default; a model trained with `--hold-out-benchmark` has never seen them),
    /// `training` or `all`.
    #[serde(default)]
    pub objects: Half,
    /// Whether objects that fail the premise check (no grasp lifts them alone on the table in
    /// some resting pose; [`crate::premise`]) are kept out of the scenes.
    #[serde(default = "yes")]
    pub premise: bool,
    /// Every object's mass (kg by mesh name), recorded when the folder is made
    /// ([`suction_scene::masses`]: published YCB masses, else volume × a density by class);
    /// the scenes use exactly these.
    #[serde(default)]
    pub masses: Masses,
}

fn yes() -> bool {
    true
}

impl BenchConfig {
    /// Reads a `bench.toml`. A file of rule version 3 or older has no
    /// `[episode.give_up_share_of]` and means none: every planner played under
    /// `give_up_share` (the default table came with version 4).
    pub fn from_toml(text: &str) -> Result<Self, toml::de::Error> {
        let mut config: BenchConfig = toml::from_str(text)?;
        if config.planner_rules < STATES_GIVE_UP_TABLE {
            let doc: toml::Table = toml::from_str(text)?;
            let stated = doc
                .get("episode")
                .and_then(|e| e.as_table())
                .is_some_and(|e| e.contains_key("give_up_share_of"));
            if !stated {
                config.episode.give_up_share_of.clear();
            }
        }
        Ok(config)
    }

    /// This config with `other`'s levels, planners and episode count: what a benchmark may
    /// change and still resume, since those settings only say how many cells and episodes run.
    /// Masses may be added (the objects of a new level's class) but not changed.
    pub(super) fn with_extent_of(mut self, other: &BenchConfig) -> BenchConfig {
        self.levels.clone_from(&other.levels);
        self.planners.clone_from(&other.planners);
        self.episodes = other.episodes;
        if self.masses.0.iter().all(|(k, v)| other.masses.0.get(k) == Some(v)) {
            self.masses.clone_from(&other.masses);
        }
        self
    }

    /// The default budget: every level and planner, `episodes` each.
    pub fn new(levels: Vec<u8>, planners: Vec<PlannerKind>, episodes: u64) -> Self {
        Self {
            levels,
            planners,
            episodes,
            seed: 1,
            basic_meshes: "builtin".into(),
            typical_meshes: if std::path::Path::new("meshes/ycb").is_dir() {
                "meshes/ycb".into()
            } else {
                "../shared/meshes/ycb".into()
            },
            model: None,
            episode: EpisodeConfig::default(),
            planner_rules: PLANNER_RULES,
            objects: Half::Benchmark,
            premise: true,
            masses: Masses::default(),
        }
    }
}
