//! `suction-eval picking`: the simulated random-picking benchmark ([`suction_picking`]) with
//! the trained model as the CNN planners' scorer, its bar chart, and its Slurm array.

use crate::EvalError;
use crate::plot::{BarPanel, grouped_bars};
use std::path::Path;
use suction_picking::PlannerKind;
use suction_picking::report::Cell;

/// Parses `1-6`, `3`, or `1,3,6` into levels.
pub fn parse_levels(s: &str) -> Result<Vec<u8>, String> {
    let mut out = Vec::new();
    for part in s.split(',').map(str::trim).filter(|p| !p.is_empty()) {
        let (lo, hi) = match part.split_once('-') {
            Some((a, b)) => (a.trim(), b.trim()),
            None => (part, part),
        };
        let (lo, hi): (u8, u8) = (
            lo.parse().map_err(|_| format!("{part:?}: not a level"))?,
            hi.parse().map_err(|_| format!("{part:?}: not a level"))?,
        );
        if !(1..=6).contains(&lo) || !(1..=6).contains(&hi) || lo > hi {
            return Err(format!("{part:?}: levels are 1–6"));
        }
        out.extend(lo..=hi);
    }
    out.sort();
    out.dedup();
    if out.is_empty() {
        return Err("no levels given".into());
    }
    Ok(out)
}

/// Parses a comma list of planner names (`all` for every one).
pub fn parse_planners(s: &str) -> Result<Vec<PlannerKind>, String> {
    if s.trim() == "all" {
        return Ok(PlannerKind::ALL.to_vec());
    }
    let mut out = Vec::new();
    for name in s.split(',').map(str::trim).filter(|p| !p.is_empty()) {
        out.push(PlannerKind::parse(name).ok_or_else(|| {
            let all: Vec<&str> = PlannerKind::ALL.iter().map(|p| p.name()).collect();
            format!("unknown planner {name:?}; planners are {}", all.join(", "))
        })?);
    }
    Ok(out)
}

/// The success-rate chart: levels along x, one bar per planner.
pub fn write_chart(path: &Path, cells: &[Cell]) -> Result<(), EvalError> {
    let mut levels: Vec<u8> = cells.iter().map(|c| c.level).collect();
    levels.sort();
    levels.dedup();
    let planners: Vec<PlannerKind> =
        PlannerKind::ALL.into_iter().filter(|p| cells.iter().any(|c| c.planner == *p)).collect();
    let series = planners
        .iter()
        .map(|p| {
            let v = levels
                .iter()
                .map(|l| {
                    cells.iter().find(|c| c.level == *l && c.planner == *p).map(|c| c.success_pct)
                })
                .collect();
            (p.name().to_string(), v)
        })
        .collect();
    grouped_bars(
        path,
        &[BarPanel {
            title: "Success rate per attempt by clutter level".into(),
            y_label: "success per attempt (%)",
            groups: levels.iter().map(|l| format!("Level {l}")).collect(),
            series,
        }],
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn levels_and_planners_parse_and_bad_ones_are_named() {
        assert_eq!(parse_levels("1-6").unwrap(), vec![1, 2, 3, 4, 5, 6]);
        assert_eq!(parse_levels("3, 1,3").unwrap(), vec![1, 3]);
        assert!(parse_levels("0-2").unwrap_err().contains("1–6"));
        assert!(parse_levels("x").unwrap_err().contains("not a level"));
        assert_eq!(
            parse_planners("oracle,random").unwrap(),
            vec![PlannerKind::Oracle, PlannerKind::Random]
        );
        assert!(parse_planners("dexnet").unwrap_err().contains("cnnb-cl"));
        assert_eq!(parse_planners("all").unwrap().len(), 8);
    }
}
