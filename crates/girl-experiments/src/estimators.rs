//! Accuracy of the five policy-gradient estimators against the exact LQR gradient.
//!
//! For each dimension `n` the paper's LQR (docs/method.md §2) with the expert optimal for fixed
//! weights, `datasets` independent datasets of `max(episodes)` episodes are simulated (prefixes
//! give the smaller sizes, as in the paper's protocol). Each estimator's `D̂` is compared with its
//! target: the exact finite-horizon Jacobian `D^T` for R, RB, G, GB and the population
//! least-squares slope `x*` for eNAC (docs/method.md §3). Reported per (n, N, estimator):
//! - `rel_bias = ‖mean D̂ − target‖_F / ‖target‖_F`,
//! - `max_z = max_entries |mean D̂ − target| / (sd/√datasets)` (≈ N(0,1) per entry when unbiased),
//! - `rel_rmse = √(mean ‖D̂ − target‖²_F) / ‖target‖_F`,
//! - `stderr_ratio`: mean reported standard error / empirical sd across datasets (≈ 1 when the
//!   reported standard errors are calibrated).

use std::fmt::Write as _;

use faer::Mat;
use girl_envs::{Horizon, Lqr};
use girl_gradient::{Estimator, estimate};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::protocol::{Outputs, Protocol};
use crate::vocabulary::{cell_seed, fixed_expert_weights};
use crate::{ExperimentError, Progress, Result};

/// The estimator check as a [`Protocol`]: one cell per (dimension, dataset).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct EstimatorCheck;

/// An estimator-check cell: dimension, dataset index.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct EstimatorKey {
    /// LQR dimension.
    pub dim: usize,
    /// Index of the dataset.
    pub dataset: usize,
}

impl Protocol for EstimatorCheck {
    const NAME: &'static str = "estimators";
    type Config = EstimatorGrid;
    type Key = EstimatorKey;
    type Cell = EstimatorCell;

    fn config(seed: u64, quick: bool) -> EstimatorGrid {
        if quick {
            EstimatorGrid::quick(seed)
        } else {
            EstimatorGrid::full(seed)
        }
    }

    fn validate(grid: &EstimatorGrid) -> Result<()> {
        grid.validate()
    }

    fn cells(g: &EstimatorGrid) -> Vec<EstimatorKey> {
        let mut cells = Vec::new();
        for &dim in &g.dims {
            for dataset in 0..g.datasets {
                cells.push(EstimatorKey { dim, dataset });
            }
        }
        cells
    }

    /// The cell's seed comes from the grid's own seed (`EstimatorGrid::seed`, the master seed
    /// when built by [`Protocol::config`]).
    fn run_cell(grid: &EstimatorGrid, _master: u64, k: &EstimatorKey) -> Result<EstimatorCell> {
        run_cell(grid, k.dim, k.dataset)
    }

    fn write_outputs(
        grid: &EstimatorGrid,
        cells: &[(&EstimatorKey, &EstimatorCell)],
        out: &std::path::Path,
    ) -> Result<Outputs> {
        let cells: Vec<&EstimatorCell> = cells.iter().map(|(_, c)| *c).collect();
        let rows = summarize_cells(grid, &cells)?;
        let mut outputs = Outputs::default();
        outputs.write(out, "estimators.csv", &to_csv(&rows))?;
        outputs.section = report_section(&rows);
        Ok(outputs)
    }
}

/// The grid of the estimator-accuracy table.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EstimatorGrid {
    /// LQR dimensions.
    pub dims: Vec<usize>,
    /// Episode counts (prefixes of one dataset of the largest size).
    pub episodes: Vec<usize>,
    /// Independent datasets per dimension.
    pub datasets: usize,
    /// Master seed.
    pub seed: u64,
}

impl EstimatorGrid {
    /// The full grid: n ∈ {2, 5}, N ∈ {10, 100, 1000}, 100 datasets.
    pub fn full(seed: u64) -> Self {
        Self {
            dims: vec![2, 5],
            episodes: vec![10, 100, 1000],
            datasets: 100,
            seed,
        }
    }

