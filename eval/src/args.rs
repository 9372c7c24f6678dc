//! The arguments of `suction-eval`, parsed by clap; `main.rs` hands them to the library.

use clap::{Args, Parser, Subcommand};
use std::path::PathBuf;

/// Architecture sweeps (Fig. 9, Table 1) and the noise-robustness study (Fig. 10, Table 5) of
/// the grasp-quality CNN, written up as reports/<name>/index.md.
///
/// A sweep trains every member (one model each) into OUT/members/<id>/, then scores the
/// noise study and writes the report. Interrupted, it resumes: finished members are skipped,
/// a member killed mid-training continues from its last epoch.
///
/// Examples:
///   suction-eval sweep --preset default --data shards/default --out reports/default
///   suction-eval status --out reports/default
///   suction-eval slurm --preset paper --data shards/paper --out reports/paper --submit
///   suction-eval picking --levels 1-6 --episodes 3 --model runs/default --out reports/picking
#[derive(Parser)]
#[command(name = "suction-eval", version, max_term_width = 100, verbatim_doc_comment)]
pub(crate) struct Cli {
    #[command(subcommand)]
    pub(crate) command: Command,
}

#[derive(Args)]
pub(crate) struct Which {
    /// paper (200 epochs per member: GPU or cluster), default (under 2 hours on 2 CPU cores)
    /// or tiny (seconds). Ignored when OUT already holds a sweep and neither --preset nor
    /// --config is given.
    #[arg(long, conflicts_with = "config")]
    pub(crate) preset: Option<String>,
    /// A sweep config (TOML; any sweep's sweep.toml is one).
    #[arg(long)]
    pub(crate) config: Option<PathBuf>,
    /// The dataset folder (a finished one, with _manifest.json).
    #[arg(long, default_value = "shards/default")]
    pub(crate) data: PathBuf,
    /// The sweep folder. Default: reports/<name>.
    #[arg(long)]
    pub(crate) out: Option<PathBuf>,
}

#[derive(Subcommand)]
pub(crate) enum Command {
    /// Train and evaluate every member (skipping finished ones), then write the report.
    Sweep {
        #[command(flatten)]
        which: Which,
        /// Only train and evaluate the members, no report.
        #[arg(long)]
        no_report: bool,
    },
    /// Train and evaluate one member of an existing sweep (what a Slurm array task runs).
    Member {
        /// The sweep folder.
        #[arg(long)]
        out: PathBuf,
        /// Member index (see `status`); default $SLURM_ARRAY_TASK_ID.
        #[arg(long, env = "SLURM_ARRAY_TASK_ID")]
        index: usize,
        /// Stop checkpointed after this epoch (resumable).
        #[arg(long)]
        stop_after: Option<u32>,
    },
    /// Write the report of a sweep whose members are all done.
    Report {
        /// The sweep folder.
        #[arg(long)]
        out: PathBuf,
    },
    /// List the members of a sweep and how far each has got.
    Status {
        /// The sweep folder.
        #[arg(long)]
        out: PathBuf,
    },
    /// Write (and with --submit, submit) a Slurm job array, one task per member, and a
    /// dependent job that writes the report.
    Slurm {
        #[command(flatten)]
        which: Which,
        /// Tasks running at once.
        #[arg(long, default_value_t = 16)]
        parallel: u64,
        /// CPUs per task.
        #[arg(long, default_value_t = 4)]
        cpus_per_task: u32,
        /// Wall-time limit per task (a requeued task resumes from its checkpoint).
        #[arg(long, default_value = "24:00:00")]
        time: String,
        /// Extra #SBATCH lines, e.g. --extra=--partition=gpu --extra=--gres=gpu:1.
        #[arg(long)]
        extra: Vec<String>,
        /// Submit with sbatch.
        #[arg(long)]
        submit: bool,
    },
    /// The simulated random-picking benchmark (the paper's Table 4): every planner at every
    /// clutter level on the same seeded scenes, plan → execute on the true scene until each
    /// scene is clear, then OUT/index.md, summary.csv and success.png. Resumable: finished
    /// episodes are kept; the same command continues.
    ///
    /// Example: suction-eval picking --levels 1-6 --episodes 3 --model runs/default
    Picking(PickingArgs),
    /// How well each scorer ranks the planner's own candidates in rendered picking scenes:
    /// the first view of each benchmark scene, the candidates CNNB-CL draws and crops,
    /// scored by the model (and, when the run has trees.json, the model + trees and the trees
    /// alone), the plane fit and the patch metric, against each candidate's label on the
    /// true scene. Writes OUT/ranking/index.md and scenes.csv (with --candidates, every
    /// candidate's label and scores: candidates.csv). OUT may be a picking benchmark folder:
    /// its scenes are reused.
    ///
    /// Example: suction-eval ranking --model runs/ycb --levels 1-6 --scenes 20 --out reports/picking
    Ranking(RankingArgs),
}

