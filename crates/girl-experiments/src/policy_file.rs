//! The policy file (JSON) of `docs/formats.md`.
//!
//! ```json
//! {"kind": "gaussian", "basis": {"kind": "diagonal"}, "theta": [-0.47, -0.70],
//!  "covariance": [[1, 0], [0, 1]]}
//! ```
//! Basis kinds: `diagonal` (`a_j = θ_j s_j`), `linear` (`a = K s`, θ = K row-major),
//! `polynomial` (`degree`), `rbf` (`centers`, `width`). A file without `theta` asks for θ to be
//! fitted by maximum likelihood from the demonstrations.

use serde::{Deserialize, Serialize};

use girl_policy::{GaussianPolicy, MeanModel};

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
        source: girl_policy::PolicyError,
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
    /// Parses a policy file's contents.
    pub fn from_json(text: &str, source_name: &str) -> Result<Self, PolicyFileError> {
        serde_json::from_str(text).map_err(|e| PolicyFileError::Schema {
            source_name: source_name.to_string(),
            message: e.to_string(),
        })
    }

    /// Whether θ must be fitted from the demonstrations.
    pub fn needs_fit(&self) -> bool {
        match self {
            PolicySpec::Gaussian { theta, .. } | PolicySpec::Gibbs { theta, .. } => theta.is_none(),
        }
    }

    /// The spec of a Gaussian policy (for writing `policy.json` and result records).
    pub fn from_gaussian(policy: &GaussianPolicy, log_likelihood: Option<f64>) -> Option<Self> {
        use girl_policy::DifferentiablePolicy;
        let basis = match policy.mean_model() {
            MeanModel::Diagonal { .. } => BasisSpec::Diagonal,
            MeanModel::Linear { .. } => BasisSpec::Linear,
            _ => return None,
        };
        let m = girl_policy::ActionSampler::action_dim(policy);
        let cov = policy.covariance();
        Some(PolicySpec::Gaussian {
            basis,
            theta: Some(policy.params().to_vec()),
            covariance: (0..m).map(|i| cov[i * m..(i + 1) * m].to_vec()).collect(),
            log_likelihood,
        })
    }

    /// Builds the Gaussian policy for `state_dim`-dimensional states and `action_dim`-dimensional
    /// actions (from the demonstrations), with `theta` given.
    pub fn gaussian(
        &self,
        state_dim: usize,
        action_dim: usize,
        source_name: &str,
    ) -> Result<GaussianPolicy, PolicyFileError> {
        let dim_err = |message: String| PolicyFileError::Dimension {
            source_name: source_name.to_string(),
            message,
        };
        let unsupported = |message: String| PolicyFileError::Unsupported {
            source_name: source_name.to_string(),
            message,
        };
        let PolicySpec::Gaussian {
            basis,
            theta,
            covariance,
            ..
        } = self
        else {
            return Err(unsupported(
                "this command needs a Gaussian policy (continuous actions)".into(),
            ));
        };
        let theta = theta.clone().ok_or_else(|| {
            unsupported(
                "the policy file has no 'theta'; fitting by maximum likelihood is not available yet"
                    .into(),
            )
        })?;
        let m = covariance.len();
        if m != action_dim {
            return Err(dim_err(format!(
                "the covariance is {m}x{m} but the demonstrations have {action_dim}-dimensional actions"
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
                if state_dim != action_dim {
                    return Err(dim_err(format!(
                        "a diagonal basis needs as many state as action dimensions \
                         (demonstrations: {state_dim} and {action_dim})"
                    )));
                }
                MeanModel::Diagonal { dim: state_dim }
            }
            BasisSpec::Linear => MeanModel::Linear {
                state_dim,
                action_dim,
            },
            other => {
                return Err(unsupported(format!(
                    "basis kind {other:?} is not supported yet"
                )));
            }
        };
        let expected = match mean {
            MeanModel::Diagonal { dim } => dim,
            _ => state_dim * action_dim,
        };
        if theta.len() != expected {
            return Err(dim_err(format!(
                "theta has {} entries but the {} basis with {state_dim}-D states and \
                 {action_dim}-D actions has {expected} parameters",
                theta.len(),
                match basis {
                    BasisSpec::Diagonal => "diagonal",
                    _ => "linear",
                }
            )));
        }
        let flat: Vec<f64> = covariance.iter().flatten().copied().collect();
        GaussianPolicy::new(mean, theta, flat).map_err(|source| PolicyFileError::Policy {
            source_name: source_name.to_string(),
            source,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_and_round_trips_a_gaussian_file() {
        let text = r#"{"kind": "gaussian", "basis": {"kind": "diagonal"},
                       "theta": [-0.5, -0.7], "covariance": [[1, 0], [0, 1]]}"#;
        let spec = PolicySpec::from_json(text, "p.json").unwrap();
        let policy = spec.gaussian(2, 2, "p.json").unwrap();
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
        let e = spec.gaussian(2, 2, "p.json").unwrap_err();
        assert!(e.to_string().contains("theta has 3 entries"), "{e}");
        let e = spec.gaussian(3, 3, "p.json").unwrap_err();
        assert!(e.to_string().contains("covariance is 2x2"), "{e}");
        let spec = PolicySpec::from_json(
            r#"{"kind":"gaussian","basis":{"kind":"diagonal"},"theta":[1,2],"covariance":[[1,2],[2,1]]}"#,
            "p.json",
        )
        .unwrap();
        assert!(matches!(
            spec.gaussian(2, 2, "p.json"),
            Err(PolicyFileError::Policy { .. })
        ));
    }
}
