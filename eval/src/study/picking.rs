//! The picking study: every planner at every clutter level on the same seeded scenes, plan →
//! execute on the true scene until each scene is clear, then the report with its bar chart.

use super::{Scenes, absolute, load_model};
use crate::EvalError;
use std::path::{Path, PathBuf};
use suction_picking::{Bench, PlannerKind, ShapeCache};
use suction_train::config::DeviceChoice;

/// A new picking benchmark: its scenes, planners and model.
#[derive(Debug, Clone)]
pub struct NewPicking {
    /// The scenes.
    pub scenes: Scenes,
    /// The planners.
    pub planners: Vec<PlannerKind>,
    /// Whether `planners` is the whole list (`--planners all`): then, without a model, the CNN
    /// planners are left out instead of refused.
    pub all_planners: bool,
    /// The trained model's run folder, for the CNN planners.
    pub model: Option<PathBuf>,
    /// Episode settings (execution model, planner, camera) instead of the defaults.
    pub episode: Option<suction_picking::EpisodeConfig>,
}

/// What a call of [`run`] does with the folder's benchmark.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Work {
    /// Every cell that is not finished, then the report.
    All,
    /// Only this cell (level × planner): what a Slurm array task runs.
    Cell(usize),
    /// Only the report.
    ReportOnly,
}

/// Creates the benchmark folder `out` for `new`, or opens the one there (`new` is `None`, or
/// extends it: more levels, planners or episodes).
pub fn bench(
    out: &Path,
    new: Option<&NewPicking>,
    log: &mut dyn FnMut(&str),
) -> Result<Bench, EvalError> {
    let Some(new) = new else {
        return Bench::open(out)
            .map_err(|e| EvalError::NoBench { dir: out.into(), source: Box::new(e) });
    };
    let mut planners = new.planners.clone();
    if new.model.is_none() && planners.iter().any(|p| p.needs_model()) {
        if !new.all_planners {
            return Err(EvalError::Usage(
                "the CNN planners need a trained model: pass --model RUN (make train writes runs/default)".into(),
            ));
        }
        log(
            "no --model: leaving the CNN planners (cnn-no-feedback, cnnb-cl, cnnb-cl-surest, cnnb-cl-checked, cnnb-cl-load) out",
        );
        planners.retain(|p| !p.needs_model());
    }
    let mut cfg = new.scenes.config(planners)?;
    if let Some(e) = &new.episode {
        cfg.episode = e.clone();
    }
    cfg.model = match &new.model {
        Some(m) if !m.exists() => {
            return Err(EvalError::Usage(format!("--model {}: no such run folder", m.display())));
        }
        Some(m) => Some(absolute(m).display().to_string()),
        None => None,
    };
    Ok(Bench::create(out, cfg)?)
}

/// Runs `work` on `bench` with the model on `device`, logging each cell. Returns the report's
/// path, or `None` after a single cell.
pub fn run(
    bench: &Bench,
    work: Work,
    device: DeviceChoice,
    log: &mut dyn FnMut(&str),
) -> Result<Option<PathBuf>, EvalError> {
    let cells = bench.cells();
    // A Slurm task of a baseline's cell needs no model (nor torch's start-up).
    let needs_model = match work {
        Work::Cell(c) => cells.get(c).is_some_and(|(_, p)| p.needs_model()),
        _ => bench.config.planners.iter().any(|p| p.needs_model()),
    };
    let mut model = match &bench.config.model {
        Some(run) if needs_model => {
            let dev = suction_train::infer::device(device)?;
            Some(load_model(Path::new(run), dev, suction_train::Scorer::load)?)
        }
        _ => None,
    };
    if work != Work::ReportOnly {
        let mut shapes = ShapeCache::default();
        let which: Vec<usize> = match work {
            Work::Cell(c) => vec![c],
            _ => (0..cells.len()).collect(),
        };
        for i in which {
            if let Some((l, p)) = cells.get(i) {
                log(&format!("[cell {i}/{}] level {l}, {}", cells.len(), p.name()));
            }
            let scorer = model.as_mut().map(|m| m as &mut dyn suction_plan::score::Scorer);
            bench.run_cell(i, scorer, &mut shapes, &mut |line| log(line))?;
        }
        if let Work::Cell(_) = work {
            return Ok(None);
        }
    }
    let trained = match model.as_ref().map(super::trained_meshes) {
        Some(Ok(t)) => Some(t),
        Some(Err(why)) => {
            log(&why);
            None
        }
        None => None,
    };
    let note = super::note::model_note(&bench.config, model.as_ref(), trained.as_ref());
    let summary = bench.summary(trained.as_ref());
    crate::picking::write_chart(&bench.dir.join("success.png"), &summary)?;
    let (path, _) = bench.write_report(Some("success.png"), Some(&note), trained.as_ref())?;
    Ok(Some(path))
}
