//! `girl`: gradient inverse reinforcement learning on your own demonstrations.
//!
//! Run `girl --help`; the file formats are in `docs/formats.md`. Each subcommand lives in its own
//! module; this file only parses the command line and reports errors.

use std::io::Write as _;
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

/// The exit statuses, shown by `girl --help` (and in docs/formats.md).
const AFTER_HELP: &str = "\
Exit status:
  0  success (also when the reader of stdout stops early, e.g. `girl ... | head`)
  1  bad input or a failed computation: a file that cannot be read or is malformed, an
     argument outside its domain (e.g. --std -1), a size over --max-memory, a failed
     estimation or solve, or output that cannot be written (a full disk, stdout closed)
  2  usage error: an unknown subcommand or option, a missing required option, or a value
     that does not parse (e.g. --dim two)
  130, 143  interrupted by SIGINT or SIGTERM (`girl simulate` first removes its unfinished
     output; no command leaves a partial file)

File formats and what every reader guarantees: docs/formats.md.";

/// Gradient inverse reinforcement learning (Pirotta & Restelli, AAAI 2016).
#[derive(Parser, Debug)]
#[command(name = "girl", version, about, long_about = None, after_help = AFTER_HELP)]
struct Cli {
    /// Memory limit for inputs and generated data, in bytes with an optional suffix K, M, G or T
    /// (binary: 4G = 4 GiB): an input or a simulation whose declared size is larger is refused
    /// before anything is allocated.
    #[arg(
        long,
        global = true,
        value_name = "BYTES",
        value_parser = common::parse_bytes,
        default_value = "4G"
    )]
    max_memory: u64,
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
    common::set_size_limit(girl_mdp::SizeLimit::new(cli.max_memory));
    let result = if common::stdout_was_closed() {
        Err(common::CliError::StdoutClosed)
    } else {
        run(&cli.command)
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        // The reader of stdout went away (`| head`): stop quietly, as a filter does.
        Err(common::CliError::Output(e)) if e.kind() == std::io::ErrorKind::BrokenPipe => {
            ExitCode::SUCCESS
        }
        Err(msg) => {
            // eprintln! would panic if stderr cannot be written.
            let _ = writeln!(std::io::stderr(), "error: {msg}");
            ExitCode::FAILURE
        }
    }
}

/// Starts rayon's pool, whose threads the estimators use, while the demonstrations load: their
/// creation is a cost of the process, not of the `gradient` stage that would otherwise meet it.
fn start_thread_pool() {
    rayon::spawn(|| {});
}

fn run(command: &Command) -> common::CliResult<()> {
    match command {
        Command::Simulate(SimulateCommand::Lqr(a)) => simulate::simulate_lqr(a),
        Command::Lqr(LqrCommand::Exact(a)) => lqr::lqr_exact(a),
        Command::Lqr(LqrCommand::Expert(a)) => lqr::lqr_expert(a),
        Command::Jacobian(a) => {
            start_thread_pool();
            jacobian::jacobian_command(a)
        }
        Command::Fit(a) => {
            start_thread_pool();
            fit::fit_command(a)
        }
        Command::Cluster(a) => cluster::cluster_command(a),
        Command::MountainCar(MountainCarCommand::Replay(a)) => mountain_car::replay_command(a),
        Command::Simulate(SimulateCommand::MountainCar(a)) => {
            mountain_car::simulate_mountain_car(a)
        }
    }
}
