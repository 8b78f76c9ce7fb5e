use std::fmt;

use crate::Estimator;

/// Which per-step quantity was not finite in a [`GradientError::NonFinite`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Quantity {
    /// The policy score `g_t = ∇_θ log π_θ(a_t|s_t)`.
    Score,
    /// A per-step reward from the [`StepRewards`](crate::StepRewards) source.
    Reward,
}

impl fmt::Display for Quantity {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Quantity::Score => "score",
            Quantity::Reward => "reward",
        })
    }
}

/// Everything that can go wrong while estimating a policy gradient.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum GradientError {
    /// An error from the data layer.
    #[error(transparent)]
    Mdp(#[from] girl_mdp::MdpError),
    /// A baseline estimator (RB, GB) was given fewer than two episodes: with `N = 1` each
    /// baseline equals the sample and the estimate is identically 0 (`docs/method.md` §3).
    #[error(
        "the {estimator} estimator needs at least 2 episodes, got {n_episodes} (with one episode \
         its baseline equals the sample and the estimate is identically 0)"
    )]
    TooFewEpisodes {
        /// The estimator asked for.
        estimator: Estimator,
        /// Episodes in the dataset.
        n_episodes: usize,
    },
    /// Policy, dataset, reward source or output buffer disagree on a dimension.
    #[error("dimension mismatch: {what} is {found}, expected {expected}")]
    DimensionMismatch {
        /// What was compared, e.g. "policy state dimension".
        what: &'static str,
        /// The dimension required by the dataset (or by the estimate).
        expected: usize,
        /// The dimension found.
        found: usize,
    },
    /// A scalar parameter is outside its domain (the discount factor `γ ∉ (0, 1]`, checked by
    /// [`girl_mdp::Discount::new`]).
    #[error(transparent)]
    InvalidParameter(#[from] girl_mdp::InvalidParameter),
    /// An error of a policy (its score, its parameters).
    #[error(transparent)]
    Policy(#[from] girl_policy::PolicyError),
    /// The policy score or a reward is NaN or infinite at some step.
    #[error(
        "non-finite {quantity} component {component} at episode {episode}, step {step} ({value})"
    )]
    NonFinite {
        /// Score or reward.
        quantity: Quantity,
        /// 0-based episode index.
        episode: usize,
        /// 0-based step within the episode.
        step: usize,
        /// 0-based component.
        component: usize,
        /// The offending value.
        value: f64,
    },
    /// The estimate is not finite although every score and reward is: the accumulated sums
    /// overflowed.
    #[error(
        "the estimate overflowed: every score and reward is finite but their accumulated sums \
         are not"
    )]
    Overflow,
    /// Per-episode gradient samples with a zero dimension (or `N·d·q` overflowing).
    #[error("gradient samples need N, d and q all positive, got N = {n}, d = {d}, q = {q}")]
    EmptySamples {
        /// Episodes.
        n: usize,
        /// Policy parameters.
        d: usize,
        /// Reward features.
        q: usize,
    },
    /// A per-episode gradient sample is NaN or infinite.
    #[error(
        "non-finite gradient sample at episode {episode}, parameter {parameter}, feature \
         {feature} ({value})"
    )]
    NonFiniteSample {
        /// 0-based episode.
        episode: usize,
        /// 0-based policy parameter.
        parameter: usize,
        /// 0-based reward feature.
        feature: usize,
        /// The offending value.
        value: f64,
    },
    /// A covariance of `vec(D)` needs at least two episodes.
    #[error("the {estimator} covariance of vec(D) needs at least 2 episodes, got {n_samples}")]
    TooFewSamples {
        /// The covariance estimator asked for.
        estimator: crate::CovarianceEstimator,
        /// Episodes available.
        n_samples: usize,
    },
    /// A covariance matrix given to `JacobianCovariance::from_matrix` is not a covariance.
    #[error("invalid covariance of vec(D): {0}")]
    InvalidCovariance(String),
    /// Per-episode gradient samples were asked of an estimator that has none (eNAC is one
    /// least-squares fit over all episodes).
    #[error(
        "the {0} estimator has no per-episode gradient contributions (it is a least-squares fit \
         over all episodes); use r, rb, g or gb"
    )]
    NoGradientSamples(Estimator),
    /// A dense linear-algebra routine (the eNAC SVD) did not converge.
    #[error("linear algebra failure: {0}")]
    LinearAlgebra(String),
}

impl GradientError {
    /// Whether the estimator's pass met a value that is not finite: a score or a reward
    /// ([`NonFinite`](Self::NonFinite)) or sums that overflowed ([`Overflow`](Self::Overflow)).
    /// A policy built without its own check (`girl_policy::PolicySpec::build_for_estimation`)
    /// is then evaluated step by step to blame the policy file if it is the cause.
    pub fn is_non_finite(&self) -> bool {
        matches!(
            self,
            GradientError::NonFinite { .. } | GradientError::Overflow
        )
    }
}
