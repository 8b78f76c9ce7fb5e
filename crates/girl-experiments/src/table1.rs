//! Table 1 (docs/method.md §7.3): computational time in the 5-D LQR.
//!
//! The fixed expert weights `ω_E = (0.0188, 0.2683, 0.0816, 0.5197, 0.1116)` of the original
//! timing run, 10 datasets per `N ∈ {10, 100, 1000}` (prefixes of one 1000-episode dataset), the
//! five estimators, and three algorithms: PGIRL, fast GIRL (the QP on the cached `D`) and
//! paper-faithful GIRL (COBYLA re-estimating the gradient at every evaluation, run to its
//! step tolerance; the paper capped NLopt at 500 evaluations, and the runs that needed more
//! are counted). Time is wall clock from "dataset in memory" to "weights returned" (gradient
//! estimation plus solve; no data generation, no I/O), measured single-threaded with no other
//! cell running (Table 1 cells are [exclusive](crate::grid::CellKey::exclusive)).

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;

use girl_envs::Lqr;
use girl_gradient::{Estimator, jacobian};
use girl_solve::{GeneralGirl, LinearReward};
use serde::{Deserialize, Serialize};

use crate::plot::{LogPanel, PALETTE, Point, Series, write_log_panels_shared_y};
use crate::protocol::{Outputs, Protocol};
use crate::stats::{csv_num, linf, summarize};
use crate::vocabulary::{
    Algorithm, cell_seed, check_episodes, estimator_color, estimator_name, estimator_names, solve,
};
use crate::{ExperimentError, Result};

/// Experiment tag of Table 1 in cell seeds.
pub const SEED_TAG: u64 = 0x7A1;

/// The paper's Table 1, PGIRL: mean ± sd seconds for N = 10, 100, 1000 (rows) and R, RB, G, GB,
/// eNAC (columns), on the authors' machine.
pub const PAPER_PGIRL: [[(f64, f64); 5]; 3] = [
    [
        (0.031, 0.011),
        (0.020, 0.0011),
        (0.020, 0.002),
        (0.021, 0.002),
        (0.037, 0.009),
    ],
    [
        (0.173, 0.007),
        (0.168, 0.001),
        (0.166, 0.003),
        (0.170, 0.003),
        (0.179, 0.003),
    ],
    [
        (1.664, 0.006),
        (1.655, 0.011),
        (1.655, 0.031),
        (1.683, 0.005),
        (1.640, 0.038),
    ],
];

/// The paper's Table 1, GIRL (NLopt, at most 500 evaluations): mean ± sd seconds, same layout.
pub const PAPER_GIRL: [[(f64, f64); 5]; 3] = [
    [(10.1, 1.5), (8.4, 1.1), (46.1, 6.2), (8.0, 1.3), (3.2, 0.3)],
    [
        (74.0, 19.8),
        (70.2, 9.8),
        (249.7, 73.6),
        (50.4, 3.3),
        (32.0, 6.5),
    ],
    [
        (971.4, 270.0),
        (472.7, 25.2),
        (3613.0, 1128.2),
        (498.6, 32.5),
        (257.4, 14.7),
    ],
];

/// The paper's number for `(algorithm, N, estimator)`, if it reported one.
pub fn paper_time(algorithm: Algorithm, episodes: usize, e: Estimator) -> Option<(f64, f64)> {
    let row = [10, 100, 1000].iter().position(|&n| n == episodes)?;
    let col = Estimator::ALL.iter().position(|&x| x == e)?;
    match algorithm {
        Algorithm::Pgirl => Some(PAPER_PGIRL[row][col]),
        Algorithm::GirlPaper => Some(PAPER_GIRL[row][col]),
        Algorithm::Girl => None,
    }
}

/// The paper's cap on GIRL's evaluations ("a maximum number of function evaluations to 500").
pub const PAPER_MAX_EVALUATIONS: usize = 500;

/// Table 1 as a [`Protocol`]: one timed cell per dataset.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Table1;

/// A Table 1 cell: the dataset index.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Table1Key {
    /// Index of the dataset.
    pub dataset: usize,
}

impl Protocol for Table1 {
    const NAME: &'static str = "table1";
    const TIMED: bool = true;
    type Config = Table1Config;
    type Key = Table1Key;
    type Cell = Table1Cell;

    fn config(_seed: u64, quick: bool) -> Table1Config {
        if quick {
            Table1Config::quick()
        } else {
            Table1Config::full()
        }
    }

    fn validate(config: &Table1Config) -> Result<()> {
        config.validate()
    }

    fn cells(c: &Table1Config) -> Vec<Table1Key> {
        (0..c.datasets)
            .map(|dataset| Table1Key { dataset })
            .collect()
    }

    fn run_cell(config: &Table1Config, master: u64, k: &Table1Key) -> Result<Table1Cell> {
        run_cell(config, master, k.dataset)
    }

