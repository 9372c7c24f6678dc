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
        let mut h: Vec<String> = "level,episode,candidate,x,y,z,object,label,sealed_fraction"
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
            c.object.get(i).cloned().flatten().unwrap_or_default(),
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

/// The sealing candidates of every scene, pooled per object: how well each scorer ranks the
/// candidates on one object, wherever it lies. A scene's sealed Spearman mixes its objects;
/// this says which objects the ranking loses on.
#[derive(Debug, Clone, Default)]
pub struct ObjectRanking {
    scorers: Vec<String>,
    objects: std::collections::BTreeMap<String, ObjectRows>,
}

#[derive(Debug, Clone, Default)]
struct ObjectRows {
    scenes: usize,
    truth: Vec<f32>,
    sealed_fraction: Vec<f32>,
    /// One column per scorer, in [`ObjectRanking::scorers`]' order.
    scores: Vec<Vec<f32>>,
}

/// One object's row of [`ObjectRanking::rows`].
#[derive(Debug, Clone, PartialEq)]
pub struct ObjectRow {
    /// The mesh's name.
    pub object: String,
    /// Scenes with at least one sealing candidate on it.
    pub scenes: usize,
    /// Its sealing candidates (label under `F_N`) over those scenes.
    pub sealing: usize,
    /// The share of them sealed in only some rotations.
    pub partial: f64,
    /// Per scorer: Spearman over the pooled sealing candidates (`None` under 10 of them).
    pub sealed_spearman: Vec<Option<f64>>,
    /// Per scorer: its mean score minus the mean label over them (N; < 0: optimistic).
    pub bias: Vec<f64>,
}

impl ObjectRanking {
    /// Adds the sealing candidates of one scene (candidates on the table are left out).
    pub fn add(&mut self, c: &SceneCandidates, views: &[ScorerView], f_n: f32) {
        if self.scorers.is_empty() {
            self.scorers = views.iter().map(|v| v.name.clone()).collect();
        }
        let mut seen: std::collections::BTreeSet<&str> = Default::default();
        for (i, o) in c.object.iter().enumerate() {
            let Some(o) = o else { continue };
            if c.truth[i] >= f_n {
                continue;
            }
            let rows = self.objects.entry(o.clone()).or_default();
            if seen.insert(o) {
                rows.scenes += 1;
            }
            rows.truth.push(c.truth[i]);
            rows.sealed_fraction.push(c.sealed_fraction[i]);
            rows.scores.resize(views.len(), Vec::new());
            for (col, v) in rows.scores.iter_mut().zip(views) {
                col.push(v.quality[i]);
            }
        }
    }

    /// The scorers' names, in the columns' order.
    pub fn scorers(&self) -> &[String] {
        &self.scorers
    }

    /// One row per object, worst-ranked by the first scorer first (`None`s last).
    pub fn rows(&self) -> Vec<ObjectRow> {
        let mut out: Vec<ObjectRow> = self
            .objects
            .iter()
            .map(|(name, r)| {
                let n = r.truth.len();
                let mean_truth = mean(r.truth.iter().map(|&t| f64::from(t)));
                ObjectRow {
                    object: name.clone(),
                    scenes: r.scenes,
                    sealing: n,
                    partial: mean(r.sealed_fraction.iter().map(|&f| f64::from(u8::from(f < 1.0)))),
                    sealed_spearman: r
                        .scores
                        .iter()
                        .map(|q| (n >= MIN_SEALING).then(|| spearman(q, &r.truth)))
                        .collect(),
                    bias: r
                        .scores
                        .iter()
                        .map(|q| mean(q.iter().map(|&x| f64::from(x))) - mean_truth)
                        .collect(),
                }
            })
            .collect();
        let key = |r: &ObjectRow| r.sealed_spearman.first().copied().flatten();
        out.sort_by(|a, b| match (key(a), key(b)) {
            (Some(x), Some(y)) => x.total_cmp(&y),
            (Some(_), None) => std::cmp::Ordering::Less,
            (None, Some(_)) => std::cmp::Ordering::Greater,
            (None, None) => a.object.cmp(&b.object),
        });
        out
    }

    /// The Markdown table of [`Self::rows`]: each scorer's sealed Spearman, and the first
    /// scorer's bias.
    pub fn markdown(&self) -> String {
        let mut s = String::from("| object | scenes | sealing candidates | partial seals |");
        for n in &self.scorers {
            let _ = write!(s, " {n} |");
        }
        let first = self.scorers.first().map_or("", String::as_str);
        let _ = write!(s, " {first}: mean score − mean label (N) |\n|---|---:|---:|---:|");
        s.push_str(&"---:|".repeat(self.scorers.len() + 1));
        s.push('\n');
        for r in self.rows() {
            let _ = write!(
                s,
                "| {} | {} | {} | {:.0} % |",
                r.object,
                r.scenes,
                r.sealing,
                100.0 * r.partial
            );
            for x in &r.sealed_spearman {
                match x {
                    Some(x) => {
                        let _ = write!(s, " {x:.3} |");
                    }
                    None => s.push_str(" – |"),
                }
            }
            let _ = writeln!(s, " {:+.2} |", r.bias.first().copied().unwrap_or(f64::NAN));
        }
        s
    }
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
            object: vec![Some("box".into()); n],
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
    fn objects_pool_their_sealing_candidates_over_scenes_and_the_worst_ranked_comes_first() {
        // Per scene: 12 sealing candidates on "good" (scored in order), 12 on "bad" (scored in
        // reverse, and 1 N too low), 3 unsealed ones on "bad" and 2 on the table.
        let truth: Vec<f32> =
            (1..=12).chain(1..=12).map(|i| i as f32).chain(std::iter::repeat_n(35.0, 5)).collect();
        let mut c = scene(truth.clone());
        c.object = std::iter::repeat_n(Some("good".to_string()), 12)
            .chain(std::iter::repeat_n(Some("bad".to_string()), 15))
            .chain([None, None])
            .collect();
        c.sealed_fraction[12] = 0.5;
        let q: Vec<f32> = truth
            .iter()
            .enumerate()
            .map(|(i, &t)| if (12..24).contains(&i) { 12.0 - t } else { t })
            .collect();
        let mut objects = ObjectRanking::default();
        for _ in 0..2 {
            objects.add(&c, &[view(q.clone(), 0)], 35.0);
        }
        let rows = objects.rows();
        assert_eq!(rows.len(), 2, "the table is no object");
        let (bad, good) = (&rows[0], &rows[1]);
        assert_eq!((bad.object.as_str(), bad.scenes, bad.sealing), ("bad", 2, 24));
        assert!((bad.partial - 1.0 / 12.0).abs() < 1e-12);
        assert!(bad.sealed_spearman[0].unwrap() < -0.9, "{bad:?}");
        assert!((bad.bias[0] + 1.0).abs() < 1e-9, "mean score 5.5 against mean label 6.5");
        assert_eq!((good.object.as_str(), good.sealing), ("good", 24));
        assert!((good.sealed_spearman[0].unwrap() - 1.0).abs() < 1e-12 && good.bias[0] == 0.0);
        let md = objects.markdown();
        assert!(md.lines().nth(2).unwrap().starts_with("| bad | 2 | 24 | 8 % |"), "{md}");
        assert!(md.contains("| m | m: mean score − mean label (N) |"), "{md}");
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
        assert!(rows.iter().all(|r| r.len() == 12 && &r[6] == "box"));
        let scenes = csv(&[s]);
        let row = csv::Reader::from_reader(&scenes[..]).records().next().unwrap().unwrap();
        assert_eq!(&row[5], "");
    }
}
