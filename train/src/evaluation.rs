//! A trained model scored beside the baselines on any dataset's rows — the training
//! run's own held-out split, or a fresh dataset made with another seed (the honest check) —
//! and the table that shows them.

use crate::Scorer;
use crate::TrainError;
use crate::baselines::{run_baselines, scores_of};
pub use crate::card::{BaselineResult, CONFIDENT_BELOW, LEAK_ABOVE, ObjectRow};
use crate::config::{TrainConfig, quality_class};
use crate::data::{Examples, Labels, Rows, ShardSet, read_labelled, read_meshes, read_rows};
use crate::metrics::evaluate_classes;
use crate::metrics::{EvalOptions, Metrics, best_ranked, evaluate, groups, regret_at_1, sure_pick};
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
    /// The CNN's weight in its mix with the run's trees ([`crate::trees`]); `None`: the
    /// network alone.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub trees_weight: Option<f32>,
    /// Trained runs averaged ([`crate::ensemble`]; 1: one run). An ensemble is scored as a
    /// whole: no `uncalibrated`, `without_trees` or `heads`.
    #[serde(default = "one_run", skip_serializing_if = "is_one_run")]
    pub members: usize,
    /// With trees: the network alone (calibrated) on the same rows.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub without_trees: Option<Metrics>,
    /// The baselines.
    pub baselines: Vec<BaselineResult>,
    /// Which of the two heads limits the model (`suction-train evaluate --heads`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub heads: Option<HeadOracle>,
    /// Per object: which objects make the model's confident mistakes and catastrophic picks
    /// ([`by_object`]); most catastrophic picks first. Empty in files written before it.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub objects: Vec<ObjectRow>,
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

/// [`ObjectRow`]s of `rows` (scored in the order of `meshes`), over the metrics' groups of
/// `opts`; most catastrophic picks first, then most confident leaks, then by name.
pub fn by_object(meshes: &[String], rows: &[ScoredRow], opts: &EvalOptions) -> Vec<ObjectRow> {
    assert_eq!(meshes.len(), rows.len(), "one object per scored row");
    let mut by: std::collections::BTreeMap<&str, ObjectRow> = Default::default();
    for (m, r) in meshes.iter().zip(rows) {
        let o = by.entry(m).or_insert_with(|| ObjectRow {
            mesh: m.clone(),
            rows: 0,
            partial_seal_share: 0.0,
            confident: 0,
            confident_leaking: 0,
            confident_sealed_fraction: 0.0,
            confident_seal_probability: None,
            picks: 0,
            catastrophic_picks: 0,
        });
        o.rows += 1;
        o.partial_seal_share += f64::from(r.sealed_fraction > 0.0 && r.sealed_fraction < 1.0);
        if r.prediction < CONFIDENT_BELOW {
            o.confident += 1;
            o.confident_leaking += u64::from(r.quality > LEAK_ABOVE);
            o.confident_sealed_fraction += f64::from(r.sealed_fraction);
            // Sums here, means below: every row has `p̂` or none has (the model's head).
            if let Some(p) = r.seal_probability {
                *o.confident_seal_probability.get_or_insert(0.0) += f64::from(p);
            }
        }
    }
    // The metrics' own groups, pick and regret, so that the picks here are the ones behind
    // the regret@1 column.
    let pred: Vec<f32> = rows.iter().map(|r| r.prediction).collect();
    let quality: Vec<f32> = rows.iter().map(|r| r.quality).collect();
    for g in groups(rows.len(), opts.group, opts.min_groups, opts.seed) {
        if let Some(i) = best_ranked(&pred, &g) {
            let o = by.get_mut(meshes[i].as_str()).expect("every row's object counted");
            o.picks += 1;
            o.catastrophic_picks +=
                u64::from(regret_at_1(&pred, &quality, &g) > crate::metrics::CATASTROPHIC_ABOVE);
        }
    }
    let mut out: Vec<ObjectRow> = by
        .into_values()
        .map(|mut o| {
            let confident = o.confident.max(1) as f64;
            o.partial_seal_share /= o.rows.max(1) as f64;
            o.confident_sealed_fraction /= confident;
            o.confident_seal_probability = o.confident_seal_probability.map(|s| s / confident);
            o
        })
        .collect();
    out.sort_by(|a, b| {
        (b.catastrophic_picks, b.confident_leaking)
            .cmp(&(a.catastrophic_picks, a.confident_leaking))
            .then_with(|| a.mesh.cmp(&b.mesh))
    });
    out
}

