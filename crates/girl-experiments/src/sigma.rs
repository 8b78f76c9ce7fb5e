//! Σ-GIRL and IRL about multiple intentions on the LQR (docs/method.md §11, §7.7; Ramponi et
//! al., AISTATS 2020).
//!
//! **Clustering.** The paper's 5-D LQR with three intentions (three interior weight vectors),
//! `agents_per_intention` agents each, every agent the exact expert of its intention with its
//! own demonstrations; per agent the GB per-episode gradient contributions of prefixes of
//! `N = 5..100` episodes. Three ways of grouping the agents into `K = 3`:
//! - **Σ-GIRL EM**: [`IntentionClustering`] on each agent's Σ-GIRL loss with the Ledoit–Wolf
//!   covariance (the paper's choice; the sample covariance of `vec(D̂)`, `dq = 25`, is singular
//!   for `N ≤ 25`);
//! - **GIRL EM**: the same EM with every covariance block the identity, i.e. GIRL's loss
//!   `‖D̂ω‖²` ([`IntentionAgent::identity`]);
//! - **k-means on PGIRL**: each agent's PGIRL weights, then k-means (`K = 3`, one deterministic
//!   restart seeded at each agent, farthest-point initialization, the lowest within-cluster sum
//!   of squares kept).
//!
//! Scored per repetition by the **accuracy** (fraction of agents in the right group under the
//! best matching of clusters to intentions) and the **weight error** (mean over intentions of
//! `‖ω_k − ω_c‖₂` under that matching).
//!
//! **Calibration of the χ² test** (§11.3): the exact expert of interior weights, GB, sample
//! covariance, `datasets` independent datasets for each `N`: the rejection rate at `α` of the
//! full model (the null holds) against the binomial 99 % interval of `Binomial(datasets, α)`,
//! and the power with one reward feature removed from the model (the null is false).

use std::fmt::Write as _;
use std::path::Path;

use girl_envs::Lqr;
use girl_gradient::{CovarianceEstimator, Estimator, GradientSamples};
use girl_solve::{IntentionAgent, IntentionClustering, Pgirl, SigmaGirl};
use serde::{Deserialize, Serialize};

use crate::plot::{LogPanel, PALETTE, Point, Series, write_log_panels};
use crate::protocol::{Outputs, Protocol};
use crate::stats::summarize;
use crate::vocabulary::cell_seed;
use crate::{ExperimentError, Result};

/// Seed tags of the two kinds of cells.
const CLUSTER_TAG: u64 = 0x5167_0001;
const CALIBRATION_TAG: u64 = 0x5167_0002;

/// The Σ-GIRL experiment as a [`Protocol`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct SigmaExperiment;

/// Its configuration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SigmaConfig {
    /// LQR dimension (`d = q`).
    pub dim: usize,
    /// The intentions: one weight vector on the simplex each.
    pub intentions: Vec<Vec<f64>>,
    /// Agents per intention (agent `j` pursues intention `j mod K`).
    pub agents_per_intention: usize,
    /// Episodes per agent (prefixes of one dataset per agent), increasing.
    pub episodes: Vec<usize>,
    /// Independent repetitions of the clustering grid.
    pub repetitions: usize,
    /// The expert's weights in the calibration (interior).
    pub calibration_weights: Vec<f64>,
    /// Episodes per calibration dataset.
    pub calibration_episodes: Vec<usize>,
    /// Calibration datasets per episode count.
    pub calibration_datasets: usize,
    /// The reward feature removed from the model for the power.
    pub removed_feature: usize,
    /// Level of the test.
    pub alpha: f64,
}

impl SigmaConfig {
    /// The full grid: 5-D, three intentions × 4 agents, `N ∈ {5, 10, 20, 50, 100}`, 20
    /// repetitions; calibration with 200 datasets of `N ∈ {100, 1000}`.
    pub fn full() -> Self {
        Self {
            episodes: vec![5, 10, 20, 50, 100],
            repetitions: 20,
            calibration_episodes: vec![100, 1000],
            calibration_datasets: 200,
            ..Self::quick()
        }
    }

    /// The reduced grid CI runs: `N ∈ {10, 100}`, 2 repetitions, 20 calibration datasets of
    /// `N = 100`.
    pub fn quick() -> Self {
        Self {
            dim: 5,
            intentions: vec![
                vec![0.15, 0.25, 0.2, 0.3, 0.1],
                vec![0.4, 0.1, 0.1, 0.1, 0.3],
                vec![0.1, 0.3, 0.35, 0.1, 0.15],
            ],
            agents_per_intention: 4,
            episodes: vec![10, 100],
            repetitions: 2,
            calibration_weights: vec![0.15, 0.25, 0.2, 0.3, 0.1],
            calibration_episodes: vec![100],
            calibration_datasets: 20,
            removed_feature: 1,
            alpha: 0.05,
        }
    }

    fn n_agents(&self) -> usize {
        self.intentions.len() * self.agents_per_intention
    }
}

/// A cell: one repetition of the clustering grid (every `N` on prefixes), or one calibration
/// dataset.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum SigmaKey {
    /// Repetition `repetition` of the clustering grid.
    Cluster {
        /// Index of the repetition.
        repetition: usize,
    },
    /// Calibration dataset `dataset` of `episodes` episodes.
    Calibration {
        /// Episodes of the dataset.
        episodes: usize,
        /// Index of the dataset.
        dataset: usize,
    },
}

