//! The training job: epochs over the streamed shards, per-epoch metrics on the held-out
//! split, checkpoints that a killed run resumes from exactly, and the final model with its
//! model card.
//!
//! Run folder: `config.toml`, `metrics.jsonl` and `metrics.csv` (one line per epoch),
//! `checkpoint/` (weights, Adam state, epoch, normalisation), and at the end
//! `model.safetensors` with `model.json` (the model card). The records' formats are in
//! [`crate::card`]; the device and the predictions on raw patches in [`crate::infer`].

use crate::TrainError;
use crate::adam::{Adam, clip_grad_norm};
use crate::baselines::{baseline_scores, run_baselines, scores_of};
use crate::calibration::Calibration;
use crate::card::{EpochLog, ModelCard, append_logs, convergence};
use crate::config::{Head, RANK_POOL_BELOW, RANK_POOL_ROWS, TrainConfig, level};
use crate::data::{
    Batch, Examples, Normalization, Rows, ShardSet, Stream, read_meshes, read_rows, train_batches,
};
use crate::evaluation::{ScoredRow, by_object};
use crate::infer::{
    SCORE_CHUNK, device, predict_views, predictions, raw_outputs, seal_probabilities,
};
use crate::metrics::{EvalOptions, Metrics, evaluate, evaluate_levels, sure_pick};
use crate::model::{GraspNet, parameter_count};
use crate::parallel::{DataParallel, IntraOpThreads, auto_workers, threads_per_worker};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use std::path::Path;
use std::time::Instant;
use suction_schema::PATCH_LEN;
use tch::nn::VarStore;
use tch::{Device, Kind, Tensor};

#[derive(Debug, Serialize, Deserialize)]
struct CheckpointState {
    epoch: u32,
    adam_step: i64,
    normalization: Normalization,
    #[serde(default)]
    validation_losses: Vec<f64>,
    #[serde(default)]
    best_epoch: u32,
    #[serde(default)]
    stopped_early: bool,
}

/// The run folder's copy of the training config it was made with.
pub const CONFIG_FILE: &str = "config.toml";

/// The last finished epoch of an interrupted run in `run`, if it has a readable checkpoint.
pub fn checkpoint_epoch(run: &Path) -> Option<u32> {
    let text = std::fs::read(run.join("checkpoint").join("state.json")).ok()?;
    serde_json::from_slice::<CheckpointState>(&text).ok().map(|s| s.epoch)
}

/// Parameters in a fixed order (by name), so optimiser state lines up across runs.
fn named_parameters(vs: &VarStore) -> Vec<(String, Tensor)> {
    let mut v: Vec<_> = vs.variables().into_iter().collect();
    v.sort_by(|a, b| a.0.cmp(&b.0));
    v
}

/// An epoch's predictions on the test and validation rows (and the test rows' seal
/// probabilities), kept so that the final report need not score the kept weights again.
struct EpochPredictions {
    epoch: u32,
    test: Vec<f32>,
    test_seal: Option<Vec<f32>>,
    val: Vec<f32>,
}

/// Weight of the seal logit's L2 penalty (see [`loss_of_outputs`]).
const LOGIT_PENALTY: f64 = 1e-4;

/// The per-row terms of the training loss ([`loss_of_outputs`]): the head and the weights
/// the recipe gives the seal head's terms.
struct RowLoss {
    head: Head,
    seal_weight: f64,
    combined_weight: f64,
    norm: Normalization,
}

impl RowLoss {
    fn for_recipe(r: &crate::config::Recipe, norm: Normalization) -> Self {
        Self { head: r.head, seal_weight: r.seal_weight, combined_weight: r.combined_weight, norm }
    }

    /// The combined term (unweighted): the mean squared error of `ln(1 + q̂)` for the seal
    /// head's outputs `out` (`[rows, 2]`) against the rows' labels, rebuilt from their
    /// targets `y` and sealed shares `s`.
    fn combined(&self, out: &Tensor, y: &Tensor, s: &Tensor) -> Tensor {
        let pred = self.norm.combine_tensor(&out.select(1, 0).sigmoid(), &out.select(1, 1));
        let truth = self.norm.combine_tensor(s, y);
        (pred.log1p() - truth.log1p()).square().mean(Kind::Float)
    }
}

