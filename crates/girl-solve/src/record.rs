//! The JSON records of `girl jacobian --json`, `girl fit --json` (with demonstrations or
//! `--gradients`) and `girl cluster --json` (docs/formats.md), written once for the `girl`
//! command and the Python package (`to_dict()`), so both serialize the same struct.
//!
//! Each record is the library result's own serialization (flattened) plus what the caller
//! knows: where `γ` came from, the policy used, the input's name, and the crate version.

use girl_gradient::GradientEstimate;
use girl_policy::spec::{FitInfo, PolicySpec};
use serde::Serialize;

use crate::{ClusteringResult, IrlSolution, SolverDiagnostics};

/// The version every record carries (`version`): the workspace version, which the command
/// and the Python package share.
pub const VERSION: &str = env!("CARGO_PKG_VERSION");

/// Where the discount came from (`gamma_source`): `flag` (given by the caller: `--gamma`, or
/// the `gamma` argument in Python), `meta_json` (the `meta.json` next to the demonstrations),
/// `npz` (the `.npz`'s scalar `gamma`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum GammaSource {
    /// Given by the caller.
    Flag,
    /// `gamma` in the `meta.json` next to the demonstrations.
    MetaJson,
    /// The `.npz`'s scalar `gamma`.
    Npz,
}

/// The record of `girl jacobian --json`: the estimate, the discount, its source and the
/// version.
#[derive(Debug, Serialize)]
pub struct JacobianRecord<'a> {
    #[serde(flatten)]
    estimate: &'a GradientEstimate,
    gamma: f64,
    gamma_source: GammaSource,
    version: &'static str,
}

impl<'a> JacobianRecord<'a> {
    /// The record of `estimate` at discount `gamma` from `gamma_source`.
    pub fn new(estimate: &'a GradientEstimate, gamma: f64, gamma_source: GammaSource) -> Self {
        Self {
            estimate,
            gamma,
            gamma_source,
            version: VERSION,
        }
    }
}

/// Σ-GIRL's χ² test at the top level of a fit record (docs/method.md §11.3): `statistic`,
/// `dof`, `p_value` (`null` when the test is not applicable, `p_value_reason` saying why).
#[derive(Debug, Serialize)]
pub struct SigmaTestSummary {
    statistic: f64,
    dof: i64,
    p_value: Option<f64>,
    p_value_reason: Option<String>,
}

impl SigmaTestSummary {
    /// The summary of a Σ-GIRL solution; `None` for the other solvers.
    pub fn of(s: &IrlSolution) -> Option<Self> {
        match &s.diagnostics {
            SolverDiagnostics::SigmaGirl(d) => Some(Self {
                statistic: d.statistic,
                dof: d.test.dof,
                p_value: d.test.p_value,
                p_value_reason: d.test.not_applicable.clone(),
            }),
            _ => None,
        }
    }
}

/// The record of `girl fit --json` on demonstrations: the solution, the discount's source, the
/// policy used (with the fitted `θ` when it was fitted) and the fit's report, Σ-GIRL's test at
/// the top level, the version.
#[derive(Debug, Serialize)]
pub struct FitRecord<'a> {
    #[serde(flatten)]
    solution: &'a IrlSolution,
    gamma_source: GammaSource,
    policy: &'a PolicySpec,
    policy_fit: Option<&'a FitInfo>,
    #[serde(flatten)]
    test: Option<SigmaTestSummary>,
    version: &'static str,
}

impl<'a> FitRecord<'a> {
    /// The record of `solution`, found with `policy` (`policy_fit`: the maximum-likelihood
    /// fit's report when `θ` was fitted) at a discount from `gamma_source`.
    pub fn new(
        solution: &'a IrlSolution,
        gamma_source: GammaSource,
        policy: &'a PolicySpec,
        policy_fit: Option<&'a FitInfo>,
    ) -> Self {
        Self {
            solution,
            gamma_source,
            policy,
            policy_fit,
            test: SigmaTestSummary::of(solution),
            version: VERSION,
        }
    }
}

/// The record of `girl fit --gradients FILE --json`: the solution, the samples' source
/// (`gradients`), Σ-GIRL's test at the top level, the version.
#[derive(Debug, Serialize)]
pub struct GradientFitRecord<'a> {
    #[serde(flatten)]
    solution: &'a IrlSolution,
    gradients: &'a str,
    #[serde(flatten)]
    test: Option<SigmaTestSummary>,
    version: &'static str,
}

impl<'a> GradientFitRecord<'a> {
    /// The record of `solution` found from the gradient samples named `gradients`.
    pub fn new(solution: &'a IrlSolution, gradients: &'a str) -> Self {
        Self {
            solution,
            gradients,
            test: SigmaTestSummary::of(solution),
            version: VERSION,
        }
    }
}

/// The record of `girl cluster --json`: the agents' names in the order given, the covariance
/// estimator of their `vec(D)`, the clustering (`labels`, `assignments`, `weights`, `loss`,
/// `iterations`, `termination`, `restarts`, `warnings`), the version.
#[derive(Debug, Serialize)]
pub struct ClusterRecord<'a> {
    agents: &'a [String],
    covariance: &'static str,
    #[serde(flatten)]
    result: &'a ClusteringResult,
    version: &'static str,
}

impl<'a> ClusterRecord<'a> {
    /// The record of `result` for `agents` whose covariances `covariance` estimated.
    pub fn new(
        agents: &'a [String],
        covariance: girl_gradient::CovarianceEstimator,
        result: &'a ClusteringResult,
    ) -> Self {
        Self {
            agents,
            covariance: covariance.name(),
            result,
            version: VERSION,
        }
    }
}
