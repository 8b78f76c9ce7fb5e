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

/// `kind` of a policy file (the parse goes through the flat [`PolicyFile`] so that every error
/// keeps its path: serde loses it inside internally tagged enums).
#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(rename_all = "lowercase")]
enum PolicyKind {
    Gaussian,
    Gibbs,
}

/// `kind` of a basis in a policy file.
#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(rename_all = "lowercase")]
enum BasisKind {
    Diagonal,
    Linear,
    Polynomial,
    Rbf,
}

/// A basis as parsed: every field of every kind, checked against the kind by `into_spec`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct BasisFile {
    kind: BasisKind,
    #[serde(default)]
    degree: Option<usize>,
    #[serde(default)]
    centers: Option<Vec<Vec<f64>>>,
    #[serde(default)]
    width: Option<f64>,
}

/// A policy file as parsed: every field of every kind, checked against the kind by
/// `into_spec`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct PolicyFile {
    kind: PolicyKind,
    basis: BasisFile,
    #[serde(default)]
    theta: Option<Vec<f64>>,
    #[serde(default)]
    covariance: Option<Vec<Vec<f64>>>,
    #[serde(default)]
    n_actions: Option<usize>,
    #[serde(default)]
    temperature: Option<f64>,
    #[serde(default)]
    reference: Option<usize>,
    #[serde(default)]
    log_likelihood: Option<f64>,
}

/// `Err` naming the first field of `present` that is set although `what` has no such field.
fn no_field(what: &str, present: &[(&str, bool)]) -> Result<(), String> {
    match present.iter().find(|(_, set)| *set) {
        Some((name, _)) => Err(format!("{name}: {what} has no field `{name}`")),
        None => Ok(()),
    }
}

fn required<T>(value: Option<T>, path: &str, what: &str) -> Result<T, String> {
    value.ok_or_else(|| format!("missing field `{path}` ({what})"))
}

impl BasisFile {
    fn into_spec(self) -> Result<BasisSpec, String> {
        let BasisFile {
            kind,
            degree,
            centers,
            width,
        } = self;
        Ok(match kind {
            BasisKind::Diagonal | BasisKind::Linear => {
                let name = if matches!(kind, BasisKind::Diagonal) {
                    "a diagonal basis"
                } else {
                    "a linear basis"
                };
                no_field(
                    name,
                    &[
                        ("basis.degree", degree.is_some()),
                        ("basis.centers", centers.is_some()),
                        ("basis.width", width.is_some()),
                    ],
                )?;
                if matches!(kind, BasisKind::Diagonal) {
                    BasisSpec::Diagonal
                } else {
                    BasisSpec::Linear
                }
            }
            BasisKind::Polynomial => {
                no_field(
                    "a polynomial basis",
                    &[
                        ("basis.centers", centers.is_some()),
                        ("basis.width", width.is_some()),
                    ],
                )?;
                BasisSpec::Polynomial {
                    degree: required(degree, "basis.degree", "a polynomial basis needs it")?,
                }
            }
            BasisKind::Rbf => {
                no_field("an rbf basis", &[("basis.degree", degree.is_some())])?;
                BasisSpec::Rbf {
                    centers: required(centers, "basis.centers", "an rbf basis needs it")?,
                    width: required(width, "basis.width", "an rbf basis needs it")?,
                }
            }
        })
    }
}

