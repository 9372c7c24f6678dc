//! `suction`: the command-line face of the toolkit. Argument parsing and error printing
//! only; the work is done by the library crates.

mod dataset;
mod explain;
mod meshes;
mod plan;
mod scene;

use clap::{Parser, Subcommand};
use std::process::ExitCode;

/// Suction-grasp datasets (meshes → scenes → grasps → labelled examples) and grasp planning.
///
/// Labels follow grasp-metric.md (the conical-spring seal and the wrench QP of the CNNB-CL
/// paper); see docs/metric.md in the repository for the explanation.
#[derive(Parser)]
#[command(name = "suction", version, propagate_version = true, max_term_width = 100)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Evaluate one grasp and show why it got its label.
    ///
    /// Prints the quality, each octagon rotation's seal verdict with the failing check, and
    /// for sealed rotations the QP weights, wrench and slacks (from both QP solvers).
    ///
    /// Example: suction explain --mesh sphere_r40 --center 0,0 --radius-mm 20
    Explain(explain::Args),
    /// List, check, export or download meshes.
    #[command(subcommand)]
    Meshes(meshes::Command),
    /// Generate a dataset (or a shard range of it) into Parquet shards; resumes.
    ///
    /// Re-running skips shards that verify and regenerates missing or corrupt ones; a
    /// different config in the same folder is refused. When every shard is done, writes
    /// _manifest.json and _SUCCESS.
    ///
    /// Examples:
    ///   suction generate                                   # default preset into shards/default
    ///   suction generate --preset tiny --out /tmp/tiny
    ///   suction generate --out shards/default --task 3 --tasks 16   # one batch task's share
    Generate(dataset::GenerateArgs),
    /// Check every shard of a dataset folder and write _manifest.json and _SUCCESS (after
    /// separate batch jobs).
    Finalize(dataset::OutArg),
    /// Re-check a finished dataset: manifest, every shard's hash, footer and (without --quick)
    /// rows. Exits non-zero naming each bad shard.
    Verify(dataset::VerifyArgs),
    /// Rename the side files of a dataset folder written before they were prefixed with `_`
    /// (so that pandas, pyarrow, polars and DuckDB read the folder as it is).
    Migrate(dataset::MigrateArgs),
    /// Sealed share, quality quantiles and histogram per mesh (sampling-weighted).
    Stats(dataset::StatsArgs),
    /// Write (and with --submit, submit) a Slurm job array that generates the dataset, and a
    /// dependent job that finalizes and verifies it.
    Slurm(dataset::SlurmArgs),
    /// Plan a suction grasp on a point cloud or depth image (the paper's Algorithm 2).
    ///
    /// Samples candidates on the objects above the table, crops each into the dataset's
    /// 11×11×3 patch, scores them (a trained model, or a baseline), smooths, ranks and selects
    /// one with the current strategy. Prints the grasp and the step timings.
    ///
    /// Examples:
    ///   suction plan --cloud s/cloud.ply --model runs/default --radius-mm 20 --out plan.json --png plan.png
    ///   suction plan --depth s/depth.png --intrinsics s/intrinsics.json --scorer plane-fit
    ///   suction plan --cloud s/cloud.ply --state loop.json --out plan.json   # a robot loop…
    ///   suction plan --feedback failed --state loop.json                     # …reports a failure
    Plan(Box<plan::Args>),
    /// Make and render picking scenes (the planner's test inputs, the benchmark's scenes).
    #[command(subcommand)]
    Scene(scene::Command),
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Explain(a) => explain::run(a),
        Command::Meshes(c) => meshes::run(c),
        Command::Generate(a) => dataset::generate(a),
        Command::Finalize(a) => dataset::finalize(a),
        Command::Verify(a) => dataset::verify(a),
        Command::Migrate(a) => dataset::migrate(a),
        Command::Stats(a) => dataset::stats(a),
        Command::Slurm(a) => dataset::slurm_cmd(a),
        Command::Plan(a) => plan::run(*a),
        Command::Scene(c) => scene::run(c),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {}", suction_schema::describe_error(e.as_ref()));
            ExitCode::FAILURE
        }
    }
}
