//! Training configs (TOML) and presets.

use serde::{Deserialize, Serialize};
use suction_schema::InvalidConfig;

/// The architecture family (Section 3.3 of the paper).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModelConfig {
    /// Width factor `c`: channels are `c × [16, 16, 32, 32, 32, 32, 16]`.
    pub width: i64,
    /// 2D kernel size `k` (odd: 3, 5, 7).
    pub kernel: i64,
    /// ResNet units `u` (depth = 3 + 2u; u = 2 is the paper's 7 layers).
    pub units: i64,
    /// How the last layer reads the reduced features (the paper leaves it open).
    #[serde(default, skip_serializing_if = "Readout::is_mean")]
    pub readout: Readout,
    /// Whether the linear layer also reads [`crate::model::READOUT_SUMMARIES`] summaries of the
    /// patch's height inside the cup (plane and quadratic fit residuals, the ring's range,
    /// the height's extremes; [`crate::model::patch_summaries`]). They are invariant under the
    /// patch's 8 symmetries, so augmentation and symmetric scoring see the same values.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub summaries: bool,
}

impl ModelConfig {
    /// Width `c`, kernel `k` and `u` units, with the mean readout.
    pub const fn new(width: i64, kernel: i64, units: i64) -> Self {
        Self { width, kernel, units, readout: Readout::Mean, summaries: false }
    }
}

impl Default for ModelConfig {
    /// The paper's final model: c = 4, k = 3, u = 2.
    fn default() -> Self {
        Self::new(4, 3, 2)
    }
}

/// `c=2, k=3, u=2`, and the readout when it is not the mean.
impl std::fmt::Display for ModelConfig {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "c={}, k={}, u={}", self.width, self.kernel, self.units)?;
        if self.readout == Readout::Flatten {
            write!(f, ", flatten readout")?;
        }
        if self.summaries {
            write!(f, ", patch summaries")?;
        }
        Ok(())
    }
}

/// How the network's linear layer reads the 31 positions the 1D reduction leaves.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Readout {
    /// The mean over the positions: where a feature sits reaches the output only through the
    /// patch's x, y channels.
    #[default]
    Mean,
    /// Every position's features: the layer knows where on the patch a feature sits, and the
    /// seal depends on the surface under the cup's ring, not on the centre.
    Flatten,
}

impl Readout {
    fn is_mean(&self) -> bool {
        *self == Readout::Mean
    }
}

/// Where training runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum DeviceChoice {
    /// CUDA when libtorch sees a GPU, else the CPU.
    Auto,
    /// The CPU.
    Cpu,
    /// The first CUDA device.
    Cuda,
}

/// A `--device` value that is not `auto`, `cpu` or `cuda`.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{0:?}: expected auto, cpu or cuda")]
pub struct UnknownDevice(pub String);

impl std::str::FromStr for DeviceChoice {
    type Err = UnknownDevice;

    /// `auto`, `cpu` or `cuda` (what `--device` and `device =` take).
    fn from_str(s: &str) -> Result<Self, UnknownDevice> {
        match s {
            "auto" => Ok(Self::Auto),
            "cpu" => Ok(Self::Cpu),
            "cuda" => Ok(Self::Cuda),
            other => Err(UnknownDevice(other.into())),
        }
    }
}

impl std::fmt::Display for DeviceChoice {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Self::Auto => "auto",
            Self::Cpu => "cpu",
            Self::Cuda => "cuda",
        })
    }
}

