//! A trained model scored beside the baselines on any dataset's rows — the training
//! run's own held-out split, or a fresh dataset made with another seed (the honest check) —
//! and the table that shows them.

use crate::Scorer;
use crate::TrainError;
use crate::baselines::{BaselineResult, run_baselines};
use crate::data::{Rows, ShardSet, read_rows};
use crate::metrics::{Metrics, evaluate};
use crate::run::eval_options;
use serde::{Deserialize, Serialize};
use std::path::Path;
use std::time::Instant;

/// A model and the baselines on the same rows.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Evaluation {
    /// The run folder of the model.
    pub model: String,
    /// The dataset folder scored.
    pub dataset: String,
    /// SHA-256 of its manifest.
    pub dataset_manifest_sha256: String,
    /// Which rows (`test` or `all`).
    pub rows: String,
    /// The model's metrics.
    pub metrics: Metrics,
    /// The model's median time to score 2,000 candidates in one batch (ms).
    pub ms_per_2000: f64,
    /// Symmetries each prediction was averaged over (1: none).
    #[serde(default = "one")]
    pub symmetries: u8,
    /// The baselines.
    pub baselines: Vec<BaselineResult>,
    /// The model's prediction (N) for each scored row, in the order the rows were read (the
    /// dataset's shard order), beside its label: see [`Evaluation::write_predictions`].
    #[serde(skip)]
    pub predictions: Vec<ScoredRow>,
}

/// One scored row: its label and the model's prediction.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ScoredRow {
    /// The label (N).
    pub quality: f32,
    /// The row's `sealed_fraction`.
    pub sealed_fraction: f32,
    /// The model's prediction (N).
    pub prediction: f32,
}

impl Evaluation {
    /// Writes the scored rows as CSV (`row,quality,sealed_fraction,prediction`; `row` counts
    /// the selected rows in shard order), for analysis beyond the summary metrics.
    pub fn write_predictions(&self, path: &Path) -> Result<(), TrainError> {
        use std::fmt::Write;
        let mut text = String::from("row,quality,sealed_fraction,prediction\n");
        for (i, r) in self.predictions.iter().enumerate() {
            let _ = writeln!(text, "{i},{},{},{}", r.quality, r.sealed_fraction, r.prediction);
        }
        suction_schema::write_atomic(path, text.as_bytes()).map_err(|e| TrainError::io(path, e))
    }
}

/// Median time (ms) for `scorer` to score `n` patches in one batch, taken from `patches`
/// (repeated when there are fewer), over `repeats` runs after a warm-up.
pub fn time_scoring(scorer: &Scorer, patches: &[f32], n: usize, repeats: usize) -> f64 {
    let per = suction_schema::PATCH_LEN;
    let have = patches.len() / per;
    if have == 0 || n == 0 {
        return 0.0;
    }
    let batch: Vec<f32> = (0..n)
        .flat_map(|i| patches[(i % have) * per..(i % have + 1) * per].iter().copied())
        .collect();
    let _ = scorer.score(&batch);
    let mut t: Vec<f64> = (0..repeats.max(1))
        .map(|_| {
            let t0 = Instant::now();
            let _ = scorer.score(&batch);
            t0.elapsed().as_secs_f64() * 1e3
        })
        .collect();
    t.sort_by(f64::total_cmp);
    t[t.len() / 2]
}

/// Scores up to `limit` rows (`0`: all) of `data` selected by `rows` with the model in `run`
/// and with every baseline.
pub fn evaluate_run(
    run: &Path,
    data: &Path,
    rows: Rows,
    limit: u64,
    device: tch::Device,
    symmetries: u8,
) -> Result<Evaluation, TrainError> {
    let scorer = Scorer::load(run, device)?.with_symmetries(symmetries);
    if scorer.is_classifier() {
        return Err(TrainError::NotARegressor { run: run.into() });
    }
    let shards = ShardSet::open(data)?;
    let ex = read_rows(&shards.files, rows, limit)?;
    if ex.is_empty() {
        return Err(TrainError::NoRows { data: data.into(), what: "no rows selected" });
    }
    let f_n = shards.metric.normal_force() as f32;
    let opts = eval_options(&scorer.card.config, f_n);
    let pred = scorer.score(&ex.patches);
    let metrics = evaluate(&pred, &ex.truth(), &opts);
    let ms_per_2000 = time_scoring(&scorer, &ex.patches, 2000, 5);
    // The mean predictor answers with the mean of the data the model was trained on.
    let train_mean = match ShardSet::open(Path::new(&scorer.card.dataset)) {
        Ok(t) => {
            read_rows(&t.files, Rows::Train { validation_fraction: 0.0 }, 20_000)?.mean_quality()
        }
        Err(_) => ex.mean_quality(),
    };
    let baselines = run_baselines(&ex, &shards.metric, train_mean, &opts);
    Ok(Evaluation {
        model: run.display().to_string(),
        dataset: data.display().to_string(),
        dataset_manifest_sha256: shards.manifest_sha256,
        rows: match rows {
            Rows::All => "all".into(),
            _ => "test".into(),
        },
        metrics,
        ms_per_2000,
        symmetries: scorer.symmetries(),
        baselines,
        predictions: (0..ex.len())
            .map(|i| ScoredRow {
                quality: ex.quality[i],
                sealed_fraction: ex.sealed_fraction[i],
                prediction: pred[i],
            })
            .collect(),
    })
}

fn one() -> u8 {
    1
}

/// The header of [`table_row`]'s Markdown table.
pub const TABLE_HEADER: &str = "| scorer | Spearman all / sealed / fully sealed | top-10-of-2,000 | regret@1 mean / p90 (N) | seal AUC | abs / rel error | RMSE (N) | ms per 2,000 |\n|---|---|---:|---:|---:|---:|---:|---:|\n";

/// One row of the metrics table.
pub fn table_row(name: &str, m: &Metrics, ms_per_2000: Option<f64>) -> String {
    format!(
        "| {name} | {:.3} / {:.3} / {:.3} | {:.3} | {:.2} / {:.2} | {:.3} | {:.2} / {:.3} | {:.2} | {} |\n",
        m.spearman,
        m.spearman_sealed,
        m.spearman_fully_sealed,
        m.top10_precision,
        m.regret_at_1,
        m.regret_at_1_p90,
        m.seal_auc,
        m.abs_error,
        m.rel_error,
        m.rmse,
        ms_per_2000.map_or("–".into(), |t| format!("{t:.1}")),
    )
}

/// The model and its baselines as a Markdown table.
pub fn table(model: &str, m: &Metrics, ms: Option<f64>, baselines: &[BaselineResult]) -> String {
    let mut s = String::from(TABLE_HEADER);
    s += &table_row(model, m, ms);
    for b in baselines {
        let ms = (b.name != "mean").then_some(b.ms_per_2000);
        s += &table_row(&format!("baseline: {}", b.name), &b.metrics, ms);
    }
    s
}
