//! The declarative grid of a reproduction run: which experiments, their sizes, and the cells in a
//! stable order.
//!
//! A **cell** is the unit of work and of randomness: one simulated dataset (generated once at the
//! largest episode count; smaller counts use its prefixes) together with everything computed
//! from it (every estimator, algorithm and prefix). Its seed comes from the master seed and the
//! cell's random factors only (experiment tag, dimension, weight-vector index, dataset index:
//! [`cell_seed`](crate::estimators::cell_seed)), never from its position in the schedule, so a
//! cell's result is the same whatever the thread count, the sharding or the set of experiments
//! selected.
//!
//! Cells are numbered by their position in [`GridSpec::cells`]. [`run_cells`] runs them in
//! parallel with rayon and returns the records in cell order; cells that measure time
//! ([`CellKey::exclusive`], Table 1) run afterwards one at a time on the calling thread, so that
//! nothing else competes with them.

use std::sync::Mutex;

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::{ExperimentError, Progress, Result};
use crate::{estimators, fig1, fig2, fig3, table1};

/// Version of the cell-record format; part of every grid fingerprint.
pub const FORMAT_VERSION: u32 = 1;

/// The default master seed of `cargo xtask reproduce`.
pub const DEFAULT_SEED: u64 = 2016;

/// One experiment of the paper (or the extra estimator check).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Experiment {
    /// Fig. 1, docs/method.md §7.1.
    Fig1,
    /// Fig. 2a-d, §7.2.
    Fig2,
    /// Table 1, §7.3.
    Table1,
    /// Fig. 3a-c, §7.4.
    Fig3,
    /// The estimator-accuracy table (not in the paper).
    Estimators,
}

impl Experiment {
    /// Every experiment, in report order.
    pub const ALL: [Experiment; 5] = [
        Experiment::Fig1,
        Experiment::Fig2,
        Experiment::Table1,
        Experiment::Fig3,
        Experiment::Estimators,
    ];

    /// The command-line name (`fig1`, `fig2`, `table1`, `fig3`, `estimators`).
    pub fn name(self) -> &'static str {
        match self {
            Experiment::Fig1 => "fig1",
            Experiment::Fig2 => "fig2",
            Experiment::Table1 => "table1",
            Experiment::Fig3 => "fig3",
            Experiment::Estimators => "estimators",
        }
    }

    /// The experiment called `name`, if any.
    pub fn from_name(name: &str) -> Option<Experiment> {
        Experiment::ALL.into_iter().find(|e| e.name() == name)
    }
}

/// Everything that determines a run's results: the master seed and each selected experiment's
/// configuration. Serialized into every shard file; its [`fingerprint`](Self::fingerprint)
/// identifies the grid.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GridSpec {
    /// [`FORMAT_VERSION`] of the records.
    pub format: u32,
    /// Master seed.
    pub seed: u64,
    /// Whether this is the reduced (`--quick`) grid.
    pub quick: bool,
    /// Fig. 1, if selected.
    pub fig1: Option<fig1::Fig1Config>,
    /// Fig. 2, if selected.
    pub fig2: Option<fig2::Fig2Config>,
    /// Table 1, if selected.
    pub table1: Option<table1::Table1Config>,
    /// Fig. 3, if selected.
    pub fig3: Option<fig3::Fig3Config>,
    /// The estimator-accuracy table, if selected.
    pub estimators: Option<estimators::EstimatorGrid>,
}

impl GridSpec {
    /// The paper's grid (`quick = false`) or the reduced CI grid (`quick = true`) for the
    /// selected `experiments`, with master seed `seed`.
    pub fn new(experiments: &[Experiment], seed: u64, quick: bool) -> Self {
        let has = |e| experiments.contains(&e);
        fn pick<T>(quick: bool, full: fn() -> T, reduced: fn() -> T) -> T {
            if quick { reduced() } else { full() }
        }
        Self {
            format: FORMAT_VERSION,
            seed,
            quick,
            fig1: has(Experiment::Fig1)
                .then(|| pick(quick, fig1::Fig1Config::full, fig1::Fig1Config::quick)),
            fig2: has(Experiment::Fig2)
                .then(|| pick(quick, fig2::Fig2Config::full, fig2::Fig2Config::quick)),
            table1: has(Experiment::Table1).then(|| {
                pick(
                    quick,
                    table1::Table1Config::full,
                    table1::Table1Config::quick,
                )
            }),
            fig3: has(Experiment::Fig3)
                .then(|| pick(quick, fig3::Fig3Config::full, fig3::Fig3Config::quick)),
            estimators: has(Experiment::Estimators).then(|| {
                if quick {
                    estimators::EstimatorGrid::quick(seed)
                } else {
                    estimators::EstimatorGrid::full(seed)
                }
            }),
        }
    }

