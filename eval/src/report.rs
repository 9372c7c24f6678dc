//! Gathers a finished sweep into its report: the architecture tables (Fig. 9, Table 1), the
//! noise study's tables and figure (Fig. 10, Table 5), CSVs, PNG plots and `index.md`.
//!
//! Every number in the report is computed from the members' `eval.json` and from the noise
//! study ([`crate::noise_study`]) run on the spot (seconds to minutes: scoring a few thousand
//! patches per σ with two models), so the report is always consistent with what is on disk.

use crate::noise_study::{NoiseStudy, noise_study};
use crate::plot::{BarPanel, grouped_bars};
use crate::sweep::{MemberResult, Sweep};
use crate::{EvalError, write_file};
use std::fmt::Write as _;
use std::path::PathBuf;
use suction_train::baselines::BaselineResult;
use suction_train::evaluation::with_interval;
use suction_train::metrics::{Metrics, SurePick};

fn md_row(cells: &[String]) -> String {
    format!("| {} |\n", cells.join(" | "))
}

/// "yes" or "**not converged**", with the last epoch's validation-loss gain the plateau test
/// judged (absent from results written before it was recorded).
fn convergence_cell(r: &MemberResult) -> String {
    let verdict = if r.converged { "yes" } else { "**not converged**" };
    if r.last_epoch_gain.is_finite() && r.last_epoch_gain != 0.0 {
        format!("{verdict} ({:+.1} %)", 100.0 * r.last_epoch_gain)
    } else {
        verdict.into()
    }
}

/// The sure pick's regret@1 with its interval, and the checked sure pick's where measured;
/// `–` for a member without a seal head (or scored before the sure pick was measured).
fn sure_pick_cell(m: &Metrics) -> String {
    m.sure_pick.as_ref().map_or("–".into(), |p| {
        let sure = with_interval(p.regret_at_1, p.regret_at_1_ci90, 2);
        match &p.checked {
            Some(c) => format!("{sure}; checked {:.2}", c.regret_at_1),
            None => sure,
        }
    })
}

fn architecture_table(rows: &[&MemberResult]) -> String {
    let mut s = md_row(
        &[
            "c",
            "k",
            "u",
            "parameters",
            "converged (last-epoch gain)",
            "Spearman all / sealed / fully sealed",
            "top-10 of 2,000 [90 % interval]",
            "regret@1 (N) [90 % interval]",
            "regret@1 of the sure pick (N)",
            "seal AUC",
            "abs error (N)",
            "rel error",
            "RMSE (N)",
            "score 2,000 (ms)",
            "train (s)",
        ]
        .map(String::from),
    );
    s += "|---:|---:|---:|---:|:---:|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|\n";
    for r in rows {
        let m = &r.metrics;
        s += &md_row(&[
            r.width.to_string(),
            r.kernel.to_string(),
            r.units.to_string(),
            r.parameters.to_string(),
            convergence_cell(r),
            format!(
                "{:.3} / {:.3} / {:.3}",
                m.spearman, m.spearman_sealed, m.spearman_fully_sealed
            ),
            with_interval(m.top10_precision, m.top10_ci90, 2),
            with_interval(m.regret_at_1, m.regret_at_1_ci90, 2),
            sure_pick_cell(m),
            format!("{:.3}", m.seal_auc),
            format!("{:.3}", m.abs_error),
            format!("{:.3}", m.rel_error),
            format!("{:.3}", r.rmse),
            format!("{:.1}", r.score_ms),
            format!("{:.0}", r.train_seconds),
        ]);
    }
    s
}

/// The baselines on the members' held-out rows, as the same table `suction-train` prints.
fn baseline_table(baselines: &[BaselineResult]) -> String {
    let mut s = String::from(suction_train::evaluation::TABLE_HEADER);
    for b in baselines {
        let ms = (b.name != "mean").then_some(b.ms_per_2000);
        s += &suction_train::evaluation::table_row(&b.name, &b.metrics, ms);
    }
    s
}

fn changes_header(levels: usize) -> Vec<String> {
    (0..2 * levels - 1).map(|i| format!("{:+}", i as i64 - (levels as i64 - 1))).collect()
}

