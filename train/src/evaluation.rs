//! A trained model scored beside the baselines on any dataset's rows — the training
//! run's own held-out split, or a fresh dataset made with another seed (the honest check) —
//! and the table that shows them.

use crate::Scorer;
use crate::TrainError;
use crate::baselines::{BaselineResult, run_baselines};
use crate::data::{Examples, Rows, ShardSet, read_rows};
use crate::metrics::{EvalOptions, Metrics, evaluate};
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
    /// The model's metrics (calibrated, as the model scores).
    pub metrics: Metrics,
    /// The model's metrics before its calibration, when it has one: the same order, the
    /// network's own errors.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub uncalibrated: Option<Metrics>,
    /// The model's median time to score 2,000 candidates in one batch (ms).
    pub ms_per_2000: f64,
    /// Symmetries each prediction was averaged over (1: none).
    #[serde(default = "one")]
    pub symmetries: u8,
    /// The baselines.
    pub baselines: Vec<BaselineResult>,
    /// Which of the two heads limits the model (`suction-train evaluate --heads`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub heads: Option<HeadOracle>,
    /// The model's prediction (N) for each scored row, in the order the rows were read (the
    /// dataset's shard order), beside its label: see [`Evaluation::write_predictions`].
    #[serde(skip)]
    pub predictions: Vec<ScoredRow>,
}

/// The seal-head model scored with one of its heads replaced by the truth, before the
/// calibration, on the same rows: what each head costs the ranking.
///
/// The prediction is `(1 − s) F_N + s q_s` ([`crate::data::Normalization::combine`]) with
/// either the row's own `sealed_fraction` for `s` and the quality head's `q̂_s`, or the seal
/// probability `p̂` and the row's own `q_s`. The closer a row comes to the model's, the less
/// the exact head would have helped.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct HeadOracle {
    /// The true sealed share in place of the seal probability.
    pub true_seal: Metrics,
    /// The true sealed quality in place of the quality head's, on the rows that seal at all
    /// (where `q_s` exists; the others keep the head's value, weighted by `p̂`).
    pub true_quality: Metrics,
}

/// [`HeadOracle`] on `ex` from the seal heads' outputs ([`Scorer::seal_heads`]) of a model
/// with normalisation `norm`.
pub fn head_oracle(
    heads: &[(f32, f32)],
    norm: &crate::data::Normalization,
    ex: &Examples,
    opts: &EvalOptions,
) -> HeadOracle {
    let (q, s) = (&ex.quality, &ex.sealed_fraction);
    let true_seal: Vec<f32> =
        heads.iter().enumerate().map(|(i, &(_, y))| norm.combine(s[i], y)).collect();
    let true_quality: Vec<f32> = heads
        .iter()
        .enumerate()
        .map(|(i, &(p, y))| norm.combine(p, if s[i] > 0.0 { norm.target(q[i], s[i]) } else { y }))
        .collect();
    HeadOracle {
        true_seal: evaluate(&true_seal, &ex.truth(), opts),
        true_quality: evaluate(&true_quality, &ex.truth(), opts),
    }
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
    /// The seal head's probability `p̂` (one view), when the model has a seal head and the
    /// heads were scored (`--heads`).
    pub seal_probability: Option<f32>,
}

