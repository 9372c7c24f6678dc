//! A sweep folder and its members: each member is trained with `suction_train::train` into
//! `members/<id>/`, then scored on the sweep's common held-out rows and timed, which writes
//! `members/<id>/eval.json`.
//!
//! A member is an independent job that is safe to run again: with `eval.json` present it is
//! skipped, with a finished model only the evaluation runs, with a checkpoint training resumes
//! from it (bit for bit, see `suction_train::run`). So an interrupted sweep, local or a
//! requeued Slurm task, continues where it stopped and never retrains a finished member.

use crate::config::{Member, SweepConfig};
use crate::{EvalError, write_file};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use suction_batch::{SlurmJob, follow_up_script, job_array_script, quote};
use suction_train::baselines::{BaselineResult, baseline_scores, run_baselines};
use suction_train::data::{Rows, ShardSet, read_rows, read_test};
use suction_train::evaluation::time_scoring;
use suction_train::metrics::{Metrics, sure_pick};
use suction_train::{Scorer, TrainOptions, train};

/// The sweep config file in a sweep folder.
pub const CONFIG_FILE: &str = "sweep.toml";
/// The dataset record in a sweep folder.
pub const DATA_FILE: &str = "dataset.json";

/// Which dataset a sweep uses.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DatasetRef {
    /// The dataset folder, absolute.
    pub path: PathBuf,
    /// SHA-256 of its manifest (`_manifest.json`).
    pub manifest_sha256: String,
}

/// An open sweep folder.
#[derive(Debug, Clone)]
pub struct Sweep {
    /// The folder.
    pub dir: PathBuf,
    /// Its config.
    pub config: SweepConfig,
    /// Its dataset.
    pub data: DatasetRef,
}

/// How far a member has got.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MemberState {
    /// Nothing on disk.
    NotStarted,
    /// Checkpointed after this many epochs.
    Training(u32),
    /// Trained, not yet evaluated.
    Trained,
    /// `eval.json` written.
    Done,
}

/// A member's results (its `eval.json`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MemberResult {
    /// Member id.
    pub id: String,
    /// Width factor.
    pub width: i64,
    /// Kernel size.
    pub kernel: i64,
    /// ResNet units.
    pub units: i64,
    /// Whether it is the level classifier.
    pub classifier: bool,
    /// Trainable parameters.
    pub parameters: i64,
    /// Metrics on the sweep's held-out rows (in levels for the classifier).
    pub metrics: Metrics,
    /// Root mean squared error (N; levels for the classifier).
    pub rmse: f64,
    /// Held-out rows scored.
    pub eval_rows: usize,
    /// Median time to score `candidates` patches in one batch (ms).
    pub score_ms: f64,
    /// Candidates per timed batch.
    pub candidates: usize,
    /// Where it was timed: libtorch device and CPU threads.
    pub timed_on: String,
    /// Training time summed over epochs (s), from the run's log.
    pub train_seconds: f64,
    /// Training examples seen.
    pub train_examples: u64,
    /// Whether training reached a plateau (or stopped early) on its validation loss.
    #[serde(default)]
    pub converged: bool,
    /// Why it is judged converged or not.
    #[serde(default)]
    pub convergence: String,
    /// Relative gain of the validation loss in the last epoch (positive: better), the number
    /// the plateau test compares with its tolerance.
    #[serde(default)]
    pub last_epoch_gain: f64,
}

fn parse_json<T: serde::de::DeserializeOwned>(path: &Path, bytes: &[u8]) -> Result<T, EvalError> {
    serde_json::from_slice(bytes)
        .map_err(|e| EvalError::Parse { path: path.into(), message: e.to_string() })
}

fn sha256_file(path: &Path) -> Result<String, EvalError> {
    suction_schema::sha256_file(path)
        .map_err(|source| EvalError::NoDataset { path: path.into(), source })
}