/// The training loss of a batch (mean): MSE of the quality head; for the seal head, BCE of
/// the seal logit on `sealed_fraction` (times the recipe's `seal_weight`) plus the quality
/// head's MSE weighted by it, plus the recipe's combined term (`combined_weight`) and its
/// ranking term ([`RankTerm`]) when it has them; cross entropy for a classifier. `all`
/// holds the network's outputs for a batch.
///
/// The last `extra` rows of `all`, `y`, `s` (the ranking pool's, [`RankPool`]) enter the
/// ranking term only.
fn loss_of_outputs(
    all: &Tensor,
    classifier: bool,
    terms: &RowLoss,
    rank: Option<&RankTerm>,
    y: &Tensor,
    s: &Tensor,
    extra: i64,
) -> Tensor {
    let rows = all.size()[0] - extra;
    let (out, y_all, s_all) = (all.narrow(0, 0, rows), y, s);
    let (y, s) = (&y.narrow(0, 0, rows), &s.narrow(0, 0, rows));
    if classifier {
        return out.cross_entropy_for_logits(&y.to_kind(Kind::Int64));
    }
    match terms.head {
        Head::Quality => out.mse_loss(y, tch::Reduction::Mean),
        Head::SealQuality => {
            let logit = out.select(1, 0);
            let q = out.select(1, 1);
            let bce = logit.binary_cross_entropy_with_logits::<Tensor>(
                s,
                None,
                None,
                tch::Reduction::Mean,
            );
            let w = s.sum(Kind::Float).clamp_min(1.0);
            let mse = ((&q - y).square() * s).sum(Kind::Float) / w;
            // Half the rows never seal (s = 0), so BCE alone drives their logits towards −∞:
            // past about −87 the gradients are denormal floats, which the CPU computes many
            // times slower (throughput fell from 2,500 to 1,100 examples/s over a run). A small
            // penalty holds the logits near ±7 (p̂ ≈ 1e-3: under 0.05 N of prediction error).
            let penalty = logit.square().mean(Kind::Float) * LOGIT_PENALTY;
            let mut total = bce * terms.seal_weight + mse + penalty;
            if terms.combined_weight > 0.0 {
                total += terms.combined(&out, y, s) * terms.combined_weight;
            }
            match rank {
                Some(r) => total + r.loss(all, y_all, s_all) * r.weight,
                None => total,
            }
        }
    }
}

/// A pairwise ranking term (RankNet) on the seal head's combined prediction, over the pairs
/// of a batch whose better row is a good grasp.
///
/// A planner executes the best of ~2,000 candidates, so only the order at the good end
/// matters; the per-row losses spend most of their effort elsewhere (the seal, the many
/// mediocre rows). For rows `i`, `j` with true qualities `q_i < q_j`, `ln(1 + q_j) − ln(1 +
/// q_i) ≥ MARGIN` and `q_i < below` (N, the recipe's `rank_below`), the term is
/// `softplus((ẑ_i − ẑ_j) / TAU)` with `ẑ = ln(1 + q̂)`: small when the model orders the pair
/// correctly by a clear gap. Averaged over those pairs, times the recipe's `rank_weight`.
struct RankTerm {
    weight: f64,
    below: f64,
    through_seal: bool,
    norm: Normalization,
}

impl RankTerm {
    /// Pairs whose log qualities differ by less than this are not ranked (label ties).
    const MARGIN: f64 = 0.05;
    /// Temperature of the pairwise logistic loss, in `ln(1 + q)` units.
    const TAU: f64 = 0.1;

    fn for_recipe(cfg: &TrainConfig, norm: Normalization) -> Option<Self> {
        let r = cfg.recipe;
        (r.rank_weight > 0.0 && r.head == Head::SealQuality && cfg.class_thresholds.is_empty())
            .then_some(Self {
                weight: r.rank_weight,
                below: r.rank_below,
                through_seal: r.rank_through_seal,
                norm,
            })
    }

    fn loss(&self, out: &Tensor, y: &Tensor, s: &Tensor) -> Tensor {
        // By default the seal probability enters the order but takes no gradient from it:
        // ranked through the seal head too, the term made the seal overconfident on the good
        // end (33 partly sealing rows among 500 predicted top-10 rows, against 6 without the
        // term, and picks that leak: regret@1 of 13 and 22 N in 2 of 50 groups).
        let p = out.select(1, 0).sigmoid();
        let p = if self.through_seal { p } else { p.detach() };
        let pred = self.norm.combine_tensor(&p, &out.select(1, 1));
        let truth = self.norm.combine_tensor(s, y);
        let (z, t) = (pred.log1p(), truth.log1p());
        // [i, j]: row i should rank ahead of row j.
        let gap = t.unsqueeze(0) - t.unsqueeze(1);
        let good = truth.lt(self.below).unsqueeze(1);
        let mask = gap.ge(Self::MARGIN).logical_and(&good).to_kind(Kind::Float);
        let pair = ((z.unsqueeze(1) - z.unsqueeze(0)) / Self::TAU).softplus();
        (pair * &mask).sum(Kind::Float) / mask.sum(Kind::Float).clamp_min(1.0)
    }
}

/// The ranking pool ([`crate::config::Recipe::rank_pool`]): a ring of the epoch's most
/// recent training rows whose true quality is below [`RANK_POOL_BELOW`], from which every
/// batch draws extra rows for the ranking term.
///
/// It starts empty each epoch and draws from its own stream of the training seed, so an
/// epoch's batches depend only on (seed, epoch) and a run resumed from a checkpoint (taken
/// between epochs) continues exactly.
struct RankPool {
    rows: usize,
    x: Vec<f32>,
    y: Vec<f32>,
    s: Vec<f32>,
    next: usize,
    rng: ChaCha8Rng,
}

