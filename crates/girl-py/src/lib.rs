//! Python bindings of `girl`: the native module `girl._girl` under the Python package `girl`
//! (`crates/girl-py/python/girl`), built by maturin (`pip install ./crates/girl-py`).
//!
//! This crate is a thin layer over the libraries, like the `girl` command: it converts
//! arguments (NumPy arrays, policy files as JSON text), calls the library, and converts the
//! results back; it computes nothing of its own. The public Python API, its docstrings and type
//! stubs live in the Python package; the functions here are its private native half and take
//! their arguments positionally.
//!
//! Invariants: every computation runs with the interpreter detached (`Python::detach`), so
//! Python threads run fits in parallel; bad input raises `ValueError` with the library's message
//! (what the `girl` command prints), wrong types `TypeError`; a panic never reaches the
//! interpreter (`errors::detached`).

mod arrays;
mod cluster;
mod demos;
mod errors;

use std::path::PathBuf;
use std::time::Instant;

use girl_envs::{Horizon, InitialState, Lqr};
use girl_gradient::{CovarianceEstimator, Estimator, GradientEstimate};
use girl_mdp::Dataset;
use girl_policy::spec::{BuiltPolicy, LoadedPolicy, PolicySpec};
use girl_policy::{GaussianPolicy, MeanModel};
use girl_solve::record::{FitRecord, GammaSource, JacobianRecord};
use girl_solve::{Girl, IrlProblem, NullSpaceSelection, Pgirl, Solver};
use numpy::{PyArray1, PyArrayMethods};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::arrays::{matrix, vector};
use crate::demos::DemoArgs;
use crate::errors::{detached, value_error};

/// The name a policy handed over as a dict or `girl.Policy` goes by in error messages (where
/// the `girl` command names the policy file).
const POLICY_SOURCE: &str = "policy";

/// `error`, unless the estimation met a value that is not finite (`non_finite`) and `built`
/// (built by `PolicySpec::build_for_estimation`) is not finite on some step of `data`: then
/// the policy's error naming that step, as `girl fit` reports it.
fn blame_policy(error: PyErr, non_finite: bool, built: &BuiltPolicy, data: &Dataset) -> PyErr {
    match non_finite.then(|| built.numerics_error(data, POLICY_SOURCE)) {
        Some(Some(e)) => value_error(e),
        _ => error,
    }
}

/// Parses a policy given as JSON text (the policy-file schema of docs/formats.md).
fn parse_policy(policy_json: &str) -> PyResult<PolicySpec> {
    PolicySpec::from_json(policy_json, POLICY_SOURCE).map_err(value_error)
}

/// Parses an estimator name as the `girl` command does.
fn parse_estimator(name: &str) -> PyResult<Estimator> {
    name.parse::<Estimator>().map_err(|_| {
        value_error(format!(
            "unknown estimator '{name}' (expected one of r, rb, g, gb, enac)"
        ))
    })
}

/// Parses a covariance estimator name (`sample`, `diagonal`, `ledoit-wolf`).
fn parse_covariance(name: &str) -> PyResult<CovarianceEstimator> {
    name.parse::<CovarianceEstimator>().map_err(|_| {
        value_error(format!(
            "unknown covariance '{name}' (expected sample, diagonal or ledoit-wolf)"
        ))
    })
}

/// Checks the discount as the `girl` command does (girl_mdp::Discount), `gamma` named as the
/// Python argument.
fn check_gamma(gamma: f64) -> PyResult<()> {
    girl_mdp::Discount::new(gamma)
        .map(|_| ())
        .map_err(|e| value_error(e.renamed("gamma")))
}

/// Serializes with serde_json; the types serialized here always can be.
fn to_json<T: serde::Serialize + ?Sized>(value: &T) -> PyResult<String> {
    serde_json::to_string(value).map_err(value_error)
}

/// Runs `$e` with `$p` bound to the concrete policy of a `LoadedPolicy` (the policy traits
/// have generic methods, so there is no `dyn DifferentiablePolicy`).
macro_rules! with_policy {
    ($loaded:expr, $p:ident => $e:expr) => {
        match $loaded {
            LoadedPolicy::Gaussian($p) => $e,
            LoadedPolicy::Gibbs($p) => $e,
        }
    };
}

/// Validates a policy (JSON text in the policy-file schema) and returns it re-serialized:
/// what `girl.Policy` stores.
#[pyfunction]
fn check_policy(policy_json: &str) -> PyResult<String> {
    to_json(&parse_policy(policy_json)?)
}

