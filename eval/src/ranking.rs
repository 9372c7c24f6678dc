//! `suction-eval ranking`: the planning metrics (top-10, regret@1, sealed Spearman) on the
//! **planner's own candidates** in rendered picking scenes ([`suction_picking::ranking`]),
//! instead of on groups of 2,000 dataset rows. The dataset's groups say how a scorer ranks
//! patches rendered the way its training rows were; these say how it ranks what the camera
//! shows the planner, labelled by the metric on the true scene, which is what picking
//! success is made of.

use std::fmt::Write as _;
use suction_picking::{SceneCandidates, ScorerView};
use suction_stats::spearman;
use suction_train::metrics::{best_ranked, regret_at_1, top_k_hits};

/// A prediction under this (N) is a confident "it seals well".
pub const CONFIDENT_N: f32 = 1.0;
/// A label over this (N) is a bad grasp.
pub const BAD_N: f32 = 5.0;
/// Sealed Spearman needs at least this many sealing candidates in a scene.
const MIN_SEALING: usize = 10;

/// One scorer on one scene.
#[derive(Debug, Clone, PartialEq)]
pub struct SceneScore {
    /// Clutter level.
    pub level: u8,
    /// Scene (episode) number.
    pub episode: u64,
    /// The scorer's name.
    pub scorer: String,
    /// Candidates scored.
    pub candidates: usize,
    /// Candidates whose label is under `F_N` (some rotation seals).
    pub sealing: usize,
    /// Spearman over the sealing candidates (`None` under 10 of them).
    pub sealed_spearman: Option<f64>,
    /// Tie-aware top-10 precision of the raw scores.
    pub top10: f64,
    /// The same of the smoothed scores (what the planner's top 10 is).
    pub top10_smoothed: f64,
    /// Label of the raw best-scored candidate minus the scene's best label (N).
    pub regret_at_1: f64,
    /// Label of the grasp the planner selects (smoothed, first strategy) minus the best (N).
    pub pick_regret: f64,
    /// The selected grasp's label (N).
    pub pick_label: f64,
    /// Candidates predicted under [`CONFIDENT_N`] whose label is over [`BAD_N`].
    pub confident_leaks: usize,
    /// Sealed Spearman of the scores of the dataset-style patches at the same centres.
    pub sealed_spearman_dataset: Option<f64>,
    /// Top-10 of those scores.
    pub top10_dataset: f64,
    /// Regret@1 of those scores (N).
    pub regret_dataset: f64,
    /// The selected grasp's first-attempt outcome: `None` lifted, else the failure's cause
    /// ([`suction_picking::Failure::cause`]: "no seal (check 2)", "dropped (elastic torque)"…).
    pub outcome: Option<String>,
}

/// Scores `view` against the labels of `c`.
pub fn score_scene(c: &SceneCandidates, v: &ScorerView, f_n: f32) -> SceneScore {
    let idx: Vec<usize> = (0..c.truth.len()).collect();
    let sealing: Vec<usize> = idx.iter().copied().filter(|&i| c.truth[i] < f_n).collect();
    let sealed_spearman_of = |q: &[f32]| {
        (sealing.len() >= MIN_SEALING && q.len() == idx.len()).then(|| {
            let p: Vec<f32> = sealing.iter().map(|&i| q[i]).collect();
            let t: Vec<f32> = sealing.iter().map(|&i| c.truth[i]).collect();
            spearman(&p, &t)
        })
    };
    let dataset = v.quality_dataset.len() == idx.len();
    let best = best_ranked(&c.truth, &idx).map_or(0.0, |b| f64::from(c.truth[b]));
    let pick_label = f64::from(c.truth[v.selected]);
    SceneScore {
        level: c.level,
        episode: c.episode,
        scorer: v.name.clone(),
        candidates: idx.len(),
        sealing: sealing.len(),
        sealed_spearman: sealed_spearman_of(&v.quality),
        top10: top_k_hits(&v.quality, &c.truth, &idx, 10),
        top10_smoothed: top_k_hits(&v.smoothed, &c.truth, &idx, 10),
        regret_at_1: regret_at_1(&v.quality, &c.truth, &idx),
        pick_regret: pick_label - best,
        pick_label,
        confident_leaks: idx
            .iter()
            .filter(|&&i| v.quality[i] < CONFIDENT_N && c.truth[i] > BAD_N)
            .count(),
        sealed_spearman_dataset: sealed_spearman_of(&v.quality_dataset),
        top10_dataset: if dataset {
            top_k_hits(&v.quality_dataset, &c.truth, &idx, 10)
        } else {
            f64::NAN
        },
        regret_dataset: if dataset {
            regret_at_1(&v.quality_dataset, &c.truth, &idx)
        } else {
            f64::NAN
        },
        outcome: match &v.trial {
            Some(t) => t.failure.as_ref().map(suction_picking::Failure::cause),
            None => Some("not executed".into()),
        },
    }
}