impl RankPool {
    fn new(rows: usize, seed: u64, epoch: u32) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        // The batch stream uses stream `epoch`; this one lies beyond every epoch's.
        rng.set_stream((1 << 32) | u64::from(epoch));
        Self { rows, x: Vec::new(), y: Vec::new(), s: Vec::new(), next: 0, rng }
    }

    /// Keeps the good rows among the first `rows` of the batch (its own, not the pool's),
    /// replacing the oldest once the pool is full.
    fn offer(&mut self, batch: &Batch, rows: usize, norm: &Normalization) {
        if self.rows == 0 {
            return;
        }
        for i in 0..rows {
            let s = batch.s[i];
            if f64::from(norm.combine(s, batch.y[i])) >= RANK_POOL_BELOW {
                continue;
            }
            let patch = &batch.x[i * PATCH_LEN..(i + 1) * PATCH_LEN];
            if self.y.len() < RANK_POOL_ROWS {
                self.x.extend_from_slice(patch);
                self.y.push(batch.y[i]);
                self.s.push(s);
            } else {
                let k = self.next;
                self.x[k * PATCH_LEN..(k + 1) * PATCH_LEN].copy_from_slice(patch);
                self.y[k] = batch.y[i];
                self.s[k] = s;
                self.next = (k + 1) % RANK_POOL_ROWS;
            }
        }
    }

    /// Appends `rows` pool rows, drawn with replacement, to `batch`; nothing until the pool
    /// holds at least that many. Returns the number appended.
    fn extend(&mut self, batch: &mut Batch) -> usize {
        if self.rows == 0 || self.y.len() < self.rows {
            return 0;
        }
        for _ in 0..self.rows {
            let k = self.rng.random_range(0..self.y.len());
            batch.x.extend_from_slice(&self.x[k * PATCH_LEN..(k + 1) * PATCH_LEN]);
            batch.y.push(self.y[k]);
            batch.s.push(self.s[k]);
        }
        self.rows
    }
}

/// The training targets of in-memory rows, for the validation loss.
struct Targets {
    y: Vec<f32>,
    s: Vec<f32>,
}

fn targets(ex: &Examples, norm: &Normalization, cfg: &TrainConfig) -> Targets {
    let y = (0..ex.len())
        .map(|i| {
            if cfg.class_thresholds.is_empty() {
                norm.target(ex.quality[i], ex.sealed_fraction[i])
            } else {
                level(ex.quality[i], &cfg.class_thresholds) as f32
            }
        })
        .collect();
    Targets { y, s: ex.sealed_fraction.clone() }
}

/// The mean per-row training loss of the network's raw outputs `out` ([`raw_outputs`]) for
/// rows with targets `t` (without the pairwise ranking term, which depends on how rows are
/// batched). It takes the outputs, not the rows, so that one forward pass over the
/// validation split serves both its loss and its metrics.
fn mean_loss(net: &GraspNet, terms: &RowLoss, out: &[f32], t: &Targets, device: Device) -> f64 {
    // Per chunk of scored rows, so the sum matches a chunked forward pass's loss.
    const B: usize = SCORE_CHUNK;
    let k = net.outputs();
    let (mut sum, mut n) = (0.0, 0usize);
    tch::no_grad(|| {
        for (c, o) in out.chunks(B * k as usize).enumerate() {
            let b = o.len() / k as usize;
            let range = c * B..c * B + b;
            let ot = Tensor::from_slice(o).reshape([b as i64, k]).to_device(device);
            let yt = Tensor::from_slice(&t.y[range.clone()]).to_device(device);
            let st = Tensor::from_slice(&t.s[range]).to_device(device);
            let l = loss_of_outputs(&ot, net.is_classifier(), terms, None, &yt, &st, 0);
            sum += l.double_value(&[]) * b as f64;
            n += b;
        }
    });
    sum / n.max(1) as f64
}

/// The metrics of predictions `pred` for the rows `ex` of a model trained with `cfg`: against
/// the quality for a regressor, against the quality level (the config's thresholds) for a
/// classifier. Training's held-out report and the sweep both score through this, so a
/// member's table and its model card agree.
pub fn held_out_metrics(pred: &[f32], ex: &Examples, cfg: &TrainConfig, f_n: f32) -> Metrics {
    if cfg.class_thresholds.is_empty() {
        evaluate(pred, &ex.truth(), &eval_options(cfg, f_n))
    } else {
        let truth: Vec<f32> =
            ex.quality.iter().map(|&q| level(q, &cfg.class_thresholds) as f32).collect();
        evaluate_levels(pred, &truth, &ex.sealed_fraction)
    }
}

