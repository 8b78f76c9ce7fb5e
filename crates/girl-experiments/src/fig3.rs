//! Fig. 3a-c (docs/method.md §7.4): PGIRL with an expert policy fitted by maximum likelihood.
//!
//! The 1-D LQR `s' = s + a`, features `φ₁ = −s²`, `φ₂ = −a²`, `γ = 0.9`, 50 steps,
//! `s0 ~ U[−3, 3]` per episode; the expert uses the optimal gain for `ω_E` with a unit-variance
//! Gaussian. From each dataset prefix a Gaussian with **fixed variance 2** and mean `θᵀψ(s)` is
//! fitted by MLE (least squares) for three bases: (a) linear `[s]`, (b) degree-3 polynomial
//! `[1, s, s², s³]`, (c) 5 Gaussian RBFs on `[−4, 4]` (width 0.512). PGIRL then runs on the
//! Jacobian of the fitted policy estimated with RB, GB and eNAC on the same data.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use faer::Mat;
use girl_envs::{InitialState, Lqr};
use girl_gradient::{Estimator, jacobian};
use girl_policy::{
    CovarianceFit, GaussianMle, GaussianRbfBasis, LinearBasis, MeanModel, PolynomialBasis,
};
use girl_solve::{Pgirl, PreprocessOptions, preprocess_dataset};
use serde::{Deserialize, Serialize};

use crate::plot::{LogPanel, PALETTE, Point, Series, write_log_panels};
use crate::protocol::{Outputs, Protocol};
use crate::stats::{csv_num, linf, summarize};
use crate::vocabulary::cell_seed;
use crate::vocabulary::{check_episodes, dirichlet_weights, estimator_name, estimator_names};
use crate::vocabulary::{estimator_color, panel_letter};
use crate::{ExperimentError, Result};

/// Experiment tag of Fig. 3 in cell seeds.
pub const SEED_TAG: u64 = 0xF3;

/// The mean model of the fitted Gaussian (docs/method.md §7.4 a-c).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum PolicyModel {
    /// (a) `ψ(s) = [s]`.
    Linear,
    /// (b) `ψ(s) = [1, s, s², s³]`.
    Polynomial3,
    /// (c) 5 Gaussian RBFs, centres `{−4.16, −2.08, 0, 2.08, 4.16}`, width `b = 0.512`.
    Rbf5,
}

impl PolicyModel {
    /// The three models of the paper.
    pub const ALL: [PolicyModel; 3] = [
        PolicyModel::Linear,
        PolicyModel::Polynomial3,
        PolicyModel::Rbf5,
    ];

    /// Name in CSV files.
    pub fn name(self) -> &'static str {
        match self {
            PolicyModel::Linear => "linear",
            PolicyModel::Polynomial3 => "polynomial-3",
            PolicyModel::Rbf5 => "rbf-5",
        }
    }

    /// Label for figures and the report.
    pub fn label(self) -> &'static str {
        match self {
            PolicyModel::Linear => "linear mean [s]",
            PolicyModel::Polynomial3 => "degree-3 polynomial [1, s, s², s³]",
            PolicyModel::Rbf5 => "5 Gaussian RBFs on [−4, 4]",
        }
    }

    /// The mean model.
    pub fn mean_model(self) -> Result<MeanModel> {
        Ok(match self {
            PolicyModel::Linear => MeanModel::features(LinearBasis::new(1)?),
            PolicyModel::Polynomial3 => MeanModel::features(PolynomialBasis::new(1, 3)?),
            PolicyModel::Rbf5 => MeanModel::features(GaussianRbfBasis::paper_rbf_1d()),
        })
    }
}

/// Fig. 3 as a [`Protocol`]: one cell per (weight vector, dataset).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Fig3;

/// A Fig. 3 cell: weight-vector index, dataset index.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Fig3Key {
    /// Index of the expert weight vector.
    pub weights: usize,
    /// Index of the dataset for these weights.
    pub dataset: usize,
}

impl Protocol for Fig3 {
    const NAME: &'static str = "fig3";
    type Config = Fig3Config;
    type Key = Fig3Key;
    type Cell = Fig3Cell;

    fn config(_seed: u64, quick: bool) -> Fig3Config {
        if quick {
            Fig3Config::quick()
        } else {
            Fig3Config::full()
        }
    }

    fn validate(config: &Fig3Config) -> Result<()> {
        config.validate()
    }

