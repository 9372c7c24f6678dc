//! Steps 2.5–2.6: scoring cropped patches. A [`Scorer`] maps patches to predicted quality in
//! newtons, lower is better (the dataset's label). The trained CNN implements it in the
//! torch-linked `suction` build; the baselines here need no model.

use crate::candidates::Candidate;
use crate::error::PlanError;
use crate::preprocess::Preprocessed;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use suction_grasp::baseline::{Observation, patch_metric_quality, plane_fit_quality};
use suction_grasp::patch::PATCH_LEN;
use suction_grasp::{MetricConfig, Radius};

/// Scores a batch of patches.
pub trait Scorer {
    /// A short name for reports (`model`, `plane-fit`, …).
    fn name(&self) -> String;

    /// Called once per plan before the first [`Scorer::score`] batch, with the candidates in
    /// the order their patches will come. Scorers that read the patch only ignore it; the
    /// picking benchmark's geometric planners (nearest-centroid, the oracle) need where each
    /// candidate lies.
    fn prepare(&mut self, _pre: &Preprocessed, _candidates: &[Candidate]) {}

    /// Predicted quality (N, lower is better) of each patch; `patches` holds `n × 363` values
    /// in the dataset's layout, `table_mm[i]` the table's height relative to patch `i`'s centre.
    fn score(
        &mut self,
        patches: &[f32],
        radius: Radius,
        table_mm: &[f32],
    ) -> Result<Vec<f32>, PlanError>;

    /// [`Scorer::score`] and, for a scorer with a seal head (the trained CNN), each patch's
    /// seal probability `p̂`, which the plan reports beside the quality. The default scores
    /// and has none.
    fn score_with_seal(
        &mut self,
        patches: &[f32],
        radius: Radius,
        table_mm: &[f32],
    ) -> Result<(Vec<f32>, Option<Vec<f32>>), PlanError> {
        Ok((self.score(patches, radius, table_mm)?, None))
    }
}

fn observations<'a>(
    patches: &'a [f32],
    radius: Radius,
    table_mm: &'a [f32],
) -> impl IndexedParallelIterator<Item = Observation<'a>> {
    patches
        .par_chunks_exact(PATCH_LEN)
        .zip(table_mm.par_iter())
        .map(move |(patch, &t)| Observation { patch, radius, table_mm: t })
}

/// The plane-fit baseline: `2 F_N sin(α/2)` of the patch's least-squares plane.
#[derive(Debug, Clone)]
pub struct PlaneFit {
    /// The metric's normal force.
    pub f_n: f64,
}

impl Scorer for PlaneFit {
    fn name(&self) -> String {
        "plane-fit".into()
    }
    fn score(
        &mut self,
        patches: &[f32],
        radius: Radius,
        table_mm: &[f32],
    ) -> Result<Vec<f32>, PlanError> {
        Ok(observations(patches, radius, table_mm)
            .map(|o| plane_fit_quality(&o, self.f_n) as f32)
            .collect())
    }
}

/// The patch-metric baseline: the label's seal test and QP on the observed patch.
#[derive(Debug, Clone)]
pub struct PatchMetric {
    /// The metric's constants.
    pub metric: MetricConfig,
}

impl Scorer for PatchMetric {
    fn name(&self) -> String {
        "patch-metric".into()
    }
    fn score(
        &mut self,
        patches: &[f32],
        radius: Radius,
        table_mm: &[f32],
    ) -> Result<Vec<f32>, PlanError> {
        Ok(observations(patches, radius, table_mm)
            .map(|o| patch_metric_quality(&o, &self.metric) as f32)
            .collect())
    }
}

/// Uniform random scores in `[0, F_N)`: the floor any planner must clear.
#[derive(Debug, Clone)]
pub struct RandomScorer {
    rng: ChaCha8Rng,
    f_n: f64,
}

impl RandomScorer {
    /// A seeded random scorer.
    pub fn new(seed: u64, f_n: f64) -> Self {
        Self { rng: ChaCha8Rng::seed_from_u64(seed ^ 0x5C0BE), f_n }
    }
}

impl Scorer for RandomScorer {
    fn name(&self) -> String {
        "random".into()
    }
    fn score(&mut self, patches: &[f32], _: Radius, _: &[f32]) -> Result<Vec<f32>, PlanError> {
        Ok((0..patches.len() / PATCH_LEN)
            .map(|_| (self.rng.random::<f64>() * self.f_n) as f32)
            .collect())
    }
}
