//! The crate's error type.

/// Everything that can go wrong in a solver call.
///
/// faer's decomposition errors do not implement [`std::error::Error`], so they are mapped into
/// [`SolveError::Decomposition`] with a description rather than wrapped with `#[from]`.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum SolveError {
    /// The Jacobian has no row or no column.
    #[error("the Jacobian is empty ({rows} x {cols})")]
    EmptyJacobian {
        /// Number of rows `d`.
        rows: usize,
        /// Number of columns `q`.
        cols: usize,
    },
    /// A matrix or vector entry is NaN or infinite.
    #[error("{what} contains a non-finite value")]
    NonFinite {
        /// Which input.
        what: &'static str,
    },
    /// Two inputs disagree on the number of reward features.
    #[error("{what}: expected {expected} reward features, found {found}")]
    FeatureCountMismatch {
        /// Which input disagrees.
        what: &'static str,
        /// Number of features of the Jacobian.
        expected: usize,
        /// Number found in the other input.
        found: usize,
    },
    /// Every entry of the Jacobian is exactly 0: every weight vector is a solution, so there
    /// is nothing to recover (e.g. every state of the demonstrations is 0, or the scores
    /// underflowed).
    #[error(
        "the Jacobian D ({rows} x {cols}) is exactly zero: the demonstrations carry no gradient \
         information (are all states zero, or is the policy's covariance so large that every \
         score underflows?), so every weight vector explains them"
    )]
    ZeroJacobian {
        /// `d`.
        rows: usize,
        /// `q`.
        cols: usize,
    },
    /// Feature pre-processing (docs/method.md §4 step 2) dropped every feature.
    #[error(
        "feature pre-processing (docs/method.md §4 step 2) dropped every reward feature: {}",
        crate::preprocess::list_drops(dropped)
    )]
    AllFeaturesDropped {
        /// Each feature with the rule that dropped it.
        dropped: Vec<crate::DroppedFeature>,
    },
    /// A parameter is outside its valid range (one shape across the crates:
    /// [`girl_mdp::InvalidParameter`]; the discount factor is checked by
    /// [`girl_mdp::Discount::new`]).
    #[error(transparent)]
    InvalidParameter(#[from] girl_mdp::InvalidParameter),
    /// A matrix decomposition failed (faer's SVD did not converge).
    #[error("decomposition failed: {0}")]
    Decomposition(String),
    /// The sparsest-member search (docs/method.md §4 step 5) found no support whose restricted null
    /// space is one-dimensional.
    #[error("no support with a one-dimensional restricted null space was found")]
    NoValidSupport,
    /// The policy-gradient estimator failed during a paper-faithful GIRL evaluation.
    #[error("gradient estimation failed: {0}")]
    Gradient(#[from] girl_gradient::GradientError),
    /// An error of a policy (a fitted or evaluated policy, its parameters).
    #[error(transparent)]
    Policy(#[from] girl_policy::PolicyError),
    /// An error of the data layer (a dataset, a size limit).
    #[error(transparent)]
    Mdp(#[from] girl_mdp::MdpError),
}

impl SolveError {
    /// Whether the gradient estimation met a value that is not finite
    /// ([`girl_gradient::GradientError::is_non_finite`]).
    pub fn is_non_finite(&self) -> bool {
        matches!(self, SolveError::Gradient(e) if e.is_non_finite())
    }
}
