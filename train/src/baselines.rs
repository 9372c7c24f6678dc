//! The baselines every model is reported beside, on the same held-out rows:
//!
//! - `mean`: always the training split's mean quality (what the error metrics must beat);
//! - `plane-fit`: `2 F_N sin(α/2)` from the least-squares plane of the observed patch inside
//!   the cup, `F_N` when the patch shows the table inside the ring;
//! - `patch-metric`: the label's own seal test and QP on the observed (noisy) patch taken as
//!   the height field — what an analytic planner does without learning.
//!
//! The scorers themselves live in `suction_grasp::baseline` (the planner uses them too).

pub use crate::card::BaselineResult;
use crate::data::Examples;
use crate::metrics::{EvalOptions, evaluate};
use rayon::prelude::*;
use std::time::Instant;
use suction_grasp::MetricConfig;
use suction_grasp::baseline::{Observation, patch_metric_quality, plane_fit_quality};
use suction_grasp::math::Radius;
use suction_schema::PATCH_LEN;

/// The names of the baselines, in table order.
pub const BASELINES: [&str; 3] = ["mean", "plane-fit", "patch-metric"];

/// Scores the rows of `ex` with baseline `name`; `None` for an unknown name.
pub fn baseline_scores(
    name: &str,
    ex: &Examples,
    metric: &MetricConfig,
    train_mean: f32,
) -> Option<Vec<f32>> {
    let f_n = metric.normal_force();
    let obs = |i: usize| Observation {
        patch: &ex.patches[i * PATCH_LEN..(i + 1) * PATCH_LEN],
        radius: Radius::from_mm(ex.radius_mm[i] as f64),
        table_mm: ex.table_mm[i],
    };
    let rows = 0..ex.len();
    Some(match name {
        "mean" => vec![train_mean; ex.len()],
        "plane-fit" => {
            rows.into_par_iter().map(|i| plane_fit_quality(&obs(i), f_n) as f32).collect()
        }
        "patch-metric" => {
            rows.into_par_iter().map(|i| patch_metric_quality(&obs(i), metric) as f32).collect()
        }
        _ => return None,
    })
}

/// Baseline `name`'s score of each row in `results` (`None` when absent, or read back from a
/// file, which does not keep them). The patch metric's are the check of
/// [`crate::metrics::surest_checked`].
pub fn scores_of<'a>(results: &'a [BaselineResult], name: &str) -> Option<&'a [f32]> {
    results
        .iter()
        .find(|b| b.name == name && !b.predictions.is_empty())
        .map(|b| b.predictions.as_slice())
}

/// Every baseline on the rows of `ex`.
pub fn run_baselines(
    ex: &Examples,
    metric: &MetricConfig,
    train_mean: f32,
    opts: &EvalOptions,
) -> Vec<BaselineResult> {
    BASELINES
        .iter()
        .map(|&name| {
            let t0 = Instant::now();
            let pred = baseline_scores(name, ex, metric, train_mean).expect("known baseline");
            let secs = t0.elapsed().as_secs_f64();
            BaselineResult {
                name: name.into(),
                metrics: evaluate(&pred, &ex.truth(), opts),
                ms_per_2000: secs * 1000.0 * 2000.0 / ex.len().max(1) as f64,
                threads: rayon::current_num_threads(),
                predictions: pred,
            }
        })
        .collect()
}
