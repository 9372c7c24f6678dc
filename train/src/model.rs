//! The grasp-quality CNN: a light ResNet-style regressor (Section 3.3 of the paper).
//!
//! Layers, for width factor `c`, kernel `k` and `u` ResNet units (depth `3 + 2u`):
//!
//! 1. a 2D convolution `3 → 16c` (k × k, same padding) re-maps the x, y, z channels;
//! 2. ResNet unit 1: two convolutions `16c → 16c → 32c`, with a 1 × 1 projection shortcut
//!    because the width changes; units 2..u: two convolutions `32c → 32c → 32c`, identity
//!    shortcuts;
//! 3. two 1D convolutions over the 121 grid positions taken as a sequence (kernel 3, stride
//!    2: 121 → 61 → 31 positions, `32c → 32c → 16c` channels) reduce the dimensions;
//! 4. the mean over positions (or, with `readout = "flatten"`, every position's features)
//!    and a linear layer give the scalar (or, for the classifier of the evaluation, one logit
//!    per quality level).
//!
//! For u = 2 the widths are `c × [16, 16, 32, 32, 32, 32, 16]`, the paper's list; the paper
//! leaves the 1D reduction and the head open, and these are our choices. ReLU everywhere,
//! no batch normalisation (the model is shallow, and inference then has no train/eval state).

use crate::config::{ModelConfig, Readout};
use tch::Tensor;
use tch::nn::{self, Module};

/// Positions the two stride-2 1D convolutions leave of the 121 cells: 121 → 61 → 31.
const REDUCED_POSITIONS: i64 = 31;

#[derive(Debug)]
struct Unit {
    a: nn::Conv2D,
    b: nn::Conv2D,
    shortcut: Option<nn::Conv2D>,
}

/// The network.
#[derive(Debug)]
pub struct GraspNet {
    input: nn::Conv2D,
    units: Vec<Unit>,
    reduce: [nn::Conv1D; 2],
    head: nn::Linear,
    readout: Readout,
    outputs: i64,
    classifier: bool,
}

impl GraspNet {
    /// Creates the regressor's layers under `root`.
    pub fn new(root: &nn::Path, cfg: &ModelConfig) -> Self {
        Self::with_outputs(root, cfg, 1)
    }

    /// Creates the layers a training config asks for: a regressor (one or, with the seal head,
    /// two outputs) or a classifier (one logit per level).
    pub fn for_config(root: &nn::Path, cfg: &crate::TrainConfig) -> Self {
        Self {
            classifier: !cfg.class_thresholds.is_empty(),
            ..Self::with_outputs(root, &cfg.model, cfg.outputs())
        }
    }

    /// Creates the layers with `outputs` values per example (`[batch]` when 1, else
    /// `[batch, outputs]`); more than one output is taken for a classifier.
    pub fn with_outputs(root: &nn::Path, cfg: &ModelConfig, outputs: i64) -> Self {
        let c = cfg.width;
        let same = nn::ConvConfig { padding: cfg.kernel / 2, ..Default::default() };
        let conv = |name: String, i: i64, o: i64| nn::conv2d(root / name, i, o, cfg.kernel, same);
        let input = conv("input".into(), 3, 16 * c);
        let mut units = Vec::new();
        for u in 0..cfg.units {
            let (i, mid, o) =
                if u == 0 { (16 * c, 16 * c, 32 * c) } else { (32 * c, 32 * c, 32 * c) };
            let shortcut = (i != o)
                .then(|| nn::conv2d(root / format!("unit{u}_proj"), i, o, 1, Default::default()));
            units.push(Unit {
                a: conv(format!("unit{u}_a"), i, mid),
                b: conv(format!("unit{u}_b"), mid, o),
                shortcut,
            });
        }
        let red = nn::ConvConfig { stride: 2, padding: 1, ..Default::default() };
        let reduce = [
            nn::conv1d(root / "reduce0", 32 * c, 32 * c, 3, red),
            nn::conv1d(root / "reduce1", 32 * c, 16 * c, 3, red),
        ];
        let inputs = match cfg.readout {
            Readout::Mean => 16 * c,
            Readout::Flatten => 16 * c * REDUCED_POSITIONS,
        };
        let head = nn::linear(root / "head", inputs, outputs, Default::default());
        Self { input, units, reduce, head, readout: cfg.readout, outputs, classifier: outputs > 1 }
    }
}

impl Module for GraspNet {
    /// `x`: `[batch, 3, 11, 11]` normalised patches; returns `[batch]` (or `[batch, outputs]`).
    fn forward(&self, x: &Tensor) -> Tensor {
        let mut h = self.input.forward(x).relu();
        for u in &self.units {
            let y = u.b.forward(&u.a.forward(&h).relu());
            let skip = match &u.shortcut {
                Some(p) => p.forward(&h),
                None => h.shallow_clone(),
            };
            h = (y + skip).relu();
        }
        let (b, ch) = (h.size()[0], h.size()[1]);
        let mut s = h.reshape([b, ch, -1]);
        for r in &self.reduce {
            s = r.forward(&s).relu();
        }
        let features = match self.readout {
            Readout::Mean => s.mean_dim(Some([2i64].as_slice()), false, tch::Kind::Float),
            Readout::Flatten => s.flatten(1, -1),
        };
        let y = self.head.forward(&features);
        if self.outputs == 1 { y.squeeze_dim(1) } else { y }
    }
}

impl GraspNet {
    /// Values per example: 1 for the regressor, the number of levels for a classifier.
    pub fn outputs(&self) -> i64 {
        self.outputs
    }

    /// Whether the outputs are class logits.
    pub fn is_classifier(&self) -> bool {
        self.classifier
    }
}

/// Number of trainable parameters.
pub fn parameter_count(vs: &nn::VarStore) -> i64 {
    vs.trainable_variables().iter().map(|t| t.numel() as i64).sum()
}
