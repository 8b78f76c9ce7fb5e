//! Fig. 2a-d (docs/method.md §7.2): accuracy of PGIRL and GIRL with the exact expert parameters.
//!
//! For each dimension `n ∈ {2, 5, 10, 20}` of the paper's LQR: 20 expert weight vectors drawn
//! uniformly on the simplex, 5 datasets per weight vector generated once at `N = 1000` episodes
//! (prefixes give the smaller `N`), the expert acting with the Riccati gain for its weights and a
//! unit-variance Gaussian. For each `N ∈ {10, 50, 100, 500, 1000}` and estimator (R, RB, G, GB,
//! eNAC) the Jacobian `D̂` is estimated once and both PGIRL and (fast) GIRL recover `ω̂`. Metric:
//! `‖ω̂ − ω_E‖_∞`, mean ± standard error over the (weights, dataset) pairs.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use girl_envs::Lqr;
use girl_gradient::{Estimator, jacobian};
use girl_solve::{PreprocessOptions, preprocess_dataset};
use serde::{Deserialize, Serialize};

use crate::plot::{LogPanel, PALETTE, Point, Series, write_log_panels};
use crate::protocol::{Outputs, Protocol};
use crate::stats::{csv_num, linf, summarize};
use crate::vocabulary::cell_seed;
use crate::vocabulary::{
    Algorithm, check_episodes, dirichlet_weights, estimator_color, estimator_name, estimator_names,
    panel_letter, solve_selected,
};
use crate::{ExperimentError, Result};

/// Experiment tag of Fig. 2 in cell seeds.
pub const SEED_TAG: u64 = 0xF2;

/// Fig. 2 as a [`Protocol`]: one cell per (dimension, weight vector, dataset).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Fig2;

/// A Fig. 2 cell: dimension, weight-vector index, dataset index.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Fig2Key {
    /// LQR dimension.
    pub dim: usize,
    /// Index of the expert weight vector.
    pub weights: usize,
    /// Index of the dataset for these weights.
    pub dataset: usize,
}

impl Protocol for Fig2 {
    const NAME: &'static str = "fig2";
    type Config = Fig2Config;
    type Key = Fig2Key;
    type Cell = Fig2Cell;

    fn config(_seed: u64, quick: bool) -> Fig2Config {
        if quick {
            Fig2Config::quick()
        } else {
            Fig2Config::full()
        }
    }

    fn validate(config: &Fig2Config) -> Result<()> {
        config.validate()
    }

    fn cells(c: &Fig2Config) -> Vec<Fig2Key> {
        let mut cells = Vec::new();
        for &dim in &c.dims {
            for weights in 0..c.weights {
                for dataset in 0..c.datasets {
                    cells.push(Fig2Key {
                        dim,
                        weights,
                        dataset,
                    });
                }
            }
        }
        cells
    }

    fn run_cell(config: &Fig2Config, master: u64, k: &Fig2Key) -> Result<Fig2Cell> {
        run_cell(config, master, k.dim, k.weights, k.dataset)
    }

    fn write_outputs(
        config: &Fig2Config,
        cells: &[(&Fig2Key, &Fig2Cell)],
        out: &Path,
    ) -> Result<Outputs> {
        let by_dim: Vec<(usize, DimCells<'_>)> = config
            .dims
            .iter()
            .map(|&d| {
                let of_dim = cells
                    .iter()
                    .filter(|(k, _)| k.dim == d)
                    .map(|(k, c)| (k.weights, k.dataset, *c))
                    .collect();
                (d, of_dim)
            })
            .collect();
        let rows = aggregate(config, &by_dim);
        let paired = paired_baseline_differences(config, &by_dim);
        let mut outputs = Outputs::default();
        outputs.write(out, "fig2.csv", &to_csv(&rows))?;
        outputs.write(out, "fig2_pairs.csv", &pairs_csv(&by_dim))?;
        outputs.files.extend(plot(config, &rows, out)?);
        outputs.section = report_section(config, &rows, &paired);
        Ok(outputs)
    }
}

/// The configuration of Fig. 2.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Fig2Config {
    /// LQR dimensions (one panel each).
    pub dims: Vec<usize>,
    /// Expert weight vectors per dimension (Dirichlet(1) draws).
    pub weights: usize,
    /// Datasets per weight vector.
    pub datasets: usize,
    /// Episode counts, increasing (prefixes of one dataset of the largest).
    pub episodes: Vec<usize>,
    /// Estimators.
    #[serde(with = "estimator_names")]
    pub estimators: Vec<Estimator>,
    /// Algorithms run on each estimate.
    pub algorithms: Vec<Algorithm>,
    /// Standard deviation of the expert's Gaussian (docs/method.md §2: 1).
    pub expert_std: f64,
}

