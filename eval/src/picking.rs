//! `suction-eval picking`: the simulated random-picking benchmark ([`suction_picking`]) with
//! the trained model as the CNN planners' scorer, its bar chart, and its Slurm array.

use crate::EvalError;
use crate::plot::{BarPanel, grouped_bars};
use std::path::Path;
use suction_batch::{SlurmJob, follow_up_script, job_array_script, quote};
use suction_picking::PlannerKind;
use suction_picking::report::Cell;

/// A `--levels` or `--planners` value that names nothing the benchmark has.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum SelectionError {
    /// A part of `--levels` that is not a number or a range.
    #[error("{0:?}: not a level")]
    NotALevel(String),
    /// A level outside 1–6, or a range from high to low.
    #[error("{0:?}: levels are 1–6")]
    LevelRange(String),
    /// `--levels` with nothing in it.
    #[error("no levels given")]
    NoLevels,
    /// A planner name the benchmark does not know.
    #[error("unknown planner {0:?}; planners are {names}", names = planner_names())]
    UnknownPlanner(String),
}

fn planner_names() -> String {
    PlannerKind::ALL.iter().map(|p| p.name()).collect::<Vec<_>>().join(", ")
}

/// Parses `1-6`, `3`, or `1,3,6` into levels.
pub fn parse_levels(s: &str) -> Result<Vec<u8>, SelectionError> {
    let mut out = Vec::new();
    for part in s.split(',').map(str::trim).filter(|p| !p.is_empty()) {
        let (lo, hi) = match part.split_once('-') {
            Some((a, b)) => (a.trim(), b.trim()),
            None => (part, part),
        };
        let (lo, hi): (u8, u8) = (
            lo.parse().map_err(|_| SelectionError::NotALevel(part.into()))?,
            hi.parse().map_err(|_| SelectionError::NotALevel(part.into()))?,
        );
        if !(1..=6).contains(&lo) || !(1..=6).contains(&hi) || lo > hi {
            return Err(SelectionError::LevelRange(part.into()));
        }
        out.extend(lo..=hi);
    }
    out.sort();
    out.dedup();
    if out.is_empty() {
        return Err(SelectionError::NoLevels);
    }
    Ok(out)
}

/// Parses a comma list of planner names (`all` for every one).
pub fn parse_planners(s: &str) -> Result<Vec<PlannerKind>, SelectionError> {
    if s.trim() == "all" {
        return Ok(PlannerKind::ALL.to_vec());
    }
    let mut out = Vec::new();
    for name in s.split(',').map(str::trim).filter(|p| !p.is_empty()) {
        out.push(
            PlannerKind::parse(name).ok_or_else(|| SelectionError::UnknownPlanner(name.into()))?,
        );
    }
    Ok(out)
}

/// Writes the benchmark's Slurm array (one task per cell, run by the `suction-eval` binary
/// `exe` on `device`) and the report job that follows it into `<bench>/slurm/`, and submits
/// both with `submit`. Every cell may run at once; each takes 2 CPUs.
pub fn slurm_chain(
    bench: &suction_picking::Bench,
    exe: &Path,
    device: &str,
    time: String,
    extra: Vec<String>,
    submit: bool,
) -> Result<suction_batch::Chain, EvalError> {
    let out = std::fs::canonicalize(&bench.dir).map_err(|e| EvalError::io(&bench.dir, e))?;
    let cells = bench.cells().len() as u64;
    let job = SlurmJob {
        name: "suction-picking".into(),
        tasks: cells,
        parallel: cells,
        cpus_per_task: 2,
        time,
        extra,
    };
    let dir = out.join("slurm");
    let task = format!(
        "exec {} picking --out {} --cell \"$SLURM_ARRAY_TASK_ID\" --device {device}",
        quote(exe),
        quote(&out),
    );
    let lines = [format!("exec {} picking --out {} --report-only", quote(exe), quote(&out))];
    Ok(suction_batch::write_chain(
        &dir,
        ("cells.sbatch", &job_array_script(&job, &dir, &task)),
        ("report.sbatch", &follow_up_script(&job, "report", &dir, &lines)),
        submit,
    )?)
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
        assert_eq!(parse_levels("0-2").unwrap_err(), SelectionError::LevelRange("0-2".into()));
        assert_eq!(parse_levels("x").unwrap_err(), SelectionError::NotALevel("x".into()));
        assert_eq!(parse_levels(" , ").unwrap_err(), SelectionError::NoLevels);
        assert_eq!(
            parse_planners("oracle,random").unwrap(),
            vec![PlannerKind::Oracle, PlannerKind::Random]
        );
        assert!(parse_planners("dexnet").unwrap_err().to_string().contains("cnnb-cl"));
        assert_eq!(parse_planners("all").unwrap().len(), PlannerKind::ALL.len());
        assert_eq!(parse_planners("cnnb-cl-checked").unwrap(), vec![PlannerKind::CnnbClChecked]);
        assert_eq!(parse_planners("cnnb-cl-load").unwrap(), vec![PlannerKind::CnnbClLoad]);
    }
}
