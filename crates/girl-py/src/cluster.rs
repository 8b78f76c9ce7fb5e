//! `girl.cluster`: IRL about multiple intentions (docs/method.md §11.4), as `girl cluster`.
//! Each agent is its per-episode gradient samples (an `N × d × q` array, as `--gradients`) or
//! its demonstrations with their policy (as `--agent DEMOS:POLICY`);
//! `girl_solve::IntentionClustering` groups the agents by the reward they pursue.

use girl_gradient::{CovarianceEstimator, Estimator, GradientSamples};
use girl_mdp::formats::gradients_from_array;
use girl_policy::spec::LoadedPolicy;
use girl_solve::record::ClusterRecord;
use girl_solve::{IntentionAgent, IntentionClustering, SolveError};
use pyo3::exceptions::PyTypeError;
use pyo3::prelude::*;
use pyo3::types::PyTuple;

use crate::arrays::{ArrayArg, Payload, array_arg};
use crate::demos::{DemoArgs, DemoPayload};
use crate::errors::{detached, value_error};
use crate::{check_gamma, parse_covariance, parse_estimator, parse_policy, to_json};

/// One agent's arguments, taken with the interpreter attached.
enum AgentArgs<'py> {
    /// Per-episode gradient samples `N × d × q`.
    Gradients(ArrayArg<'py>),
    /// Demonstrations, the policy (JSON text) and the discount.
    Demos(Box<DemoArgs<'py>>, String, f64),
}

/// [`AgentArgs`] for detached code.
enum AgentPayload<'a> {
    Gradients(Payload<'a>),
    Demos(Box<DemoPayload<'a>>, String, f64),
}

/// Takes agent `j`: a 1-tuple `(gradients,)` or a 7-tuple `(obs, acts, phi, episode_starts,
/// terminal, policy_json, gamma)` (the Python wrapper builds them).
fn agent_args<'py>(j: usize, agent: &Bound<'py, PyAny>) -> PyResult<AgentArgs<'py>> {
    let t = agent.cast::<PyTuple>()?;
    match t.len() {
        1 => Ok(AgentArgs::Gradients(array_arg(
            &t.get_item(0)?,
            &format!("agents[{j}]"),
        )?)),
        7 => {
            let terminal = t.get_item(4)?;
            let demos = DemoArgs::new(
                &t.get_item(0)?,
                &t.get_item(1)?,
                &t.get_item(2)?,
                &t.get_item(3)?,
                Some(&terminal),
            )?;
            let policy: String = t.get_item(5)?.extract()?;
            let gamma: f64 = t.get_item(6)?.extract()?;
            Ok(AgentArgs::Demos(Box::new(demos), policy, gamma))
        }
        n => Err(PyTypeError::new_err(format!(
            "agent {j}: expected 1 or 7 native arguments, got {n}"
        ))),
    }
}

/// The agent of gradient samples named `name`: their mean and covariance by `covariance`.
fn agent_from_gradients(
    payload: Payload<'_>,
    name: &str,
    covariance: CovarianceEstimator,
) -> PyResult<IntentionAgent> {
    let array = payload.into_npy();
    let g = gradients_from_array(&array.shape, array.data, name).map_err(value_error)?;
    let samples = GradientSamples::from_ndq(g.n, g.d, g.q, g.values)
        .map_err(|e| value_error(format!("{name}: {e}")))?;
    IntentionAgent::from_samples(&samples, covariance)
        .map_err(|e| value_error(format!("{name}: {e}")))
}

