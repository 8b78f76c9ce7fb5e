//! `girl`: gradient inverse reinforcement learning on your own demonstrations.
//!
//! Run `girl --help`; the file formats are in `docs/formats.md`.

use std::fs::File;
use std::io::BufReader;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

use clap::{Args, Parser, Subcommand};
use faer::Mat;
use girl_envs::{Horizon, InitialState, Lqr};
use girl_experiments::policy_file::{BuiltPolicy, LoadedPolicy, PolicySpec};
use girl_gradient::Estimator;
use girl_mdp::Dataset;
use girl_mdp::formats::{
    read_demonstrations_csv, read_demonstrations_npz, write_demonstrations_csv,
};
use girl_policy::{GaussianPolicy, MeanModel};
use serde_json::{Value, json};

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
    Jacobian(JacobianArgs),
    /// Recover reward weights from demonstrations (PGIRL or GIRL).
    Fit(FitArgs),
    /// The classic mountain car.
    #[command(subcommand, name = "mountain-car")]
    MountainCar(MountainCarCommand),
}

#[derive(Subcommand, Debug)]
enum MountainCarCommand {
    /// The state after each action of a sequence, from a start state (classic dynamics).
    Replay(ReplayArgs),
}

#[derive(Args, Debug)]
struct ReplayArgs {
    /// Start state `P,V`.
    #[arg(
        long,
        value_delimiter = ',',
        allow_hyphen_values = true,
        required = true
    )]
    start: Vec<f64>,
    /// Actions (0 = push left, 1 = none, 2 = push right), comma-separated.
    #[arg(long, value_delimiter = ',', required = true)]
    actions: Vec<usize>,
    /// Print JSON on stdout.
    #[arg(long)]
    json: bool,
}

#[derive(Args, Debug)]
struct SimulateMountainCarArgs {
    /// Number of expert episodes (each ends at the goal or after 300 steps).
    #[arg(long)]
    episodes: usize,
    /// Seed of the simulation.
    #[arg(long)]
    seed: u64,
    /// Output directory (demos.csv with the 49 RBF reward features, policy.json, meta.json).
    #[arg(long)]
    out: PathBuf,
    /// Print a JSON summary on stdout.
    #[arg(long)]
    json: bool,
}

#[derive(Subcommand, Debug)]
enum SimulateCommand {
    /// Demonstrations of the LQR expert optimal for --weights (writes demos.csv, policy.json,
    /// meta.json into --out).
    Lqr(SimulateLqrArgs),
    /// Demonstrations of the mountain-car expert (push in the direction of motion, random action
    /// with probability 0.1; starts p ~ U[-1.2, -0.9], v ~ U[-0.07, 0]).
    #[command(name = "mountain-car")]
    MountainCar(SimulateMountainCarArgs),
}

#[derive(Args, Debug)]
struct LqrSettings {
    /// State (= action = objective) dimension.
    #[arg(long)]
    dim: usize,
    /// Discount factor γ.
    #[arg(long, default_value_t = 0.9, allow_hyphen_values = true)]
    gamma: f64,
    /// Every component of the initial state is fixed at this value.
    #[arg(long, default_value_t = -10.0, allow_hyphen_values = true)]
    s0: f64,
    /// Standard deviation of the Gaussian policy (covariance std² I).
    #[arg(long, default_value_t = 1.0, allow_hyphen_values = true)]
    std: f64,
}

#[derive(Args, Debug)]
struct SimulateLqrArgs {
    #[command(flatten)]
    lqr: LqrSettings,
    /// Expert weights on the simplex, comma-separated (one per objective).
    #[arg(
        long,
        value_delimiter = ',',
        allow_hyphen_values = true,
        required = true
    )]
    weights: Vec<f64>,
    /// Number of episodes.
    #[arg(long)]
    episodes: usize,
    /// Seed of the simulation.
    #[arg(long)]
    seed: u64,
    /// Output directory.
    #[arg(long)]
    out: PathBuf,
    /// Steps per episode.
    #[arg(long, default_value_t = 50)]
    horizon: usize,
    /// Draw each initial-state component from U[-H, H] per episode instead of --s0.
    #[arg(long, value_name = "H", allow_hyphen_values = true)]
    s0_uniform: Option<f64>,
    /// Print a JSON summary on stdout.
    #[arg(long)]
    json: bool,
}