    fn write_outputs(
        config: &Table1Config,
        cells: &[(&Table1Key, &Table1Cell)],
        out: &Path,
    ) -> Result<Outputs> {
        let cells: Vec<&Table1Cell> = cells.iter().map(|(_, c)| *c).collect();
        let rows = aggregate(config, &cells);
        let mut machines: Vec<String> = cells.iter().map(|c| c.machine.clone()).collect();
        machines.sort();
        machines.dedup();
        let mut outputs = Outputs::default();
        outputs.write(out, "table1.csv", &to_csv(&rows))?;
        outputs.write(out, "table1_runs.csv", &runs_csv(&cells))?;
        outputs.files.extend(plot(config, &rows, out)?);
        let loads: Vec<f64> = cells.iter().filter_map(|c| c.load_average).collect();
        let load = (!loads.is_empty()).then(|| {
            (
                loads.iter().copied().fold(f64::INFINITY, f64::min),
                loads.iter().copied().fold(f64::NEG_INFINITY, f64::max),
            )
        });
        outputs.section = report_section(config, &rows, &machines, load);
        Ok(outputs)
    }

    fn strip_timings(cell: &mut Table1Cell) {
        cell.machine.clear();
        cell.load_average = None;
        for run in &mut cell.runs {
            run.seconds = 0.0;
        }
    }
}

/// The configuration of Table 1.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Table1Config {
    /// The expert's weights (5 entries).
    pub weights: Vec<f64>,
    /// Datasets (timed runs) per configuration.
    pub datasets: usize,
    /// Episode counts, increasing.
    pub episodes: Vec<usize>,
    /// Estimators.
    #[serde(with = "estimator_names")]
    pub estimators: Vec<Estimator>,
    /// Algorithms.
    pub algorithms: Vec<Algorithm>,
    /// Evaluation cap of paper-faithful GIRL ([`girl_solve::DEFAULT_MAX_EVALUATIONS`]:
    /// high enough for COBYLA to converge; the paper's 500 is [`PAPER_MAX_EVALUATIONS`]).
    pub max_evaluations: usize,
    /// Standard deviation of the expert's Gaussian.
    pub expert_std: f64,
}

impl Table1Config {
    /// docs/method.md §7.3: 10 datasets, N ∈ {10, 100, 1000}, five estimators, three algorithms,
    /// a cap of [`girl_solve::DEFAULT_MAX_EVALUATIONS`] evaluations.
    pub fn full() -> Self {
        Self {
            weights: crate::vocabulary::fixed_expert_weights(5),
            datasets: 10,
            episodes: vec![10, 100, 1000],
            estimators: Estimator::ALL.to_vec(),
            algorithms: vec![Algorithm::Pgirl, Algorithm::Girl, Algorithm::GirlPaper],
            max_evaluations: girl_solve::DEFAULT_MAX_EVALUATIONS,
            expert_std: 1.0,
        }
    }

    /// The reduced grid: 2 datasets, N ∈ {10, 100}.
    pub fn quick() -> Self {
        Self {
            datasets: 2,
            episodes: vec![10, 100],
            ..Self::full()
        }
    }

    /// Checks the configuration.
    pub fn validate(&self) -> Result<()> {
        check_episodes("table1", &self.episodes, 2)?;
        if self.weights.is_empty()
            || self.datasets == 0
            || self.estimators.is_empty()
            || self.algorithms.is_empty()
            || self.max_evaluations <= self.weights.len()
            || !(self.expert_std > 0.0)
        {
            return Err(ExperimentError::Config(
                "table1: needs weights, datasets, estimators, algorithms, more evaluations than \
                 weights and a positive expert standard deviation"
                    .into(),
            ));
        }
        Ok(())
    }
}

/// One timed run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Table1Run {
    /// Episodes.
    pub episodes: usize,
    /// Estimator.
    #[serde(with = "estimator_name")]
    pub estimator: Estimator,
    /// Algorithm.
    pub algorithm: Algorithm,
    /// Wall-clock seconds from dataset in memory to weights returned.
    pub seconds: f64,
    /// `ω̂`.
    pub weights: Option<Vec<f64>>,
    /// `‖ω̂ − ω_E‖_∞`.
    pub error: Option<f64>,
    /// Objective evaluations (paper-faithful GIRL only).
    pub evaluations: Option<usize>,
    /// Whether the evaluation cap was hit (paper-faithful GIRL only).
    pub cap_hit: Option<bool>,
    /// Why the search stopped (paper-faithful GIRL only), e.g. `StepTolerance`.
    #[serde(default)]
    pub termination: Option<String>,
    /// Evaluations until the returned objective value was first reached (paper-faithful GIRL
    /// only): the cost of the answer; `evaluations` includes the restarts that confirmed it.
    #[serde(default)]
    pub evaluations_to_best: Option<usize>,
    /// COBYLA restarts from the best point (paper-faithful GIRL only).
    #[serde(default)]
    pub restarts: Option<usize>,
    /// The Frank–Wolfe gap at `ω̂` (paper-faithful GIRL only; `girl_solve::StartReport::
    /// first_order_gap`): a bound on `C(ω̂) − min C`.
    #[serde(default)]
    pub first_order_gap: Option<f64>,
    /// `C(ω̂) = ½‖ĝ(ω̂)‖²` by the search's own objective (paper-faithful GIRL) or at the
    /// QP's weights by the same pass (fast GIRL), untimed: the two are compared when the QP's
    /// minimizer is not unique.
    #[serde(default)]
    pub objective: Option<f64>,
    /// Why it failed.
    pub failure: Option<String>,
}