/// Reads a demonstrations file (`.npz` by extension, CSV otherwise) into a dict of arrays.
#[pyfunction]
fn read_demos<'py>(py: Python<'py>, path: PathBuf) -> PyResult<Bound<'py, PyDict>> {
    let data = detached(py, || demos::load(&path))?;
    demos::to_dict(py, &data)
}

/// What `girl.jacobian` returns, before the Python wrapper builds its result object.
fn gradient_estimate<'py>(
    py: Python<'py>,
    data: &Dataset,
    built: &BuiltPolicy,
    est: &GradientEstimate,
    gamma: f64,
) -> PyResult<Bound<'py, PyDict>> {
    let out = PyDict::new(py);
    out.set_item("jacobian", matrix(py, &est.jacobian)?)?;
    out.set_item(
        "stderr",
        est.stderr.as_ref().map(|s| matrix(py, s)).transpose()?,
    )?;
    let covariances = match &est.covariance {
        Some(cov) => {
            let d = est.jacobian.nrows();
            let flat: Vec<f64> = cov
                .iter()
                .flat_map(|c| (0..d).flat_map(move |i| (0..d).map(move |j| c[(i, j)])))
                .collect();
            Some(
                PyArray1::from_vec(py, flat)
                    .reshape([cov.len(), d, d])?
                    .into_any(),
            )
        }
        None => None,
    };
    out.set_item("covariances", covariances)?;
    out.set_item("n_episodes", est.n_episodes)?;
    out.set_item("total_steps", data.total_steps())?;
    out.set_item("estimator", est.estimator.short_name())?;
    out.set_item("warnings", est.warnings.clone())?;
    out.set_item("policy_json", to_json(&built.spec)?)?;
    // The record of `girl jacobian --json` (the discount given by the caller, as by --gamma).
    let record = JacobianRecord::new(est, gamma, GammaSource::Flag);
    out.set_item("record_json", to_json(&record)?)?;
    Ok(out)
}

/// `girl.jacobian`: the Jacobian D with standard errors and per-column covariances.
#[pyfunction]
#[allow(clippy::too_many_arguments)]
fn jacobian<'py>(
    py: Python<'py>,
    obs: &Bound<'py, PyAny>,
    acts: &Bound<'py, PyAny>,
    phi: &Bound<'py, PyAny>,
    episode_starts: &Bound<'py, PyAny>,
    terminal: Option<&Bound<'py, PyAny>>,
    policy_json: &str,
    gamma: f64,
    estimator: &str,
) -> PyResult<Bound<'py, PyDict>> {
    check_gamma(gamma)?;
    let estimator = parse_estimator(estimator)?;
    let spec = parse_policy(policy_json)?;
    let mut args = DemoArgs::new(obs, acts, phi, episode_starts, terminal)?;
    let payload = args.payload();
    let (data, built, est) = detached(py, move || {
        let data = payload.into_dataset()?;
        let built = spec
            .build_for_estimation(
                &data,
                POLICY_SOURCE,
                demos::SOURCE,
                girl_mdp::SizeLimit::default(),
            )
            .map_err(value_error)?;
        let est =
            with_policy!(&built.policy, p => girl_gradient::estimate(estimator, &data, p, gamma))
                .map_err(|e| {
                let error = value_error(format!("{}: {e}", demos::SOURCE));
                blame_policy(error, e.is_non_finite(), &built, &data)
            })?;
        Ok((data, built, est))
    })?;
    gradient_estimate(py, &data, &built, &est, gamma)
}

/// The solver of `girl fit --solver ... --selection ... --girl-mode ... --max-evals ...
/// --covariance ...`, the options named as `girl.fit`'s keywords.
fn solver_from_options(
    solver: &str,
    selection: &str,
    girl_mode: &str,
    max_evals: usize,
    covariance: CovarianceEstimator,
    data: &Dataset,
    gamma: f64,
) -> PyResult<Solver> {
    let reestimate = match girl_mode {
        "fast" => false,
        "reestimate" => true,
        other => {
            return Err(value_error(format!(
                "unknown girl_mode '{other}' (expected fast or reestimate)"
            )));
        }
    };
    match solver {
        "pgirl" | "sigma-girl" if reestimate => {
            Err(value_error("girl_mode='reestimate' needs solver='girl'"))
        }
        "sigma-girl" => Ok(girl_solve::SigmaGirl::new().covariance(covariance).into()),
        "pgirl" => {
            let selection = match selection {
                "sparsest" => NullSpaceSelection::Sparsest,
                "max-expert-value" => NullSpaceSelection::MaxExpertValue {
                    mu: girl_solve::expert_feature_expectations(data, gamma)
                        .map_err(|e| value_error(format!("{}: {e}", demos::SOURCE)))?,
                },
                other => {
                    return Err(value_error(format!(
                        "unknown selection '{other}' (expected sparsest or max-expert-value)"
                    )));
                }
            };
            Ok(Pgirl::new().selection(selection).into())
        }
        "girl" if reestimate => Ok(Solver::GeneralGirl {
            max_evaluations: max_evals,
        }),
        "girl" => Ok(Girl::new().into()),
        other => Err(value_error(format!(
            "unknown solver '{other}' (expected pgirl, girl or sigma-girl)"
        ))),
    }
}

