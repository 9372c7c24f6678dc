//! The report's verdicts: paired gains between planners per level (the paper's claim that
//! feedback helps most at Levels 3 and 6, and the opt-in planners against CNN-B-CL), the
//! strategies' own success and the failures by cause.

use crate::episode::EpisodeRecord;
use crate::planners::PlannerKind;
use crate::report::{Cell, levels_header};
use std::fmt::Write as _;

/// What the data say about the paper's claim that feedback (CNNB-CL over the CNN without
/// it) helps most at Levels 3 and 6, with the intervals' overlap stated.
pub fn feedback_verdict(cells: &[Cell]) -> String {
    let (a, b) = (PlannerKind::CnnbCl, PlannerKind::CnnNoFeedback);
    let gains = success_gains(cells, a, b);
    let mut s = comparison(&gains, a, b, "CNNB-CL − CNN without feedback");
    if gains.is_empty() {
        return s;
    }
    let mut by_gain = gains.clone();
    by_gain.sort_by(|a, b| b.1.total_cmp(&a.1));
    let top: Vec<u8> = by_gain.iter().take(2).map(|g| g.0).collect();
    let reproduces = gains.len() >= 3 && top.contains(&3) && top.contains(&6);
    let _ = writeln!(
        s,
        "\nThe largest gains are at levels {top:?}: this data {} the paper's ordering.",
        if reproduces { "reproduces" } else { "does not reproduce" }
    );
    s
}

/// Per level, planner `a`'s success rate per attempt minus `b`'s (points), and whether their
/// 95 % intervals overlap; levels where either did not run are left out.
fn success_gains(cells: &[Cell], a: PlannerKind, b: PlannerKind) -> Vec<(u8, f64, bool)> {
    let find = |l: u8, p: PlannerKind| cells.iter().find(|c| c.level == l && c.planner == p);
    (1..=6)
        .filter_map(|l| {
            let (a, b) = (find(l, a)?, find(l, b)?);
            let overlap = a.ci_pct[0] <= b.ci_pct[1] && b.ci_pct[0] <= a.ci_pct[1];
            Some((l, a.success_pct - b.success_pct, overlap))
        })
        .collect()
}

/// Successes and attempts of one episode.
type Tally = (f64, f64);
/// One scene's [`Tally`] for planners `a` and `b`.
type Paired = [Tally; 2];

/// Planner `a`'s success rate per attempt minus `b`'s over every level both ran (points,
/// attempts pooled), with a 95 % interval from a paired bootstrap: the episodes both played
/// (the same scenes) are resampled together, within each level. Pairing removes the scenes'
/// own spread, which the per-level intervals of [`success_gains`] carry, so it resolves
/// smaller gains. `None` when no episode was played by both.
pub fn paired_gain(
    records: &[EpisodeRecord],
    a: PlannerKind,
    b: PlannerKind,
) -> Option<(f64, [f64; 2])> {
    paired_gain_by(records, a, b, Measure::SuccessPerAttempt)
}

/// What a paired difference compares.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Measure {
    /// Successes over attempts.
    SuccessPerAttempt,
    /// Objects picked over objects present.
    Clearance,
}

/// [`paired_gain`] of either measure.
pub fn paired_gain_by(
    records: &[EpisodeRecord],
    a: PlannerKind,
    b: PlannerKind,
    measure: Measure,
) -> Option<(f64, [f64; 2])> {
    use rand::{RngExt, SeedableRng};
    use std::collections::BTreeMap;
    let tally = |r: &EpisodeRecord| match measure {
        Measure::SuccessPerAttempt => {
            (r.attempts.iter().filter(|t| t.success).count() as f64, r.attempts.len() as f64)
        }
        Measure::Clearance => (r.picked as f64, r.objects as f64),
    };
    let mut by_level: BTreeMap<u8, BTreeMap<u64, [Option<Tally>; 2]>> = BTreeMap::new();
    for r in records {
        let side = if r.planner == a {
            0
        } else if r.planner == b {
            1
        } else {
            continue;
        };
        by_level.entry(r.level).or_default().entry(r.episode).or_default()[side] = Some(tally(r));
    }
    let levels: Vec<Vec<Paired>> = by_level
        .into_values()
        .map(|eps| eps.into_values().filter_map(|[x, y]| Some([x?, y?])).collect::<Vec<_>>())
        .filter(|eps| !eps.is_empty())
        .collect();
    if levels.is_empty() {
        return None;
    }
    let gain = |pick: &mut dyn FnMut(&[Paired]) -> Vec<usize>| {
        let mut sum = [(0.0, 0.0); 2];
        for eps in &levels {
            for i in pick(eps) {
                for side in 0..2 {
                    sum[side].0 += eps[i][side].0;
                    sum[side].1 += eps[i][side].1;
                }
            }
        }
        let rate = |(s, n): Tally| if n > 0.0 { s / n } else { 0.0 };
        100.0 * (rate(sum[0]) - rate(sum[1]))
    };
    let point = gain(&mut |eps| (0..eps.len()).collect());
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0xB007);
    let mut draws: Vec<f64> = (0..2000)
        .map(|_| gain(&mut |eps| (0..eps.len()).map(|_| rng.random_range(0..eps.len())).collect()))
        .collect();
    draws.sort_by(f64::total_cmp);
    Some((point, [draws[49], draws[1949]]))
}