/// The first `top` [`ObjectRow`]s as a Markdown table.
pub fn objects_table(objects: &[ObjectRow], top: usize) -> String {
    let mut s = format!(
        "| object | rows | partial seals | predicted < {CONFIDENT_BELOW} N | of them truly > {LEAK_ABOVE} N | their mean p̂ / true sealed fraction | picks | catastrophic picks (regret > {LEAK_ABOVE} N) |\n|---|---:|---:|---:|---:|---:|---:|---:|\n"
    );
    for o in objects.iter().take(top) {
        let p = o.confident_seal_probability.map_or("–".into(), |p| format!("{p:.3}"));
        s += &format!(
            "| {} | {} | {:.1} % | {} | {} | {p} / {:.3} | {} | {} |\n",
            o.mesh,
            o.rows,
            100.0 * o.partial_seal_share,
            o.confident,
            o.confident_leaking,
            o.confident_sealed_fraction,
            o.picks,
            o.catastrophic_picks
        );
    }
    s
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
    /// The seal head's probability `p̂` (averaged over the same views as the prediction),
    /// when the model has a seal head.
    pub seal_probability: Option<f32>,
}

impl ScoredRow {
    /// The rows `ex` with their predictions `pred` and, when there are any, seal
    /// probabilities `seal`, in the same order.
    pub fn of(ex: &Examples, pred: &[f32], seal: Option<&[f32]>) -> Vec<Self> {
        (0..ex.len())
            .map(|i| ScoredRow {
                quality: ex.quality[i],
                sealed_fraction: ex.sealed_fraction[i],
                prediction: pred[i],
                seal_probability: seal.map(|p| p[i]),
            })
            .collect()
    }
}

