//! `suction-eval`: architecture sweeps and the noise study, locally or as a Slurm job array.

use anyhow::{Context, Result, bail};
mod args;

use args::{Cli, Command, Which};
use clap::Parser;
use std::io::Write;
use std::path::Path;
use std::process::ExitCode;
use suction_batch::SlurmJob;
use suction_eval::study::{Scenes, picking, ranking};
use suction_eval::{Sweep, SweepConfig, report};
use suction_schema::preset::Origin;

fn main() -> ExitCode {
    match run(Cli::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {}", suction_schema::describe_error(e.as_ref()));
            ExitCode::FAILURE
        }
    }
}

fn log(line: &str) {
    eprintln!("{line}");
}

fn print(line: impl std::fmt::Display) -> Result<()> {
    Ok(writeln!(std::io::stdout(), "{line}")?)
}

impl Which {
    /// Creates or opens the sweep.
    fn open(&self) -> Result<Sweep> {
        let saved = self.out.as_ref().map(|o| o.join(suction_eval::sweep::CONFIG_FILE));
        let (cfg, origin) = suction_schema::preset::resolve::<SweepConfig>(
            self.config.as_deref(),
            self.preset.as_deref(),
            saved.as_deref(),
        )?;
        match (origin, &self.out) {
            // Continuing a sweep: its own record of the dataset, checked against the manifest.
            (Origin::Saved(_), Some(out)) => Ok(Sweep::open(out)?),
            (_, out) => {
                let out = out.clone().unwrap_or_else(|| Path::new("reports").join(&cfg.name));
                Ok(Sweep::create(&out, cfg, &self.data)?)
            }
        }
    }
}

fn levels(s: &str) -> Result<Vec<u8>> {
    suction_eval::picking::parse_levels(s).map_err(|e| anyhow::anyhow!("--levels {e}"))
}

fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Sweep { which, no_report } => {
            if let Some(path) = suction_eval::run_sweep(&which.open()?, !no_report, &mut log)? {
                log(&format!("wrote {}", path.display()));
                print(path.display())?;
            }
        }
        Command::Member { out, index, stop_after } => {
            if Sweep::open(&out)?.run_member(index, stop_after, false, log)?.is_none() {
                log("stopped; run the same command again to continue");
            }
        }
        Command::Report { out } => print(report::write_report(&Sweep::open(&out)?)?.display())?,
        Command::Status { out } => Sweep::open(&out)?.status().iter().try_for_each(print)?,
        Command::Slurm { which, parallel, cpus_per_task, time, extra, submit } => {
            let sweep = which.open()?;
            let exe = std::env::current_exe()?.canonicalize()?;
            let job =
                SlurmJob { name: String::new(), tasks: 0, parallel, cpus_per_task, time, extra };
            if sweep.members().is_empty() {
                bail!("the sweep has no members");
            }
            log(&format!("{} members, one array task each", sweep.members().len()));
            if let Some((jid, rid)) = sweep.slurm_chain(&exe, job, submit)?.submitted {
                print(format!("{jid} {rid}"))?;
                log(&format!("submitted array job {jid} and report job {rid}"));
            }
        }
        Command::Picking(a) => {
            let new = if a.cell.is_some() || a.report_only {
                None
            } else {
                Some(picking::NewPicking {
                    scenes: Scenes {
                        levels: levels(&a.levels)?,
                        per_level: a.episodes,
                        seed: a.seed,
                        typical_meshes: a.typical_meshes,
                        objects: a.objects,
                        premise: !a.no_premise,
                    },
                    planners: suction_eval::picking::parse_planners(&a.planners)
                        .map_err(|e| anyhow::anyhow!("--planners: {e}"))?,
                    all_planners: a.planners.trim() == "all",
                    model: a.model,
                    episode: match &a.episode {
                        Some(path) => {
                            let text = std::fs::read_to_string(path)
                                .with_context(|| format!("--episode {}", path.display()))?;
                            let e: suction_picking::EpisodeConfig = toml::from_str(&text)
                                .with_context(|| {
                                    format!("--episode {}: not episode settings", path.display())
                                })?;
                            if let Some(problem) = e.problem() {
                                anyhow::bail!("--episode {}: {problem}", path.display());
                            }
                            Some(e)
                        }
                        None => None,
                    },
                })
            };
            let bench = picking::bench(&a.out, new.as_ref(), &mut log)?;
            if a.slurm {
                let exe = std::env::current_exe()?.canonicalize()?;
                let device = a.device.to_string();
                let chain = suction_eval::picking::slurm_chain(
                    &bench, &exe, &device, a.time, a.extra, a.submit,
                )?;
                let dir = chain.array.parent().unwrap_or(&bench.dir).display().to_string();
                log(&format!(
                    "{} cells (level × planner), one array task each: {dir}",
                    bench.cells().len()
                ));
                if let Some((jid, rid)) = chain.submitted {
                    print(format!("{jid} {rid}"))?;
                }
                return Ok(());
            }
            let work = match (a.cell, a.report_only) {
                (Some(c), _) => picking::Work::Cell(c),
                (None, true) => picking::Work::ReportOnly,
                (None, false) => picking::Work::All,
            };
            if let Some(path) = picking::run(&bench, work, a.device, &mut log)? {
                print(path.display())?;
            }
        }
        Command::Ranking(a) => {
            let study = ranking::RankingStudy {
                scenes: Scenes {
                    levels: levels(&a.levels)?,
                    per_level: a.scenes,
                    seed: a.seed,
                    typical_meshes: a.typical_meshes,
                    objects: a.objects,
                    premise: !a.no_premise,
                },
                model: a.model,
                out: a.out,
                candidates: a.candidates,
                device: a.device,
                robust_offset_mm: a.robust_labels_mm,
                oracles_mm: (!a.no_oracles).then_some(a.oracles_mm),
            };
            print(ranking::run(&study, &mut log)?)?;
        }
    }
    Ok(())
}
