//! Inference: the device a config asks for, the network's predictions on raw patches, and a
//! saved model scoring batches of patches.

use crate::TrainError;
use crate::calibration::Calibration;
use crate::card::ModelCard;
use crate::config::{DeviceChoice, Head};
use crate::data::{Normalization, seal_probability};
use crate::model::GraspNet;
use std::path::Path;
use tch::nn::{Module, VarStore};
use tch::{Device, Kind, Tensor};

/// The device a config asks for.
pub fn device(choice: DeviceChoice) -> Result<Device, TrainError> {
    match choice {
        DeviceChoice::Cpu => Ok(Device::Cpu),
        DeviceChoice::Auto => Ok(Device::cuda_if_available()),
        DeviceChoice::Cuda if tch::Cuda::is_available() => Ok(Device::Cuda(0)),
        DeviceChoice::Cuda => Err(TrainError::NoGpu),
    }
}

/// The network's raw outputs for network-ready inputs `x` (`b × 363`): `[b, outputs]`.
fn outputs(net: &GraspNet, x: &[f32], device: Device) -> Vec<f32> {
    let b = (x.len() / suction_schema::PATCH_LEN) as i64;
    let t = Tensor::from_slice(x).reshape(suction_schema::patch_shape(b)).to_device(device);
    let y = net.forward(&channels_last(&t)).reshape([-1]);
    Vec::<f32>::try_from(y.to_device(Device::Cpu).to_kind(Kind::Float)).unwrap_or_default()
}

/// The same `[b, 3, 11, 11]` tensor stored channels-last (`[b, 11, 11, 3]` in memory). Given
/// such an input, libtorch's oneDNN convolutions run in the channels-last layout through the
/// whole network, which suits its 16- and 32-channel layers better on the CPU: scoring 2,000
/// candidates took about 8 % less (`suction plan --repeat 10`, 6 alternated runs each on 2
/// cores: median 206 ms against 224 ms). The outputs differ from the default layout's in the
/// last bits only (the sums run in another order; tested below). Training keeps the default
/// layout.
fn channels_last(t: &Tensor) -> Tensor {
    t.permute([0, 2, 3, 1]).contiguous().permute([0, 3, 1, 2])
}

/// Rows scored per forward pass. A c = 2 activation of 512 rows is 512 × 64 × 121 × 4 B =
/// 16 MB, under glibc's 32 MB ceiling for heap allocations: 4,096-row chunks (127 MB) were
/// mapped fresh from the kernel on every pass, and scoring spent almost as long in page
/// faults as in the network (10,000 rows: 9.5 s with 7.3 s of system time; 5.9 s with 2.3 s).
pub(crate) const SCORE_CHUNK: usize = 512;

/// The network's raw outputs for flattened raw patches: `net.outputs()` values per row.
pub(crate) fn raw_outputs(
    net: &GraspNet,
    norm: &Normalization,
    patches: &[f32],
    device: Device,
) -> Vec<f32> {
    forward_in_chunks(net, patches, device, |x| norm.patches(x))
}

/// The network's raw outputs for flattened patches, scored as the planner scores them: in
/// chunks of [`SCORE_CHUNK`] rows, channels-last, without gradients; `prepare` turns each
/// chunk's copy into network-ready inputs (the normalisation).
pub(crate) fn forward_in_chunks(
    net: &GraspNet,
    patches: &[f32],
    device: Device,
    prepare: impl Fn(&mut [f32]),
) -> Vec<f32> {
    let n = patches.len() / suction_schema::PATCH_LEN;
    let mut out = Vec::with_capacity(n * net.outputs() as usize);
    tch::no_grad(|| {
        for chunk in patches.chunks(SCORE_CHUNK * suction_schema::PATCH_LEN) {
            let mut x = chunk.to_vec();
            prepare(&mut x);
            out.extend(outputs(net, &x, device));
        }
    });
    out
}

/// Predicts qualities (N) for flattened raw patches; for a classifier, the arg-max quality class.
pub fn predict(net: &GraspNet, norm: &Normalization, patches: &[f32], device: Device) -> Vec<f32> {
    predictions(net, norm, &raw_outputs(net, norm, patches, device))
}

/// The predictions (N, or the arg-max quality class of a classifier) of raw outputs `y` of `net`
/// ([`raw_outputs`]).
pub(crate) fn predictions(net: &GraspNet, norm: &Normalization, y: &[f32]) -> Vec<f32> {
    let k = net.outputs() as usize;
    if net.is_classifier() {
        y.chunks_exact(k)
            .map(|r| {
                r.iter().enumerate().max_by(|a, b| a.1.total_cmp(b.1)).map_or(0, |m| m.0) as f32
            })
            .collect()
    } else {
        y.chunks_exact(k).map(|r| norm.predict(r)).collect()
    }
}

