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
}
