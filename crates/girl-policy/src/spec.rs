//! The policy file (JSON) of `docs/formats.md`: the schema ([`PolicySpec`]) and its
//! conversion into a Gaussian or Gibbs policy ([`PolicySpec::build`]), fitting θ by maximum
//! likelihood when the file has none. Behind the `serde` feature.
//!
//! ```json
//! {"kind": "gaussian", "basis": {"kind": "diagonal"}, "theta": [-0.47, -0.70],
//!  "covariance": [[1, 0], [0, 1]]}
//! ```
//! Basis kinds: `diagonal` (`a_j = θ_j s_j`), `linear` (`a = K s`, θ = K row-major),
//! `polynomial` (`degree`), `rbf` (`centers`, `width`). A file without `theta` asks for θ to be
//! fitted by maximum likelihood from the demonstrations.

use std::io::Read;

use rand::Rng;
use serde::{Deserialize, Serialize};

use girl_mdp::{ActionSampler, Dataset};

use crate::{
    CovarianceFit, DifferentiablePolicy, GaussianMle, GaussianPolicy, GaussianRbfBasis, GibbsMle,
    GibbsPolicy, LinearBasis, MeanModel, PolynomialBasis, StateBasisKind,
};

/// A state basis as written in a policy file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "lowercase", deny_unknown_fields)]
pub enum BasisSpec {
    /// `a_j = θ_j s_j`.
    Diagonal,
    /// `a = K s`, θ = K row-major.
    Linear,
    /// Polynomial of the given degree with a constant term.
    Polynomial {
        /// Degree `D`.
        degree: usize,
    },
    /// Gaussian RBFs `exp(−‖s − c‖²/width)`.
    Rbf {
        /// Centres, one list of `n` coordinates each.
        centers: Vec<Vec<f64>>,
        /// The width `b` (the full denominator).
        width: f64,
    },
}

/// A policy as written in a policy file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "lowercase", deny_unknown_fields)]
pub enum PolicySpec {
    /// Gaussian with mean linear in θ over `basis` and a fixed covariance.
    Gaussian {
        /// The mean's state basis.
        basis: BasisSpec,
        /// Parameters; absent means "fit by maximum likelihood".
        #[serde(default, skip_serializing_if = "Option::is_none")]
        theta: Option<Vec<f64>>,
        /// Covariance (`m × m`).
        covariance: Vec<Vec<f64>>,
        /// Log-likelihood of the demonstrations when θ was fitted (output only).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        log_likelihood: Option<f64>,
    },
    /// Gibbs (softmax) policy over discrete actions.
    Gibbs {
        /// The preferences' state basis.
        basis: BasisSpec,
        /// Number of actions.
        n_actions: usize,
        /// Temperature τ.
        temperature: f64,
        /// Reference action (preference 0); default the last action.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        reference: Option<usize>,
        /// Parameters; absent means "fit by maximum likelihood".
        #[serde(default, skip_serializing_if = "Option::is_none")]
        theta: Option<Vec<f64>>,
        /// Log-likelihood of the demonstrations when θ was fitted (output only).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        log_likelihood: Option<f64>,
    },
}

/// Why a policy file cannot be turned into a policy.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum PolicyFileError {
    /// The JSON does not match the schema.
    #[error("{source_name}: invalid policy file: {message}")]
    Schema {
        /// File name.
        source_name: String,
        /// serde's message (with line and column).
        message: String,
    },
    /// Dimensions disagree with the demonstrations.
    #[error("{source_name}: {message}")]
    Dimension {
        /// File name.
        source_name: String,
        /// What disagrees.
        message: String,
    },
    /// The policy could not be built (e.g. a covariance that is not positive definite).
    #[error("{source_name}: {source}")]
    Policy {
        /// File name.
        source_name: String,
        /// The cause.
        source: crate::PolicyError,
    },
    /// The file asks for something this version does not support yet.
    #[error("{source_name}: {message}")]
    Unsupported {
        /// File name.
        source_name: String,
        /// What.
        message: String,
    },
}

impl PolicySpec {
    /// Parses a policy file's contents; `source_name` (usually the path) prefixes every message.
    pub fn from_json(text: &str, source_name: &str) -> Result<Self, PolicyFileError> {
        serde_json::from_str(text).map_err(|e| PolicyFileError::Schema {
            source_name: source_name.to_string(),
            message: e.to_string(),
        })
    }

    /// [`from_json`](Self::from_json) from a reader (a file, a buffer).
    pub fn from_reader<R: Read>(reader: R, source_name: &str) -> Result<Self, PolicyFileError> {
        serde_json::from_reader(reader).map_err(|e| PolicyFileError::Schema {
            source_name: source_name.to_string(),
            message: e.to_string(),
        })
    }