#[derive(Subcommand, Debug)]
enum LqrCommand {
    /// Exact values J_1..J_q and Jacobian dJ/dθ of a diagonal Gaussian policy.
    Exact(LqrExactArgs),
    /// The expert's gains: the discounted-Riccati optimal diagonal gain for --weights.
    Expert(LqrExpertArgs),
}

#[derive(Args, Debug)]
struct LqrExactArgs {
    #[command(flatten)]
    lqr: LqrSettings,
    /// Diagonal gains k_1..k_n (a_j = k_j s_j), comma-separated.
    #[arg(
        long,
        value_delimiter = ',',
        allow_hyphen_values = true,
        required = true
    )]
    gains: Vec<f64>,
    /// Horizon: a number of steps or `inf`.
    #[arg(long, default_value = "50")]
    horizon: String,
    /// Print JSON on stdout.
    #[arg(long)]
    json: bool,
}

#[derive(Args, Debug)]
struct LqrExpertArgs {
    /// State (= action = objective) dimension.
    #[arg(long)]
    dim: usize,
    /// Weights on the simplex, comma-separated.
    #[arg(
        long,
        value_delimiter = ',',
        allow_hyphen_values = true,
        required = true
    )]
    weights: Vec<f64>,
    /// Discount factor γ.
    #[arg(long, default_value_t = 0.9, allow_hyphen_values = true)]
    gamma: f64,
    /// Print JSON on stdout.
    #[arg(long)]
    json: bool,
}

#[derive(Args, Debug)]
struct JacobianArgs {
    /// Demonstrations (.csv or .npz).
    #[arg(long)]
    demos: PathBuf,
    /// Policy file (JSON); without "theta" the parameters are fitted by maximum likelihood.
    #[arg(long)]
    policy: PathBuf,
    /// Estimator: r, rb, g, gb or enac.
    #[arg(long)]
    estimator: String,
    /// Discount factor γ in (0, 1].
    #[arg(long, default_value_t = 0.9, allow_hyphen_values = true)]
    gamma: f64,
    /// Print JSON on stdout.
    #[arg(long)]
    json: bool,
}

#[derive(Args, Debug)]
struct FitArgs {
    /// Demonstrations (.csv or .npz).
    #[arg(long)]
    demos: PathBuf,
    /// Policy file (JSON); without "theta" the parameters are fitted by maximum likelihood.
    #[arg(long)]
    policy: PathBuf,
    /// Estimator: r, rb, g, gb or enac.
    #[arg(long)]
    estimator: String,
    /// Solver: pgirl or girl.
    #[arg(long, default_value = "pgirl")]
    solver: String,
    /// Discount factor γ in (0, 1].
    #[arg(long, default_value_t = 0.9, allow_hyphen_values = true)]
    gamma: f64,
    /// PGIRL's choice within a null space of dimension > 1 (q > d, few episodes): `sparsest`
    /// (the paper's ℓ½ member) or `max-expert-value` (maximize the expert's discounted feature
    /// expectation, settings.md §8).
    #[arg(long, default_value = "sparsest")]
    selection: String,
    /// GIRL mode: `fast` (QP on the cached Jacobian) or `reestimate` (paper-faithful search that
    /// re-estimates the gradient at every evaluation).
    #[arg(long, default_value = "fast")]
    girl_mode: String,
    /// Evaluation cap of the paper-faithful GIRL search.
    #[arg(long, default_value_t = 500)]
    max_evals: usize,
    /// Confidence δ of the data-driven Theorem 2 bound (the bound holds with probability 1 − δ).
    #[arg(long, default_value_t = girl_solve::DEFAULT_CONFIDENCE_DELTA)]
    delta: f64,
    /// Print the results record (JSON) on stdout.
    #[arg(long)]
    json: bool,
}

