//! `girl mountain-car replay` and `girl simulate mountain-car`.

use std::fmt::Write as _;
use std::path::PathBuf;

use clap::{Args, Subcommand};
use serde_json::json;

use crate::common::{CliResult, print_json_line, print_out, size_limit};
use crate::simulate::{progress_spinner, write_simulation};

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
        return print_json_line(
            &json!({"position": positions, "velocity": velocities, "terminated_at": terminated_at}),
        );
    }
    let mut o = format!("{:>6} {:>22} {:>22}\n", "step", "position", "velocity");
    for (k, (p, v)) in positions.iter().zip(&velocities).enumerate() {
        let _ = writeln!(o, "{k:>6} {p:>22.17} {v:>22.17}");
    }
    match terminated_at {
        Some(k) => {
            let _ = writeln!(o, "goal reached after action {k}");
        }
        None => o.push_str("goal not reached\n"),
    }
    print_out(&o)
}

pub(crate) fn simulate_mountain_car(a: &SimulateMountainCarArgs) -> CliResult<()> {
    use girl_envs::mountain_car::{MAX_EPISODE_STEPS, MountainCar, MountainCarExpert};
    if a.episodes == 0 {
        return Err("--episodes must be at least 1".into());
    }
    let car = MountainCar::paper();
    // Episodes end at the goal or after MAX_EPISODE_STEPS: refuse what could not fit at the
    // worst case (2 state values, 1 action, 49 features per step) before simulating.
    let per_step = 2 + 1 + girl_mdp::Environment::feature_dim(&car);
    size_limit()
        .check(
            || {
                format!(
                    "--episodes {} (up to {MAX_EPISODE_STEPS} steps of {per_step} values each)",
                    a.episodes
                )
            },
            &[a.episodes, MAX_EPISODE_STEPS, per_step],
            8,
        )
        .map_err(|e| e.to_string())?;
    let spinner = progress_spinner(format!("simulating {} episodes", a.episodes));
    let data = car.simulate(&MountainCarExpert::paper(), a.episodes, a.seed);
    spinner.finish_and_clear();
    let data = data.map_err(|e| e.to_string())?;
    // The paper's expert model (docs/method.md §8), to be fitted by maximum likelihood.
    let policy = json!({
        "kind": "gibbs",
        "basis": {"kind": "polynomial", "degree": 1},
        "n_actions": 3,
        "temperature": 1.0,
    });
    let meta = json!({
        "environment": "mountain-car",
        "episodes": a.episodes,
        "seed": a.seed,
        "gamma": girl_envs::mountain_car::MOUNTAIN_CAR_GAMMA,
        "expert_random_action_probability": girl_envs::mountain_car::EXPERT_RANDOM_ACTION_PROBABILITY,
        "features": "7x7 Gaussian RBFs, position-major (docs/method.md §8)",
        "version": env!("CARGO_PKG_VERSION"),
    });
    write_simulation(
        &a.out,
        &data,
        &serde_json::to_string_pretty(&policy).map_err(|e| e.to_string())?,
        meta,
    )?;
    let terminal = data.terminal().iter().filter(|t| **t).count();
    if a.json {
        print_json_line(&json!({"out": a.out, "episodes": a.episodes,
                                "steps": data.total_steps(), "terminal_episodes": terminal}))
    } else {
        print_out(&format!(
            "wrote {} episodes ({} steps, {} reached the goal) to {}/{{demos.csv, policy.json, meta.json}}\n",
            a.episodes,
            data.total_steps(),
            terminal,
            a.out.display()
        ))
    }
}
