//! `girl cluster`: IRL about multiple intentions (docs/method.md §11.4). Each agent is a file of
//! per-episode gradient samples (`--gradients`) or demonstrations with their policy
//! (`--agent DEMOS:POLICY`); `girl_solve::IntentionClustering` groups the agents by the reward
//! they pursue, each agent's Σ-GIRL loss serving as its likelihood under a cluster's weights.
//! Also the reader of gradient-sample files that `girl fit --gradients` uses.

use std::fmt::Write as _;
use std::fs::File;
use std::io::BufReader;
use std::path::{Path, PathBuf};

use clap::Args;
use girl_gradient::{CovarianceEstimator, GradientSamples};
use girl_mdp::formats::{read_gradients_npy_with_limit, read_gradients_npz_with_limit};
use girl_solve::record::ClusterRecord;
use girl_solve::{ClusteringResult, IntentionAgent, IntentionClustering, SolveError};

use crate::common::{
    CliError, CliResult, blame_policy, load_demos, load_policy, parse_estimator, print_json,
    print_out, resolve_gamma, size_limit, warn,
};
use crate::fit::parse_covariance;

#[derive(Args, Debug)]
pub(crate) struct ClusterArgs {
    /// Number of intentions K (between 1 and the number of agents).
    #[arg(long)]
    pub(crate) clusters: usize,
    /// One agent's per-episode gradient samples: a NumPy .npy (or .npz) array N x d x q
    /// (docs/formats.md); repeat the flag, or list several files, one per agent.
    #[arg(long, num_args = 1.., required_unless_present = "agent", conflicts_with = "agent")]
    pub(crate) gradients: Vec<PathBuf>,
    /// One agent as DEMOS:POLICY (demonstrations .csv/.npz and its policy file, split at the
    /// last ':'); repeat the flag, or list several, one per agent.
    #[arg(long, num_args = 1.., value_name = "DEMOS:POLICY")]
    pub(crate) agent: Vec<String>,
    /// Estimator of each --agent's gradient: r, rb, g, gb or enac.
    #[arg(long, default_value = "gb")]
    pub(crate) estimator: String,
    /// Discount γ for every --agent (else each agent's stored one, as in girl fit).
    #[arg(long, allow_hyphen_values = true)]
    pub(crate) gamma: Option<f64>,
    /// Covariance of each agent's vec(D): sample, diagonal or ledoit-wolf (docs/method.md
    /// §11.1). Ledoit-Wolf by default: with N ≤ d·q episodes the sample covariance is singular.
    #[arg(long, default_value = "ledoit-wolf")]
    pub(crate) covariance: String,
    /// Rotates which agents seed the deterministic EM restarts.
    #[arg(long, default_value_t = 0)]
    pub(crate) seed: u64,
    /// Number of deterministic EM restarts.
    #[arg(long, default_value_t = 5)]
    pub(crate) restarts: usize,
    /// Temperature λ of the soft assignments exp(−L/λ).
    #[arg(long, default_value_t = 1.0)]
    pub(crate) temperature: f64,
    /// EM iteration cap.
    #[arg(long, default_value_t = 100)]
    pub(crate) max_iterations: usize,
    /// EM stops when no soft assignment changes by more than this.
    #[arg(long, default_value_t = 1e-7)]
    pub(crate) tolerance: f64,
    /// Print the clustering record (JSON) on stdout.
    #[arg(long)]
    pub(crate) json: bool,
}

/// Reads per-episode gradient samples `N × d × q` from a `.npz` (by extension) or `.npy` file,
/// within the run's memory limit (`--max-memory`): a larger file is an error before its values
/// are decoded.
pub(crate) fn load_gradients(path: &Path) -> CliResult<GradientSamples> {
    let name = path.display().to_string();
    let file = File::open(path).map_err(|source| CliError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let is_npz = path
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("npz"));
    let array = if is_npz {
        read_gradients_npz_with_limit(BufReader::new(file), &name, size_limit())?
    } else {
        read_gradients_npy_with_limit(BufReader::new(file), &name, size_limit())?
    };
    GradientSamples::from_ndq(array.n, array.d, array.q, array.values).map_err(|source| {
        CliError::Gradient {
            demos: name,
            source,
        }
    })
}

