//! The training job: epochs over the streamed shards, per-epoch metrics on the held-out
//! split, checkpoints that a killed run resumes from exactly, and the final model with its
//! model card.
//!
//! Run folder: `config.toml`, `metrics.jsonl` and `metrics.csv` (one line per epoch),
//! `checkpoint/` (weights, Adam state, epoch, normalisation), and at the end
//! `model.safetensors` with `model.json` (the model card). The records' formats are in
//! [`crate::card`]; the device and the predictions on raw patches in [`crate::infer`].

mod checkpoint;
mod loss;
mod trees;

pub use checkpoint::{CONFIG_FILE, checkpoint_epoch};
pub use trees::{fit_and_record, fit_for_run};

use crate::TrainError;
use crate::adam::{Adam, clip_grad_norm};
use crate::baselines::{baseline_scores, run_baselines, scores_of};
use crate::calibration::Calibration;
use crate::card::{EpochLog, ModelCard, append_logs, convergence};
use crate::config::{Head, TrainConfig};
use crate::data::{
    Examples, Labels, Normalization, Rows, ShardSet, Stream, read_labelled, read_meshes,
    train_batches,
};
use crate::evaluation::{ScoredRow, by_object, held_out_metrics};
use crate::infer::{device, predict_views, predictions, raw_outputs, seal_probabilities};
use crate::metrics::{Metrics, sure_pick};
use crate::model::{GraspNet, parameter_count};
use crate::parallel::{DataParallel, IntraOpThreads, auto_workers, threads_per_worker};
use checkpoint::{CheckpointState, named_parameters};
use loss::{RankPool, RankTerm, RowLoss, Targets, loss_of_outputs, mean_loss, targets};
use std::path::Path;
use std::time::Instant;
use tch::nn::VarStore;
use tch::{Device, Tensor};