/// A training run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrainConfig {
    /// Run name (default output `runs/<name>`).
    pub name: String,
    /// Seed of weight initialisation and data order.
    pub seed: u64,
    /// The network.
    pub model: ModelConfig,
    /// Epochs.
    pub epochs: u32,
    /// Training examples per epoch (`0`: every training row).
    pub examples_per_epoch: u64,
    /// Batch size.
    pub batch_size: usize,
    /// Adam learning rate.
    pub lr: f64,
    /// Adam β1, β2.
    pub betas: [f64; 2],
    /// Epochs (1-based) after which the learning rate is multiplied by `lr_gamma`.
    pub lr_milestones: Vec<u32>,
    /// Learning-rate decay factor.
    pub lr_gamma: f64,
    /// Rows in the shuffle buffer.
    pub shuffle_buffer: usize,
    /// Test rows evaluated each epoch, and the cap on validation rows (`0`: all).
    pub eval_examples: u64,
    /// Relative error (Eq. 6) is taken over examples whose true quality is at least this (N).
    pub relative_error_floor: f32,
    /// Device.
    pub device: DeviceChoice,
    /// CPU threads for libtorch (`0`: libtorch's default).
    pub threads: i32,
    /// Data-parallel CPU workers, each training a slice of every batch on its share of
    /// libtorch's threads ([`crate::parallel`]; `0`: [`crate::parallel::auto_workers`], one
    /// per thread up to 4; `1`: no split, all the threads share each operation).
    #[serde(default, skip_serializing_if = "is_zero_usize")]
    pub workers: usize,
    /// Empty (the default): regression on the quality. Otherwise a classifier into
    /// `len + 1` ordered quality classes: class `ℓ(q)` = how many thresholds `q` reaches (`q >= t`), so
    /// `[3, 10]` gives class 0 for `q < 3 N`, 1 for `3 <= q < 10`, 2 for `q >= 10` (lower is
    /// better, as for the quality). Trained with cross-entropy; it predicts the arg-max class.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub class_thresholds: Vec<f32>,
    /// How the network sees the patch and what it predicts (the training recipe).
    #[serde(default)]
    pub recipe: Recipe,
    /// Gradient-boosted trees fitted beside the network once it is trained and mixed into
    /// every score of the saved model ([`crate::trees`], `trees.json`; the mix's metrics on
    /// the test split go into the model card). Absent: the network alone. The `default`
    /// preset fits them: with them its model meets the training targets on fresh datasets, the
    /// network alone misses regret@1 on about half of them (`docs/experiments.md`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub trees: Option<TreeSettings>,
}

/// What the network is shown.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum InputMode {
    /// The patch in mm, standardised per channel (the first models).
    #[default]
    Mm,
    /// The patch in cup radii: every value divided by the radius estimated from the patch's
    /// own x, y channels, z clipped to `±3 r`, then standardised. The metric is scale-free in
    /// `r` (every strain, limit and the noise are relative to it), so this removes a nuisance
    /// the network would otherwise have to learn.
    CupRadii,
}

/// What the network predicts.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum Head {
    /// One value: the quality, trained with MSE on the standardised quality.
    #[default]
    Quality,
    /// Two values: a seal logit trained with BCE on `sealed_fraction`, and the mean quality
    /// of the sealed rotations `q_s` (trained on rows that seal at least once, weighted by
    /// `sealed_fraction`). The label is exactly `(1 − p) F_N + p q_s`, so the prediction is
    /// `(1 − p̂) F_N + p̂ q̂_s`. Separates "does it seal" from "how well", which a single
    /// MSE head mixes up (most of its loss is the 35 N rows).
    SealQuality,
}

/// The target transform of the quality head.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum Target {
    /// The quality in N.
    #[default]
    Linear,
    /// `ln(1 + q)`: resolves the good end (0–5 N), where a planner chooses.
    Log,
}

/// The learning-rate schedule.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum Schedule {
    /// `lr × lr_gamma^(milestones passed)`, per epoch.
    #[default]
    Step,
    /// Linear warm-up over `warmup_fraction` of the steps, then cosine to zero, per batch.
    Cosine,
}