/// The agent of one `DEMOS:POLICY`: its Jacobian and the full covariance of `vec(D)` by
/// `covariance` from one estimator pass.
fn agent_from_demos(
    spec: &str,
    a: &ClusterArgs,
    covariance: CovarianceEstimator,
) -> CliResult<IntentionAgent> {
    let Some((demos, policy)) = spec
        .rsplit_once(':')
        .filter(|(d, p)| !d.is_empty() && !p.is_empty())
    else {
        return Err(
            format!("--agent '{spec}' must be DEMOS:POLICY (two files joined by ':')").into(),
        );
    };
    let estimator = parse_estimator(&a.estimator)?;
    let (demos_path, policy_path) = (Path::new(demos), Path::new(policy));
    let loaded = load_demos(demos_path)?;
    let (gamma, _) = resolve_gamma(a.gamma, demos_path, &loaded)?;
    let built = load_policy(policy_path, &loaded.data, demos_path)?;
    let demos = demos.to_string();
    with_policy!(&built.policy, p => IntentionAgent::from_demonstrations(
        estimator,
        &loaded.data,
        p,
        gamma,
        covariance,
    ))
    .map_err(|e| {
        let non_finite = e.is_non_finite();
        let error = match e {
            // The estimation's errors read as `girl jacobian`'s, the agent's as the solver's.
            SolveError::Gradient(source) => CliError::Gradient { demos, source },
            source => CliError::Solve { demos, source },
        };
        blame_policy(error, non_finite, &built, &loaded.data, policy_path)
    })
}

pub(crate) fn cluster_command(a: &ClusterArgs) -> CliResult<()> {
    let covariance = parse_covariance(&a.covariance)?;
    if let Some(g) = a.gamma {
        crate::common::check_gamma(g)?;
    }
    if !a.gradients.is_empty() && a.gamma.is_some() {
        return Err("--gamma applies to --agent, not to --gradients".into());
    }
    let mut names = Vec::new();
    let mut agents = Vec::new();
    for path in &a.gradients {
        let samples = load_gradients(path)?;
        let name = path.display().to_string();
        let agent = IntentionAgent::from_samples(&samples, covariance).map_err(|source| {
            CliError::Solve {
                demos: name.clone(),
                source,
            }
        })?;
        agents.push(agent);
        names.push(name);
    }
    for spec in &a.agent {
        agents.push(agent_from_demos(spec, a, covariance)?);
        names.push(spec.clone());
    }
    if let Some(j) = (1..agents.len()).find(|&j| agents[j].n_features() != agents[0].n_features()) {
        return Err(format!(
            "{} has {} reward features but {} has {}: every agent needs the same features",
            names[j],
            agents[j].n_features(),
            names[0],
            agents[0].n_features()
        )
        .into());
    }
    if a.clusters == 0 || a.clusters > agents.len() {
        return Err(format!(
            "--clusters must be between 1 and the number of agents ({}), got {}",
            agents.len(),
            a.clusters
        )
        .into());
    }
    let result = IntentionClustering::new(a.clusters)
        .seed(a.seed)
        .restarts(a.restarts)
        .temperature(a.temperature)
        .max_iterations(a.max_iterations)
        .tolerance(a.tolerance)
        .fit(&agents)
        .map_err(|e| CliError::Message(format!("clustering: {e}")))?;
    for w in &result.warnings {
        warn(w);
    }
    if a.json {
        print_json(&ClusterRecord::new(&names, covariance, &result))
    } else {
        print_out(&describe(&result, &names, covariance))
    }
}

fn describe(r: &ClusteringResult, names: &[String], covariance: CovarianceEstimator) -> String {
    let mut o = String::new();
    let _ = writeln!(
        o,
        "{} intention{} among {} agents (Σ-GIRL losses, covariance {covariance}): loss {:.6}, \
         {} EM iteration{}, {} (best of {} restart{})",
        r.weights.len(),
        if r.weights.len() == 1 { "" } else { "s" },
        names.len(),
        r.loss,
        r.iterations,
        if r.iterations == 1 { "" } else { "s" },
        match r.termination {
            girl_solve::ClusterTermination::Converged => "converged",
            _ => "stopped at the iteration cap (NOT converged)",
        },
        r.restarts.len(),
        if r.restarts.len() == 1 { "" } else { "s" },
    );
    for (k, w) in r.weights.iter().enumerate() {
        let members = r.labels.iter().filter(|&&l| l == k).count();
        let weights: Vec<String> = w.iter().map(|v| format!("{v:.6}")).collect();
        let _ = writeln!(
            o,
            "cluster {k} ({members} agent{}): weights {}",
            if members == 1 { "" } else { "s" },
            weights.join(" ")
        );
    }
    let _ = writeln!(
        o,
        "{:>6} {:>8}  {:<24} file",
        "agent", "cluster", "assignment"
    );
    for (j, name) in names.iter().enumerate() {
        let z: Vec<String> = r.assignments[j].iter().map(|v| format!("{v:.3}")).collect();
        let _ = writeln!(o, "{j:>6} {:>8}  {:<24} {name}", r.labels[j], z.join(" "));
    }
    o
}