/// A way of clustering the agents.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Method {
    /// EM on the Σ-GIRL losses (Ledoit–Wolf covariance).
    SigmaEm,
    /// The same EM on GIRL's loss (identity covariance).
    GirlEm,
    /// k-means on per-agent PGIRL weights.
    PgirlKmeans,
}

impl Method {
    const ALL: [Method; 3] = [Method::SigmaEm, Method::GirlEm, Method::PgirlKmeans];

    fn name(self) -> &'static str {
        match self {
            Method::SigmaEm => "sigma-em",
            Method::GirlEm => "girl-em",
            Method::PgirlKmeans => "pgirl-kmeans",
        }
    }

    fn label(self) -> &'static str {
        match self {
            Method::SigmaEm => "Σ-GIRL EM",
            Method::GirlEm => "GIRL EM (identity covariance)",
            Method::PgirlKmeans => "k-means on PGIRL weights",
        }
    }
}

/// One method at one `N` of one repetition.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Scored {
    /// Episodes per agent.
    pub episodes: usize,
    /// The method.
    pub method: Method,
    /// Fraction of agents correctly grouped (`None`: the method failed, see `error`).
    pub accuracy: Option<f64>,
    /// Mean `‖ω_k − ω_c‖₂` over intentions under the best matching.
    pub weight_error: Option<f64>,
    /// Why the method failed.
    pub error: Option<String>,
}

/// What a cell computed.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum SigmaCell {
    /// Every (N, method) of a repetition.
    Cluster {
        /// The scores, episodes-major.
        scores: Vec<Scored>,
    },
    /// The χ² test on one dataset with the full model and with one feature removed.
    Calibration {
        /// `T` and its p-value with the full model (`None`: not applicable).
        full: (f64, Option<f64>),
        /// `T` and its p-value with the feature removed.
        reduced: (f64, Option<f64>),
    },
}

impl Protocol for SigmaExperiment {
    const NAME: &'static str = "sigma";
    type Config = SigmaConfig;
    type Key = SigmaKey;
    type Cell = SigmaCell;

    fn config(_seed: u64, quick: bool) -> SigmaConfig {
        if quick {
            SigmaConfig::quick()
        } else {
            SigmaConfig::full()
        }
    }

    fn validate(c: &SigmaConfig) -> Result<()> {
        let bad = |m: String| Err(ExperimentError::Config(format!("sigma: {m}")));
        crate::vocabulary::check_episodes("sigma", &c.episodes, 2)?;
        crate::vocabulary::check_episodes("sigma calibration", &c.calibration_episodes, 2)?;
        let simplex = |w: &[f64]| {
            w.len() == c.dim
                && w.iter().all(|v| *v >= 0.0)
                && (w.iter().sum::<f64>() - 1.0).abs() < 1e-9
        };
        if c.dim < 2 || c.intentions.len() < 2 || !c.intentions.iter().all(|w| simplex(w)) {
            return bad("needs dim ≥ 2 and at least two intentions on the simplex".into());
        }
        if c.agents_per_intention == 0 || c.repetitions == 0 || c.calibration_datasets == 0 {
            return bad("agents, repetitions and calibration datasets must be positive".into());
        }
        if !simplex(&c.calibration_weights) || c.removed_feature >= c.dim {
            return bad(
                "calibration weights on the simplex and a removed feature below dim".into(),
            );
        }
        if !(c.alpha > 0.0 && c.alpha < 1.0) {
            return bad(format!("alpha must be in (0, 1), got {}", c.alpha));
        }
        Ok(())
    }

    fn cells(c: &SigmaConfig) -> Vec<SigmaKey> {
        let mut keys: Vec<SigmaKey> = (0..c.repetitions)
            .map(|repetition| SigmaKey::Cluster { repetition })
            .collect();
        for &episodes in &c.calibration_episodes {
            for dataset in 0..c.calibration_datasets {
                keys.push(SigmaKey::Calibration { episodes, dataset });
            }
        }
        keys
    }

    fn run_cell(c: &SigmaConfig, master: u64, key: &SigmaKey) -> Result<SigmaCell> {
        match *key {
            SigmaKey::Cluster { repetition } => cluster_cell(c, master, repetition),
            SigmaKey::Calibration { episodes, dataset } => {
                calibration_cell(c, master, episodes, dataset)
            }
        }
    }

    fn write_outputs(
        c: &SigmaConfig,
        cells: &[(&SigmaKey, &SigmaCell)],
        out: &Path,
    ) -> Result<Outputs> {
        let rows = clustering_rows(c, cells);
        let paired = paired_differences(c, cells);
        let calibration = calibration_rows(c, cells);
        let mut outputs = Outputs::default();
        outputs.write(out, "sigma_clustering.csv", &clustering_csv(&rows))?;
        outputs.write(out, "sigma_calibration.csv", &calibration_csv(&calibration))?;
        outputs
            .files
            .extend(clustering_figure(&rows, &out.join("sigma_clustering"))?);
        outputs.section = report_section(c, &rows, &paired, &calibration);
        Ok(outputs)
    }
}