/// [`predict`] averaged over `n` symmetric views of each patch ([`crate::input::symmetry_views`]), which
/// the label does not change, and for a seal-head model the seal probability `p̂` averaged
/// over the same views (`None` for the other heads): one forward pass per view gives both.
/// A classifier's levels are not averaged: it scores one view.
pub(crate) fn predict_views(
    net: &GraspNet,
    norm: &Normalization,
    patches: &[f32],
    device: Device,
    n: u8,
) -> (Vec<f32>, Option<Vec<f32>>) {
    let views = if net.is_classifier() { &[0][..] } else { crate::input::symmetry_views(n) };
    let rows = patches.len() / suction_schema::PATCH_LEN;
    let mut pred = vec![0f32; rows];
    let mut seal = has_seal_head(net, norm).then(|| vec![0f32; rows]);
    for &g in views {
        let y = if g == 0 {
            raw_outputs(net, norm, patches, device)
        } else {
            let turned: Vec<f32> = patches
                .chunks_exact(suction_schema::PATCH_LEN)
                .flat_map(|p| crate::input::apply_symmetry(p, g))
                .collect();
            raw_outputs(net, norm, &turned, device)
        };
        for (s, v) in pred.iter_mut().zip(predictions(net, norm, &y)) {
            *s += v;
        }
        if let (Some(sum), Some(p)) = (seal.as_mut(), seal_probabilities(net, norm, &y)) {
            sum.iter_mut().zip(p).for_each(|(s, v)| *s += v);
        }
    }
    let k = views.len() as f32;
    pred.iter_mut().chain(seal.iter_mut().flatten()).for_each(|v| *v /= k);
    (pred, seal)
}

/// The seal probability `p̂` of each row of raw outputs `y` ([`raw_outputs`]) of a seal-head
/// model; `None` for the other heads and a classifier.
pub(crate) fn seal_probabilities(
    net: &GraspNet,
    norm: &Normalization,
    y: &[f32],
) -> Option<Vec<f32>> {
    has_seal_head(net, norm).then(|| y.chunks_exact(2).map(|r| seal_probability(r[0])).collect())
}

fn has_seal_head(net: &GraspNet, norm: &Normalization) -> bool {
    !net.is_classifier() && norm.head == Head::SealQuality
}

/// A trained model, ready to score patches.
pub struct Scorer {
    _vs: VarStore,
    net: GraspNet,
    norm: Normalization,
    device: Device,
    symmetries: u8,
    trees: Option<crate::trees::Trees>,
    /// The other members of an ensemble ([`crate::ensemble`]); empty for one run.
    others: Vec<Scorer>,
    /// The model card (an ensemble's first member's).
    pub card: ModelCard,
}

impl Scorer {
    /// Loads `model.json` and `model.safetensors` from a run folder. It scores as its
    /// recipe says: averaged over `[recipe] score_symmetries` views (1 for models made
    /// before that field); and mixed with the run's trees when the folder has
    /// `trees.json` (`suction-train trees`; [`crate::trees`]). An ensemble folder
    /// ([`crate::ensemble`]) loads every member so, and scores the mean of theirs.
    pub fn load(run: &Path, device: Device) -> Result<Self, TrainError> {
        Self::load_with(run, device, true)
    }

    /// [`Scorer::load`] without the run's trees: the network alone, and `trees.json` (tens
    /// of megabytes) is not read at all. For an ensemble, every member's network alone.
    pub fn load_network(run: &Path, device: Device) -> Result<Self, TrainError> {
        Self::load_with(run, device, false)
    }

    fn load_with(run: &Path, device: Device, trees: bool) -> Result<Self, TrainError> {
        use crate::ensemble::{EnsembleFile, check_members, is_ensemble};
        if !is_ensemble(run) {
            return Self::load_run(run, device, trees);
        }
        let dirs = EnsembleFile::read(run)?.member_dirs(run)?;
        let mut members =
            dirs.iter().map(|d| Self::load_run(d, device, trees)).collect::<Result<Vec<_>, _>>()?;
        let cards: Vec<ModelCard> = members.iter().map(|m| m.card.clone()).collect();
        check_members(run, &dirs, &cards)?;
        let mut first = members.remove(0);
        first.others = members;
        Ok(first)
    }

