//! `suction`: the command-line face of the toolkit. Argument parsing and error printing
//! only; the work is done by the library crates.

mod explain;
mod meshes;

use clap::{Parser, Subcommand};
use std::process::ExitCode;

/// Suction-grasp datasets: meshes → scenes → grasps → labelled examples.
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
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Explain(a) => explain::run(a),
        Command::Meshes(c) => meshes::run(c),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