    /// The selected experiments, in report order.
    pub fn experiments(&self) -> Vec<Experiment> {
        let mut v = Vec::new();
        if self.fig1.is_some() {
            v.push(Experiment::Fig1);
        }
        if self.fig2.is_some() {
            v.push(Experiment::Fig2);
        }
        if self.table1.is_some() {
            v.push(Experiment::Table1);
        }
        if self.fig3.is_some() {
            v.push(Experiment::Fig3);
        }
        if self.estimators.is_some() {
            v.push(Experiment::Estimators);
        }
        v
    }

    /// Checks the configuration (non-empty lists, episode counts ≥ 2, …).
    pub fn validate(&self) -> Result<()> {
        if self.format != FORMAT_VERSION {
            return Err(ExperimentError::Config(format!(
                "record format {} is not this version's {FORMAT_VERSION}",
                self.format
            )));
        }
        if let Some(c) = &self.fig1 {
            c.validate()?;
        }
        if let Some(c) = &self.fig2 {
            c.validate()?;
        }
        if let Some(c) = &self.table1 {
            c.validate()?;
        }
        if let Some(c) = &self.fig3 {
            c.validate()?;
        }
        if let Some(g) = &self.estimators
            && (g.dims.is_empty() || g.episodes.is_empty() || g.datasets < 2)
        {
            return Err(ExperimentError::Config(
                "the estimator grid needs dimensions, episode counts and at least 2 datasets"
                    .into(),
            ));
        }
        Ok(())
    }

    /// Every cell, in the stable order that numbers them: experiments in report order, then the
    /// experiment's own nesting (dimension, weight vector, dataset).
    pub fn cells(&self) -> Vec<CellKey> {
        let mut cells = Vec::new();
        if self.fig1.is_some() {
            cells.push(CellKey::Fig1);
        }
        if let Some(c) = &self.fig2 {
            for &dim in &c.dims {
                for weights in 0..c.weights {
                    for dataset in 0..c.datasets {
                        cells.push(CellKey::Fig2 {
                            dim,
                            weights,
                            dataset,
                        });
                    }
                }
            }
        }
        if let Some(c) = &self.table1 {
            for dataset in 0..c.datasets {
                cells.push(CellKey::Table1 { dataset });
            }
        }
        if let Some(c) = &self.fig3 {
            for weights in 0..c.weights {
                for dataset in 0..c.datasets {
                    cells.push(CellKey::Fig3 { weights, dataset });
                }
            }
        }
        if let Some(g) = &self.estimators {
            for &dim in &g.dims {
                for dataset in 0..g.datasets {
                    cells.push(CellKey::Estimators { dim, dataset });
                }
            }
        }
        cells
    }

    /// The grid's identity: 16 hex digits of the 64-bit FNV-1a hash of its canonical JSON.
    pub fn fingerprint(&self) -> String {
        let json = serde_json::to_string(self).expect("a GridSpec always serializes");
        let mut h: u64 = 0xcbf2_9ce4_8422_2325;
        for b in json.bytes() {
            h ^= u64::from(b);
            h = h.wrapping_mul(0x0000_0100_0000_01b3);
        }
        format!("{h:016x}")
    }
}

/// The identity of one cell: its experiment and its random factors.
#[derive(Debug, Clone, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(tag = "experiment", rename_all = "lowercase")]
pub enum CellKey {
    /// The single Fig. 1 cell (one 1000-episode dataset).
    Fig1,
    /// Fig. 2: dimension, weight-vector index, dataset index.
    Fig2 {
        /// LQR dimension.
        dim: usize,
        /// Index of the expert weight vector.
        weights: usize,
        /// Index of the dataset for these weights.
        dataset: usize,
    },
    /// Table 1: dataset index.
    Table1 {
        /// Index of the dataset.
        dataset: usize,
    },
    /// Fig. 3: weight-vector index, dataset index.
    Fig3 {
        /// Index of the expert weight vector.
        weights: usize,
        /// Index of the dataset for these weights.
        dataset: usize,
    },
    /// The estimator table: dimension, dataset index.
    Estimators {
        /// LQR dimension.
        dim: usize,
        /// Index of the dataset.
        dataset: usize,
    },
}