/// The output of one Table 1 cell (one dataset).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Table1Cell {
    /// The machine that measured it.
    pub machine: String,
    /// The 1-minute load average when the cell started (`/proc/loadavg`), if readable: other
    /// processes on the machine inflate wall-clock times.
    pub load_average: Option<f64>,
    /// Every (episodes, estimator, algorithm), in that nesting order.
    pub runs: Vec<Table1Run>,
}

/// Simulates dataset `k`, then times every (episodes, estimator, algorithm) on its prefixes.
pub fn run_cell(cfg: &Table1Config, master: u64, k: usize) -> Result<Table1Cell> {
    let dim = cfg.weights.len();
    let lqr = Lqr::paper(dim)?;
    let policy = lqr.expert_policy(&cfg.weights, cfg.expert_std)?;
    let n_max = *cfg
        .episodes
        .last()
        .ok_or_else(|| ExperimentError::Config("table1: no episode counts".into()))?;
    let data = lqr.simulate(&policy, n_max, cell_seed(master, &[SEED_TAG, k as u64]))?;
    let gamma = lqr.gamma();
    let load_average = crate::provenance::load_average();
    let mut runs = Vec::new();
    for &n in &cfg.episodes {
        let prefix = data.prefix(n)?;
        for &estimator in &cfg.estimators {
            for &algorithm in &cfg.algorithms {
                let start = Instant::now();
                let mut extra = SearchRecord::default();
                let result = match algorithm {
                    Algorithm::Pgirl | Algorithm::Girl => {
                        jacobian(estimator, &prefix, &policy, gamma)
                            .map_err(|e| e.to_string())
                            .and_then(|d| solve(algorithm, &d, &prefix))
                    }
                    Algorithm::GirlPaper => {
                        match GeneralGirl::new(estimator, gamma)
                            .max_evaluations(cfg.max_evaluations)
                            .solve(&prefix, &policy, &LinearReward::of(&prefix))
                        {
                            Ok(r) => {
                                let d = &r.diagnostics;
                                extra = SearchRecord {
                                    evaluations: Some(d.evaluations),
                                    cap_hit: Some(d.cap_hit),
                                    termination: Some(format!("{:?}", d.termination)),
                                    evaluations_to_best: Some(d.evaluations_to_best),
                                    restarts: Some(d.starts.iter().map(|s| s.restarts).sum()),
                                    first_order_gap: d.first_order_gap,
                                    objective: Some(r.objective),
                                };
                                Ok(r.weights)
                            }
                            Err(e) => Err(e.to_string()),
                        }
                    }
                };
                let seconds = start.elapsed().as_secs_f64();
                if let (Algorithm::Girl, Ok(w)) = (algorithm, &result) {
                    // Untimed: the QP's weights scored by the paper-faithful search's objective.
                    extra.objective = GeneralGirl::new(estimator, gamma)
                        .objective(&prefix, &policy, &LinearReward::of(&prefix), w)
                        .ok()
                        .map(|(c, _)| c);
                }
                runs.push(match result {
                    Ok(weights) => Table1Run {
                        episodes: n,
                        estimator,
                        algorithm,
                        seconds,
                        error: Some(linf(&weights, &cfg.weights)),
                        weights: Some(weights),
                        evaluations: extra.evaluations,
                        cap_hit: extra.cap_hit,
                        termination: extra.termination,
                        evaluations_to_best: extra.evaluations_to_best,
                        restarts: extra.restarts,
                        first_order_gap: extra.first_order_gap,
                        objective: extra.objective,
                        failure: None,
                    },
                    Err(f) => Table1Run {
                        episodes: n,
                        estimator,
                        algorithm,
                        seconds,
                        weights: None,
                        error: None,
                        evaluations: None,
                        cap_hit: None,
                        termination: None,
                        evaluations_to_best: None,
                        restarts: None,
                        first_order_gap: None,
                        objective: None,
                        failure: Some(f),
                    },
                });
            }
        }
    }
    Ok(Table1Cell {
        machine: crate::provenance::machine_description(),
        load_average,
        runs,
    })
}

