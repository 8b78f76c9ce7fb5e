//! `girl simulate lqr`: demonstrations of the LQR expert written to a directory.

use std::fs::File;
use std::path::PathBuf;
use std::time::Instant;

use clap::{Args, Subcommand};
use girl_envs::InitialState;
use girl_experiments::policy_file::PolicySpec;
use girl_mdp::formats::write_demonstrations_csv;
use serde_json::{Value, json};

use crate::common::{CliResult, write_out};
use crate::lqr::{LqrSettings, Objectives, build_lqr};
use crate::mountain_car::SimulateMountainCarArgs;

#[derive(Subcommand, Debug)]
pub(crate) enum SimulateCommand {
    /// Demonstrations of the LQR expert optimal for --weights (writes demos.csv, policy.json,
    /// meta.json into --out). The paper's Fig. 3 setting: --dim 1 --weights 0.4,0.6
    /// --s0-uniform 3.
    Lqr(SimulateLqrArgs),
    /// Demonstrations of the mountain-car expert (push in the direction of motion, random action
    /// with probability 0.1; starts p ~ U[-1.2, -0.9], v ~ U[-0.07, 0]).
    #[command(name = "mountain-car")]
    MountainCar(SimulateMountainCarArgs),
}

#[derive(Args, Debug)]
pub(crate) struct SimulateLqrArgs {
    #[command(flatten)]
    pub(crate) lqr: LqrSettings,
    /// Expert weights on the simplex, comma-separated (one per objective: --dim entries for
    /// the paper's objectives, 2 for --objectives state-action).
    #[arg(
        long,
        value_delimiter = ',',
        allow_hyphen_values = true,
        required = true
    )]
    pub(crate) weights: Vec<f64>,
    /// Number of episodes.
    #[arg(long)]
    pub(crate) episodes: usize,
    /// Seed of the simulation.
    #[arg(long)]
    pub(crate) seed: u64,
    /// Output directory.
    #[arg(long)]
    pub(crate) out: PathBuf,
    /// Steps per episode.
    #[arg(long, default_value_t = 50)]
    pub(crate) horizon: usize,
    /// Draw each initial-state component from U[-H, H] per episode instead of --s0.
    #[arg(long, value_name = "H", allow_hyphen_values = true)]
    pub(crate) s0_uniform: Option<f64>,
    /// Print a JSON summary on stdout.
    #[arg(long)]
    pub(crate) json: bool,
}

pub(crate) fn simulate_lqr(a: &SimulateLqrArgs) -> CliResult<()> {
    let objectives = Objectives::resolve(a.lqr.objectives, a.lqr.dim, a.weights.len());
    objectives.check_weights(&a.weights, a.lqr.dim)?;
    if a.episodes == 0 {
        return Err("--episodes must be at least 1".into());
    }
    let initial = match a.s0_uniform {
        Some(h) if h > 0.0 && h.is_finite() => InitialState::Uniform { half_width: h },
        Some(h) => return Err(format!("--s0-uniform must be positive, got {h}").into()),
        None => InitialState::Fixed(vec![a.lqr.s0; a.lqr.dim]),
    };
    let lqr = build_lqr(&a.lqr, objectives, a.horizon, initial)?;
    let expert = lqr
        .expert_policy(&a.weights, a.lqr.std)
        .map_err(|e| e.to_string())?;
    let start = Instant::now();
    let data = lqr
        .simulate(&expert, a.episodes, a.seed)
        .map_err(|e| e.to_string())?;
    std::fs::create_dir_all(&a.out).map_err(|e| format!("{}: {e}", a.out.display()))?;
    let demos = a.out.join("demos.csv");
    let file = File::create(&demos).map_err(|e| format!("{}: {e}", demos.display()))?;
    write_demonstrations_csv(&data, std::io::BufWriter::new(file))
        .map_err(|e| format!("{}: {e}", demos.display()))?;
    let spec = PolicySpec::from_gaussian(&expert, None).ok_or("unexpected policy model")?;
    let policy_json = serde_json::to_string_pretty(&spec).map_err(|e| e.to_string())?;
    write_out(&a.out.join("policy.json"), &policy_json)?;
    let meta = json!({
        "environment": "lqr",
        "dim": a.lqr.dim,
        "objectives": objectives.name(),
        "n_objectives": objectives.count(a.lqr.dim),
        "weights": a.weights,
        "episodes": a.episodes,
        "horizon": a.horizon,
        "gamma": a.lqr.gamma,
        "s0": if a.s0_uniform.is_some() { Value::Null } else { json!(a.lqr.s0) },
        "s0_uniform": a.s0_uniform,
        "std": a.lqr.std,
        "seed": a.seed,
        "version": env!("CARGO_PKG_VERSION"),
    });
    let meta_text = serde_json::to_string_pretty(&meta).map_err(|e| e.to_string())?;
    write_out(&a.out.join("meta.json"), &meta_text)?;
    if a.json {
        println!(
            "{}",
            json!({"out": a.out, "episodes": a.episodes, "steps": data.total_steps(),
                   "gains": girl_policy::DifferentiablePolicy::params(&expert),
                   "elapsed_s": start.elapsed().as_secs_f64()})
        );
    } else {
        println!(
            "wrote {} episodes ({} steps) to {}/{{demos.csv, policy.json, meta.json}}",
            a.episodes,
            data.total_steps(),
            a.out.display()
        );
    }
    Ok(())
}