    /// The policy file's JSON text (pretty-printed), as `girl simulate` writes `policy.json`.
    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(self).expect("a policy spec always serializes")
    }

    /// Whether θ must be fitted from the demonstrations.
    pub fn needs_fit(&self) -> bool {
        match self {
            PolicySpec::Gaussian { theta, .. } | PolicySpec::Gibbs { theta, .. } => theta.is_none(),
        }
    }

    /// The spec of a Gaussian policy with a diagonal or linear mean (for `policy.json`).
    pub fn from_gaussian(policy: &GaussianPolicy, log_likelihood: Option<f64>) -> Option<Self> {
        let basis = match policy.mean_model() {
            MeanModel::Diagonal { .. } => BasisSpec::Diagonal,
            MeanModel::Linear { .. } => BasisSpec::Linear,
            _ => return None,
        };
        let m = ActionSampler::action_dim(policy);
        let cov = policy.covariance();
        Some(PolicySpec::Gaussian {
            basis,
            theta: Some(policy.params().to_vec()),
            covariance: (0..m).map(|i| cov[i * m..(i + 1) * m].to_vec()).collect(),
            log_likelihood,
        })
    }

    /// This spec with `theta` (and the fit's log-likelihood) filled in.
    pub fn with_theta(&self, theta: &[f64], fitted_log_likelihood: Option<f64>) -> Self {
        let mut s = self.clone();
        match &mut s {
            PolicySpec::Gaussian {
                theta: t,
                log_likelihood,
                ..
            }
            | PolicySpec::Gibbs {
                theta: t,
                log_likelihood,
                ..
            } => {
                *t = Some(theta.to_vec());
                *log_likelihood = fitted_log_likelihood;
            }
        }
        s
    }

    /// Builds the policy for the demonstrations `data`, fitting θ by maximum likelihood when the
    /// file has none (Gaussian: least squares with the file's fixed covariance; Gibbs: penalized
    /// Newton with λ = 1e-2, docs/method.md §8). Dimensions are checked against the data.
    pub fn build(&self, data: &Dataset, source_name: &str) -> Result<BuiltPolicy, PolicyFileError> {
        let (n, m) = (data.state_dim(), data.action_dim());
        let dim_err = |message: String| PolicyFileError::Dimension {
            source_name: source_name.to_string(),
            message,
        };
        let policy_err = |source| PolicyFileError::Policy {
            source_name: source_name.to_string(),
            source,
        };
        let state_basis = |basis: &BasisSpec| -> Result<StateBasisKind, PolicyFileError> {
            Ok(match basis {
                BasisSpec::Linear => LinearBasis::new(n).map_err(policy_err)?.into(),
                BasisSpec::Polynomial { degree } => {
                    PolynomialBasis::new(n, *degree).map_err(policy_err)?.into()
                }
                BasisSpec::Rbf { centers, width } => {
                    if let Some((i, c)) = centers.iter().enumerate().find(|(_, c)| c.len() != n) {
                        return Err(dim_err(format!(
                            "RBF centre {i} has {} coordinates but the states are {n}-dimensional",
                            c.len()
                        )));
                    }
                    let flat = centers.iter().flatten().copied().collect();
                    GaussianRbfBasis::new(n, flat, *width)
                        .map_err(policy_err)?
                        .into()
                }
                BasisSpec::Diagonal => {
                    return Err(dim_err(
                        "a diagonal basis is only defined for Gaussian policies".into(),
                    ));
                }
            })
        };
        let check_theta = |theta: &[f64], expected: usize| {
            if theta.len() == expected {
                Ok(())
            } else {
                Err(dim_err(format!(
                    "theta has {} entries but the policy has {expected} parameters \
                     ({n}-D states, {m}-D actions)",
                    theta.len()
                )))
            }
        };
        match self {
            PolicySpec::Gaussian {
                basis,
                theta,
                covariance,
                ..
            } => {
                let k = covariance.len();
                if k != m {
                    return Err(dim_err(format!(
                        "the covariance is {k}x{k} but the demonstrations have {m}-dimensional actions"
                    )));
                }
                if let Some((i, row)) = covariance.iter().enumerate().find(|(_, r)| r.len() != m) {
                    return Err(dim_err(format!(
                        "covariance row {i} has {} entries, expected {m}",
                        row.len()
                    )));
                }
                let mean = match basis {
                    BasisSpec::Diagonal => {
                        if n != m {
                            return Err(dim_err(format!(
                                "a diagonal basis needs as many state as action dimensions \
                                 (demonstrations: {n} and {m})"
                            )));
                        }
                        MeanModel::Diagonal { dim: n }
                    }
                    BasisSpec::Linear => MeanModel::Linear {
                        state_dim: n,
                        action_dim: m,
                    },
                    other => MeanModel::Features {
                        basis: state_basis(other)?,
                        action_dim: m,
                    },
                };
                let flat: Vec<f64> = covariance.iter().flatten().copied().collect();
                match theta {
                    Some(theta) => {
                        check_theta(theta, mean.n_params())?;
                        let policy =
                            GaussianPolicy::new(mean, theta.clone(), flat).map_err(policy_err)?;
                        Ok(BuiltPolicy {
                            spec: self.clone(),
                            policy: LoadedPolicy::Gaussian(policy),
                            fit: None,
                        })
                    }
                    None => {
                        // Validate Σ before fitting, so a bad covariance is reported as such.
                        GaussianPolicy::new(mean.clone(), vec![0.0; mean.n_params()], flat.clone())
                            .map_err(policy_err)?;
                        let fit = GaussianMle::new(mean, CovarianceFit::Fixed(flat))
                            .fit(data)
                            .map_err(policy_err)?;
                        let info = FitInfo {
                            log_likelihood: fit.log_likelihood,
                            iterations: fit.iterations,
                            converged: fit.converged,
                        };
                        Ok(BuiltPolicy {
                            spec: self.with_theta(fit.policy.params(), Some(fit.log_likelihood)),
                            policy: LoadedPolicy::Gaussian(fit.policy),
                            fit: Some(info),
                        })
                    }
                }
            }
            PolicySpec::Gibbs {
                basis,
                n_actions,
                temperature,
                reference,
                theta,
                ..
            } => {
                if m != 1 {
                    return Err(dim_err(format!(
                        "a Gibbs policy needs one discrete action column (a0), the \
                         demonstrations have {m}"
                    )));
                }
                let psi = state_basis(basis)?;
                let reference = reference.unwrap_or(n_actions.saturating_sub(1));
                let k = crate::StateBasis::dim(&psi);
                let d = n_actions.saturating_sub(1) * k;
                let given = theta.clone().unwrap_or_else(|| vec![0.0; d]);
                check_theta(&given, d)?;
                let template = GibbsPolicy::new(psi, *n_actions, reference, *temperature, given)
                    .map_err(policy_err)?;
                template.check_dataset(data).map_err(policy_err)?;
                if theta.is_some() {
                    return Ok(BuiltPolicy {
                        spec: self.clone(),
                        policy: LoadedPolicy::Gibbs(template),
                        fit: None,
                    });
                }
                let fit = GibbsMle::new().fit(&template, data).map_err(policy_err)?;
                let info = FitInfo {
                    log_likelihood: fit.log_likelihood,
                    iterations: fit.iterations,
                    converged: fit.converged,
                };
                Ok(BuiltPolicy {
                    spec: self.with_theta(fit.policy.params(), Some(fit.log_likelihood)),
                    policy: LoadedPolicy::Gibbs(fit.policy),
                    fit: Some(info),
                })
            }
        }
    }
}