impl Evaluation {
    /// Writes the scored rows as CSV
    /// (`row,quality,sealed_fraction,prediction,seal_probability,plane_fit,patch_metric`; `row`
    /// counts the selected rows in shard order; `seal_probability` is empty for a model without
    /// a seal head; the last two are the baselines' scores of the same row), for analysis beyond
    /// the summary metrics — for example, how often the model's best-ranked row is one the
    /// patch metric would have refused.
    pub fn write_predictions(&self, path: &Path) -> Result<(), TrainError> {
        let cell = |scores: Option<&[f32]>, i: usize| {
            scores.and_then(|s| s.get(i)).map_or(String::new(), |v| v.to_string())
        };
        let (plane, patch) =
            (scores_of(&self.baselines, "plane-fit"), scores_of(&self.baselines, "patch-metric"));
        let mut w = csv::Writer::from_writer(Vec::new());
        let header =
            "row,quality,sealed_fraction,prediction,seal_probability,plane_fit,patch_metric";
        w.write_record(header.split(',')).expect("in memory");
        for (i, r) in self.predictions.iter().enumerate() {
            w.write_record([
                i.to_string(),
                r.quality.to_string(),
                r.sealed_fraction.to_string(),
                r.prediction.to_string(),
                r.seal_probability.map_or(String::new(), |p| p.to_string()),
                cell(plane, i),
                cell(patch, i),
            ])
            .expect("in memory");
        }
        let bytes = w.into_inner().expect("in memory");
        suction_schema::write_atomic(path, &bytes).map_err(|e| TrainError::io(path, e))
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

/// The metrics of predictions `pred` for the rows `ex` of a model trained with `cfg`: against
/// the quality for a regressor, against the quality class (the config's thresholds) for a
/// classifier. Training's held-out report and the sweep both score through this, so a
/// member's table and its model card agree.
pub fn held_out_metrics(pred: &[f32], ex: &Examples, cfg: &TrainConfig, f_n: f32) -> Metrics {
    if cfg.class_thresholds.is_empty() {
        evaluate(pred, &ex.truth(), &cfg.eval_options(f_n))
    } else {
        let truth: Vec<f32> =
            ex.quality.iter().map(|&q| quality_class(q, &cfg.class_thresholds) as f32).collect();
        evaluate_classes(pred, &truth, &ex.sealed_fraction)
    }
}

/// Scores up to `limit` rows (`0`: all) of `data` selected by `rows` with the model in `run`
/// and with every baseline; each prediction averaged over `symmetries` views of the patch, or
/// as the model's recipe says (`None`); mixed with the run's trees if it has them and `trees`
/// (then the network alone is scored beside it, [`Evaluation::without_trees`]).
#[allow(clippy::too_many_arguments)]
pub fn evaluate_run(
    run: &Path,
    data: &Path,
    rows: Rows,
    limit: u64,
    device: tch::Device,
    symmetries: Option<u8>,
    heads: bool,
    trees: bool,
) -> Result<Evaluation, TrainError> {
    let scorer =
        if trees { Scorer::load(run, device)? } else { Scorer::load_network(run, device)? };
    let scorer = match symmetries {
        Some(n) => scorer.with_symmetries(n),
        None => scorer,
    };
    if scorer.is_classifier() {
        return Err(TrainError::NotARegressor { run: run.into() });
    }
    let shards = ShardSet::open(data)?;
    let f_n = shards.metric.normal_force() as f32;
    // The labels the model learnt: its card's evaluation and this one agree on them.
    let labels = Labels::of(&scorer.card.config.recipe, f_n);
    let ex = read_labelled(&shards.files, rows, limit, labels)?;
    if ex.is_empty() {
        return Err(TrainError::NoRows { data: data.into(), what: "no rows selected" });
    }
    let opts = scorer.card.config.eval_options(f_n);
    let ensemble = scorer.members() > 1;
    let (mut pred, mut seal, uncalibrated, without_trees);
    if ensemble {
        // An ensemble scores as a whole: the means of its members' finished predictions.
        (pred, seal) = scorer.score_with_seal(&ex.patches);
        (uncalibrated, without_trees) = (None, None);
    } else {
        (pred, seal) = scorer.score_with_seal_uncalibrated(&ex.patches);
        uncalibrated = scorer.calibration().map(|_| evaluate(&pred, &ex.truth(), &opts));
        scorer.calibrate(&mut pred);
        without_trees = scorer.trees().map(|_| {
            let mut m = evaluate(&pred, &ex.truth(), &opts);
            m.sure_pick = seal.as_ref().map(|s| sure_pick(&pred, s, None, &ex.truth(), &opts));
            m
        });
        scorer.mix_trees(&ex.patches, &mut pred, seal.as_mut());
    }
    let mut metrics = evaluate(&pred, &ex.truth(), &opts);
    let ms_per_2000 = time_scoring(&scorer, &ex.patches, 2000, 5);
    // The mean predictor answers with the mean of the data the model was trained on.
    let train_mean = match ShardSet::open(Path::new(&scorer.card.dataset)) {
        Ok(t) => {
            read_rows(&t.files, Rows::Train { validation_fraction: 0.0 }, 20_000)?.mean_quality()
        }
        Err(_) => ex.mean_quality(),
    };
    let baselines = run_baselines(&ex, &shards.metric, train_mean, &opts);
    metrics.sure_pick = seal
        .as_ref()
        .map(|s| sure_pick(&pred, s, scores_of(&baselines, "patch-metric"), &ex.truth(), &opts));
    let heads = if heads && !ensemble { scorer.seal_heads(&ex.patches) } else { None }
        .map(|h| head_oracle(&h, &scorer.card.normalization, &ex, &opts));
    let predictions = ScoredRow::of(&ex, &pred, seal.as_deref());
    let objects = by_object(&read_meshes(&shards.files, rows, limit)?, &predictions, &opts);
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
        trees_weight: scorer.trees_weight(),
        members: scorer.members(),
        without_trees,
        baselines,
        heads,
        objects,
        predictions,
    })
}

