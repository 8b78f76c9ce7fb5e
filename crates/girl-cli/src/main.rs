//! `girl`: gradient inverse reinforcement learning on your own demonstrations.
//!
//! Run `girl --help`; the file formats are in `docs/formats.md`. Each subcommand lives in its own
//! module; this file only parses the command line and reports errors.

use std::process::ExitCode;

use clap::{Parser, Subcommand};

#[macro_use]
mod common;
mod cluster;
mod fit;
mod jacobian;
mod lqr;
mod mountain_car;
mod simulate;

use lqr::LqrCommand;
use mountain_car::MountainCarCommand;
use simulate::SimulateCommand;

/// Gradient inverse reinforcement learning (Pirotta & Restelli, AAAI 2016).
#[derive(Parser, Debug)]
#[command(name = "girl", version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Simulate expert demonstrations.
    #[command(subcommand)]
    Simulate(SimulateCommand),
    /// Exact quantities of the multi-objective LQR.
    #[command(subcommand)]
    Lqr(LqrCommand),
    /// Estimate the per-feature policy-gradient Jacobian D from demonstrations.
    Jacobian(jacobian::JacobianArgs),
    /// Recover reward weights from demonstrations or gradient samples (PGIRL, GIRL, Σ-GIRL).
    Fit(fit::FitArgs),
    /// Group agents by the intention (reward weights) they pursue (Σ-GIRL EM clustering).
    Cluster(cluster::ClusterArgs),
    /// The classic mountain car.
    #[command(subcommand, name = "mountain-car")]
    MountainCar(MountainCarCommand),
}

fn main() -> ExitCode {
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        Err(e) => {
            let code = if e.use_stderr() { 2 } else { 0 };
            let _ = e.print();
            return ExitCode::from(code);
        }
    };
    let result = match &cli.command {
        Command::Simulate(SimulateCommand::Lqr(a)) => simulate::simulate_lqr(a),
        Command::Lqr(LqrCommand::Exact(a)) => lqr::lqr_exact(a),
        Command::Lqr(LqrCommand::Expert(a)) => lqr::lqr_expert(a),
        Command::Jacobian(a) => jacobian::jacobian_command(a),
        Command::Fit(a) => fit::fit_command(a),
        Command::Cluster(a) => cluster::cluster_command(a),
        Command::MountainCar(MountainCarCommand::Replay(a)) => mountain_car::replay_command(a),
        Command::Simulate(SimulateCommand::MountainCar(a)) => {
            mountain_car::simulate_mountain_car(a)
        }
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(msg) => {
            eprintln!("error: {msg}");
            ExitCode::FAILURE
        }
    }
}