/// Writes the report of a sweep whose members are all done: `index.md`, CSVs and PNGs in the
/// sweep folder. Returns the path of `index.md`.
pub fn write_report(sweep: &Sweep) -> Result<PathBuf, EvalError> {
    let (results, missing) = sweep.results();
    if !missing.is_empty() {
        return Err(EvalError::Unfinished { dir: sweep.dir.clone(), missing });
    }
    let cfg = &sweep.config;
    let dir = &sweep.dir;

    // Architecture results as CSV.
    let mut w = csv::Writer::from_writer(Vec::new());
    w.write_record("id,width,kernel,units,classifier,parameters,converged,last_epoch_gain,mse,abs_error,rel_error,rmse,spearman,spearman_sealed,spearman_fully_sealed,top10_precision,top10_ci90_lo,top10_ci90_hi,regret_at_1,regret_at_1_ci90_lo,regret_at_1_ci90_hi,regret_at_1_p90,sure_pick_regret_at_1,sure_pick_regret_at_1_ci90_lo,sure_pick_regret_at_1_ci90_hi,checked_sure_pick_regret_at_1,seal_auc,accuracy,score_ms,candidates,train_seconds,train_examples,eval_rows".split(',')).expect("in memory");
    for r in &results {
        let m = &r.metrics;
        let sure = |f: fn(&SurePick) -> f64| {
            m.sure_pick.as_ref().map(f).map_or(String::new(), |v| v.to_string())
        };
        w.write_record([
            r.id.clone(),
            r.width.to_string(),
            r.kernel.to_string(),
            r.units.to_string(),
            r.classifier.to_string(),
            r.parameters.to_string(),
            r.converged.to_string(),
            r.last_epoch_gain.to_string(),
            m.mse.to_string(),
            m.abs_error.to_string(),
            m.rel_error.to_string(),
            r.rmse.to_string(),
            m.spearman.to_string(),
            m.spearman_sealed.to_string(),
            m.spearman_fully_sealed.to_string(),
            m.top10_precision.to_string(),
            m.top10_ci90[0].to_string(),
            m.top10_ci90[1].to_string(),
            m.regret_at_1.to_string(),
            m.regret_at_1_ci90[0].to_string(),
            m.regret_at_1_ci90[1].to_string(),
            m.regret_at_1_p90.to_string(),
            sure(|p| p.regret_at_1),
            sure(|p| p.regret_at_1_ci90[0]),
            sure(|p| p.regret_at_1_ci90[1]),
            m.sure_pick
                .as_ref()
                .and_then(|p| p.checked.as_ref())
                .map_or(String::new(), |c| c.regret_at_1.to_string()),
            m.seal_auc.to_string(),
            m.accuracy.map(|a| a.to_string()).unwrap_or_default(),
            r.score_ms.to_string(),
            r.candidates.to_string(),
            format!("{:.1}", r.train_seconds),
            r.train_examples.to_string(),
            r.eval_rows.to_string(),
        ])
        .expect("in memory");
    }
    write_file(&dir.join("members.csv"), &w.into_inner().expect("in memory"))?;

    let get = |c: i64, k: i64, u: i64| {
        results.iter().find(|r| !r.classifier && (r.width, r.kernel, r.units) == (c, k, u))
    };
    let g = &cfg.grid;
    let grid_rows: Vec<&MemberResult> = g
        .widths
        .iter()
        .flat_map(|&c| g.kernels.iter().filter_map(move |&k| get(c, k, g.units)))
        .collect();
    let d = &cfg.depth;
    let depth_rows: Vec<&MemberResult> =
        d.units.iter().filter_map(|&u| get(d.width, d.kernel, u)).collect();

    let groups: Vec<String> = g.widths.iter().map(|c| format!("c = {c}")).collect();
    let by_kernel = |f: &dyn Fn(&MemberResult) -> f64| -> Vec<(String, Vec<Option<f64>>)> {
        g.kernels
            .iter()
            .map(|&k| {
                (format!("k = {k}"), g.widths.iter().map(|&c| get(c, k, g.units).map(f)).collect())
            })
            .collect()
    };
    grouped_bars(
        &dir.join("fig9_width_kernel.png"),
        &[
            BarPanel {
                title: format!("Relative error by width and kernel (u = {})", g.units),
                y_label: "relative error",
                groups: groups.clone(),
                series: by_kernel(&|r| r.metrics.rel_error),
            },
            BarPanel {
                title: "Time to score 2,000 candidates".into(),
                y_label: "ms",
                groups,
                series: by_kernel(&|r| r.score_ms),
            },
        ],
    )?;
    let ugroups: Vec<String> = d.units.iter().map(|u| format!("u = {u}")).collect();
    let by_units = |f: &dyn Fn(&MemberResult) -> f64| {
        vec![(String::new(), d.units.iter().map(|&u| get(d.width, d.kernel, u).map(f)).collect())]
    };
    grouped_bars(
        &dir.join("table1_depth.png"),
        &[
            BarPanel {
                title: format!("Relative error by depth (c = {}, k = {})", d.width, d.kernel),
                y_label: "relative error",
                groups: ugroups.clone(),
                series: by_units(&|r| r.metrics.rel_error),
            },
            BarPanel {
                title: "Time to score 2,000 candidates".into(),
                y_label: "ms",
                groups: ugroups,
                series: by_units(&|r| r.score_ms),
            },
        ],
    )?;

    let study = noise_study(sweep)?;
    write_file(&dir.join("noise.json"), &serde_json::to_vec_pretty(&study).expect("serializable"))?;
    let levels = study.thresholds.len() + 1;
    let mut w = csv::Writer::from_writer(Vec::new());
    let mut header: Vec<String> = "sigma,spearman,mean_bias,abs_error,fit_increasing,fit_min_slope,kendall_vs_reference,top_k_kept,class_changed,class_accuracy,class_kendall_vs_reference".split(',').map(String::from).collect();
    for h in changes_header(levels) {
        header.extend([format!("class_change_{h}"), format!("regression_change_{h}")]);
    }
    w.write_record(&header).expect("in memory");
    for s in &study.sigmas {
        let mut row: Vec<String> = vec![
            s.sigma.to_string(),
            s.spearman.to_string(),
            s.mean_bias.to_string(),
            s.abs_error.to_string(),
            s.fit_increasing.to_string(),
            s.fit_min_slope.to_string(),
            s.kendall_vs_reference.to_string(),
            s.top_k_kept.to_string(),
            s.class_changed.to_string(),
            s.class_accuracy.to_string(),
            s.class_kendall_vs_reference.to_string(),
        ];
        for (a, b) in s.class_level_changes.iter().zip(&s.regression_level_changes) {
            row.extend([a.to_string(), b.to_string()]);
        }
        w.write_record(&row).expect("in memory");
    }
    write_file(&dir.join("noise.csv"), &w.into_inner().expect("in memory"))?;

    let baselines = sweep.baselines()?;
    let md = index_md(sweep, &baselines, &results, &grid_rows, &depth_rows, &study);
    let path = dir.join("index.md");
    write_file(&path, md.as_bytes())?;
    Ok(path)
}