impl Fig2Config {
    /// The paper's grid: n ∈ {2, 5, 10, 20}, 20 weight vectors × 5 datasets,
    /// N ∈ {10, 50, 100, 500, 1000}, all five estimators, PGIRL and GIRL.
    pub fn full() -> Self {
        Self {
            dims: vec![2, 5, 10, 20],
            weights: 20,
            datasets: 5,
            episodes: vec![10, 50, 100, 500, 1000],
            estimators: Estimator::ALL.to_vec(),
            algorithms: vec![Algorithm::Pgirl, Algorithm::Girl],
            expert_std: 1.0,
        }
    }

    /// The reduced grid: the same dimensions, 4 weight vectors × 2 datasets, N ∈ {10, 100, 1000}.
    pub fn quick() -> Self {
        Self {
            weights: 4,
            datasets: 2,
            episodes: vec![10, 100, 1000],
            ..Self::full()
        }
    }

    /// Checks the configuration.
    pub fn validate(&self) -> Result<()> {
        check_episodes("fig2", &self.episodes, 2)?;
        if self.dims.is_empty()
            || self.dims.contains(&0)
            || self.weights == 0
            || self.datasets == 0
            || self.estimators.is_empty()
            || self.algorithms.is_empty()
            || self.algorithms.contains(&Algorithm::GirlPaper)
            || !(self.expert_std > 0.0)
        {
            return Err(ExperimentError::Config(
                "fig2: needs dimensions, weights, datasets, estimators, PGIRL/GIRL and a positive \
                 expert standard deviation"
                    .into(),
            ));
        }
        Ok(())
    }
}

/// One recovered weight vector of a Fig. 2 cell.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Fig2Run {
    /// Episodes used (a prefix of the cell's dataset).
    pub episodes: usize,
    /// The gradient estimator.
    #[serde(with = "estimator_name")]
    pub estimator: Estimator,
    /// The algorithm.
    pub algorithm: Algorithm,
    /// `ω̂`, or `None` if the estimator or the solver failed.
    pub weights: Option<Vec<f64>>,
    /// `‖ω̂ − ω_E‖_∞`.
    pub error: Option<f64>,
    /// Why it failed.
    pub failure: Option<String>,
}

/// The output of one Fig. 2 cell (one weight vector, one dataset).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Fig2Cell {
    /// The expert's weights `ω_E`.
    pub omega_e: Vec<f64>,
    /// Every (episodes, estimator, algorithm), in that nesting order.
    pub runs: Vec<Fig2Run>,
}

/// The expert weights of weight-vector `w` in dimension `dim`.
pub fn expert_weights(master: u64, dim: usize, w: usize) -> Vec<f64> {
    dirichlet_weights(cell_seed(master, &[SEED_TAG, dim as u64, w as u64, 0]), dim)
}

/// Seed of dataset `k` of weight vector `w` in dimension `dim`.
pub fn dataset_seed(master: u64, dim: usize, w: usize, k: usize) -> u64 {
    cell_seed(master, &[SEED_TAG, dim as u64, w as u64, 1, k as u64])
}