/// A policy built from a file: continuous (Gaussian) or discrete (Gibbs). It is itself a
/// [`DifferentiablePolicy`] (each call dispatches to the variant), so it can be handed to the
/// estimators and solvers directly.
#[derive(Debug, Clone, PartialEq)]
pub enum LoadedPolicy {
    /// A Gaussian policy.
    Gaussian(GaussianPolicy),
    /// A Gibbs policy.
    Gibbs(GibbsPolicy),
}

impl ActionSampler for LoadedPolicy {
    #[inline]
    fn state_dim(&self) -> usize {
        match self {
            LoadedPolicy::Gaussian(p) => p.state_dim(),
            LoadedPolicy::Gibbs(p) => p.state_dim(),
        }
    }

    #[inline]
    fn action_dim(&self) -> usize {
        match self {
            LoadedPolicy::Gaussian(p) => p.action_dim(),
            LoadedPolicy::Gibbs(p) => p.action_dim(),
        }
    }

    #[inline]
    fn sample_action<R: Rng + ?Sized>(&self, state: &[f64], rng: &mut R, action: &mut [f64]) {
        match self {
            LoadedPolicy::Gaussian(p) => p.sample_action(state, rng, action),
            LoadedPolicy::Gibbs(p) => p.sample_action(state, rng, action),
        }
    }
}

impl DifferentiablePolicy for LoadedPolicy {
    #[inline]
    fn n_params(&self) -> usize {
        match self {
            LoadedPolicy::Gaussian(p) => p.n_params(),
            LoadedPolicy::Gibbs(p) => p.n_params(),
        }
    }

