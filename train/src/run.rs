//! The training job: epochs over the streamed shards, per-epoch metrics on the held-out
//! split, checkpoints that a killed run resumes from exactly, and the final model with its
//! model card.
//!
//! Run folder: `config.toml`, `metrics.jsonl` and `metrics.csv` (one line per epoch),
//! `checkpoint/` (weights, Adam state, epoch, normalisation), and at the end
//! `model.safetensors` with `model.json` (the model card).

use crate::TrainError;
use crate::adam::Adam;
use crate::config::{DeviceChoice, ModelConfig, TrainConfig, level};
use crate::data::{Examples, Normalization, ShardSet, read_split, train_batches};
use crate::metrics::{Metrics, evaluate, evaluate_levels};
use crate::model::{GraspNet, parameter_count};
use serde::{Deserialize, Serialize};
use std::io::Write;
use std::path::Path;
use std::time::Instant;
use tch::nn::{Module, VarStore};
use tch::{Device, Kind, Tensor};

/// The model card written beside the final model.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ModelCard {
    /// Architecture.
    pub model: ModelConfig,
    /// Trainable parameters.
    pub parameters: i64,
    /// Input and target normalisation.
    pub normalization: Normalization,
    /// The dataset folder trained on.
    pub dataset: String,
    /// SHA-256 of its `manifest.json`.
    pub dataset_manifest_sha256: String,
    /// The training config.
    pub config: TrainConfig,
    /// Epochs trained.
    pub epochs: u32,
    /// Metrics of the last epoch on the held-out split.
    pub metrics: Metrics,
    /// Input layout.
    pub input: String,
    /// Output meaning.
    pub output: String,
}

/// One epoch's log line.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct EpochLog {
    /// Epoch (1-based).
    pub epoch: u32,
    /// Learning rate used.
    pub lr: f64,
    /// Mean training loss (MSE on normalised targets).
    pub train_loss: f64,
    /// Training examples seen.
    pub examples: u64,
    /// Training throughput.
    pub examples_per_s: f64,
    /// Held-out metrics.
    #[serde(flatten)]
    pub metrics: Metrics,
}

#[derive(Debug, Serialize, Deserialize)]
struct CheckpointState {
    epoch: u32,
    adam_step: i64,
    normalization: Normalization,
}

/// The device a config asks for.
pub fn device(choice: DeviceChoice) -> Result<Device, TrainError> {
    match choice {
        DeviceChoice::Cpu => Ok(Device::Cpu),
        DeviceChoice::Auto => Ok(Device::cuda_if_available()),
        DeviceChoice::Cuda if tch::Cuda::is_available() => Ok(Device::Cuda(0)),
        DeviceChoice::Cuda => {
            Err(TrainError::Config("device = \"cuda\" but libtorch sees no GPU".into()))
        }
    }
}

/// Parameters in a fixed order (by name), so optimiser state lines up across runs.
fn named_parameters(vs: &VarStore) -> Vec<(String, Tensor)> {
    let mut v: Vec<_> = vs.variables().into_iter().collect();
    v.sort_by(|a, b| a.0.cmp(&b.0));
    v
}

/// Predicts qualities (N) for flattened raw patches; for a classifier, the arg-max level.
pub fn predict(net: &GraspNet, norm: &Normalization, patches: &[f32], device: Device) -> Vec<f32> {
    let n = patches.len() / suction_schema::PATCH_LEN;
    let mut out = Vec::with_capacity(n);
    tch::no_grad(|| {
        for chunk in patches.chunks(4096 * suction_schema::PATCH_LEN) {
            let mut x = chunk.to_vec();
            norm.patches(&mut x);
            let b = (x.len() / suction_schema::PATCH_LEN) as i64;
            let t = Tensor::from_slice(&x).reshape([b, 3, 11, 11]).to_device(device);
            let y = net.forward(&t);
            if net.outputs() == 1 {
                let y = Vec::<f32>::try_from(y.to_device(Device::Cpu).to_kind(Kind::Float))
                    .unwrap_or_default();
                out.extend(y.into_iter().map(|v| norm.quality(v)));
            } else {
                let y = y.argmax(1, false).to_device(Device::Cpu).to_kind(Kind::Float);
                out.extend(Vec::<f32>::try_from(y).unwrap_or_default());
            }
        }
    });
    out
}

/// Held-out metrics: against the quality, or against the level for a classifier.
fn score(
    net: &GraspNet,
    norm: &Normalization,
    eval: &Examples,
    cfg: &TrainConfig,
    device: Device,
) -> Metrics {
    let pred = predict(net, norm, &eval.patches, device);
    if cfg.class_thresholds.is_empty() {
        evaluate(&pred, &eval.quality, cfg.relative_error_floor)
    } else {
        let truth: Vec<f32> =
            eval.quality.iter().map(|&q| level(q, &cfg.class_thresholds) as f32).collect();
        evaluate_levels(&pred, &truth)
    }
}

fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), TrainError> {
    let tmp = path.with_extension("tmp");
    std::fs::write(&tmp, bytes).map_err(|e| TrainError::io(&tmp, e))?;
    std::fs::rename(&tmp, path).map_err(|e| TrainError::io(path, e))
}

/// How a training call runs.
#[derive(Debug, Clone, Copy, Default)]
pub struct TrainOptions {
    /// Continue from the run folder's last checkpoint.
    pub resume: bool,
    /// Stop (checkpointed, without the final model) after this epoch: a time-boxed run that a
    /// later `resume` continues, exactly as if it had never stopped.
    pub stop_after_epoch: Option<u32>,
    /// Show a progress bar per epoch on standard error when it is a terminal.
    pub progress: bool,
}

/// Trains `cfg` on the dataset in `data` into the run folder `out`. `log` receives one line
/// per epoch. Returns the model card, or `None` when stopped early by `stop_after_epoch`.
pub fn train(
    cfg: &TrainConfig,
    data: &Path,
    out: &Path,
    opts: TrainOptions,
    mut log: impl FnMut(&EpochLog),
) -> Result<Option<ModelCard>, TrainError> {
    let resume = opts.resume;
    cfg.validate().map_err(TrainError::Config)?;
    let shards = ShardSet::open(data)?;
    std::fs::create_dir_all(out).map_err(|e| TrainError::io(out, e))?;
    let cfg_text = toml::to_string(cfg).expect("serializable");
    let cfg_path = out.join("config.toml");
    let ckpt = out.join("checkpoint");
    match std::fs::read_to_string(&cfg_path) {
        Ok(old) if old != cfg_text => {
            return Err(TrainError::Config(format!(
                "{} holds a run with another config\nhint: choose another run folder",
                out.display()
            )));
        }
        Ok(_) if !resume && ckpt.exists() => {
            return Err(TrainError::Config(format!(
                "{} already holds a run\nhint: pass --resume to continue it, or choose another run folder",
                out.display()
            )));
        }
        _ => write_atomic(&cfg_path, cfg_text.as_bytes())?,
    }
    let device = device(cfg.device)?;
    if cfg.threads > 0 {
        tch::set_num_threads(cfg.threads);
    }

    let eval = read_split(&shards.files, "test", cfg.eval_examples)?;
    if eval.is_empty() {
        return Err(TrainError::Data(format!(
            "{}: the dataset has no test rows to evaluate on",
            data.display()
        )));
    }
    let state_path = ckpt.join("state.json");
    let resumed: Option<CheckpointState> = if resume && state_path.exists() {
        let text = std::fs::read(&state_path).map_err(|e| TrainError::io(&state_path, e))?;
        Some(
            serde_json::from_slice(&text)
                .map_err(|e| TrainError::Data(format!("{}: {e}", state_path.display())))?,
        )
    } else {
        None
    };
    let norm = match &resumed {
        Some(s) => s.normalization,
        None => Normalization::fit(&read_split(&shards.files, "train", 20_000)?),
    };

    let mut vs = VarStore::new(device);
    let net = {
        // libtorch's generator is global: seed and initialise under a lock so concurrent
        // runs in one process (tests, sweeps) cannot interleave their draws.
        static INIT: std::sync::Mutex<()> = std::sync::Mutex::new(());
        let _guard = INIT.lock().unwrap_or_else(|e| e.into_inner());
        tch::manual_seed(cfg.seed as i64);
        GraspNet::with_outputs(&vs.root(), &cfg.model, cfg.outputs())
    };
    let names: Vec<String> = named_parameters(&vs).into_iter().map(|(n, _)| n).collect();
    let mut adam = Adam::new(
        &named_parameters(&vs).into_iter().map(|(_, t)| t).collect::<Vec<_>>(),
        cfg.betas,
    );
    let mut start = 1;
    if let Some(s) = &resumed {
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
        adam.step = s.adam_step;
        start = s.epoch + 1;
    }

    let classifier = !cfg.class_thresholds.is_empty();
    let mut last = None;
    for epoch in start..=cfg.epochs {
        let lr = cfg.lr_at(epoch);
        let t0 = Instant::now();
        let rx = train_batches(
            shards.files.clone(),
            norm,
            cfg.class_thresholds.clone(),
            cfg.seed,
            epoch,
            cfg.batch_size,
            cfg.shuffle_buffer,
            cfg.examples_per_epoch,
        );
        let (mut loss_sum, mut batches, mut examples) = (0.0, 0u64, 0u64);
        let mut params: Vec<Tensor> = named_parameters(&vs).into_iter().map(|(_, t)| t).collect();
        let bar = progress_bar(opts.progress, cfg.examples_per_epoch, epoch, cfg.epochs);
        for batch in rx {
            let batch = batch?;
            let b = batch.y.len() as i64;
            let x = Tensor::from_slice(&batch.x).reshape([b, 3, 11, 11]).to_device(device);
            let y = Tensor::from_slice(&batch.y).to_device(device);
            for p in params.iter_mut() {
                p.zero_grad();
            }
            let loss = if classifier {
                net.forward(&x).cross_entropy_for_logits(&y.to_kind(Kind::Int64))
            } else {
                net.forward(&x).mse_loss(&y, tch::Reduction::Mean)
            };
            loss.backward();
            adam.step(&mut params, lr);
            loss_sum += loss.double_value(&[]);
            batches += 1;
            examples += b as u64;
            bar.set_position(examples);
        }
        bar.finish_and_clear();
        let secs = t0.elapsed().as_secs_f64();
        let metrics = score(&net, &norm, &eval, cfg, device);
        let entry = EpochLog {
            epoch,
            lr,
            train_loss: loss_sum / batches.max(1) as f64,
            examples,
            examples_per_s: examples as f64 / secs.max(1e-9),
            metrics: metrics.clone(),
        };
        append_logs(out, &entry)?;
        log(&entry);
        // Checkpoint: a complete folder renamed into place.
        let tmp = out.join("checkpoint.tmp");
        let _ = std::fs::remove_dir_all(&tmp);
        std::fs::create_dir_all(&tmp).map_err(|e| TrainError::io(&tmp, e))?;
        vs.save(tmp.join("weights.safetensors")).map_err(TrainError::Torch)?;
        let mut moments: Vec<(String, Tensor)> = Vec::new();
        for (i, n) in names.iter().enumerate() {
            moments.push((format!("m.{n}"), adam.m[i].shallow_clone()));
            moments.push((format!("v.{n}"), adam.v[i].shallow_clone()));
        }
        Tensor::write_safetensors(&moments, tmp.join("adam.safetensors"))
            .map_err(TrainError::Torch)?;
        let state = CheckpointState { epoch, adam_step: adam.step, normalization: norm };
        std::fs::write(
            tmp.join("state.json"),
            serde_json::to_vec_pretty(&state).expect("serializable"),
        )
        .map_err(|e| TrainError::io(&tmp, e))?;
        let _ = std::fs::remove_dir_all(&ckpt);
        std::fs::rename(&tmp, &ckpt).map_err(|e| TrainError::io(&ckpt, e))?;
        last = Some(metrics);
        if opts.stop_after_epoch == Some(epoch) && epoch < cfg.epochs {
            return Ok(None);
        }
    }
    let metrics = match last {
        Some(m) => m,
        None => score(&net, &norm, &eval, cfg, device),
    };
    vs.save(out.join("model.safetensors")).map_err(TrainError::Torch)?;
    let card = ModelCard {
        model: cfg.model,
        parameters: parameter_count(&vs),
        normalization: norm,
        dataset: data.display().to_string(),
        dataset_manifest_sha256: shards.manifest_sha256,
        config: cfg.clone(),
        epochs: cfg.epochs,
        metrics,
        input: "patch: [batch, 3, 11, 11] float32, channels x, y, z in mm relative to the grasp centre (schema column `patch`), normalised per channel with `normalization`".into(),
        output: "predicted quality in N (lower is better), after undoing the target normalisation".into(),
    };
    write_atomic(
        &out.join("model.json"),
        &serde_json::to_vec_pretty(&card).expect("serializable"),
    )?;
    Ok(Some(card))
}