/// The agent of demonstrations named `name`: the Jacobian by `estimator` and the full
/// covariance of `vec(D)` by `covariance`, from one estimator pass (as `girl cluster --agent`).
fn agent_from_demos(
    payload: DemoPayload<'_>,
    policy_json: &str,
    gamma: f64,
    name: &str,
    estimator: Estimator,
    covariance: CovarianceEstimator,
) -> PyResult<IntentionAgent> {
    let data = payload.into_dataset_named(name)?;
    let built = parse_policy(policy_json)?
        .build_for_estimation(
            &data,
            crate::POLICY_SOURCE,
            name,
            girl_mdp::SizeLimit::default(),
        )
        .map_err(value_error)?;
    let r = match &built.policy {
        LoadedPolicy::Gaussian(p) => {
            IntentionAgent::from_demonstrations(estimator, &data, p, gamma, covariance)
        }
        LoadedPolicy::Gibbs(p) => {
            IntentionAgent::from_demonstrations(estimator, &data, p, gamma, covariance)
        }
    };
    // The estimation's errors without the solver's "gradient estimation failed: " prefix, as
    // `girl cluster` prints them.
    r.map_err(|e| {
        let non_finite = e.is_non_finite();
        let error = match e {
            SolveError::Gradient(e) => value_error(format!("{name}: {e}")),
            e => value_error(format!("{name}: {e}")),
        };
        crate::blame_policy(error, non_finite, &built, &data)
    })
}

/// `girl.cluster`: the record of `girl cluster --json` (JSON text) for `agents` named `names`.
#[pyfunction]
#[allow(clippy::too_many_arguments)]
pub(crate) fn cluster(
    py: Python<'_>,
    agents: Vec<Bound<'_, PyAny>>,
    names: Vec<String>,
    clusters: usize,
    estimator: &str,
    covariance: &str,
    seed: u64,
    restarts: usize,
    temperature: f64,
    max_iterations: usize,
    tolerance: f64,
) -> PyResult<String> {
    // The command's order of checks: covariance, gamma, then the agents in order.
    let covariance = parse_covariance(covariance)?;
    if names.len() != agents.len() {
        return Err(value_error(format!(
            "names has {} entries for {} agents",
            names.len(),
            agents.len()
        )));
    }
    let mut args = Vec::with_capacity(agents.len());
    for (j, a) in agents.iter().enumerate() {
        let arg = agent_args(j, a)?;
        if let AgentArgs::Demos(_, _, gamma) = &arg {
            check_gamma(*gamma)?;
        }
        args.push(arg);
    }
    // The estimator is parsed only when an agent has demonstrations (as the command, whose
    // --estimator is ignored with --gradients).
    let estimator = if args.iter().any(|a| matches!(a, AgentArgs::Demos(..))) {
        Some(parse_estimator(estimator)?)
    } else {
        None
    };
    let payloads: Vec<AgentPayload<'_>> = args
        .iter_mut()
        .map(|a| match a {
            AgentArgs::Gradients(g) => AgentPayload::Gradients(g.payload()),
            AgentArgs::Demos(d, policy, gamma) => {
                AgentPayload::Demos(Box::new(d.payload()), policy.clone(), *gamma)
            }
        })
        .collect();
    let names_ref = &names;
    let json = detached(py, move || {
        let mut built = Vec::with_capacity(payloads.len());
        for (payload, name) in payloads.into_iter().zip(names_ref) {
            built.push(match payload {
                AgentPayload::Gradients(g) => agent_from_gradients(g, name, covariance)?,
                AgentPayload::Demos(d, policy, gamma) => agent_from_demos(
                    *d,
                    &policy,
                    gamma,
                    name,
                    estimator.unwrap_or(Estimator::GpomdpBaseline),
                    covariance,
                )?,
            });
        }
        if let Some(j) = (1..built.len()).find(|&j| built[j].n_features() != built[0].n_features())
        {
            return Err(value_error(format!(
                "{} has {} reward features but {} has {}: every agent needs the same features",
                names_ref[j],
                built[j].n_features(),
                names_ref[0],
                built[0].n_features()
            )));
        }
        if clusters == 0 || clusters > built.len() {
            return Err(value_error(format!(
                "clusters must be between 1 and the number of agents ({}), got {clusters}",
                built.len()
            )));
        }
        let result = IntentionClustering::new(clusters)
            .seed(seed)
            .restarts(restarts)
            .temperature(temperature)
            .max_iterations(max_iterations)
            .tolerance(tolerance)
            .fit(&built)
            .map_err(|e| value_error(format!("clustering: {e}")))?;
        to_json(&ClusterRecord::new(names_ref, covariance, &result))
    })?;
    Ok(json)
}
