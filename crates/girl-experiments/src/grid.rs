//! The declarative grid of a reproduction run: which experiments, their configurations, and
//! their cells in a stable order.
//!
//! Every experiment implements [`Protocol`]; the `experiments!` list below is the one place
//! that names them, and generates [`Experiment`], the fields of [`GridSpec`], [`CellKey`] and
//! [`CellOutput`] from it. Everything else here, in [`shard`](crate::shard) and in
//! [`report`](crate::report) is written once, against the trait.
//!
//! A **cell** is the unit of work and of randomness (see [`Protocol`]): its seed comes from the
//! master seed and the cell's random factors only
//! ([`cell_seed`](crate::vocabulary::cell_seed)), never from its position in the schedule, so a
//! cell's result is the same whatever the thread count, the sharding or the set of experiments
//! selected.
//!
//! Cells are numbered by their position in [`GridSpec::cells`]: experiments in report order,
//! then each experiment's own order. [`run_cells`] runs them in parallel with rayon and returns
//! the records in cell order; cells that measure time ([`Protocol::TIMED`], Table 1) run
//! afterwards one at a time on the calling thread, so that nothing else competes with them.

use std::sync::Mutex;

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::protocol::{Outputs, Protocol};
use crate::{ExperimentError, Progress, Result};
use crate::{estimators, fig1, fig2, fig3, fig4, table1};

/// Version of the cell-record format; part of every grid fingerprint.
pub const FORMAT_VERSION: u32 = 1;

/// The default master seed of `cargo xtask reproduce`.
pub const DEFAULT_SEED: u64 = 2016;