/// A scorer's means over a set of scenes.
#[derive(Debug, Clone, PartialEq)]
pub struct Summary {
    /// The scorer.
    pub scorer: String,
    /// The level, or `None` for every scene.
    pub level: Option<u8>,
    /// Scenes.
    pub scenes: usize,
    /// Mean sealed Spearman over the scenes that have one.
    pub sealed_spearman: f64,
    /// Mean top-10 (raw).
    pub top10: f64,
    /// Mean top-10 (smoothed).
    pub top10_smoothed: f64,
    /// Mean regret@1 (raw, N).
    pub regret_at_1: f64,
    /// Mean regret of the planner's pick (N).
    pub pick_regret: f64,
    /// Share of picks whose label is over [`BAD_N`].
    pub bad_picks: f64,
    /// Confident leaks per scene.
    pub confident_leaks: f64,
    /// Mean sealed Spearman on the dataset-style patches.
    pub sealed_spearman_dataset: f64,
    /// Mean top-10 on them.
    pub top10_dataset: f64,
    /// Mean regret@1 on them (N).
    pub regret_dataset: f64,
    /// Share of scenes whose selected grasp lifts its object on the first attempt.
    pub first_success: f64,
    /// The first attempts' failures by cause, most common first.
    pub failures: Vec<(String, usize)>,
}

fn mean(v: impl Iterator<Item = f64>) -> f64 {
    let (s, n) = v.fold((0.0, 0usize), |(s, n), x| (s + x, n + 1));
    if n == 0 { f64::NAN } else { s / n as f64 }
}

fn summary(scorer: &str, level: Option<u8>, s: &[&SceneScore]) -> Summary {
    Summary {
        scorer: scorer.into(),
        level,
        scenes: s.len(),
        sealed_spearman: mean(s.iter().filter_map(|x| x.sealed_spearman)),
        top10: mean(s.iter().map(|x| x.top10)),
        top10_smoothed: mean(s.iter().map(|x| x.top10_smoothed)),
        regret_at_1: mean(s.iter().map(|x| x.regret_at_1)),
        pick_regret: mean(s.iter().map(|x| x.pick_regret)),
        bad_picks: mean(s.iter().map(|x| f64::from(u8::from(x.pick_label > f64::from(BAD_N))))),
        confident_leaks: mean(s.iter().map(|x| x.confident_leaks as f64)),
        sealed_spearman_dataset: mean(s.iter().filter_map(|x| x.sealed_spearman_dataset)),
        top10_dataset: mean(s.iter().map(|x| x.top10_dataset)),
        regret_dataset: mean(s.iter().map(|x| x.regret_dataset)),
        first_success: mean(s.iter().map(|x| f64::from(u8::from(x.outcome.is_none())))),
        failures: {
            let mut by: std::collections::BTreeMap<&str, usize> = Default::default();
            for o in s.iter().filter_map(|x| x.outcome.as_deref()) {
                *by.entry(o).or_default() += 1;
            }
            let mut v: Vec<(String, usize)> = by.into_iter().map(|(k, n)| (k.into(), n)).collect();
            v.sort_by(|a, b| b.1.cmp(&a.1).then(a.0.cmp(&b.0)));
            v
        },
    }
}

/// Per scorer (in first-seen order): one summary per level, then one over every scene.
pub fn summarize(scores: &[SceneScore]) -> Vec<Summary> {
    let mut scorers: Vec<&str> = Vec::new();
    for s in scores {
        if !scorers.contains(&s.scorer.as_str()) {
            scorers.push(&s.scorer);
        }
    }
    let mut levels: Vec<u8> = scores.iter().map(|s| s.level).collect();
    levels.sort();
    levels.dedup();
    let mut out = Vec::new();
    for name in scorers {
        let of: Vec<&SceneScore> = scores.iter().filter(|s| s.scorer == name).collect();
        for &l in &levels {
            let at: Vec<&SceneScore> = of.iter().copied().filter(|s| s.level == l).collect();
            if !at.is_empty() {
                out.push(summary(name, Some(l), &at));
            }
        }
        out.push(summary(name, None, &of));
    }
    out
}