/// Per-agent GB samples on prefixes: `samples[n_index][agent]`.
fn cluster_cell(c: &SigmaConfig, master: u64, repetition: usize) -> Result<SigmaCell> {
    let lqr = Lqr::paper(c.dim)?;
    let experts = c
        .intentions
        .iter()
        .map(|w| lqr.expert_policy(w, 1.0))
        .collect::<std::result::Result<Vec<_>, _>>()?;
    let k = c.intentions.len();
    let m = c.n_agents();
    let n_max = *c.episodes.last().expect("validated");
    let data = (0..m)
        .map(|j| {
            let seed = cell_seed(master, &[CLUSTER_TAG, repetition as u64, j as u64]);
            lqr.simulate(&experts[j % k], n_max, seed)
        })
        .collect::<std::result::Result<Vec<_>, _>>()?;
    let truth: Vec<usize> = (0..m).map(|j| j % k).collect();
    let mut scores = Vec::new();
    for &n in &c.episodes {
        let samples = (0..m)
            .map(|j| {
                let prefix = data[j].prefix(n)?;
                Ok(girl_gradient::gradient_samples(
                    Estimator::GpomdpBaseline,
                    &prefix,
                    &experts[j % k],
                    lqr.gamma(),
                )?)
            })
            .collect::<Result<Vec<GradientSamples>>>()?;
        for method in Method::ALL {
            let outcome = cluster(method, &samples, k);
            let (accuracy, weight_error, error) = match outcome {
                Ok((labels, weights)) => {
                    let (acc, err) = score(&labels, &weights, &truth, &c.intentions);
                    (Some(acc), Some(err), None)
                }
                Err(e) => (None, None, Some(e)),
            };
            scores.push(Scored {
                episodes: n,
                method,
                accuracy,
                weight_error,
                error,
            });
        }
    }
    Ok(SigmaCell::Cluster { scores })
}

/// Labels and per-cluster weights by `method`.
fn cluster(
    method: Method,
    samples: &[GradientSamples],
    k: usize,
) -> std::result::Result<(Vec<usize>, Vec<Vec<f64>>), String> {
    let em = |agents: Vec<IntentionAgent>| {
        IntentionClustering::new(k)
            .fit(&agents)
            .map(|r| (r.labels, r.weights))
            .map_err(|e| e.to_string())
    };
    match method {
        Method::SigmaEm => em(samples
            .iter()
            .map(|s| IntentionAgent::from_samples(s, CovarianceEstimator::LedoitWolf))
            .collect::<std::result::Result<_, _>>()
            .map_err(|e| e.to_string())?),
        Method::GirlEm => em(samples
            .iter()
            .map(|s| IntentionAgent::identity(&s.mean()))
            .collect::<std::result::Result<_, _>>()
            .map_err(|e| e.to_string())?),
        Method::PgirlKmeans => {
            let points = samples
                .iter()
                .map(|s| Pgirl::new().solve(&s.mean()).map(|r| r.weights))
                .collect::<std::result::Result<Vec<_>, _>>()
                .map_err(|e| e.to_string())?;
            Ok(kmeans(&points, k))
        }
    }
}

/// k-means (Lloyd) with one deterministic restart per point: restart `ρ` starts from point `ρ`
/// and adds the point farthest from the centres chosen so far; the restart with the lowest
/// within-cluster sum of squares is kept (ties to the first).
pub fn kmeans(points: &[Vec<f64>], k: usize) -> (Vec<usize>, Vec<Vec<f64>>) {
    let dist2 = |a: &[f64], b: &[f64]| a.iter().zip(b).map(|(x, y)| (x - y).powi(2)).sum::<f64>();
    let nearest = |p: &[f64], centres: &[Vec<f64>]| {
        (0..centres.len()).fold(0, |b, i| {
            if dist2(p, &centres[i]) < dist2(p, &centres[b]) {
                i
            } else {
                b
            }
        })
    };
    let mut best: Option<(f64, Vec<usize>, Vec<Vec<f64>>)> = None;
    for first in 0..points.len() {
        let mut centres = vec![points[first].clone()];
        while centres.len() < k.min(points.len()) {
            let far = (0..points.len()).fold(0, |b, i| {
                let d = |j: usize| {
                    centres
                        .iter()
                        .map(|c| dist2(&points[j], c))
                        .fold(f64::INFINITY, f64::min)
                };
                if d(i) > d(b) { i } else { b }
            });
            centres.push(points[far].clone());
        }
        let mut labels: Vec<usize> = points.iter().map(|p| nearest(p, &centres)).collect();
        for _ in 0..100 {
            for (c, centre) in centres.iter_mut().enumerate() {
                let members: Vec<&Vec<f64>> = points
                    .iter()
                    .zip(&labels)
                    .filter(|(_, l)| **l == c)
                    .map(|(p, _)| p)
                    .collect();
                if !members.is_empty() {
                    for (r, x) in centre.iter_mut().enumerate() {
                        *x = members.iter().map(|p| p[r]).sum::<f64>() / members.len() as f64;
                    }
                }
            }
            let next: Vec<usize> = points.iter().map(|p| nearest(p, &centres)).collect();
            if next == labels {
                break;
            }
            labels = next;
        }
        let sse: f64 = points
            .iter()
            .zip(&labels)
            .map(|(p, &l)| dist2(p, &centres[l]))
            .sum();
        if best.as_ref().is_none_or(|b| sse < b.0) {
            best = Some((sse, labels, centres));
        }
    }
    let (_, labels, centres) = best.unwrap_or_default();
    (labels, centres)
}

