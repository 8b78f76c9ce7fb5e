//! The paper's experiments, their result files and report, and the `girl` command.
//!
//! What belongs here: declarative experiment grids with stable cell order and per-cell seeds,
//! parallel execution (rayon, results collected in cell order), result files (CSV, Markdown),
//! plots, and the `girl` binary. This is the only crate that writes files; its library code still
//! never prints (progress goes through the [`Progress`] observer, drawn by binaries).
//!
//! Experiments (docs/method.md §7), each a module with its configuration, its per-cell computation,
//! its aggregation into CSV, figures and a report section:
//! - [`fig1`]: the 2-D Pareto frontier and the eNAC-PGIRL planes for 10/100/1000 trajectories;
//! - [`fig2`]: the `L∞` weight error of PGIRL and GIRL against the number of episodes, exact
//!   expert, dimensions 2/5/10/20, five estimators;
//! - [`table1`]: computational times in 5-D (PGIRL, fast GIRL, paper-faithful GIRL);
//! - [`fig3`]: the 1-D LQR with an MLE-fitted expert (linear, polynomial, RBF means);
//! - [`fig4`]: mountain car, PGIRL against SCIRL, CSI, relative-entropy IRL and a classifier
//!   (steps to goal of LSPI on each recovered reward against the number of expert transitions);
//! - [`estimators`]: bias and standard error of the five policy-gradient estimators against the
//!   exact finite-horizon LQR gradient (a check of the foundation, not a figure of the paper).
//!
//! Each implements [`protocol::Protocol`] (configuration, cells and their seeds, running a cell,
//! writing its outputs and report section) and uses [`vocabulary`] for what experiments share.
//! [`grid`] lists the experiments once, declares the cells of a run in a stable order and runs
//! them in parallel (results in cell order, seeds from each cell's random factors); [`shard`]
//! splits a grid over machines (append-only JSONL per shard, resumable, merged back
//! byte-identically); [`report`] turns the cell records into every output file. All three are
//! generic over the protocol.

pub mod estimators;
pub mod fig1;
pub mod fig2;
pub mod fig3;
pub mod fig4;
pub mod grid;
pub mod plot;
/// The policy-file schema, now in `girl_policy::spec` (kept here under its old name).
pub use girl_policy::spec as policy_file;
pub mod protocol;
pub mod provenance;
pub mod report;
pub mod shard;
pub mod sigma;
pub mod stats;
pub mod table1;
#[cfg(test)]
mod tests;
pub mod vocabulary;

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
    /// An IRL solver failed.
    #[error(transparent)]
    Solve(#[from] girl_solve::SolveError),
    /// A policy fit failed.
    #[error(transparent)]
    Policy(#[from] girl_policy::PolicyError),
    /// A dataset operation failed.
    #[error(transparent)]
    Mdp(#[from] girl_mdp::MdpError),
    /// Drawing a figure failed.
    #[error("{path}: drawing failed: {message}")]
    Plot {
        /// The figure file.
        path: PathBuf,
        /// What the plotting backend said.
        message: String,
    },
    /// A shard file is malformed or belongs to another grid.
    #[error("{path}: {message}")]
    Shard {
        /// The shard file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// Reading or writing a result file failed.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// A cell of the grid failed; `source` is why.
    #[error("cell {index} {key}: {source}")]
    Cell {
        /// The cell's number in the grid.
        index: usize,
        /// The cell's key, as in shard files.
        key: String,
        /// What failed.
        source: Box<ExperimentError>,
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
