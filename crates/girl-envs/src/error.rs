/// Everything that can go wrong when building a test-bed environment or evaluating its closed
/// forms.
///
/// Every variant is `Send + Sync`; lower-layer errors of the data model and of the policies are
/// wrapped transparently.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum EnvError {
    /// An error of the data model (datasets, rollouts).
    #[error(transparent)]
    Mdp(#[from] girl_mdp::MdpError),
    /// An error of a policy (parameters, covariance).
    #[error(transparent)]
    Policy(#[from] girl_policy::PolicyError),
    /// A matrix, vector or policy has the wrong size.
    #[error("dimension mismatch for {what}: expected {expected}, found {found}")]
    DimensionMismatch {
        /// What was being checked, e.g. `"rows of B"` or `"policy state dimension"`.
        what: String,
        /// The required size.
        expected: usize,
        /// The size found.
        found: usize,
    },
    /// An infinite-horizon quantity (value, Jacobian, Riccati gain) was requested with `γ = 1`
    /// (docs/method.md §1: infinite horizons require `γ < 1`).
    #[error("infinite-horizon quantities require gamma < 1 (got gamma = 1)")]
    UndiscountedInfiniteHorizon,
    /// The closed loop `F = A + BK` is not stable under discounting: `√γ·ρ(F) ≥ 1`, so the
    /// infinite-horizon value diverges (docs/method.md §2).
    #[error(
        "the gain is not stabilizing: spectral radius of A + BK is {spectral_radius}, \
         must be below gamma^(-1/2) = {limit}{}",
        component.map(|j| format!(" (component {j} of the diagonal closed loop)")).unwrap_or_default()
    )]
    GainNotStabilizing {
        /// `ρ(A + BK)`.
        spectral_radius: f64,
        /// `γ^{-1/2}`, the largest admissible spectral radius (exclusive).
        limit: f64,
        /// When `A + BK` is diagonal, the index of its largest-magnitude diagonal entry.
        component: Option<usize>,
    },
    /// The discounted Riccati iteration did not meet its stopping rule (docs/method.md §2
    /// Decision) within the iteration cap, or diverged.
    #[error(
        "the discounted Riccati iteration did not converge after {iterations} iterations \
         (last change ||P_k+1 - P_k||_F = {last_change})"
    )]
    RiccatiNotConverged {
        /// Iterations performed.
        iterations: usize,
        /// `‖P_{k+1} − P_k‖_F` at the last iteration (may be non-finite on divergence).
        last_change: f64,
    },
    /// A matrix that must be positive definite (or semidefinite, as documented where it is
    /// checked) is not.
    #[error("{what} is not positive {}definite", if *semidefinite { "semi" } else { "" })]
    NotPositiveDefinite {
        /// Which matrix, e.g. `"R + γBᵀPB at Riccati iteration 3"`.
        what: String,
        /// Whether positive semidefiniteness was the requirement.
        semidefinite: bool,
    },
    /// A matrix that must be symmetric is not (relative tolerance 1e-12).
    #[error("{what} is not symmetric")]
    NotSymmetric {
        /// Which matrix.
        what: String,
    },
    /// A matrix or vector has a NaN or infinite entry, or a computed quantity overflowed.
    #[error("{what} has a non-finite entry")]
    NonFinite {
        /// Which matrix or quantity.
        what: String,
    },
    /// The weight vector has the wrong length.
    #[error("expected {expected} weights (one per objective), found {found}")]
    WeightsLength {
        /// Number of objectives `q`.
        expected: usize,
        /// Length given.
        found: usize,
    },
    /// The weight vector is not on the simplex `{ω ≥ 0, Σω = 1}` (docs/method.md §1), within 1e-9
    /// on the sum.
    #[error("the weights are not on the simplex: {reason}")]
    WeightsNotOnSimplex {
        /// What is wrong (a negative or non-finite entry, or the sum).
        reason: String,
    },
    /// A scalar parameter is out of its admissible range (the discount factor included:
    /// [`girl_mdp::Discount::new`]).
    #[error(transparent)]
    InvalidParameter(#[from] girl_mdp::InvalidParameter),
    /// The policy's mean model has no closed form here (only `MeanModel::Diagonal` and
    /// `MeanModel::Linear` do).
    #[error("unsupported policy: {0}")]
    UnsupportedPolicy(String),
    /// A dense decomposition (eigenvalues) failed to converge.
    #[error("linear algebra failure: {0}")]
    Linalg(String),
}
