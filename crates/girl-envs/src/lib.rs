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