/// Generates the registry of experiments from one list of `field: Variant => Type` (the field of
/// [`GridSpec`], the variant of [`Experiment`], [`CellKey`] and [`CellOutput`], the
/// [`Protocol`] implementation). The field name, the lowercase variant and `Type::NAME` agree
/// (a test checks it): they are the command-line name and the JSON tag.
macro_rules! experiments {
    ($($(#[$doc:meta])* $field:ident: $variant:ident => $ty:ty,)+) => {
        /// One experiment of the paper (or the extra estimator check), in report order.
        #[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
        #[serde(rename_all = "lowercase")]
        pub enum Experiment {
            $($(#[$doc])* $variant,)+
        }

        impl Experiment {
            /// Every experiment, in report order.
            pub const ALL: &'static [Experiment] = &[$(Experiment::$variant,)+];

            /// The command-line name ([`Protocol::NAME`]).
            pub fn name(self) -> &'static str {
                match self {
                    $(Experiment::$variant => <$ty as Protocol>::NAME,)+
                }
            }
        }

        /// Everything that determines a run's results: the master seed and each selected
        /// experiment's configuration. Serialized into every shard file; its
        /// [`fingerprint`](Self::fingerprint) identifies the grid.
        #[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
        pub struct GridSpec {
            /// [`FORMAT_VERSION`] of the records.
            pub format: u32,
            /// Master seed.
            pub seed: u64,
            /// Whether this is the reduced (`--quick`) grid.
            pub quick: bool,
            $(
                $(#[$doc])*
                /// Its configuration, if selected.
                pub $field: Option<<$ty as Protocol>::Config>,
            )+
        }

        impl GridSpec {
            /// The paper's grid (`quick = false`) or the reduced CI grid (`quick = true`) for the
            /// selected `experiments`, with master seed `seed`.
            pub fn new(experiments: &[Experiment], seed: u64, quick: bool) -> Self {
                Self {
                    format: FORMAT_VERSION,
                    seed,
                    quick,
                    $($field: experiments
                        .contains(&Experiment::$variant)
                        .then(|| <$ty as Protocol>::config(seed, quick)),)+
                }
            }

            /// The selected experiments, in report order.
            pub fn experiments(&self) -> Vec<Experiment> {
                let mut v = Vec::new();
                $(if self.$field.is_some() {
                    v.push(Experiment::$variant);
                })+
                v
            }

            fn validate_experiments(&self) -> Result<()> {
                $(if let Some(c) = &self.$field {
                    <$ty as Protocol>::validate(c)?;
                })+
                Ok(())
            }

            /// Every cell, in the stable order that numbers them: experiments in report order,
            /// then the experiment's own order ([`Protocol::cells`]).
            pub fn cells(&self) -> Vec<CellKey> {
                let mut cells = Vec::new();
                $(if let Some(c) = &self.$field {
                    cells.extend(<$ty as Protocol>::cells(c).into_iter().map(CellKey::$variant));
                })+
                cells
            }
        }

        /// The identity of one cell: its experiment and its [key](Protocol::Key).
        #[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
        #[serde(tag = "experiment", rename_all = "lowercase")]
        pub enum CellKey {
            $($(#[$doc])* $variant(<$ty as Protocol>::Key),)+
        }

        impl CellKey {
            /// The experiment the cell belongs to.
            pub fn experiment(&self) -> Experiment {
                match self {
                    $(CellKey::$variant(_) => Experiment::$variant,)+
                }
            }

            /// Whether the cell measures wall-clock time and must run alone
            /// ([`Protocol::TIMED`]).
            pub fn exclusive(&self) -> bool {
                match self {
                    $(CellKey::$variant(_) => <$ty as Protocol>::TIMED,)+
                }
            }
        }

        /// What one cell computed.
        #[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
        #[serde(tag = "experiment", content = "data", rename_all = "lowercase")]
        pub enum CellOutput {
            $($(#[$doc])* $variant(<$ty as Protocol>::Cell),)+
        }

        impl CellOutput {
            /// The experiment that computed it.
            pub fn experiment(&self) -> Experiment {
                match self {
                    $(CellOutput::$variant(_) => Experiment::$variant,)+
                }
            }

            /// Clears its measurements of this run ([`Protocol::strip_timings`]).
            pub fn strip_timings(&mut self) {
                match self {
                    $(CellOutput::$variant(c) => <$ty as Protocol>::strip_timings(c),)+
                }
            }
        }

        /// Computes one cell of `spec`: an error if the cell's experiment is not in `spec`, its
        /// configuration is invalid, or the key is not one of its cells.
        pub fn run_cell(spec: &GridSpec, key: &CellKey) -> Result<CellOutput> {
            match key {
                $(CellKey::$variant(k) => {
                    run_typed::<$ty>(spec.$field.as_ref(), spec.seed, k).map(CellOutput::$variant)
                })+
            }
        }

        /// Writes every selected experiment's outputs from the complete, ordered `records`;
        /// returns them in report order.
        pub(crate) fn write_experiments(
            spec: &GridSpec,
            records: &[CellRecord],
            out: &std::path::Path,
        ) -> Result<Vec<Outputs>> {
            let mut outputs = Vec::new();
            $(if let Some(c) = &spec.$field {
                let cells: Vec<_> = records
                    .iter()
                    .filter_map(|r| match (&r.key, &r.output) {
                        (CellKey::$variant(k), CellOutput::$variant(o)) => Some((k, o)),
                        _ => None,
                    })
                    .collect();
                outputs.push(<$ty as Protocol>::write_outputs(c, &cells, out)?);
            })+
            Ok(outputs)
        }
    };
}

experiments! {
    /// Fig. 1, docs/method.md §7.1.
    fig1: Fig1 => fig1::Fig1,
    /// Fig. 2a-d, §7.2.
    fig2: Fig2 => fig2::Fig2,
    /// Table 1, §7.3.
    table1: Table1 => table1::Table1,
    /// Fig. 3a-c, §7.4.
    fig3: Fig3 => fig3::Fig3,
    /// The estimator-accuracy table (not in the paper).
    estimators: Estimators => estimators::EstimatorCheck,
    /// Fig. 4 (mountain car), §7.5 and §8.
    fig4: Fig4 => fig4::Fig4,
    /// Σ-GIRL and multiple intentions (not in the paper), §7.7 and §11.
    sigma: Sigma => crate::sigma::SigmaExperiment,
}

impl Experiment {
    /// The experiment called `name`, if any.
    pub fn from_name(name: &str) -> Option<Experiment> {
        Experiment::ALL.iter().copied().find(|e| e.name() == name)
    }
}

impl GridSpec {
    /// Checks the record format and every selected experiment's configuration.
    pub fn validate(&self) -> Result<()> {
        if self.format != FORMAT_VERSION {
            return Err(ExperimentError::Config(format!(
                "record format {} is not this version's {FORMAT_VERSION}",
                self.format
            )));
        }
        self.validate_experiments()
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

impl std::fmt::Display for CellKey {
    /// The key as it appears in shard files (`{"experiment":"fig2","dim":5,…}`).
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match serde_json::to_string(self) {
            Ok(s) => f.write_str(&s),
            Err(_) => write!(f, "{self:?}"),
        }
    }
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

fn run_typed<P: Protocol>(
    config: Option<&P::Config>,
    master: u64,
    key: &P::Key,
) -> Result<P::Cell> {
    let config = config.ok_or_else(|| {
        ExperimentError::Config(format!(
            "a cell of {} but the grid has no {}",
            P::NAME,
            P::NAME
        ))
    })?;
    P::validate(config)?;
    if !P::cells(config).contains(key) {
        return Err(ExperimentError::Config(format!(
            "{key:?} is not a cell of this {} grid",
            P::NAME
        )));
    }
    P::run_cell(config, master, key)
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
                *first = Some(ExperimentError::Cell {
                    index: *index,
                    key: key.to_string(),
                    source: Box::new(e),
                });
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