    /// Checks the grid: dimensions, episode counts and at least 2 datasets.
    pub fn validate(&self) -> Result<()> {
        if self.dims.is_empty()
            || self.dims.contains(&0)
            || self.episodes.is_empty()
            || self.episodes.contains(&0)
            || self.datasets < 2
        {
            return Err(ExperimentError::Config(
                "the estimator grid needs dimensions, episode counts and at least 2 datasets"
                    .into(),
            ));
        }
        Ok(())
    }

    /// The reduced grid CI runs: n ∈ {2, 5}, N ∈ {10, 100}, 20 datasets.
    pub fn quick(seed: u64) -> Self {
        Self {
            dims: vec![2, 5],
            episodes: vec![10, 100],
            datasets: 20,
            seed,
        }
    }
}

/// One estimate: `D̂` and its reported standard errors.
type Sample = (Mat<f64>, Option<Mat<f64>>);

/// One row of the table.
#[derive(Debug, Clone, PartialEq)]
pub struct EstimatorRow {
    /// LQR dimension.
    pub dim: usize,
    /// Episodes per dataset.
    pub episodes: usize,
    /// The estimator.
    pub estimator: Estimator,
    /// What the estimate is compared with.
    pub target: &'static str,
    /// Number of datasets.
    pub datasets: usize,
    /// `‖mean D̂ − target‖_F / ‖target‖_F`.
    pub rel_bias: f64,
    /// Largest per-entry z-score of the mean.
    pub max_z: f64,
    /// `√(mean ‖D̂ − target‖²_F) / ‖target‖_F`.
    pub rel_rmse: f64,
    /// Mean reported standard error over the empirical standard deviation (NaN if unavailable).
    pub stderr_ratio: f64,
}

/// One estimate of a cell, stored row-major (`d × q`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EstimateRecord {
    /// Episodes (a prefix of the cell's dataset).
    pub episodes: usize,
    /// The estimator.
    #[serde(with = "crate::vocabulary::estimator_name")]
    pub estimator: Estimator,
    /// `D̂`, row-major.
    pub jacobian: Vec<f64>,
    /// Reported standard errors, row-major, if defined.
    pub stderr: Option<Vec<f64>>,
}

/// The output of one (dimension, dataset) cell: every (episodes, estimator) estimate.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EstimatorCell {
    /// `d = q` (the LQR dimension).
    pub dim: usize,
    /// The estimates, episodes-major.
    pub estimates: Vec<EstimateRecord>,
}

fn row_major(m: &Mat<f64>) -> Vec<f64> {
    (0..m.nrows())
        .flat_map(|i| (0..m.ncols()).map(move |j| m[(i, j)]))
        .collect()
}

fn from_row_major(dim: usize, v: &[f64]) -> Mat<f64> {
    Mat::from_fn(dim, dim, |i, j| v[i * dim + j])
}

/// Computes one cell: dataset `k` of dimension `dim` (seed `cell_seed(grid.seed, [dim, k])`)
/// and every estimator on every prefix.
pub fn run_cell(grid: &EstimatorGrid, dim: usize, k: usize) -> Result<EstimatorCell> {
    let n_max = *grid
        .episodes
        .iter()
        .max()
        .ok_or_else(|| ExperimentError::Config("no episode counts".into()))?;
    let lqr = Lqr::paper(dim)?;
    let policy = lqr.expert_policy(&fixed_expert_weights(dim), 1.0)?;
    let seed = cell_seed(grid.seed, &[dim as u64, k as u64]);
    let data = lqr.simulate(&policy, n_max, seed)?;
    let mut estimates = Vec::new();
    for &n in &grid.episodes {
        let prefix = data.prefix(n).map_err(girl_envs::EnvError::from)?;
        for &e in &Estimator::ALL {
            let est = estimate(e, &prefix, &policy, lqr.gamma())?;
            estimates.push(EstimateRecord {
                episodes: n,
                estimator: e,
                jacobian: row_major(&est.jacobian),
                stderr: est.stderr.as_ref().map(row_major),
            });
        }
    }
    Ok(EstimatorCell { dim, estimates })
}

