//! Table 4's numbers from episode records: per (level, planner), the success rate per attempt
//! with a 95 % Wilson interval, clearance, attempts per picked object and planning time.

use crate::episode::EpisodeRecord;
use crate::planners::PlannerKind;
use crate::seen::Familiarity;
use serde::Serialize;
use std::collections::BTreeMap;
use std::fmt::Write as _;

/// One (level, planner) cell.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Cell {
    /// Clutter level.
    pub level: u8,
    /// Planner.
    pub planner: PlannerKind,
    /// Whether the model had seen the scenes' objects.
    pub objects: Familiarity,
    /// Episodes.
    pub episodes: usize,
    /// Attempts.
    pub attempts: usize,
    /// Successful attempts.
    pub successes: usize,
    /// Successes per attempt (%).
    pub success_pct: f64,
    /// 95 % Wilson interval of it (%).
    pub ci_pct: [f64; 2],
    /// Objects picked over objects present (%).
    pub clearance_pct: f64,
    /// Attempts per picked object.
    pub attempts_per_object: f64,
    /// Planning time, median (ms).
    pub plan_ms_median: f64,
    /// Planning time, 95th percentile (ms).
    pub plan_ms_p95: f64,
}

/// Summarises records into cells, ordered by level, planner and `objects` (what
/// `familiarity` says of each record's scene).
pub fn summarize(
    records: &[EpisodeRecord],
    familiarity: &dyn Fn(&EpisodeRecord) -> Familiarity,
) -> Vec<Cell> {
    let mut groups: BTreeMap<(u8, PlannerKind, Familiarity), Vec<&EpisodeRecord>> = BTreeMap::new();
    for r in records {
        groups.entry((r.level, r.planner, familiarity(r))).or_default().push(r);
    }
    groups
        .into_iter()
        .map(|((level, planner, familiarity), rs)| {
            let attempts: usize = rs.iter().map(|r| r.attempts.len()).sum();
            let successes: usize = rs.iter().map(|r| r.picked).sum();
            let present: usize = rs.iter().map(|r| r.objects).sum();
            let mut ms: Vec<f64> =
                rs.iter().flat_map(|r| r.attempts.iter().map(|a| a.plan_ms)).collect();
            ms.sort_by(f64::total_cmp);
            let ci = suction_stats::wilson(successes, attempts);
            Cell {
                level,
                planner,
                objects: familiarity,
                episodes: rs.len(),
                attempts,
                successes,
                success_pct: if attempts == 0 {
                    0.0
                } else {
                    100.0 * successes as f64 / attempts as f64
                },
                ci_pct: [100.0 * ci[0], 100.0 * ci[1]],
                clearance_pct: if present == 0 {
                    0.0
                } else {
                    100.0 * successes as f64 / present as f64
                },
                attempts_per_object: if successes == 0 {
                    f64::INFINITY
                } else {
                    attempts as f64 / successes as f64
                },
                plan_ms_median: suction_stats::quantile(&ms, 0.5).unwrap_or(f64::NAN),
                plan_ms_p95: suction_stats::quantile(&ms, 0.95).unwrap_or(f64::NAN),
            }
        })
        .collect()
}

/// The cells as CSV (written by the `csv` crate).
pub fn csv(cells: &[Cell]) -> Vec<u8> {
    let mut w = csv::Writer::from_writer(Vec::new());
    let header = "level,planner,objects,episodes,attempts,successes,success_pct,ci_low_pct,ci_high_pct,clearance_pct,attempts_per_object,plan_ms_median,plan_ms_p95";
    w.write_record(header.split(',')).expect("in memory");
    for c in cells {
        w.write_record([
            c.level.to_string(),
            c.planner.name().to_string(),
            c.objects.name().to_string(),
            c.episodes.to_string(),
            c.attempts.to_string(),
            c.successes.to_string(),
            format!("{:.1}", c.success_pct),
            format!("{:.1}", c.ci_pct[0]),
            format!("{:.1}", c.ci_pct[1]),
            format!("{:.1}", c.clearance_pct),
            format!("{:.2}", c.attempts_per_object),
            format!("{:.1}", c.plan_ms_median),
            format!("{:.1}", c.plan_ms_p95),
        ])
        .expect("in memory");
    }
    w.into_inner().expect("in memory")
}

