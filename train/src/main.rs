//! `suction-train`: train the grasp-quality CNN, score shards with it, benchmark it.

use anyhow::{Context, Result};
use clap::{Parser, Subcommand};
use std::io::Write;
use std::path::PathBuf;
use std::process::ExitCode;
use suction_train::config::DeviceChoice;
use suction_train::evaluation::evaluation_file;
use suction_train::{Scorer, TrainConfig, train};

/// Train and run the grasp-quality CNN (CNNB-CL) on suction-grasp shards.
#[derive(Parser)]
#[command(name = "suction-train", version, max_term_width = 100)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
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
        /// The run folder (with model.json and model.safetensors).
        #[arg(long)]
        model: PathBuf,
        /// A shard file.
        #[arg(long)]
        shard: PathBuf,
        /// Output CSV.
        #[arg(long)]
        out: PathBuf,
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
        /// The run folder (with model.json and model.safetensors).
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
    },
    /// Fit gradient-boosted trees beside a trained model and mix them into its scores.
    ///
    /// The trees (a seal classifier and a sealed-quality regressor on 144 hand features of the
    /// patch: plane and quadratic fits, residuals, the rim, the heights) make fewer confident
    /// leaks than the network, which ranks the best grasps better; the mix, `exp(w ln(1 +
    /// q_cnn) + (1 − w) ln(1 + q_trees)) − 1`, keeps most of both (train/README.md, "Session
    /// 26"). Writes <model>/trees.json: from then on `evaluate`, `suction plan` and the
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

fn main() -> ExitCode {
    match run(Cli::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {}", suction_schema::describe_error(e.as_ref()));
            ExitCode::FAILURE
        }
    }
}

/// The table of an evaluation: the model (with its trees, when it has them, and the network
/// alone beside it), before calibration, and the baselines.
/// Prints a model card's test-split table: the saved model (with its trees, if any), the
/// network alone and before its calibration, the baselines.
fn print_card(card: &suction_train::ModelCard, data: &std::path::Path) -> Result<()> {
    let net = format!("network ({})", card.model);
    let mut others: Vec<(String, &suction_train::metrics::Metrics)> = Vec::new();
    let (name, main) = match &card.trees {
        Some(t) => {
            others.push((format!("{net} alone"), &card.metrics));
            (format!("model: {net} + trees (network weight {})", t.weight), &t.metrics)
        }
        None => (format!("model: {net}"), &card.metrics),
    };
    if let Some(u) = &card.uncalibrated {
        others.push((format!("{net}, before calibration"), u));
    }
    writeln!(
        std::io::stdout().lock(),
        "held-out test split of {} ({} rows, {} groups of 2,000):\n\n{}",
        data.display(),
        card.metrics.rows,
        card.metrics.groups,
        suction_train::evaluation::table_with(&name, main, &others, None, &card.baselines)
    )?;
    Ok(())
}

fn print_evaluation(
    ev: &suction_train::evaluation::Evaluation,
    data: &std::path::Path,
) -> Result<()> {
    let name = match ev.trees_weight {
        Some(w) => format!("model + trees (network weight {w})"),
        None => "model".into(),
    };
    let mut others: Vec<(String, &suction_train::metrics::Metrics)> =
        ev.without_trees.iter().map(|m| ("network alone (no trees)".to_string(), m)).collect();
    let before = if ev.trees_weight.is_some() {
        "network alone, before calibration".to_string()
    } else {
        "model, before calibration".to_string()
    };
    others.extend(ev.uncalibrated.iter().map(|m| (before.clone(), m)));
    writeln!(
        std::io::stdout().lock(),
        "{} rows ({}) of {} ({} groups of 2,000):\n\n{}",
        ev.metrics.rows,
        ev.rows,
        data.display(),
        ev.metrics.groups,
        suction_train::evaluation::table_with(
            &name,
            &ev.metrics,
            &others,
            Some(ev.ms_per_2000),
            &ev.baselines
        )
    )?;
    Ok(())
}

fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Train {
            preset,
            config,
            data,
            out,
            resume,
            device,
            threads,
            workers,
            epochs,
            stop_after,
            no_trees,
        } => {
            let saved = out.as_ref().map(|o| o.join(suction_train::run::CONFIG_FILE));
            let (mut cfg, _) = suction_schema::preset::resolve::<TrainConfig>(
                config.as_deref(),
                preset.as_deref(),
                saved.as_deref(),
            )?;
            if let Some(d) = device {
                cfg.device = d;
            }
            if let Some(t) = threads {
                cfg.threads = t;
            }
            if let Some(w) = workers {
                cfg.workers = w;
            }
            if let Some(e) = epochs {
                cfg.epochs = e;
            }
            if no_trees {
                cfg.trees = None;
            }
            let out = out.unwrap_or_else(|| PathBuf::from("runs").join(&cfg.name));
            eprintln!(
                "training {} ({}) on {} into {}, device {:?}",
                cfg.name,
                cfg.model,
                data.display(),
                out.display(),
                suction_train::infer::device(cfg.device)?
            );
            let opts = suction_train::TrainOptions {
                resume,
                stop_after_epoch: stop_after,
                progress: true,
            };
            let card = train(&cfg, &data, &out, opts, |e| {
                let m = &e.metrics;
                eprintln!(
                    "epoch {:>3}: lr {:.2e}, train loss {:.4}, val loss {:.4}, {:.0} ex/s ({} workers) | test spearman {:.3} / sealed {:.3} / fully sealed {:.3}, top10 {:.2}, regret@1 {:.2} N{}, rel {:.3}, rmse {:.2} N",
                    e.epoch,
                    e.lr,
                    e.train_loss,
                    e.validation_loss,
                    e.examples_per_s,
                    e.workers,
                    m.spearman,
                    m.spearman_sealed,
                    m.spearman_fully_sealed,
                    m.top10_precision,
                    m.regret_at_1,
                    m.sure_pick
                        .as_ref()
                        .map_or(String::new(), |p| format!(" (sure pick {:.2} N)", p.regret_at_1)),
                    m.rel_error,
                    m.rmse,
                );
            })?;
            match card {
                Some(card) => {
                    eprintln!(
                        "saved {} ({} parameters); model = epoch {} of {}; {}",
                        out.join("model.safetensors").display(),
                        card.parameters,
                        card.best_epoch,
                        card.epochs,
                        card.convergence.reason
                    );
                    print_card(&card, &data)?;
                    if !card.objects.is_empty() {
                        writeln!(
                            std::io::stdout().lock(),
                            "\nThe objects behind the {}'s mistakes on the test split (the \
                             worst five; all in model.json's `objects`):\n\n{}",
                            if card.trees.is_some() { "network alone" } else { "model" },
                            suction_train::evaluation::objects_table(&card.objects, 5)
                        )?;
                    }
                }
                None => eprintln!("stopped; continue with --resume --out {}", out.display()),
            }
            Ok(())
        }
        Command::Trees { model, data, rows, iterations, weight } => {
            let settings = suction_train::trees::TreeSettings {
                rows,
                iterations,
                weight,
                ..Default::default()
            };
            let t0 = std::time::Instant::now();
            eprintln!("fitting trees on {} for {} ({settings:?})", data.display(), model.display());
            let card = suction_train::trees::fit_and_record(
                &model,
                &data,
                settings,
                tch::Device::cuda_if_available(),
                true,
            )?;
            eprintln!(
                "wrote {} and the mix's metrics into {} in {:.0} s",
                model.join(suction_train::trees::TREES_FILE).display(),
                model.join("model.json").display(),
                t0.elapsed().as_secs_f64()
            );
            print_card(&card, &data)?;
            Ok(())
        }
        Command::Evaluate {
            model,
            data,
            rows,
            examples,
            out,
            symmetries,
            predictions,
            heads,
            no_trees,
        } => {
            if let Some(n) = symmetries.filter(|n| !suction_train::infer::VIEW_COUNTS.contains(n)) {
                anyhow::bail!("--symmetries {n}: expected 1, 2, 4 or 8");
            }
            // Made before the evaluation (minutes), so that a missing folder costs no run.
            for path in out.iter().chain(&predictions) {
                if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
                    std::fs::create_dir_all(dir)
                        .with_context(|| format!("creating {}", dir.display()))?;
                }
            }
            let which = if rows == "all" {
                suction_train::data::Rows::All
            } else {
                suction_train::data::Rows::Test
            };
            let ev = suction_train::evaluation::evaluate_run(
                &model,
                &data,
                which,
                examples,
                tch::Device::cuda_if_available(),
                symmetries,
                heads,
                !no_trees,
            )?;
            let out = out.unwrap_or_else(|| evaluation_file(&model, &data));
            suction_schema::write_atomic(&out, &serde_json::to_vec_pretty(&ev)?)
                .with_context(|| format!("writing {}", out.display()))?;
            if let Some(path) = &predictions {
                ev.write_predictions(path)?;
            }
            print_evaluation(&ev, &data)?;
            match &ev.heads {
                Some(h) => writeln!(
                    std::io::stdout().lock(),
                    "\nThe model with one head replaced by the truth (before calibration): \
                     what an exact head would add.\n\n{}{}",
                    suction_train::evaluation::TABLE_HEADER,
                    suction_train::evaluation::head_rows(h)
                )?,
                None if heads => eprintln!("--heads: the model has no seal head; nothing to split"),
                None => {}
            }
            // The objects behind the confident mistakes and catastrophic picks: the
            // regret@1 mean is decided by a few picks, and they concentrate on a few objects.
            writeln!(
                std::io::stdout().lock(),
                "\nThe objects behind the model's mistakes (the worst five; all in the JSON's \
                 `objects`):\n\n{}",
                suction_train::evaluation::objects_table(&ev.objects, 5)
            )?;
            eprintln!("wrote {}", out.display());
            Ok(())
        }
        Command::Score { model, shard, out } => {
            let scorer = Scorer::load(&model, tch::Device::cuda_if_available())?;
            let (mut ids, mut quality, mut patches) = (Vec::new(), Vec::new(), Vec::new());
            suction_train::data::for_each_row(&shard, suction_train::data::Rows::All, |r| {
                ids.push(r.example_id);
                quality.push(r.quality);
                patches.extend_from_slice(r.patch);
                true
            })?;
            let pred = scorer.score(&patches);
            let mut w = std::io::BufWriter::new(
                std::fs::File::create(&out)
                    .with_context(|| format!("creating {}", out.display()))?,
            );
            writeln!(w, "example_id,quality,predicted")?;
            for ((i, q), p) in ids.iter().zip(&quality).zip(&pred) {
                writeln!(w, "{i},{q},{p}")?;
            }
            eprintln!("scored {} rows into {}", ids.len(), out.display());
            Ok(())
        }
        Command::Bench { repeats, steps } => {
            let device = tch::Device::cuda_if_available();
            let mut o = std::io::stdout().lock();
            writeln!(
                o,
                "suction-train benchmark on {device:?}, {} libtorch threads (k = 3, u = 2; random inputs)\n",
                tch::get_num_threads()
            )?;
            writeln!(
                o,
                "| c | parameters | train examples/s (batch 256) | score 2,000 candidates, median (ms) |"
            )?;
            writeln!(o, "|---:|---:|---:|---:|")?;
            for c in [1, 2, 4, 8] {
                let r = suction_train::bench::width(c, repeats, steps, device);
                writeln!(
                    o,
                    "| {c} | {} | {:.0} | {:.1} |",
                    r.parameters, r.train_examples_per_s, r.score_2000_ms
                )?;
            }
            Ok(())
        }
    }
}
