//! Inference: a saved model scoring batches of patches.

use crate::TrainError;
use crate::data::Normalization;
use crate::model::GraspNet;
use crate::run::{ModelCard, predict};
use std::path::Path;
use tch::Device;
use tch::nn::VarStore;

/// A trained model, ready to score patches.
pub struct Scorer {
    _vs: VarStore,
    net: GraspNet,
    norm: Normalization,
    device: Device,
    /// The model card.
    pub card: ModelCard,
}

impl Scorer {
    /// Loads `model.json` and `model.safetensors` from a run folder.
    pub fn load(run: &Path, device: Device) -> Result<Self, TrainError> {
        let card_path = run.join("model.json");
        let text = std::fs::read(&card_path).map_err(|e| TrainError::io(&card_path, e))?;
        let card: ModelCard = serde_json::from_slice(&text)
            .map_err(|e| TrainError::Data(format!("{}: {e}", card_path.display())))?;
        let mut vs = VarStore::new(device);
        let net = GraspNet::for_config(&vs.root(), &card.config);
        vs.load(run.join("model.safetensors")).map_err(TrainError::Torch)?;
        Ok(Self { _vs: vs, net, norm: card.normalization, device, card })
    }

    /// Scores flattened raw patches (`n × 363`, mm, the schema's layout): predicted quality
    /// in N, lower is better; for a classifier, the predicted level (0 best).
    pub fn score(&self, patches: &[f32]) -> Vec<f32> {
        predict(&self.net, &self.norm, patches, self.device)
    }

    /// Whether the model is a classifier into quality levels.
    pub fn is_classifier(&self) -> bool {
        self.net.is_classifier()
    }
}

/// The planner's view of a trained model: `suction plan --scorer model` and the picking
/// benchmark's CNN planners score through this.
impl suction_plan::score::Scorer for Scorer {
    fn name(&self) -> String {
        if self.is_classifier() {
            "model (classifier: predicted level)".into()
        } else {
            "model".into()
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
}
