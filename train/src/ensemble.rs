//! Ensembles: several trained runs scored as one model, each prediction the mean of theirs.
//!
//! The mean of several trainings' predictions is better than any one of them only where they
//! make different mistakes: three seeds of the `scenes-mix` recipe on one dataset do not
//! (`docs/experiments.md`, "An ensemble of three trainings"). An ensemble is a folder holding
//! [`ENSEMBLE_FILE`], which names its member runs (paths relative to the folder) and the
//! SHA-256 of each member's weights, so that a member trained again is refused rather than
//! silently mixed in. [`crate::Scorer::load`] reads such a folder wherever a run folder is
//! accepted (`suction-train evaluate`, `suction plan --model`, the picking benchmark and the
//! ranking study); `suction-train ensemble` writes one.
//!
//! The members must read the same patch (input layout, head) and must have been trained on
//! the same dataset (its manifest), so that "the objects the model saw" stays one set. The
//! first member's model card stands for the ensemble's (its config, its dataset).

use crate::TrainError;
use crate::card::{ModelCard, WEIGHTS_FILE};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// The file that makes a folder an ensemble.
pub const ENSEMBLE_FILE: &str = "ensemble.json";

/// `ensemble.json`: the member runs, in order.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EnsembleFile {
    /// What the file is, for a reader who opens it.
    pub about: String,
    /// The member runs.
    pub members: Vec<Member>,
}

/// One member run of an ensemble.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Member {
    /// The run folder, relative to the ensemble's folder (or absolute).
    pub run: String,
    /// SHA-256 of its `model.safetensors` when the ensemble was made.
    pub weights_sha256: String,
}

/// Whether `dir` is an ensemble (holds [`ENSEMBLE_FILE`]).
pub fn is_ensemble(dir: &Path) -> bool {
    dir.join(ENSEMBLE_FILE).is_file()
}

fn invalid(dir: &Path, why: impl Into<String>) -> TrainError {
    TrainError::Ensemble { dir: dir.into(), why: why.into() }
}

impl EnsembleFile {
    /// Reads `dir/ensemble.json`.
    pub fn read(dir: &Path) -> Result<Self, TrainError> {
        let path = dir.join(ENSEMBLE_FILE);
        let text = std::fs::read(&path).map_err(|e| TrainError::io(&path, e))?;
        let file: Self =
            serde_json::from_slice(&text).map_err(|source| TrainError::Json { path, source })?;
        if file.members.len() < 2 {
            return Err(invalid(dir, "an ensemble needs at least two members"));
        }
        Ok(file)
    }

    /// The member run folders, resolved against the ensemble's folder `dir`, each checked to
    /// be a finished run whose weights are the ones the ensemble was made with.
    pub fn member_dirs(&self, dir: &Path) -> Result<Vec<PathBuf>, TrainError> {
        self.members
            .iter()
            .map(|m| {
                let run = dir.join(&m.run);
                if is_ensemble(&run) {
                    return Err(invalid(dir, format!("member {}: an ensemble itself", m.run)));
                }
                let weights = run.join(WEIGHTS_FILE);
                let sha = suction_schema::sha256_file(&weights).map_err(|e| {
                    invalid(dir, format!("member {}: {}: {e}", m.run, weights.display()))
                })?;
                if sha != m.weights_sha256 {
                    return Err(invalid(
                        dir,
                        format!(
                            "member {}: its weights changed since the ensemble was made \
                             (trained again?); make the ensemble again with `suction-train \
                             ensemble`",
                            m.run
                        ),
                    ));
                }
                Ok(run)
            })
            .collect()
    }
}

/// Checks that `cards` (of the member runs `runs`, in order) may be averaged: regressors
/// reading the same patch, with the same head, trained on the same dataset.
pub fn check_members(dir: &Path, runs: &[PathBuf], cards: &[ModelCard]) -> Result<(), TrainError> {
    let first = &cards[0];
    for (run, card) in runs.iter().zip(cards) {
        let name = run.display();
        if !card.config.class_thresholds.is_empty() {
            return Err(invalid(dir, format!("member {name}: a classifier; members predict N")));
        }
        if card.input != first.input || card.config.recipe.input != first.config.recipe.input {
            return Err(invalid(dir, format!("member {name}: reads another input than the first")));
        }
        if card.normalization.head != first.normalization.head {
            return Err(invalid(dir, format!("member {name}: another head than the first")));
        }
        if card.dataset_manifest_sha256 != first.dataset_manifest_sha256 {
            return Err(invalid(
                dir,
                format!(
                    "member {name}: trained on another dataset ({}) than the first ({}); \
                     members must share one, so that the objects the ensemble saw are one set",
                    card.dataset, first.dataset
                ),
            ));
        }
    }
    Ok(())
}

/// Writes the ensemble of `runs` into `dir` (made if missing): checks that every run is a
/// finished, compatible run ([`check_members`]), then writes [`ENSEMBLE_FILE`] atomically.
/// Refuses a folder that holds a trained run.
pub fn create(dir: &Path, runs: &[PathBuf]) -> Result<EnsembleFile, TrainError> {
    if runs.len() < 2 {
        return Err(invalid(dir, "an ensemble needs at least two member runs"));
    }
    if dir.join("model.json").exists() {
        return Err(invalid(dir, "holds a trained run; choose another folder"));
    }
    if let Some(r) = runs.iter().find(|r| is_ensemble(r)) {
        return Err(invalid(dir, format!("{}: an ensemble itself; name its members", r.display())));
    }
    let cards = runs.iter().map(|r| ModelCard::read(r)).collect::<Result<Vec<_>, _>>()?;
    check_members(dir, runs, &cards)?;
    std::fs::create_dir_all(dir).map_err(|e| TrainError::io(dir, e))?;
    let abs_dir = std::fs::canonicalize(dir).map_err(|e| TrainError::io(dir, e))?;
    let members = runs
        .iter()
        .map(|r| {
            let weights = r.join(WEIGHTS_FILE);
            let weights_sha256 =
                suction_schema::sha256_file(&weights).map_err(|e| TrainError::io(&weights, e))?;
            let abs = std::fs::canonicalize(r).map_err(|e| TrainError::io(r, e))?;
            let rel = pathdiff::diff_paths(&abs, &abs_dir).unwrap_or(abs);
            Ok(Member { run: rel.display().to_string(), weights_sha256 })
        })
        .collect::<Result<Vec<_>, TrainError>>()?;
    let file = EnsembleFile {
        about: "An ensemble of trained runs (suction-train ensemble): every prediction is the \
                mean of the members' (each with its own calibration and trees)."
            .into(),
        members,
    };
    let path = dir.join(ENSEMBLE_FILE);
    let bytes = serde_json::to_vec_pretty(&file).expect("serializable");
    suction_schema::write_atomic(&path, &bytes).map_err(|e| TrainError::io(&path, e))?;
    Ok(file)
}
