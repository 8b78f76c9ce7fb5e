//! Test-bed environments with closed forms for gradient-based inverse reinforcement learning
//! (Pirotta & Restelli, AAAI 2016).
//!
//! What belongs here: environments that implement [`girl_mdp::Environment`] together with their
//! exact quantities — for the multi-objective LQR of `docs/method.md` §2 ([`Lqr`]): the discounted
//! Riccati gain (the paper's expert), exact finite- and infinite-horizon values `J_r`, exact
//! Jacobians `D = ∂J/∂θ`, state second moments, and the population target of eNAC
//! (`docs/method.md` §3). These are the ground truth that estimators and solvers are tested
//! against.
//!
//! Mountain car ([`MountainCar`], `docs/method.md` §8): the classic dynamics ([`mountain_car::replay`]),
//! the stochastic expert ([`MountainCarExpert`]), the 7×7 RBF reward features ([`RbfFeatures`])
//! and expert demonstrations for a transition budget ([`Demonstrations`]).
//!
//! What never belongs here: gradient estimation from data, IRL solvers, experiment drivers,
//! printing or file I/O. The library never prints or writes files.
//!
//! Conventions (`docs/method.md` §1): the action mean is `a = K s` (`K` negative for a stabilizing
//! gain), reward features are negative costs, `D` is `d × q` with column `r` the gradient of
//! objective `r`, weights live on the simplex.
//!
//! # Example
//!
//! The exact (infinite-horizon) Jacobian of the paper's 2-D LQR at its discounted Riccati expert:
//! it annihilates the expert's weights, and it matches central finite differences of the exact
//! values `J_r(θ)` (the gain `K = diag(θ)`).
//!
//! ```
//! use girl_envs::{Horizon, Lqr};
//! use girl_policy::{DifferentiablePolicy, GaussianPolicy};
//!
//! let lqr = Lqr::paper(2)?;
//! let expert = lqr.expert_policy(&[0.3, 0.7], 1.0)?; // optimal for ω = (0.3, 0.7)
//! let horizon = Horizon::Infinite;
//! let d = lqr.exact_jacobian(&expert, horizon)?; // d × q = 2 × 2
//! // The expert is optimal for ω: the ω-weighted gradient Dω vanishes.
//! for i in 0..2 {
//!     assert!((0.3 * d[(i, 0)] + 0.7 * d[(i, 1)]).abs() < 1e-9);
//! }
//! // Column r is ∂J_r/∂θ: compare with finite differences of the exact values.
//! let at = |theta: Vec<f64>| {
//!     GaussianPolicy::new(expert.mean_model().clone(), theta, expert.covariance().to_vec())
//! };
//! let h = 1e-6;
//! for i in 0..2 {
//!     let mut theta = expert.params().to_vec();
//!     theta[i] += h;
//!     let plus = lqr.exact_values(&at(theta.clone())?, horizon)?;
//!     theta[i] -= 2.0 * h;
//!     let minus = lqr.exact_values(&at(theta)?, horizon)?;
//!     for r in 0..2 {
//!         let fd = (plus[r] - minus[r]) / (2.0 * h);
//!         assert!((fd - d[(i, r)]).abs() < 1e-6 * (1.0 + fd.abs()), "{fd} vs {}", d[(i, r)]);
//!     }
//! }
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

mod error;
mod linalg;
pub mod lqr;
pub mod mountain_car;

pub use error::EnvError;
pub use lqr::{
    Horizon, InitialState, Lqr, LqrBuilder, PAPER_EPSILON, PAPER_GAMMA, PAPER_HORIZON, PAPER_S0,
    RiccatiSolution,
};
pub use mountain_car::{
    Demonstrations, MountainCar, MountainCarExpert, RbfFeatures, StartDistribution,
    UniformRandomPolicy,
};

/// Result alias for this crate.
pub type Result<T, E = EnvError> = std::result::Result<T, E>;