/// The search's diagnostics of one run (paper-faithful GIRL), and the objective.
#[derive(Default)]
struct SearchRecord {
    evaluations: Option<usize>,
    cap_hit: Option<bool>,
    termination: Option<String>,
    evaluations_to_best: Option<usize>,
    restarts: Option<usize>,
    first_order_gap: Option<f64>,
    objective: Option<f64>,
}

/// One entry of Table 1.
#[derive(Debug, Clone, PartialEq)]
pub struct Table1Row {
    /// Episodes.
    pub episodes: usize,
    /// Estimator.
    pub estimator: Estimator,
    /// Algorithm.
    pub algorithm: Algorithm,
    /// Successful runs.
    pub runs: usize,
    /// Failed runs.
    pub failures: usize,
    /// Median seconds.
    pub median_s: Option<f64>,
    /// Mean seconds.
    pub mean_s: Option<f64>,
    /// Standard deviation of the seconds.
    pub sd_s: Option<f64>,
    /// Mean evaluations (paper-faithful GIRL).
    pub mean_evaluations: Option<f64>,
    /// Median evaluations (paper-faithful GIRL).
    pub median_evaluations: Option<f64>,
    /// Most evaluations over the datasets (paper-faithful GIRL).
    pub max_evaluations: Option<f64>,
    /// Runs that needed more than the paper's 500 evaluations.
    pub runs_over_paper_cap: usize,
    /// Runs that hit the evaluation cap.
    pub cap_hits: usize,
    /// Runs that ended on the stall rule (`girl_solve::SearchTermination::Stalled`).
    pub stalled: usize,
    /// Median evaluations until the returned objective value was first reached.
    pub median_evaluations_to_best: Option<f64>,
    /// The largest Frank–Wolfe gap at the returned weights (a bound on `C(ω̂) − min C`).
    pub max_first_order_gap: Option<f64>,
    /// Median seconds per evaluation (paper-faithful GIRL).
    pub median_s_per_evaluation: Option<f64>,
    /// Mean `L∞` error of the weights.
    pub mean_error: Option<f64>,
    /// Paper-faithful GIRL only: the largest `‖ω_paper − ω_fast‖_∞` over the datasets (the
    /// fast mode on the same data; docs/method.md §5 expects ≤ 1e-6 when the search converged).
    pub max_gap_to_fast: Option<f64>,
    /// Paper-faithful GIRL only: runs within 1e-6 of the fast mode.
    pub runs_matching_fast: usize,
    /// Paper-faithful GIRL only: the largest `(C(ω_paper) − C(ω_fast))/C(ω_fast)`, both by the
    /// search's own objective (negative: the search ended below the QP's point).
    pub max_objective_excess: Option<f64>,
}

