use std::fmt;

/// Which per-step array of a dataset a value belongs to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Field {
    /// The state `s_t`.
    State,
    /// The action `a_t`.
    Action,
    /// The reward features `φ(s_t, a_t)`.
    Feature,
}

impl fmt::Display for Field {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Field::State => "state",
            Field::Action => "action",
            Field::Feature => "reward feature",
        })
    }
}

/// Everything that can be wrong with a dataset or an environment call.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum MdpError {
    /// The dataset has no episode.
    #[error("the dataset has no episodes")]
    EmptyDataset,
    /// An episode has no step.
    #[error("episode {episode} has no steps")]
    EmptyEpisode {
        /// 0-based episode index.
        episode: usize,
    },
    /// A dimension (state, action or feature) is zero where it must be positive.
    #[error("{field} dimension must be positive")]
    ZeroDimension {
        /// Which array.
        field: Field,
    },
    /// A per-step slice has the wrong length.
    #[error(
        "{field} at episode {episode}, step {step} has {found} components, expected {expected}"
    )]
    StepDimension {
        /// Which array.
        field: Field,
        /// 0-based episode index.
        episode: usize,
        /// 0-based step within the episode.
        step: usize,
        /// Expected length.
        expected: usize,
        /// Length found.
        found: usize,
    },
    /// A whole array has a length that is not `total_steps × dim`.
    #[error("{field} array has length {found}, expected {expected} (total steps × dimension)")]
    ArrayLength {
        /// Which array.
        field: Field,
        /// Expected length.
        expected: usize,
        /// Length found.
        found: usize,
    },
    /// A value is NaN or infinite.
    #[error(
        "{field} component {component} at episode {episode}, step {step} is not finite ({value})"
    )]
    NonFinite {
        /// Which array.
        field: Field,
        /// 0-based episode index.
        episode: usize,
        /// 0-based step within the episode.
        step: usize,
        /// 0-based component.
        component: usize,
        /// The offending value.
        value: f64,
    },
    /// Episode offsets are not `0 = o_0 < o_1 < … < o_N = total_steps`.
    #[error("episode offsets are invalid: {reason}")]
    InvalidOffsets {
        /// What is wrong.
        reason: String,
    },
    /// The terminal flags do not have one entry per episode.
    #[error("{found} terminal flags for {expected} episodes")]
    TerminalFlags {
        /// Number of episodes.
        expected: usize,
        /// Number of flags.
        found: usize,
    },
    /// A request for more episodes than the dataset holds.
    #[error("requested {requested} episodes but the dataset has {available}")]
    NotEnoughEpisodes {
        /// Requested count.
        requested: usize,
        /// Available count.
        available: usize,
    },
    /// A rollout parameter is invalid.
    #[error("invalid rollout: {0}")]
    InvalidRollout(String),
    /// A scalar parameter is outside its domain.
    #[error(transparent)]
    InvalidParameter(#[from] crate::InvalidParameter),
    /// A requested size exceeds the memory limit or overflows.
    #[error(transparent)]
    TooLarge(#[from] crate::TooLarge),
}
