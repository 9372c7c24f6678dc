//! The run folder's records, defined once for the trainer and every reader (`suction plan`,
//! the sweeps, the picking benchmark): the model card (`model.json`), the convergence verdict
//! in it, and the per-epoch metrics log (`metrics.jsonl`, `metrics.csv`).

use crate::TrainError;
use crate::calibration::Calibration;
use crate::config::{ModelConfig, TrainConfig};
use crate::data::Normalization;
use crate::metrics::Metrics;
use serde::{Deserialize, Serialize};
use std::io::Write;
use std::path::Path;

/// A baseline's metrics and cost.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BaselineResult {
    /// `mean`, `plane-fit` or `patch-metric`.
    pub name: String,
    /// Its metrics on the held-out rows.
    pub metrics: Metrics,
    /// Milliseconds to score 2,000 candidates, from the time over all rows on the threads
    /// given (`threads`).
    pub ms_per_2000: f64,
    /// Threads it ran on.
    pub threads: usize,
    /// Its score (N) for each row, in the rows' order (not serialised: the CSV of
    /// `suction-train evaluate --predictions` carries them).
    #[serde(skip)]
    pub predictions: Vec<f32>,
}

/// A prediction below this (N) is a confident "excellent grasp" in [`ObjectRow`].
pub const CONFIDENT_BELOW: f32 = 1.0;
/// A true quality, or a regret, above this (N) is a leak in [`ObjectRow`]: a partial seal
/// where the model promised a good one.
pub const LEAK_ABOVE: f32 = crate::metrics::CATASTROPHIC_ABOVE as f32;

/// One object's part in a model's planning mistakes. At 50 groups regret@1 is decided by a
/// few catastrophic picks, and they concentrate on a few objects (on the YCB model, 12 of 13
/// fell on the Rubik's cube, `docs/experiments.md`): this says which, on every evaluation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ObjectRow {
    /// The object (the shards' `mesh` column).
    pub mesh: String,
    /// Scored rows on it.
    pub rows: u64,
    /// Share of them that seal under some of the cup's rotations but not all.
    pub partial_seal_share: f64,
    /// Rows predicted below [`CONFIDENT_BELOW`] N.
    pub confident: u64,
    /// Of those, rows truly above [`LEAK_ABOVE`] N.
    pub confident_leaking: u64,
    /// Mean true `sealed_fraction` of the confident rows (what the seal head is trained on).
    pub confident_sealed_fraction: f64,
    /// Mean seal probability `p̂` of the confident rows, for a model with a seal head.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub confident_seal_probability: Option<f64>,
    /// Groups (those of the metrics) whose best-ranked row is on this object.
    pub picks: u64,
    /// Of those, picks whose regret is above [`LEAK_ABOVE`] N.
    pub catastrophic_picks: u64,
}