/// Says so when the members saw fewer training examples than `make train`'s `default` preset:
/// their numbers are this budget's, below the full recipe's model.
fn budget_caveat(results: &[MemberResult]) -> Option<String> {
    let seen = results.iter().map(|r| r.train_examples).max()?;
    let full = suction_train::TrainConfig::preset("default")?;
    let full_examples = u64::from(full.epochs) * full.examples_per_epoch;
    (seen < full_examples).then(|| {
        format!(
            "**Short budget.** Each member saw at most {seen} training examples; `make train` \
             (the `default` training preset) trains on {full_examples}, {:.0}× more. These are \
             under-trained next to that model: \"converged\" below means the schedule's plateau \
             at this budget, not the architecture's limit. Compare members with each other and \
             with the baselines; for what the recipe reaches, see the `make train` model card.\n\n",
            full_examples as f64 / seen.max(1) as f64
        )
    })
}

fn pct(v: f64) -> String {
    format!("{:.1} %", v * 100.0)
}

fn index_md(
    sweep: &Sweep,
    baselines: &[BaselineResult],
    results: &[MemberResult],
    grid_rows: &[&MemberResult],
    depth_rows: &[&MemberResult],
    study: &NoiseStudy,
) -> String {
    let cfg = &sweep.config;
    let t = &cfg.train;
    let mut s = String::new();
    let _ = writeln!(s, "# Sweep report: {}\n", cfg.name);
    let _ = writeln!(
        s,
        "Written by `suction-eval report` ({} {}). Dataset `{}` (manifest SHA-256 `{}`). \
         Every member was trained with the same data and budget: {} epochs × {} examples, \
         batch {}, {}, seed {}; each is scored on the same {} held-out rows. Timings: {}.\n",
        env!("CARGO_PKG_NAME"),
        env!("CARGO_PKG_VERSION"),
        sweep.data.path.display(),
        sweep.data.manifest_sha256,
        t.epochs,
        if t.examples_per_epoch == 0 {
            "all".to_string()
        } else {
            t.examples_per_epoch.to_string()
        },
        t.batch_size,
        t.schedule_text(),
        t.seed,
        results.first().map_or(0, |r| r.eval_rows),
        results.first().map_or(String::new(), |r| r.timed_on.clone()),
    );
    if let Some(s_line) = budget_caveat(results) {
        s += &s_line;
    }
    let _ = writeln!(
        s,
        "Errors are in N, relative error is Eq. 6 over true quality ≥ {} N, top-10 is the share \
         of the 10 truly best of each 2,000 that the model also ranks in its best 10 (lower \
         quality is better). Files: [members.csv](members.csv), [noise.csv](noise.csv), \
         [noise.json](noise.json), [noise/predictions.csv](noise/predictions.csv).\n",
        t.relative_error_floor
    );

    let _ = writeln!(s, "## Baselines\n");
    let _ = writeln!(
        s,
        "On the same held-out rows: the training mean, the plane fit (`2 F_N sin(α/2)` of the \
         least-squares plane of the observed patch inside the cup) and the patch metric (the \
         label's own seal test and QP on the observed, noisy patch). A member is worth its cost \
         where it beats these on the ranking columns.\n"
    );
    s += &baseline_table(baselines);
    s += "\n";
    let _ = writeln!(s, "## Width × kernel (Fig. 9)\n");
    s += &architecture_table(grid_rows);
    s += "\n![Fig. 9](fig9_width_kernel.png)\n\n";
    s += &grid_conclusion(grid_rows);

    let _ = writeln!(s, "## Depth (Table 1)\n");
    s += &architecture_table(depth_rows);
    s += "\n![Table 1](table1_depth.png)\n\n";
    s += &sure_pick_conclusion(results);

    let levels = study.thresholds.len() + 1;
    let _ = writeln!(s, "## Noise robustness (Fig. 10)\n");
    let _ = writeln!(
        s,
        "{} held-out grasps picked evenly by rank from {} sealed test rows (true quality {:.2}–{:.2} N), \
         each re-rendered at every σ from its noise-free patch with one new noise draw per grasp \
         (the same draw scaled by σ). Model: `{}`. A degree-{} polynomial is fitted to prediction \
         against true quality; *increasing* means its slope is positive over the whole range.\n",
        study.grasps,
        study.candidates,
        study.quality_range[0],
        study.quality_range[1],
        study.regressor,
        cfg.noise.degree
    );
    s += &md_row(
        &["σ", "Spearman", "mean bias (N)", "abs error (N)", "fit increasing", "min slope"]
            .map(String::from),
    );
    s += "|---:|---:|---:|---:|:---:|---:|\n";
    for r in &study.sigmas {
        s += &md_row(&[
            format!("{:.0} %", r.sigma * 100.0),
            format!("{:.3}", r.spearman),
            format!("{:+.3}", r.mean_bias),
            format!("{:.3}", r.abs_error),
            if r.fit_increasing { "yes" } else { "no" }.into(),
            format!("{:.3}", r.fit_min_slope),
        ]);
    }
    s += "\n![Fig. 10](fig10_noise.png)\n\n";

    let _ = writeln!(s, "## Regression against classification under noise (Table 5)\n");
    let bounds: Vec<String> = study.thresholds.iter().map(|t| format!("{t} N")).collect();
    let _ = writeln!(
        s,
        "The classifier `{}` (same architecture, data and budget, cross-entropy) predicts {} levels \
         of quality split at {} (level 0 best; unsealed grasps, q = F_N, are always the last level). \
         Of these grasps {} are truly at each level. Level changes count, per σ, how many grasps \
         moved by −{}…+{} levels against the same model's prediction at σ = {:.0} %. The \
         regression model's predictions, cut at the same thresholds, are counted the same way; \
         its ranking is compared with its own σ = {:.0} % ranking by Kendall τ-b and by how many \
         of the top {} in each group of {} stay in the top {}.\n",
        study.classifier,
        levels,
        bounds.join(" and "),
        study.true_level_shares.iter().map(|v| pct(*v)).collect::<Vec<_>>().join(" / "),
        levels - 1,
        levels - 1,
        study.sigmas[0].sigma * 100.0,
        study.sigmas[0].sigma * 100.0,
        cfg.noise.top_k,
        cfg.noise.group.min(study.grasps),
        cfg.noise.top_k
    );
    let mut header = vec!["σ".to_string(), "model".to_string()];
    header.extend(changes_header(levels));
    header.extend(["changed", "level accuracy", "τ-b vs ref", "top-k kept"].map(String::from));
    s += &md_row(&header);
    s += &format!("|---:|:---|{}---:|---:|---:|---:|\n", "---:|".repeat(2 * levels - 1));
    for r in &study.sigmas {
        let n = study.grasps as f64;
        let changed = |h: &[u64]| 1.0 - h[levels - 1] as f64 / n;
        let mut row = vec![format!("{:.0} %", r.sigma * 100.0), "classifier".into()];
        row.extend(r.class_level_changes.iter().map(|c| c.to_string()));
        row.extend([
            pct(r.class_changed),
            pct(r.class_accuracy),
            format!("{:.3}", r.class_kendall_vs_reference),
            "–".into(),
        ]);
        s += &md_row(&row);
        let mut row = vec![String::new(), "regression".into()];
        row.extend(r.regression_level_changes.iter().map(|c| c.to_string()));
        row.extend([
            pct(changed(&r.regression_level_changes)),
            "–".into(),
            format!("{:.3}", r.kendall_vs_reference),
            pct(r.top_k_kept),
        ]);
        s += &md_row(&row);
    }
    s += "\n";
    for (role, id) in [("regression model", &study.regressor), ("classifier", &study.classifier)] {
        if let Some(r) = results.iter().find(|r| &r.id == id).filter(|r| !r.converged) {
            let _ = writeln!(
                s,
                "*Not converged:* the {role} `{id}` ({}); read the comparison below as the \
                 budget's, not the method's.\n",
                r.convergence
            );
        }
    }
    s += &conclusion(study);

    let _ = writeln!(s, "\n## Configs\n");
    let _ = writeln!(
        s,
        "The sweep config (`sweep.toml`); each member's exact training config is `members/<id>/config.toml`.\n"
    );
    let _ = writeln!(s, "```toml\n{}```", toml::to_string(cfg).expect("serializable"));
    s
}