/// The training recipe: input, head, schedule and regularisation. The defaults reproduce the
/// first models (mm input, one MSE head, step schedule).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Recipe {
    /// Input representation.
    pub input: InputMode,
    /// Output head (a classifier, `class_thresholds` set, has its own and ignores this).
    pub head: Head,
    /// Target transform of the quality head.
    pub target: Target,
    /// Learning-rate schedule.
    pub schedule: Schedule,
    /// Share of all steps spent warming up (cosine schedule).
    pub warmup_fraction: f64,
    /// Gradient clipping: the largest global gradient norm (`0`: off).
    pub grad_clip: f64,
    /// Random symmetries of the square patch (the 8 of the dihedral group: quarter turns and
    /// mirrors), which leave the label unchanged (see `augment`).
    pub augment: bool,
    /// Share of the training split held out as the validation split (chosen by example id),
    /// used for model selection, early stopping and the convergence flag. Never the test split.
    pub validation_fraction: f64,
    /// Early stopping: stop after this many epochs without a better validation loss (`0`: off).
    pub patience: u32,
    /// A run has converged when its last epoch improved the validation loss by less than this
    /// share (or it stopped early).
    pub plateau_tolerance: f64,
    /// Weight of a pairwise ranking term on the combined prediction (seal head only; `0`:
    /// off). See `RankTerm` in `run.rs`: a planner only uses the order of the best grasps, which
    /// the per-row losses optimise only indirectly.
    #[serde(skip_serializing_if = "is_zero")]
    pub rank_weight: f64,
    /// The ranking term only ranks pairs whose better row's true quality is below this (N):
    /// the good end, where a planner chooses.
    #[serde(skip_serializing_if = "is_default_rank_below")]
    pub rank_below: f64,
    /// Let the ranking term's gradient reach the seal head too (`false`: the seal probability
    /// enters the order but is detached, and the seal head is trained by its BCE alone).
    /// Through the seal head the term ranks the best grasps better, and makes the seal
    /// overconfident on some that leak: `docs/experiments.md` (ablation rows I and J).
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub rank_through_seal: bool,
    /// Weight of the seal head's BCE against the quality head's MSE (seal head only; `1`:
    /// the plain sum).
    #[serde(skip_serializing_if = "is_one")]
    pub seal_weight: f64,
    /// Weight of a per-row term on the combined prediction (seal head only; `0`: off): the
    /// squared error of `ln(1 + q̂)` with `q̂ = (1 − p̂) F_N + p̂ q̂_s`, through both heads. The
    /// BCE weighs a seal error the same whatever it costs the prediction; this term weighs it
    /// by how far it moves the predicted quality on the log scale the ranking sees.
    #[serde(skip_serializing_if = "is_zero")]
    pub combined_weight: f64,
    /// Rows added to every batch for the ranking term only, drawn from a pool of recent
    /// training rows that are good grasps (true quality below [`RANK_POOL_BELOW`]) (`0`: off).
    /// A batch of 256 holds about 2 rows below 0.5 N and 14 below 2 N, so it has few of the
    /// pairs a planner's choice depends on (a good grasp against a nearly as good one); the
    /// pool supplies them. The per-row losses never see these rows, so the seal and quality
    /// heads keep the dataset's mix.
    #[serde(skip_serializing_if = "is_zero_usize")]
    pub rank_pool: usize,
    /// Fit a monotone calibration of the predictions on the validation split once training
    /// ends (regressors only; see [`crate::calibration`]): it restores the labels' scale
    /// that the ranking term bends, and changes no ranking metric.
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub calibrate: bool,
    /// The model scores a patch as the mean of its predictions over this many symmetries of
    /// the patch (1, 2, 4 or 8; see `crate::input::symmetry_views`), which leave the label
    /// unchanged: the final report, `suction-train evaluate`, the planner and the picking
    /// benchmark all score so ([`crate::Scorer::load`]). Training and the per-epoch metrics
    /// use one view. `n` views cost `n` times the scoring time.
    #[serde(skip_serializing_if = "is_one_u8")]
    pub score_symmetries: u8,
    /// Learn a grasp whose push tips the object (the scene source's `tips` column) as an
    /// unsealed one (`F_N`, sealed fraction 0), in training and in the held-out metrics
    /// ([`crate::data::Labels`]): the robot lifts nothing there however good the seal. Rows
    /// of the object source never tip. A scene dataset made before the column is refused.
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub tipped_as_unsealed: bool,
    /// Learn the scene source's `robust_quality` and `robust_sealed_fraction` (the metric
    /// averaged over a robot's positioning error, `scenes.robust_offset_mm`) in place of
    /// `quality` and `sealed_fraction` on scene rows, in training and in the held-out
    /// metrics ([`crate::data::Labels`]); object-source rows keep the metric's. A scene row
    /// without them (made with the offset 0, or before the columns) is refused.
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub robust_labels: bool,
}