/// A model's trees in its card ([`crate::ModelCard::trees`]): their network weight and the
/// mix's metrics on the run's test rows, beside the network's own (`ModelCard::metrics`).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct TreesCard {
    /// The network's weight `w` in the mix.
    pub weight: f32,
    /// The mix on the test rows of the card's `metrics` (calibrated network, then the mix).
    pub metrics: crate::metrics::Metrics,
}
/// The model card written beside the final model.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ModelCard {
    /// Architecture.
    pub model: ModelConfig,
    /// Trainable parameters.
    pub parameters: i64,
    /// Input and target normalisation.
    pub normalization: Normalization,
    /// The dataset folder trained on.
    pub dataset: String,
    /// SHA-256 of its manifest.
    pub dataset_manifest_sha256: String,
    /// What the training data is: its sources and their shares, and why
    /// ([`suction_dataset::DatasetConfig::sources`]); absent in cards written before it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub data: Option<String>,
    /// The training config.
    pub config: TrainConfig,
    /// Epochs trained.
    pub epochs: u32,
    /// The epoch whose weights are the model (the best validation loss).
    #[serde(default)]
    pub best_epoch: u32,
    /// Whether training reached a plateau, and why it is judged so.
    #[serde(default)]
    pub convergence: Convergence,
    /// Metrics of the network on the held-out (test) split.
    pub metrics: Metrics,
    /// With trees fitted beside the network ([`crate::trees`]): the mix, which is what the
    /// saved model scores ([`crate::Scorer::load`]), on the same test rows as `metrics`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub trees: Option<TreesCard>,
    /// Metrics of the model on the validation split (carved from the training rows).
    #[serde(default)]
    pub validation: Option<Metrics>,
    /// The monotone map from the network's prediction to the reported quality, fitted on the
    /// validation split (`[recipe] calibrate`); every prediction of the model goes through it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub calibration: Option<Calibration>,
    /// [`ModelCard::metrics`] before the calibration: the same ranking metrics, the network's
    /// own errors.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub uncalibrated: Option<Metrics>,
    /// The baselines on the same held-out rows.
    #[serde(default)]
    pub baselines: Vec<BaselineResult>,
    /// The network's mistakes (without its trees) on the test rows by object
    /// ([`crate::evaluation::by_object`]), most catastrophic picks first; empty for a
    /// classifier and in cards written before it.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub objects: Vec<ObjectRow>,
    /// Input layout.
    pub input: String,
    /// Output meaning.
    pub output: String,
}

/// The weights file of a trained run, beside its card.
pub const WEIGHTS_FILE: &str = "model.safetensors";

impl ModelCard {
    /// Reads `run/model.json`.
    pub fn read(run: &Path) -> Result<Self, TrainError> {
        let path = run.join("model.json");
        let text = std::fs::read(&path).map_err(|e| TrainError::io(&path, e))?;
        serde_json::from_slice(&text).map_err(|source| TrainError::Json { path, source })
    }
}

/// Whether a run converged: its validation loss stopped improving.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Convergence {
    /// Reached a plateau (last epoch improved the validation loss by less than the recipe's
    /// `plateau_tolerance`) or stopped early.
    pub converged: bool,
    /// Stopped by early stopping.
    pub stopped_early: bool,
    /// Relative improvement of the validation loss in the last epoch (positive: better).
    pub last_improvement: f64,
    /// A sentence saying which.
    pub reason: String,
}

/// Judges convergence from the validation losses, one per epoch.
pub fn convergence(val_losses: &[f64], tolerance: f64, stopped_early: bool) -> Convergence {
    let last_improvement = match val_losses {
        [.., a, b] if *a > 0.0 => (a - b) / a,
        _ => f64::INFINITY,
    };
    let plateau = last_improvement < tolerance;
    let reason = if stopped_early {
        "stopped early: the validation loss stopped improving".to_string()
    } else if val_losses.len() < 2 {
        "not converged: fewer than 2 epochs, no plateau can be judged".to_string()
    } else if plateau {
        format!(
            "converged: the last epoch improved the validation loss by {:.1} % (< {:.0} %)",
            100.0 * last_improvement,
            100.0 * tolerance
        )
    } else {
        format!(
            "not converged: the last epoch still improved the validation loss by {:.1} % (>= {:.0} %); train longer",
            100.0 * last_improvement,
            100.0 * tolerance
        )
    };
    Convergence {
        converged: stopped_early || (val_losses.len() >= 2 && plateau),
        stopped_early,
        last_improvement: if last_improvement.is_finite() { last_improvement } else { 0.0 },
        reason,
    }
}

/// One epoch's log line.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct EpochLog {
    /// Epoch (1-based).
    pub epoch: u32,
    /// Learning rate used.
    pub lr: f64,
    /// Mean training loss (MSE on normalised targets).
    pub train_loss: f64,
    /// Training examples seen.
    pub examples: u64,
    /// Training throughput.
    pub examples_per_s: f64,
    /// Data-parallel workers that trained the epoch ([`crate::parallel`]; 0 in logs written
    /// before they existed).
    #[serde(default)]
    pub workers: usize,
    /// The training loss on the validation split.
    #[serde(default)]
    pub validation_loss: f64,
    /// Validation metrics.
    #[serde(default)]
    pub validation: Option<Metrics>,
    /// Held-out (test) metrics.
    #[serde(flatten)]
    pub metrics: Metrics,
}