impl Sweep {
    /// Creates the sweep folder `dir` for `config` over the dataset folder `data`, or opens it
    /// when it already holds exactly this sweep. Another config or another dataset there is
    /// refused, so results of different sweeps never mix.
    pub fn create(dir: &Path, config: SweepConfig, data: &Path) -> Result<Self, EvalError> {
        config.validate()?;
        let abs = std::fs::canonicalize(data)
            .map_err(|source| EvalError::NoDataset { path: data.into(), source })?;
        let data_ref = DatasetRef {
            manifest_sha256: sha256_file(&suction_schema::layout::side_file(
                &abs,
                suction_schema::layout::MANIFEST,
            ))?,
            path: abs,
        };
        std::fs::create_dir_all(dir).map_err(|e| EvalError::io(dir, e))?;
        let text = toml::to_string(&config).expect("serializable");
        let cfg_path = dir.join(CONFIG_FILE);
        match std::fs::read_to_string(&cfg_path) {
            Ok(old) if old != text => {
                return Err(EvalError::OtherSweep { dir: dir.into() });
            }
            Ok(_) => {}
            Err(_) => write_file(&cfg_path, text.as_bytes())?,
        }
        let data_path = dir.join(DATA_FILE);
        match std::fs::read(&data_path) {
            Ok(old) => {
                let old: DatasetRef = parse_json(&data_path, &old)?;
                if old != data_ref {
                    return Err(EvalError::OtherDataset {
                        dir: dir.into(),
                        was: old.path,
                        was_sha256: old.manifest_sha256,
                        now: data_ref.path,
                        now_sha256: data_ref.manifest_sha256,
                    });
                }
            }
            Err(_) => write_file(
                &data_path,
                &serde_json::to_vec_pretty(&data_ref).expect("serializable"),
            )?,
        }
        Ok(Self { dir: dir.into(), config, data: data_ref })
    }

    /// Opens an existing sweep folder; fails if its dataset changed since.
    pub fn open(dir: &Path) -> Result<Self, EvalError> {
        let cfg_path = dir.join(CONFIG_FILE);
        let text = std::fs::read_to_string(&cfg_path).map_err(|source| EvalError::NotASweep {
            dir: dir.into(),
            path: cfg_path.clone(),
            source,
        })?;
        let config: SweepConfig = toml::from_str(&text)
            .map_err(|e| EvalError::Parse { path: cfg_path, message: e.to_string() })?;
        let data_path = dir.join(DATA_FILE);
        let bytes = std::fs::read(&data_path).map_err(|e| EvalError::io(&data_path, e))?;
        let data: DatasetRef = parse_json(&data_path, &bytes)?;
        let now = sha256_file(&suction_schema::layout::side_file(
            &data.path,
            suction_schema::layout::MANIFEST,
        ))?;
        if now != data.manifest_sha256 {
            return Err(EvalError::DatasetChanged {
                data: data.path,
                was_sha256: data.manifest_sha256,
                now_sha256: now,
            });
        }
        Ok(Self { dir: dir.into(), config, data })
    }

    /// Writes the Slurm array (one task per member, run by the `suction-eval` binary `exe`)
    /// and the report job that follows it into `<sweep>/slurm/`, and submits both with
    /// `submit`. `job`'s name and task count are the sweep's.
    pub fn slurm_chain(
        &self,
        exe: &Path,
        job: SlurmJob,
        submit: bool,
    ) -> Result<suction_batch::Chain, EvalError> {
        let out = std::fs::canonicalize(&self.dir).map_err(|e| EvalError::io(&self.dir, e))?;
        let job = SlurmJob {
            name: format!("suction-sweep-{}", self.config.name),
            tasks: self.members().len() as u64,
            ..job
        };
        let dir = out.join("slurm");
        let member = format!(
            "exec {} member --out {} --index \"$SLURM_ARRAY_TASK_ID\"",
            quote(exe),
            quote(&out)
        );
        let lines = [format!("exec {} report --out {}", quote(exe), quote(&out))];
        Ok(suction_batch::write_chain(
            &dir,
            ("members.sbatch", &job_array_script(&job, &dir, &member)),
            ("report.sbatch", &follow_up_script(&job, "report", &dir, &lines)),
            submit,
        )?)
    }