/// Rows of the ranking pool ([`Recipe::rank_pool`]) have a true quality below this (N).
pub const RANK_POOL_BELOW: f64 = 2.0;

/// Rows the ranking pool holds: the most recent good rows of the epoch, about 1,200 batches'
/// worth at the paper preset's mix.
pub const RANK_POOL_ROWS: usize = 4096;

fn is_one_u8(v: &u8) -> bool {
    *v == 1
}

fn is_zero_usize(v: &usize) -> bool {
    *v == 0
}

/// The default of [`Recipe::rank_below`] (N).
pub const RANK_BELOW: f64 = 0.5;

fn is_zero(v: &f64) -> bool {
    *v == 0.0
}

fn is_one(v: &f64) -> bool {
    *v == 1.0
}

fn is_default_rank_below(v: &f64) -> bool {
    *v == RANK_BELOW
}

impl Default for Recipe {
    fn default() -> Self {
        Self {
            input: InputMode::Mm,
            head: Head::Quality,
            target: Target::Linear,
            schedule: Schedule::Step,
            warmup_fraction: 0.0,
            grad_clip: 0.0,
            augment: false,
            validation_fraction: 0.02,
            patience: 0,
            plateau_tolerance: 0.02,
            rank_weight: 0.0,
            rank_below: RANK_BELOW,
            rank_through_seal: false,
            seal_weight: 1.0,
            combined_weight: 0.0,
            rank_pool: 0,
            calibrate: false,
            score_symmetries: 1,
            tipped_as_unsealed: false,
            robust_labels: false,
        }
    }
}

impl Recipe {
    /// The recipe the presets use (see `docs/experiments.md` for the ablation behind it).
    pub fn ranking() -> Self {
        Self {
            input: InputMode::CupRadii,
            head: Head::SealQuality,
            target: Target::Log,
            schedule: Schedule::Cosine,
            warmup_fraction: 0.03,
            grad_clip: 5.0,
            augment: true,
            validation_fraction: 0.02,
            patience: 4,
            plateau_tolerance: 0.02,
            rank_weight: 1.0,
            rank_below: RANK_BELOW,
            rank_through_seal: false,
            seal_weight: 1.0,
            combined_weight: 0.0,
            rank_pool: 0,
            calibrate: true,
            score_symmetries: 1,
            tipped_as_unsealed: false,
            robust_labels: false,
        }
    }
}

/// The quality class of `q` for ascending `thresholds` (see [`TrainConfig::class_thresholds`]).
pub fn quality_class(q: f32, thresholds: &[f32]) -> usize {
    thresholds.iter().filter(|&&t| q >= t).count()
}

/// How the trees are fitted and mixed, written into `trees.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TreeSettings {
    /// Training rows: every 2nd row of the training split (the CNN's, validation rows left
    /// out), up to this many.
    pub rows: usize,
    /// Boosting rounds per model.
    pub iterations: usize,
    /// Shrinkage per round.
    pub learning_rate: f32,
    /// Leaves per tree (grown best-first).
    pub max_leaves: usize,
    /// The CNN's weight `w` in the mix (`1`: the CNN alone, `0`: the trees alone). 0.8 was
    /// chosen on fresh sets 13 and 14 (`docs/experiments.md`).
    pub weight: f32,
}

impl Default for TreeSettings {
    fn default() -> Self {
        Self { rows: 100_000, iterations: 150, learning_rate: 0.05, max_leaves: 255, weight: 0.8 }
    }
}