/// An epoch's predictions on the test and validation rows (and the test rows' seal
/// probabilities), kept so that the final report need not score the kept weights again.
struct EpochPredictions {
    epoch: u32,
    test: Vec<f32>,
    test_seal: Option<Vec<f32>>,
    val: Vec<f32>,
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
/// from the training rows, never the test split); the test split is only reported. With
/// `[trees]` in the config, the trees are fitted after the network and scored on the test
/// rows training holds; the card is written once, with both.
pub fn train(
    cfg: &TrainConfig,
    data: &Path,
    out: &Path,
    opts: TrainOptions,
    mut log: impl FnMut(&EpochLog),
) -> Result<Option<ModelCard>, TrainError> {
    cfg.validate()?;
    let shards = ShardSet::open(data)?;
    prepare_folder(cfg, out, opts.resume)?;
    let device = device(cfg.device)?;
    if cfg.threads > 0 {
        crate::parallel::set_intra_op_threads(cfg.threads);
    }
    let resumed = if opts.resume { checkpoint::read_state(out)? } else { None };
    let held = Held::read(cfg, data, &shards)?;
    let mut job = Job::new(cfg, &shards, &held, device, resumed.as_ref())?;
    if let Some(s) = &resumed {
        checkpoint::restore(out, s, &mut job.vs, &mut job.adam, &job.names, device)?;
    }
    let mut state = resumed.unwrap_or(CheckpointState {
        epoch: 0,
        adam_step: 0,
        normalization: job.norm,
        validation_losses: Vec::new(),
        best_epoch: 0,
        stopped_early: false,
    });
    // The last epoch's predictions on the test and validation splits, kept for the final
    // report when that epoch's weights are the ones kept.
    let mut last_scored: Option<EpochPredictions> = None;
    // The patch metric's score of each test row, for every epoch's checked sure pick.
    let mut epoch_check: Option<Vec<f32>> = None;
    let mut epoch = state.epoch + 1;
    while epoch <= cfg.epochs && !state.stopped_early {
        let t0 = Instant::now();
        let (train_loss, examples, lr) = job.train_epoch(&shards, epoch, opts.progress)?;
        let secs = t0.elapsed().as_secs_f64();
        let (scored, metrics, validation_loss, validation) =
            job.score_epoch(&held, &shards, epoch, train_loss, &mut epoch_check);
        let best_so_far = state.validation_losses.iter().copied().fold(f64::INFINITY, f64::min);
        state.validation_losses.push(validation_loss);
        let entry = EpochLog {
            epoch,
            lr,
            train_loss,
            examples,
            examples_per_s: examples as f64 / secs.max(1e-9),
            workers: job.parallel.workers(),
            validation_loss,
            validation,
            metrics,
        };
        last_scored = Some(scored);
        append_logs(out, &entry)?;
        log(&entry);
        let best = validation_loss < best_so_far || state.best_epoch == 0;
        if best {
            state.best_epoch = epoch;
        }
        let recipe = &cfg.recipe;
        if recipe.patience > 0 && epoch - state.best_epoch >= recipe.patience {
            state.stopped_early = true;
        }
        (state.epoch, state.adam_step) = (epoch, job.adam.step);
        checkpoint::save(out, &state, best, &job.vs, &job.adam, &job.names)?;
        if opts.stop_after_epoch == Some(epoch) && epoch < cfg.epochs && !state.stopped_early {
            return Ok(None);
        }
        epoch += 1;
    }
    if state.best_epoch > 0 {
        checkpoint::load_best(out, &mut job.vs)?;
    }
    let (mut card, kept) =
        job.finish(cfg, data, out, &shards, &held, &state, epoch - 1, last_scored)?;
    if let Some(settings) = &cfg.trees {
        let spinner =
            trees::spinner(opts.progress, format!("fitting trees ({} rows)", settings.rows));
        let fitted = trees::fit(out, data, &shards, &card, settings.clone())?;
        spinner.finish_and_clear();
        card.trees = Some(trees::mixed_card(&card, &fitted, &held.test, kept, job.f_n));
    }
    // The card last: a run folder with `model.json` is a finished run.
    write_card(out, &card)?;
    Ok(Some(card))
}

/// Writes the model card (`model.json`).
pub(crate) fn write_card(out: &Path, card: &ModelCard) -> Result<(), TrainError> {
    write_file(&out.join("model.json"), &serde_json::to_vec_pretty(card).expect("serializable"))
}

/// The kept weights' calibrated predictions on the test rows and their seal probabilities,
/// which the trees' mix is scored from.
pub(crate) struct Kept {
    test: Vec<f32>,
    test_seal: Option<Vec<f32>>,
}

/// Writes the config into a new run folder, or checks that it is the folder's own.
fn prepare_folder(cfg: &TrainConfig, out: &Path, resume: bool) -> Result<(), TrainError> {
    std::fs::create_dir_all(out).map_err(|e| TrainError::io(out, e))?;
    let cfg_text = toml::to_string(cfg).expect("serializable");
    let cfg_path = out.join(CONFIG_FILE);
    match std::fs::read_to_string(&cfg_path) {
        Ok(old) if old != cfg_text => Err(TrainError::OtherRun { dir: out.into() }),
        Ok(_) if !resume && checkpoint::folder(out).exists() => {
            Err(TrainError::RunExists { dir: out.into() })
        }
        _ => write_file(&cfg_path, cfg_text.as_bytes()),
    }
}

/// The held-out rows a run scores every epoch, read once: the test split and the validation
/// split (carved from the training rows).
struct Held {
    test: Examples,
    val: Examples,
}

impl Held {
    fn read(cfg: &TrainConfig, data: &Path, shards: &ShardSet) -> Result<Self, TrainError> {
        let labels = Labels::of(&cfg.recipe, shards.metric.normal_force() as f32);
        let test = read_labelled(&shards.files, Rows::Test, cfg.eval_examples, labels)?;
        if test.is_empty() {
            return Err(TrainError::NoRows {
                data: data.into(),
                what: "the dataset has no test rows to evaluate on",
            });
        }
        let fraction = cfg.recipe.validation_fraction;
        let val = if fraction > 0.0 {
            read_labelled(&shards.files, Rows::Validation { fraction }, cfg.eval_examples, labels)?
        } else {
            Examples::default()
        };
        Ok(Self { test, val })
    }
}

/// A training run in memory: the network, its optimiser, the workers and the loss.
struct Job<'a> {
    cfg: &'a TrainConfig,
    vs: VarStore,
    net: GraspNet,
    names: Vec<String>,
    parallel: DataParallel,
    adam: Adam,
    norm: Normalization,
    rank: Option<RankTerm>,
    row_loss: RowLoss,
    device: Device,
    threads: i32,
    /// Rows an epoch sees, for the per-batch schedule: the configured budget, or (every
    /// training row) the dataset's size as an upper bound.
    epoch_rows: u64,
    /// The labels' normal force (N).
    f_n: f32,
    /// The validation rows' loss targets, for every epoch's validation loss.
    val_targets: Targets,
}

