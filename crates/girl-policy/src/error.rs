/// Everything that can be wrong when building or updating a policy.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum PolicyError {
    /// A parameter vector has the wrong length.
    #[error("the policy has {expected} parameters but {found} were given")]
    ParamLength {
        /// `d`.
        expected: usize,
        /// Length given.
        found: usize,
    },
    /// A parameter is NaN or infinite.
    #[error("parameter {index} is not finite ({value})")]
    NonFiniteParam {
        /// Index in θ.
        index: usize,
        /// The value.
        value: f64,
    },
    /// The covariance matrix has the wrong shape.
    #[error("the covariance is {rows}x{cols}, expected {expected}x{expected}")]
    CovarianceShape {
        /// Action dimension `m`.
        expected: usize,
        /// Rows given.
        rows: usize,
        /// Columns given.
        cols: usize,
    },
    /// The covariance is not symmetric positive definite (or has non-finite entries).
    #[error("the covariance is not symmetric positive definite: {0}")]
    CovarianceNotPositiveDefinite(String),
    /// A dimension is zero or too large.
    #[error("invalid dimension: {0}")]
    Dimension(String),
    /// A state basis has invalid parameters (non-finite centres, non-positive widths, …).
    #[error("invalid state basis: {0}")]
    InvalidBasis(String),
    /// The least-squares design matrix of a Gaussian MLE is rank-deficient and no ridge was
    /// given: the maximum-likelihood θ is not unique.
    #[error(
        "the design matrix has rank {rank} but the policy has {n_params} parameters: \
         the maximum-likelihood estimate is not unique (add a ridge penalty or more varied states)"
    )]
    RankDeficient {
        /// Numerical rank found (singular values above the stated tolerance).
        rank: usize,
        /// Number of parameters `d`.
        n_params: usize,
    },
    /// A dataset does not match the policy's dimensions.
    #[error("the dataset's {what} is {found}, the policy expects {expected}")]
    DatasetShape {
        /// Which dimension.
        what: &'static str,
        /// What the policy expects.
        expected: usize,
        /// What the dataset has.
        found: usize,
    },
    /// A discrete action is not an integer.
    #[error("the action at episode {episode}, step {step} is {value}, not an integer")]
    NonIntegralAction {
        /// 0-based episode index.
        episode: usize,
        /// 0-based step within the episode.
        step: usize,
        /// The action found.
        value: f64,
    },
    /// A discrete action is outside `0..n_actions`.
    #[error("the action at episode {episode}, step {step} is {value}, not one of 0..{n_actions}")]
    ActionOutOfRange {
        /// 0-based episode index.
        episode: usize,
        /// 0-based step within the episode.
        step: usize,
        /// The action found.
        value: f64,
        /// Number of actions.
        n_actions: usize,
    },
    /// Per-step weights are invalid (wrong count, negative, non-finite or all zero).
    #[error("invalid sample weights: {0}")]
    InvalidWeights(String),
    /// A scalar parameter (a fitting hyper-parameter, a temperature) is out of its domain.
    #[error(transparent)]
    InvalidParameter(#[from] girl_mdp::InvalidParameter),
    /// An error of the data layer (a dataset, a size limit).
    #[error(transparent)]
    Mdp(#[from] girl_mdp::MdpError),
    /// A matrix decomposition failed (e.g. a Hessian that is not positive definite).
    #[error("linear algebra failure: {0}")]
    Linalg(String),
}

/// Checks a parameter vector: length `expected`, every entry finite.
pub(crate) fn check_params(expected: usize, theta: &[f64]) -> crate::Result<()> {
    if theta.len() != expected {
        return Err(PolicyError::ParamLength {
            expected,
            found: theta.len(),
        });
    }
    if let Some(index) = theta.iter().position(|v| !v.is_finite()) {
        return Err(PolicyError::NonFiniteParam {
            index,
            value: theta[index],
        });
    }
    Ok(())
}

/// Checks per-step fit weights: one per step of `data`, finite, non-negative, not all zero.
pub(crate) fn check_step_weights(data: &girl_mdp::Dataset, weights: &[f64]) -> crate::Result<()> {
    if weights.len() != data.total_steps() {
        return Err(PolicyError::InvalidWeights(format!(
            "{} weights for {} steps",
            weights.len(),
            data.total_steps()
        )));
    }
    if let Some((i, w)) = weights
        .iter()
        .enumerate()
        .find(|(_, w)| !(w.is_finite() && **w >= 0.0))
    {
        return Err(PolicyError::InvalidWeights(format!(
            "weight {i} is {w}, not a finite non-negative number"
        )));
    }
    if weights.iter().all(|w| *w == 0.0) {
        return Err(PolicyError::InvalidWeights("every weight is zero".into()));
    }
    Ok(())
}