impl TreeSettings {
    /// Checks the ranges.
    pub fn validate(&self) -> Result<(), suction_schema::InvalidConfig> {
        let bad =
            |field: &'static str, why: String| Err(suction_schema::InvalidConfig::new(field, why));
        if self.rows < 100 {
            return bad("trees.rows", format!("must be at least 100, got {}", self.rows));
        }
        if self.iterations == 0 {
            return bad("trees.iterations", "must be at least 1".into());
        }
        if !(self.learning_rate > 0.0 && self.learning_rate <= 1.0) {
            return bad(
                "trees.learning_rate",
                format!("must be in (0, 1], got {}", self.learning_rate),
            );
        }
        if self.max_leaves < 2 {
            return bad("trees.max_leaves", format!("must be at least 2, got {}", self.max_leaves));
        }
        if !(0.0..=1.0).contains(&self.weight) {
            return bad("trees.weight", format!("must be in [0, 1], got {}", self.weight));
        }
        Ok(())
    }
}

/// Names of the presets.
pub const PRESETS: [&str; 5] = ["paper", "default", "full", "tiny", "scenes-mix"];

impl suction_schema::preset::Preset for TrainConfig {
    const KIND: &'static str = "training";
    const PRESETS: &'static [&'static str] = &PRESETS;
    fn preset(name: &str) -> Option<Self> {
        Self::preset(name)
    }
    fn parse(text: &str) -> Result<Self, Box<dyn std::error::Error + Send + Sync>> {
        let c: Self = toml::from_str(text)?;
        c.validate()?;
        Ok(c)
    }
}

impl TrainConfig {
    /// The metric options of this config for labels made with normal force `f_n` (N).
    pub fn eval_options(&self, f_n: f32) -> crate::metrics::EvalOptions {
        crate::metrics::EvalOptions {
            rel_floor: self.relative_error_floor,
            f_n,
            ..crate::metrics::EvalOptions::default()
        }
    }

    /// `paper`: 200 epochs over the 91 % split, decay at 100 and 150; `default`: c = 1 over
    /// 4.8 M examples (12 × 400,000), a budget meant for 45 minutes on 2 CPU cores (30 min
    /// measured), with the ranking pool and the combined term; `full`: the same recipe at c = 2
    /// over 4 M examples (10 × 400,000; 94 min on 2 cores), which ranks better; `tiny`:
    /// seconds, for tests.
    pub fn preset(name: &str) -> Option<Self> {
        let base = Self {
            name: name.into(),
            seed: 0,
            model: ModelConfig::default(),
            epochs: 200,
            examples_per_epoch: 0,
            batch_size: 256,
            lr: 0.0005,
            betas: [0.9, 0.999],
            lr_milestones: vec![100, 150],
            lr_gamma: 0.5,
            shuffle_buffer: 100_000,
            eval_examples: 0,
            relative_error_floor: 1.0,
            device: DeviceChoice::Auto,
            threads: 0,
            workers: 0,
            class_thresholds: Vec::new(),
            recipe: Recipe::ranking(),
            trees: None,
        };
        match name {
            "paper" => Some(base),
            // The flatten readout and the combined term rank sealed grasps better (train/README
            // rows N and O, and the full-budget rows). Inside a 45-minute CPU budget a c = 1
            // network that sees 4.8 M examples ranks as well as c = 2 over 2 M and misses
            // fewer catastrophic picks (train/README, the 2026-12-17 run): it trains ~2,700 examples/s
            // on 2 cores with its two data-parallel workers (crate::parallel) against ~900, and
            // scores 2,000 candidates in ~200 ms against ~470. The cosine schedule is per
            // batch, so a shorter run anneals earlier instead of stopping half-way.
            "default" => Some(Self {
                model: ModelConfig { readout: Readout::Flatten, ..ModelConfig::new(1, 3, 2) },
                epochs: 12,
                examples_per_epoch: 400_000,
                lr: 0.001,
                lr_milestones: vec![],
                eval_examples: 30_000,
                recipe: Recipe { rank_pool: 32, combined_weight: 1.0, ..Recipe::ranking() },
                // The trees' mix (weight 0.8) was chosen for this network; they add about 2
                // minutes to training, 31 MB to the run and 50 ms per 2,000 scores.
                trees: Some(TreeSettings::default()),
                ..base
            }),
            // the 2026-12-17 run's `default`: c = 2 at the budget at which every training target is met
            // with margin on both fresh datasets, for a machine or a GPU that has the time.
            "full" => {
                let default = Self::preset("default")?;
                Some(Self {
                    name: name.into(),
                    model: ModelConfig { width: 2, ..default.model },
                    epochs: 10,
                    examples_per_epoch: 400_000,
                    // Not measured with the trees: c = 2 met the targets alone (the 2026-12-17 run).
                    trees: None,
                    ..default
                })
            }
            // For the `scenes-mix` dataset (half scene examples, half object examples): the
            // `default` network, budget and trees, and the scene rows' robust labels, which
            // that dataset's preset makes (train/README.md, "Robust labels, with more shapes").
            "scenes-mix" => {
                let default = Self::preset("default")?;
                Some(Self {
                    name: name.into(),
                    recipe: Recipe { robust_labels: true, ..default.recipe },
                    ..default
                })
            }
            "tiny" => Some(Self {
                model: ModelConfig::new(1, 3, 2),
                epochs: 4,
                examples_per_epoch: 0,
                batch_size: 64,
                lr: 0.002,
                lr_milestones: vec![3],
                shuffle_buffer: 2_000,
                eval_examples: 0,
                ..base
            }),
            _ => None,
        }
    }