#[derive(Args)]
pub(crate) struct RankingArgs {
    /// The trained model's run folder.
    #[arg(long)]
    pub(crate) model: PathBuf,
    /// Clutter levels: 1-6, 3 or 1,3,6 (4–6 use the YCB meshes).
    #[arg(long, default_value = "1-6")]
    pub(crate) levels: String,
    /// Scenes per level.
    #[arg(long, default_value_t = 10)]
    pub(crate) scenes: u64,
    /// The benchmark folder whose scenes are used (created when absent).
    #[arg(long, default_value = "reports/picking")]
    pub(crate) out: PathBuf,
    /// The YCB mesh folder of the typical levels (a new folder only).
    #[arg(long, default_value = "meshes/ycb")]
    pub(crate) typical_meshes: PathBuf,
    /// Seed of the scenes (a new folder only).
    #[arg(long, default_value_t = 1)]
    pub(crate) seed: u64,
    /// Which half of the objects the scenes draw from (a new folder only; `suction_mesh::split`):
    /// benchmark (models trained with `suction generate --hold-out-benchmark` never saw them),
    /// training, or all.
    #[arg(long, default_value = "benchmark", value_parser = parse_half)]
    pub(crate) objects: suction_mesh::split::Half,
    /// Keep the objects that fail the premise check (no grasp lifts them alone on the table
    /// in some resting pose) in the scenes (a new folder only); by default they are left out
    /// and listed in the report.
    #[arg(long)]
    pub(crate) no_premise: bool,
    /// Also write every candidate's label and scores (candidates.csv) and both of its patches
    /// (camera.f32: as the planner cropped it; dataset.f32: as the generator renders it), 363
    /// little-endian float32 values each in the dataset's layout, in candidates.csv's order.
    #[arg(long)]
    pub(crate) candidates: bool,
    /// Label the candidates with the robust label instead of the metric's: its mean over the
    /// candidate and four points this far away (mm, 0–10; the `scenes-mix` preset trains on
    /// 1), written to OUT/ranking-robust/. About five times the labelling time.
    #[arg(long, default_value_t = 0.0, value_parser = robust_mm)]
    pub(crate) robust_labels_mm: f64,
    /// The label oracles' rows: `oracle` scores each candidate by its true label at its centre
    /// (what a scorer that knows the true scene reaches; its pick regret is the smoothing's
    /// cost), `oracle-robust-MMmm` by the robust label at this offset (mm, 0–10; 0 leaves it
    /// out): a scorer that knows the true scene but not where within MM the cup lands, the
    /// reference for what any scorer of a camera patch can reach against the exact label.
    #[arg(long, default_value_t = 1.0, value_parser = robust_mm)]
    pub(crate) oracles_mm: f64,
    /// Leave the label oracles' rows out (they add about a quarter to the study's time).
    #[arg(long)]
    pub(crate) no_oracles: bool,
    /// Where the model runs: cpu, cuda or auto.
    #[arg(long, default_value = "cpu")]
    pub(crate) device: suction_train::config::DeviceChoice,
}