    #[inline]
    fn params(&self) -> &[f64] {
        match self {
            LoadedPolicy::Gaussian(p) => p.params(),
            LoadedPolicy::Gibbs(p) => p.params(),
        }
    }

    fn set_params(&mut self, theta: &[f64]) -> crate::Result<()> {
        match self {
            LoadedPolicy::Gaussian(p) => p.set_params(theta),
            LoadedPolicy::Gibbs(p) => p.set_params(theta),
        }
    }

    #[inline]
    fn log_density(&self, state: &[f64], action: &[f64]) -> f64 {
        match self {
            LoadedPolicy::Gaussian(p) => p.log_density(state, action),
            LoadedPolicy::Gibbs(p) => p.log_density(state, action),
        }
    }

    #[inline]
    fn score(&self, state: &[f64], action: &[f64], out: &mut [f64]) {
        match self {
            LoadedPolicy::Gaussian(p) => p.score(state, action, out),
            LoadedPolicy::Gibbs(p) => p.score(state, action, out),
        }
    }
}

/// What a maximum-likelihood fit reported (`policy_fit` in `girl fit --json`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct FitInfo {
    /// `Σ_t log π_θ̂(a_t|s_t)`.
    pub log_likelihood: f64,
    /// Solves (Gaussian) or Newton steps (Gibbs).
    pub iterations: usize,
    /// Whether the fit converged.
    pub converged: bool,
}

/// The outcome of [`PolicySpec::build`].
#[derive(Debug, Clone, PartialEq)]
pub struct BuiltPolicy {
    /// The spec with θ filled in (and the log-likelihood when fitted).
    pub spec: PolicySpec,
    /// The policy.
    pub policy: LoadedPolicy,
    /// Present when θ was fitted.
    pub fit: Option<FitInfo>,
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Two short episodes with `n`-D states and `m`-D actions.
    fn dataset(n: usize, m: usize) -> Dataset {
        let steps = 4;
        Dataset::new(
            n,
            m,
            1,
            (0..steps * n).map(|k| (k as f64 * 0.37).sin()).collect(),
            (0..steps * m).map(|k| (k as f64 * 0.71).cos()).collect(),
            vec![0.0; steps],
            vec![0, 2, 4],
            vec![false, false],
        )
        .unwrap()
    }

    #[test]
    fn parses_and_round_trips_a_gaussian_file() {
        let text = r#"{"kind": "gaussian", "basis": {"kind": "diagonal"},
                       "theta": [-0.5, -0.7], "covariance": [[1, 0], [0, 1]]}"#;
        let spec = PolicySpec::from_json(text, "p.json").unwrap();
        let data = dataset(2, 2);
        let LoadedPolicy::Gaussian(policy) = spec.build(&data, "p.json").unwrap().policy else {
            panic!("expected a Gaussian policy");
        };
        let back = PolicySpec::from_gaussian(&policy, None).unwrap();
        assert_eq!(back, spec);
        let rbf = r#"{"kind": "gaussian", "basis": {"kind": "rbf", "centers": [[0.0]], "width": 0.5},
                      "covariance": [[2]]}"#;
        assert!(PolicySpec::from_json(rbf, "r.json").unwrap().needs_fit());
    }

    #[test]
    fn schema_and_dimension_errors_say_what_is_wrong() {
        let e = PolicySpec::from_json(
            r#"{"kind": "gaussian", "basis": {"kind": "cubic"}}"#,
            "p.json",
        )
        .unwrap_err();
        assert!(
            e.to_string().starts_with("p.json: invalid policy file"),
            "{e}"
        );
        let spec = PolicySpec::from_json(
            r#"{"kind":"gaussian","basis":{"kind":"diagonal"},"theta":[1,2,3],"covariance":[[1,0],[0,1]]}"#,
            "p.json",
        )
        .unwrap();
        let e = spec.build(&dataset(2, 2), "p.json").unwrap_err();
        assert!(e.to_string().contains("theta has 3 entries"), "{e}");
        let e = spec.build(&dataset(3, 3), "p.json").unwrap_err();
        assert!(e.to_string().contains("covariance is 2x2"), "{e}");
        let spec = PolicySpec::from_json(
            r#"{"kind":"gaussian","basis":{"kind":"diagonal"},"theta":[1,2],"covariance":[[1,2],[2,1]]}"#,
            "p.json",
        )
        .unwrap();
        assert!(matches!(
            spec.build(&dataset(2, 2), "p.json"),
            Err(PolicyFileError::Policy { .. })
        ));
    }
}