/// The metric options of a config.
pub fn eval_options(cfg: &TrainConfig, f_n: f32) -> EvalOptions {
    EvalOptions { rel_floor: cfg.relative_error_floor, f_n, ..EvalOptions::default() }
}

fn write_file(path: &Path, bytes: &[u8]) -> Result<(), TrainError> {
    suction_schema::write_atomic(path, bytes).map_err(|e| TrainError::io(path, e))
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
///
/// The model kept is the epoch with the best validation loss (the validation split is carved
/// from the training rows, never the test split); the test split is only reported.
pub fn train(
    cfg: &TrainConfig,
    data: &Path,
    out: &Path,
    opts: TrainOptions,
    mut log: impl FnMut(&EpochLog),
) -> Result<Option<ModelCard>, TrainError> {
    let resume = opts.resume;
    cfg.validate()?;
    let shards = ShardSet::open(data)?;
    std::fs::create_dir_all(out).map_err(|e| TrainError::io(out, e))?;
    let cfg_text = toml::to_string(cfg).expect("serializable");
    let cfg_path = out.join(CONFIG_FILE);
    let ckpt = out.join("checkpoint");
    match std::fs::read_to_string(&cfg_path) {
        Ok(old) if old != cfg_text => {
            return Err(TrainError::OtherRun { dir: out.into() });
        }
        Ok(_) if !resume && ckpt.exists() => {
            return Err(TrainError::RunExists { dir: out.into() });
        }
        _ => write_file(&cfg_path, cfg_text.as_bytes())?,
    }
    let device = device(cfg.device)?;
    if cfg.threads > 0 {
        crate::parallel::set_intra_op_threads(cfg.threads);
    }
    let f_n = shards.metric.normal_force() as f32;
    let recipe = cfg.recipe;
    let eval = read_rows(&shards.files, Rows::Test, cfg.eval_examples)?;
    if eval.is_empty() {
        return Err(TrainError::NoRows {
            data: data.into(),
            what: "the dataset has no test rows to evaluate on",
        });
    }
    let val = if recipe.validation_fraction > 0.0 {
        read_rows(
            &shards.files,
            Rows::Validation { fraction: recipe.validation_fraction },
            cfg.eval_examples,
        )?
    } else {
        Examples::default()
    };
    let state_path = ckpt.join("state.json");
    let resumed: Option<CheckpointState> = if resume && state_path.exists() {
        let text = std::fs::read(&state_path).map_err(|e| TrainError::io(&state_path, e))?;
        Some(
            serde_json::from_slice(&text)
                .map_err(|source| TrainError::Json { path: state_path.clone(), source })?,
        )
    } else {
        None
    };
    let train_rows = Rows::Train { validation_fraction: recipe.validation_fraction };
    let norm = match &resumed {
        Some(s) => s.normalization,
        None => Normalization::fit(&read_rows(&shards.files, train_rows, 20_000)?, &recipe, f_n),
    };
    let val_targets = targets(&val, &norm, cfg);
    let rank = RankTerm::for_recipe(cfg, norm);
    let row_loss = RowLoss::for_recipe(&recipe, norm);

    let mut vs = VarStore::new(device);
    let threads = tch::get_num_threads();
    let workers = match cfg.workers {
        0 => auto_workers(device, threads, cfg.batch_size + recipe.rank_pool),
        n => n,
    };
    let (net, names, mut parallel) = {
        // libtorch's generator is global: seed and initialise under a lock so concurrent
        // runs in one process (tests, sweeps) cannot interleave their draws. The replicas'
        // own draws come after the network's and are overwritten by its weights.
        static INIT: std::sync::Mutex<()> = std::sync::Mutex::new(());
        let _guard = INIT.lock().unwrap_or_else(|e| e.into_inner());
        tch::manual_seed(cfg.seed as i64);
        let net = GraspNet::for_config(&vs.root(), cfg);
        let names: Vec<String> = named_parameters(&vs).into_iter().map(|(n, _)| n).collect();
        let per_worker = threads_per_worker(threads, workers);
        let parallel =
            DataParallel::new(&vs, &names, workers, per_worker, |p| GraspNet::for_config(p, cfg));
        (net, names, parallel)
    };
    let mut adam = Adam::new(
        &named_parameters(&vs).into_iter().map(|(_, t)| t).collect::<Vec<_>>(),
        cfg.betas,
    );
    let mut start = 1;
    let (mut val_losses, mut best_epoch, mut stopped_early) = (Vec::new(), 0u32, false);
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
        (val_losses, best_epoch, stopped_early) =
            (s.validation_losses.clone(), s.best_epoch, s.stopped_early);
    }
    // Rows an epoch sees, for the per-batch schedule: the configured budget, or (every
    // training row) the dataset's size as an upper bound.
    let epoch_rows =
        if cfg.examples_per_epoch > 0 { cfg.examples_per_epoch } else { shards.examples.max(1) };

    let mut epoch = start;
    // The last epoch's predictions on the test and validation splits, kept for the final
    // report when that epoch's weights are the ones kept.
    let mut last_scored: Option<EpochPredictions> = None;
    // The patch metric's score of each test row, for every epoch's checked sure pick.
    let mut epoch_check: Option<Vec<f32>> = None;
    while epoch <= cfg.epochs && !stopped_early {
        let t0 = Instant::now();
        let rx = train_batches(Stream {
            files: shards.files.clone(),
            norm,
            class_thresholds: cfg.class_thresholds.clone(),
            seed: cfg.seed,
            epoch,
            batch_size: cfg.batch_size,
            buffer: cfg.shuffle_buffer,
            limit: cfg.examples_per_epoch,
            validation_fraction: recipe.validation_fraction,
            augment: recipe.augment,
        });
        let (mut loss_sum, mut batches, mut examples) = (0.0, 0u64, 0u64);
        let mut params: Vec<Tensor> = named_parameters(&vs).into_iter().map(|(_, t)| t).collect();
        let bar = progress_bar(opts.progress, cfg.examples_per_epoch, epoch, cfg.epochs);
        let mut lr = cfg.lr_at(epoch, 0.0);
        let mut pool =
            RankPool::new(if rank.is_some() { recipe.rank_pool } else { 0 }, cfg.seed, epoch);
        let shared_threads = (parallel.workers() > 1)
            .then(|| IntraOpThreads::set(threads_per_worker(threads, parallel.workers())));
        for batch in rx {
            let mut batch = batch?;
            let b = batch.y.len() as i64;
            let extra = pool.extend(&mut batch) as i64;
            pool.offer(&batch, b as usize, &norm);
            let n = b + extra;
            let x = Tensor::from_slice(&batch.x)
                .reshape(suction_schema::patch_shape(n))
                .to_device(device);
            let y = Tensor::from_slice(&batch.y).to_device(device);
            let s = Tensor::from_slice(&batch.s).to_device(device);
            for p in params.iter_mut() {
                p.zero_grad();
            }
            let classifier = net.is_classifier();
            let l = parallel.backward(&net, &params, &x, |out| {
                loss_of_outputs(out, classifier, &row_loss, rank.as_ref(), &y, &s, extra)
            });
            if recipe.grad_clip > 0.0 {
                clip_grad_norm(&params, recipe.grad_clip);
            }
            lr = cfg.lr_at(epoch, examples as f64 / epoch_rows as f64);
            adam.step(&mut params, lr);
            loss_sum += l.double_value(&[]);
            batches += 1;
            examples += b as u64;
            bar.set_position(examples);
        }
        bar.finish_and_clear();
        drop(shared_threads);
        let secs = t0.elapsed().as_secs_f64();
        let test_out = raw_outputs(&net, &norm, &eval.patches, device);
        let (test_pred, test_seal) =
            (predictions(&net, &norm, &test_out), seal_probabilities(&net, &norm, &test_out));
        drop(test_out);
        let mut metrics = held_out_metrics(&test_pred, &eval, cfg, norm.f_n);
        // On the network's own predictions (the calibration is fitted once training ends).
        metrics.sure_pick = test_seal.as_ref().map(|seal| {
            let check = epoch_check.get_or_insert_with(|| {
                baseline_scores("patch-metric", &eval, &shards.metric, 0.0)
                    .expect("a known baseline")
            });
            sure_pick(&test_pred, seal, Some(check), &eval.truth(), &eval_options(cfg, f_n))
        });
        let (validation_loss, validation, val_pred) = if val.is_empty() {
            (loss_sum / batches.max(1) as f64, None, Vec::new())
        } else {
            let out = raw_outputs(&net, &norm, &val.patches, device);
            let pred = predictions(&net, &norm, &out);
            (
                mean_loss(&net, &row_loss, &out, &val_targets, device),
                Some(held_out_metrics(&pred, &val, cfg, norm.f_n)),
                pred,
            )
        };
        let best_so_far = val_losses.iter().copied().fold(f64::INFINITY, f64::min);
        val_losses.push(validation_loss);
        let entry = EpochLog {
            epoch,
            lr,
            train_loss: loss_sum / batches.max(1) as f64,
            examples,
            examples_per_s: examples as f64 / secs.max(1e-9),
            workers: parallel.workers(),
            validation_loss,
            validation,
            metrics,
        };
        last_scored = Some(EpochPredictions { epoch, test: test_pred, test_seal, val: val_pred });
        append_logs(out, &entry)?;
        log(&entry);
        // Checkpoint: a complete folder renamed into place, with the best weights so far.
        let tmp = out.join("checkpoint.tmp");
        let _ = std::fs::remove_dir_all(&tmp);
        std::fs::create_dir_all(&tmp).map_err(|e| TrainError::io(&tmp, e))?;
        vs.save(tmp.join("weights.safetensors")).map_err(TrainError::Torch)?;
        if validation_loss < best_so_far || best_epoch == 0 {
            best_epoch = epoch;
            vs.save(tmp.join("best.safetensors")).map_err(TrainError::Torch)?;
        } else {
            let old = ckpt.join("best.safetensors");
            std::fs::copy(&old, tmp.join("best.safetensors"))
                .map_err(|e| TrainError::io(&old, e))?;
        }
        if recipe.patience > 0 && epoch - best_epoch >= recipe.patience {
            stopped_early = true;
        }
        let mut moments: Vec<(String, Tensor)> = Vec::new();
        for (i, n) in names.iter().enumerate() {
            moments.push((format!("m.{n}"), adam.m[i].shallow_clone()));
            moments.push((format!("v.{n}"), adam.v[i].shallow_clone()));
        }
        Tensor::write_safetensors(&moments, tmp.join("adam.safetensors"))
            .map_err(TrainError::Torch)?;
        let state = CheckpointState {
            epoch,
            adam_step: adam.step,
            normalization: norm,
            validation_losses: val_losses.clone(),
            best_epoch,
            stopped_early,
        };
        std::fs::write(
            tmp.join("state.json"),
            serde_json::to_vec_pretty(&state).expect("serializable"),
        )
        .map_err(|e| TrainError::io(&tmp, e))?;
        let _ = std::fs::remove_dir_all(&ckpt);
        std::fs::rename(&tmp, &ckpt).map_err(|e| TrainError::io(&ckpt, e))?;
        if opts.stop_after_epoch == Some(epoch) && epoch < cfg.epochs && !stopped_early {
            return Ok(None);
        }
        epoch += 1;
    }
    let epochs = epoch - 1;
    if best_epoch > 0 {
        vs.load(ckpt.join("best.safetensors")).map_err(TrainError::Torch)?;
    }
    // The kept weights' predictions on each split, as the model scores (averaged over
    // `score_symmetries` views): the ones their epoch scored when these weights are the last
    // epoch's and the model scores one view (the common case), else a fresh pass. The
    // calibration is fitted on the validation rows' predictions, never on the test rows.
    let views = recipe.score_symmetries;
    let (mut test_pred, test_seal, mut val_pred) = match last_scored {
        Some(p) if p.epoch == best_epoch && views == 1 => (p.test, p.test_seal, p.val),
        _ => {
            let (test, seal) = predict_views(&net, &norm, &eval.patches, device, views);
            (test, seal, predict_views(&net, &norm, &val.patches, device, views).0)
        }
    };
    let calibration = (recipe.calibrate && cfg.class_thresholds.is_empty() && !val.is_empty())
        .then(|| Calibration::fit(&val_pred, &val.quality, cfg.relative_error_floor, f_n))
        .flatten();
    let raw = calibration.as_ref().map(|_| held_out_metrics(&test_pred, &eval, cfg, norm.f_n));
    if let Some(c) = &calibration {
        c.apply_all(&mut test_pred);
        c.apply_all(&mut val_pred);
    }
    let mut metrics = held_out_metrics(&test_pred, &eval, cfg, norm.f_n);
    let validation = (!val.is_empty()).then(|| held_out_metrics(&val_pred, &val, cfg, norm.f_n));
    let convergence = convergence(&val_losses, recipe.plateau_tolerance, stopped_early);
    let (baselines, objects) = if cfg.class_thresholds.is_empty() {
        let train_mean = read_rows(&shards.files, train_rows, 20_000)?.mean_quality();
        let opts = eval_options(cfg, f_n);
        let rows = ScoredRow::of(&eval, &test_pred, test_seal.as_deref());
        let meshes = read_meshes(&shards.files, Rows::Test, cfg.eval_examples)?;
        (run_baselines(&eval, &shards.metric, train_mean, &opts), by_object(&meshes, &rows, &opts))
    } else {
        (Vec::new(), Vec::new())
    };
    metrics.sure_pick = test_seal.as_ref().map(|seal| {
        let check = scores_of(&baselines, "patch-metric");
        sure_pick(&test_pred, seal, check, &eval.truth(), &eval_options(cfg, f_n))
    });
    vs.save(out.join("model.safetensors")).map_err(TrainError::Torch)?;
    let card = ModelCard {
        model: cfg.model,
        parameters: parameter_count(&vs),
        normalization: norm,
        dataset: data.display().to_string(),
        dataset_manifest_sha256: shards.manifest_sha256,
        config: cfg.clone(),
        epochs,
        best_epoch,
        convergence,
        metrics,
        trees: None,
        validation,
        calibration,
        uncalibrated: raw,
        baselines,
        objects,
        input: "patch: [batch, 3, 11, 11] float32, channels x, y, z in mm relative to the grasp centre (schema column `patch`), transformed as `normalization.input` says (suction_train::input) and standardised per channel with `normalization`".into(),
        output: match (cfg.class_thresholds.is_empty(), recipe.head) {
            (false, _) => "one logit per quality level; the prediction is the arg-max level (0 best)".into(),
            (true, Head::Quality) => "predicted quality in N (lower is better), after undoing the target normalisation".into(),
            (true, Head::SealQuality) => "seal logit and sealed-rotation quality; predicted quality (1 - sigmoid(logit)) F_N + sigmoid(logit) q_s in N (lower is better)".into(),
        },
    };
    write_file(&out.join("model.json"), &serde_json::to_vec_pretty(&card).expect("serializable"))?;
    match &cfg.trees {
        // After the network's card, so that a stop while the trees are fitted leaves a
        // complete network; `--resume` finishes the run, trees included.
        Some(settings) => {
            crate::trees::fit_and_record(out, data, settings.clone(), device, opts.progress)
                .map(Some)
        }
        None => Ok(Some(card)),
    }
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::{InputMode, Target};
    use tch::nn::Module;

    fn term() -> RankTerm {
        let norm = Normalization {
            patch_mean: [0.0; 3],
            patch_std: [1.0; 3],
            quality_mean: 0.0,
            quality_std: 1.0,
            input: InputMode::CupRadii,
            head: Head::SealQuality,
            target: Target::Log,
            f_n: 35.0,
        };
        RankTerm { weight: 1.0, below: crate::config::RANK_BELOW, through_seal: false, norm }
    }

    /// Network outputs for fully sealed predictions of `q` (N): a confident seal logit and
    /// the log target.
    fn outputs(q: &[f32]) -> Tensor {
        let rows: Vec<f32> = q.iter().flat_map(|&v| [20.0, v.ln_1p()]).collect();
        Tensor::from_slice(&rows).reshape([q.len() as i64, 2])
    }

    fn rank_loss(pred: &[f32], truth: &[f32]) -> f64 {
        let y: Vec<f32> = truth.iter().map(|v| v.ln_1p()).collect();
        let s = vec![1f32; truth.len()];
        term()
            .loss(&outputs(pred), &Tensor::from_slice(&y), &Tensor::from_slice(&s))
            .double_value(&[])
    }

    #[test]
    fn the_validation_loss_of_scored_outputs_equals_the_loss_of_a_forward_pass() {
        // One forward pass serves the validation loss and metrics, so the loss computed from
        // the scored outputs must be the loss of the network on those rows.
        let mut cfg = TrainConfig::preset("default").unwrap();
        cfg.model = crate::config::ModelConfig::new(1, 3, 1);
        let vs = VarStore::new(Device::Cpu);
        tch::manual_seed(3);
        let net = GraspNet::for_config(&vs.root(), &cfg);
        let norm = Normalization { input: InputMode::Mm, ..term().norm };
        let rows = SCORE_CHUNK + 300;
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let ex = Examples {
            patches: (0..rows * suction_schema::PATCH_LEN)
                .map(|_| rng.random_range(-10.0f32..10.0))
                .collect(),
            quality: (0..rows).map(|i| if i % 3 == 0 { 35.0 } else { (i % 7) as f32 }).collect(),
            sealed_fraction: (0..rows).map(|i| if i % 3 == 0 { 0.0 } else { 1.0 }).collect(),
            ..Examples::default()
        };
        let terms = RowLoss::for_recipe(&cfg.recipe, norm);
        let t = targets(&ex, &norm, &cfg);
        let out = raw_outputs(&net, &norm, &ex.patches, Device::Cpu);
        let from_outputs = mean_loss(&net, &terms, &out, &t, Device::Cpu);
        let mut x = ex.patches.clone();
        norm.patches(&mut x);
        let direct = tch::no_grad(|| {
            loss_of_outputs(
                &net.forward(
                    &Tensor::from_slice(&x).reshape(suction_schema::patch_shape(rows as i64)),
                ),
                net.is_classifier(),
                &terms,
                None,
                &Tensor::from_slice(&t.y),
                &Tensor::from_slice(&t.s),
                0,
            )
            .double_value(&[])
        });
        assert!((from_outputs - direct).abs() < 1e-5 * direct.abs(), "{from_outputs} vs {direct}");
    }

    #[test]
    fn the_combined_term_weighs_a_seal_error_by_what_it_costs_the_prediction() {
        let terms = RowLoss::for_recipe(&crate::config::Recipe::ranking(), term().norm);
        let combined = |logit: f32, pred: f32, q: f32, s: f32| {
            let out = Tensor::from_slice(&[logit, pred.ln_1p()]).reshape([1, 2]);
            let y = [crate::data::sealed_quality(q, s, 35.0).ln_1p()];
            terms
                .combined(&out, &Tensor::from_slice(&y), &Tensor::from_slice(&[s]))
                .double_value(&[])
        };
        // The exact prediction costs nothing: a full seal, and a half seal with its q_s.
        assert!(combined(20.0, 1.0, 1.0, 1.0) < 1e-6);
        assert!(combined(0.0, 3.0, 19.0, 0.5) < 1e-6);
        // A 1 N grasp predicted to seal with p̂ = 0.5: ln(19) − ln(2) squared.
        let half = combined(0.0, 1.0, 1.0, 1.0);
        assert!((half - (19f64.ln() - 2f64.ln()).powi(2)).abs() < 1e-3, "{half}");
        // The same seal error costs less where the sealed quality is worse anyway.
        assert!(combined(0.0, 20.0, 20.0, 1.0) < half / 10.0);
    }

    #[test]
    fn the_ranking_term_rewards_the_true_order_of_good_grasps() {
        let truth = [0.1, 0.5, 1.0, 2.0];
        let right = rank_loss(&truth, &truth);
        let reversed = rank_loss(&[2.0, 1.0, 0.5, 0.1], &truth);
        assert!(right < 0.1 && reversed > 3.0, "right {right}, reversed {reversed}");
        // Only the order counts, not the values.
        let shifted = rank_loss(&[0.2, 0.8, 1.6, 3.0], &truth);
        assert!(shifted < right, "a wider correct gap ranks better: {shifted} vs {right}");
    }

    /// A batch of rows with these true qualities (N; sealed when below F_N), each patch filled
    /// with its row number so a drawn row can be traced.
    fn batch(q: &[f32], first: usize) -> Batch {
        let norm = term().norm;
        Batch {
            x: (0..q.len()).flat_map(|i| [(first + i) as f32; PATCH_LEN]).collect(),
            y: q.iter().map(|&v| norm.target(v, if v < 35.0 { 1.0 } else { 0.0 })).collect(),
            s: q.iter().map(|&v| if v < 35.0 { 1.0 } else { 0.0 }).collect(),
        }
    }

    #[test]
    fn the_ranking_pool_keeps_good_rows_and_draws_them_reproducibly() {
        let norm = term().norm;
        let mut pool = RankPool::new(2, 7, 3);
        let mut b = batch(&[0.1, 5.0, 1.9, 35.0], 0);
        assert_eq!(pool.extend(&mut b), 0, "an empty pool adds nothing");
        pool.offer(&b, 4, &norm);
        assert_eq!(pool.y.len(), 2, "only the rows below {RANK_POOL_BELOW} N");
        let mut off = RankPool::new(0, 7, 3);
        off.offer(&b, 4, &norm);
        assert!(off.y.is_empty(), "a pool that is off keeps nothing");
        assert_eq!((pool.x[0], pool.x[PATCH_LEN]), (0.0, 2.0));
        let mut b = batch(&[3.0], 4);
        assert_eq!(pool.extend(&mut b), 2);
        assert_eq!((b.y.len(), b.s.len(), b.x.len()), (3, 3, 3 * PATCH_LEN));
        // Rows appended by `extend` are not offered back: only the batch's own rows count.
        pool.offer(&b, 1, &norm);
        assert_eq!(pool.y.len(), 2);
        // The same seed and epoch draw the same rows; another epoch its own.
        let draws = |epoch| {
            let mut p = RankPool::new(2, 7, epoch);
            p.offer(&batch(&(0..64).map(|i| i as f32 * 0.01).collect::<Vec<_>>(), 0), 64, &norm);
            let mut b = batch(&[], 0);
            (0..8).for_each(|_| {
                p.extend(&mut b);
            });
            b.x.iter().step_by(PATCH_LEN).copied().collect::<Vec<_>>()
        };
        assert_eq!(draws(3), draws(3));
        assert_ne!(draws(3), draws(4));
        // Full, the pool replaces its oldest row.
        let mut pool = RankPool::new(1, 0, 1);
        pool.offer(&batch(&vec![0.5; RANK_POOL_ROWS + 1], 0), RANK_POOL_ROWS + 1, &norm);
        assert_eq!(pool.y.len(), RANK_POOL_ROWS);
        assert_eq!(pool.x[0], RANK_POOL_ROWS as f32, "slot 0 holds the newest row");
    }

    #[test]
    fn the_ranking_term_ignores_ties_and_pairs_of_poor_grasps() {
        // Every true quality at or above `below` (N): no pair counts, whatever the prediction.
        assert_eq!(rank_loss(&[30.0, 6.0, 20.0], &[6.0, 10.0, 20.0]), 0.0);
        // Within MARGIN of each other in ln(1 + q): a tie.
        assert_eq!(rank_loss(&[1.0, 0.0], &[0.50, 0.52]), 0.0);
        // An unsealed row (s = 0) is F_N whatever its quality output says.
        let out = Tensor::from_slice(&[20.0f32, 0.0, -20.0, 0.0]).reshape([2, 2]);
        let y = Tensor::from_slice(&[0.1f32.ln_1p(), 0.0]);
        let s = Tensor::from_slice(&[1.0f32, 0.0]);
        let l = term().loss(&out, &y, &s).double_value(&[]);
        assert!(l < 1e-3, "the sealed row already ranks ahead: {l}");
    }
}