    /// The members, in order.
    pub fn members(&self) -> Vec<Member> {
        self.config.members()
    }

    /// A member's run folder.
    pub fn member_dir(&self, m: &Member) -> PathBuf {
        self.dir.join("members").join(&m.id)
    }

    /// How far member `m` has got.
    pub fn state(&self, m: &Member) -> MemberState {
        let d = self.member_dir(m);
        if d.join("eval.json").exists() {
            MemberState::Done
        } else if d.join("model.json").exists() {
            MemberState::Trained
        } else if let Some(epoch) = suction_train::run::checkpoint_epoch(&d) {
            MemberState::Training(epoch)
        } else {
            MemberState::NotStarted
        }
    }

    /// One line per member: its index, id and how far it has got (`suction-eval status`).
    pub fn status(&self) -> Vec<String> {
        self.members()
            .iter()
            .enumerate()
            .map(|(i, m)| {
                let state = match self.state(m) {
                    MemberState::NotStarted => "not started".to_string(),
                    MemberState::Training(e) => format!("epoch {e}/{}", m.train.epochs),
                    MemberState::Trained => "trained, not evaluated".into(),
                    MemberState::Done => "done".into(),
                };
                format!("{i:>3}  {:<24} {state}", m.id)
            })
            .collect()
    }

    /// Trains (or resumes) and evaluates member `index`; skips one already done. With
    /// `stop_after_epoch` it stops checkpointed after that epoch and returns `None`.
    pub fn run_member(
        &self,
        index: usize,
        stop_after_epoch: Option<u32>,
        progress: bool,
        mut log: impl FnMut(&str),
    ) -> Result<Option<MemberResult>, EvalError> {
        let members = self.members();
        let m = members.get(index).ok_or(EvalError::MemberIndex { index, count: members.len() })?;
        let dir = self.member_dir(m);
        let eval_path = dir.join("eval.json");
        if let Ok(bytes) = std::fs::read(&eval_path) {
            if let Ok(r) = serde_json::from_slice::<MemberResult>(&bytes) {
                log(&format!("{}: done, skipped", m.id));
                return Ok(Some(r));
            }
            log(&format!("{}: {} unreadable, evaluating again", m.id, eval_path.display()));
        }
        if !dir.join("model.json").exists() {
            let resume = dir.join("checkpoint/state.json").exists();
            log(&format!(
                "{}: {} ({} epochs × {} examples)",
                m.id,
                if resume { "resuming" } else { "training" },
                m.train.epochs,
                m.train.examples_per_epoch
            ));
            let opts = TrainOptions { resume, stop_after_epoch, progress };
            let id = m.id.clone();
            let card = train(&m.train, &self.data.path, &dir, opts, |e| {
                log(&format!(
                    "{id}: epoch {}/{}: train loss {:.4}, {:.0} ex/s, held-out mse {:.3}",
                    e.epoch, m.train.epochs, e.train_loss, e.examples_per_s, e.metrics.mse
                ))
            })?;
            if card.is_none() {
                return Ok(None);
            }
        }
        let result = self.evaluate_member(m, &dir)?;
        write_file(&eval_path, &serde_json::to_vec_pretty(&result).expect("serializable"))?;
        let r = &result.metrics;
        let summary = match r.accuracy {
            Some(acc) => format!("level accuracy {acc:.3}, spearman {:.3}", r.spearman),
            None => format!(
                "abs error {:.3} N, rel {:.3}, spearman {:.3}",
                r.abs_error, r.rel_error, r.spearman
            ),
        };
        log(&format!(
            "{}: held-out {summary}; {} scored in {:.1} ms",
            m.id, result.candidates, result.score_ms
        ));
        Ok(Some(result))
    }