/// The Markdown table of [`summarize`]'s rows.
pub fn markdown(rows: &[Summary]) -> String {
    let mut s = String::from(
        "| scorer | level | scenes | sealed Spearman | top-10 | top-10 smoothed | regret@1 (N) | pick regret (N) | picks > 5 N | confident leaks / scene | dataset-style patches: sealed Spearman | top-10 | regret@1 (N) | first attempt lifts | its failures |\n|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---|\n",
    );
    for r in rows {
        let level = r.level.map_or("**all**".to_string(), |l| l.to_string());
        let _ = writeln!(
            s,
            "| {} | {level} | {} | {:.3} | {:.3} | {:.3} | {:.2} | {:.2} | {:.0} % | {:.1} | {:.3} | {:.3} | {:.2} | {:.0} % | {} |",
            r.scorer,
            r.scenes,
            r.sealed_spearman,
            r.top10,
            r.top10_smoothed,
            r.regret_at_1,
            r.pick_regret,
            100.0 * r.bad_picks,
            r.confident_leaks,
            r.sealed_spearman_dataset,
            r.top10_dataset,
            r.regret_dataset,
            100.0 * r.first_success,
            r.failures.iter().map(|(k, n)| format!("{k}: {n}")).collect::<Vec<_>>().join(", ")
        );
    }
    s
}

/// Every [`SceneScore`] as CSV (the `csv` crate: a scorer's name with a comma or a quote is
/// quoted as CSV readers expect).
pub fn csv(scores: &[SceneScore]) -> Vec<u8> {
    let mut w = csv::Writer::from_writer(Vec::new());
    let header = "level,episode,scorer,candidates,sealing,sealed_spearman,top10,top10_smoothed,regret_at_1,pick_regret,pick_label,confident_leaks,sealed_spearman_dataset,top10_dataset,regret_dataset,outcome";
    w.write_record(header.split(',')).expect("in memory");
    let opt = |v: Option<f64>| v.map_or(String::new(), |v| format!("{v:.4}"));
    for r in scores {
        w.write_record([
            r.level.to_string(),
            r.episode.to_string(),
            r.scorer.clone(),
            r.candidates.to_string(),
            r.sealing.to_string(),
            opt(r.sealed_spearman),
            format!("{:.4}", r.top10),
            format!("{:.4}", r.top10_smoothed),
            format!("{:.4}", r.regret_at_1),
            format!("{:.4}", r.pick_regret),
            format!("{:.4}", r.pick_label),
            r.confident_leaks.to_string(),
            opt(r.sealed_spearman_dataset),
            format!("{:.4}", r.top10_dataset),
            format!("{:.4}", r.regret_dataset),
            r.outcome.as_deref().unwrap_or("lifted").to_string(),
        ])
        .expect("in memory");
    }
    w.into_inner().expect("in memory")
}

/// Every candidate of `c` with its label and each view's raw and smoothed score, as CSV rows
/// (with a header when `header`).
pub fn candidates_csv(c: &SceneCandidates, views: &[ScorerView], header: bool) -> Vec<u8> {
    let mut w = csv::Writer::from_writer(Vec::new());
    if header {
        let mut h: Vec<String> = "level,episode,candidate,x,y,z,label,sealed_fraction"
            .split(',')
            .map(String::from)
            .collect();
        for v in views {
            h.extend([
                v.name.clone(),
                format!("{} smoothed", v.name),
                format!("{} dataset-style", v.name),
            ]);
        }
        w.write_record(&h).expect("in memory");
    }
    for (i, p) in c.positions.iter().enumerate() {
        let mut row = vec![
            c.level.to_string(),
            c.episode.to_string(),
            i.to_string(),
            format!("{:.5}", p.x),
            format!("{:.5}", p.y),
            format!("{:.5}", p.z),
            format!("{:.4}", c.truth[i]),
            format!("{:.3}", c.sealed_fraction[i]),
        ];
        for v in views {
            let d = v.quality_dataset.get(i).map_or(String::new(), |q| format!("{q:.4}"));
            row.extend([format!("{:.4}", v.quality[i]), format!("{:.4}", v.smoothed[i]), d]);
        }
        w.write_record(&row).expect("in memory");
    }
    w.into_inner().expect("in memory")
}

#[cfg(test)]
mod tests {
    use super::*;
    use suction_grasp::Radius;
    use suction_grasp::math::Vector;

