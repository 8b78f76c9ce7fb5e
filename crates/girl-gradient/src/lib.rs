//! Policy-gradient estimators returning the per-feature Jacobian `D = D_θ J ∈ R^{d×q}`.
//!
//! Column `r` of `D` is the policy gradient `∂J_r/∂θ` of the expected discounted return of
//! reward feature `r`; the gradient for linear reward weights `ω` is `Dω` (Pirotta & Restelli,
//! AAAI 2016, "Gradient Inverse Reinforcement Learning"; `docs/method.md` §1, §3). The five
//! estimators of the paper are provided ([`Estimator`]): REINFORCE (R), REINFORCE with the
//! optimal baseline (RB), GPOMDP (G), GPOMDP with the optimal per-step baseline (GB) and eNAC.
//! All are linear in the reward, baselines included, so each computes the whole Jacobian for all
//! `q` features in one pass over the dataset, with no allocation per step.
//!
//! Notation (`docs/method.md` §1): episodes `i = 1..N` of lengths `T_i`, score
//! `g_t = ∇_θ log π_θ(a_t|s_t)`, running score `S_t = Σ_{k≤t} g_k` (undiscounted), episode score
//! `S = S_{T−1}`, per-step rewards `φ_r(t)` (by default the dataset's reward features, see
//! [`StepRewards`]), discounted feature return `R_{i,r} = Σ_t γᵗ φ_r(t)`. Every estimator divides
//! by `N`.
//!
//! Entry points:
//! - [`jacobian`] / [`jacobian_with_rewards`]: the fast path, only `D`;
//! - [`estimate`] / [`estimate_with_rewards`]: `D` with standard errors and per-column
//!   covariances ([`GradientEstimate`]);
//! - [`Workspace`]: the same with reusable accumulators, for repeated calls on one dataset
//!   (GIRL's hundreds of evaluations) without reallocating; [`Workspace::jacobian_into`] writes
//!   into a caller's matrix. The free functions use a per-thread cached workspace (released
//!   when it would retain more than [`CACHED_WORKSPACE_MAX_VALUES`] values), so repeated calls
//!   do not reallocate either;
//! - [`RewardLinearForm`]: an estimator as a fixed linear form in one scalar reward, evaluated in
//!   double-double arithmetic ([`DoubleDouble`]), for searches that evaluate `ĝ` of thousands of
//!   rewards on one dataset (paper-faithful GIRL, docs/method.md §5.3);
//! - [`GradientSamples`]: per-episode contributions `c_i` (`D̂ = mean c_i`) and the full
//!   `dq × dq` covariance of `vec(D̂)` ([`JacobianCovariance`], docs/method.md §11.1).
//!
//! Implementation: R, RB and eNAC accumulate per-episode outer products; G and GB buffer the
//! per-step vectors of a block of steps (episodes) and accumulate them with faer matrix
//! products. Episodes are split into chunks of [`EPISODES_PER_CHUNK`] whose partial sums are
//! added in chunk order; above [`PARALLEL_MIN_WORK`] the chunks run on rayon, in the caller's
//! pool (no pool is ever built here), so results never depend on the number of threads. Scores and rewards are not tested one by one in the hot loop: non-finite values
//! propagate into the result, which is checked, and only then is the dataset rescanned to name
//! the first non-finite score or reward ([`GradientError::NonFinite`]).
//!
//! What belongs here: the estimators, their standard errors, the [`StepRewards`] abstraction of
//! the per-step reward. What never belongs here: girl-gradient never simulates an environment
//! (data arrive as a [`girl_mdp::Dataset`]; simulation appears only in this crate's tests and
//! benches, through `girl-envs`), never draws random numbers, never prints or writes files, and
//! knows nothing about reward recovery (that is `girl-solve`).
//!
//! # Example
//!
//! GB on 500 episodes of the paper's 2-D LQR, against the exact Jacobian of `girl-envs`: every
//! entry lies within 5 standard errors of the truth (seeded, so this check is deterministic).
//!
//! ```
//! use girl_envs::{Horizon, Lqr};
//! use girl_gradient::{Estimator, estimate};
//!
//! let lqr = Lqr::paper(2)?;
//! let expert = lqr.expert_policy(&[0.3, 0.7], 1.0)?;
//! let demos = lqr.simulate(&expert, 500, 7)?; // 500 episodes of 50 steps, seed 7
//! let est = estimate(Estimator::GpomdpBaseline, &demos, &expert, lqr.gamma())?;
//! let exact = lqr.exact_jacobian(&expert, Horizon::Finite(50))?;
//! let stderr = est.stderr.as_ref().expect("estimate reports standard errors");
//! for i in 0..2 {
//!     for r in 0..2 {
//!         let z = (est.jacobian[(i, r)] - exact[(i, r)]) / stderr[(i, r)];
//!         assert!(z.abs() < 5.0, "entry ({i}, {r}): z = {z}");
//!     }
//! }
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