type CliResult<T> = Result<T, String>;

/// Runs `$e` with `$p` bound to the concrete policy inside a [`LoadedPolicy`] (the policy
/// traits have generic methods, so there is no `dyn DifferentiablePolicy`).
macro_rules! with_policy {
    ($loaded:expr, $p:ident => $e:expr) => {
        match $loaded {
            LoadedPolicy::Gaussian($p) => $e,
            LoadedPolicy::Gibbs($p) => $e,
        }
    };
}

fn check_gamma(gamma: f64) -> CliResult<()> {
    if gamma > 0.0 && gamma <= 1.0 {
        Ok(())
    } else {
        Err(format!("--gamma must be in (0, 1], got {gamma}"))
    }
}

fn check_simplex(weights: &[f64], dim: usize) -> CliResult<()> {
    if weights.len() != dim {
        return Err(format!(
            "--weights has {} entries but --dim is {dim}",
            weights.len()
        ));
    }
    if let Some(w) = weights.iter().find(|w| !w.is_finite() || **w < 0.0) {
        return Err(format!(
            "--weights must be on the simplex (non-negative, summing to 1); found {w}"
        ));
    }
    let sum: f64 = weights.iter().sum();
    if (sum - 1.0).abs() > 1e-9 {
        return Err(format!(
            "--weights must be on the simplex (summing to 1); they sum to {sum}"
        ));
    }
    Ok(())
}

fn build_lqr(s: &LqrSettings, horizon: usize, initial: InitialState) -> CliResult<Lqr> {
    check_gamma(s.gamma)?;
    if s.dim == 0 {
        return Err("--dim must be at least 1".into());
    }
    Lqr::builder(s.dim)
        .gamma(s.gamma)
        .horizon(horizon)
        .initial_state(initial)
        .build()
        .map_err(|e| e.to_string())
}

fn matrix_rows(m: &Mat<f64>) -> Vec<Vec<f64>> {
    (0..m.nrows())
        .map(|i| (0..m.ncols()).map(|j| m[(i, j)]).collect())
        .collect()
}

fn format_row(values: &[f64]) -> String {
    values
        .iter()
        .map(|v| format!("{v:>14.6e}"))
        .collect::<Vec<_>>()
        .join(" ")
}

fn write_out(path: &Path, contents: &str) -> CliResult<()> {
    std::fs::write(path, contents).map_err(|e| format!("{}: {e}", path.display()))
}