impl Evaluation {
    /// Writes the scored rows as CSV (`row,quality,sealed_fraction,prediction,seal_probability`;
    /// `row` counts the selected rows in shard order; the last column is empty unless the
    /// heads were scored), for analysis beyond the summary metrics.
    pub fn write_predictions(&self, path: &Path) -> Result<(), TrainError> {
        use std::fmt::Write;
        let mut text = String::from("row,quality,sealed_fraction,prediction,seal_probability\n");
        for (i, r) in self.predictions.iter().enumerate() {
            let p = r.seal_probability.map_or(String::new(), |p| p.to_string());
            let _ = writeln!(text, "{i},{},{},{},{p}", r.quality, r.sealed_fraction, r.prediction);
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
/// and with every baseline; each prediction averaged over `symmetries` views of the patch, or
/// as the model's recipe says (`None`).
pub fn evaluate_run(
    run: &Path,
    data: &Path,
    rows: Rows,
    limit: u64,
    device: tch::Device,
    symmetries: Option<u8>,
    heads: bool,
) -> Result<Evaluation, TrainError> {
    let scorer = Scorer::load(run, device)?;
    let scorer = match symmetries {
        Some(n) => scorer.with_symmetries(n),
        None => scorer,
    };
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
    let mut pred = scorer.score_uncalibrated(&ex.patches);
    let uncalibrated = scorer.calibration().map(|c| {
        let raw = evaluate(&pred, &ex.truth(), &opts);
        c.apply_all(&mut pred);
        raw
    });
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
    let seal = if heads { scorer.seal_heads(&ex.patches) } else { None };
    let heads = seal.as_ref().map(|h| head_oracle(h, &scorer.card.normalization, &ex, &opts));
    Ok(Evaluation {
        model: run.display().to_string(),
        dataset: data.display().to_string(),
        dataset_manifest_sha256: shards.manifest_sha256,
        rows: match rows {
            Rows::All => "all".into(),
            _ => "test".into(),
        },
        metrics,
        uncalibrated,
        ms_per_2000,
        symmetries: scorer.symmetries(),
        baselines,
        heads,
        predictions: (0..ex.len())
            .map(|i| ScoredRow {
                quality: ex.quality[i],
                sealed_fraction: ex.sealed_fraction[i],
                prediction: pred[i],
                seal_probability: seal.as_ref().map(|h| h[i].0),
            })
            .collect(),
    })
}

fn one() -> u8 {
    1
}

/// The file name `suction-train evaluate` gives an evaluation of `run` on `data` by default.
pub fn evaluation_file(run: &Path, data: &Path) -> std::path::PathBuf {
    let name = data.file_name().map_or_else(|| "data".into(), |n| n.to_string_lossy().into_owned());
    run.join(format!("evaluation-{name}.json"))
}

/// The evaluations stored in a run folder (`evaluation-*.json`) that scored the model as it
/// scores (averaged over its `symmetries` views of each patch, [`Scorer::symmetries`]) on a
/// dataset other than the one it was trained on (another manifest): the
/// fresh-seed check of `train/README.md`. Most rows first; unreadable files are skipped (the
/// folder is the user's, and a half-written file must not stop a report).
pub fn other_dataset_evaluations(
    run: &Path,
    trained_on_sha256: &str,
    symmetries: u8,
) -> Vec<Evaluation> {
    let Ok(dir) = std::fs::read_dir(run) else { return Vec::new() };
    let mut found: Vec<Evaluation> = dir
        .filter_map(|e| e.ok())
        .filter(|e| {
            let n = e.file_name().to_string_lossy().into_owned();
            n.starts_with("evaluation-") && n.ends_with(".json")
        })
        .filter_map(|e| serde_json::from_slice::<Evaluation>(&std::fs::read(e.path()).ok()?).ok())
        .filter(|e| e.symmetries == symmetries && e.dataset_manifest_sha256 != trained_on_sha256)
        .collect();
    found.sort_by(|a, b| b.metrics.rows.cmp(&a.metrics.rows).then(a.dataset.cmp(&b.dataset)));
    found
}

/// The header of [`table_row`]'s Markdown table.
/// The top-10 and regret@1 cells carry their 90 % bootstrap interval over the groups in
/// brackets ([`crate::metrics::bootstrap_mean_interval`]).
pub const TABLE_HEADER: &str = "| scorer | Spearman all / sealed / fully sealed | top-10-of-2,000 [90 % interval] | regret@1 mean [90 % interval] / p90 (N) | seal AUC | abs / rel error | RMSE (N) | ms per 2,000 |\n|---|---|---:|---:|---:|---:|---:|---:|\n";

/// `value [lo–hi]` to `digits` decimals; the value alone for files written before the
/// interval was measured (`[0, 0]` around a non-zero value).
pub fn with_interval(value: f64, interval: [f64; 2], digits: usize) -> String {
    let [lo, hi] = interval;
    if lo == 0.0 && hi == 0.0 && value != 0.0 {
        format!("{value:.digits$}")
    } else {
        format!("{value:.digits$} [{lo:.digits$}–{hi:.digits$}]")
    }
}

/// One row of the metrics table.
pub fn table_row(name: &str, m: &Metrics, ms_per_2000: Option<f64>) -> String {
    format!(
        "| {name} | {:.3} / {:.3} / {:.3} | {} | {} / {:.2} | {:.3} | {:.2} / {:.3} | {:.2} | {} |\n",
        m.spearman,
        m.spearman_sealed,
        m.spearman_fully_sealed,
        with_interval(m.top10_precision, m.top10_ci90, 3),
        with_interval(m.regret_at_1, m.regret_at_1_ci90, 2),
        m.regret_at_1_p90,
        m.seal_auc,
        m.abs_error,
        m.rel_error,
        m.rmse,
        ms_per_2000.map_or("–".into(), |t| format!("{t:.1}")),
    )
}

/// The model, its metrics before calibration (when it has a calibration) and its baselines
/// as a Markdown table.
pub fn table(
    model: &str,
    m: &Metrics,
    uncalibrated: Option<&Metrics>,
    ms: Option<f64>,
    baselines: &[BaselineResult],
) -> String {
    let mut s = String::from(TABLE_HEADER);
    s += &table_row(model, m, ms);
    if let Some(u) = uncalibrated {
        s += &table_row(&format!("{model}, before calibration"), u, None);
    }
    for b in baselines {
        let ms = (b.name != "mean").then_some(b.ms_per_2000);
        s += &table_row(&format!("baseline: {}", b.name), &b.metrics, ms);
    }
    s
}

/// [`HeadOracle`] as two rows of the metrics table, under [`TABLE_HEADER`].
pub fn head_rows(h: &HeadOracle) -> String {
    table_row("model, true seal share (diagnostic)", &h.true_seal, None)
        + &table_row("model, true sealed quality (diagnostic)", &h.true_quality, None)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn write(dir: &Path, file: &str, dataset: &str, sha: &str, rows: usize, symmetries: u8) {
        let metrics = serde_json::json!({
            "rows": rows, "mse": 1.0, "rmse": 1.0, "abs_error": 1.0, "rel_error": 0.2,
            "spearman": 0.9, "spearman_sealed": 0.8, "spearman_fully_sealed": 0.8,
            "top10_precision": 0.4, "regret_at_1": 0.3, "regret_at_1_p90": 0.5, "groups": 1,
            "seal_auc": 0.99, "mse_of_mean": 100.0
        });
        let ev = serde_json::json!({
            "model": "run", "dataset": dataset, "dataset_manifest_sha256": sha, "rows": "all",
            "metrics": metrics, "ms_per_2000": 1.0, "symmetries": symmetries, "baselines": []
        });
        std::fs::write(dir.join(file), serde_json::to_vec(&ev).unwrap()).unwrap();
    }

    #[test]
    fn the_planning_cells_carry_their_interval_when_it_was_measured() {
        assert_eq!(with_interval(0.48, [0.19, 0.99], 2), "0.48 [0.19–0.99]");
        assert_eq!(with_interval(0.468, [0.0, 0.0], 3), "0.468", "a file from before intervals");
        assert_eq!(with_interval(0.0, [0.0, 0.0], 2), "0.00 [0.00–0.00]", "a perfect model");
        let m: Metrics = serde_json::from_value(serde_json::json!({
            "mse": 1.0, "abs_error": 1.0, "rel_error": 0.2, "spearman": 0.9,
            "top10_precision": 0.4, "mse_of_mean": 100.0
        }))
        .expect("metrics written before the intervals still read");
        assert_eq!((m.regret_at_1_ci90, m.top10_ci90), ([0.0; 2], [0.0; 2]));
        assert!(table_row("old", &m, None).contains("| 0.400 | 0.00 [0.00–0.00] / 0.00 |"));
    }

    #[test]
    fn only_evaluations_on_another_dataset_count_as_unseen() {
        let dir = tempfile::tempdir().unwrap();
        let d = dir.path();
        write(d, "evaluation-ycb.json", "shards/ycb", "trained", 30_000, 1);
        write(d, "evaluation-seed7.json", "shards/seed7", "other7", 100_000, 1);
        write(d, "evaluation-seed8.json", "shards/seed8", "other8", 300_000, 1);
        write(d, "evaluation-sym.json", "shards/seed9", "other9", 900_000, 8);
        write(d, "notes.json", "shards/seed10", "other10", 900_000, 1);
        std::fs::write(d.join("evaluation-broken.json"), b"{ half a file").unwrap();
        let found = other_dataset_evaluations(d, "trained", 1);
        let names: Vec<_> = found.iter().map(|e| e.dataset.as_str()).collect();
        // The training set's own split, scoring other than the model's (8 views), other
        // files and a broken file are left out; the largest evaluation comes first.
        assert_eq!(names, ["shards/seed8", "shards/seed7"]);
        let eight = other_dataset_evaluations(d, "trained", 8);
        assert_eq!(eight.iter().map(|e| e.dataset.as_str()).collect::<Vec<_>>(), ["shards/seed9"]);
        assert!(other_dataset_evaluations(&d.join("missing"), "trained", 1).is_empty());
        assert_eq!(
            evaluation_file(Path::new("runs/a"), Path::new("shards/ycb-seed7/")),
            Path::new("runs/a/evaluation-ycb-seed7.json")
        );
    }
}