mod buffer;
mod covariance;
mod enac;
mod error;
mod estimator;
mod prefetch;
mod reward_form;
mod rewards;
#[cfg(feature = "serde")]
mod serde_impls;
mod workspace;

use faer::Mat;
use girl_mdp::Dataset;
use girl_policy::DifferentiablePolicy;

pub use covariance::{
    CovarianceEstimator, CovarianceFactor, GradientSamples, JacobianCovariance,
    ParseCovarianceError,
};
pub use enac::ENAC_RELATIVE_TOLERANCE;
pub use error::{GradientError, Quantity};
pub use estimator::{Estimator, ParseEstimatorError};
pub use reward_form::{DoubleDouble, RewardLinearForm, two_product, two_sum};
pub use rewards::{DatasetFeatures, StepRewards};
pub use workspace::{
    CACHED_WORKSPACE_MAX_VALUES, EPISODES_PER_CHUNK, PARALLEL_MIN_WORK, Workspace,
};

/// Result alias for this crate.
pub type Result<T, E = GradientError> = std::result::Result<T, E>;

/// A Jacobian estimate with its sampling uncertainty, from [`estimate`].
///
/// **R, RB, G, GB.** The estimate is the mean of per-episode contributions,
/// `D = (1/N) Σ_i c_i`, with the baselines held at their full-sample values (`docs/method.md` §3,
/// "Standard errors"):
/// R: `c_{i,p,r} = S_p⁽ⁱ⁾ R_{i,r}`; RB: `S_p⁽ⁱ⁾ (R_{i,r} − b_{p,r})`;
/// G: `Σ_t S_{t,p}⁽ⁱ⁾ γᵗ φ_r(t)`; GB: `Σ_t S_{t,p}⁽ⁱ⁾ (γᵗ φ_r(t) − b_{p,r,t})`.
/// Then `stderr_{p,r} = sd_{ddof=1}(c_{·,p,r}) / √N` and
/// `covariance[r] = Ĉ_r = cov_{ddof=1}(c_{·,·,r})` (`d × d`), the per-episode covariance:
/// `Ĉ_r / N` estimates the covariance of column `r` of `D`. (With baselines held fixed this
/// ignores the baselines' own sampling noise, an `O(1/N)` effect.)
///
/// **eNAC.** With `Ψ` the `N × (d+1)` design of rows `ψ_iᵀ`, `x_r` the least-squares
/// coefficients and `RSS_r` the residual sum of squares: `σ̂_r² = RSS_r / (N − rank Ψ)`,
/// `Cov(x_r) = σ̂_r² (ΨᵀΨ)⁺`, `stderr_{p,r} = √Cov(x_r)_{pp}` for `p < d`, and
/// `covariance[r] = N · Cov(x_r)` restricted to the first `d` coordinates, so that, as for the
/// other estimators, `covariance[r] / N` is the covariance of column `r` of the estimate.
///
/// `stderr` and `covariance` are `None` when undefined: `N = 1`, or for eNAC `N ≤ rank Ψ`
/// (a warning says so).
#[derive(Debug, Clone, PartialEq)]
pub struct GradientEstimate {
    /// The `d × q` Jacobian estimate `D`.
    pub jacobian: Mat<f64>,
    /// `d × q` standard errors of the entries of `D` (see the type's documentation).
    pub stderr: Option<Mat<f64>>,
    /// `q` matrices `d × d`: the per-episode covariance `Ĉ_r` of column `r`
    /// (`Ĉ_r / N` is the covariance of the estimate of column `r`).
    pub covariance: Option<Vec<Mat<f64>>>,
    /// Number of episodes `N`.
    pub n_episodes: usize,
    /// The estimator used.
    pub estimator: Estimator,
    /// Human-readable notes, e.g. that the eNAC normal equations were singular and a
    /// pseudo-inverse was used, or why standard errors are undefined.
    pub warnings: Vec<String>,
}

/// The `d × q` Jacobian `D` estimated by `estimator` from `data` (the fast path: one pass, no
/// standard errors), with the dataset's reward features as rewards and discount `gamma`.
///
/// The formulas are on the [`Estimator`] variants (`docs/method.md` §3). Errors: `gamma ∉ (0, 1]`
/// ([`GradientError::InvalidParameter`]), policy and dataset dimensions disagreeing
/// ([`GradientError::DimensionMismatch`]), `N < 2` for RB and GB
/// ([`GradientError::TooFewEpisodes`]), a non-finite score ([`GradientError::NonFinite`],
/// naming the first such episode and step), sums that overflow ([`GradientError::Overflow`]).
/// For eNAC the normal equations are solved through an SVD of their Jacobi-equilibrated form,
/// singular values below [`ENAC_RELATIVE_TOLERANCE`] relative being dropped (the exact solution
/// when they are regular, a pseudo-inverse solution when singular — silently here; [`estimate`]
/// adds a warning).
pub fn jacobian<P>(estimator: Estimator, data: &Dataset, policy: &P, gamma: f64) -> Result<Mat<f64>>
where
    P: DifferentiablePolicy + ?Sized,
{
    workspace::with_cached(|ws| {
        ws.jacobian(estimator, data, policy, gamma, &DatasetFeatures::of(data))
    })
}