impl EpochLog {
    /// The epoch's line in `suction-train train`'s log.
    pub fn line(&self) -> String {
        let m = &self.metrics;
        format!(
            "epoch {:>3}: lr {:.2e}, train loss {:.4}, val loss {:.4}, {:.0} ex/s ({} workers) | test spearman {:.3} / sealed {:.3} / fully sealed {:.3}, top10 {:.2}, regret@1 {:.2} N{}, rel {:.3}, rmse {:.2} N",
            self.epoch,
            self.lr,
            self.train_loss,
            self.validation_loss,
            self.examples_per_s,
            self.workers,
            m.spearman,
            m.spearman_sealed,
            m.spearman_fully_sealed,
            m.top10_precision,
            m.regret_at_1,
            m.sure_pick
                .as_ref()
                .map_or(String::new(), |p| format!(" (sure pick {:.2} N)", p.regret_at_1)),
            m.rel_error,
            m.rmse,
        )
    }
}

/// Reads a run folder's `metrics.jsonl`: one [`EpochLog`] per finished epoch, in order
/// (empty when the run has not finished an epoch yet).
pub fn read_logs(run: &Path) -> Result<Vec<EpochLog>, TrainError> {
    let path = run.join("metrics.jsonl");
    let text = match std::fs::read_to_string(&path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Vec::new()),
        Err(e) => return Err(TrainError::io(&path, e)),
    };
    text.lines()
        .filter(|l| !l.trim().is_empty())
        .map(|l| {
            serde_json::from_str(l)
                .map_err(|source| TrainError::Json { path: path.clone(), source })
        })
        .collect()
}

/// The columns of `metrics.csv`. The last three (the sure pick, empty for a model without a
/// seal head) came in the 2026-12-18 run: a run resumed from an older file keeps its older header.
const CSV_HEADER: &str = "epoch,lr,train_loss,validation_loss,examples,examples_per_s,mse,abs_error,rel_error,spearman,spearman_sealed,spearman_fully_sealed,top10_precision,regret_at_1,regret_at_1_p90,seal_auc,mse_of_mean,sure_pick_regret_at_1,sure_pick_catastrophic,best_ranked_catastrophic";

