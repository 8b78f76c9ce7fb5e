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
    /// Feature pre-processing (docs/method.md §4 step 2) dropped every feature.
    #[error("feature pre-processing dropped every reward feature")]
    AllFeaturesDropped,
    /// A parameter is outside its valid range.
    #[error("invalid parameter `{name}`: {reason}")]
    InvalidParameter {
        /// Parameter name.
        name: &'static str,
        /// What is wrong.
        reason: String,
    },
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
}