/// Accuracy and mean weight error under the best matching of clusters to intentions (the
/// highest accuracy, ties broken by the lower weight error); every permutation is tried.
pub fn score(
    labels: &[usize],
    weights: &[Vec<f64>],
    truth: &[usize],
    intentions: &[Vec<f64>],
) -> (f64, f64) {
    let k = intentions.len();
    let mut perm: Vec<usize> = (0..k).collect();
    let mut best = (f64::NEG_INFINITY, f64::INFINITY);
    loop {
        // perm[cluster] = intention
        let correct = labels
            .iter()
            .zip(truth)
            .filter(|&(&l, &t)| l < k && perm[l] == t)
            .count();
        let accuracy = correct as f64 / labels.len().max(1) as f64;
        let error = (0..k.min(weights.len()))
            .map(|c| {
                let w = &weights[c];
                let target = &intentions[perm[c]];
                w.iter()
                    .zip(target)
                    .map(|(a, b)| (a - b).powi(2))
                    .sum::<f64>()
                    .sqrt()
            })
            .sum::<f64>()
            / k as f64;
        if accuracy > best.0 || (accuracy == best.0 && error < best.1) {
            best = (accuracy, error);
        }
        if !next_permutation(&mut perm) {
            break;
        }
    }
    best
}

/// The next permutation in lexicographic order; `false` after the last.
fn next_permutation(p: &mut [usize]) -> bool {
    let Some(i) = (1..p.len()).rev().find(|&i| p[i - 1] < p[i]) else {
        return false;
    };
    let j = (i..p.len())
        .rev()
        .find(|&j| p[j] > p[i - 1])
        .expect("exists");
    p.swap(i - 1, j);
    p[i..].reverse();
    true
}

fn calibration_cell(
    c: &SigmaConfig,
    master: u64,
    episodes: usize,
    dataset: usize,
) -> Result<SigmaCell> {
    let lqr = Lqr::paper(c.dim)?;
    let expert = lqr.expert_policy(&c.calibration_weights, 1.0)?;
    let seed = cell_seed(master, &[CALIBRATION_TAG, episodes as u64, dataset as u64]);
    let data = lqr.simulate(&expert, episodes, seed)?;
    let samples =
        girl_gradient::gradient_samples(Estimator::GpomdpBaseline, &data, &expert, lqr.gamma())?;
    let solver = SigmaGirl::new();
    let full = solver.solve_samples(&samples, CovarianceEstimator::Sample)?;
    let reduced = solver.solve_samples(
        &drop_feature(&samples, c.removed_feature)?,
        CovarianceEstimator::Sample,
    )?;
    Ok(SigmaCell::Calibration {
        full: (full.statistic, full.test.p_value),
        reduced: (reduced.statistic, reduced.test.p_value),
    })
}

/// The samples without reward feature `removed`.
fn drop_feature(s: &GradientSamples, removed: usize) -> Result<GradientSamples> {
    let (n, d, q) = (s.n_samples(), s.n_params(), s.n_features());
    let mut values = Vec::with_capacity(n * d * (q - 1));
    for i in 0..n {
        for p in 0..d {
            for r in (0..q).filter(|&r| r != removed) {
                values.push(s.get(i, p, r));
            }
        }
    }
    Ok(GradientSamples::from_ndq(n, d, q - 1, values)?)
}

/// One row of the clustering table.
#[derive(Debug, Clone, PartialEq)]
pub struct ClusteringRow {
    /// Episodes per agent.
    pub episodes: usize,
    /// The method.
    pub method: Method,
    /// Repetitions that produced a clustering.
    pub runs: usize,
    /// Repetitions where the method failed.
    pub failures: usize,
    /// Mean accuracy and its standard error.
    pub accuracy: (f64, f64),
    /// Repetitions with every agent grouped correctly.
    pub perfect: usize,
    /// Mean weight error and its standard error.
    pub weight_error: (f64, f64),
}

fn clustering_rows(c: &SigmaConfig, cells: &[(&SigmaKey, &SigmaCell)]) -> Vec<ClusteringRow> {
    let scores: Vec<&Scored> = cells
        .iter()
        .filter_map(|(_, cell)| match cell {
            SigmaCell::Cluster { scores } => Some(scores.iter()),
            _ => None,
        })
        .flatten()
        .collect();
    let mut rows = Vec::new();
    for &n in &c.episodes {
        for method in Method::ALL {
            let of: Vec<&&Scored> = scores
                .iter()
                .filter(|s| s.episodes == n && s.method == method)
                .collect();
            let acc: Vec<f64> = of.iter().filter_map(|s| s.accuracy).collect();
            let err: Vec<f64> = of.iter().filter_map(|s| s.weight_error).collect();
            let mean_se = |v: &[f64]| summarize(v).map_or((f64::NAN, f64::NAN), |s| (s.mean, s.se));
            rows.push(ClusteringRow {
                episodes: n,
                method,
                runs: acc.len(),
                failures: of.len() - acc.len(),
                accuracy: mean_se(&acc),
                perfect: acc.iter().filter(|&&a| a == 1.0).count(),
                weight_error: mean_se(&err),
            });
        }
    }
    rows
}