/// Table 4's shape in Markdown: planners down, levels across, one table per measure, and
/// each planner's gap to the ceiling; one set of tables per kind of objects (unseen first).
pub fn markdown(cells: &[Cell]) -> String {
    let mut kinds: Vec<Familiarity> = cells.iter().map(|c| c.objects).collect();
    kinds.sort_by_key(|k| (*k != Familiarity::Unseen, *k));
    kinds.dedup();
    let mut s = String::new();
    for k in &kinds {
        let group: Vec<Cell> = cells.iter().filter(|c| c.objects == *k).cloned().collect();
        let _ = writeln!(s, "## {} objects\n", capitalised(k.name()));
        let _ = writeln!(
            s,
            "{}\n",
            match k {
                Familiarity::Unseen =>
                    "Objects the model was not trained on (by mesh SHA-256 against its dataset's `_meshes.json`).",
                Familiarity::Seen =>
                    "Objects the model was trained on: these rows read higher than a user's unknown objects would.",
                Familiarity::Mixed =>
                    "Scenes with objects the model was trained on and objects it was not.",
                Familiarity::Unknown =>
                    "Whether the model saw these objects is not known (no model, or its dataset folder is not on this machine).",
            }
        );
        s.push_str(&tables(&group));
    }
    s
}

/// A Markdown table's header: the text columns `first`, then one right-aligned column per level.
pub(crate) fn levels_header(first: &[&str], levels: &[u8]) -> String {
    let mut s = String::from("|");
    for f in first {
        let _ = write!(s, " {f} |");
    }
    for l in levels {
        let _ = write!(s, " Level {l} |");
    }
    s.push_str("\n|");
    s.push_str(&"---|".repeat(first.len()));
    s.push_str(&"---:|".repeat(levels.len()));
    s.push('\n');
    s
}

fn capitalised(w: &str) -> String {
    let mut c = w.chars();
    c.next().map(|f| f.to_uppercase().collect::<String>() + c.as_str()).unwrap_or_default()
}

fn tables(cells: &[Cell]) -> String {
    let levels: Vec<u8> = {
        let mut l: Vec<u8> = cells.iter().map(|c| c.level).collect();
        l.dedup();
        l.sort();
        l.dedup();
        l
    };
    let planners: Vec<PlannerKind> =
        PlannerKind::ALL.into_iter().filter(|p| cells.iter().any(|c| c.planner == *p)).collect();
    let find = |l: u8, p: PlannerKind| cells.iter().find(|c| c.level == l && c.planner == p);
    let mut s = String::new();
    let header = |s: &mut String, title: &str| {
        let _ = writeln!(s, "### {title}\n");
        s.push_str(&levels_header(&["planner"], &levels));
    };
    type Fmt = fn(&Cell) -> String;
    let tables: [(&str, Fmt); 4] = [
        ("Success rate per attempt, % [95 % interval] (successes / attempts)", |c| {
            format!(
                "{:.1} [{:.0}–{:.0}] ({}/{})",
                c.success_pct, c.ci_pct[0], c.ci_pct[1], c.successes, c.attempts
            )
        }),
        ("Clearance, % of objects picked", |c| format!("{:.1}", c.clearance_pct)),
        ("Attempts per picked object", |c| format!("{:.2}", c.attempts_per_object)),
        ("Planning time, ms: median / p95", |c| {
            format!("{:.0} / {:.0}", c.plan_ms_median, c.plan_ms_p95)
        }),
    ];
    for (title, f) in tables {
        header(&mut s, title);
        for p in &planners {
            let _ = write!(s, "| {} |", p.name());
            for l in &levels {
                let _ = write!(s, " {} |", find(*l, *p).map_or("–".into(), f));
            }
            s.push('\n');
        }
        s.push('\n');
    }
    if levels.iter().any(|&l| find(l, PlannerKind::Ceiling).is_some()) {
        header(&mut s, "Gap to the ceiling, points: success per attempt / clearance");
        for p in planners.iter().filter(|p| **p != PlannerKind::Ceiling) {
            let _ = write!(s, "| {} |", p.name());
            for l in &levels {
                let gap = find(*l, *p).zip(find(*l, PlannerKind::Ceiling)).map_or(
                    "–".into(),
                    |(c, top)| {
                        format!(
                            "{:+.1} / {:+.1}",
                            c.success_pct - top.success_pct,
                            c.clearance_pct - top.clearance_pct
                        )
                    },
                );
                let _ = write!(s, " {gap} |");
            }
            s.push('\n');
        }
        s.push('\n');
    }
    s
}