impl CellKey {
    /// The experiment the cell belongs to.
    pub fn experiment(&self) -> Experiment {
        match self {
            CellKey::Fig1 => Experiment::Fig1,
            CellKey::Fig2 { .. } => Experiment::Fig2,
            CellKey::Table1 { .. } => Experiment::Table1,
            CellKey::Fig3 { .. } => Experiment::Fig3,
            CellKey::Estimators { .. } => Experiment::Estimators,
        }
    }

    /// Whether the cell measures wall-clock time and must run alone (Table 1).
    pub fn exclusive(&self) -> bool {
        matches!(self, CellKey::Table1 { .. })
    }
}

/// What one cell computed.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "experiment", content = "data", rename_all = "lowercase")]
pub enum CellOutput {
    /// Fig. 1.
    Fig1(fig1::Fig1Cell),
    /// Fig. 2.
    Fig2(fig2::Fig2Cell),
    /// Table 1.
    Table1(table1::Table1Cell),
    /// Fig. 3.
    Fig3(fig3::Fig3Cell),
    /// The estimator table.
    Estimators(estimators::EstimatorCell),
}

/// One finished cell: its number in the grid, its key and its output (one line of a shard file).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CellRecord {
    /// Position in [`GridSpec::cells`].
    pub index: usize,
    /// The cell.
    pub key: CellKey,
    /// Its result.
    pub output: CellOutput,
}

/// Computes one cell of `spec`.
pub fn run_cell(spec: &GridSpec, key: &CellKey) -> Result<CellOutput> {
    let missing = |e: Experiment| {
        ExperimentError::Config(format!(
            "cell of {} but the grid has no {}",
            e.name(),
            e.name()
        ))
    };
    Ok(match key {
        CellKey::Fig1 => {
            let c = spec
                .fig1
                .as_ref()
                .ok_or_else(|| missing(Experiment::Fig1))?;
            CellOutput::Fig1(fig1::run_cell(c, spec.seed)?)
        }
        CellKey::Fig2 {
            dim,
            weights,
            dataset,
        } => {
            let c = spec
                .fig2
                .as_ref()
                .ok_or_else(|| missing(Experiment::Fig2))?;
            CellOutput::Fig2(fig2::run_cell(c, spec.seed, *dim, *weights, *dataset)?)
        }
        CellKey::Table1 { dataset } => {
            let c = spec
                .table1
                .as_ref()
                .ok_or_else(|| missing(Experiment::Table1))?;
            CellOutput::Table1(table1::run_cell(c, spec.seed, *dataset)?)
        }
        CellKey::Fig3 { weights, dataset } => {
            let c = spec
                .fig3
                .as_ref()
                .ok_or_else(|| missing(Experiment::Fig3))?;
            CellOutput::Fig3(fig3::run_cell(c, spec.seed, *weights, *dataset)?)
        }
        CellKey::Estimators { dim, dataset } => {
            let g = spec
                .estimators
                .as_ref()
                .ok_or_else(|| missing(Experiment::Estimators))?;
            CellOutput::Estimators(estimators::run_cell(g, *dim, *dataset)?)
        }
    })
}

/// Runs `cells` (pairs of grid index and key) of `spec`: the parallel ones with rayon in the
/// current thread pool, then the [exclusive](CellKey::exclusive) ones sequentially on this
/// thread. Each finished record is passed to `sink` (e.g. appended to a shard file) and
/// [`Progress::tick`] is called; the records are returned in the order of `cells`.
///
/// The first error stops the run (records already passed to `sink` are kept there).
pub fn run_cells(
    spec: &GridSpec,
    cells: &[(usize, CellKey)],
    progress: &dyn Progress,
    sink: &(dyn Fn(&CellRecord) -> Result<()> + Sync),
) -> Result<Vec<CellRecord>> {
    // The first real error; later cells are skipped once it is set.
    let first_error: Mutex<Option<ExperimentError>> = Mutex::new(None);
    let stopped = || ExperimentError::Config("stopped after an earlier error".into());
    let one = |(index, key): &(usize, CellKey)| -> Result<CellRecord> {
        if first_error
            .lock()
            .expect("no panics while holding the lock")
            .is_some()
        {
            return Err(stopped());
        }
        let out = run_cell(spec, key).and_then(|output| {
            let record = CellRecord {
                index: *index,
                key: key.clone(),
                output,
            };
            sink(&record)?;
            Ok(record)
        });
        progress.tick();
        out.map_err(|e| {
            let mut first = first_error
                .lock()
                .expect("no panics while holding the lock");
            if first.is_none() {
                *first = Some(ExperimentError::Config(format!(
                    "cell {index} {key:?}: {e}"
                )));
            }
            stopped()
        })
    };
    let (parallel, exclusive): (Vec<_>, Vec<_>) =
        cells.iter().cloned().partition(|(_, k)| !k.exclusive());
    let result = parallel.par_iter().map(one).collect::<Result<Vec<_>>>();
    let result = result.and_then(|mut records| {
        for cell in &exclusive {
            records.push(one(cell)?);
        }
        Ok(records)
    });
    match result {
        Ok(mut records) => {
            records.sort_by_key(|r| r.index);
            Ok(records)
        }
        Err(e) => Err(first_error
            .into_inner()
            .expect("no panics while holding the lock")
            .unwrap_or(e)),
    }
}