/// Σ-GIRL EM's accuracy minus a baseline's, paired by repetition (both methods cluster the
/// same agents' data in a repetition, so the difference removes the data's own variation).
#[derive(Debug, Clone, PartialEq)]
pub struct PairedDifference {
    /// Episodes per agent.
    pub episodes: usize,
    /// The baseline compared with Σ-GIRL EM.
    pub baseline: Method,
    /// Repetitions where both methods produced a clustering.
    pub pairs: usize,
    /// Mean difference of accuracies and its standard error.
    pub difference: (f64, f64),
}

impl PairedDifference {
    /// `+1` when Σ-GIRL EM is better by more than two standard errors, `−1` when worse by
    /// more than two, `0` otherwise (including no pairs, or every difference zero).
    pub fn sign(&self) -> i32 {
        let (m, se) = self.difference;
        if self.pairs < 2 || !m.is_finite() {
            0
        } else if m > 2.0 * se && m > 0.0 {
            1
        } else if m < -2.0 * se && m < 0.0 {
            -1
        } else {
            0
        }
    }
}

fn paired_differences(c: &SigmaConfig, cells: &[(&SigmaKey, &SigmaCell)]) -> Vec<PairedDifference> {
    let mut out = Vec::new();
    for &n in &c.episodes {
        for baseline in [Method::GirlEm, Method::PgirlKmeans] {
            let accuracy = |scores: &[Scored], m: Method| {
                scores
                    .iter()
                    .find(|s| s.episodes == n && s.method == m)
                    .and_then(|s| s.accuracy)
            };
            let diffs: Vec<f64> = cells
                .iter()
                .filter_map(|(_, cell)| match cell {
                    SigmaCell::Cluster { scores } => {
                        Some(accuracy(scores, Method::SigmaEm)? - accuracy(scores, baseline)?)
                    }
                    _ => None,
                })
                .collect();
            out.push(PairedDifference {
                episodes: n,
                baseline,
                pairs: diffs.len(),
                difference: summarize(&diffs).map_or((f64::NAN, f64::NAN), |s| (s.mean, s.se)),
            });
        }
    }
    out
}

/// One row of the calibration table.
#[derive(Debug, Clone, PartialEq)]
pub struct CalibrationRow {
    /// Episodes per dataset.
    pub episodes: usize,
    /// `full` (the null holds) or `feature k removed` (it does not).
    pub model: String,
    /// Degrees of freedom.
    pub dof: usize,
    /// Datasets with an applicable test.
    pub datasets: usize,
    /// Rejections at `α`.
    pub rejections: usize,
    /// The binomial 99 % interval of the rejection count under `Binomial(datasets, α)`.
    pub interval: (u64, u64),
}

fn calibration_rows(c: &SigmaConfig, cells: &[(&SigmaKey, &SigmaCell)]) -> Vec<CalibrationRow> {
    let mut rows = Vec::new();
    for &n in &c.calibration_episodes {
        let of: Vec<&SigmaCell> = cells
            .iter()
            .filter(|(k, _)| matches!(k, SigmaKey::Calibration { episodes, .. } if *episodes == n))
            .map(|(_, cell)| *cell)
            .collect();
        for reduced in [false, true] {
            let p: Vec<f64> = of
                .iter()
                .filter_map(|cell| match cell {
                    SigmaCell::Calibration { full, reduced: r } => {
                        if reduced {
                            r.1
                        } else {
                            full.1
                        }
                    }
                    _ => None,
                })
                .collect();
            let k = c.dim - usize::from(reduced);
            rows.push(CalibrationRow {
                episodes: n,
                model: if reduced {
                    format!("feature {} removed", c.removed_feature)
                } else {
                    "full".into()
                },
                dof: c.dim + 1 - k,
                datasets: p.len(),
                rejections: p.iter().filter(|&&v| v < c.alpha).count(),
                interval: binomial_interval(p.len() as u64, c.alpha, 0.01),
            });
        }
    }
    rows
}

/// The smallest `lo` and largest `hi` with `P(X < lo) ≤ a/2` and `P(X > hi) ≤ a/2` for
/// `X ~ Binomial(n, p)` (the pmf summed in logs).
pub fn binomial_interval(n: u64, p: f64, a: f64) -> (u64, u64) {
    if n == 0 {
        return (0, 0);
    }
    let ln_choose = |k: u64| -> f64 { (1..=k).map(|j| ((n - k + j) as f64 / j as f64).ln()).sum() };
    let pmf: Vec<f64> = (0..=n)
        .map(|k| (ln_choose(k) + k as f64 * p.ln() + (n - k) as f64 * (1.0 - p).ln()).exp())
        .collect();
    let (mut lo, mut below) = (0u64, 0.0);
    while lo < n && below + pmf[lo as usize] <= a / 2.0 {
        below += pmf[lo as usize];
        lo += 1;
    }
    let (mut hi, mut above) = (n, 0.0);
    while hi > 0 && above + pmf[hi as usize] <= a / 2.0 {
        above += pmf[hi as usize];
        hi -= 1;
    }
    (lo, hi)
}

