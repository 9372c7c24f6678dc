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
//!    per quality class). With `summaries = true` the linear layer also reads
//!    [`READOUT_SUMMARIES`] fixed summaries of the height channel inside the cup
//!    ([`patch_summaries`]): what a tree model on hand features reads directly, and what tells
//!    a confident leak on a can's rim from a seal (train/README, "2026-12-18"; off in the presets).
//!
//! For u = 2 the widths are `c × [16, 16, 32, 32, 32, 32, 16]`, the paper's list; the paper
//! leaves the 1D reduction and the head open, and these are our choices. ReLU everywhere,
//! no batch normalisation (the model is shallow, and inference then has no train/eval state).

use crate::config::{ModelConfig, Readout};
use tch::Tensor;
use tch::nn::{self, Module};

/// Positions the two stride-2 1D convolutions leave of the 121 cells: 121 → 61 → 31.
const REDUCED_POSITIONS: i64 = 31;

/// Values [`patch_summaries`] gives per patch.
pub const READOUT_SUMMARIES: i64 = 10;

/// The fixed linear maps behind [`patch_summaries`], over the grid cells inside the cup
/// (grid radius ≤ 5 cells: 81 of 121), as constant tensors on the model's device.
#[derive(Debug)]
struct SummaryMaps {
    /// The cells inside the cup.
    inside: Tensor,
    /// `[81, 81]`: height → residual of its least-squares plane (transposed, `z · R`).
    plane_residual: Tensor,
    /// `[81, 2]`: height → the plane's slopes along x and y (per cup radius).
    slopes: Tensor,
    /// `[81, 81]`: height → residual of its least-squares quadratic.
    quadratic_residual: Tensor,
    /// Positions among the 81 on the outer ring (grid radius > 3.75 cells), under the lip.
    ring: Tensor,
}

/// Orthonormal basis (modified Gram–Schmidt) of the columns `basis` evaluated at `points`.
fn orthonormal(points: &[(f64, f64)], basis: &[fn(f64, f64) -> f64]) -> Vec<Vec<f64>> {
    let mut q: Vec<Vec<f64>> = Vec::new();
    for f in basis {
        let mut v: Vec<f64> = points.iter().map(|&(x, y)| f(x, y)).collect();
        for u in &q {
            let d: f64 = v.iter().zip(u).map(|(a, b)| a * b).sum();
            v.iter_mut().zip(u).for_each(|(a, b)| *a -= d * b);
        }
        let n = v.iter().map(|a| a * a).sum::<f64>().sqrt();
        q.push(v.into_iter().map(|a| a / n).collect());
    }
    q
}

/// `I − Q Qᵀ` for an orthonormal `q`, row-major.
fn residual_projector(q: &[Vec<f64>], n: usize) -> Vec<f32> {
    let mut m = vec![0f32; n * n];
    for i in 0..n {
        for j in 0..n {
            let p: f64 = q.iter().map(|u| u[i] * u[j]).sum();
            m[i * n + j] = (f64::from(u8::from(i == j)) - p) as f32;
        }
    }
    m
}