    fn scene(truth: Vec<f32>) -> SceneCandidates {
        let n = truth.len();
        SceneCandidates {
            level: 2,
            episode: 0,
            objects: 1,
            radius: Radius::from_mm(20.0),
            positions: vec![Vector::ZERO; n],
            patches: vec![0.0; n * 363],
            table_mm: vec![0.0; n],
            sealed_fraction: truth.iter().map(|&q| if q < 35.0 { 1.0 } else { 0.0 }).collect(),
            dataset_patches: vec![0.0; n * 363],
            truth,
        }
    }

    fn view(q: Vec<f32>, selected: usize) -> ScorerView {
        ScorerView {
            name: "m".into(),
            smoothed: q.clone(),
            quality_dataset: q.clone(),
            quality: q,
            top: vec![],
            selected,
            aim: Default::default(),
            trial: None,
        }
    }

    #[test]
    fn a_perfect_scorer_has_no_regret_and_a_reversed_one_picks_the_worst() {
        // 20 sealing candidates (0.5 … 10 N) and 5 unsealed (35 N).
        let truth: Vec<f32> =
            (1..=20).map(|i| i as f32 * 0.5).chain(std::iter::repeat_n(35.0, 5)).collect();
        let c = scene(truth.clone());
        let trial = |failure| suction_picking::Trial {
            object: Some(0),
            failure,
            phi: 0.0,
            quality_true: 0.5,
            reading: None,
            speed_scale: 1.0,
        };
        let perfect = score_scene(
            &c,
            &ScorerView { trial: Some(trial(None)), ..view(truth.clone(), 0) },
            35.0,
        );
        assert_eq!((perfect.sealing, perfect.candidates), (20, 25));
        assert_eq!((perfect.top10, perfect.regret_at_1, perfect.pick_regret), (1.0, 0.0, 0.0));
        assert!((perfect.sealed_spearman.unwrap() - 1.0).abs() < 1e-12);
        assert_eq!(perfect.confident_leaks, 0);
        // The view's dataset-style scores are the same here, so they read the same.
        assert_eq!((perfect.top10_dataset, perfect.regret_dataset), (1.0, 0.0));
        assert_eq!(perfect.sealed_spearman_dataset, perfect.sealed_spearman);
        // Reversed: the unsealed candidates look best, and are confident leaks.
        let rev: Vec<f32> = truth.iter().map(|q| 0.01 * (40.0 - q)).collect();
        let drop = suction_picking::Failure::Dropped { limit: "elastic torque".into() };
        let r =
            score_scene(&c, &ScorerView { trial: Some(trial(Some(drop))), ..view(rev, 24) }, 35.0);
        assert_eq!(r.top10, 0.0);
        assert!((r.regret_at_1 - 34.5).abs() < 1e-6 && (r.pick_regret - 34.5).abs() < 1e-6);
        assert!((r.sealed_spearman.unwrap() + 1.0).abs() < 1e-12);
        assert!((r.regret_dataset - 34.5).abs() < 1e-6);
        assert_eq!(r.confident_leaks, 5 + 10, "35 N ones and the sealing ones over 5 N");
        let rows = summarize(&[perfect, r]);
        assert_eq!(rows.len(), 2, "one level and the total for one scorer");
        assert!((rows[1].bad_picks - 0.5).abs() < 1e-12 && (rows[1].top10 - 0.5).abs() < 1e-12);
        assert_eq!(rows[1].first_success, 0.5);
        assert_eq!(rows[1].failures, vec![("dropped (elastic torque)".to_string(), 1)]);
        let md = markdown(&rows);
        assert!(
            md.contains("| m | **all** | 2 |")
                && md.contains("| 50 % | dropped (elastic torque): 1 |"),
            "{md}"
        );
    }

    #[test]
    fn few_sealing_candidates_give_no_sealed_spearman_and_csv_rows_line_up() {
        let c = scene(vec![1.0, 35.0, 35.0]);
        let s = score_scene(&c, &view(vec![3.0, 2.0, 1.0], 2), 35.0);
        assert_eq!(s.sealed_spearman, None);
        assert_eq!(s.pick_regret, 34.0);
        let text = candidates_csv(&c, &[view(vec![3.0, 2.0, 1.0], 2)], true);
        let rows: Vec<csv::StringRecord> =
            csv::Reader::from_reader(&text[..]).records().map(Result::unwrap).collect();
        assert_eq!(rows.len(), 3);
        assert!(rows.iter().all(|r| r.len() == 11));
        let scenes = csv(&[s]);
        let row = csv::Reader::from_reader(&scenes[..]).records().next().unwrap().unwrap();
        assert_eq!(&row[5], "");
    }
}