/// [`paired_gain`] as a sentence of the report ("" when not measured).
pub(super) fn paired_line(records: &[EpisodeRecord], a: PlannerKind, b: PlannerKind) -> String {
    let Some((g, [lo, hi])) = paired_gain(records, a, b) else { return String::new() };
    let verdict =
        if lo > 0.0 || hi < 0.0 { "resolved" } else { "not resolved: the interval spans 0" };
    format!(
        "\nAll levels, paired on the same scenes: {} − {} = {g:+.1} points, 95 % interval \
         [{lo:+.1}, {hi:+.1}] (bootstrap over the episodes within each level; {verdict}).\n",
        a.name(),
        b.name()
    )
}

fn gain_lines(gains: &[(u8, f64, bool)], what: &str) -> String {
    let mut s = String::new();
    for (l, g, overlap) in gains {
        let _ = writeln!(
            s,
            "- Level {l}: {what} = {g:+.1} points{}",
            if *overlap {
                " (the 95 % intervals overlap: not resolved by this many attempts)"
            } else {
                ""
            }
        );
    }
    s
}

/// Whether picking the surest seal of the top 10 first (cnnb-cl-surest) changes CNNB-CL's
/// success rate, level by level.
pub fn surest_verdict(cells: &[Cell]) -> String {
    let (a, b) = (PlannerKind::CnnbClSurest, PlannerKind::CnnbCl);
    comparison(&success_gains(cells, a, b), a, b, "CNNB-CL with the surest seal first − CNNB-CL")
}

/// Whether passing over the top-10 grasps the analytic metric on their observed patch refuses
/// (cnnb-cl-checked) changes the success rate of cnnb-cl-surest, the same planner without the
/// check, level by level.
pub fn checked_verdict(cells: &[Cell]) -> String {
    let (a, b) = (PlannerKind::CnnbClChecked, PlannerKind::CnnbClSurest);
    comparison(&success_gains(cells, a, b), a, b, "checked − unchecked (both surest first)")
}

/// Whether ranking the grasps the cup cannot lift the object by last (cnnb-cl-load, the load
/// check from each object's estimated mass and centre of mass) changes CNNB-CL's success
/// rate, level by level.
pub fn load_verdict(cells: &[Cell]) -> String {
    let (a, b) = (PlannerKind::CnnbClLoad, PlannerKind::CnnbCl);
    comparison(&success_gains(cells, a, b), a, b, "CNNB-CL with the load check − CNNB-CL")
}

/// `a`'s [`success_gains`] over `b` as the report's lines, each headed `what`; a "Not
/// measured" line when they did not both run.
fn comparison(gains: &[(u8, f64, bool)], a: PlannerKind, b: PlannerKind, what: &str) -> String {
    if gains.is_empty() {
        return format!(
            "Not measured: it needs both {} and {}, which need --model.\n",
            a.name(),
            b.name()
        );
    }
    gain_lines(gains, what)
}