/// Computes one cell: simulate, then every (episodes, estimator, algorithm).
pub fn run_cell(cfg: &Fig2Config, master: u64, dim: usize, w: usize, k: usize) -> Result<Fig2Cell> {
    let lqr = Lqr::paper(dim)?;
    let omega_e = expert_weights(master, dim, w);
    let policy = lqr.expert_policy(&omega_e, cfg.expert_std)?;
    let n_max = *cfg
        .episodes
        .last()
        .ok_or_else(|| ExperimentError::Config("fig2: no episode counts".into()))?;
    let data = lqr.simulate(&policy, n_max, dataset_seed(master, dim, w, k))?;
    let mut runs = Vec::new();
    for &n in &cfg.episodes {
        let prefix = data.prefix(n)?;
        let selection =
            preprocess_dataset(&prefix, &PreprocessOptions::default()).map_err(|e| e.to_string());
        for &estimator in &cfg.estimators {
            let d = jacobian(estimator, &prefix, &policy, lqr.gamma());
            for &algorithm in &cfg.algorithms {
                let result = match (&d, &selection) {
                    (Ok(d), Ok(sel)) => solve_selected(algorithm, d, sel, n),
                    (Err(e), _) => Err(e.to_string()),
                    (_, Err(e)) => Err(e.clone()),
                };
                runs.push(match result {
                    Ok(weights) => Fig2Run {
                        episodes: n,
                        estimator,
                        algorithm,
                        error: Some(linf(&weights, &omega_e)),
                        weights: Some(weights),
                        failure: None,
                    },
                    Err(f) => Fig2Run {
                        episodes: n,
                        estimator,
                        algorithm,
                        weights: None,
                        error: None,
                        failure: Some(f),
                    },
                });
            }
        }
    }
    Ok(Fig2Cell { omega_e, runs })
}

/// The cells of one dimension, as `(weights index, dataset index, cell)`.
pub type DimCells<'a> = Vec<(usize, usize, &'a Fig2Cell)>;

/// One point of Fig. 2.
#[derive(Debug, Clone, PartialEq)]
pub struct Fig2Row {
    /// LQR dimension.
    pub dim: usize,
    /// Episodes.
    pub episodes: usize,
    /// Estimator.
    pub estimator: Estimator,
    /// Algorithm.
    pub algorithm: Algorithm,
    /// Pairs with a result.
    pub pairs: usize,
    /// Pairs whose estimator or solver failed.
    pub failures: usize,
    /// Mean `L∞` error.
    pub mean: Option<f64>,
    /// Its standard error (`sd_{ddof=1}/√pairs`).
    pub se: Option<f64>,
    /// Median `L∞` error.
    pub median: Option<f64>,
}

/// The errors of `(dim, n, estimator, algorithm)` over the cells, in cell order (`None` for a
/// failure).
fn errors(
    cells: &[(usize, usize, &Fig2Cell)],
    n: usize,
    e: Estimator,
    a: Algorithm,
) -> Vec<Option<f64>> {
    cells
        .iter()
        .map(|(_, _, c)| {
            c.runs
                .iter()
                .find(|r| r.episodes == n && r.estimator == e && r.algorithm == a)
                .and_then(|r| r.error)
        })
        .collect()
}