/// Aggregates the cells.
pub fn aggregate(cfg: &Table1Config, cells: &[&Table1Cell]) -> Vec<Table1Row> {
    let mut rows = Vec::new();
    for &n in &cfg.episodes {
        for &estimator in &cfg.estimators {
            for &algorithm in &cfg.algorithms {
                let runs: Vec<&Table1Run> = cells
                    .iter()
                    .filter_map(|c| {
                        c.runs.iter().find(|r| {
                            r.episodes == n && r.estimator == estimator && r.algorithm == algorithm
                        })
                    })
                    .collect();
                let ok: Vec<&&Table1Run> = runs.iter().filter(|r| r.failure.is_none()).collect();
                let secs: Vec<f64> = ok.iter().map(|r| r.seconds).collect();
                let t = summarize(&secs);
                let evals: Vec<f64> = ok
                    .iter()
                    .filter_map(|r| r.evaluations.map(|e| e as f64))
                    .collect();
                let per_eval: Vec<f64> = ok
                    .iter()
                    .filter_map(|r| r.evaluations.map(|e| r.seconds / e.max(1) as f64))
                    .collect();
                let errs: Vec<f64> = ok.iter().filter_map(|r| r.error).collect();
                // Each cell's paper-faithful and fast-GIRL runs of this (N, estimator).
                let pairs: Vec<(&Table1Run, &Table1Run)> = if algorithm == Algorithm::GirlPaper {
                    cells
                        .iter()
                        .filter_map(|c| {
                            let find = |a: Algorithm| {
                                c.runs.iter().find(|r| {
                                    r.episodes == n && r.estimator == estimator && r.algorithm == a
                                })
                            };
                            Some((find(Algorithm::GirlPaper)?, find(Algorithm::Girl)?))
                        })
                        .collect()
                } else {
                    Vec::new()
                };
                let excess: Vec<f64> = pairs
                    .iter()
                    .filter_map(|(paper, fast)| {
                        let (p, f) = (paper.objective?, fast.objective?);
                        Some((p - f) / f.abs().max(f64::MIN_POSITIVE))
                    })
                    .collect();
                let gaps: Vec<f64> = pairs
                    .iter()
                    .filter_map(|(paper, fast)| {
                        Some(linf(paper.weights.as_ref()?, fast.weights.as_ref()?))
                    })
                    .collect();
                rows.push(Table1Row {
                    episodes: n,
                    estimator,
                    algorithm,
                    runs: ok.len(),
                    failures: runs.len() - ok.len(),
                    median_s: t.map(|t| t.median),
                    mean_s: t.map(|t| t.mean),
                    sd_s: t.map(|t| t.sd),
                    mean_evaluations: summarize(&evals).map(|s| s.mean),
                    median_evaluations: summarize(&evals).map(|s| s.median),
                    max_evaluations: summarize(&evals).map(|s| s.max),
                    runs_over_paper_cap: evals
                        .iter()
                        .filter(|e| **e > PAPER_MAX_EVALUATIONS as f64)
                        .count(),
                    cap_hits: ok.iter().filter(|r| r.cap_hit == Some(true)).count(),
                    stalled: ok
                        .iter()
                        .filter(|r| r.termination.as_deref() == Some("Stalled"))
                        .count(),
                    median_evaluations_to_best: summarize(
                        &ok.iter()
                            .filter_map(|r| r.evaluations_to_best.map(|e| e as f64))
                            .collect::<Vec<_>>(),
                    )
                    .map(|s| s.median),
                    max_first_order_gap: ok
                        .iter()
                        .filter_map(|r| r.first_order_gap)
                        .reduce(f64::max),
                    median_s_per_evaluation: summarize(&per_eval).map(|s| s.median),
                    mean_error: summarize(&errs).map(|s| s.mean),
                    max_gap_to_fast: summarize(&gaps).map(|s| s.max),
                    runs_matching_fast: gaps.iter().filter(|g| **g <= 1e-6).count(),
                    max_objective_excess: excess.iter().copied().reduce(f64::max),
                });
            }
        }
    }
    rows
}

/// `table1.csv`: our times and, in separate columns, the paper's.
pub fn to_csv(rows: &[Table1Row]) -> String {
    let mut s = String::from(
        "episodes,estimator,algorithm,runs,failures,median_s,mean_s,sd_s,mean_evaluations,median_evaluations,max_evaluations,runs_over_500_evaluations,cap_hits,median_s_per_evaluation,mean_linf_error,max_linf_gap_to_fast_girl,runs_within_1e-6_of_fast_girl,stalled,median_evaluations_to_best,max_first_order_gap,paper_mean_s,paper_sd_s\n",
    );
    for r in rows {
        let paper = paper_time(r.algorithm, r.episodes, r.estimator);
        let _ = writeln!(
            s,
            "{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}",
            r.episodes,
            r.estimator.short_name(),
            r.algorithm.name(),
            r.runs,
            r.failures,
            csv_num(r.median_s),
            csv_num(r.mean_s),
            csv_num(r.sd_s),
            csv_num(r.mean_evaluations),
            csv_num(r.median_evaluations),
            csv_num(r.max_evaluations),
            r.runs_over_paper_cap,
            r.cap_hits,
            csv_num(r.median_s_per_evaluation),
            csv_num(r.mean_error),
            csv_num(r.max_gap_to_fast),
            r.runs_matching_fast,
            r.stalled,
            csv_num(r.median_evaluations_to_best),
            csv_num(r.max_first_order_gap),
            csv_num(paper.map(|p| p.0)),
            csv_num(paper.map(|p| p.1)),
        );
    }
    s
}

/// `table1_runs.csv`: every timed run.
pub fn runs_csv(cells: &[&Table1Cell]) -> String {
    let mut s = String::from(
        "dataset,episodes,estimator,algorithm,seconds,evaluations,evaluations_to_best,restarts,cap_hit,termination,first_order_gap,objective,linf_error,failure\n",
    );
    for (k, c) in cells.iter().enumerate() {
        for r in &c.runs {
            let _ = writeln!(
                s,
                "{k},{},{},{},{},{},{},{},{},{},{},{},{},{}",
                r.episodes,
                r.estimator.short_name(),
                r.algorithm.name(),
                csv_num(Some(r.seconds)),
                r.evaluations.map(|e| e.to_string()).unwrap_or_default(),
                r.evaluations_to_best
                    .map(|e| e.to_string())
                    .unwrap_or_default(),
                r.restarts.map(|e| e.to_string()).unwrap_or_default(),
                r.cap_hit.map(|e| e.to_string()).unwrap_or_default(),
                r.termination.as_deref().unwrap_or_default(),
                r.first_order_gap
                    .map(|g| format!("{g:e}"))
                    .unwrap_or_default(),
                r.objective.map(|g| format!("{g:e}")).unwrap_or_default(),
                csv_num(r.error),
                r.failure
                    .as_deref()
                    .map(|f| format!("\"{}\"", f.replace('"', "'")))
                    .unwrap_or_default()
            );
        }
    }
    s
}

