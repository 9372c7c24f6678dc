//! The noise study (Fig. 10, Table 5): the sweep's reference regressor and classifier score
//! the held-out grasps of [`crate::noise`] re-rendered at each σ; how their predictions and
//! rankings move with the noise, and `noise/predictions.csv`.

use crate::config::Member;
use crate::fits::{PolyFit, mean_bias, top_k_overlap};
use crate::noise::NoiseSet;
use crate::plot::{NoisePanel, noise_figure};
use crate::sweep::Sweep;
use crate::{EvalError, write_file};
use rand::SeedableRng;
use rand::seq::SliceRandom;
use serde::Serialize;
use suction_stats::kendall_tau_b;
use suction_stats::spearman;
use suction_train::Scorer;
use suction_train::config::quality_class;
use suction_train::data::ShardSet;

/// The noise study's results at one σ.
#[derive(Debug, Clone, Serialize)]
pub struct SigmaResult {
    /// Noise level (fraction of the cup radius).
    pub sigma: f64,
    /// Regression: Spearman of prediction against true quality.
    pub spearman: f64,
    /// Regression: mean of prediction − truth (N).
    pub mean_bias: f64,
    /// Regression: mean absolute error (N).
    pub abs_error: f64,
    /// Regression: the polynomial fit's coefficients (scaled variable, see `PolyFit`).
    pub fit_coefficients: Vec<f64>,
    /// Regression: whether the fit increases over the whole range of true quality.
    pub fit_increasing: bool,
    /// Regression: the fit's smallest slope over the range (N per N).
    pub fit_min_slope: f64,
    /// Regression: Kendall τ-b of the prediction against its own prediction at the reference σ.
    pub kendall_vs_reference: f64,
    /// Regression: share of the reference top-k (per group) still in the top-k.
    pub top_k_kept: f64,
    /// Regression predictions put into the classifier's levels: changes −(L−1)…(L−1)
    /// against the reference σ.
    pub regression_level_changes: Vec<u64>,
    /// Classifier: level changes −(L−1)…(L−1) against its prediction at the reference σ.
    pub class_level_changes: Vec<u64>,
    /// Classifier: share of grasps whose level changed.
    pub class_changed: f64,
    /// Classifier: share predicted at the true level.
    pub class_accuracy: f64,
    /// Classifier: Kendall τ-b of levels against its levels at the reference σ.
    pub class_kendall_vs_reference: f64,
}

/// The whole noise study.
#[derive(Debug, Clone, Serialize)]
pub struct NoiseStudy {
    /// Grasps scored.
    pub grasps: usize,
    /// Sealed test rows they were picked from.
    pub candidates: usize,
    /// Their true-quality range (N).
    pub quality_range: [f32; 2],
    /// The regression member.
    pub regressor: String,
    /// The classifier member.
    pub classifier: String,
    /// Its thresholds (N).
    pub thresholds: Vec<f32>,
    /// Per σ, ascending; the first is the reference.
    pub sigmas: Vec<SigmaResult>,
    /// Share of grasps whose true level is each level.
    pub true_level_shares: Vec<f64>,
    /// The top-k of the ranking comparison.
    pub top_k: usize,
    /// Share of grasps the classifier puts at each level at the reference σ.
    pub classifier_level_shares: Vec<f64>,
}

fn find<'a>(members: &'a [Member], id: &str) -> &'a Member {
    members.iter().find(|m| m.id == id).expect("member of the config")
}

fn changes(reference: &[usize], other: &[usize], levels: usize) -> Vec<u64> {
    let mut h = vec![0u64; 2 * levels - 1];
    for (r, o) in reference.iter().zip(other) {
        h[(*o as i64 - *r as i64 + levels as i64 - 1) as usize] += 1;
    }
    h
}

