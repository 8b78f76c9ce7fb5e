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
//!
//! # Example
//!
//! Reading demonstrations from CSV (docs/formats.md): two episodes of a 1-D system with two
//! reward features; a malformed file is an error that names its line.
//!
//! ```
//! use girl_mdp::formats::read_demonstrations_csv;
//!
//! let csv = "episode,step,s0,a0,phi0,phi1\n\
//!            0,0,1.0,-0.5,-1.0,-0.25\n\
//!            0,1,0.5,-0.2,-0.25,-0.04\n\
//!            1,0,2.0,-1.0,-4.0,-1.0\n";
//! let data = read_demonstrations_csv(csv.as_bytes(), "demos.csv")?;
//! assert_eq!((data.n_episodes(), data.total_steps()), (2, 3));
//! assert_eq!((data.state_dim(), data.feature_dim()), (1, 2));
//! assert_eq!(data.episode(0).features(1), &[-0.25, -0.04]);
//!
//! let bad = "episode,step,s0,a0,phi0\n0,0,1.0,oops,-1.0\n";
//! let err = read_demonstrations_csv(bad.as_bytes(), "bad.csv").unwrap_err();
//! assert!(err.to_string().contains("bad.csv, line 2, column 4 (a0)"), "{err}");
//! # Ok::<(), girl_mdp::formats::FormatError>(())
//! ```

mod dataset;
mod env;
mod error;
pub mod formats;
mod param;
pub mod rng;
mod summary;

pub use dataset::{Dataset, DatasetBuilder, Episode};
pub use env::{
    ActionSampler, Environment, StateActionFeatures, Transition, rollout, rollout_with_limit,
};
pub use error::{Field, MdpError};
pub use param::{DEFAULT_MAX_BYTES, Discount, InvalidParameter, SizeLimit, TooLarge, format_bytes};
pub use summary::FeatureSummary;

/// Result alias for this crate.
pub type Result<T, E = MdpError> = std::result::Result<T, E>;
