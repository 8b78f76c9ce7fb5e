//! The one protocol every experiment follows: a configuration, the cells it splits into (each with
//! its own seed), running one cell, and turning every cell into output files and a report section.
//!
//! [`grid`](crate::grid) lists the experiments and runs their cells, [`shard`](crate::shard)
//! splits them over machines and merges them back, [`report`](crate::report) writes their outputs:
//! all three are written once, against [`Protocol`], and know nothing of a particular experiment.

use std::fmt::Debug;
use std::path::{Path, PathBuf};

use serde::Serialize;
use serde::de::DeserializeOwned;

use crate::Result;

/// An experiment of a reproduction run.
///
/// A **cell** is the unit of work, of randomness and of distribution: [`run_cell`] computes it
/// from the configuration, the master seed and its key alone, so its result is the same whatever
/// the thread count, the shard that computes it or the other experiments selected. Seeds come
/// from [`cell_seed`](crate::vocabulary::cell_seed)`(master, factors)` over the key's random
/// factors (an experiment tag, then e.g. dimension, weight-vector and dataset index), never from
/// the cell's position in the schedule. Keys and cells are written to shard files as JSON and
/// read back exactly, so [`write_outputs`] gives the same bytes for a single-machine run and for
/// merged shards.
///
/// # Adding an experiment
///
/// Implement this trait on a unit struct in its own module, then add one line for it to the
/// `experiments!` list in `grid.rs` (its field name in [`GridSpec`](crate::grid::GridSpec), its
/// variant name and the type). Nothing else changes: the command-line name, the grid, sharding,
/// merging, `cells.jsonl` and `REPORT.md` follow from the trait. The module uses
/// [`vocabulary`](crate::vocabulary) for what experiments share, never another experiment.
///
/// ```
/// use std::path::Path;
///
/// use girl_experiments::protocol::{Outputs, Protocol};
/// use girl_experiments::vocabulary::cell_seed;
/// use girl_experiments::{ExperimentError, Result};
/// use serde::{Deserialize, Serialize};
///
/// /// A toy experiment: the mean of `draws` uniform numbers, `repetitions` times.
/// pub struct MeanOfUniforms;
///
/// #[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
/// pub struct MeanConfig {
///     pub repetitions: usize,
///     pub draws: usize,
/// }
///
/// #[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
/// pub struct MeanKey {
///     pub repetition: usize,
/// }
///
/// #[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
/// pub struct MeanCell {
///     pub mean: f64,
/// }
///
/// impl Protocol for MeanOfUniforms {
///     const NAME: &'static str = "mean";
///     type Config = MeanConfig;
///     type Key = MeanKey;
///     type Cell = MeanCell;
///
///     fn config(_seed: u64, quick: bool) -> MeanConfig {
///         MeanConfig { repetitions: if quick { 2 } else { 20 }, draws: 100 }
///     }
///
///     fn validate(c: &MeanConfig) -> Result<()> {
///         if c.repetitions == 0 || c.draws == 0 {
///             return Err(ExperimentError::Config("mean: needs repetitions and draws".into()));
///         }
///         Ok(())
///     }
///
///     fn cells(c: &MeanConfig) -> Vec<MeanKey> {
///         (0..c.repetitions).map(|repetition| MeanKey { repetition }).collect()
///     }
///
///     fn run_cell(c: &MeanConfig, master: u64, key: &MeanKey) -> Result<MeanCell> {
///         use rand::RngExt;
///         const SEED_TAG: u64 = 0x5E;
///         let seed = cell_seed(master, &[SEED_TAG, key.repetition as u64]);
///         let mut rng = girl_mdp::rng::stream(seed, 0);
///         let sum: f64 = (0..c.draws).map(|_| rng.random::<f64>()).sum();
///         Ok(MeanCell { mean: sum / c.draws as f64 })
///     }
///
///     fn write_outputs(
///         _c: &MeanConfig,
///         cells: &[(&MeanKey, &MeanCell)],
///         out: &Path,
///     ) -> Result<Outputs> {
///         let mut csv = String::from("repetition,mean\n");
///         for (key, cell) in cells {
///             csv.push_str(&format!("{},{}\n", key.repetition, cell.mean));
///         }
///         let path = out.join("mean.csv");
///         girl_experiments::write_file(&path, &csv)?;
///         Ok(Outputs {
///             files: vec![path],
///             section: format!("## Mean of uniforms\n\n{} repetitions.\n", cells.len()),
///         })
///     }
/// }
///
/// let c = MeanOfUniforms::config(7, true);
/// MeanOfUniforms::validate(&c).unwrap();
/// let keys = MeanOfUniforms::cells(&c);
/// let a = MeanOfUniforms::run_cell(&c, 7, &keys[1]).unwrap();
/// assert_eq!(a, MeanOfUniforms::run_cell(&c, 7, &keys[1]).unwrap());
/// assert!((0.0..1.0).contains(&a.mean));
/// ```
///
/// [`run_cell`]: Protocol::run_cell
/// [`write_outputs`]: Protocol::write_outputs
pub trait Protocol: 'static {
    /// The command-line name (`cargo xtask reproduce NAME`), the tag of its cells in shard files
    /// and `cells.jsonl`, and its field in the grid.
    const NAME: &'static str;

    /// Whether its cells measure wall-clock time (Table 1): they then run one at a time after
    /// every other cell, with nothing competing, and [`strip_timings`](Self::strip_timings) says
    /// what in a cell is a measurement rather than a result.
    const TIMED: bool = false;

    /// Everything that determines its results besides the master seed (part of the grid
    /// fingerprint).
    type Config: Debug + Clone + PartialEq + Serialize + DeserializeOwned + Send + Sync;

    /// The identity of one cell: its random factors (dimension, weight vector, dataset, …).
    type Key: Debug + Clone + PartialEq + Eq + Serialize + DeserializeOwned + Send + Sync;

    /// What one cell computed (one line of a shard file).
    type Cell: Debug + Clone + PartialEq + Serialize + DeserializeOwned + Send + Sync;

    /// The paper's configuration (`quick = false`) or the reduced one CI runs, for master seed
    /// `seed`.
    fn config(seed: u64, quick: bool) -> Self::Config;

    /// Checks a configuration (non-empty lists, increasing episode counts, …); every other
    /// method may assume it passed, and [`run_cell`](Self::run_cell) must not panic if it did not.
    fn validate(config: &Self::Config) -> Result<()>;

    /// Its cells in their stable order (they are numbered in this order after the cells of the
    /// experiments before it).
    fn cells(config: &Self::Config) -> Vec<Self::Key>;

    /// Computes one cell from the configuration, the master seed and the key alone.
    fn run_cell(config: &Self::Config, master: u64, key: &Self::Key) -> Result<Self::Cell>;

    /// Aggregates every cell (in [`cells`](Self::cells) order), writes the experiment's files
    /// (CSV, figures) into `out`, and returns them with its `REPORT.md` section. Given the same
    /// cells it writes the same bytes.
    fn write_outputs(
        config: &Self::Config,
        cells: &[(&Self::Key, &Self::Cell)],
        out: &Path,
    ) -> Result<Outputs>;

    /// Clears what in `cell` is a measurement of this run (wall-clock time, machine, load)
    /// rather than a result; two computations of the same cell are then equal. Nothing by
    /// default.
    fn strip_timings(_cell: &mut Self::Cell) {}
}

/// What [`Protocol::write_outputs`] wrote.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Outputs {
    /// The files written.
    pub files: Vec<PathBuf>,
    /// The experiment's `REPORT.md` section (Markdown starting with a `##` heading).
    pub section: String,
}

impl Outputs {
    /// Writes `contents` to `out/name` and records the file.
    pub fn write(&mut self, out: &Path, name: &str, contents: &str) -> Result<()> {
        let path = out.join(name);
        crate::write_file(&path, contents)?;
        self.files.push(path);
        Ok(())
    }
}