fn num(x: f64) -> String {
    if x.is_finite() {
        format!("{x:.6e}")
    } else {
        String::new()
    }
}

fn clustering_csv(rows: &[ClusteringRow]) -> String {
    let mut s = String::from(
        "episodes,method,runs,failures,accuracy_mean,accuracy_se,perfect,weight_error_mean,\
         weight_error_se\n",
    );
    for r in rows {
        let _ = writeln!(
            s,
            "{},{},{},{},{},{},{},{},{}",
            r.episodes,
            r.method.name(),
            r.runs,
            r.failures,
            num(r.accuracy.0),
            num(r.accuracy.1),
            r.perfect,
            num(r.weight_error.0),
            num(r.weight_error.1)
        );
    }
    s
}

fn calibration_csv(rows: &[CalibrationRow]) -> String {
    let mut s = String::from(
        "episodes,model,dof,datasets,rejections,rate,null_interval_lo,null_interval_hi\n",
    );
    for r in rows {
        let _ = writeln!(
            s,
            "{},{},{},{},{},{},{},{}",
            r.episodes,
            r.model,
            r.dof,
            r.datasets,
            r.rejections,
            num(r.rejections as f64 / r.datasets.max(1) as f64),
            r.interval.0,
            r.interval.1
        );
    }
    s
}

fn clustering_figure(rows: &[ClusteringRow], stem: &Path) -> Result<Vec<std::path::PathBuf>> {
    let series = |value: &dyn Fn(&ClusteringRow) -> (f64, f64)| -> Vec<Series> {
        Method::ALL
            .iter()
            .enumerate()
            .map(|(i, &m)| Series {
                label: m.label().to_string(),
                color: PALETTE[i],
                dashed: m == Method::PgirlKmeans,
                points: rows
                    .iter()
                    .filter(|r| r.method == m && r.runs > 0)
                    .map(|r| {
                        let (y, err) = value(r);
                        Point {
                            x: r.episodes as f64,
                            y,
                            err: if err.is_finite() { err } else { 0.0 },
                        }
                    })
                    .filter(|p| p.y.is_finite())
                    .collect(),
            })
            .collect()
    };
    let panels = [
        LogPanel {
            title: "(a) clustering accuracy".into(),
            x_label: "episodes per agent N".into(),
            y_label: "fraction of agents grouped correctly (mean ± s.e.)".into(),
            series: series(&|r| r.accuracy),
        },
        LogPanel {
            title: "(b) weight error".into(),
            x_label: "episodes per agent N".into(),
            y_label: "mean ‖ω_k − ω_c‖₂ (mean ± s.e.)".into(),
            series: series(&|r| r.weight_error),
        },
    ];
    write_log_panels(
        stem,
        "Multiple intentions: 5-D LQR, 3 intentions × 4 agents, K = 3",
        &panels,
    )
}