    /// Checks the fields; the message names the field.
    pub fn validate(&self) -> Result<(), InvalidConfig> {
        let m = &self.model;
        if !(1..=64).contains(&m.width) {
            return Err(InvalidConfig::new(
                "model.width",
                format!("must be in 1..=64, got {}", m.width),
            ));
        }
        if m.kernel < 1 || m.kernel % 2 == 0 || m.kernel > 11 {
            return Err(InvalidConfig::new(
                "model.kernel",
                format!("must be odd and at most 11, got {}", m.kernel),
            ));
        }
        if !(1..=16).contains(&m.units) {
            return Err(InvalidConfig::new(
                "model.units",
                format!("must be in 1..=16, got {}", m.units),
            ));
        }
        if self.epochs == 0 || self.batch_size == 0 || self.shuffle_buffer == 0 {
            return Err(InvalidConfig::new(
                "epochs, batch_size and shuffle_buffer",
                "must be >= 1",
            ));
        }
        if !(self.lr > 0.0 && self.lr_gamma > 0.0) {
            return Err(InvalidConfig::new("lr and lr_gamma", "must be > 0"));
        }
        let t = &self.class_thresholds;
        if t.iter().any(|v| !v.is_finite()) || t.windows(2).any(|w| w[0] >= w[1]) {
            return Err(InvalidConfig::new(
                "class_thresholds",
                format!("must be finite and increasing, got {t:?}"),
            ));
        }
        let r = &self.recipe;
        if !(0.0..0.5).contains(&r.validation_fraction) {
            return Err(InvalidConfig::new(
                "recipe.validation_fraction",
                format!("must be in [0, 0.5), got {}", r.validation_fraction),
            ));
        }
        for (field, v) in [
            ("recipe.rank_weight", r.rank_weight),
            ("recipe.seal_weight", r.seal_weight),
            ("recipe.combined_weight", r.combined_weight),
        ] {
            if !(v >= 0.0 && v.is_finite()) {
                return Err(InvalidConfig::new(field, format!("must be finite and >= 0, got {v}")));
            }
        }
        if r.rank_pool > 0 && (r.rank_weight == 0.0 || r.head != Head::SealQuality) {
            return Err(InvalidConfig::new(
                "recipe.rank_pool",
                "needs the ranking term (rank_weight > 0 and head = \"seal-quality\")".to_string(),
            ));
        }
        if r.rank_pool > RANK_POOL_ROWS / 4 {
            return Err(InvalidConfig::new(
                "recipe.rank_pool",
                format!(
                    "must be at most {} rows per batch, got {}",
                    RANK_POOL_ROWS / 4,
                    r.rank_pool
                ),
            ));
        }
        if r.calibrate && r.validation_fraction == 0.0 {
            return Err(InvalidConfig::new(
                "recipe.calibrate",
                "needs a validation split to fit on (validation_fraction > 0)",
            ));
        }
        if r.robust_labels && r.tipped_as_unsealed {
            return Err(InvalidConfig::new(
                "recipe.robust_labels",
                "cannot be combined with recipe.tipped_as_unsealed: choose one label",
            ));
        }
        if !crate::input::VIEW_COUNTS.contains(&r.score_symmetries) {
            return Err(InvalidConfig::new(
                "recipe.score_symmetries",
                format!("must be 1, 2, 4 or 8, got {}", r.score_symmetries),
            ));
        }
        if !(r.rank_below > 0.0 && r.rank_below.is_finite()) {
            return Err(InvalidConfig::new(
                "recipe.rank_below",
                format!("must be finite and > 0 (N), got {}", r.rank_below),
            ));
        }
        if !(0.0..1.0).contains(&r.warmup_fraction) || r.grad_clip < 0.0 {
            return Err(InvalidConfig::new(
                "recipe.warmup_fraction",
                "must be in [0, 1) and grad_clip >= 0",
            ));
        }
        if let Some(trees) = &self.trees {
            if !self.class_thresholds.is_empty() {
                return Err(InvalidConfig::new(
                    "trees",
                    "mix into a regression model's scores only (class_thresholds is set)",
                ));
            }
            trees.validate()?;
        }
        Ok(())
    }

