//! Training configs (TOML) and presets.

use serde::{Deserialize, Serialize};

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
}

impl Default for ModelConfig {
    /// The paper's final model: c = 4, k = 3, u = 2.
    fn default() -> Self {
        Self { width: 4, kernel: 3, units: 2 }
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
    /// Held-out rows evaluated each epoch (`0`: all of the test split).
    pub eval_examples: u64,
    /// Relative error (Eq. 6) is taken over examples whose true quality is at least this (N).
    pub relative_error_floor: f32,
    /// Device.
    pub device: DeviceChoice,
    /// CPU threads for libtorch (`0`: libtorch's default).
    pub threads: i32,
    /// Empty (the default): regression on the quality. Otherwise a classifier into
    /// `len + 1` ordered levels: level `ℓ(q)` = how many thresholds `q` reaches (`q >= t`), so
    /// `[3, 10]` gives level 0 for `q < 3 N`, 1 for `3 <= q < 10`, 2 for `q >= 10` (lower is
    /// better, as for the quality). Trained with cross-entropy; it predicts the arg-max level.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub class_thresholds: Vec<f32>,
}

/// The level of quality `q` for ascending `thresholds` (see [`TrainConfig::class_thresholds`]).
pub fn level(q: f32, thresholds: &[f32]) -> usize {
    thresholds.iter().filter(|&&t| q >= t).count()
}

/// Names of the presets.
pub const PRESETS: [&str; 3] = ["paper", "default", "tiny"];

impl TrainConfig {
    /// `paper`: 200 epochs over the 91 % split, decay at 100 and 150; `default`: a budget that
    /// finishes in about 30 minutes on 2 CPU cores; `tiny`: seconds, for tests.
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
            class_thresholds: Vec::new(),
        };
        match name {
            "paper" => Some(base),
            "default" => Some(Self {
                epochs: 12,
                examples_per_epoch: 60_000,
                lr_milestones: vec![8, 11],
                eval_examples: 20_000,
                ..base
            }),
            "tiny" => Some(Self {
                model: ModelConfig { width: 1, kernel: 3, units: 2 },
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
    pub fn validate(&self) -> Result<(), String> {
        let m = &self.model;
        if !(1..=64).contains(&m.width) {
            return Err(format!("model.width must be in 1..=64, got {}", m.width));
        }
        if m.kernel < 1 || m.kernel % 2 == 0 || m.kernel > 11 {
            return Err(format!("model.kernel must be odd and at most 11, got {}", m.kernel));
        }
        if !(1..=16).contains(&m.units) {
            return Err(format!("model.units must be in 1..=16, got {}", m.units));
        }
        if self.epochs == 0 || self.batch_size == 0 || self.shuffle_buffer == 0 {
            return Err("epochs, batch_size and shuffle_buffer must be >= 1".into());
        }
        if !(self.lr > 0.0 && self.lr_gamma > 0.0) {
            return Err("lr and lr_gamma must be > 0".into());
        }
        let t = &self.class_thresholds;
        if t.iter().any(|v| !v.is_finite()) || t.windows(2).any(|w| w[0] >= w[1]) {
            return Err(format!("class_thresholds must be finite and increasing, got {t:?}"));
        }
        Ok(())
    }

    /// Outputs of the network: 1 for regression, one logit per level for a classifier.
    pub fn outputs(&self) -> i64 {
        if self.class_thresholds.is_empty() { 1 } else { self.class_thresholds.len() as i64 + 1 }
    }

    /// The learning rate during epoch `epoch` (1-based).
    pub fn lr_at(&self, epoch: u32) -> f64 {
        let decays = self.lr_milestones.iter().filter(|&&m| epoch > m).count();
        self.lr * self.lr_gamma.powi(decays as i32)
    }
}