fn report_section(
    c: &SigmaConfig,
    rows: &[ClusteringRow],
    paired: &[PairedDifference],
    cal: &[CalibrationRow],
) -> String {
    let mut s =
        String::from("## Σ-GIRL and multiple intentions (Ramponi et al., AISTATS 2020)\n\n");
    let _ = writeln!(
        s,
        "Not in Pirotta & Restelli (2016): its follow-up (docs/method.md §11). {}-D paper LQR, {} \
         intentions, {} agents each (the exact expert of its intention, its own demonstrations), \
         GB per-episode gradients, K = {} clusters, {} repetitions; Σ-GIRL EM uses the \
         Ledoit–Wolf covariance. Figure: `sigma_clustering.svg`/`.png`; numbers: \
         `sigma_clustering.csv`, `sigma_calibration.csv`.\n",
        c.dim,
        c.intentions.len(),
        c.agents_per_intention,
        c.intentions.len(),
        c.repetitions
    );
    s.push_str("| N | method | accuracy (mean ± s.e.) | all correct | weight error (mean ± s.e.) | failures |\n");
    s.push_str("|---|---|---|---|---|---|\n");
    for r in rows {
        let _ = writeln!(
            s,
            "| {} | {} | {:.3} ± {:.3} | {}/{} | {:.3} ± {:.3} | {} |",
            r.episodes,
            r.method.label(),
            r.accuracy.0,
            r.accuracy.1,
            r.perfect,
            r.runs,
            r.weight_error.0,
            r.weight_error.1,
            r.failures
        );
    }
    // The claim: Σ-GIRL clusters correctly with fewer episodes than GIRL-based clustering.
    let first_perfect = |m: Method| {
        c.episodes.iter().copied().find(|&n| {
            c.episodes.iter().filter(|&&x| x >= n).all(|&x| {
                rows.iter()
                    .find(|r| r.method == m && r.episodes == x)
                    .is_some_and(|r| r.runs > 0 && r.accuracy.0 >= 0.99)
            })
        })
    };
    let describe = |n: Option<usize>| match n {
        Some(n) => format!("N = {n}"),
        None => "no N of the grid".into(),
    };
    let (sigma, girl, kmeans) = (
        first_perfect(Method::SigmaEm),
        first_perfect(Method::GirlEm),
        first_perfect(Method::PgirlKmeans),
    );
    let _ = writeln!(
        s,
        "\nSmallest N from which the mean accuracy stays ≥ 0.99: Σ-GIRL EM {}, GIRL EM {}, k-means \
         on PGIRL {}.",
        describe(sigma),
        describe(girl),
        describe(kmeans)
    );
    let earlier = |a: Option<usize>, b: Option<usize>| match (a, b) {
        (Some(a), Some(b)) => a < b,
        (Some(_), None) => true,
        _ => false,
    };
    let mean_acc = |m: Method| {
        let v: Vec<f64> = rows
            .iter()
            .filter(|r| r.method == m && r.runs > 0)
            .map(|r| r.accuracy.0)
            .collect();
        v.iter().sum::<f64>() / v.len().max(1) as f64
    };
    let acc_at = |m: Method, n: usize| {
        rows.iter()
            .find(|r| r.method == m && r.episodes == n && r.runs > 0)
            .map_or(f64::NAN, |r| r.accuracy.0)
    };
    let n0 = c.episodes[0];
    let at_smallest = format!(
        "at N = {n0} the mean accuracies are Σ-GIRL EM {:.3}, GIRL EM {:.3}, k-means on PGIRL \
         {:.3}",
        acc_at(Method::SigmaEm, n0),
        acc_at(Method::GirlEm, n0),
        acc_at(Method::PgirlKmeans, n0)
    );
    s.push_str(
        "\nΣ-GIRL EM's accuracy minus each baseline's, paired by repetition (mean ± s.e.; \
         \"better\"/\"worse\" when beyond two standard errors):\n\n",
    );
    s.push_str("| N | Σ-GIRL EM − GIRL EM | Σ-GIRL EM − k-means on PGIRL |\n|---|---|---|\n");
    let cell = |p: &PairedDifference| {
        let tag = match p.sign() {
            1 => " (better)",
            -1 => " (worse)",
            _ => "",
        };
        format!("{:+.3} ± {:.3}{tag}", p.difference.0, p.difference.1)
    };
    for &n in &c.episodes {
        let of = |m: Method| {
            paired
                .iter()
                .find(|p| p.episodes == n && p.baseline == m)
                .map_or_else(String::new, cell)
        };
        let _ = writeln!(
            s,
            "| {n} | {} | {} |",
            of(Method::GirlEm),
            of(Method::PgirlKmeans)
        );
    }
    // The claim holds only when Σ-GIRL EM is significantly better than each GIRL-based
    // baseline at some N and significantly worse at none; a first N at which the mean accuracy
    // crosses 0.99 alone is not evidence (the three methods may differ there by less than
    // their standard errors).
    let better = |m: Method| paired.iter().any(|p| p.baseline == m && p.sign() == 1);
    let worse = paired.iter().any(|p| p.sign() == -1);
    let threshold = if earlier(sigma, girl) && earlier(sigma, kmeans) {
        " (the first N at which Σ-GIRL EM's mean accuracy reaches 0.99 is smaller than the \
         baselines', but by margins within the standard errors)"
    } else {
        ""
    };
    let verdict = if better(Method::GirlEm) && better(Method::PgirlKmeans) && !worse {
        format!(
            "**holds** here: Σ-GIRL EM is more accurate than both GIRL-based alternatives by \
             more than two standard errors at some N, and less accurate at none ({at_smallest})"
        )
    } else if worse {
        format!(
            "**does not hold** here: at some N a GIRL-based clustering is more accurate than \
             Σ-GIRL EM by more than two standard errors ({at_smallest}; mean accuracy over the \
             grid: Σ-GIRL EM {:.3}, GIRL EM {:.3}, k-means on PGIRL {:.3})",
            mean_acc(Method::SigmaEm),
            mean_acc(Method::GirlEm),
            mean_acc(Method::PgirlKmeans)
        )
    } else {
        format!(
            "is **not confirmed** here: at no N is Σ-GIRL EM more accurate than both GIRL-based \
             alternatives by more than two standard errors{threshold} ({at_smallest})"
        )
    };
    let _ = writeln!(
        s,
        "\nThe paper's claim (Σ-GIRL clusters correctly with fewer episodes than GIRL-based \
         clustering) {verdict}.\n"
    );
    s.push_str(
        "**Calibration of the χ² test** (docs/method.md §11.3): exact expert with interior \
         weights, GB, sample covariance; rejections at α = ",
    );
    let _ = writeln!(
        s,
        "{}; under the null the count should lie in the binomial 99 % interval of \
         Binomial(datasets, α).\n",
        c.alpha
    );
    s.push_str("| N | model | dof | datasets | rejections | rate | 99 % interval under the null | verdict |\n");
    s.push_str("|---|---|---|---|---|---|---|---|\n");
    for r in cal {
        let rate = r.rejections as f64 / r.datasets.max(1) as f64;
        let inside = (r.interval.0..=r.interval.1).contains(&(r.rejections as u64));
        let verdict = if r.model == "full" {
            if inside {
                "calibrated"
            } else {
                "NOT calibrated"
            }
        } else if r.rejections as u64 > r.interval.1 {
            "power above the size"
        } else {
            "no power beyond the size"
        };
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} | {} | {:.3} | [{}, {}] | {} |",
            r.episodes,
            r.model,
            r.dof,
            r.datasets,
            r.rejections,
            rate,
            r.interval.0,
            r.interval.1,
            verdict
        );
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn score_matches_clusters_to_intentions() {
        let intentions = vec![vec![1.0, 0.0], vec![0.0, 1.0]];
        let truth = [0, 1, 0, 1];
        // Clusters swapped with respect to the intentions, one agent wrong.
        let labels = [1, 0, 1, 1];
        let weights = vec![vec![0.0, 1.0], vec![0.9, 0.1]];
        let (acc, err) = score(&labels, &weights, &truth, &intentions);
        assert_eq!(acc, 0.75);
        let e1 = (0.1f64.powi(2) * 2.0).sqrt();
        assert!((err - e1 / 2.0).abs() < 1e-12, "{err}");
    }

    #[test]
    fn kmeans_separates_well_separated_groups() {
        let pts = vec![
            vec![0.0, 0.0],
            vec![10.0, 10.0],
            vec![0.1, 0.0],
            vec![10.0, 10.2],
            vec![0.0, 0.2],
        ];
        let (labels, centres) = kmeans(&pts, 2);
        assert_eq!(labels[0], labels[2]);
        assert_eq!(labels[0], labels[4]);
        assert_eq!(labels[1], labels[3]);
        assert_ne!(labels[0], labels[1]);
        let c = &centres[labels[1]];
        assert!((c[0] - 10.0).abs() < 1e-12 && (c[1] - 10.1).abs() < 1e-12);
    }

    #[test]
    fn binomial_interval_known_case() {
        // Binomial(200, 0.05): P(X ≤ 2) = 0.0023, P(X ≤ 3) = 0.0090; P(X ≥ 19) = 0.0058,
        // P(X ≥ 20) = 0.0027, so the 99 % interval is [3, 19].
        assert_eq!(binomial_interval(200, 0.05, 0.01), (3, 19));
    }

    /// The claim's evidence: a paired difference counts only beyond two standard errors, and
    /// the report's verdict follows (identical accuracies: not confirmed; Σ-GIRL better than
    /// both baselines at one N: holds; worse than one: does not hold).
    #[test]
    fn paired_differences_decide_the_verdict() {
        let p = |m: f64, se: f64, pairs: usize| PairedDifference {
            episodes: 5,
            baseline: Method::GirlEm,
            pairs,
            difference: (m, se),
        };
        assert_eq!(p(0.1, 0.04, 20).sign(), 1);
        assert_eq!(p(0.1, 0.06, 20).sign(), 0);
        assert_eq!(p(-0.1, 0.04, 20).sign(), -1);
        assert_eq!(p(0.0, 0.0, 20).sign(), 0);
        assert_eq!(p(0.5, 0.0, 1).sign(), 0);

        let c = SigmaConfig {
            episodes: vec![5, 10],
            repetitions: 3,
            ..SigmaConfig::quick()
        };
        let cells_with = |acc: &dyn Fn(usize, Method, usize) -> f64| -> Vec<(SigmaKey, SigmaCell)> {
            (0..3)
                .map(|rep| {
                    let scores = [5, 10]
                        .into_iter()
                        .flat_map(|n| Method::ALL.into_iter().map(move |m| (n, m)))
                        .map(|(n, m)| Scored {
                            episodes: n,
                            method: m,
                            accuracy: Some(acc(n, m, rep)),
                            weight_error: Some(0.1),
                            error: None,
                        })
                        .collect();
                    (
                        SigmaKey::Cluster { repetition: rep },
                        SigmaCell::Cluster { scores },
                    )
                })
                .collect()
        };
        let verdict = |cells: &[(SigmaKey, SigmaCell)]| {
            let refs: Vec<(&SigmaKey, &SigmaCell)> = cells.iter().map(|(k, v)| (k, v)).collect();
            let rows = clustering_rows(&c, &refs);
            let paired = paired_differences(&c, &refs);
            report_section(&c, &rows, &paired, &[])
        };
        let same = verdict(&cells_with(&|_, _, rep| 0.9 + 0.01 * rep as f64));
        assert!(same.contains("is **not confirmed**"), "{same}");
        let sigma_better = verdict(&cells_with(&|n, m, rep| {
            let base = 0.6 + 0.01 * rep as f64;
            if m == Method::SigmaEm && n == 5 {
                base + 0.3
            } else {
                base
            }
        }));
        assert!(sigma_better.contains("**holds**"), "{sigma_better}");
        let sigma_worse = verdict(&cells_with(&|n, m, rep| {
            let base = 0.6 + 0.01 * rep as f64;
            if m == Method::GirlEm && n == 10 {
                base + 0.3
            } else {
                base
            }
        }));
        assert!(sigma_worse.contains("**does not hold**"), "{sigma_worse}");
    }

    #[test]
    fn permutations_are_all_visited() {
        let mut p = vec![0, 1, 2];
        let mut seen = vec![p.clone()];
        while next_permutation(&mut p) {
            seen.push(p.clone());
        }
        assert_eq!(seen.len(), 6);
    }
}
