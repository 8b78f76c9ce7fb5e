//! The paper's experiments, their result files and report, and the `girl` command.
//!
//! What belongs here: declarative experiment grids with stable cell order and per-cell seeds,
//! parallel execution (rayon, results collected in cell order), result files (CSV, Markdown),
//! plots, and the `girl` binary. This is the only crate that writes files; its library code still
//! never prints (progress goes through the [`Progress`] observer, drawn by binaries).
//!
//! Experiments available so far:
//! - [`estimators`]: bias and standard error of the five policy-gradient estimators against the
//!   exact finite-horizon LQR gradient (a check of the foundation, not a figure of the paper).

pub mod estimators;
pub mod policy_file;
pub mod provenance;

use std::path::PathBuf;

/// Errors of the experiments layer.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ExperimentError {
    /// An environment or exact-value computation failed.
    #[error(transparent)]
    Env(#[from] girl_envs::EnvError),
    /// A gradient estimate failed.
    #[error(transparent)]
    Gradient(#[from] girl_gradient::GradientError),
    /// Reading or writing a result file failed.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// An invalid experiment configuration.
    #[error("invalid configuration: {0}")]
    Config(String),
}

/// Result alias for this crate.
pub type Result<T, E = ExperimentError> = std::result::Result<T, E>;

/// Observer for long-running grids: binaries draw a progress bar, tests pass [`NoProgress`].
pub trait Progress: Sync {
    /// Called once with the number of cells before the grid starts.
    fn start(&self, _total: u64) {}
    /// Called after each finished cell (from any thread).
    fn tick(&self) {}
    /// Called once when the grid is done.
    fn finish(&self) {}
}

/// A [`Progress`] that does nothing.
#[derive(Debug, Clone, Copy, Default)]
pub struct NoProgress;

impl Progress for NoProgress {}

/// Writes `contents` to `path`, creating parent directories.
pub fn write_file(path: &std::path::Path, contents: &str) -> Result<()> {
    let io = |source| ExperimentError::Io {
        path: path.to_path_buf(),
        source,
    };
    if let Some(parent) = path.parent() {
        std::fs::create_dir_all(parent).map_err(io)?;
    }
    std::fs::write(path, contents).map_err(io)
}