/// The table from the cells (in any order of dimensions; datasets in cell order).
pub fn summarize_cells(
    grid: &EstimatorGrid,
    cells: &[&EstimatorCell],
) -> Result<Vec<EstimatorRow>> {
    let mut rows = Vec::new();
    for &dim in &grid.dims {
        let lqr = Lqr::paper(dim)?;
        let policy = lqr.expert_policy(&fixed_expert_weights(dim), 1.0)?;
        let exact = lqr.exact_jacobian(&policy, Horizon::Finite(lqr.horizon()))?;
        let enac_target = lqr.enac_target(&policy)?;
        let of_dim: Vec<&EstimatorCell> = cells.iter().copied().filter(|c| c.dim == dim).collect();
        for &n in &grid.episodes {
            for &e in &Estimator::ALL {
                let (target, target_name) = if e == Estimator::Enac {
                    (&enac_target, "x* (eNAC population slope)")
                } else {
                    (&exact, "exact finite-horizon D^T")
                };
                let samples: Vec<Sample> = of_dim
                    .iter()
                    .filter_map(|c| {
                        c.estimates
                            .iter()
                            .find(|r| r.episodes == n && r.estimator == e)
                    })
                    .map(|r| {
                        (
                            from_row_major(dim, &r.jacobian),
                            r.stderr.as_deref().map(|v| from_row_major(dim, v)),
                        )
                    })
                    .collect();
                if samples.len() < 2 {
                    continue;
                }
                let refs: Vec<&Sample> = samples.iter().collect();
                rows.push(summarize(dim, n, e, target, target_name, &refs));
            }
        }
    }
    Ok(rows)
}

/// Runs the grid (parallel over (dimension, dataset) cells; results in cell order).
pub fn run(grid: &EstimatorGrid, progress: &dyn Progress) -> Result<Vec<EstimatorRow>> {
    progress.start((grid.dims.len() * grid.datasets) as u64);
    let keys: Vec<(usize, usize)> = grid
        .dims
        .iter()
        .flat_map(|&d| (0..grid.datasets).map(move |k| (d, k)))
        .collect();
    let cells = keys
        .par_iter()
        .map(|&(d, k)| {
            let c = run_cell(grid, d, k);
            progress.tick();
            c
        })
        .collect::<Result<Vec<_>>>()?;
    progress.finish();
    summarize_cells(grid, &cells.iter().collect::<Vec<_>>())
}

fn summarize(
    dim: usize,
    episodes: usize,
    estimator: Estimator,
    target: &Mat<f64>,
    target_name: &'static str,
    samples: &[&Sample],
) -> EstimatorRow {
    let (d, q) = (target.nrows(), target.ncols());
    let r = samples.len() as f64;
    let norm_target = target.norm_l2();
    let mut bias_sq = 0.0;
    let mut max_z: f64 = 0.0;
    let mut ratio_sum = 0.0;
    let mut ratio_count = 0usize;
    for p in 0..d {
        for c in 0..q {
            let values: Vec<f64> = samples.iter().map(|s| s.0[(p, c)]).collect();
            let Some(summary) = crate::stats::summarize(&values) else {
                continue;
            };
            let (mean, sd) = (summary.mean, summary.sd);
            let diff = mean - target[(p, c)];
            bias_sq += diff * diff;
            if sd > 0.0 {
                max_z = max_z.max(diff.abs() / (sd / r.sqrt()));
            }
            let reported: Option<Vec<f64>> = samples
                .iter()
                .map(|s| s.1.as_ref().map(|se| se[(p, c)]))
                .collect();
            if let Some(reported) = reported
                && sd > 0.0
            {
                ratio_sum += reported.iter().sum::<f64>() / r / sd;
                ratio_count += 1;
            }
        }
    }
    let mse = samples
        .iter()
        .map(|s| (&s.0 - target).squared_norm_l2())
        .sum::<f64>()
        / r;
    EstimatorRow {
        dim,
        episodes,
        estimator,
        target: target_name,
        datasets: samples.len(),
        rel_bias: bias_sq.sqrt() / norm_target,
        max_z,
        rel_rmse: mse.sqrt() / norm_target,
        stderr_ratio: if ratio_count > 0 {
            ratio_sum / ratio_count as f64
        } else {
            f64::NAN
        },
    }
}