    fn load_run(run: &Path, device: Device, trees: bool) -> Result<Self, TrainError> {
        let mut scorer = Self::load_single_network(run, device)?;
        if trees {
            scorer.trees = crate::trees::Trees::load_from_run(run)?;
        }
        Ok(scorer)
    }

    fn load_single_network(run: &Path, device: Device) -> Result<Self, TrainError> {
        let card = ModelCard::read(run)?;
        let mut vs = VarStore::new(device);
        let net = GraspNet::for_config(&vs.root(), &card.config);
        vs.load(run.join(crate::card::WEIGHTS_FILE)).map_err(TrainError::Torch)?;
        let symmetries = card.config.recipe.score_symmetries;
        let norm = card.normalization;
        Ok(Self { _vs: vs, net, norm, device, symmetries, trees: None, others: vec![], card })
    }

    /// How many trained runs score: 1, or an ensemble's members.
    pub fn members(&self) -> usize {
        1 + self.others.len()
    }

    /// Scores with the network alone, leaving out the run's trees if it has them (every
    /// member's, for an ensemble).
    pub fn without_trees(mut self) -> Self {
        self.trees = None;
        self.others = self.others.into_iter().map(Self::without_trees).collect();
        self
    }

    /// The trees mixed into every prediction, if the run has them.
    pub fn trees(&self) -> Option<&crate::trees::Trees> {
        self.trees.as_ref().filter(|_| !self.is_classifier())
    }

    /// The CNN's weight in the mix with the trees; `None` without trees.
    pub fn trees_weight(&self) -> Option<f32> {
        self.trees().map(|t| t.settings().weight)
    }

    /// Averages each prediction over `n` symmetries of the patch instead of the model's own
    /// `score_symmetries` (1: off; 2: and its mirror; 4: the quarter turns; 8: all), which
    /// the label does not change (see [`crate::input::apply_symmetry`]): a steadier ranking
    /// for `n` times the scoring time. A classifier's levels are not averaged: it always
    /// scores once. For an ensemble, every member.
    pub fn with_symmetries(mut self, n: u8) -> Self {
        self.symmetries = n;
        self.others = self.others.into_iter().map(|m| m.with_symmetries(n)).collect();
        self
    }

    /// The calibration applied to every prediction ([`crate::calibration`]), if the model
    /// has one.
    pub fn calibration(&self) -> Option<&Calibration> {
        self.card.calibration.as_ref().filter(|_| !self.is_classifier())
    }

    /// How many symmetries each prediction is averaged over.
    pub fn symmetries(&self) -> u8 {
        if self.is_classifier() { 1 } else { self.symmetries }
    }

    /// Scores flattened raw patches (`n × 363`, mm, the schema's layout): predicted quality
    /// in N, lower is better; for a classifier, the predicted quality class (0 best). The mean over
    /// the symmetric views, then the calibration, then the mix with the trees (if any).
    pub fn score(&self, patches: &[f32]) -> Vec<f32> {
        self.score_with_seal(patches).0
    }

    /// [`Scorer::score`] and, for a seal-head model, each patch's seal probability `p̂` over
    /// the same views (what [`crate::metrics::surest_within`] picks by), from one pass.
    /// An ensemble's are the means of its members' (each calibrated and mixed with its own
    /// trees); the seal probability only when every member has a seal head.
    pub fn score_with_seal(&self, patches: &[f32]) -> (Vec<f32>, Option<Vec<f32>>) {
        let (mut pred, mut seal) = self.score_one_run(patches);
        if self.others.is_empty() {
            return (pred, seal);
        }
        for m in &self.others {
            let (p, s) = m.score_one_run(patches);
            pred.iter_mut().zip(p).for_each(|(a, b)| *a += b);
            seal = seal.zip(s).map(|(mut a, b)| {
                a.iter_mut().zip(b).for_each(|(x, y)| *x += y);
                a
            });
        }
        let k = self.members() as f32;
        pred.iter_mut().chain(seal.iter_mut().flatten()).for_each(|v| *v /= k);
        (pred, seal)
    }

    fn score_one_run(&self, patches: &[f32]) -> (Vec<f32>, Option<Vec<f32>>) {
        let (mut pred, mut seal) = self.score_with_seal_uncalibrated(patches);
        self.calibrate(&mut pred);
        self.mix_trees(patches, &mut pred, seal.as_mut());
        (pred, seal)
    }