    fn cells(c: &Fig3Config) -> Vec<Fig3Key> {
        let mut cells = Vec::new();
        for weights in 0..c.weights {
            for dataset in 0..c.datasets {
                cells.push(Fig3Key { weights, dataset });
            }
        }
        cells
    }

    fn run_cell(config: &Fig3Config, master: u64, k: &Fig3Key) -> Result<Fig3Cell> {
        run_cell(config, master, k.weights, k.dataset)
    }

    fn write_outputs(
        config: &Fig3Config,
        cells: &[(&Fig3Key, &Fig3Cell)],
        out: &Path,
    ) -> Result<Outputs> {
        let cells: Vec<(usize, usize, &Fig3Cell)> = cells
            .iter()
            .map(|(k, c)| (k.weights, k.dataset, *c))
            .collect();
        let rows = aggregate(config, &cells);
        let mut outputs = Outputs::default();
        outputs.write(out, "fig3.csv", &to_csv(&rows))?;
        outputs.write(out, "fig3_pairs.csv", &pairs_csv(&cells))?;
        outputs.files.extend(plot(config, &rows, out)?);
        outputs.section = report_section(config, &rows);
        Ok(outputs)
    }
}

/// The configuration of Fig. 3.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Fig3Config {
    /// Expert weight vectors (Dirichlet(1) draws on the 2-simplex).
    pub weights: usize,
    /// Datasets per weight vector.
    pub datasets: usize,
    /// Episode counts, increasing (prefixes of one dataset of the largest).
    pub episodes: Vec<usize>,
    /// Fitted mean models.
    pub models: Vec<PolicyModel>,
    /// Estimators.
    #[serde(with = "estimator_names")]
    pub estimators: Vec<Estimator>,
    /// The fixed variance of the fitted Gaussian (2).
    pub fit_variance: f64,
    /// Standard deviation of the expert's Gaussian (1).
    pub expert_std: f64,
    /// `s0 ~ U[−H, H]` (3).
    pub initial_half_width: f64,
}

impl Fig3Config {
    /// docs/method.md §7.4: 20 weight vectors × 5 datasets, N ∈ {10, 50, 100, 500, 1000}, the three
    /// models, RB, GB and eNAC.
    pub fn full() -> Self {
        Self {
            weights: 20,
            datasets: 5,
            episodes: vec![10, 50, 100, 500, 1000],
            models: PolicyModel::ALL.to_vec(),
            estimators: vec![
                Estimator::ReinforceBaseline,
                Estimator::GpomdpBaseline,
                Estimator::Enac,
            ],
            fit_variance: 2.0,
            expert_std: 1.0,
            initial_half_width: 3.0,
        }
    }

    /// The reduced grid: 4 weight vectors × 2 datasets, N ∈ {10, 100, 1000}.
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
        check_episodes("fig3", &self.episodes, 2)?;
        if self.weights == 0
            || self.datasets == 0
            || self.models.is_empty()
            || self.estimators.is_empty()
            || !(self.fit_variance > 0.0)
            || !(self.expert_std > 0.0)
            || !(self.initial_half_width > 0.0)
        {
            return Err(ExperimentError::Config(
                "fig3: needs weights, datasets, models, estimators and positive variances and \
                 initial range"
                    .into(),
            ));
        }
        Ok(())
    }

    /// The 1-D LQR of §7.4.
    pub fn lqr(&self) -> Result<Lqr> {
        let one = |v: f64| Mat::from_fn(1, 1, |_, _| v);
        Ok(Lqr::builder(1)
            .objectives(vec![one(1.0), one(0.0)], vec![one(0.0), one(1.0)])
            .initial_state(InitialState::Uniform {
                half_width: self.initial_half_width,
            })
            .build()?)
    }
}

/// One recovered weight vector of a Fig. 3 cell.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Fig3Run {
    /// Episodes used.
    pub episodes: usize,
    /// Fitted mean model.
    pub model: PolicyModel,
    /// Gradient estimator.
    #[serde(with = "estimator_name")]
    pub estimator: Estimator,
    /// PGIRL's `ω̂`.
    pub weights: Option<Vec<f64>>,
    /// `‖ω̂ − ω_E‖_∞`.
    pub error: Option<f64>,
    /// Why it failed (fit, estimator or solver).
    pub failure: Option<String>,
}