/// [`jacobian`] plus standard errors and per-column covariances ([`GradientEstimate`]), in one
/// traversal of the data (`docs/method.md` §3.7): the per-episode contributions are formed
/// during it (R, G) or, once the baselines are known, from the per-episode quantities it kept
/// (RB: `S⁽ⁱ⁾` and `R_i`; GB: the running scores `S_t`), without calling the policy again.
/// Above [`PARALLEL_MIN_WORK`] the chunks of [`EPISODES_PER_CHUNK`] episodes run on rayon;
/// results are bit-identical for any number of threads.
pub fn estimate<P>(
    estimator: Estimator,
    data: &Dataset,
    policy: &P,
    gamma: f64,
) -> Result<GradientEstimate>
where
    P: DifferentiablePolicy + ?Sized,
{
    workspace::with_cached(|ws| {
        ws.estimate(estimator, data, policy, gamma, &DatasetFeatures::of(data))
    })
}

/// What [`Workspace::estimate_with`] computes beyond [`estimate`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct EstimateOptions {
    /// The full `dq × dq` covariance of `vec(D̂)` by this estimator; `None` (the default): not
    /// computed.
    pub full_covariance: Option<CovarianceEstimator>,
}

/// The result of [`Workspace::estimate_with`] / [`estimate_with_options`].
#[derive(Debug, Clone, PartialEq)]
pub struct EstimateWithCovariance {
    /// As from [`estimate`].
    pub estimate: GradientEstimate,
    /// The covariance of `vec(D̂)` when [`EstimateOptions::full_covariance`] asked for it and it
    /// is defined (`N ≥ 2`; for eNAC `N > rank Ψ`), else `None`.
    pub covariance: Option<JacobianCovariance>,
}

/// [`estimate`] with options, e.g. the full covariance of `vec(D̂)`
/// ([`Workspace::estimate_with`] gives the formulas).
pub fn estimate_with_options<P>(
    estimator: Estimator,
    data: &Dataset,
    policy: &P,
    gamma: f64,
    options: EstimateOptions,
) -> Result<EstimateWithCovariance>
where
    P: DifferentiablePolicy + ?Sized,
{
    workspace::with_cached(|ws| {
        ws.estimate_with(
            estimator,
            data,
            policy,
            gamma,
            &DatasetFeatures::of(data),
            options,
        )
    })
}

/// The per-episode contributions `c_i ∈ R^{d×q}` of R, RB, G or GB (`docs/method.md` §3.7,
/// baselines at their full-sample values), whose mean is [`estimate`]'s `D`, as
/// [`GradientSamples`] (sigma-girl's `N × d × q` layout), from the same one-pass kernels.
/// eNAC has none ([`GradientError::NoGradientSamples`]); other errors as [`jacobian`].
pub fn gradient_samples<P>(
    estimator: Estimator,
    data: &Dataset,
    policy: &P,
    gamma: f64,
) -> Result<GradientSamples>
where
    P: DifferentiablePolicy + ?Sized,
{
    workspace::with_cached(|ws| {
        ws.gradient_samples(estimator, data, policy, gamma, &DatasetFeatures::of(data))
    })
}

/// [`jacobian`] with an explicit reward source: `q = rewards.dim()` columns, column `r` the
/// gradient for the per-step reward `rewards(·)[r]`. A non-finite reward is a
/// [`GradientError::NonFinite`].
pub fn jacobian_with_rewards<P, W>(
    estimator: Estimator,
    data: &Dataset,
    policy: &P,
    gamma: f64,
    rewards: &W,
) -> Result<Mat<f64>>
where
    P: DifferentiablePolicy + ?Sized,
    W: StepRewards + ?Sized,
{
    workspace::with_cached(|ws| ws.jacobian(estimator, data, policy, gamma, rewards))
}

/// [`estimate`] with an explicit reward source (`q = rewards.dim()`).
pub fn estimate_with_rewards<P, W>(
    estimator: Estimator,
    data: &Dataset,
    policy: &P,
    gamma: f64,
    rewards: &W,
) -> Result<GradientEstimate>
where
    P: DifferentiablePolicy + ?Sized,
    W: StepRewards + ?Sized,
{
    workspace::with_cached(|ws| ws.estimate(estimator, data, policy, gamma, rewards))
}
