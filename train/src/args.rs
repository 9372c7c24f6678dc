//! The arguments of `suction-train`, parsed by clap; `main.rs` hands them to the library.

use clap::{Parser, Subcommand};
use std::path::PathBuf;
use suction_train::config::DeviceChoice;

/// Train and run the grasp-quality CNN (CNNB-CL) on suction-grasp shards.
#[derive(Parser)]
#[command(name = "suction-train", version, max_term_width = 100)]
pub(crate) struct Cli {
    #[command(subcommand)]
    pub(crate) command: Command,
}

#[derive(Subcommand)]
pub(crate) enum Command {
    /// Train a model on a finished dataset folder into a run folder.
    ///
    /// Example: suction-train train --preset default --data shards/default --out runs/default
    Train {
        /// paper (200 epochs), default (c = 1 over 4.8 M examples, then the trees mixed into
        /// its scores: about 31 min on 2 CPU cores), full (the same recipe at c = 2 over 4 M
        /// examples, no trees: about 94 min) or tiny.
        /// With neither --preset nor --config, the run folder's config.toml is used if there
        /// is one (to --resume it), else `default`.
        #[arg(long, conflicts_with = "config")]
        preset: Option<String>,
        /// A training config (TOML; any run's config.toml is one).
        #[arg(long)]
        config: Option<PathBuf>,
        /// The dataset folder (a finished one, with _manifest.json).
        #[arg(long, default_value = "shards/default")]
        data: PathBuf,
        /// The run folder. Default: runs/<name>.
        #[arg(long)]
        out: Option<PathBuf>,
        /// Continue from the run folder's last checkpoint.
        #[arg(long)]
        resume: bool,
        /// Override the device: auto, cpu or cuda.
        #[arg(long)]
        device: Option<DeviceChoice>,
        /// Override libtorch's CPU threads.
        #[arg(long)]
        threads: Option<i32>,
        /// Override the data-parallel CPU workers (0: one per thread, up to 4; 1: no
        /// split). Each worker trains a slice of every batch on its share of the threads,
        /// instead of all the threads sharing each operation of this small network.
        #[arg(long)]
        workers: Option<usize>,
        /// Override the number of epochs.
        #[arg(long)]
        epochs: Option<u32>,
        /// Stop after this epoch (checkpointed); `--resume` continues later.
        #[arg(long)]
        stop_after: Option<u32>,
        /// Leave out the gradient-boosted trees the config fits beside the network (the
        /// `default` preset's `[trees]`): the saved model is then the network alone.
        #[arg(long)]
        no_trees: bool,
    },
    /// Score every row of a shard with a trained model; writes CSV
    /// `example_id,quality,predicted`.
    Score {
        /// The run folder (with model.json and model.safetensors), or an ensemble folder
        /// (`suction-train ensemble`).
        #[arg(long)]
        model: PathBuf,
        /// A shard file.
        #[arg(long)]
        shard: PathBuf,
        /// Output CSV.
        #[arg(long)]
        out: PathBuf,
        /// Where the model runs: auto (a GPU when libtorch sees one), cpu or cuda.
        #[arg(long, default_value = "auto")]
        device: DeviceChoice,
    },
    /// Score a trained model and the baselines (mean, plane fit, patch metric) on a
    /// dataset's rows: prints the table and writes it as JSON.
    ///
    /// The honest check is a dataset the model never saw: the same preset made with another
    /// seed (copy the training dataset's _config.toml, change `seed`, `suction generate
    /// --config`), scored with `--rows all`.
    ///
    /// Example: suction-train evaluate --model runs/ycb --data shards/ycb-seed7 --rows all
    Evaluate {
        /// The run folder (with model.json and model.safetensors), or an ensemble folder
        /// (`suction-train ensemble`).
        #[arg(long)]
        model: PathBuf,
        /// The dataset folder (a finished one, with _manifest.json).
        #[arg(long)]
        data: PathBuf,
        /// Which rows: `test` (the held-out split) or `all` (a dataset never trained on).
        #[arg(long, default_value = "test", value_parser = ["test", "all"])]
        rows: String,
        /// At most this many rows (0: all selected).
        #[arg(long, default_value_t = 100_000)]
        examples: u64,
        /// Where to write the JSON. Default: <model>/evaluation-<dataset name>.json.
        #[arg(long)]
        out: Option<PathBuf>,
        /// Average each prediction over this many symmetries of the patch (1, 2, 4 or 8):
        /// steadier ranking for that many times the scoring time. Default: as the model
        /// scores (its `[recipe] score_symmetries`).
        #[arg(long, value_parser = clap::value_parser!(u8).range(1..=8))]
        symmetries: Option<u8>,
        /// Also write every scored row's label and prediction to this CSV file
        /// (`row,quality,sealed_fraction,prediction,seal_probability,plane_fit,patch_metric`,
        /// rows in shard order; the seal probability for a model with a seal head; the last
        /// two are the baselines' scores of the row).
        #[arg(long)]
        predictions: Option<PathBuf>,
        /// Also score the model with each of its two heads replaced by the truth (seal-head
        /// models): which head limits the ranking. One more pass over the rows.
        #[arg(long)]
        heads: bool,
        /// Score the network alone, leaving out the run's trees (`trees.json`) if it has them.
        /// With trees, the table shows the network alone beside the mix anyway.
        #[arg(long)]
        no_trees: bool,
        /// Where the model runs: auto (a GPU when libtorch sees one), cpu or cuda.
        #[arg(long, default_value = "auto")]
        device: DeviceChoice,
    },
    /// Fit gradient-boosted trees beside a trained model and mix them into its scores.
    ///
    /// The trees (a seal classifier and a sealed-quality regressor on 144 hand features of the
    /// patch: plane and quadratic fits, residuals, the rim, the heights) make fewer confident
    /// leaks than the network, which ranks the best grasps better; the mix, `exp(w ln(1 +
    /// q_cnn) + (1 − w) ln(1 + q_trees)) − 1`, keeps most of both (docs/experiments.md, "The trees
    /// in Rust"). Writes <model>/trees.json: from then on `evaluate`, `suction plan` and the
    /// picking benchmark score with the mix (`evaluate --no-trees` for the network alone;
    /// delete the file to undo). Then scores the mix on the run's held-out test split and
    /// records it in the model card beside the network alone. `suction-train train` does all
    /// this itself when the config has `[trees]` (the `default` preset does); this command
    /// fits them beside any other trained run, or again with other settings.
    ///
    /// Example: suction-train trees --model runs/ycb --data shards/ycb
    Trees {
        /// The run folder (with model.json and model.safetensors).
        #[arg(long)]
        model: PathBuf,
        /// The dataset the model was trained on (checked by its manifest).
        #[arg(long)]
        data: PathBuf,
        /// Training rows: every 2nd row of the training split, up to this many.
        #[arg(long, default_value_t = suction_train::trees::TreeSettings::default().rows)]
        rows: usize,
        /// Boosting rounds per model.
        #[arg(long, default_value_t = suction_train::trees::TreeSettings::default().iterations)]
        iterations: usize,
        /// The network's weight in the mix (0: the trees alone, 1: the network alone).
        #[arg(long, default_value_t = suction_train::trees::TreeSettings::default().weight)]
        weight: f32,
        /// Where the model runs: auto (a GPU when libtorch sees one), cpu or cuda.
        #[arg(long, default_value = "auto")]
        device: DeviceChoice,
    },
    /// Make an ensemble of trained runs: a folder every model-reading command accepts
    /// (`evaluate`, `suction plan --model`, `suction-eval picking` and `ranking`), which
    /// scores each patch with every member (its calibration and trees included) and takes
    /// the mean.
    ///
    /// The members must be regressors reading the same input, trained on the same dataset
    /// (the same recipe with other seeds is the intended use). The folder holds only
    /// ensemble.json: the members' paths relative to it and the SHA-256 of their weights (a
    /// member trained again is refused, not silently mixed in). Scoring takes about as many
    /// times as long as there are members.
    ///
    /// Example: suction-train ensemble --out runs/ens3 runs/seed0 runs/seed1 runs/seed2
    Ensemble {
        /// The ensemble's folder (made if missing; must not hold a trained run).
        #[arg(long)]
        out: PathBuf,
        /// The member run folders (two or more).
        #[arg(required = true, num_args = 2..)]
        runs: Vec<PathBuf>,
    },
    /// Training throughput and the time to score 2,000 candidates, for c = 1, 2, 4, 8.
    Bench {
        /// Repeats of the 2,000-candidate scoring (the median is reported).
        #[arg(long, default_value_t = 20)]
        repeats: usize,
        /// Training steps timed per width (batch 256).
        #[arg(long, default_value_t = 10)]
        steps: usize,
    },
}