impl<'a> Job<'a> {
    fn new(
        cfg: &'a TrainConfig,
        shards: &ShardSet,
        held: &Held,
        device: Device,
        resumed: Option<&CheckpointState>,
    ) -> Result<Self, TrainError> {
        let recipe = cfg.recipe;
        let f_n = shards.metric.normal_force() as f32;
        let train_rows = Rows::Train { validation_fraction: recipe.validation_fraction };
        let norm = match resumed {
            Some(s) => s.normalization,
            None => {
                let labels = Labels::of(&recipe, f_n);
                let sample = read_labelled(&shards.files, train_rows, 20_000, labels)?;
                Normalization::fit(&sample, &recipe, f_n)
            }
        };
        let vs = VarStore::new(device);
        let threads = tch::get_num_threads();
        let workers = match cfg.workers {
            0 => auto_workers(device, threads, cfg.batch_size + recipe.rank_pool),
            n => n,
        };
        let (net, names, parallel) = {
            // libtorch's generator is global: seed and initialise under a lock so concurrent
            // runs in one process (tests, sweeps) cannot interleave their draws. The replicas'
            // own draws come after the network's and are overwritten by its weights.
            static INIT: std::sync::Mutex<()> = std::sync::Mutex::new(());
            let _guard = INIT.lock().unwrap_or_else(|e| e.into_inner());
            tch::manual_seed(cfg.seed as i64);
            let net = GraspNet::for_config(&vs.root(), cfg);
            let names: Vec<String> = named_parameters(&vs).into_iter().map(|(n, _)| n).collect();
            let per_worker = threads_per_worker(threads, workers);
            let parallel = DataParallel::new(&vs, &names, workers, per_worker, |p| {
                GraspNet::for_config(p, cfg)
            });
            (net, names, parallel)
        };
        let adam = Adam::new(
            &named_parameters(&vs).into_iter().map(|(_, t)| t).collect::<Vec<_>>(),
            cfg.betas,
        );
        let epoch_rows = if cfg.examples_per_epoch > 0 {
            cfg.examples_per_epoch
        } else {
            shards.examples.max(1)
        };
        Ok(Self {
            cfg,
            vs,
            net,
            names,
            parallel,
            adam,
            norm,
            rank: RankTerm::for_recipe(cfg, norm),
            row_loss: RowLoss::for_recipe(&recipe, norm),
            device,
            threads,
            epoch_rows,
            f_n,
            val_targets: targets(&held.val, &norm, cfg),
        })
    }

