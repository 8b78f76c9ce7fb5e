//! IRL solvers for gradient inverse reinforcement learning (Pirotta & Restelli, AAAI 2016):
//! PGIRL, GIRL and the Theorem 2 error bound.
//!
//! **Start here:** [`IrlProblem`] — a dataset, the expert's policy, an estimator and `γ` —
//! solved by a [`Solver`] (PGIRL, fast GIRL, paper-faithful GIRL or Σ-GIRL) into one
//! [`IrlSolution`] ([`GradientProblem`]: the same from per-episode gradient samples alone):
//! weights on the simplex, kept and dropped features, `D` with its standard errors, the solver's
//! diagnostics, the Theorem 2 bound (or why it is unavailable) and the time of each stage.
//!
//! What belongs here: everything that turns a policy-gradient Jacobian `D = D_θJ ∈ R^{d×q}`
//! (or, for GIRL with a general reward, a dataset, a policy, a reward model and an estimator)
//! into reward weights with diagnostics:
//! - feature pre-processing of docs/method.md §4 step 2 ([`preprocess_jacobian`],
//!   [`preprocess_dataset`]);
//! - [`Pgirl`], docs/method.md §4 (Gram plane or min-norm direction, sparsest member or
//!   max-expert-value selection, the sign rule);
//! - [`Girl`], linear GIRL on a cached `D`, docs/method.md §5 (exact active-set QP for `x = 2`,
//!   simplex-method LP for `x ∈ {1, ∞}`);
//! - [`GeneralGirl`], GIRL with a general reward [`ParametricReward`] (paper-faithful
//!   mode of docs/method.md §5.3: COBYLA, each evaluation the estimator applied to `R(·; ω)` on
//!   every step in double-double arithmetic);
//! - [`SigmaGirl`], Σ-GIRL (docs/method.md §11): the covariance-weighted residual with its
//!   asymptotic χ² test ([`chi2`]); [`IntentionClustering`], EM clustering of agents by
//!   intention on their Σ-GIRL losses;
//! - the Theorem 2 error bound, docs/method.md §6 ([`inradius`], [`theorem2_bound`], [`error_bound`],
//!   [`data_driven_epsilon`], [`data_driven_bound`]).
//!
//! With the `serde` feature (on by default) every result and diagnostics type is
//! `Serialize`, matrices as lists of rows, and [`record`] holds the JSON records the `girl`
//! command and the Python package both write.
//!
//! Invariants: this crate performs no I/O, prints nothing and draws no random numbers except
//! two fixed-seed `ChaCha8Rng` streams, independent of any data seed: the starts of the
//! sparsest-member local search (seed `0x5A4D1F`, stream 0; docs/method.md §4 step 5) and the 7
//! random starts of the non-linear GIRL search (same seed, stream 1; docs/method.md §5). Every tolerance of the spec is a named parameter with the spec's value
//! as its default. Weights are always returned on the simplex `Δ^{q−1}` in the caller's
//! feature numbering, dropped features at 0.

pub mod baselines;
mod bound;
pub mod chi2;
mod cluster;
mod cobyla_search;
mod error;
mod general;
mod girl;
mod linalg;
mod lp;
mod lspi;
mod pgirl;
mod preprocess;
mod problem;
mod qp;
#[cfg(feature = "serde")]
pub mod record;
mod sigma;
pub mod simplex;
mod sparsest;

pub use baselines::{
    ClassifierFit, Csi, CsiFit, LargeMarginClassifier, ReirlFit, RelativeEntropyIrl, Scirl,
    ScirlFit, discounted_feature_counts,
};
pub use bound::{
    AFFINE_RANK_TOL, BoundUnavailable, DATA_DRIVEN_BOUND_ASSUMPTIONS, DEFAULT_CONFIDENCE_DELTA,
    DataDrivenBound, ErrorBound, Inradius, data_driven_bound, data_driven_epsilon, error_bound,
    inradius, theorem2_bound,
};
pub use cluster::{
    ClusterCount, ClusterTermination, ClusteringResult, IntentionAgent, IntentionClustering,
    RestartReport, select_clusters,
};
pub use error::SolveError;
pub use general::{
    COBYLA_FTOL_REL, COBYLA_STALL_FTOL, COBYLA_XTOL_REL, DEFAULT_MAX_EVALUATIONS, Domain,
    GeneralGirl, GeneralGirlDiagnostics, GeneralGirlResult, LinearReward, MULTI_START_SEED,
    Optimizer, ParametricReward, SearchTermination, SimplexConstraints, StartReport,
};
pub use girl::{Girl, GirlDiagnostics, GirlNorm, GirlResult, GirlTermination};
/// The double-double number of [`ParametricReward::value_compensated`].
pub use girl_gradient::DoubleDouble;
pub use linalg::RANK_EPS;
pub use lspi::{
    DEFAULT_LSPI_MAX_ITERATIONS, DEFAULT_LSPI_RIDGE, DEFAULT_LSPI_WEIGHT_TOLERANCE, GreedyPolicy,
    LinearStateActionReward, LinearStateReward, Lspi, LspiProblem, LspiResult, LspiTermination,
    Reward, Transitions, clear_simd_upper_state,
};
pub use pgirl::{
    Branch, NullSpaceSelection, Pgirl, PgirlDiagnostics, PgirlResult, PlaneVariant,
    expert_feature_expectations,
};
pub use preprocess::{
    DropReason, DroppedFeature, FeatureSelection, PreprocessOptions, preprocess_dataset,
    preprocess_jacobian,
};
pub use problem::{
    Algorithm, GradientProblem, IrlProblem, IrlSolution, SigmaGirlDiagnostics, Solver,
    SolverDiagnostics, Timing,
};
pub use sigma::{
    ChiSquareTest, SigmaGirl, SigmaGirlResult, SigmaObjective, SigmaStart, SigmaTermination,
    StartOrigin,
};
pub use sparsest::{SPARSEST_SEED, SearchMode, SparsestOptions};

/// Result alias for this crate.
pub type Result<T, E = SolveError> = std::result::Result<T, E>;