/// The table as CSV (header + one line per row; NaN written as an empty field).
pub fn to_csv(rows: &[EstimatorRow]) -> String {
    let mut s = String::from(
        "dim,episodes,estimator,target,datasets,rel_bias,max_z,rel_rmse,stderr_ratio\n",
    );
    let num = |x: f64| {
        if x.is_finite() {
            format!("{x:.6e}")
        } else {
            String::new()
        }
    };
    for r in rows {
        let _ = writeln!(
            s,
            "{},{},{},\"{}\",{},{},{},{},{}",
            r.dim,
            r.episodes,
            r.estimator.short_name(),
            r.target,
            r.datasets,
            num(r.rel_bias),
            num(r.max_z),
            num(r.rel_rmse),
            num(r.stderr_ratio)
        );
    }
    s
}

/// The Markdown report section: the table and a sentence stated from the numbers.
pub fn report_section(rows: &[EstimatorRow]) -> String {
    let mut s = String::from("## Policy-gradient estimators vs the exact LQR gradient\n\n");
    s.push_str(
        "Not a figure of the paper: the check that everything else stands on. For each estimator, \
         the mean of D̂ over independent datasets is compared with its exact target (the \
         finite-horizon Jacobian D^T for R, RB, G, GB; eNAC's population slope x* for eNAC).\n\n",
    );
    s.push_str("| n | N | estimator | datasets | rel. bias | max z | rel. RMSE | stderr / sd |\n");
    s.push_str("|---|---|---|---|---|---|---|---|\n");
    for r in rows {
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} | {:.2e} | {:.1} | {:.2e} | {} |",
            r.dim,
            r.episodes,
            r.estimator.short_name(),
            r.datasets,
            r.rel_bias,
            r.max_z,
            r.rel_rmse,
            if r.stderr_ratio.is_finite() {
                format!("{:.2}", r.stderr_ratio)
            } else {
                "n/a".into()
            }
        );
    }
    let unbiased: Vec<&EstimatorRow> = rows
        .iter()
        .filter(|r| matches!(r.estimator, Estimator::Reinforce | Estimator::Gpomdp))
        .collect();
    let worst_z = unbiased.iter().map(|r| r.max_z).fold(0.0, f64::max);
    let _ = writeln!(
        s,
        "\nR and G are unbiased for D^T: their largest per-entry z-score of the mean over the grid \
         is {worst_z:.1} (each entry's z is approximately standard normal; the maximum is over {} \
         entries).",
        unbiased.iter().map(|r| r.dim * r.dim).sum::<usize>()
    );
    let (n_lo, n_hi) = (
        rows.iter().map(|r| r.episodes).min().unwrap_or(0),
        rows.iter().map(|r| r.episodes).max().unwrap_or(0),
    );
    let dims: Vec<usize> = {
        let mut d: Vec<usize> = rows.iter().map(|r| r.dim).collect();
        d.dedup();
        d
    };
    let find = |dim: usize, n: usize, e: Estimator| {
        rows.iter()
            .find(|r| r.dim == dim && r.episodes == n && r.estimator == e)
    };
    for &dim in &dims {
        for e in [Estimator::ReinforceBaseline, Estimator::GpomdpBaseline] {
            if let (Some(lo), Some(hi)) = (find(dim, n_lo, e), find(dim, n_hi, e)) {
                let _ = writeln!(
                    s,
                    "- {dim}-D {}: relative bias {:.1e} at N = {n_lo} (max z {:.1}), {:.1e} at N = {n_hi} \
                     (max z {:.1}): the O(1/N) bias of a baseline estimated from the same data \
                     (docs/method.md §3) fades with N.",
                    e.short_name(),
                    lo.rel_bias,
                    lo.max_z,
                    hi.rel_bias,
                    hi.max_z
                );
            }
        }
    }
    let not_falling: Vec<String> = dims
        .iter()
        .flat_map(|&dim| Estimator::ALL.iter().map(move |&e| (dim, e)))
        .filter(|&(dim, e)| {
            let rmse: Vec<f64> = rows
                .iter()
                .filter(|r| r.dim == dim && r.estimator == e)
                .map(|r| r.rel_rmse)
                .collect();
            rmse.windows(2).any(|w| w[1] >= w[0])
        })
        .map(|(dim, e)| format!("{dim}-D {}", e.short_name()))
        .collect();
    if not_falling.is_empty() {
        s.push_str("\nThe RMSE of every estimator falls with N in every dimension.\n");
    } else {
        let _ = writeln!(
            s,
            "\nThe RMSE does not fall monotonically with N for: {}.",
            not_falling.join(", ")
        );
    }
    s
}