    /// Outputs of the network: 1 for regression, one logit per quality class for a classifier.
    pub fn outputs(&self) -> i64 {
        match (self.class_thresholds.len(), self.recipe.head) {
            (0, Head::Quality) => 1,
            (0, Head::SealQuality) => 2,
            (n, _) => n as i64 + 1,
        }
    }

    /// The optimiser and learning-rate schedule in words, for reports: "Adam lr 0.001,
    /// 3 % linear warm-up, then cosine to zero".
    pub fn schedule_text(&self) -> String {
        match self.recipe.schedule {
            Schedule::Step => format!(
                "Adam lr {} (×{} after epochs {:?})",
                self.lr, self.lr_gamma, self.lr_milestones
            ),
            Schedule::Cosine => format!(
                "Adam lr {}, {} % linear warm-up, then cosine to zero",
                self.lr,
                (self.recipe.warmup_fraction * 1000.0).round() / 10.0
            ),
        }
    }

    /// The learning rate during epoch `epoch` (1-based) at `progress` ∈ [0, 1) through it.
    pub fn lr_at(&self, epoch: u32, progress: f64) -> f64 {
        match self.recipe.schedule {
            Schedule::Step => {
                let decays = self.lr_milestones.iter().filter(|&&m| epoch > m).count();
                self.lr * self.lr_gamma.powi(decays as i32)
            }
            Schedule::Cosine => {
                let t = ((epoch - 1) as f64 + progress.clamp(0.0, 1.0)) / self.epochs as f64;
                let w = self.recipe.warmup_fraction;
                if t < w {
                    self.lr * (t / w).max(0.01)
                } else {
                    let u = (t - w) / (1.0 - w);
                    self.lr * 0.5 * (1.0 + (std::f64::consts::PI * u).cos()).max(0.002)
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_model_section_without_readout_is_the_mean_readout() {
        // Run folders written before the field existed still load as the model they hold.
        let old: ModelConfig = toml::from_str("width = 2\nkernel = 3\nunits = 2").unwrap();
        assert_eq!(old.readout, Readout::Mean);
        assert!(!toml::to_string(&old).unwrap().contains("readout"));
        let mut flat = TrainConfig::preset("default").unwrap();
        flat.model.readout = Readout::Flatten;
        let text = toml::to_string(&flat).unwrap();
        assert!(text.contains("readout = \"flatten\""), "{text}");
        assert_eq!(toml::from_str::<TrainConfig>(&text).unwrap().model, flat.model);
        assert_eq!(flat.model.to_string(), "c=1, k=3, u=2, flatten readout");
    }

    #[test]
    fn every_preset_is_valid_and_full_is_default_twice_as_wide_with_its_own_budget() {
        for name in PRESETS {
            let cfg = TrainConfig::preset(name).unwrap();
            assert_eq!(cfg.name, name);
            cfg.validate().unwrap();
        }
        let (d, f) =
            (TrainConfig::preset("default").unwrap(), TrainConfig::preset("full").unwrap());
        assert_eq!((f.epochs, f.examples_per_epoch, f.model.width), (10, 400_000, 2));
        assert_eq!((d.epochs, d.examples_per_epoch, d.model.width), (12, 400_000, 1));
        let f_as_d = TrainConfig {
            name: d.name.clone(),
            epochs: d.epochs,
            examples_per_epoch: d.examples_per_epoch,
            model: d.model,
            trees: d.trees.clone(),
            ..f
        };
        assert_eq!(toml::to_string(&f_as_d).unwrap(), toml::to_string(&d).unwrap());
    }

    #[test]
    fn the_seal_loss_weights_default_to_the_plain_sum_and_reject_bad_values() {
        // A recipe written before the fields existed means seal weight 1 and no combined term.
        let old: Recipe = toml::from_str("head = \"seal-quality\"").unwrap();
        assert_eq!((old.seal_weight, old.combined_weight), (1.0, 0.0));
        let text = toml::to_string(&TrainConfig::preset("paper").unwrap()).unwrap();
        assert!(!text.contains("seal_weight") && !text.contains("combined_weight"), "{text}");
        // Nor does a config written before `workers` existed change its text (a run folder's
        // config must read back as itself for `--resume`): 0, automatic, is left out.
        assert!(!text.contains("workers"), "{text}");
        // Nor one written before `score_symmetries`: one view, left out.
        assert!(!text.contains("score_symmetries"), "{text}");
        assert_eq!(old.score_symmetries, 1);
        let two = TrainConfig { workers: 2, ..TrainConfig::preset("paper").unwrap() };
        let text = toml::to_string(&two).unwrap();
        assert_eq!(toml::from_str::<TrainConfig>(&text).unwrap().workers, 2, "{text}");
        let mut three = TrainConfig::preset("tiny").unwrap();
        three.recipe.score_symmetries = 3;
        let err = three.validate().unwrap_err().to_string();
        assert!(err.contains("recipe.score_symmetries"), "{err}");
        for (field, v) in [("seal_weight", -1.0), ("combined_weight", f64::NAN)] {
            let mut cfg = TrainConfig::preset("tiny").unwrap();
            match field {
                "seal_weight" => cfg.recipe.seal_weight = v,
                _ => cfg.recipe.combined_weight = v,
            }
            let err = cfg.validate().unwrap_err().to_string();
            assert!(err.contains(&format!("recipe.{field}")), "{err}");
        }
    }

    #[test]
    fn only_the_default_presets_fit_trees_and_older_configs_read_as_the_network_alone() {
        for name in PRESETS {
            let cfg = TrainConfig::preset(name).unwrap();
            let text = toml::to_string(&cfg).unwrap();
            let trees = name == "default" || name == "scenes-mix";
            assert_eq!(cfg.trees.is_some(), trees, "{name}");
            assert_eq!(text.contains("[trees]"), trees, "{text}");
            assert_eq!(toml::from_str::<TrainConfig>(&text).unwrap(), cfg, "{name}");
        }
        let mut cfg = TrainConfig::preset("default").unwrap();
        cfg.trees.as_mut().unwrap().weight = 1.5;
        let err = cfg.validate().unwrap_err().to_string();
        assert!(err.contains("trees.weight"), "{err}");
    }

    #[test]
    fn only_the_scenes_mix_preset_learns_the_robust_labels() {
        for name in PRESETS {
            let cfg = TrainConfig::preset(name).unwrap();
            assert_eq!(cfg.recipe.robust_labels, name == "scenes-mix", "{name}");
        }
    }

    #[test]
    fn schedule_text_names_the_schedule_in_use() {
        let cfg = TrainConfig::preset("default").unwrap();
        assert_eq!(cfg.recipe.schedule, Schedule::Cosine);
        assert_eq!(cfg.schedule_text(), "Adam lr 0.001, 3 % linear warm-up, then cosine to zero");
        let step =
            TrainConfig { lr_milestones: vec![4], lr_gamma: 0.5, recipe: Recipe::default(), ..cfg };
        assert_eq!(step.schedule_text(), "Adam lr 0.001 (×0.5 after epochs [4])");
    }
}
