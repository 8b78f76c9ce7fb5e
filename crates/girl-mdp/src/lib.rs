//! Data model for gradient-based inverse reinforcement learning.
//!
//! What belongs here: the [`Dataset`] of episodes (column-wise storage of states, actions and
//! per-step reward features, validated on construction), the [`Environment`], [`ActionSampler`]
//! and [`StateActionFeatures`] traits, [`rollout`] to turn a policy and an environment into a
//! dataset, and the seeded random-stream helper [`rng::stream`].
//!
//! It also parses and writes the demonstration file formats ([`formats`]: CSV and NumPy `.npz`)
//! from readers and to writers; it never opens files itself.
//!
//! What never belongs here: policies' derivatives, gradient estimation, solvers, opening files,
//! printing. This crate is the bottom layer and depends on no other `girl-*` crate.
//!
//! Notation follows Pirotta & Restelli (AAAI 2016) and `docs/method.md` §1: episodes `i = 1..N`,
//! steps `t = 0..T_i-1`, reward features `φ(s, a) ∈ R^q` evaluated on the pre-step state.

mod dataset;
mod env;
mod error;
pub mod formats;
mod param;
pub mod rng;

pub use dataset::{Dataset, DatasetBuilder, Episode};
pub use env::{
    ActionSampler, Environment, StateActionFeatures, Transition, rollout, rollout_with_limit,
};
pub use error::{Field, MdpError};
pub use param::{DEFAULT_MAX_BYTES, Discount, InvalidParameter, SizeLimit, TooLarge, format_bytes};

/// Result alias for this crate.
pub type Result<T, E = MdpError> = std::result::Result<T, E>;