/// Writes `table1.svg/png`: median time against N (log-log), one panel per algorithm on one
/// shared time scale, ours solid and the paper's (mean, its machine) dashed in the same colour.
pub fn plot(cfg: &Table1Config, rows: &[Table1Row], out: &Path) -> Result<Vec<PathBuf>> {
    let panels: Vec<LogPanel> = cfg
        .algorithms
        .iter()
        .map(|&a| {
            let mut series = Vec::new();
            for &e in &cfg.estimators {
                let color = PALETTE[estimator_color(e)];
                series.push(Series {
                    label: format!("{} (ours)", e.paper_label()),
                    color,
                    dashed: false,
                    points: rows
                        .iter()
                        .filter(|r| r.algorithm == a && r.estimator == e)
                        .filter_map(|r| {
                            Some(Point {
                                x: r.episodes as f64,
                                y: r.median_s?,
                                err: 0.0,
                            })
                        })
                        .collect(),
                });
                let paper: Vec<Point> = cfg
                    .episodes
                    .iter()
                    .filter_map(|&n| {
                        paper_time(a, n, e).map(|(m, _)| Point {
                            x: n as f64,
                            y: m,
                            err: 0.0,
                        })
                    })
                    .collect();
                if !paper.is_empty() {
                    series.push(Series {
                        label: format!("{} (paper)", e.paper_label()),
                        color,
                        dashed: true,
                        points: paper,
                    });
                }
            }
            LogPanel {
                title: match a {
                    Algorithm::Girl => "GIRL (fast: QP on the cached D; not in the paper)".into(),
                    Algorithm::GirlPaper => "GIRL (paper-faithful: COBYLA, to convergence)".into(),
                    _ => a.label().to_string(),
                },
                x_label: "episodes N".into(),
                y_label: "seconds (ours: median; paper: mean)".into(),
                series,
            }
        })
        .collect();
    write_log_panels_shared_y(
        &out.join("table1"),
        "Table 1: time from dataset in memory to weights, 5-D LQR (ours single-threaded; paper: its 2015 machine)",
        &panels,
    )
}

fn fmt_s(x: Option<f64>) -> String {
    match x {
        Some(v) if v >= 100.0 => format!("{v:.0}"),
        Some(v) if v >= 1.0 => format!("{v:.2}"),
        Some(v) if v >= 1e-3 => format!("{:.2} ms", v * 1e3),
        Some(v) => format!("{:.1} µs", v * 1e6),
        None => "n/a".into(),
    }
}

fn fmt_mean_sd(m: Option<f64>, sd: Option<f64>) -> String {
    match (m, sd) {
        (Some(m), Some(sd)) => format!("{} ± {}", fmt_s(Some(m)), fmt_s(Some(sd))),
        _ => "n/a".into(),
    }
}