    /// Scores member `m` on the common held-out rows and times it.
    fn evaluate_member(&self, m: &Member, dir: &Path) -> Result<MemberResult, EvalError> {
        let device = suction_train::infer::device(m.train.device)?;
        if m.train.threads > 0 {
            suction_train::parallel::set_intra_op_threads(m.train.threads);
        }
        let scorer = Scorer::load(dir, device)?;
        let shards = ShardSet::open(&self.data.path)?;
        let held = read_test(&shards.files, self.config.eval.examples)?;
        if held.is_empty() {
            return Err(EvalError::NoTestRows { data: self.data.path.clone() });
        }
        let (pred, seal) = scorer.score_with_seal(&held.patches);
        let f_n = shards.metric.normal_force() as f32;
        let mut metrics = suction_train::evaluation::held_out_metrics(&pred, &held, &m.train, f_n);
        let opts = m.train.eval_options(f_n);
        // The checked sure pick vets candidates with the patch metric on their observed patch
        // (about 0.05 ms of one core a row, against the member's training minutes). The
        // training mean is the mean baseline's alone, so none is passed.
        let check =
            seal.as_ref().and_then(|_| baseline_scores("patch-metric", &held, &shards.metric, 0.0));
        metrics.sure_pick =
            seal.map(|s| sure_pick(&pred, &s, check.as_deref(), &held.truth(), &opts));
        // Timed on the first `candidates` held-out patches (repeated if fewer).
        let n = self.config.eval.candidates;
        let score_ms = time_scoring(&scorer, &held.patches, n, self.config.eval.timing_repeats);
        let (train_seconds, train_examples) = train_time(dir);
        Ok(MemberResult {
            id: m.id.clone(),
            width: m.model.width,
            kernel: m.model.kernel,
            units: m.model.units,
            classifier: m.classifier,
            parameters: scorer.card.parameters,
            rmse: metrics.mse.sqrt(),
            metrics,
            eval_rows: held.len(),
            score_ms,
            candidates: n,
            timed_on: format!("{device:?}, {} CPU threads", tch::get_num_threads()),
            train_seconds,
            train_examples,
            converged: scorer.card.convergence.converged,
            convergence: scorer.card.convergence.reason.clone(),
            last_epoch_gain: scorer.card.convergence.last_improvement,
        })
    }

    /// The baselines (mean, plane fit, patch metric) on the members' held-out rows, computed
    /// once and kept in `baselines.json`.
    pub fn baselines(&self) -> Result<Vec<BaselineResult>, EvalError> {
        let path = self.dir.join("baselines.json");
        if let Some(b) = std::fs::read(&path).ok().and_then(|b| serde_json::from_slice(&b).ok()) {
            return Ok(b);
        }
        let shards = ShardSet::open(&self.data.path)?;
        let held = read_test(&shards.files, self.config.eval.examples)?;
        let train = read_rows(&shards.files, Rows::Train { validation_fraction: 0.0 }, 20_000)?;
        let f_n = shards.metric.normal_force() as f32;
        let opts = self.config.train.eval_options(f_n);
        let b = run_baselines(&held, &shards.metric, train.mean_quality(), &opts);
        let bytes = serde_json::to_vec_pretty(&b).expect("serializable");
        write_file(&path, &bytes)?;
        Ok(b)
    }

    /// Results of every member that is done, and the ids of those that are not.
    pub fn results(&self) -> (Vec<MemberResult>, Vec<String>) {
        let (mut done, mut missing) = (Vec::new(), Vec::new());
        for m in self.members() {
            let p = self.member_dir(&m).join("eval.json");
            match std::fs::read(&p).ok().and_then(|b| serde_json::from_slice(&b).ok()) {
                Some(r) => done.push(r),
                None => missing.push(m.id),
            }
        }
        (done, missing)
    }
}

/// Training seconds and examples seen, summed over a run's epochs; zero when its log is
/// missing or unreadable (the report then shows no training time, not a wrong one).
fn train_time(run: &Path) -> (f64, u64) {
    let logs = suction_train::card::read_logs(run).unwrap_or_default();
    let secs = logs
        .iter()
        .filter(|e| e.examples_per_s > 0.0)
        .map(|e| e.examples as f64 / e.examples_per_s)
        .sum();
    (secs, logs.iter().map(|e| e.examples).sum())
}
