//! The checkpoint of a run: everything a killed run needs to continue exactly (weights, the
//! best weights so far, Adam's moments and step, the epoch, the normalisation and the
//! validation losses), written as a complete folder and renamed into place.

use crate::TrainError;
use crate::adam::Adam;
use crate::data::Normalization;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use tch::nn::VarStore;
use tch::{Device, Tensor};

/// The run folder's copy of the training config it was made with.
pub const CONFIG_FILE: &str = "config.toml";

/// The checkpoint's bookkeeping (`checkpoint/state.json`); the tensors sit beside it.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub(crate) struct CheckpointState {
    pub epoch: u32,
    pub adam_step: i64,
    pub normalization: Normalization,
    #[serde(default)]
    pub validation_losses: Vec<f64>,
    #[serde(default)]
    pub best_epoch: u32,
    #[serde(default)]
    pub stopped_early: bool,
}

/// The checkpoint folder of the run folder `run`.
pub(crate) fn folder(run: &Path) -> PathBuf {
    run.join("checkpoint")
}

/// The last finished epoch of an interrupted run in `run`, if it has a readable checkpoint.
pub fn checkpoint_epoch(run: &Path) -> Option<u32> {
    let text = std::fs::read(folder(run).join("state.json")).ok()?;
    serde_json::from_slice::<CheckpointState>(&text).ok().map(|s| s.epoch)
}

/// Parameters in a fixed order (by name), so optimiser state lines up across runs.
pub(crate) fn named_parameters(vs: &VarStore) -> Vec<(String, Tensor)> {
    let mut v: Vec<_> = vs.variables().into_iter().collect();
    v.sort_by(|a, b| a.0.cmp(&b.0));
    v
}

/// The state of the checkpoint in `run`, if it has one.
pub(crate) fn read_state(run: &Path) -> Result<Option<CheckpointState>, TrainError> {
    let path = folder(run).join("state.json");
    if !path.exists() {
        return Ok(None);
    }
    let text = std::fs::read(&path).map_err(|e| TrainError::io(&path, e))?;
    serde_json::from_slice(&text).map(Some).map_err(|source| TrainError::Json { path, source })
}

/// Loads the checkpoint's last weights into `vs` and its moments into `adam` (parameters named
/// `names`, in [`named_parameters`]' order).
pub(crate) fn restore(
    run: &Path,
    state: &CheckpointState,
    vs: &mut VarStore,
    adam: &mut Adam,
    names: &[String],
    device: Device,
) -> Result<(), TrainError> {
    let ckpt = folder(run);
    vs.load(ckpt.join("weights.safetensors")).map_err(TrainError::Torch)?;
    let moments =
        Tensor::read_safetensors(ckpt.join("adam.safetensors")).map_err(TrainError::Torch)?;
    for (i, n) in names.iter().enumerate() {
        for (key, t) in &moments {
            if key == &format!("m.{n}") {
                adam.m[i] = t.to_device(device);
            } else if key == &format!("v.{n}") {
                adam.v[i] = t.to_device(device);
            }
        }
    }
    adam.step = state.adam_step;
    Ok(())
}

/// Writes the checkpoint of the epoch `state` describes: the weights of `vs`, as the best
/// ones too when `best` (else the previous checkpoint's best are kept), and Adam's moments.
pub(crate) fn save(
    run: &Path,
    state: &CheckpointState,
    best: bool,
    vs: &VarStore,
    adam: &Adam,
    names: &[String],
) -> Result<(), TrainError> {
    let ckpt = folder(run);
    let tmp = run.join("checkpoint.tmp");
    let _ = std::fs::remove_dir_all(&tmp);
    std::fs::create_dir_all(&tmp).map_err(|e| TrainError::io(&tmp, e))?;
    vs.save(tmp.join("weights.safetensors")).map_err(TrainError::Torch)?;
    if best {
        vs.save(tmp.join("best.safetensors")).map_err(TrainError::Torch)?;
    } else {
        let old = ckpt.join("best.safetensors");
        std::fs::copy(&old, tmp.join("best.safetensors")).map_err(|e| TrainError::io(&old, e))?;
    }
    let mut moments: Vec<(String, Tensor)> = Vec::new();
    for (i, n) in names.iter().enumerate() {
        moments.push((format!("m.{n}"), adam.m[i].shallow_clone()));
        moments.push((format!("v.{n}"), adam.v[i].shallow_clone()));
    }
    Tensor::write_safetensors(&moments, tmp.join("adam.safetensors")).map_err(TrainError::Torch)?;
    std::fs::write(tmp.join("state.json"), serde_json::to_vec_pretty(state).expect("serializable"))
        .map_err(|e| TrainError::io(&tmp, e))?;
    let _ = std::fs::remove_dir_all(&ckpt);
    std::fs::rename(&tmp, &ckpt).map_err(|e| TrainError::io(&ckpt, e))
}

/// Loads the best weights of the checkpoint into `vs`.
pub(crate) fn load_best(run: &Path, vs: &mut VarStore) -> Result<(), TrainError> {
    vs.load(folder(run).join("best.safetensors")).map_err(TrainError::Torch)
}