/// The output of one Fig. 3 cell.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Fig3Cell {
    /// `ω_E`.
    pub omega_e: Vec<f64>,
    /// The expert's gain.
    pub expert_gain: f64,
    /// Every (episodes, model, estimator), in that nesting order.
    pub runs: Vec<Fig3Run>,
}

/// Computes one cell: simulate, then per prefix fit each model and run PGIRL per estimator.
pub fn run_cell(cfg: &Fig3Config, master: u64, w: usize, k: usize) -> Result<Fig3Cell> {
    let lqr = cfg.lqr()?;
    let omega_e = dirichlet_weights(cell_seed(master, &[SEED_TAG, w as u64, 0]), 2);
    let expert = lqr.expert_policy(&omega_e, cfg.expert_std)?;
    let expert_gain = girl_policy::DifferentiablePolicy::params(&expert)[0];
    let n_max = *cfg
        .episodes
        .last()
        .ok_or_else(|| ExperimentError::Config("fig3: no episode counts".into()))?;
    let data = lqr.simulate(
        &expert,
        n_max,
        cell_seed(master, &[SEED_TAG, w as u64, 1, k as u64]),
    )?;
    let mut runs = Vec::new();
    for &n in &cfg.episodes {
        let prefix = data.prefix(n)?;
        let selection = preprocess_dataset(&prefix, &PreprocessOptions::default())?;
        for &model in &cfg.models {
            let fit = GaussianMle::new(
                model.mean_model()?,
                CovarianceFit::fixed_isotropic(1, cfg.fit_variance),
            )
            .fit(&prefix);
            for &estimator in &cfg.estimators {
                let result = match &fit {
                    Ok(fit) => jacobian(estimator, &prefix, &fit.policy, lqr.gamma())
                        .map_err(|e| e.to_string())
                        .and_then(|d| {
                            Pgirl::new()
                                .solve_with_selection(&d, &selection, Some(n))
                                .map_err(|e| e.to_string())
                        })
                        .map(|r| r.weights),
                    Err(e) => Err(format!("MLE: {e}")),
                };
                runs.push(match result {
                    Ok(weights) => Fig3Run {
                        episodes: n,
                        model,
                        estimator,
                        error: Some(linf(&weights, &omega_e)),
                        weights: Some(weights),
                        failure: None,
                    },
                    Err(f) => Fig3Run {
                        episodes: n,
                        model,
                        estimator,
                        weights: None,
                        error: None,
                        failure: Some(f),
                    },
                });
            }
        }
    }
    Ok(Fig3Cell {
        omega_e,
        expert_gain,
        runs,
    })
}

/// One point of Fig. 3.
#[derive(Debug, Clone, PartialEq)]
pub struct Fig3Row {
    /// Mean model.
    pub model: PolicyModel,
    /// Estimator.
    pub estimator: Estimator,
    /// Episodes.
    pub episodes: usize,
    /// Pairs with a result.
    pub pairs: usize,
    /// Failed pairs.
    pub failures: usize,
    /// Mean `L∞` error.
    pub mean: Option<f64>,
    /// Its standard error.
    pub se: Option<f64>,
    /// Median `L∞` error.
    pub median: Option<f64>,
}

/// Aggregates the cells (as `(weights index, dataset index, cell)`).
pub fn aggregate(cfg: &Fig3Config, cells: &[(usize, usize, &Fig3Cell)]) -> Vec<Fig3Row> {
    let mut rows = Vec::new();
    for &model in &cfg.models {
        for &estimator in &cfg.estimators {
            for &n in &cfg.episodes {
                let errs: Vec<Option<f64>> = cells
                    .iter()
                    .map(|(_, _, c)| {
                        c.runs
                            .iter()
                            .find(|r| {
                                r.episodes == n && r.model == model && r.estimator == estimator
                            })
                            .and_then(|r| r.error)
                    })
                    .collect();
                let ok: Vec<f64> = errs.iter().flatten().copied().collect();
                let s = summarize(&ok);
                rows.push(Fig3Row {
                    model,
                    estimator,
                    episodes: n,
                    pairs: ok.len(),
                    failures: errs.len() - ok.len(),
                    mean: s.map(|s| s.mean),
                    se: s.map(|s| s.se),
                    median: s.map(|s| s.median),
                });
            }
        }
    }
    rows
}