fn one() -> u8 {
    1
}

fn one_run() -> usize {
    1
}

fn is_one_run(n: &usize) -> bool {
    *n == 1
}

/// The file name `suction-train evaluate` gives an evaluation of `run` on `data` by default.
pub fn evaluation_file(run: &Path, data: &Path) -> std::path::PathBuf {
    let name = data.file_name().map_or_else(|| "data".into(), |n| n.to_string_lossy().into_owned());
    run.join(format!("evaluation-{name}.json"))
}

/// The evaluations stored in a run folder (`evaluation-*.json`) that scored the model as it
/// scores (averaged over its `symmetries` views of each patch, [`Scorer::symmetries`], and
/// mixed with its trees at `trees_weight`, [`Scorer::trees_weight`]) on a
/// dataset other than the one it was trained on (another manifest): the
/// fresh-seed check of `train/README.md`. Most rows first; unreadable files are skipped (the
/// folder is the user's, and a half-written file must not stop a report).
pub fn other_dataset_evaluations(
    run: &Path,
    trained_on_sha256: &str,
    symmetries: u8,
    trees_weight: Option<f32>,
) -> Vec<Evaluation> {
    let Ok(dir) = std::fs::read_dir(run) else { return Vec::new() };
    let mut found: Vec<Evaluation> = dir
        .filter_map(|e| e.ok())
        .filter(|e| {
            let n = e.file_name().to_string_lossy().into_owned();
            n.starts_with("evaluation-") && n.ends_with(".json")
        })
        .filter_map(|e| serde_json::from_slice::<Evaluation>(&std::fs::read(e.path()).ok()?).ok())
        .filter(|e| e.symmetries == symmetries && e.trees_weight == trees_weight)
        .filter(|e| e.dataset_manifest_sha256 != trained_on_sha256)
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
/// as a Markdown table; then the model's sure pick ([`sure_pick_line`]) when it has one.
pub fn table(
    model: &str,
    m: &Metrics,
    uncalibrated: Option<&Metrics>,
    ms: Option<f64>,
    baselines: &[BaselineResult],
) -> String {
    let before = uncalibrated.map(|u| (format!("{model}, before calibration"), u));
    table_with(model, m, before.as_slice(), ms, baselines)
}

/// [`table`] with other rows of the model's after its own (`(name, metrics)`: before its
/// calibration, the network without its trees).
pub fn table_with(
    model: &str,
    m: &Metrics,
    others: &[(String, &Metrics)],
    ms: Option<f64>,
    baselines: &[BaselineResult],
) -> String {
    let mut s = String::from(TABLE_HEADER);
    s += &table_row(model, m, ms);
    for (name, o) in others {
        s += &table_row(name, o, None);
    }
    for b in baselines {
        let ms = (b.name != "mean").then_some(b.ms_per_2000);
        s += &table_row(&format!("baseline: {}", b.name), &b.metrics, ms);
    }
    if let Some(line) = sure_pick_line(m) {
        s += "\n";
        s += &line;
    }
    s
}

/// The sure pick of a model ([`crate::metrics::SurePick`]) in one sentence; `None` without.
pub fn sure_pick_line(m: &Metrics) -> Option<String> {
    let p = m.sure_pick.as_ref()?;
    Some(format!(
        "Sure pick (the surest seal among the candidates predicted within {} N of the best): \
         regret@1 {} / p90 {:.2} N; catastrophic picks (regret > {} N) in {} of {} groups, \
         against {} for the best-ranked row.\n",
        p.tolerance_n,
        with_interval(p.regret_at_1, p.regret_at_1_ci90, 2),
        p.regret_at_1_p90,
        crate::metrics::CATASTROPHIC_ABOVE,
        p.catastrophic,
        m.groups,
        p.best_ranked_catastrophic,
    ) + &p.checked.as_ref().map_or(String::new(), |c| {
        format!(
            "Checked sure pick (the same candidates, surest first, passing over those the patch \
             metric scores at {} N or more): regret@1 {} / p90 {:.2} N; catastrophic in {} \
             of {} groups; no candidate passed in {}.\n",
            c.check_below_n,
            with_interval(c.regret_at_1, c.regret_at_1_ci90, 2),
            c.regret_at_1_p90,
            c.catastrophic,
            m.groups,
            c.unchecked_groups,
        )
    }))
}

/// [`HeadOracle`] as two rows of the metrics table, under [`TABLE_HEADER`].
pub fn head_rows(h: &HeadOracle) -> String {
    table_row("model, true seal share (diagnostic)", &h.true_seal, None)
        + &table_row("model, true sealed quality (diagnostic)", &h.true_quality, None)
}

/// A model card's test-split table as `suction-train train` and `trees` print it: the saved
/// model (with its trees, if any), the network alone and before its calibration, the
/// baselines.
pub fn card_report(card: &crate::ModelCard, data: &Path) -> String {
    let net = format!("network ({})", card.model);
    let mut others: Vec<(String, &Metrics)> = Vec::new();
    let (name, main) = match &card.trees {
        Some(t) => {
            others.push((format!("{net} alone"), &card.metrics));
            (format!("model: {net} + trees (network weight {})", t.weight), &t.metrics)
        }
        None => (format!("model: {net}"), &card.metrics),
    };
    if let Some(u) = &card.uncalibrated {
        others.push((format!("{net}, before calibration"), u));
    }
    let mut s = format!(
        "held-out test split of {} ({} rows, {} groups of 2,000):\n\n{}",
        data.display(),
        card.metrics.rows,
        card.metrics.groups,
        table_with(&name, main, &others, None, &card.baselines)
    );
    if !card.objects.is_empty() {
        s += &format!(
            "\nThe objects behind the {}'s mistakes on the test split (the worst five; all in \
             model.json's `objects`):\n\n{}",
            if card.trees.is_some() { "network alone" } else { "model" },
            objects_table(&card.objects, 5)
        );
    }
    s
}

impl Evaluation {
    /// The evaluation as `suction-train evaluate` prints it: the model (with its trees, and
    /// the network alone beside it), before calibration, the baselines; with `heads`, the
    /// model with one head replaced by the truth; and the objects behind its mistakes.
    pub fn report(&self, data: &Path) -> String {
        let mut name = match self.trees_weight {
            Some(w) => format!("model + trees (network weight {w})"),
            None => "model".into(),
        };
        if self.members > 1 {
            name = format!("ensemble of {}: {name}", self.members);
        }
        let mut others: Vec<(String, &Metrics)> = self
            .without_trees
            .iter()
            .map(|m| ("network alone (no trees)".to_string(), m))
            .collect();
        let before = if self.trees_weight.is_some() {
            "network alone, before calibration"
        } else {
            "model, before calibration"
        };
        others.extend(self.uncalibrated.iter().map(|m| (before.to_string(), m)));
        let mut s = format!(
            "{} rows ({}) of {} ({} groups of 2,000):\n\n{}",
            self.metrics.rows,
            self.rows,
            data.display(),
            self.metrics.groups,
            table_with(&name, &self.metrics, &others, Some(self.ms_per_2000), &self.baselines)
        );
        if let Some(h) = &self.heads {
            s += &format!(
                "\nThe model with one head replaced by the truth (before calibration): what an \
                 exact head would add.\n\n{TABLE_HEADER}{}",
                head_rows(h)
            );
        }
        // The regret@1 mean is decided by a few picks, and they concentrate on a few objects.
        s += &format!(
            "\nThe objects behind the model's mistakes (the worst five; all in the JSON's \
             `objects`):\n\n{}",
            objects_table(&self.objects, 5)
        );
        s
    }
}

/// Scores every row of the shard `shard` with the model in `run` and writes
/// `example_id,quality,predicted` (CSV) to `out`; returns the rows scored.
pub fn score_shard(
    run: &Path,
    shard: &Path,
    out: &Path,
    device: tch::Device,
) -> Result<usize, TrainError> {
    let scorer = Scorer::load(run, device)?;
    let (mut ids, mut quality, mut patches) = (Vec::new(), Vec::new(), Vec::new());
    crate::data::for_each_row(shard, Rows::All, |r| {
        ids.push(r.example_id);
        quality.push(r.quality);
        patches.extend_from_slice(r.patch);
        true
    })?;
    let pred = scorer.score(&patches);
    let mut w = csv::Writer::from_writer(Vec::new());
    w.write_record(["example_id", "quality", "predicted"]).expect("in memory");
    for ((i, q), p) in ids.iter().zip(&quality).zip(&pred) {
        w.write_record([i.to_string(), q.to_string(), p.to_string()]).expect("in memory");
    }
    let bytes = w.into_inner().expect("in memory");
    suction_schema::write_atomic(out, &bytes).map_err(|e| TrainError::io(out, e))?;
    Ok(ids.len())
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
    fn objects_are_charged_with_their_confident_leaks_and_catastrophic_picks() {
        // Two groups of four rows; "cube" rows 0, 1, 4, 5 and "block" rows 2, 3, 6, 7.
        let row = |quality: f32, sealed_fraction: f32, prediction: f32| ScoredRow {
            quality,
            sealed_fraction,
            prediction,
            seal_probability: Some(0.9),
        };
        let rows = [
            row(20.0, 0.5, 0.2), // group 0's pick: a partial seal, 19.9 N of regret
            row(35.0, 0.0, 30.0),
            row(0.1, 1.0, 0.5),
            row(3.0, 1.0, 2.0),
            row(0.3, 1.0, 0.4), // group 1's pick, 0.2 N of regret: not catastrophic
            row(35.0, 0.0, 33.0),
            row(0.1, 1.0, 0.6),
            row(6.0, 1.0, 9.0),
        ];
        let meshes: Vec<String> =
            ["cube", "cube", "block", "block", "cube", "cube", "block", "block"]
                .map(String::from)
                .to_vec();
        let opts = EvalOptions { group: 4, min_groups: 2, ..Default::default() };
        let o = by_object(&meshes, &rows, &opts);
        let names: Vec<&str> = o.iter().map(|r| r.mesh.as_str()).collect();
        assert_eq!(names, ["cube", "block"], "most catastrophic picks first");
        let (cube, block) = (&o[0], &o[1]);
        assert_eq!((cube.rows, cube.picks, cube.catastrophic_picks), (4, 2, 1));
        assert_eq!((cube.confident, cube.confident_leaking), (2, 1));
        assert!((cube.partial_seal_share - 0.25).abs() < 1e-12);
        assert!((cube.confident_sealed_fraction - 0.75).abs() < 1e-12);
        assert!((cube.confident_seal_probability.unwrap() - 0.9).abs() < 1e-6);
        assert_eq!(
            (block.rows, block.picks, block.confident, block.confident_leaking),
            (4, 0, 2, 0)
        );
        let t = objects_table(&o, 1);
        assert!(t.contains("| cube | 4 | 25.0 % | 2 | 1 | 0.900 / 0.750 | 2 | 1 |"), "{t}");
        assert!(!t.contains("| block |"), "only the top one");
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
        let found = other_dataset_evaluations(d, "trained", 1, None);
        let names: Vec<_> = found.iter().map(|e| e.dataset.as_str()).collect();
        // The training set's own split, scoring other than the model's (8 views), other
        // files and a broken file are left out; the largest evaluation comes first.
        assert_eq!(names, ["shards/seed8", "shards/seed7"]);
        let eight = other_dataset_evaluations(d, "trained", 8, None);
        assert_eq!(eight.iter().map(|e| e.dataset.as_str()).collect::<Vec<_>>(), ["shards/seed9"]);
        assert!(other_dataset_evaluations(&d.join("missing"), "trained", 1, None).is_empty());
        assert_eq!(
            evaluation_file(Path::new("runs/a"), Path::new("shards/ycb-seed7/")),
            Path::new("runs/a/evaluation-ycb-seed7.json")
        );
    }
}