/// Whether the sure pick (the surest seal within the tolerance of the best prediction) beats
/// the best-ranked row for these members: it trusts the seal head, which a short budget may
/// not have trained well enough, so the report says which way it fell.
fn sure_pick_conclusion(results: &[MemberResult]) -> String {
    let pairs: Vec<(&str, f64, f64)> = results
        .iter()
        .filter_map(|r| {
            let p = r.metrics.sure_pick.as_ref()?;
            Some((r.id.as_str(), r.metrics.regret_at_1, p.regret_at_1))
        })
        .collect();
    if pairs.is_empty() {
        return String::new();
    }
    let better = pairs.iter().filter(|(_, best, sure)| sure < best).count();
    let mut s = format!(
        "**The sure pick** (of each group's candidates predicted within {} N of its best, the one \
         the seal head is surest of; the column \"regret@1 of the sure pick\"): its regret@1 is lower than the \
         best-ranked row's for {better} of the {} members with a seal head",
        suction_train::metrics::SURE_PICK_TOLERANCE_N,
        pairs.len()
    );
    if better * 2 < pairs.len() {
        s += ". It relies on the seal head's probability, which these members' budget has not \
              trained well enough to trust: judge it on a fully trained model (`make train`, \
              `suction-train evaluate`).";
    } else {
        s += ".";
    }
    s + "\n\n"
}