/// Appends one epoch to `metrics.jsonl` and `metrics.csv` (with a header when new).
pub(crate) fn append_logs(out: &Path, e: &EpochLog) -> Result<(), TrainError> {
    let open = |name: &str| {
        let p = out.join(name);
        std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(&p)
            .map_err(|e| TrainError::io(&p, e))
    };
    let mut j = open("metrics.jsonl")?;
    writeln!(j, "{}", serde_json::to_string(e).expect("serializable"))
        .map_err(|err| TrainError::io(out, err))?;
    let csv_path = out.join("metrics.csv");
    let existing = match std::fs::read_to_string(&csv_path) {
        Ok(text) => Some(text.lines().next().unwrap_or_default().to_string()),
        Err(err) if err.kind() == std::io::ErrorKind::NotFound => None,
        Err(err) => return Err(TrainError::io(&csv_path, err)),
    };
    let with_sure_pick = existing.as_deref().is_none_or(|h| h == CSV_HEADER);
    let m = &e.metrics;
    let mut row: Vec<String> = vec![
        e.epoch.to_string(),
        e.lr.to_string(),
        e.train_loss.to_string(),
        e.validation_loss.to_string(),
        e.examples.to_string(),
        format!("{:.1}", e.examples_per_s),
    ];
    row.extend(
        [
            m.mse,
            m.abs_error,
            m.rel_error,
            m.spearman,
            m.spearman_sealed,
            m.spearman_fully_sealed,
            m.top10_precision,
            m.regret_at_1,
            m.regret_at_1_p90,
            m.seal_auc,
            m.mse_of_mean,
        ]
        .map(|v| v.to_string()),
    );
    if with_sure_pick {
        match &m.sure_pick {
            Some(p) => row.extend([
                p.regret_at_1.to_string(),
                p.catastrophic.to_string(),
                p.best_ranked_catastrophic.to_string(),
            ]),
            None => row.extend([String::new(), String::new(), String::new()]),
        }
    }
    let mut c = csv::Writer::from_writer(open("metrics.csv")?);
    let fail = |err: csv::Error| TrainError::io(&csv_path, err.into());
    if existing.is_none() {
        c.write_record(CSV_HEADER.split(',')).map_err(fail)?;
    }
    c.write_record(&row).map_err(fail)?;
    c.flush().map_err(|err| TrainError::io(&csv_path, err))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn epoch_log(epoch: u32) -> EpochLog {
        use crate::metrics::{EvalOptions, Truth, evaluate, sure_pick};
        let quality: Vec<f32> = (0..40).map(|i| (i % 7) as f32).collect();
        let sealed_fraction = vec![1.0; 40];
        let truth = Truth { quality: &quality, sealed_fraction: &sealed_fraction };
        let opts = EvalOptions { group: 8, min_groups: 2, ..Default::default() };
        let pred: Vec<f32> = quality.iter().rev().copied().collect();
        let mut metrics = evaluate(&pred, &truth, &opts);
        metrics.sure_pick = Some(sure_pick(&pred, &[0.9; 40], None, &truth, &opts));
        EpochLog {
            epoch,
            lr: 1e-3,
            train_loss: 1.0,
            examples: 40,
            examples_per_s: 10.0,
            workers: 1,
            validation_loss: 1.0,
            validation: None,
            metrics,
        }
    }

    #[test]
    fn metrics_csv_carries_the_sure_pick_and_keeps_an_older_header() {
        let dir = tempfile::tempdir().unwrap();
        append_logs(dir.path(), &epoch_log(1)).unwrap();
        append_logs(dir.path(), &epoch_log(2)).unwrap();
        let text = std::fs::read_to_string(dir.path().join("metrics.csv")).unwrap();
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(lines[0], CSV_HEADER);
        let columns = CSV_HEADER.split(',').count();
        let sure = epoch_log(1).metrics.sure_pick.unwrap();
        for l in &lines[1..] {
            let f: Vec<&str> = l.split(',').collect();
            assert_eq!(f.len(), columns, "{l}");
            assert_eq!(f[columns - 3].parse::<f64>().unwrap(), sure.regret_at_1);
            assert_eq!(f[columns - 1].parse::<u64>().unwrap(), sure.best_ranked_catastrophic);
        }
        // A run resumed from a file with the older header goes on in its columns.
        let old = tempfile::tempdir().unwrap();
        let header = CSV_HEADER.rsplitn(4, ',').last().unwrap();
        std::fs::write(old.path().join("metrics.csv"), format!("{header}\n")).unwrap();
        append_logs(old.path(), &epoch_log(3)).unwrap();
        let text = std::fs::read_to_string(old.path().join("metrics.csv")).unwrap();
        let columns = header.split(',').count();
        assert!(text.lines().all(|l| l.split(',').count() == columns), "{text}");
    }

    #[test]
    fn convergence_is_a_plateau_of_the_validation_loss() {
        let c = convergence(&[1.0, 0.5, 0.45], 0.02, false);
        assert!(!c.converged, "10 % better in the last epoch");
        assert!(c.reason.contains("not converged"));
        assert!((c.last_improvement - 0.1).abs() < 1e-12);
        let c = convergence(&[1.0, 0.5, 0.495], 0.02, false);
        assert!(c.converged, "1 % better: a plateau");
        assert!(convergence(&[1.0, 0.5, 0.6], 0.02, false).converged, "worse: a plateau");
        assert!(!convergence(&[1.0], 0.02, false).converged, "one epoch says nothing");
        assert!(convergence(&[1.0, 0.5, 0.3], 0.02, true).converged, "stopped early");
    }
}