impl SummaryMaps {
    fn new(device: tch::Device) -> Self {
        let mut cells = Vec::new();
        let mut points = Vec::new();
        let mut ring = Vec::new();
        for row in 0..11i64 {
            for col in 0..11i64 {
                let (dx, dy) = ((col - 5) as f64, (row - 5) as f64);
                let rad = dx.hypot(dy);
                if rad <= 5.0 {
                    if rad > 3.75 {
                        ring.push(points.len() as i64);
                    }
                    cells.push(row * 11 + col);
                    points.push((dx / 5.0, dy / 5.0));
                }
            }
        }
        let n = points.len();
        let plane: [fn(f64, f64) -> f64; 3] = [|_, _| 1.0, |x, _| x, |_, y| y];
        let quadratic: [fn(f64, f64) -> f64; 6] =
            [|_, _| 1.0, |x, _| x, |_, y| y, |x, _| x * x, |_, y| y * y, |x, y| x * y];
        // The grid is symmetric, so the plane's x and y columns are orthogonal to the others
        // and to each other: its slope along x is Σ xᵢ zᵢ / Σ xᵢ².
        let sxx: f64 = points.iter().map(|p| p.0 * p.0).sum();
        let slopes: Vec<f32> =
            points.iter().flat_map(|&(x, y)| [(x / sxx) as f32, (y / sxx) as f32]).collect();
        let square = |m: Vec<f32>| Tensor::from_slice(&m).reshape([n as i64, n as i64]).to(device);
        Self {
            inside: Tensor::from_slice(&cells).to(device),
            plane_residual: square(residual_projector(&orthonormal(&points, &plane), n)),
            slopes: Tensor::from_slice(&slopes).reshape([n as i64, 2]).to(device),
            quadratic_residual: square(residual_projector(&orthonormal(&points, &quadratic), n)),
            ring: Tensor::from_slice(&ring).to(device),
        }
    }
}

/// Summaries of the height channel (channel 2 of `x`, `[batch, 3, 11, 11]`, in whatever
/// units the network's input has) over the cells inside the cup: the plane's slope; its
/// residual's root mean square, maximum and minimum; the residual's range on the outer ring,
/// under the lip; the quadratic's residual root mean square and largest magnitude; the
/// height's maximum and minimum above its mean, and its standard deviation. `[batch,
/// READOUT_SUMMARIES]`. Each is invariant under the patch's quarter turns and mirrors (tested).
pub fn patch_summaries(x: &Tensor) -> Tensor {
    patch_summaries_with(&SummaryMaps::new(x.device()), x)
}

fn patch_summaries_with(m: &SummaryMaps, x: &Tensor) -> Tensor {
    const EPS: f64 = 1e-8;
    let b = x.size()[0];
    let z = x.select(1, 2).reshape([b, -1]).index_select(1, &m.inside);
    let res = z.matmul(&m.plane_residual);
    let slope =
        (z.matmul(&m.slopes).square().sum_dim_intlist(1, false, tch::Kind::Float) + EPS).sqrt();
    let rms = |r: &Tensor| (r.square().mean_dim(1, false, tch::Kind::Float) + EPS).sqrt();
    let ring = res.index_select(1, &m.ring);
    let quad = z.matmul(&m.quadratic_residual);
    let mean = z.mean_dim(1, true, tch::Kind::Float);
    let centred = &z - &mean;
    Tensor::stack(
        &[
            slope,
            rms(&res),
            res.amax(1, false),
            res.amin(1, false),
            ring.amax(1, false) - ring.amin(1, false),
            rms(&quad),
            quad.abs().amax(1, false),
            centred.amax(1, false),
            centred.amin(1, false),
            rms(&centred),
        ],
        1,
    )
}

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
    summaries: Option<SummaryMaps>,
    outputs: i64,
    classifier: bool,
}

impl GraspNet {
    /// Creates the regressor's layers under `root`.
    pub fn new(root: &nn::Path, cfg: &ModelConfig) -> Self {
        Self::with_outputs(root, cfg, 1)
    }

    /// Creates the layers a training config asks for: a regressor (one or, with the seal head,
    /// two outputs) or a classifier (one logit per quality class).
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
        } + if cfg.summaries { READOUT_SUMMARIES } else { 0 };
        let head = nn::linear(root / "head", inputs, outputs, Default::default());
        let summaries = cfg.summaries.then(|| SummaryMaps::new(root.device()));
        Self {
            input,
            units,
            reduce,
            head,
            readout: cfg.readout,
            summaries,
            outputs,
            classifier: outputs > 1,
        }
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
        let features = match &self.summaries {
            Some(m) => Tensor::cat(&[features, patch_summaries_with(m, x)], 1),
            None => features,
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