    /// One pass over the epoch's training rows: the mean batch loss, the rows seen and the
    /// learning rate of the last step.
    fn train_epoch(
        &mut self,
        shards: &ShardSet,
        epoch: u32,
        progress: bool,
    ) -> Result<(f64, u64, f64), TrainError> {
        let (cfg, recipe, norm) = (self.cfg, self.cfg.recipe, self.norm);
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
            labels: Labels::of(&recipe, self.f_n),
        });
        let (mut loss_sum, mut batches, mut examples) = (0.0, 0u64, 0u64);
        let mut params: Vec<Tensor> =
            named_parameters(&self.vs).into_iter().map(|(_, t)| t).collect();
        let bar = progress_bar(progress, cfg.examples_per_epoch, epoch, cfg.epochs);
        let mut lr = cfg.lr_at(epoch, 0.0);
        let mut pool =
            RankPool::new(if self.rank.is_some() { recipe.rank_pool } else { 0 }, cfg.seed, epoch);
        let shared_threads = (self.parallel.workers() > 1).then(|| {
            IntraOpThreads::set(threads_per_worker(self.threads, self.parallel.workers()))
        });
        for batch in rx {
            let mut batch = batch?;
            let b = batch.y.len() as i64;
            let extra = pool.extend(&mut batch) as i64;
            pool.offer(&batch, b as usize, &norm);
            let n = b + extra;
            let x = Tensor::from_slice(&batch.x)
                .reshape(suction_schema::patch_shape(n))
                .to_device(self.device);
            let y = Tensor::from_slice(&batch.y).to_device(self.device);
            let s = Tensor::from_slice(&batch.s).to_device(self.device);
            for p in params.iter_mut() {
                p.zero_grad();
            }
            let classifier = self.net.is_classifier();
            let (row_loss, rank) = (&self.row_loss, self.rank.as_ref());
            let l = self.parallel.backward(&self.net, &params, &x, |out| {
                loss_of_outputs(out, classifier, row_loss, rank, &y, &s, extra)
            });
            if recipe.grad_clip > 0.0 {
                clip_grad_norm(&params, recipe.grad_clip);
            }
            lr = cfg.lr_at(epoch, examples as f64 / self.epoch_rows as f64);
            self.adam.step(&mut params, lr);
            loss_sum += l.double_value(&[]);
            batches += 1;
            examples += b as u64;
            bar.set_position(examples);
        }
        bar.finish_and_clear();
        drop(shared_threads);
        Ok((loss_sum / batches.max(1) as f64, examples, lr))
    }

    /// The epoch's weights on the held-out rows: their predictions, the test metrics, the
    /// validation loss (the training loss without a validation split) and metrics.
    fn score_epoch(
        &self,
        held: &Held,
        shards: &ShardSet,
        epoch: u32,
        train_loss: f64,
        epoch_check: &mut Option<Vec<f32>>,
    ) -> (EpochPredictions, Metrics, f64, Option<Metrics>) {
        let (cfg, net, norm, device) = (self.cfg, &self.net, &self.norm, self.device);
        let (eval, val) = (&held.test, &held.val);
        let test_out = raw_outputs(net, norm, &eval.patches, device);
        let (test_pred, test_seal) =
            (predictions(net, norm, &test_out), seal_probabilities(net, norm, &test_out));
        drop(test_out);
        let mut metrics = held_out_metrics(&test_pred, eval, cfg, norm.f_n);
        let f_n = self.f_n;
        // On the network's own predictions (the calibration is fitted once training ends).
        metrics.sure_pick = test_seal.as_ref().map(|seal| {
            let check = epoch_check.get_or_insert_with(|| {
                baseline_scores("patch-metric", eval, &shards.metric, 0.0)
                    .expect("a known baseline")
            });
            sure_pick(&test_pred, seal, Some(check), &eval.truth(), &cfg.eval_options(f_n))
        });
        let (validation_loss, validation, val_pred) = if val.is_empty() {
            (train_loss, None, Vec::new())
        } else {
            let out = raw_outputs(net, norm, &val.patches, device);
            let pred = predictions(net, norm, &out);
            (
                mean_loss(net, &self.row_loss, &out, &self.val_targets, device),
                Some(held_out_metrics(&pred, val, cfg, norm.f_n)),
                pred,
            )
        };
        let scored = EpochPredictions { epoch, test: test_pred, test_seal, val: val_pred };
        (scored, metrics, validation_loss, validation)
    }

    /// The kept weights' model: saved as `model.safetensors`, with its card (calibration,
    /// held-out metrics, baselines, mistakes by object).
    #[allow(clippy::too_many_arguments)]
    fn finish(
        &self,
        cfg: &TrainConfig,
        data: &Path,
        out: &Path,
        shards: &ShardSet,
        held: &Held,
        state: &CheckpointState,
        epochs: u32,
        last_scored: Option<EpochPredictions>,
    ) -> Result<(ModelCard, Kept), TrainError> {
        let (net, norm, device, recipe) = (&self.net, self.norm, self.device, cfg.recipe);
        let (eval, val) = (&held.test, &held.val);
        let f_n = self.f_n;
        // The kept weights' predictions on each split, as the model scores (averaged over
        // `score_symmetries` views): the ones their epoch scored when these weights are the
        // last epoch's and the model scores one view (the common case), else a fresh pass.
        // The calibration is fitted on the validation rows' predictions, never on the test
        // rows.
        let views = recipe.score_symmetries;
        let (mut test_pred, test_seal, mut val_pred) = match last_scored {
            Some(p) if p.epoch == state.best_epoch && views == 1 => (p.test, p.test_seal, p.val),
            _ => {
                let (test, seal) = predict_views(net, &norm, &eval.patches, device, views);
                (test, seal, predict_views(net, &norm, &val.patches, device, views).0)
            }
        };
        let calibration = (recipe.calibrate && cfg.class_thresholds.is_empty() && !val.is_empty())
            .then(|| Calibration::fit(&val_pred, &val.quality, cfg.relative_error_floor, f_n))
            .flatten();
        let raw = calibration.as_ref().map(|_| held_out_metrics(&test_pred, eval, cfg, norm.f_n));
        if let Some(c) = &calibration {
            c.apply_all(&mut test_pred);
            c.apply_all(&mut val_pred);
        }
        let mut metrics = held_out_metrics(&test_pred, eval, cfg, norm.f_n);
        let validation = (!val.is_empty()).then(|| held_out_metrics(&val_pred, val, cfg, norm.f_n));
        let convergence =
            convergence(&state.validation_losses, recipe.plateau_tolerance, state.stopped_early);
        let opts = cfg.eval_options(f_n);
        let (baselines, objects) = if cfg.class_thresholds.is_empty() {
            let train_rows = Rows::Train { validation_fraction: recipe.validation_fraction };
            let labels = Labels::of(&recipe, f_n);
            let train_mean =
                read_labelled(&shards.files, train_rows, 20_000, labels)?.mean_quality();
            let rows = ScoredRow::of(eval, &test_pred, test_seal.as_deref());
            let meshes = read_meshes(&shards.files, Rows::Test, cfg.eval_examples)?;
            (
                run_baselines(eval, &shards.metric, train_mean, &opts),
                by_object(&meshes, &rows, &opts),
            )
        } else {
            (Vec::new(), Vec::new())
        };
        metrics.sure_pick = test_seal.as_ref().map(|seal| {
            let check = scores_of(&baselines, "patch-metric");
            sure_pick(&test_pred, seal, check, &eval.truth(), &opts)
        });
        self.vs.save(out.join(crate::card::WEIGHTS_FILE)).map_err(TrainError::Torch)?;
        let card = ModelCard {
            model: cfg.model,
            parameters: parameter_count(&self.vs),
            normalization: norm,
            dataset: data.display().to_string(),
            dataset_manifest_sha256: shards.manifest_sha256.clone(),
            data: suction_dataset::read_config(data).ok().map(|c| c.sources()),
            config: cfg.clone(),
            epochs,
            best_epoch: state.best_epoch,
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
                (false, _) => "one logit per quality class; the prediction is the arg-max class (0 best)".into(),
                (true, Head::Quality) => "predicted quality in N (lower is better), after undoing the target normalisation".into(),
                (true, Head::SealQuality) => "seal logit and sealed-rotation quality; predicted quality (1 - sigmoid(logit)) F_N + sigmoid(logit) q_s in N (lower is better)".into(),
            },
        };
        Ok((card, Kept { test: test_pred, test_seal }))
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