/// `girl.fit`: reward weights by `girl_solve::IrlProblem::solve`, with the record of
/// `girl fit --json`.
#[pyfunction]
#[allow(clippy::too_many_arguments)]
fn fit<'py>(
    py: Python<'py>,
    obs: &Bound<'py, PyAny>,
    acts: &Bound<'py, PyAny>,
    phi: &Bound<'py, PyAny>,
    episode_starts: &Bound<'py, PyAny>,
    terminal: Option<&Bound<'py, PyAny>>,
    policy_json: &str,
    gamma: f64,
    estimator: &str,
    solver: &str,
    selection: &str,
    girl_mode: &str,
    max_evals: usize,
    delta: f64,
    covariance: Option<&str>,
) -> PyResult<Bound<'py, PyDict>> {
    // The command's order of checks: estimator, solver, covariance, max_evals, delta, gamma.
    let estimator = parse_estimator(estimator)?;
    if !matches!(solver, "pgirl" | "girl" | "sigma-girl") {
        return Err(value_error(format!(
            "unknown solver '{solver}' (expected pgirl, girl or sigma-girl)"
        )));
    }
    let covariance = match covariance {
        None => CovarianceEstimator::Sample,
        Some(_) if solver != "sigma-girl" => {
            return Err(value_error(
                "covariance applies only to solver='sigma-girl'",
            ));
        }
        Some(text) => parse_covariance(text)?,
    };
    if max_evals == 0 {
        return Err(value_error("max_evals must be at least 1"));
    }
    if !(delta > 0.0 && delta < 1.0) {
        return Err(value_error(format!("delta must be in (0, 1), got {delta}")));
    }
    check_gamma(gamma)?;
    let spec = parse_policy(policy_json)?;
    let mut args = DemoArgs::new(obs, acts, phi, episode_starts, terminal)?;
    let payload = args.payload();
    let (solution, built) = detached(py, move || {
        let t_load = Instant::now();
        let data = payload.into_dataset()?;
        let load = t_load.elapsed().as_secs_f64();
        let solver = solver_from_options(
            solver, selection, girl_mode, max_evals, covariance, &data, gamma,
        )?;
        let t_policy = Instant::now();
        let built = spec
            .build_for_estimation(
                &data,
                POLICY_SOURCE,
                demos::SOURCE,
                girl_mdp::SizeLimit::default(),
            )
            .map_err(value_error)?;
        let policy_fit = t_policy.elapsed().as_secs_f64();
        let mut solution =
            with_policy!(&built.policy, p => IrlProblem::new(&data, p, estimator, gamma)
            .confidence_delta(delta)
            .solve(solver))
            .map_err(|e| {
                let error = value_error(format!("{}: {e}", demos::SOURCE));
                blame_policy(error, e.is_non_finite(), &built, &data)
            })?;
        solution.timing.load = Some(load);
        solution.timing.policy_fit = Some(policy_fit);
        Ok((solution, built))
    })?;
    let record = FitRecord::new(
        &solution,
        GammaSource::Flag,
        &built.spec,
        built.fit.as_ref(),
    );
    let out = PyDict::new(py);
    out.set_item("weights", vector(py, &solution.weights))?;
    out.set_item("jacobian", matrix(py, &solution.jacobian)?)?;
    out.set_item(
        "stderr",
        solution
            .stderr
            .as_ref()
            .map(|s| matrix(py, s))
            .transpose()?,
    )?;
    out.set_item("record_json", to_json(&record)?)?;
    Ok(out)
}