fn simulate_lqr(a: &SimulateLqrArgs) -> CliResult<()> {
    check_simplex(&a.weights, a.lqr.dim)?;
    if a.episodes == 0 {
        return Err("--episodes must be at least 1".into());
    }
    let initial = match a.s0_uniform {
        Some(h) if h > 0.0 && h.is_finite() => InitialState::Uniform { half_width: h },
        Some(h) => return Err(format!("--s0-uniform must be positive, got {h}")),
        None => InitialState::Fixed(vec![a.lqr.s0; a.lqr.dim]),
    };
    let lqr = build_lqr(&a.lqr, a.horizon, initial)?;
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

fn parse_horizon(text: &str) -> CliResult<Horizon> {
    match text {
        "inf" | "infinite" => Ok(Horizon::Infinite),
        t => t
            .parse::<usize>()
            .ok()
            .filter(|&h| h > 0)
            .map(Horizon::Finite)
            .ok_or_else(|| {
                format!("--horizon must be a positive number of steps or 'inf', got '{t}'")
            }),
    }
}

fn lqr_exact(a: &LqrExactArgs) -> CliResult<()> {
    let horizon = parse_horizon(&a.horizon)?;
    if a.gains.len() != a.lqr.dim {
        return Err(format!(
            "--gains has {} entries but --dim is {}",
            a.gains.len(),
            a.lqr.dim
        ));
    }
    let steps = match horizon {
        Horizon::Finite(t) => t,
        Horizon::Infinite => 50,
    };
    let lqr = build_lqr(
        &a.lqr,
        steps,
        InitialState::Fixed(vec![a.lqr.s0; a.lqr.dim]),
    )?;
    let policy = GaussianPolicy::isotropic(
        MeanModel::Diagonal { dim: a.lqr.dim },
        a.gains.clone(),
        a.lqr.std,
    )
    .map_err(|e| e.to_string())?;
    let values = lqr
        .exact_values(&policy, horizon)
        .map_err(|e| e.to_string())?;
    let jac = lqr
        .exact_jacobian(&policy, horizon)
        .map_err(|e| e.to_string())?;
    if a.json {
        println!(
            "{}",
            json!({"values": values, "jacobian": matrix_rows(&jac)})
        );
    } else {
        println!("values J_1..J_q:\n{}", format_row(&values));
        println!("jacobian (rows = parameters k_j, columns = objectives):");
        for row in matrix_rows(&jac) {
            println!("{}", format_row(&row));
        }
    }
    Ok(())
}

fn lqr_expert(a: &LqrExpertArgs) -> CliResult<()> {
    check_simplex(&a.weights, a.dim)?;
    let settings = LqrSettings {
        dim: a.dim,
        gamma: a.gamma,
        s0: -10.0,
        std: 1.0,
    };
    if a.gamma >= 1.0 {
        return Err("--gamma must be below 1 for the (infinite-horizon) Riccati expert".into());
    }
    let lqr = build_lqr(&settings, 50, InitialState::Fixed(vec![-10.0; a.dim]))?;
    let k = lqr.optimal_gain(&a.weights).map_err(|e| e.to_string())?;
    let gains: Vec<f64> = (0..a.dim).map(|j| k[(j, j)]).collect();
    if a.json {
        println!("{}", json!({ "gains": gains }));
    } else {
        println!("gains k_1..k_n:\n{}", format_row(&gains));
    }
    Ok(())
}

/// Reads demonstrations, choosing the format by extension (`.npz`, otherwise CSV).
fn load_demos(path: &Path) -> CliResult<Dataset> {
    let name = path.display().to_string();
    let file = File::open(path).map_err(|e| format!("{name}: {e}"))?;
    let is_npz = path
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("npz"));
    let result = if is_npz {
        read_demonstrations_npz(BufReader::new(file), &name)
    } else {
        read_demonstrations_csv(BufReader::new(file), &name)
    };
    result.map_err(|e| e.to_string())
}

fn load_policy_spec(path: &Path) -> CliResult<PolicySpec> {
    let name = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|e| format!("{name}: {e}"))?;
    PolicySpec::from_json(&text, &name).map_err(|e| e.to_string())
}

fn load_policy(path: &Path, data: &Dataset) -> CliResult<BuiltPolicy> {
    let spec = load_policy_spec(path)?;
    spec.build(data, &path.display().to_string())
        .map_err(|e| e.to_string())
}

fn parse_estimator(text: &str) -> CliResult<Estimator> {
    text.parse::<Estimator>()
        .map_err(|_| format!("unknown estimator '{text}' (expected one of r, rb, g, gb, enac)"))
}

fn jacobian_command(a: &JacobianArgs) -> CliResult<()> {
    check_gamma(a.gamma)?;
    let estimator = parse_estimator(&a.estimator)?;
    let data = load_demos(&a.demos)?;
    let built = load_policy(&a.policy, &data)?;
    let est =
        with_policy!(&built.policy, p => girl_gradient::estimate(estimator, &data, p, a.gamma))
            .map_err(|e| format!("{}: {e}", a.demos.display()))?;
    for w in &est.warnings {
        eprintln!("warning: {w}");
    }
    if a.json {
        println!(
            "{}",
            json!({
                "jacobian": matrix_rows(&est.jacobian),
                "stderr": est.stderr.as_ref().map(matrix_rows),
                "n_episodes": est.n_episodes,
                "estimator": estimator.short_name(),
            })
        );
    } else {
        println!(
            "{} episodes, estimator {}; rows = policy parameters, columns = reward features",
            est.n_episodes,
            estimator.short_name()
        );
        println!("jacobian:");
        for row in matrix_rows(&est.jacobian) {
            println!("{}", format_row(&row));
        }
        if let Some(se) = &est.stderr {
            println!("standard errors:");
            for row in matrix_rows(se) {
                println!("{}", format_row(&row));
            }
        }
    }
    Ok(())
}

