//! `girl mountain-car replay` and `girl simulate mountain-car`.

use std::fs::File;
use std::path::PathBuf;

use clap::{Args, Subcommand};
use girl_mdp::formats::write_demonstrations_csv;
use serde_json::json;

use crate::common::{CliResult, write_out};

#[derive(Subcommand, Debug)]
pub(crate) enum MountainCarCommand {
    /// The state after each action of a sequence, from a start state (classic dynamics).
    Replay(ReplayArgs),
}

#[derive(Args, Debug)]
pub(crate) struct ReplayArgs {
    /// Start state `P,V`.
    #[arg(
        long,
        value_delimiter = ',',
        allow_hyphen_values = true,
        required = true
    )]
    pub(crate) start: Vec<f64>,
    /// Actions (0 = push left, 1 = none, 2 = push right), comma-separated.
    #[arg(long, value_delimiter = ',', required = true)]
    pub(crate) actions: Vec<usize>,
    /// Print JSON on stdout.
    #[arg(long)]
    pub(crate) json: bool,
}

#[derive(Args, Debug)]
pub(crate) struct SimulateMountainCarArgs {
    /// Number of expert episodes (each ends at the goal or after 300 steps).
    #[arg(long)]
    pub(crate) episodes: usize,
    /// Seed of the simulation.
    #[arg(long)]
    pub(crate) seed: u64,
    /// Output directory (demos.csv with the 49 RBF reward features, policy.json, meta.json).
    #[arg(long)]
    pub(crate) out: PathBuf,
    /// Print a JSON summary on stdout.
    #[arg(long)]
    pub(crate) json: bool,
}

pub(crate) fn replay_command(a: &ReplayArgs) -> CliResult<()> {
    let [p, v] = a.start[..] else {
        return Err(format!("--start needs two numbers P,V, got {}", a.start.len()).into());
    };
    let (positions, velocities, terminated_at) =
        girl_envs::mountain_car::replay((p, v), &a.actions).map_err(|e| e.to_string())?;
    if a.json {
        println!(
            "{}",
            json!({"position": positions, "velocity": velocities, "terminated_at": terminated_at})
        );
    } else {
        println!("{:>6} {:>22} {:>22}", "step", "position", "velocity");
        for (k, (p, v)) in positions.iter().zip(&velocities).enumerate() {
            println!("{k:>6} {p:>22.17} {v:>22.17}");
        }
        match terminated_at {
            Some(k) => println!("goal reached after action {k}"),
            None => println!("goal not reached"),
        }
    }
    Ok(())
}

pub(crate) fn simulate_mountain_car(a: &SimulateMountainCarArgs) -> CliResult<()> {
    use girl_envs::mountain_car::{MountainCar, MountainCarExpert};
    if a.episodes == 0 {
        return Err("--episodes must be at least 1".into());
    }
    let car = MountainCar::paper();
    let data = car
        .simulate(&MountainCarExpert::paper(), a.episodes, a.seed)
        .map_err(|e| e.to_string())?;
    std::fs::create_dir_all(&a.out).map_err(|e| format!("{}: {e}", a.out.display()))?;
    let demos = a.out.join("demos.csv");
    let file = File::create(&demos).map_err(|e| format!("{}: {e}", demos.display()))?;
    write_demonstrations_csv(&data, std::io::BufWriter::new(file))
        .map_err(|e| format!("{}: {e}", demos.display()))?;
    // The paper's expert model (docs/method.md §8), to be fitted by maximum likelihood.
    let policy = json!({
        "kind": "gibbs",
        "basis": {"kind": "polynomial", "degree": 1},
        "n_actions": 3,
        "temperature": 1.0,
    });
    write_out(
        &a.out.join("policy.json"),
        &serde_json::to_string_pretty(&policy).map_err(|e| e.to_string())?,
    )?;
    let meta = json!({
        "environment": "mountain-car",
        "episodes": a.episodes,
        "seed": a.seed,
        "gamma": girl_envs::mountain_car::MOUNTAIN_CAR_GAMMA,
        "expert_random_action_probability": girl_envs::mountain_car::EXPERT_RANDOM_ACTION_PROBABILITY,
        "features": "7x7 Gaussian RBFs, position-major (docs/method.md §8)",
        "version": env!("CARGO_PKG_VERSION"),
    });
    write_out(
        &a.out.join("meta.json"),
        &serde_json::to_string_pretty(&meta).map_err(|e| e.to_string())?,
    )?;
    let terminal = data.terminal().iter().filter(|t| **t).count();
    if a.json {
        println!(
            "{}",
            json!({"out": a.out, "episodes": a.episodes, "steps": data.total_steps(),
                   "terminal_episodes": terminal})
        );
    } else {
        println!(
            "wrote {} episodes ({} steps, {} reached the goal) to {}/{{demos.csv, policy.json, meta.json}}",
            a.episodes,
            data.total_steps(),
            terminal,
            a.out.display()
        );
    }
    Ok(())
}