/// What the width × kernel grid shows, from converged members only.
fn grid_conclusion(rows: &[&MemberResult]) -> String {
    let converged: Vec<&&MemberResult> = rows.iter().filter(|r| r.converged).collect();
    let flagged: Vec<String> = rows.iter().filter(|r| !r.converged).map(|r| r.id.clone()).collect();
    let mut s = String::new();
    if !flagged.is_empty() {
        let _ = writeln!(
            s,
            "*Not converged* (validation loss still falling by 2 % or more in the last epoch; \
             their numbers reflect the budget, not the architecture, and no conclusion below \
             uses them): {}.\n",
            flagged.join(", ")
        );
    }
    let best = |f: &dyn Fn(&MemberResult) -> f64| {
        converged.iter().copied().max_by(|a, b| f(a).total_cmp(&f(b)))
    };
    match (best(&|r| r.metrics.spearman_fully_sealed), best(&|r| -r.metrics.rel_error)) {
        (Some(rank), Some(err)) => {
            let _ = writeln!(
                s,
                "**What this grid shows** (converged members only): the best ranking of fully \
                 sealed grasps is c = {}, k = {} (Spearman {:.3}, top-10 {:.2}, {:.1} ms for \
                 2,000); the lowest relative error is c = {}, k = {} ({:.3}, {} parameters).\n",
                rank.width,
                rank.kernel,
                rank.metrics.spearman_fully_sealed,
                rank.metrics.top10_precision,
                rank.score_ms,
                err.width,
                err.kernel,
                err.metrics.rel_error,
                err.parameters
            );
        }
        _ => {
            let _ = writeln!(
                s,
                "**No member of the grid converged**, so this budget supports no conclusion \
                 about width or kernel; run the `paper` preset (GPU or cluster) or a larger \
                 budget.\n"
            );
        }
    }
    s
}

