//! `suction-train`: train the grasp-quality CNN, score shards with it, benchmark it.

mod args;

use anyhow::{Context, Result};
use args::{Cli, Command};
use clap::Parser;
use std::io::Write;
use std::path::PathBuf;
use std::process::ExitCode;
use suction_train::evaluation::{card_report, evaluation_file};
use suction_train::infer::device;
use suction_train::{TrainConfig, train};

fn main() -> ExitCode {
    match run(Cli::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {}", suction_schema::describe_error(e.as_ref()));
            ExitCode::FAILURE
        }
    }
}

fn print(text: impl std::fmt::Display) -> Result<()> {
    Ok(writeln!(std::io::stdout().lock(), "{text}")?)
}

fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Train {
            preset,
            config,
            data,
            out,
            resume,
            device: dev,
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
            cfg.device = dev.unwrap_or(cfg.device);
            cfg.threads = threads.unwrap_or(cfg.threads);
            cfg.workers = workers.unwrap_or(cfg.workers);
            cfg.epochs = epochs.unwrap_or(cfg.epochs);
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
                device(cfg.device)?
            );
            let opts = suction_train::TrainOptions {
                resume,
                stop_after_epoch: stop_after,
                progress: true,
            };
            match train(&cfg, &data, &out, opts, |e| eprintln!("{}", e.line()))? {
                Some(card) => {
                    eprintln!(
                        "saved {} ({} parameters); model = epoch {} of {}; {}",
                        out.join("model.safetensors").display(),
                        card.parameters,
                        card.best_epoch,
                        card.epochs,
                        card.convergence.reason
                    );
                    print(card_report(&card, &data))?;
                }
                None => eprintln!("stopped; continue with --resume --out {}", out.display()),
            }
        }
        Command::Trees { model, data, rows, iterations, weight, device: dev } => {
            let settings = suction_train::trees::TreeSettings {
                rows,
                iterations,
                weight,
                ..Default::default()
            };
            let t0 = std::time::Instant::now();
            eprintln!("fitting trees on {} for {} ({settings:?})", data.display(), model.display());
            let card =
                suction_train::run::fit_and_record(&model, &data, settings, device(dev)?, true)?;
            eprintln!(
                "wrote {} and the mix's metrics into {} in {:.0} s",
                model.join(suction_train::trees::TREES_FILE).display(),
                model.join("model.json").display(),
                t0.elapsed().as_secs_f64()
            );
            print(card_report(&card, &data))?;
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
            device: dev,
        } => {
            if let Some(n) = symmetries.filter(|n| !suction_train::input::VIEW_COUNTS.contains(n)) {
                anyhow::bail!("--symmetries {n}: expected 1, 2, 4 or 8");
            }
            // Made before the evaluation (minutes), so that a missing folder costs no run.
            for path in out.iter().chain(&predictions) {
                if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
                    std::fs::create_dir_all(dir)
                        .with_context(|| format!("creating {}", dir.display()))?;
                }
            }
            let which = match rows.as_str() {
                "all" => suction_train::data::Rows::All,
                _ => suction_train::data::Rows::Test,
            };
            let ev = suction_train::evaluation::evaluate_run(
                &model,
                &data,
                which,
                examples,
                device(dev)?,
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
            print(ev.report(&data))?;
            if heads && ev.heads.is_none() {
                eprintln!("--heads: the model has no seal head; nothing to split");
            }
            eprintln!("wrote {}", out.display());
        }
        Command::Score { model, shard, out, device: dev } => {
            let n = suction_train::evaluation::score_shard(&model, &shard, &out, device(dev)?)?;
            eprintln!("scored {n} rows into {}", out.display());
        }
        Command::Ensemble { out, runs } => {
            let file = suction_train::ensemble::create(&out, &runs)?;
            // Loading it once checks what `create` cannot: that every member's weights load.
            suction_train::Scorer::load(&out, tch::Device::Cpu)
                .with_context(|| format!("loading the ensemble {}", out.display()))?;
            eprintln!(
                "wrote {} ({} members); score it with --model {}",
                out.join(suction_train::ensemble::ENSEMBLE_FILE).display(),
                file.members.len(),
                out.display()
            );
        }
        Command::Bench { repeats, steps } => {
            print(suction_train::bench::table(repeats, steps, tch::Device::cuda_if_available()))?;
        }
    }
    Ok(())
}