/// Aggregates the cells (grouped per dimension, in `cfg.dims` order).
pub fn aggregate(cfg: &Fig2Config, by_dim: &[(usize, DimCells<'_>)]) -> Vec<Fig2Row> {
    let mut rows = Vec::new();
    for (dim, cells) in by_dim {
        for &algorithm in &cfg.algorithms {
            for &estimator in &cfg.estimators {
                for &n in &cfg.episodes {
                    let errs = errors(cells, n, estimator, algorithm);
                    let ok: Vec<f64> = errs.iter().flatten().copied().collect();
                    let s = summarize(&ok);
                    rows.push(Fig2Row {
                        dim: *dim,
                        episodes: n,
                        estimator,
                        algorithm,
                        pairs: ok.len(),
                        failures: errs.len() - ok.len(),
                        mean: s.map(|s| s.mean),
                        se: s.map(|s| s.se),
                        median: s.map(|s| s.median),
                    });
                }
            }
        }
    }
    rows
}

/// `fig2.csv`: one line per point.
pub fn to_csv(rows: &[Fig2Row]) -> String {
    let mut s = String::from(
        "dim,episodes,estimator,algorithm,pairs,failures,mean_linf_error,se_linf_error,median_linf_error\n",
    );
    for r in rows {
        let _ = writeln!(
            s,
            "{},{},{},{},{},{},{},{},{}",
            r.dim,
            r.episodes,
            r.estimator.short_name(),
            r.algorithm.name(),
            r.pairs,
            r.failures,
            csv_num(r.mean),
            csv_num(r.se),
            csv_num(r.median)
        );
    }
    s
}

/// `fig2_pairs.csv`: every (weights, dataset, episodes, estimator, algorithm) error.
pub fn pairs_csv(by_dim: &[(usize, DimCells<'_>)]) -> String {
    let mut s =
        String::from("dim,weights,dataset,episodes,estimator,algorithm,linf_error,failure\n");
    for (dim, cells) in by_dim {
        for (w, k, c) in cells {
            for r in &c.runs {
                let _ = writeln!(
                    s,
                    "{dim},{w},{k},{},{},{},{},{}",
                    r.episodes,
                    r.estimator.short_name(),
                    r.algorithm.name(),
                    csv_num(r.error),
                    r.failure
                        .as_deref()
                        .map(|f| format!("\"{}\"", f.replace('"', "'")))
                        .unwrap_or_default()
                );
            }
        }
    }
    s
}

/// Writes `fig2{a,b,…}.svg/png` into `out`: one figure per dimension, PGIRL and GIRL side by
/// side, one curve per estimator with standard-error bars.
pub fn plot(cfg: &Fig2Config, rows: &[Fig2Row], out: &Path) -> Result<Vec<PathBuf>> {
    let mut files = Vec::new();
    for (i, &dim) in cfg.dims.iter().enumerate() {
        let panels: Vec<LogPanel> = cfg
            .algorithms
            .iter()
            .map(|&a| LogPanel {
                title: format!("{} ({dim}-D LQR)", a.label()),
                x_label: "episodes N".into(),
                y_label: "L∞ weight error (mean ± s.e.)".into(),
                series: cfg
                    .estimators
                    .iter()
                    .map(|&e| Series {
                        label: e.paper_label().into(),
                        color: PALETTE[estimator_color(e)],
                        dashed: matches!(e, Estimator::Reinforce | Estimator::Gpomdp),
                        points: rows
                            .iter()
                            .filter(|r| r.dim == dim && r.algorithm == a && r.estimator == e)
                            .filter_map(|r| {
                                Some(Point {
                                    x: r.episodes as f64,
                                    y: r.mean?,
                                    err: r.se.unwrap_or(0.0),
                                })
                            })
                            .collect(),
                    })
                    .collect(),
            })
            .collect();
        let caption = format!(
            "Fig. 2{}: {dim}-D LQR, exact expert, {} weights × {} datasets",
            panel_letter(i),
            cfg.weights,
            cfg.datasets
        );
        files.extend(write_log_panels(
            &out.join(format!("fig2{}", panel_letter(i))),
            &caption,
            &panels,
        )?);
    }
    Ok(files)
}

fn find(rows: &[Fig2Row], dim: usize, n: usize, e: Estimator, a: Algorithm) -> Option<&Fig2Row> {
    rows.iter()
        .find(|r| r.dim == dim && r.episodes == n && r.estimator == e && r.algorithm == a)
}

fn fmt_pm(r: Option<&Fig2Row>) -> String {
    match r.and_then(|r| Some((r.mean?, r.se?, r.failures))) {
        Some((m, s, 0)) => format!("{m:.4} ± {s:.4}"),
        Some((m, s, f)) => format!("{m:.4} ± {s:.4} ({f} failed)"),
        None => "n/a".into(),
    }
}

/// A paired comparison of two estimators on the same (weights, dataset) pairs.
#[derive(Debug, Clone, PartialEq)]
pub struct PairedDifference {
    /// LQR dimension.
    pub dim: usize,
    /// Episodes.
    pub episodes: usize,
    /// Algorithm.
    pub algorithm: Algorithm,
    /// First estimator.
    pub first: Estimator,
    /// Second estimator.
    pub second: Estimator,
    /// Mean of `error(first) − error(second)`.
    pub mean: f64,
    /// Its standard error.
    pub se: f64,
    /// Pairs compared.
    pub pairs: usize,
    /// Whether the two errors agree within 1e-9 on every pair.
    pub identical: bool,
}

/// RB, GB and eNAC: the estimators the paper compares for significance.
const BASELINE_TRIO: [Estimator; 3] = [
    Estimator::ReinforceBaseline,
    Estimator::GpomdpBaseline,
    Estimator::Enac,
];

impl PairedDifference {
    /// Whether both estimators are among RB, GB and eNAC.
    pub fn in_baseline_trio(&self) -> bool {
        BASELINE_TRIO.contains(&self.first) && BASELINE_TRIO.contains(&self.second)
    }

    /// `mean / se` (0 when both are 0).
    pub fn z(&self) -> f64 {
        if self.se > 0.0 {
            self.mean / self.se
        } else if self.mean == 0.0 {
            0.0
        } else {
            f64::INFINITY.copysign(self.mean)
        }
    }
}

/// Paired differences between every two estimators for every (dimension, episodes,
/// algorithm); the significance finding uses those among RB, GB and eNAC
/// ([`PairedDifference::in_baseline_trio`]), the coincidence finding every pair.
pub fn paired_baseline_differences(
    cfg: &Fig2Config,
    by_dim: &[(usize, DimCells<'_>)],
) -> Vec<PairedDifference> {
    let trio = &cfg.estimators;
    let mut out = Vec::new();
    for (dim, cells) in by_dim {
        for &algorithm in &cfg.algorithms {
            for &n in &cfg.episodes {
                for (i, &first) in trio.iter().enumerate() {
                    for &second in &trio[i + 1..] {
                        if !cfg.estimators.contains(&first) || !cfg.estimators.contains(&second) {
                            continue;
                        }
                        let a = errors(cells, n, first, algorithm);
                        let b = errors(cells, n, second, algorithm);
                        let diffs: Vec<f64> = a
                            .iter()
                            .zip(&b)
                            .filter_map(|(x, y)| Some((*x)? - (*y)?))
                            .collect();
                        if let Some(s) = summarize(&diffs)
                            && s.n > 1
                        {
                            out.push(PairedDifference {
                                dim: *dim,
                                episodes: n,
                                algorithm,
                                first,
                                second,
                                mean: s.mean,
                                se: s.se,
                                pairs: s.n,
                                identical: diffs.iter().all(|d| d.abs() <= 1e-9),
                            });
                        }
                    }
                }
            }
        }
    }
    out
}

/// The report section: a table per dimension and one sentence per finding of the paper.
pub fn report_section(cfg: &Fig2Config, rows: &[Fig2Row], paired: &[PairedDifference]) -> String {
    let mut s =
        String::from("## Fig. 2a-d: weight error with the exact expert (docs/method.md §7.2)\n\n");
    let _ = writeln!(
        s,
        "Paper's LQR in {} dimensions; per dimension {} expert weight vectors drawn uniformly on \
         the simplex × {} datasets of {} episodes (prefixes for N = {}); the exact expert policy. \
         Entries: mean ± standard error over the (weights, dataset) pairs of ‖ω̂ − ω_E‖_∞. \
         Figures `fig2{}.svg/png` (log-log; dashed: the estimators without baseline, plain R \
         and G, which the paper's Fig. 2b-d leave out; we keep them in every dimension as the \
         reference the baselines improve on; shaded: ± s.e.), numbers \
         `fig2.csv`, every pair `fig2_pairs.csv`.\n",
        cfg.dims
            .iter()
            .map(|d| d.to_string())
            .collect::<Vec<_>>()
            .join(", "),
        cfg.weights,
        cfg.datasets,
        cfg.episodes.last().copied().unwrap_or(0),
        cfg.episodes
            .iter()
            .map(|d| d.to_string())
            .collect::<Vec<_>>()
            .join("/"),
        (0..cfg.dims.len())
            .map(panel_letter)
            .map(String::from)
            .collect::<Vec<_>>()
            .join(",")
    );
    for (i, &dim) in cfg.dims.iter().enumerate() {
        let _ = writeln!(s, "**Fig. 2{} ({dim}-D).**\n", panel_letter(i));
        let _ = write!(s, "| algorithm | estimator |");
        for n in &cfg.episodes {
            let _ = write!(s, " N = {n} |");
        }
        s.push('\n');
        s.push_str("|---|---|");
        for _ in &cfg.episodes {
            s.push_str("---|");
        }
        s.push('\n');
        for &a in &cfg.algorithms {
            for &e in &cfg.estimators {
                let _ = write!(s, "| {} | {} |", a.label(), e.paper_label());
                for &n in &cfg.episodes {
                    let _ = write!(s, " {} |", fmt_pm(find(rows, dim, n, e, a)));
                }
                s.push('\n');
            }
        }
        s.push('\n');
    }
    s.push_str(&findings(cfg, rows, paired));
    s
}

fn findings(cfg: &Fig2Config, rows: &[Fig2Row], paired: &[PairedDifference]) -> String {
    let mut s = String::new();
    let (n_lo, n_hi) = (cfg.episodes[0], *cfg.episodes.last().expect("validated"));
    let mean = |dim, n, e, a| find(rows, dim, n, e, a).and_then(|r| r.mean);
    // Finding 1: plain R and G fail for GIRL in 2-D; RB/GB at N_lo beat R/G at N_hi.
    if cfg.dims.contains(&2) && cfg.algorithms.contains(&Algorithm::Girl) {
        let a = Algorithm::Girl;
        if let (Some(r), Some(g), Some(rb), Some(gb)) = (
            mean(2, n_hi, Estimator::Reinforce, a),
            mean(2, n_hi, Estimator::Gpomdp, a),
            mean(2, n_lo, Estimator::ReinforceBaseline, a),
            mean(2, n_lo, Estimator::GpomdpBaseline, a),
        ) {
            let holds = rb.max(gb) < r.min(g);
            let _ = writeln!(
                s,
                "- *Paper: in 2-D, GIRL with plain R and G does not recover the weights, and RB/GB \
                 with 10 episodes beat R/G with 1000.* Ours: 2-D GIRL error {r:.4} (R) and \
                 {g:.4} (G) at N = {n_hi}, against {rb:.4} (RB) and {gb:.4} (GB) at \
                 N = {n_lo}: {}.",
                if holds {
                    "**confirmed**"
                } else {
                    "**not confirmed** (the baseline estimators with the fewest episodes are not \
                     better than the plain ones with the most)"
                }
            );
        }
    }
    // Finding 2: errors fall with N.
    let mut total = 0;
    let mut ends_lower = 0;
    let mut monotone = 0;
    let mut exceptions = Vec::new();
    for &dim in &cfg.dims {
        for &a in &cfg.algorithms {
            for &e in &cfg.estimators {
                let curve: Vec<f64> = cfg
                    .episodes
                    .iter()
                    .filter_map(|&n| mean(dim, n, e, a))
                    .collect();
                if curve.len() != cfg.episodes.len() {
                    continue;
                }
                total += 1;
                if curve[curve.len() - 1] < curve[0] {
                    ends_lower += 1;
                } else {
                    exceptions.push(format!(
                        "{dim}-D {} {} ({:.3} → {:.3})",
                        a.label(),
                        e.paper_label(),
                        curve[0],
                        curve[curve.len() - 1]
                    ));
                }
                if curve.windows(2).all(|w| w[1] < w[0]) {
                    monotone += 1;
                }
            }
        }
    }
    let _ = writeln!(
        s,
        "- *Paper: all the algorithms show a decreasing error as the number of samples \
         increases.* Ours: the mean error at N = {n_hi} is below that at N = {n_lo} for \
         {ends_lower} of {total} curves (dimension × algorithm × estimator){}, and falls at every \
         step for {monotone} of {total}.",
        if exceptions.is_empty() {
            String::new()
        } else {
            format!("; the exceptions: {}", exceptions.join(", "))
        }
    );
    // Finding 3: no significant difference among RB, GB, eNAC.
    let coincidences: Vec<&PairedDifference> = paired.iter().filter(|p| p.identical).collect();
    let paired: Vec<&PairedDifference> = paired.iter().filter(|p| p.in_baseline_trio()).collect();
    if !paired.is_empty() {
        let threshold = 3.0;
        let mut significant: Vec<&PairedDifference> = paired
            .iter()
            .copied()
            .filter(|p| p.z().abs() > threshold)
            .collect();
        significant.sort_by(|a, b| b.z().abs().total_cmp(&a.z().abs()));
        let listed: Vec<String> = significant
            .iter()
            .take(6)
            .map(|p| {
                let (better, worse) = if p.mean < 0.0 {
                    (p.first, p.second)
                } else {
                    (p.second, p.first)
                };
                format!(
                    "{}-D {} N = {}: {} better than {} by {:.4} (z = {:.1})",
                    p.dim,
                    p.algorithm.label(),
                    p.episodes,
                    better.paper_label(),
                    worse.paper_label(),
                    p.mean.abs(),
                    p.z().abs()
                )
            })
            .collect();
        let at_lowest = significant.iter().filter(|p| p.episodes == n_lo).count();
        let _ = writeln!(
            s,
            "- *Paper: no significant difference among RB, GB and eNAC.* Ours, paired over the \
             same (weights, dataset) pairs: {} of {} comparisons (dimension × algorithm × N × \
             estimator pair) differ by more than {threshold} standard errors ({at_lowest} of \
             them at N = {n_lo}): {}{}.",
            significant.len(),
            paired.len(),
            if significant.is_empty() {
                "**confirmed**"
            } else {
                "**not confirmed** for those comparisons, the three agree within \
                 the threshold elsewhere"
            },
            if listed.is_empty() {
                String::new()
            } else {
                format!(
                    "; the largest: {}{}",
                    listed.join("; "),
                    if significant.len() > listed.len() {
                        "; …"
                    } else {
                        ""
                    }
                )
            }
        );
    }
    // Coincidences: two estimators whose errors agree within 1e-9 on every pair.
    if !coincidences.is_empty() {
        let list: Vec<String> = coincidences
            .iter()
            .map(|p| {
                format!(
                    "{}-D {} N = {}: {} and {} ({} pairs)",
                    p.dim,
                    p.algorithm.label(),
                    p.episodes,
                    p.first.paper_label(),
                    p.second.paper_label(),
                    p.pairs
                )
            })
            .collect();
        let explained = |p: &&PairedDifference| {
            let pair = [p.first, p.second];
            pair.contains(&Estimator::Reinforce)
                && pair.contains(&Estimator::Enac)
                && p.episodes < p.dim
        };
        let unexplained: Vec<&String> = coincidences
            .iter()
            .zip(&list)
            .filter(|(p, _)| !explained(p))
            .map(|(_, l)| l)
            .collect();
        let _ = writeln!(
            s,
            "- Identical results (errors equal within 1e-9 on every pair): {}. Where R and eNAC \
             coincide with fewer episodes than parameters (N < d) this is exact, not a defect: R's Jacobian is \
             `D = Σ_i g_i r_iᵀ / N = G Rᵀ / N` (`g_i` the episode's score sum, `r_i` its \
             discounted feature returns), and eNAC's is `D = [Ψ⁺]_{{1..d}} Rᵀ` with `Ψ` the \
             N × (d + 1) regressors `[g_iᵀ, 1]`; with N < d both `G` and `[Ψ⁺]_{{1..d}}` have \
             full column rank N, so both give `Dω = 0 ⇔ Rᵀω = 0`: the same null space, hence \
             the same PGIRL normal and the same GIRL minimizer{}.",
            list.join("; "),
            if unexplained.is_empty() {
                String::new()
            } else {
                format!(
                    " (not covered by this argument, to be examined: {})",
                    unexplained
                        .iter()
                        .map(|l| l.as_str())
                        .collect::<Vec<_>>()
                        .join("; ")
                )
            }
        );
    }
    let failures: usize = rows.iter().map(|r| r.failures).sum();
    if failures > 0 {
        let _ = writeln!(
            s,
            "- {failures} (pair, N, estimator, algorithm) runs failed and are left out of the \
             means (see `fig2_pairs.csv`)."
        );
    }
    s.push('\n');
    s
}
