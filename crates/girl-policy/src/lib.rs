//! Differentiable policies `π_θ(a|s)`, their scores `∇_θ log π_θ(a|s)`, and their
//! maximum-likelihood fit to demonstrations.
//!
//! What belongs here:
//! - the [`DifferentiablePolicy`] trait;
//! - state bases `ψ(s)` ([`StateBasis`]: [`LinearBasis`], [`PolynomialBasis`],
//!   [`GaussianRbfBasis`] with the paper's grid [`GaussianRbfBasis::paper_rbf_1d`], custom
//!   bases through [`StateBasisKind::Custom`]) and per-action blocks of them
//!   ([`ActionBlockBasis`]);
//! - the [`GaussianPolicy`] with a mean linear in θ ([`MeanModel`]: diagonal or full gain on the
//!   state, or `θᵀψ(s)` over a basis) and a fixed covariance, and its closed-form MLE
//!   ([`GaussianMle`]: weighted, generalized least squares with optional ridge, optionally
//!   fitting Σ);
//! - the [`GibbsPolicy`] (softmax over linear preferences with a temperature and a reference
//!   action) and its penalized MLE by Newton's method ([`GibbsMle`]);
//! - with the `serde` feature (on by default): the policy-file schema of `docs/formats.md`
//!   ([`spec`]: JSON ↔ Gaussian/Gibbs policies, θ fitted by MLE when absent) and the
//!   list-of-rows serialization of matrices shared by the workspace ([`serde_rows`]).
//!
//! The fits implement the paper's section "Approximated Expert's Policy Parameters"
//! (`θ̂ = argmax_θ Π_t π_θ(a_t|s_t)`) with the parameters of `docs/method.md` §7.4 (Gaussian, fixed
//! variance 2; linear, degree-3 polynomial and 5-RBF means) and §8 (mountain-car Gibbs policy,
//! `λ = 1e-2`). Every score is analytic and written into a caller-provided buffer, so estimators
//! can evaluate it per step without allocating.
//!
//! What never belongs here: environments, rollouts of a particular environment, gradient
//! estimation over episodes, file I/O or printing.

mod basis;
mod error;
mod gaussian;
mod gaussian_mle;
mod gibbs;
mod gibbs_mle;
#[cfg(feature = "serde")]
pub mod serde_rows;
#[cfg(feature = "serde")]
pub mod spec;

pub use basis::{
    ActionBlockBasis, GaussianRbfBasis, LinearBasis, MAX_DEFAULT_RANGE_DIM, PolynomialBasis,
    SharedBasis, StateBasis, StateBasisKind,
};
pub use error::PolicyError;
pub use gaussian::{GaussianPolicy, MAX_ACTION_DIM, MeanModel};
pub use gaussian_mle::{CovarianceFit, GaussianFit, GaussianMle};
pub use gibbs::{GibbsPolicy, MAX_ACTIONS};
pub use gibbs_mle::{DEFAULT_GIBBS_L2_PENALTY, GibbsFit, GibbsMle};
pub use girl_mdp::ActionSampler;

/// Result alias for this crate.
pub type Result<T, E = PolicyError> = std::result::Result<T, E>;

/// A stochastic policy `π_θ(a|s)` differentiable in its parameters `θ ∈ R^d`.
///
/// Sampling comes from the [`ActionSampler`] supertrait. Implementations must not allocate in
/// [`log_density`](Self::log_density) or [`score`](Self::score): estimators call them once per
/// step. `Sync`, because the estimators evaluate the score of different episodes on several
/// threads at once.
pub trait DifferentiablePolicy: ActionSampler + Sync {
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
