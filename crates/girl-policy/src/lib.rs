//! Differentiable policies `π_θ(a|s)` and their scores `∇_θ log π_θ(a|s)`.
//!
//! What belongs here: the [`DifferentiablePolicy`] trait, the [`GaussianPolicy`] with a mean
//! linear in θ over a state basis ([`MeanModel`]) and a fixed covariance, and (later) the Gibbs
//! policy and maximum-likelihood fitting. Every score is analytic and written into a
//! caller-provided buffer, so estimators can evaluate it per step without allocating.
//!
//! What never belongs here: environments, rollouts of a particular environment, gradient
//! estimation over episodes, file I/O or printing.

mod basis;
mod error;
mod gaussian;
mod gaussian_mle;

pub use basis::{
    ActionBlockBasis, GaussianRbfBasis, LinearBasis, MAX_DEFAULT_RANGE_DIM, PolynomialBasis,
    SharedBasis, StateBasis, StateBasisKind,
};
pub use error::PolicyError;
pub use gaussian::{GaussianPolicy, MAX_ACTION_DIM, MeanModel};
pub use gaussian_mle::{CovarianceFit, GaussianFit, GaussianMle};
pub use girl_mdp::ActionSampler;

/// Result alias for this crate.
pub type Result<T, E = PolicyError> = std::result::Result<T, E>;

/// A stochastic policy `π_θ(a|s)` differentiable in its parameters `θ ∈ R^d`.
///
/// Sampling comes from the [`ActionSampler`] supertrait. Implementations must not allocate in
/// [`log_density`](Self::log_density) or [`score`](Self::score): estimators call them once per
/// step.
pub trait DifferentiablePolicy: ActionSampler {
    /// Number of parameters `d`.
    fn n_params(&self) -> usize;
    /// The parameters `θ`.
    fn params(&self) -> &[f64];
    /// Replaces `θ` (length `d`, finite), keeping everything else.
    fn set_params(&mut self, theta: &[f64]) -> Result<()>;
    /// `log π_θ(action | state)`.
    fn log_density(&self, state: &[f64], action: &[f64]) -> f64;
    /// Writes the score `g = ∇_θ log π_θ(action | state)` into `out` (length `d`).
    fn score(&self, state: &[f64], action: &[f64], out: &mut [f64]);
}