/// Runs the noise study of `sweep` (its reference regressor and classifier must be trained)
/// and writes `noise/predictions.csv`.
pub fn noise_study(sweep: &Sweep) -> Result<NoiseStudy, EvalError> {
    let cfg = &sweep.config;
    let members = sweep.members();
    let reg_id = Member::id_of(&cfg.reference, false);
    let cls_id = Member::id_of(&cfg.classifier.model, true);
    let (reg, cls) = (find(&members, &reg_id), find(&members, &cls_id));
    let device = suction_train::infer::device(cfg.train.device)?;
    if cfg.train.threads > 0 {
        suction_train::parallel::set_intra_op_threads(cfg.train.threads);
    }
    let reg_scorer = Scorer::load(&sweep.member_dir(reg), device)?;
    let cls_scorer = Scorer::load(&sweep.member_dir(cls), device)?;

    let shards = ShardSet::open(&sweep.data.path)?;
    let f_n = shards.metric.normal_force() as f32;
    let set = NoiseSet::build(&shards.files, f_n, &cfg.noise)?;
    let truth = set.truth();
    let n = truth.len();
    let thresholds = &cfg.classifier.thresholds;
    let levels = thresholds.len() + 1;
    let to_levels =
        |v: &[f32]| -> Vec<usize> { v.iter().map(|&q| quality_class(q, thresholds)).collect() };
    let true_levels = to_levels(&truth);

    let reg_pred: Vec<Vec<f32>> = set.patches.iter().map(|p| reg_scorer.score(p)).collect();
    let cls_pred: Vec<Vec<usize>> = set
        .patches
        .iter()
        .map(|p| cls_scorer.score(p).into_iter().map(|l| l as usize).collect())
        .collect();

    // Top-k groups: the grasps shuffled (they are sorted by quality) and cut into groups.
    let mut order: Vec<usize> = (0..n).collect();
    order.shuffle(&mut rand_chacha::ChaCha8Rng::seed_from_u64(cfg.noise.seed));
    let groups: Vec<Vec<usize>> = if n < cfg.noise.group {
        vec![order]
    } else {
        order.chunks_exact(cfg.noise.group).map(|c| c.to_vec()).collect()
    };

    let x: Vec<f64> = truth.iter().map(|&t| t as f64).collect();
    let reg_ref_levels = to_levels(&reg_pred[0]);
    let mut sigmas = Vec::new();
    let mut fits = Vec::new();
    for (i, &sigma) in set.sigmas.iter().enumerate() {
        let p = &reg_pred[i];
        let y: Vec<f64> = p.iter().map(|&v| v as f64).collect();
        let fit = PolyFit::fit(&x, &y, cfg.noise.degree);
        let cls_f: Vec<f32> = cls_pred[i].iter().map(|&l| l as f32).collect();
        let cls_ref_f: Vec<f32> = cls_pred[0].iter().map(|&l| l as f32).collect();
        let class_changes = changes(&cls_pred[0], &cls_pred[i], levels);
        let unchanged = class_changes[levels - 1];
        sigmas.push(SigmaResult {
            sigma,
            spearman: spearman(p, &truth),
            mean_bias: mean_bias(p, &truth),
            abs_error: p.iter().zip(&truth).map(|(a, b)| (a - b).abs() as f64).sum::<f64>()
                / n as f64,
            fit_coefficients: fit.as_ref().map(|f| f.coefficients.clone()).unwrap_or_default(),
            fit_increasing: fit.as_ref().is_some_and(PolyFit::is_increasing),
            fit_min_slope: fit.as_ref().map_or(f64::NAN, |f| f.min_slope(10_001)),
            kendall_vs_reference: kendall_tau_b(&reg_pred[0], p),
            top_k_kept: top_k_overlap(&reg_pred[0], p, cfg.noise.top_k, &groups),
            regression_level_changes: changes(&reg_ref_levels, &to_levels(p), levels),
            class_changed: 1.0 - unchanged as f64 / n as f64,
            class_level_changes: class_changes,
            class_accuracy: cls_pred[i].iter().zip(&true_levels).filter(|(a, b)| a == b).count()
                as f64
                / n as f64,
            class_kendall_vs_reference: kendall_tau_b(&cls_ref_f, &cls_f),
        });
        fits.push(fit);
    }

    // Every prediction, for anyone who wants to redo the analysis.
    let dir = sweep.dir.join("noise");
    std::fs::create_dir_all(&dir).map_err(|e| EvalError::io(&dir, e))?;
    let mut w = csv::Writer::from_writer(Vec::new());
    let header = ["example_id", "quality", "true_level", "sigma", "regression", "classifier_level"];
    w.write_record(header).expect("in memory");
    for (i, &sigma) in set.sigmas.iter().enumerate() {
        for (j, g) in set.grasps.iter().enumerate() {
            w.write_record([
                g.example_id.to_string(),
                g.quality.to_string(),
                true_levels[j].to_string(),
                sigma.to_string(),
                reg_pred[i][j].to_string(),
                cls_pred[i][j].to_string(),
            ])
            .expect("in memory");
        }
    }
    write_file(&dir.join("predictions.csv"), &w.into_inner().expect("in memory"))?;

    let panels: Vec<NoisePanel> = set
        .sigmas
        .iter()
        .zip(&sigmas)
        .zip(fits)
        .enumerate()
        .map(|(i, ((s, r), fit))| NoisePanel {
            title: format!(
                "σ = {:.0} %: Spearman {:.3}, fit {}",
                s * 100.0,
                r.spearman,
                if r.fit_increasing { "increasing" } else { "not monotonic" }
            ),
            predicted: reg_pred[i].clone(),
            fit,
        })
        .collect();
    noise_figure(&sweep.dir.join("fig10_noise.png"), &truth, &panels)?;

    Ok(NoiseStudy {
        grasps: n,
        candidates: set.candidates,
        quality_range: [truth[0], truth[n - 1]],
        regressor: reg_id,
        classifier: cls_id,
        thresholds: thresholds.clone(),
        true_level_shares: (0..levels)
            .map(|l| true_levels.iter().filter(|&&t| t == l).count() as f64 / n as f64)
            .collect(),
        sigmas,
        top_k: cfg.noise.top_k,
        classifier_level_shares: (0..levels)
            .map(|l| cls_pred[0].iter().filter(|&&p| p == l).count() as f64 / n as f64)
            .collect(),
    })
}