fn dropped_json(dropped: &[girl_solve::DroppedFeature]) -> Value {
    use girl_solve::DropReason;
    Value::Array(
        dropped
            .iter()
            .map(|f| {
                let (rule, extra) = match f.reason {
                    DropReason::ZeroInData => ("zero_in_data", json!({})),
                    DropReason::ConstantInData { value } => {
                        ("constant_in_data", json!({ "value": value }))
                    }
                    DropReason::LinearlyDependentInData { residual } => (
                        "linearly_dependent_in_data",
                        json!({ "residual": residual }),
                    ),
                    DropReason::ZeroGradient { relative_norm } => {
                        ("zero_gradient", json!({ "relative_norm": relative_norm }))
                    }
                    DropReason::ParallelGradient { kept, cosine } => (
                        "parallel_gradient",
                        json!({ "duplicate_of": kept, "cosine": cosine }),
                    ),
                    _ => ("other", json!({ "detail": format!("{:?}", f.reason) })),
                };
                let mut v = json!({ "index": f.index, "rule": rule });
                if let (Value::Object(m), Value::Object(e)) = (&mut v, extra) {
                    m.extend(e);
                }
                v
            })
            .collect(),
    )
}

fn branch_json(branch: &girl_solve::Branch) -> Value {
    use girl_solve::Branch;
    match branch {
        Branch::SingleFeature => json!({ "kind": "single_feature" }),
        Branch::UniqueNullVector => json!({ "kind": "unique_null_vector" }),
        Branch::MinNormDirection {
            smallest_singular_value,
        } => {
            json!({ "kind": "min_norm_direction", "smallest_singular_value": smallest_singular_value })
        }
        Branch::SparsestMember {
            mode,
            supports_evaluated,
            best_f,
        } => json!({
            "kind": "sparsest_member",
            "mode": format!("{mode:?}").to_lowercase(),
            "supports_evaluated": supports_evaluated,
            "best_f": best_f,
        }),
        Branch::MaxExpertValue {
            expert_value,
            lp_iterations,
        } => {
            json!({ "kind": "max_expert_value", "expert_value": expert_value, "lp_iterations": lp_iterations })
        }
        Branch::MaxExpertValueFallback { infeasibility } => {
            json!({ "kind": "max_expert_value_fallback", "infeasibility": infeasibility })
        }
        other => json!({ "kind": format!("{other:?}") }),
    }
}