/// The LQR of `girl simulate lqr` / `girl lqr exact`: `A = B = I`, the paper's objectives,
/// discount `gamma`, episodes of `horizon` steps from `initial`.
fn build_lqr(dim: usize, gamma: f64, horizon: usize, initial: InitialState) -> PyResult<Lqr> {
    Lqr::builder(dim)
        .gamma(gamma)
        .horizon(horizon)
        .initial_state(initial)
        .build()
        .map_err(value_error)
}

/// `girl.simulate_lqr`: demonstrations of the LQR expert, as `girl simulate lqr` writes them.
#[pyfunction]
#[allow(clippy::too_many_arguments)]
fn simulate_lqr<'py>(
    py: Python<'py>,
    dim: usize,
    weights: Vec<f64>,
    episodes: usize,
    seed: u64,
    gamma: f64,
    horizon: usize,
    s0: f64,
    s0_uniform: Option<f64>,
    std: f64,
) -> PyResult<Bound<'py, PyDict>> {
    let (data, spec) = detached(py, || {
        let initial = match s0_uniform {
            Some(h) => InitialState::Uniform { half_width: h },
            None => InitialState::Fixed(vec![s0; dim]),
        };
        let lqr = build_lqr(dim, gamma, horizon, initial)?;
        let expert = lqr.expert_policy(&weights, std).map_err(value_error)?;
        let data = lqr.simulate(&expert, episodes, seed).map_err(value_error)?;
        let spec = PolicySpec::from_gaussian(&expert, None)
            .ok_or_else(|| value_error("the LQR expert is not a diagonal or linear Gaussian"))?;
        Ok((data, spec))
    })?;
    let out = demos::to_dict(py, &data)?;
    out.set_item("policy_json", to_json(&spec)?)?;
    Ok(out)
}

/// `girl.lqr_exact`: exact values `J_1..J_q` and Jacobian `dJ/dθ` of the diagonal Gaussian
/// policy with `gains` and covariance `std² I` (`horizon` `None` = infinite).
#[pyfunction]
fn lqr_exact<'py>(
    py: Python<'py>,
    dim: usize,
    gains: Vec<f64>,
    gamma: f64,
    horizon: Option<usize>,
    s0: f64,
    std: f64,
) -> PyResult<(Bound<'py, PyAny>, Bound<'py, PyAny>)> {
    let (values, jac) = detached(py, || {
        let (steps, horizon) = match horizon {
            Some(t) => (t, Horizon::Finite(t)),
            None => (girl_envs::PAPER_HORIZON, Horizon::Infinite),
        };
        let lqr = build_lqr(dim, gamma, steps, InitialState::Fixed(vec![s0; dim]))?;
        let policy = GaussianPolicy::isotropic(MeanModel::Diagonal { dim }, gains, std)
            .map_err(value_error)?;
        let values = lqr.exact_values(&policy, horizon).map_err(value_error)?;
        let jac = lqr.exact_jacobian(&policy, horizon).map_err(value_error)?;
        Ok((values, jac))
    })?;
    Ok((vector(py, &values), matrix(py, &jac)?))
}

/// `girl.lqr_expert`: the diagonal of the discounted-Riccati optimal gain for `weights`.
#[pyfunction]
fn lqr_expert<'py>(
    py: Python<'py>,
    dim: usize,
    weights: Vec<f64>,
    gamma: f64,
) -> PyResult<Bound<'py, PyAny>> {
    let gains = detached(py, || {
        let lqr = build_lqr(
            dim,
            gamma,
            girl_envs::PAPER_HORIZON,
            InitialState::Fixed(vec![girl_envs::PAPER_S0; dim]),
        )?;
        let k = lqr.optimal_gain(&weights).map_err(value_error)?;
        Ok((0..dim).map(|j| k[(j, j)]).collect::<Vec<f64>>())
    })?;
    Ok(vector(py, &gains))
}

/// The native half of the `girl` package (gradient inverse reinforcement learning); use the
/// package `girl`, not this module.
#[pymodule(name = "_girl")]
mod native {
    #[pymodule_export]
    use super::cluster::cluster;
    #[pymodule_export]
    use super::{check_policy, fit, jacobian, lqr_exact, lqr_expert, read_demos, simulate_lqr};

    /// The crate version (the package's `__version__`).
    #[pymodule_init]
    fn init(m: &pyo3::Bound<'_, pyo3::types::PyModule>) -> pyo3::PyResult<()> {
        use pyo3::types::PyModuleMethods;
        m.add("__version__", girl_solve::record::VERSION)
    }
}