fn robust_mm(s: &str) -> Result<f64, String> {
    match s.parse::<f64>() {
        Ok(v) if (0.0..=10.0).contains(&v) => Ok(v),
        _ => Err(format!("{s:?}: an offset in mm from 0 to 10")),
    }
}

#[derive(Args)]
pub(crate) struct PickingArgs {
    /// Clutter levels: 1-6, 3 or 1,3,6 (4–6 use the YCB meshes).
    #[arg(long, default_value = "1-6")]
    pub(crate) levels: String,
    /// Planners, comma-separated, or all: random, highest, pickit, plane-fit, patch-metric,
    /// cnn-no-feedback, cnnb-cl, cnnb-cl-surest (CNNB-CL picking the surest seal of its top
    /// 10 first), cnnb-cl-checked (that, among the top 10 the analytic metric on the observed
    /// patch scores below 3 N), cnnb-cl-load (CNNB-CL whose top 10 are the grasps the cup can
    /// lift the object by, from its estimated mass), oracle, ceiling (the oracle's candidates
    /// executed on the true scene, the first that succeeds: what any planner could reach). With `all` and no --model the CNN
    /// planners are left out. More planners, levels or episodes may be added to a finished
    /// --out: only the new cells and episodes run.
    #[arg(long, default_value = "all")]
    pub(crate) planners: String,
    /// Episodes per level and planner.
    #[arg(long, default_value_t = 3)]
    pub(crate) episodes: u64,
    /// The benchmark folder.
    #[arg(long, default_value = "reports/picking")]
    pub(crate) out: PathBuf,
    /// The trained model's run folder (for the CNN planners).
    #[arg(long)]
    pub(crate) model: Option<PathBuf>,
    /// The YCB mesh folder of the typical levels.
    #[arg(long, default_value = "meshes/ycb")]
    pub(crate) typical_meshes: PathBuf,
    /// Seed of the scenes.
    #[arg(long, default_value_t = 1)]
    pub(crate) seed: u64,
    /// Which half of the objects the scenes draw from (a new folder only; `suction_mesh::split`):
    /// benchmark (models trained with `suction generate --hold-out-benchmark` never saw them),
    /// training, or all.
    #[arg(long, default_value = "benchmark", value_parser = parse_half)]
    pub(crate) objects: suction_mesh::split::Half,
    /// Keep the objects that fail the premise check (no grasp lifts them alone on the table
    /// in some resting pose) in the scenes (a new folder only); by default they are left out
    /// and listed in the report.
    #[arg(long)]
    pub(crate) no_premise: bool,
    /// Episode settings over the defaults (a new folder only): a TOML file of `bench.toml`'s
    /// `[episode]` table without the header, e.g. `[exec.metric]` `vacuum_force_n = 37.5`, or
    /// `[exec]` `support_margin_m = 0.0`, for a sensitivity run of the execution model.
    #[arg(long, value_name = "FILE")]
    pub(crate) episode: Option<PathBuf>,
    /// Where the model runs: cpu, cuda or auto.
    #[arg(long, default_value = "cpu")]
    pub(crate) device: suction_train::config::DeviceChoice,
    /// Run only this cell (level × planner, see the log) of the folder's benchmark: what a
    /// Slurm array task runs.
    #[arg(long)]
    pub(crate) cell: Option<usize>,
    /// Only (re)write the report of the folder's benchmark.
    #[arg(long)]
    pub(crate) report_only: bool,
    /// Write (with --submit, submit) a Slurm job array, one task per cell, and a report job.
    #[arg(long)]
    pub(crate) slurm: bool,
    /// Submit the Slurm scripts with sbatch.
    #[arg(long, requires = "slurm")]
    pub(crate) submit: bool,
    /// Wall-time limit per Slurm task.
    #[arg(long, default_value = "04:00:00")]
    pub(crate) time: String,
    /// Extra #SBATCH lines.
    #[arg(long)]
    pub(crate) extra: Vec<String>,
}

fn parse_half(s: &str) -> Result<suction_mesh::split::Half, String> {
    suction_mesh::split::Half::parse(s)
        .ok_or_else(|| format!("{s:?}: expected benchmark, training or all"))
}