fn progress_bar(on: bool, len: u64, epoch: u32, epochs: u32) -> indicatif::ProgressBar {
    use std::io::IsTerminal;
    if !on || !std::io::stderr().is_terminal() {
        return indicatif::ProgressBar::hidden();
    }
    let bar = if len > 0 {
        indicatif::ProgressBar::new(len)
    } else {
        indicatif::ProgressBar::no_length()
    };
    let style = indicatif::ProgressStyle::with_template(
        "epoch {msg} [{elapsed_precise}] {bar:40} {pos} examples ({per_sec}, ETA {eta})",
    )
    .expect("valid template");
    bar.set_style(style);
    bar.set_message(format!("{epoch}/{epochs}"));
    bar
}

fn append_logs(out: &Path, e: &EpochLog) -> Result<(), TrainError> {
    let open = |name: &str| {
        let p = out.join(name);
        std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(&p)
            .map_err(|e| TrainError::io(&p, e))
    };
    let mut j = open("metrics.jsonl")?;
    writeln!(j, "{}", serde_json::to_string(e).expect("serializable"))
        .map_err(|err| TrainError::io(out, err))?;
    let csv_path = out.join("metrics.csv");
    let new = !csv_path.exists();
    let mut c = open("metrics.csv")?;
    if new {
        writeln!(c, "epoch,lr,train_loss,examples,examples_per_s,mse,abs_error,rel_error,spearman,top10_precision,mse_of_mean")
            .map_err(|err| TrainError::io(out, err))?;
    }
    let m = &e.metrics;
    writeln!(
        c,
        "{},{},{},{},{:.1},{},{},{},{},{},{}",
        e.epoch,
        e.lr,
        e.train_loss,
        e.examples,
        e.examples_per_s,
        m.mse,
        m.abs_error,
        m.rel_error,
        m.spearman,
        m.top10_precision,
        m.mse_of_mean
    )
    .map_err(|err| TrainError::io(out, err))
}