/// For the planners whose attempts used more than one strategy (the feedback planners), each
/// strategy's success rate per attempt by level, and its share of attempts dropped on the
/// cup's elastic torque limit: a first strategy is judged by its own attempts, not by the
/// fallbacks that follow its failures (the least-torque nearest-centre against the sure pick,
/// `docs/experiments.md`).
pub fn strategy_table(records: &[EpisodeRecord]) -> String {
    use std::collections::{BTreeMap, BTreeSet};
    // (planner, strategy) → level → (successes, attempts, torque drops)
    let mut by: BTreeMap<(&'static str, String), BTreeMap<u8, [usize; 3]>> = BTreeMap::new();
    for r in records {
        for a in &r.attempts {
            let c = by.entry((r.planner.name(), a.strategy.clone())).or_default();
            let c = c.entry(r.level).or_default();
            c[0] += usize::from(a.success);
            c[1] += 1;
            let torque = matches!(
                &a.failure,
                Some(crate::Failure::Dropped { limit }) if limit == crate::execute::ELASTIC_TORQUE
            );
            c[2] += usize::from(torque);
        }
    }
    let levels: BTreeSet<u8> = records.iter().map(|r| r.level).collect();
    let mut s = String::new();
    let strategies_of = |planner: &str| by.keys().filter(|(p, _)| *p == planner).count();
    let multi: Vec<&(&str, String)> = by.keys().filter(|(p, _)| strategies_of(p) > 1).collect();
    if multi.is_empty() {
        s.push_str("No planner here switches strategies.\n");
        return s;
    }
    s.push_str(
        "Success per attempt, % (attempts), and the share dropped on the elastic torque limit, \
         by the strategy that chose the grasp (planners that switch strategies only):\n\n",
    );
    s += &levels_header(&["planner", "strategy"], &levels.iter().copied().collect::<Vec<_>>());
    for key in multi {
        let _ = write!(s, "| {} | {} |", key.0, key.1);
        for l in &levels {
            match by[key].get(l) {
                Some(&[ok, n, torque]) if n > 0 => {
                    let pct = |k: usize| 100.0 * k as f64 / n as f64;
                    let _ = write!(s, " {:.1} ({n}); torque {:.1} |", pct(ok), pct(torque));
                }
                _ => s.push_str(" – |"),
            }
        }
        s.push('\n');
    }
    s
}

pub(super) fn failure_table(records: &[EpisodeRecord]) -> String {
    use std::collections::BTreeMap;
    let mut counts: BTreeMap<(u8, &'static str), BTreeMap<String, usize>> = BTreeMap::new();
    let mut stops: BTreeMap<(u8, &'static str), BTreeMap<String, usize>> = BTreeMap::new();
    for r in records {
        let stop = serde_json::to_value(r.stop).ok().and_then(|v| v.as_str().map(String::from));
        *stops
            .entry((r.level, r.planner.name()))
            .or_default()
            .entry(stop.unwrap_or_default())
            .or_default() += 1;
        let e = counts.entry((r.level, r.planner.name())).or_default();
        for a in &r.attempts {
            let Some(key) = a.failure.as_ref().map(crate::Failure::cause) else { continue };
            *e.entry(key).or_default() += 1;
        }
    }
    let mut s = String::from(
        "Episodes end when the scene is clear, after 2 attempts per object, after 5 failures in a \
         row, or (planners that predict quality) when the planner predicts that no grasp left \
         seals.\n\n| level | planner | failed attempts by cause | episodes by how they ended |\n\
         |---:|---|---|---|\n",
    );
    let join = |m: Option<&BTreeMap<String, usize>>| {
        let list: Vec<String> = m.into_iter().flatten().map(|(k, v)| format!("{k}: {v}")).collect();
        if list.is_empty() { "none".to_string() } else { list.join(", ") }
    };
    for (key, m) in &counts {
        let _ =
            writeln!(s, "| {} | {} | {} | {} |", key.0, key.1, join(Some(m)), join(stops.get(key)));
    }
    s
}

/// The comparisons the paper's questions and the targets need, per level: CNNB-CL against
/// the CNN without feedback, the patch metric, the plane fit and the ceiling, in success per
/// attempt and in clearance, each a paired difference with its 95 % bootstrap interval; and
/// how many episodes per level would bring the widest interval to ±3 points.
pub fn paired_table(records: &[EpisodeRecord]) -> String {
    let a = PlannerKind::CnnbCl;
    let others = [
        PlannerKind::CnnNoFeedback,
        PlannerKind::PatchMetric,
        PlannerKind::PlaneFit,
        PlannerKind::Ceiling,
    ];
    let mut levels: Vec<u8> = records.iter().map(|r| r.level).collect();
    levels.sort();
    levels.dedup();
    let mut s = String::new();
    let mut widest: Option<(f64, usize)> = None;
    for (measure, title) in
        [(Measure::SuccessPerAttempt, "success per attempt"), (Measure::Clearance, "clearance")]
    {
        let mut rows = String::new();
        for b in others {
            let mut row = format!("| {} − {} |", a.name(), b.name());
            let mut any = false;
            for &l in &levels {
                let at: Vec<EpisodeRecord> =
                    records.iter().filter(|r| r.level == l).cloned().collect();
                match paired_gain_by(&at, a, b, measure) {
                    Some((g, [lo, hi])) => {
                        any = true;
                        let _ = write!(row, " {g:+.1} [{lo:+.1}, {hi:+.1}] |");
                        let n = at.iter().filter(|r| r.planner == a).count();
                        let half = (hi - lo) / 2.0;
                        if widest.is_none_or(|(w, _)| half > w) {
                            widest = Some((half, n));
                        }
                    }
                    None => row.push_str(" – |"),
                }
            }
            if any {
                rows += &row;
                rows.push('\n');
            }
        }
        if rows.is_empty() {
            continue;
        }
        let _ = writeln!(s, "Paired on the same scenes, {title}, points [95 % interval]:\n");
        s += &levels_header(&["difference"], &levels);
        s += &rows;
        s.push('\n');
    }
    match widest {
        None => {
            "Not measured: CNNB-CL and the planners it is compared with did not all run.\n".into()
        }
        Some((half, n)) => {
            // An interval's half-width shrinks with the square root of the episodes.
            let needed = (n as f64 * (half / 3.0).powi(2)).ceil() as u64;
            let _ = writeln!(
                s,
                "The widest interval is ±{half:.1} points with {n} episodes per level; ±3 points \
                 takes about {} episodes per level at this spread.\n",
                needed.max(n as u64)
            );
            s
        }
    }
}