/// `serde` for an [`Estimator`](girl_gradient::Estimator) as its short name (`r`, `rb`, `g`,
/// `gb`, `enac`).
pub mod estimator_name {
    use girl_gradient::Estimator;
    use serde::{Deserialize, Deserializer, Serializer};

    /// Writes the short name.
    pub fn serialize<S: Serializer>(e: &Estimator, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(e.short_name())
    }

    /// Parses a name.
    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Estimator, D::Error> {
        let s = String::deserialize(d)?;
        s.parse().map_err(serde::de::Error::custom)
    }
}

/// `serde` for a list of [`Estimator`](girl_gradient::Estimator)s as short names.
pub mod estimator_names {
    use girl_gradient::Estimator;
    use serde::{Deserialize, Deserializer, Serialize, Serializer};

    /// Writes the short names.
    pub fn serialize<S: Serializer>(v: &[Estimator], s: S) -> Result<S::Ok, S::Error> {
        v.iter()
            .map(|e| e.short_name())
            .collect::<Vec<_>>()
            .serialize(s)
    }

    /// Parses the names.
    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<Estimator>, D::Error> {
        let v = Vec::<String>::deserialize(d)?;
        v.iter()
            .map(|s| s.parse().map_err(serde::de::Error::custom))
            .collect()
    }
}

/// Draws expert weights uniformly on the simplex `Δ^{n−1}` (Dirichlet(1): normalized `−ln U`,
/// docs/method.md §7.2) from stream 0 of `seed`.
pub fn dirichlet_weights(seed: u64, n: usize) -> Vec<f64> {
    use rand::RngExt;
    let mut rng = girl_mdp::rng::stream(seed, 0);
    let e: Vec<f64> = (0..n).map(|_| -(1.0 - rng.random::<f64>()).ln()).collect();
    let s: f64 = e.iter().sum();
    e.iter().map(|v| v / s).collect()
}

/// Checks that an episode list is non-empty, increasing and at least `min`.
pub(crate) fn check_episodes(what: &str, episodes: &[usize], min: usize) -> Result<()> {
    if episodes.is_empty() || episodes[0] < min || episodes.windows(2).any(|w| w[1] <= w[0]) {
        return Err(ExperimentError::Config(format!(
            "{what}: episode counts must be increasing and at least {min}, got {episodes:?}"
        )));
    }
    Ok(())
}

/// An IRL algorithm of the experiments.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Algorithm {
    /// PGIRL (docs/method.md §4) on the estimated Jacobian, with the data's feature pre-processing.
    Pgirl,
    /// GIRL's linear fast mode (§5): the simplex QP `min ‖Dω‖²` on the cached `D`.
    Girl,
    /// Paper-faithful GIRL (§5): Nelder–Mead re-estimating the gradient at every evaluation.
    GirlPaper,
}

impl Algorithm {
    /// Label for tables and legends.
    pub fn label(self) -> &'static str {
        match self {
            Algorithm::Pgirl => "PGIRL",
            Algorithm::Girl => "GIRL",
            Algorithm::GirlPaper => "GIRL (paper-faithful)",
        }
    }

    /// Name in CSV files (`pgirl`, `girl`, `girl-paper`).
    pub fn name(self) -> &'static str {
        match self {
            Algorithm::Pgirl => "pgirl",
            Algorithm::Girl => "girl",
            Algorithm::GirlPaper => "girl-paper",
        }
    }
}
