//! Table 4's numbers from episode records: per (level, planner), the success rate per attempt
//! with a 95 % Wilson interval, clearance, attempts per picked object and planning time.

use crate::episode::EpisodeRecord;
use crate::planners::PlannerKind;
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

/// The 95 % Wilson score interval of `k` successes in `n` trials, as fractions.
pub fn wilson(k: usize, n: usize) -> [f64; 2] {
    if n == 0 {
        return [0.0, 1.0];
    }
    let (z, n_f) = (1.959_964, n as f64);
    let p = k as f64 / n_f;
    let denom = 1.0 + z * z / n_f;
    let centre = (p + z * z / (2.0 * n_f)) / denom;
    let half = z * (p * (1.0 - p) / n_f + z * z / (4.0 * n_f * n_f)).sqrt() / denom;
    [(centre - half).max(0.0), (centre + half).min(1.0)]
}

fn quantile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let i = ((sorted.len() - 1) as f64 * q).round() as usize;
    sorted[i]
}

/// Summarises records into cells, ordered by level then planner.
pub fn summarize(records: &[EpisodeRecord]) -> Vec<Cell> {
    let mut groups: BTreeMap<(u8, PlannerKind), Vec<&EpisodeRecord>> = BTreeMap::new();
    for r in records {
        groups.entry((r.level, r.planner)).or_default().push(r);
    }
    groups
        .into_iter()
        .map(|((level, planner), rs)| {
            let attempts: usize = rs.iter().map(|r| r.attempts.len()).sum();
            let successes: usize = rs.iter().map(|r| r.picked).sum();
            let objects: usize = rs.iter().map(|r| r.objects).sum();
            let mut ms: Vec<f64> =
                rs.iter().flat_map(|r| r.attempts.iter().map(|a| a.plan_ms)).collect();
            ms.sort_by(f64::total_cmp);
            let ci = wilson(successes, attempts);
            Cell {
                level,
                planner,
                episodes: rs.len(),
                attempts,
                successes,
                success_pct: if attempts == 0 {
                    0.0
                } else {
                    100.0 * successes as f64 / attempts as f64
                },
                ci_pct: [100.0 * ci[0], 100.0 * ci[1]],
                clearance_pct: if objects == 0 {
                    0.0
                } else {
                    100.0 * successes as f64 / objects as f64
                },
                attempts_per_object: if successes == 0 {
                    f64::INFINITY
                } else {
                    attempts as f64 / successes as f64
                },
                plan_ms_median: quantile(&ms, 0.5),
                plan_ms_p95: quantile(&ms, 0.95),
            }
        })
        .collect()
}

/// The cells as CSV.
pub fn csv(cells: &[Cell]) -> String {
    let mut s = String::from(
        "level,planner,episodes,attempts,successes,success_pct,ci_low_pct,ci_high_pct,clearance_pct,attempts_per_object,plan_ms_median,plan_ms_p95\n",
    );
    for c in cells {
        let _ = writeln!(
            s,
            "{},{},{},{},{},{:.1},{:.1},{:.1},{:.1},{:.2},{:.1},{:.1}",
            c.level,
            c.planner.name(),
            c.episodes,
            c.attempts,
            c.successes,
            c.success_pct,
            c.ci_pct[0],
            c.ci_pct[1],
            c.clearance_pct,
            c.attempts_per_object,
            c.plan_ms_median,
            c.plan_ms_p95
        );
    }
    s
}

/// Table 4's shape in Markdown: planners down, levels across, one table per measure.
pub fn markdown(cells: &[Cell]) -> String {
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
        let _ = write!(s, "| planner |");
        for l in &levels {
            let _ = write!(s, " Level {l} |");
        }
        let _ = write!(s, "\n|---|");
        for _ in &levels {
            let _ = write!(s, "---:|");
        }
        s.push('\n');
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
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wilson_interval_brackets_the_rate_and_narrows_with_n() {
        let [lo, hi] = wilson(8, 10);
        assert!(lo < 0.8 && 0.8 < hi, "{lo} {hi}");
        let [lo2, hi2] = wilson(80, 100);
        assert!(hi2 - lo2 < hi - lo);
        assert_eq!(wilson(0, 0), [0.0, 1.0]);
        let [lo3, hi3] = wilson(10, 10);
        assert!(hi3 > 0.9999 && lo3 > 0.6, "{lo3} {hi3}");
    }
}