impl PolicyFile {
    fn into_spec(self) -> Result<PolicySpec, String> {
        let basis = self.basis.into_spec()?;
        Ok(match self.kind {
            PolicyKind::Gaussian => {
                no_field(
                    "a gaussian policy",
                    &[
                        ("n_actions", self.n_actions.is_some()),
                        ("temperature", self.temperature.is_some()),
                        ("reference", self.reference.is_some()),
                    ],
                )?;
                PolicySpec::Gaussian {
                    basis,
                    theta: self.theta,
                    covariance: required(
                        self.covariance,
                        "covariance",
                        "a gaussian policy needs its m x m covariance",
                    )?,
                    log_likelihood: self.log_likelihood,
                }
            }
            PolicyKind::Gibbs => {
                no_field(
                    "a gibbs policy",
                    &[("covariance", self.covariance.is_some())],
                )?;
                PolicySpec::Gibbs {
                    basis,
                    n_actions: required(
                        self.n_actions,
                        "n_actions",
                        "a gibbs policy needs its number of actions",
                    )?,
                    temperature: required(
                        self.temperature,
                        "temperature",
                        "a gibbs policy needs its temperature",
                    )?,
                    reference: self.reference,
                    theta: self.theta,
                    log_likelihood: self.log_likelihood,
                }
            }
        })
    }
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
    /// The demonstrations do not fit the policy's action space (a Gibbs action that is not an
    /// integer in `0..A`): an error of the demonstrations file, named first.
    #[error("{demos_name}: {source} (the actions of the Gibbs policy in {policy_name})")]
    Demonstrations {
        /// The demonstrations' name.
        demos_name: String,
        /// The policy file's name.
        policy_name: String,
        /// The cause (boxed: the error stays small).
        source: Box<crate::PolicyError>,
    },
    /// The policy cannot be evaluated on the demonstrations in f64: θ or the covariance is so
    /// large (or small) that a log-density or a score is not finite.
    #[error("{source_name}: {message}")]
    Numerics {
        /// File name.
        source_name: String,
        /// What, and where in the demonstrations.
        message: String,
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
    ///
    /// A leading UTF-8 byte-order mark is skipped (as the CSV reader does). A value of the
    /// wrong type or an unknown or missing field is reported with its path in the file and
    /// serde's line and column, e.g. `theta[1]: invalid type: null, expected f64 at line 1
    /// column 59`.
    pub fn from_json(text: &str, source_name: &str) -> Result<Self, PolicyFileError> {
        let text = text.strip_prefix('\u{feff}').unwrap_or(text);
        let schema = |message: String| PolicyFileError::Schema {
            source_name: source_name.to_string(),
            message,
        };
        let mut de = serde_json::Deserializer::from_str(text);
        let file: PolicyFile = serde_path_to_error::deserialize(&mut de).map_err(|e| {
            let path = e.path().to_string();
            let inner = e.into_inner();
            schema(if path == "." || path.is_empty() {
                inner.to_string()
            } else {
                format!("{path}: {inner}")
            })
        })?;
        de.end().map_err(|e| schema(e.to_string()))?;
        file.into_spec().map_err(schema)
    }

    /// [`from_json`](Self::from_json) from a reader (a file, a buffer).
    pub fn from_reader<R: Read>(mut reader: R, source_name: &str) -> Result<Self, PolicyFileError> {
        let schema = |message: String| PolicyFileError::Schema {
            source_name: source_name.to_string(),
            message,
        };
        let mut bytes = Vec::new();
        reader
            .read_to_end(&mut bytes)
            .map_err(|e| schema(format!("could not be read: {e}")))?;
        let text = std::str::from_utf8(&bytes).map_err(|e| {
            schema(format!(
                "not UTF-8 text (invalid byte at offset {})",
                e.valid_up_to()
            ))
        })?;
        Self::from_json(text, source_name)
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
    ///
    /// [`build_for`](Self::build_for) with the demonstrations named "the demonstrations" and
    /// the default [`girl_mdp::SizeLimit`].
    pub fn build(&self, data: &Dataset, source_name: &str) -> Result<BuiltPolicy, PolicyFileError> {
        self.build_for(
            data,
            source_name,
            "the demonstrations",
            girl_mdp::SizeLimit::default(),
        )
    }

    /// [`build`](Self::build), naming the demonstrations `demos_name` in the errors that are
    /// theirs ([`PolicyFileError::Demonstrations`]: a Gibbs action that is not an integer in
    /// `0..A`) and sizing the maximum-likelihood fit's matrices against `limit`.
    ///
    /// After the build, the policy is evaluated on every step of `data`: a log-density or a
    /// score `∇_θ log π_θ(a|s)` that is not finite means that θ or the covariance is too large
    /// (or too small) for f64 arithmetic on these data, an error of the policy file
    /// ([`PolicyFileError::Numerics`]), not of the demonstrations.
    pub fn build_for(
        &self,
        data: &Dataset,
        source_name: &str,
        demos_name: &str,
        limit: girl_mdp::SizeLimit,
    ) -> Result<BuiltPolicy, PolicyFileError> {
        let built = self.build_for_estimation(data, source_name, demos_name, limit)?;
        check_numerics(&built.policy, data, source_name)?;
        Ok(built)
    }

    /// [`build_for`](Self::build_for) without its evaluation of the policy on every step, for a
    /// caller whose own pass over the steps evaluates every score: the gradient estimators,
    /// which report a non-finite score or an overflow of their sums
    /// (`girl_gradient::GradientError::is_non_finite`). On such an error,
    /// [`BuiltPolicy::numerics_error`] names the step as `build_for` would have. That pass was
    /// a fifth of `girl fit`'s time on the paper's 5-D LQR (docs/performance.md).
    ///
    /// The estimators do not use the log-density, so where `build_for` would fail on a
    /// log-density that overflows while every score and the estimate are finite, the estimate
    /// this enables is still the exact one of θ (docs/method.md §3.1).
    pub fn build_for_estimation(
        &self,
        data: &Dataset,
        source_name: &str,
        demos_name: &str,
        limit: girl_mdp::SizeLimit,
    ) -> Result<BuiltPolicy, PolicyFileError> {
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
                for (i, row) in covariance.iter().enumerate() {
                    check_invertible_scale(row[i], &format!("covariance[{i}][{i}]"), source_name)?;
                }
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
                            .with_size_limit(limit)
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
                check_invertible_scale(*temperature, "temperature", source_name)?;
                let psi = state_basis(basis)?;
                let reference = reference.unwrap_or(n_actions.saturating_sub(1));
                let k = crate::StateBasis::dim(&psi);
                let d = n_actions.saturating_sub(1).saturating_mul(k);
                if theta.is_none() {
                    // The Newton fit holds d x d Hessians and d-vectors per action.
                    limit
                        .check(
                            || format!("the maximum-likelihood fit of {d} Gibbs parameters"),
                            &[d, d.saturating_add(*n_actions), 2],
                            8,
                        )
                        .map_err(|e| dim_err(e.to_string()))?;
                }
                let given = theta.clone().unwrap_or_else(|| vec![0.0; d]);
                check_theta(&given, d)?;
                let template = GibbsPolicy::new(psi, *n_actions, reference, *temperature, given)
                    .map_err(policy_err)?;
                template.check_dataset(data).map_err(|e| match e {
                    crate::PolicyError::NonIntegralAction { .. }
                    | crate::PolicyError::ActionOutOfRange { .. } => {
                        PolicyFileError::Demonstrations {
                            demos_name: demos_name.to_string(),
                            policy_name: source_name.to_string(),
                            source: Box::new(e),
                        }
                    }
                    other => policy_err(other),
                })?;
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

/// A positive scale the policy divides by (a covariance's diagonal entry, a temperature) must
/// be a normal f64 whose inverse is normal too (about `1e-308 < c < 1e308` and a little
/// inside): otherwise every score underflows to zero or overflows, and the estimated gradient
/// would be meaningless. Non-positive values are left to the policy's own checks.
fn check_invertible_scale(c: f64, path: &str, source_name: &str) -> Result<(), PolicyFileError> {
    if c > 0.0 && !(c.is_normal() && (1.0 / c).is_normal()) {
        return Err(PolicyFileError::Numerics {
            source_name: source_name.to_string(),
            message: format!(
                "{path} = {c:?} is too large (or too small) for f64: the policy divides by it, \
                 and 1/{c:?} = {:?} is not a normal number, so the scores would under- or \
                 overflow (keep it between about 1e-307 and 1e307)",
                1.0 / c
            ),
        });
    }
    Ok(())
}

/// Evaluates `policy` on every step of `data` (see [`PolicySpec::build_for`]).
fn check_numerics(
    policy: &LoadedPolicy,
    data: &Dataset,
    source_name: &str,
) -> Result<(), PolicyFileError> {
    // One dispatch for the whole pass, not two per step.
    match policy {
        LoadedPolicy::Gaussian(p) => check_steps(p, data, source_name),
        LoadedPolicy::Gibbs(p) => check_steps(p, data, source_name),
    }
}

/// [`check_numerics`] for one policy type. Each episode is first evaluated with a branch-free
/// flag (the cheap pass: what it costs is the policy's evaluation); only an episode whose flag
/// is set is evaluated again step by step, to name the first bad step as before: its score if
/// that is not finite, else its log-density.
fn check_steps<P: DifferentiablePolicy>(
    policy: &P,
    data: &Dataset,
    source_name: &str,
) -> Result<(), PolicyFileError> {
    let mut score = vec![0.0; policy.n_params()];
    let (n, m) = (data.state_dim(), data.action_dim());
    for (episode, e) in data.episodes().enumerate() {
        let mut bad = false;
        for (s, a) in e.states().chunks_exact(n).zip(e.actions().chunks_exact(m)) {
            let log_density = policy.log_density(s, a);
            policy.score(s, a, &mut score);
            bad |= !log_density.is_finite() | score.iter().fold(false, |b, v| b | !v.is_finite());
        }
        if bad {
            return Err(first_bad_step(policy, &e, episode, &mut score, source_name));
        }
    }
    Ok(())
}

/// The error naming the first step of episode `e` where `policy`'s score or log-density is not
/// finite (the episode has one).
#[cold]
fn first_bad_step<P: DifferentiablePolicy>(
    policy: &P,
    e: &girl_mdp::Episode<'_>,
    episode: usize,
    score: &mut [f64],
    source_name: &str,
) -> PolicyFileError {
    for step in 0..e.len() {
        let (s, a) = (e.state(step), e.action(step));
        let log_density = policy.log_density(s, a);
        policy.score(s, a, score);
        let bad_score = score.iter().position(|v| !v.is_finite());
        if !log_density.is_finite() || bad_score.is_some() {
            let what = match bad_score {
                Some(p) => format!("score component {p} is {}", score[p]),
                None => format!("log-density is {log_density}"),
            };
            return PolicyFileError::Numerics {
                source_name: source_name.to_string(),
                message: format!(
                    "the policy's {what} at episode {episode}, step {step} of the \
                     demonstrations: theta or the covariance is too large (or too small) for \
                     f64 arithmetic on these data"
                ),
            };
        }
    }
    // Not reached: the evaluation is deterministic, so the flagged episode has a bad step.
    PolicyFileError::Numerics {
        source_name: source_name.to_string(),
        message: format!("the policy is not finite on episode {episode} of the demonstrations"),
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

    #[inline]
    fn score_steps(&self, states: &[f64], actions: &[f64], out: &mut [f64]) {
        match self {
            LoadedPolicy::Gaussian(p) => p.score_steps(states, actions, out),
            LoadedPolicy::Gibbs(p) => p.score_steps(states, actions, out),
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

impl BuiltPolicy {
    /// The error [`PolicySpec::build_for`] reports after its evaluation of the policy on every
    /// step of `data` (the first step whose score or log-density is not finite), or `None` when
    /// every step is finite. For the callers of [`PolicySpec::build_for_estimation`], once their
    /// own pass found a non-finite value.
    pub fn numerics_error(&self, data: &Dataset, source_name: &str) -> Option<PolicyFileError> {
        check_numerics(&self.policy, data, source_name).err()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Two short episodes with `n`-D states and `m`-D actions.
    fn dataset(n: usize, m: usize) -> Dataset<'static> {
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