/// The report section; `machines` lists the machines that measured the cells.
pub fn report_section(
    cfg: &Table1Config,
    rows: &[Table1Row],
    machines: &[String],
    load: Option<(f64, f64)>,
) -> String {
    let mut s = String::from("## Table 1: computational time, 5-D LQR (docs/method.md §7.3)\n\n");
    let _ = writeln!(
        s,
        "ω_E = ({}); {} datasets per N (one timed run each), single-threaded, no other cell \
         of this run running; time = wall clock from dataset in memory to weights (gradient estimation + \
         solve). Measured on: {}. The columns headed **paper** are the paper's Table 1 (mean ± \
         sd, on the authors' 2015 machine, GIRL through NLopt COBYLA capped at 500 evaluations); \
         every other column is ours. Our paper-faithful GIRL is COBYLA too (docs/method.md §5.3), \
         run to its step tolerance with a cap of {} evaluations, so its times are times to \
         convergence; the evaluations column gives the median and largest count per \
         configuration, and how many runs needed more than the paper's 500.{} Numbers `table1.csv`, every run `table1_runs.csv`, plot `table1.svg/png`.\n",
        cfg.weights
            .iter()
            .map(|w| w.to_string())
            .collect::<Vec<_>>()
            .join(", "),
        cfg.datasets,
        if machines.is_empty() {
            "unknown".to_string()
        } else {
            machines.join("; ")
        },
        cfg.max_evaluations,
        match load {
            Some((lo, hi)) => format!(
                " The machine's 1-minute load average when the timed cells started was \
                 {lo:.1}–{hi:.1}: a load above the core count means other processes competed \
                 for the CPU and inflated the wall-clock times (the medians are the robust \
                 figures)."
            ),
            None => String::new(),
        }
    );
    let find = |n: usize, e: Estimator, a: Algorithm| {
        rows.iter()
            .find(|r| r.episodes == n && r.estimator == e && r.algorithm == a)
    };
    let has = |a| cfg.algorithms.contains(&a);
    s.push_str(
        "| N | estimator | PGIRL median | PGIRL mean ± sd | **paper** PGIRL | paper-faithful GIRL \
         median | mean ± sd | evaluations median / max (runs > 500) | evaluations to best, median | time per evaluation | **paper** GIRL |\n\
         |---|---|---|---|---|---|---|---|---|---|---|\n",
    );
    for &n in &cfg.episodes {
        for &e in &cfg.estimators {
            let p = find(n, e, Algorithm::Pgirl).filter(|_| has(Algorithm::Pgirl));
            let g = find(n, e, Algorithm::GirlPaper).filter(|_| has(Algorithm::GirlPaper));
            let paper = |a| {
                paper_time(a, n, e)
                    .map(|(m, sd)| format!("{m} ± {sd}"))
                    .unwrap_or_else(|| "—".into())
            };
            let _ = writeln!(
                s,
                "| {n} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} |",
                e.paper_label(),
                fmt_s(p.and_then(|r| r.median_s)),
                fmt_mean_sd(p.and_then(|r| r.mean_s), p.and_then(|r| r.sd_s)),
                paper(Algorithm::Pgirl),
                fmt_s(g.and_then(|r| r.median_s)),
                fmt_mean_sd(g.and_then(|r| r.mean_s), g.and_then(|r| r.sd_s)),
                g.and_then(|r| Some((r.median_evaluations?, r.max_evaluations?)))
                    .map(|(m, x)| format!(
                        "{m:.0} / {x:.0} ({})",
                        g.map_or(0, |r| r.runs_over_paper_cap)
                    ))
                    .unwrap_or_else(|| "n/a".into()),
                g.and_then(|r| r.median_evaluations_to_best)
                    .map(|m| format!("{m:.0}"))
                    .unwrap_or_else(|| "n/a".into()),
                fmt_s(g.and_then(|r| r.median_s_per_evaluation)),
                paper(Algorithm::GirlPaper),
            );
        }
    }
    if has(Algorithm::Girl) {
        s.push_str(
            "\nFast GIRL (the simplex QP on the cached D; not in the paper), ours:\n\n\
             | N | estimator | median | mean ± sd |\n|---|---|---|---|\n",
        );
        for &n in &cfg.episodes {
            for &e in &cfg.estimators {
                let r = find(n, e, Algorithm::Girl);
                let _ = writeln!(
                    s,
                    "| {n} | {} | {} | {} |",
                    e.paper_label(),
                    fmt_s(r.and_then(|r| r.median_s)),
                    fmt_mean_sd(r.and_then(|r| r.mean_s), r.and_then(|r| r.sd_s))
                );
            }
        }
    }
    // The finding: PGIRL beats GIRL everywhere, by more than two orders of magnitude.
    if has(Algorithm::Pgirl) && has(Algorithm::GirlPaper) {
        let ratios: Vec<(usize, Estimator, f64)> = cfg
            .episodes
            .iter()
            .flat_map(|&n| cfg.estimators.iter().map(move |&e| (n, e)))
            .filter_map(|(n, e)| {
                let p = find(n, e, Algorithm::Pgirl)?.median_s?;
                let g = find(n, e, Algorithm::GirlPaper)?.median_s?;
                Some((n, e, g / p))
            })
            .collect();
        if let (Some(lo), Some(hi)) = (
            ratios.iter().min_by(|a, b| a.2.total_cmp(&b.2)),
            ratios.iter().max_by(|a, b| a.2.total_cmp(&b.2)),
        ) {
            let faster_everywhere = ratios.iter().all(|r| r.2 > 1.0);
            let hundred = ratios.iter().all(|r| r.2 > 100.0);
            let _ = writeln!(
                s,
                "\n*Paper: PGIRL is faster than GIRL in every configuration, by more than two \
                 orders of magnitude.* Ours (median time to convergence of paper-faithful GIRL / \
                 median PGIRL): from \
                 {:.0}× (N = {}, {}) to {:.0}× (N = {}, {}); PGIRL is faster in {} and by more \
                 than 100× in {} configurations: {}.",
                lo.2,
                lo.0,
                lo.1.paper_label(),
                hi.2,
                hi.0,
                hi.1.paper_label(),
                if faster_everywhere { "all" } else { "not all" },
                if hundred { "all" } else { "not all" },
                if faster_everywhere && hundred {
                    "**confirmed**"
                } else if faster_everywhere {
                    "**partly confirmed** (faster everywhere, but not always by two orders of \
                     magnitude)"
                } else {
                    "**not confirmed**"
                }
            );
        }
        let n_hi = *cfg.episodes.last().expect("validated");
        if let Some(p) =
            find(n_hi, Estimator::GpomdpBaseline, Algorithm::Pgirl).and_then(|r| r.median_s)
        {
            let _ = writeln!(
                s,
                "Absolute times are not comparable across machines and implementations: our GB \
                 PGIRL at N = {n_hi} takes {}{}.",
                fmt_s(Some(p)),
                paper_time(Algorithm::Pgirl, n_hi, Estimator::GpomdpBaseline)
                    .map(|(m, _)| format!(", the paper reports {m} s"))
                    .unwrap_or_default()
            );
        }
    }
    let paper_rows: Vec<&Table1Row> = rows
        .iter()
        .filter(|r| r.algorithm == Algorithm::GirlPaper && r.max_gap_to_fast.is_some())
        .collect();
    if !paper_rows.is_empty() && has(Algorithm::Girl) {
        let matching: usize = paper_rows.iter().map(|r| r.runs_matching_fast).sum();
        let total: usize = paper_rows.iter().map(|r| r.runs).sum();
        let worst = paper_rows
            .iter()
            .max_by(|a, b| {
                a.max_gap_to_fast
                    .unwrap_or(0.0)
                    .total_cmp(&b.max_gap_to_fast.unwrap_or(0.0))
            })
            .expect("non-empty");
        let _ = writeln!(
            s,
            "Paper-faithful and fast GIRL minimize the same objective on linear rewards; their \
             weights agree within 1e-6 (L∞) in {matching} of {total} runs, the largest gap being \
             {:.2e} (N = {}, {}){}.",
            worst.max_gap_to_fast.unwrap_or(0.0),
            worst.episodes,
            worst.estimator.paper_label(),
            if matching < total {
                ": the other runs stopped by the search's own rules (not the cap) at weights \
                 farther than 1e-6 from the QP's, with objectives above the QP's by the relative \
                 excess given below: COBYLA's linear models approach an ill-conditioned \
                 quadratic's interior minimum slowly, and restarts stopped lowering the objective \
                 by 1e-13 relative before the weights were within 1e-6; docs/method.md §5.5 \
                 expects 1e-6: **not confirmed** for those runs"
            } else {
                ": **confirmed** (docs/method.md §5.5)"
            }
        );
    }
    let cap: usize = rows.iter().map(|r| r.cap_hits).sum();
    let failures: usize = rows.iter().map(|r| r.failures).sum();
    let paper: Vec<&Table1Row> = rows
        .iter()
        .filter(|r| r.algorithm == Algorithm::GirlPaper)
        .collect();
    if !paper.is_empty() {
        let runs: usize = paper.iter().map(|r| r.runs).sum();
        let over: usize = paper.iter().map(|r| r.runs_over_paper_cap).sum();
        let most = paper
            .iter()
            .filter_map(|r| r.max_evaluations)
            .fold(0.0f64, f64::max);
        let stalled: usize = paper.iter().map(|r| r.stalled).sum();
        let fw = paper
            .iter()
            .filter_map(|r| r.max_first_order_gap)
            .fold(0.0f64, f64::max);
        let excess = paper
            .iter()
            .filter_map(|r| r.max_objective_excess)
            .fold(f64::NEG_INFINITY, f64::max);
        let _ = writeln!(
            s,
            "Convergence: {cap} of {runs} paper-faithful GIRL runs hit the cap of {} evaluations, \
             {stalled} ended on the stall rule and the other {} on COBYLA's step tolerance \
             confirmed by a restart (docs/method.md §5.3: each COBYLA run is limited to a window \
             of 1000 evaluations and restarted from its end point with a fresh trust radius until \
             a restart no longer lowers the best objective by 1e-13 relative); the most \
             evaluations any run used was {most:.0}; {over} runs needed more than the paper's 500, \
             and would have been stopped short under its cap. The evaluations column counts \
             every evaluation, those that confirmed the end point included; the median number \
             until the returned value was first reached is in `table1.csv` \
             (`median_evaluations_to_best`). First-order certificate (the Frank–Wolfe gap \
             `∇C(ω̂)ᵀω̂ − min_j ∂C/∂ω_j`, a bound on `C(ω̂) − min C`): at most {fw:.2e}; the search's \
             objective exceeds the QP's, scored by the search's own objective, by at most {} \
             (relative). {failures} runs failed.",
            cfg.max_evaluations,
            runs.saturating_sub(cap + stalled),
            if excess.is_finite() {
                format!("{excess:.1e}")
            } else {
                "n/a".to_string()
            },
        );
    } else if failures > 0 {
        let _ = writeln!(s, "{failures} runs failed.");
    }
    s.push('\n');
    s
}