    /// Applies the model's calibration (if any) to the network's predictions.
    pub fn calibrate(&self, pred: &mut [f32]) {
        if let Some(c) = self.calibration() {
            c.apply_all(pred);
        }
    }

    /// Mixes calibrated predictions of `patches` (and their seal probabilities) with the
    /// run's trees, if it has them ([`crate::trees::Trees::mix`]).
    pub fn mix_trees(&self, patches: &[f32], pred: &mut [f32], seal: Option<&mut Vec<f32>>) {
        if let Some(t) = self.trees() {
            t.mix(patches, pred, seal);
        }
    }

    /// [`Scorer::score`] before the calibration (and without the trees): the mean over the
    /// symmetric views of the network's own predictions. This and the other stages
    /// ([`Scorer::calibrate`], [`Scorer::mix_trees`], [`Scorer::seal_heads`]) are those of one
    /// run: of an ensemble, its first member's; an ensemble scores as a whole only
    /// ([`Scorer::score_with_seal`]).
    pub fn score_uncalibrated(&self, patches: &[f32]) -> Vec<f32> {
        self.score_with_seal_uncalibrated(patches).0
    }

    /// [`Scorer::score_with_seal`] before the calibration.
    pub fn score_with_seal_uncalibrated(&self, patches: &[f32]) -> (Vec<f32>, Option<Vec<f32>>) {
        predict_views(&self.net, &self.norm, patches, self.device, self.symmetries())
    }

    /// Whether the model is a classifier into quality classes.
    pub fn is_classifier(&self) -> bool {
        self.net.is_classifier()
    }

    /// The seal head's two values for each of the flattened raw patches, one view, before
    /// the calibration: the seal probability `p̂` and the quality head's normalised output
    /// (what [`Normalization::combine`] takes). `None` for a model without a seal head.
    pub fn seal_heads(&self, patches: &[f32]) -> Option<Vec<(f32, f32)>> {
        if !has_seal_head(&self.net, &self.norm) {
            return None;
        }
        let y = raw_outputs(&self.net, &self.norm, patches, self.device);
        Some(y.chunks_exact(2).map(|r| (seal_probability(r[0]), r[1])).collect())
    }
}

/// The planner's view of a trained model: `suction plan --scorer model` and the picking
/// benchmark's CNN planners score through this.
impl suction_plan::score::Scorer for Scorer {
    fn name(&self) -> String {
        let one = match self.trees_weight() {
            _ if self.is_classifier() => "model (classifier: predicted quality class)".into(),
            Some(w) => format!("model + trees (weight {w})"),
            None => "model".into(),
        };
        match self.members() {
            1 => one,
            n => format!("ensemble of {n}: {one}"),
        }
    }

    fn score(
        &mut self,
        patches: &[f32],
        _: suction_grasp::Radius,
        _: &[f32],
    ) -> Result<Vec<f32>, suction_plan::PlanError> {
        // The model reads the radius and the table from the patch itself (its x channel and
        // its cells), exactly as in training.
        Ok(Scorer::score(self, patches))
    }

    fn score_with_seal(
        &mut self,
        patches: &[f32],
        _: suction_grasp::Radius,
        _: &[f32],
    ) -> Result<(Vec<f32>, Option<Vec<f32>>), suction_plan::PlanError> {
        Ok(Scorer::score_with_seal(self, patches))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ModelConfig;
    use crate::config::Readout;
    use tch::nn::Module;

    #[test]
    fn the_channels_last_input_gives_the_same_outputs_to_the_last_bits() {
        tch::manual_seed(5);
        let vs = VarStore::new(Device::Cpu);
        let cfg =
            ModelConfig { readout: Readout::Flatten, summaries: true, ..ModelConfig::new(1, 3, 2) };
        let net = GraspNet::with_outputs(&vs.root(), &cfg, 2);
        let x = Tensor::randn(suction_schema::patch_shape(300), (tch::Kind::Float, Device::Cpu));
        let cl = channels_last(&x);
        assert_eq!(cl.size(), x.size());
        assert!(!cl.is_contiguous(), "the layout must change, or the test tests nothing");
        let (a, b) = tch::no_grad(|| (net.forward(&x), net.forward(&cl)));
        let scale = f64::try_from(a.abs().max()).unwrap();
        let diff = f64::try_from((&a - &b).abs().max()).unwrap();
        assert!(scale > 1e-3, "outputs {scale}");
        assert!(diff <= 1e-5 * scale, "largest difference {diff} against outputs up to {scale}");
    }
}