fn fit_command(a: &FitArgs) -> CliResult<()> {
    check_gamma(a.gamma)?;
    let estimator = parse_estimator(&a.estimator)?;
    let solver = match a.solver.as_str() {
        "pgirl" | "girl" => a.solver.as_str(),
        other => return Err(format!("unknown solver '{other}' (expected pgirl or girl)")),
    };
    let reestimate = match a.girl_mode.as_str() {
        "fast" => false,
        "reestimate" => true,
        other => {
            return Err(format!(
                "unknown --girl-mode '{other}' (expected fast or reestimate)"
            ));
        }
    };
    if reestimate && solver != "girl" {
        return Err("--girl-mode reestimate needs --solver girl".into());
    }
    if a.max_evals == 0 {
        return Err("--max-evals must be at least 1".into());
    }
    if !(a.delta > 0.0 && a.delta < 1.0) {
        return Err(format!("--delta must be in (0, 1), got {}", a.delta));
    }
    // A spinner on stderr; indicatif hides it when stderr is not a terminal.
    let spinner = indicatif::ProgressBar::new_spinner();
    spinner.enable_steady_tick(std::time::Duration::from_millis(120));
    spinner.set_message("loading demonstrations");
    let t0 = Instant::now();
    let data = load_demos(&a.demos)?;
    let t_load = t0.elapsed().as_secs_f64();
    let t_mle = Instant::now();
    spinner.set_message("building the policy");
    let built = load_policy(&a.policy, &data)?;
    let t_fit_policy = t_mle.elapsed().as_secs_f64();

    let t1 = Instant::now();
    let est =
        with_policy!(&built.policy, p => girl_gradient::estimate(estimator, &data, p, a.gamma))
            .map_err(|e| format!("{}: {e}", a.demos.display()))?;
    let t_gradient = t1.elapsed().as_secs_f64();
    for w in &est.warnings {
        eprintln!("warning: {w}");
    }

    let t2 = Instant::now();
    let (weights, diagnostics, kept) = if solver == "pgirl" {
        let selection = match a.selection.as_str() {
            "sparsest" => girl_solve::NullSpaceSelection::Sparsest,
            "max-expert-value" => girl_solve::NullSpaceSelection::MaxExpertValue {
                mu: girl_solve::expert_feature_expectations(&data, a.gamma)
                    .map_err(|e| e.to_string())?,
            },
            other => {
                return Err(format!(
                    "unknown --selection '{other}' (expected sparsest or max-expert-value)"
                ));
            }
        };
        let r = girl_solve::Pgirl::new()
            .selection(selection)
            .solve_with_data(&est.jacobian, &data)
            .map_err(|e| e.to_string())?;
        let d = &r.diagnostics;
        let diag = json!({
            "kept": d.kept,
            "dropped": dropped_json(&d.dropped),
            "singular_values_d": d.singular_values_d,
            "singular_values_x": d.singular_values_x,
            "rank": d.rank,
            "rank_d": d.rank_d,
            "null_space_dim": d.null_space_dim,
            "residual_norm": d.residual_norm,
            "branch": branch_json(&d.branch),
            "projected": d.projected,
            "raw": d.raw,
            "rank_limited_by_episodes": d.rank_limited_by_episodes,
        });
        (r.weights.clone(), diag, d.kept.clone())
    } else if reestimate {
        let girl = girl_solve::GeneralGirl::new(estimator, a.gamma).max_evaluations(a.max_evals);
        let reward = girl_solve::LinearReward::of(&data);
        let r = with_policy!(&built.policy, p => girl.solve(&data, p, &reward))
            .map_err(|e| e.to_string())?;
        let d = &r.diagnostics;
        let diag = json!({
            "mode": "reestimate",
            "objective": r.objective,
            "evaluations": d.evaluations,
            "cap_hit": d.cap_hit,
            "max_evals": a.max_evals,
            "termination": format!("{:?}", d.termination),
            "gradient": r.gradient,
        });
        let all: Vec<usize> = (0..data.feature_dim()).collect();
        (r.weights.clone(), diag, all)
    } else {
        let r = girl_solve::Girl::new()
            .solve_with_data(&est.jacobian, &data)
            .map_err(|e| e.to_string())?;
        let d = &r.diagnostics;
        let diag = json!({
            "mode": "fast",
            "kept": d.kept,
            "dropped": dropped_json(&d.dropped),
            "objective": r.objective,
            "iterations": d.iterations,
            "termination": format!("{:?}", d.termination),
            "delta": d.delta,
            "gradient_norm": d.gradient_norm,
            "regularized": d.regularized,
        });
        (r.weights.clone(), diag, d.kept.clone())
    };
    let t_solve = t2.elapsed().as_secs_f64();
    spinner.finish_and_clear();

    // Theorem 2 on the kept features, with data-driven radii at confidence 1 − δ.
    let bound = est.covariance.as_ref().and_then(|cov| {
        let kept_cov: Vec<Mat<f64>> = kept.iter().map(|&r| cov[r].clone()).collect();
        let kept_d = Mat::from_fn(est.jacobian.nrows(), kept.len(), |i, j| {
            est.jacobian[(i, kept[j])]
        });
        let eps = girl_solve::data_driven_epsilon(&kept_cov, est.n_episodes, a.delta).ok()?;
        let b = girl_solve::error_bound(&kept_d, &eps).ok()?;
        Some(json!({
            "bound_l2": b.bound,
            "informative": b.informative,
            "epsilon_bar": b.epsilon_bar,
            "epsilons": eps,
            "inradius": b.inradius.radius,
            "degenerate": b.inradius.degenerate,
            "delta": a.delta,
            "assumptions": "expert optimal for a linear reward in these features; per-column \
                            gradient errors bounded by Markov's inequality with a union bound \
                            over the kept features (settings.md §6)",
        }))
    });

    let record = json!({
        "weights": weights,
        "algorithm": solver,
        "estimator": estimator.short_name(),
        "gamma": a.gamma,
        "n_episodes": est.n_episodes,
        "total_steps": data.total_steps(),
        "jacobian": matrix_rows(&est.jacobian),
        "stderr": est.stderr.as_ref().map(matrix_rows),
        "diagnostics": diagnostics,
        "error_bound": bound,
        "warnings": est.warnings,
        "policy": serde_json::to_value(&built.spec).map_err(|e| e.to_string())?,
        "policy_fit": built.fit.map(|f| json!({
            "log_likelihood": f.log_likelihood,
            "iterations": f.iterations,
            "converged": f.converged,
        })),
        "timing_s": {
            "load": t_load,
            "policy_fit": t_fit_policy,
            "gradient": t_gradient,
            "solve": t_solve,
        },
        "version": env!("CARGO_PKG_VERSION"),
    });
    if a.json {
        println!(
            "{}",
            serde_json::to_string_pretty(&record).map_err(|e| e.to_string())?
        );
    } else {
        println!(
            "{solver} with estimator {} on {} episodes ({} steps)",
            estimator.short_name(),
            est.n_episodes,
            data.total_steps()
        );
        println!("{:>8} {:>12}", "feature", "weight");
        for (i, w) in weights.iter().enumerate() {
            println!("{:>8} {:>12.6}", format!("phi{i}"), w);
        }
        if let Some(b) = &record["error_bound"].as_object() {
            println!(
                "Theorem 2 bound on ||w_E - w||_2 (confidence {:.0}%): {:.4}",
                100.0 * (1.0 - a.delta),
                b["bound_l2"].as_f64().unwrap_or(f64::NAN)
            );
        }
        println!(
            "time: load {:.3} s, gradient {:.3} s, solve {:.3} s",
            t_load, t_gradient, t_solve
        );
    }
    Ok(())
}

fn replay_command(a: &ReplayArgs) -> CliResult<()> {
    let [p, v] = a.start[..] else {
        return Err(format!(
            "--start needs two numbers P,V, got {}",
            a.start.len()
        ));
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

fn simulate_mountain_car(a: &SimulateMountainCarArgs) -> CliResult<()> {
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
    // The paper's expert model (settings.md §8), to be fitted by maximum likelihood.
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
        "features": "7x7 Gaussian RBFs, position-major (settings.md §8)",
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
        Command::Simulate(SimulateCommand::Lqr(a)) => simulate_lqr(a),
        Command::Lqr(LqrCommand::Exact(a)) => lqr_exact(a),
        Command::Lqr(LqrCommand::Expert(a)) => lqr_expert(a),
        Command::Jacobian(a) => jacobian_command(a),
        Command::Fit(a) => fit_command(a),
        Command::MountainCar(MountainCarCommand::Replay(a)) => replay_command(a),
        Command::Simulate(SimulateCommand::MountainCar(a)) => simulate_mountain_car(a),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(msg) => {
            eprintln!("error: {msg}");
            ExitCode::FAILURE
        }
    }
}