/// What the noise study shows, stated from its numbers (whichever way they fall).
fn conclusion(study: &NoiseStudy) -> String {
    let last = study.sigmas.last().expect("two or more σ");
    let first = &study.sigmas[0];
    let mono: Vec<String> = study
        .sigmas
        .iter()
        .filter(|r| r.fit_increasing)
        .map(|r| format!("{:.0} %", r.sigma * 100.0))
        .collect();
    let levels = study.thresholds.len() + 1;
    let reg_changed = 1.0 - last.regression_level_changes[levels - 1] as f64 / study.grasps as f64;
    let mut s = format!(
        "**What this data shows.** The regression fit is increasing at {} of {} noise levels{}. \
         From σ = {:.0} % to {:.0} % the regression model's Spearman against the truth goes \
         {:.3} → {:.3}, its ranking keeps Kendall τ-b {:.3} against its own least-noisy \
         ranking and {} of its top {} per group; the classifier changes the level of {} of the \
         grasps (τ-b {:.3}), the regression model cut at the same thresholds {}. ",
        mono.len(),
        study.sigmas.len(),
        if mono.is_empty() { String::new() } else { format!(" (σ = {})", mono.join(", ")) },
        first.sigma * 100.0,
        last.sigma * 100.0,
        first.spearman,
        last.spearman,
        last.kendall_vs_reference,
        pct(last.top_k_kept),
        study.top_k,
        pct(last.class_changed),
        last.class_kendall_vs_reference,
        pct(reg_changed),
    );
    s += if last.class_changed > reg_changed {
        "Here the classifier's output changes more than the regression model's under the same noise, as the paper claims.\n"
    } else {
        "Here the classifier's output does not change more than the regression model's under the same noise: this data does not support the paper's claim.\n"
    };
    let commonest = study.true_level_shares.iter().copied().fold(0.0, f64::max);
    if first.class_accuracy < commonest + 0.15 {
        let shares: Vec<String> = study.classifier_level_shares.iter().map(|v| pct(*v)).collect();
        s += &format!(
            "\n*Caveat:* at σ = {:.0} % the classifier's level accuracy ({}) is less than 15 points \
             above always answering the commonest level ({}); it puts {} of the grasps at each level, so its \
             stability is largely that of a nearly constant output. Train longer (the `paper` \
             preset) before drawing conclusions from this comparison.\n",
            first.sigma * 100.0,
            pct(first.class_accuracy),
            pct(commonest),
            shares.join(" / ")
        );
    }
    s
}