/// `fig3.csv`.
pub fn to_csv(rows: &[Fig3Row]) -> String {
    let mut s = String::from(
        "model,estimator,episodes,pairs,failures,mean_linf_error,se_linf_error,median_linf_error\n",
    );
    for r in rows {
        let _ = writeln!(
            s,
            "{},{},{},{},{},{},{},{}",
            r.model.name(),
            r.estimator.short_name(),
            r.episodes,
            r.pairs,
            r.failures,
            csv_num(r.mean),
            csv_num(r.se),
            csv_num(r.median)
        );
    }
    s
}

/// `fig3_pairs.csv`: every run.
pub fn pairs_csv(cells: &[(usize, usize, &Fig3Cell)]) -> String {
    let mut s = String::from(
        "weights,dataset,omega1_true,expert_gain,episodes,model,estimator,omega1_hat,linf_error,failure\n",
    );
    for (w, k, c) in cells {
        for r in &c.runs {
            let _ = writeln!(
                s,
                "{w},{k},{},{},{},{},{},{},{},{}",
                csv_num(Some(c.omega_e[0])),
                csv_num(Some(c.expert_gain)),
                r.episodes,
                r.model.name(),
                r.estimator.short_name(),
                csv_num(r.weights.as_ref().map(|w| w[0])),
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

/// Writes `fig3{a,b,c}.svg/png` into `out`, one figure per model.
pub fn plot(cfg: &Fig3Config, rows: &[Fig3Row], out: &Path) -> Result<Vec<PathBuf>> {
    let mut files = Vec::new();
    for (i, &model) in cfg.models.iter().enumerate() {
        let panel = LogPanel {
            title: format!("PGIRL, MLE policy: {}", model.label()),
            x_label: "episodes N".into(),
            y_label: "L∞ weight error (mean ± s.e.)".into(),
            series: cfg
                .estimators
                .iter()
                .map(|&e| Series {
                    label: e.paper_label().into(),
                    color: PALETTE[estimator_color(e)],
                    dashed: false,
                    points: rows
                        .iter()
                        .filter(|r| r.model == model && r.estimator == e)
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
        };
        let caption = format!(
            "Fig. 3{}: 1-D LQR, fitted expert, {} weights × {} datasets",
            panel_letter(i),
            cfg.weights,
            cfg.datasets
        );
        files.extend(write_log_panels(
            &out.join(format!("fig3{}", panel_letter(i))),
            &caption,
            &[panel],
        )?);
    }
    Ok(files)
}

/// The report section.
pub fn report_section(cfg: &Fig3Config, rows: &[Fig3Row]) -> String {
    let mut s = String::from(
        "## Fig. 3a-c: weight error with an MLE-fitted expert, 1-D LQR (docs/method.md §7.4)\n\n",
    );
    let (n_lo, n_hi) = (cfg.episodes[0], *cfg.episodes.last().expect("validated"));
    let _ = writeln!(
        s,
        "{} weight vectors × {} datasets of {n_hi} episodes (s0 ~ U[−{h}, {h}]); per prefix a \
         Gaussian with fixed variance {} is fitted by MLE, then PGIRL runs on its Jacobian. \
         Entries: mean ± standard error of ‖ω̂ − ω_E‖_∞. Figures `fig3{}.svg/png`, numbers \
         `fig3.csv`, every run `fig3_pairs.csv`.\n",
        cfg.weights,
        cfg.datasets,
        cfg.fit_variance,
        (0..cfg.models.len())
            .map(|i| panel_letter(i).to_string())
            .collect::<Vec<_>>()
            .join(","),
        h = cfg.initial_half_width
    );
    let _ = write!(s, "| model | estimator |");
    for n in &cfg.episodes {
        let _ = write!(s, " N = {n} |");
    }
    s.push_str("\n|---|---|");
    for _ in &cfg.episodes {
        s.push_str("---|");
    }
    s.push('\n');
    let find = |m: PolicyModel, e: Estimator, n: usize| {
        rows.iter()
            .find(|r| r.model == m && r.estimator == e && r.episodes == n)
    };
    for (i, &m) in cfg.models.iter().enumerate() {
        for &e in &cfg.estimators {
            let _ = write!(
                s,
                "| ({}) {} | {} |",
                panel_letter(i),
                m.name(),
                e.paper_label()
            );
            for &n in &cfg.episodes {
                let cell = match find(m, e, n).and_then(|r| Some((r.mean?, r.se?, r.failures))) {
                    Some((mean, se, 0)) => format!("{mean:.4} ± {se:.4}"),
                    Some((mean, se, f)) => format!("{mean:.4} ± {se:.4} ({f} failed)"),
                    None => "n/a".into(),
                };
                let _ = write!(s, " {cell} |");
            }
            s.push('\n');
        }
    }
    let curve = |m: PolicyModel, e: Estimator| -> Option<Vec<f64>> {
        cfg.episodes
            .iter()
            .map(|&n| find(m, e, n).and_then(|r| r.mean))
            .collect()
    };
    // Finding 1: smooth decrease for RB/GB with all three models.
    let mut smooth = Vec::new();
    let mut not_smooth = Vec::new();
    for &m in &cfg.models {
        for e in [Estimator::ReinforceBaseline, Estimator::GpomdpBaseline] {
            if !cfg.estimators.contains(&e) {
                continue;
            }
            if let Some(c) = curve(m, e) {
                let text = format!(
                    "{} {} {:.4} → {:.4}",
                    m.name(),
                    e.paper_label(),
                    c[0],
                    c[c.len() - 1]
                );
                if c.windows(2).all(|w| w[1] < w[0]) {
                    smooth.push(text);
                } else {
                    not_smooth.push(text);
                }
            }
        }
    }
    let _ = writeln!(
        s,
        "\n- *Paper: RB and GB decrease smoothly with N for all three models.* Ours: the mean \
         error falls at every step of N for {} of {} (model, RB/GB) curves{}{}.",
        smooth.len(),
        smooth.len() + not_smooth.len(),
        if smooth.is_empty() {
            String::new()
        } else {
            format!(" ({})", smooth.join("; "))
        },
        if not_smooth.is_empty() {
            String::new()
        } else {
            format!("; not monotone: {}", not_smooth.join("; "))
        }
    );
    // Finding 2: eNAC stalls with RBFs.
    if cfg.models.contains(&PolicyModel::Rbf5)
        && cfg.estimators.contains(&Estimator::Enac)
        && let Some(c) = curve(PolicyModel::Rbf5, Estimator::Enac)
    {
        let (lo, hi) = (c[0], c[c.len() - 1]);
        let baselines: Vec<(Estimator, Vec<f64>)> =
            [Estimator::ReinforceBaseline, Estimator::GpomdpBaseline]
                .iter()
                .filter_map(|&e| Some((e, curve(PolicyModel::Rbf5, e)?)))
                .collect();
        let others: Vec<String> = baselines
            .iter()
            .map(|(e, c)| {
                format!(
                    "{} {:.4} → {:.4}, ÷{:.1}",
                    e.paper_label(),
                    c[0],
                    c[c.len() - 1],
                    c[0] / c[c.len() - 1]
                )
            })
            .collect();
        let best_other_factor = baselines
            .iter()
            .map(|(_, c)| c[0] / c[c.len() - 1])
            .fold(f64::INFINITY, f64::min);
        let worst_other_final = baselines
            .iter()
            .map(|(_, c)| c[c.len() - 1])
            .fold(0.0f64, f64::max);
        let factor = lo / hi;
        let verdict = if hi >= 0.5 * lo {
            "**confirmed**: it does not even halve its error"
        } else if factor < 0.5 * best_other_factor && hi > 2.0 * worst_other_final {
            "**partly confirmed**: eNAC does reduce its error, but far less than RB and GB, and \
             ends more than twice as far from ω_E"
        } else {
            "**not confirmed**: eNAC's error falls like the others'"
        };
        let _ = writeln!(
            s,
            "- *Paper: with the RBF model eNAC does not reduce its error even with 1,000 \
             trajectories.* Ours: eNAC-RBF {} (÷{factor:.1} from N = {n_lo} to N = {n_hi}), \
             against {}: {verdict}.",
            c.iter()
                .map(|v| format!("{v:.4}"))
                .collect::<Vec<_>>()
                .join(" → "),
            others.join("; "),
        );
    }
    let failures: usize = rows.iter().map(|r| r.failures).sum();
    if failures > 0 {
        let _ = writeln!(
            s,
            "- {failures} (pair, N, model, estimator) runs failed and are left out of the means \
             (see `fig3_pairs.csv`)."
        );
    }
    s.push('\n');
    s
}
