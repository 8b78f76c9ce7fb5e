//! Fig. 1 (docs/method.md §7.1): the 2-D LQR in objective space, with the eNAC-PGIRL planes.
//!
//! The exact finite-horizon Pareto frontier `J^T(K*(ω))` for equally spaced `ω₁ ∈ [0, 1]`
//! (expert noise included), the expert's point `J^T(θ_E)` for `ω_E = (0.3, 0.7)`, and for
//! `N ∈ {10, 100, 1000}` (prefixes of one 1000-episode dataset) the line
//! `{J : ω̂ᵀ(J − J^T(θ_E)) = 0}` with PGIRL's normal `ω̂` from the eNAC Jacobian. The main panel is
//! zoomed to ±2 % around the expert; the whole frontier is an inset.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use girl_envs::{Horizon, Lqr};
use girl_gradient::{Estimator, jacobian};
use girl_solve::Pgirl;
use serde::{Deserialize, Serialize};

use crate::plot::{PALETTE, XyLine, XyPlot, write_xy_plot};
use crate::protocol::{Outputs, Protocol};
use crate::stats::{csv_num, linf};
use crate::vocabulary::cell_seed;
use crate::vocabulary::{check_episodes, estimator_name};
use crate::{ExperimentError, Result};

/// Experiment tag of Fig. 1 in cell seeds.
pub const SEED_TAG: u64 = 0xF1;

/// Fig. 1 as a [`Protocol`]: one cell.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Fig1;

/// The key of the single Fig. 1 cell (one 1000-episode dataset).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct Fig1Key;

impl Protocol for Fig1 {
    const NAME: &'static str = "fig1";
    type Config = Fig1Config;
    type Key = Fig1Key;
    type Cell = Fig1Cell;

    fn config(_seed: u64, quick: bool) -> Fig1Config {
        if quick {
            Fig1Config::quick()
        } else {
            Fig1Config::full()
        }
    }

    fn validate(config: &Fig1Config) -> Result<()> {
        config.validate()
    }

    fn cells(_config: &Fig1Config) -> Vec<Fig1Key> {
        vec![Fig1Key]
    }

    fn run_cell(config: &Fig1Config, master: u64, _key: &Fig1Key) -> Result<Fig1Cell> {
        run_cell(config, master)
    }

    fn write_outputs(
        config: &Fig1Config,
        cells: &[(&Fig1Key, &Fig1Cell)],
        out: &Path,
    ) -> Result<Outputs> {
        let [(_, cell)] = cells else {
            return Err(ExperimentError::Config(format!(
                "fig1 has one cell, got {}",
                cells.len()
            )));
        };
        let (planes, frontier) = to_csv(config, cell);
        let mut outputs = Outputs::default();
        outputs.write(out, "fig1.csv", &planes)?;
        outputs.write(out, "fig1_frontier.csv", &frontier)?;
        outputs.files.extend(plot(config, cell, out)?);
        outputs.section = report_section(config, cell);
        Ok(outputs)
    }
}

/// The configuration of Fig. 1.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Fig1Config {
    /// The expert's weights `ω_E` (two entries).
    pub weights: Vec<f64>,
    /// Episode counts, increasing (prefixes of one dataset of the largest).
    pub episodes: Vec<usize>,
    /// Frontier points (equally spaced `ω₁ ∈ [0, 1]`).
    pub frontier_points: usize,
    /// Half-width of the main panel relative to the expert's values (0.02: ±2 %).
    pub zoom: f64,
    /// The estimator of the Jacobian.
    #[serde(with = "estimator_name")]
    pub estimator: Estimator,
    /// Standard deviation of the expert's Gaussian.
    pub expert_std: f64,
}

impl Fig1Config {
    /// The paper's figure: `ω_E = (0.3, 0.7)`, N ∈ {10, 100, 1000}, 2001 frontier points, ±2 %,
    /// eNAC.
    pub fn full() -> Self {
        Self {
            weights: vec![0.3, 0.7],
            episodes: vec![10, 100, 1000],
            frontier_points: 2001,
            zoom: 0.02,
            estimator: Estimator::Enac,
            expert_std: 1.0,
        }
    }

    /// The same figure (it takes milliseconds).
    pub fn quick() -> Self {
        Self::full()
    }

    /// Checks the configuration.
    pub fn validate(&self) -> Result<()> {
        check_episodes("fig1", &self.episodes, 2)?;
        if self.weights.len() != 2
            || self.frontier_points < 2
            || !(self.zoom > 0.0)
            || !(self.expert_std > 0.0)
        {
            return Err(ExperimentError::Config(
                "fig1: needs two weights, at least 2 frontier points, a positive zoom and expert \
                 standard deviation"
                    .into(),
            ));
        }
        Ok(())
    }
}

/// One eNAC-PGIRL plane.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Fig1Plane {
    /// Episodes (a prefix of the dataset).
    pub episodes: usize,
    /// PGIRL's `ω̂`, the plane's normal.
    pub weights: Option<Vec<f64>>,
    /// `‖ω̂ − ω_E‖_∞`.
    pub error: Option<f64>,
    /// Why it failed.
    pub failure: Option<String>,
}

/// The output of the Fig. 1 cell.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Fig1Cell {
    /// `J^T(θ_E)`.
    pub expert_value: Vec<f64>,
    /// `[ω₁, J₁, J₂]` along the frontier.
    pub frontier: Vec<[f64; 3]>,
    /// One plane per episode count.
    pub planes: Vec<Fig1Plane>,
}

/// Computes the frontier, simulates one dataset and runs eNAC-PGIRL on its prefixes.
pub fn run_cell(cfg: &Fig1Config, master: u64) -> Result<Fig1Cell> {
    let lqr = Lqr::paper(2)?;
    let horizon = Horizon::Finite(lqr.horizon());
    let expert = lqr.expert_policy(&cfg.weights, cfg.expert_std)?;
    let expert_value = lqr.exact_values(&expert, horizon)?;
    let frontier = (0..cfg.frontier_points)
        .map(|i| {
            let w1 = i as f64 / (cfg.frontier_points - 1) as f64;
            let policy = lqr.expert_policy(&[w1, 1.0 - w1], cfg.expert_std)?;
            let j = lqr.exact_values(&policy, horizon)?;
            Ok([w1, j[0], j[1]])
        })
        .collect::<Result<Vec<_>>>()?;
    let n_max = *cfg
        .episodes
        .last()
        .ok_or_else(|| ExperimentError::Config("fig1: no episode counts".into()))?;
    let data = lqr.simulate(&expert, n_max, cell_seed(master, &[SEED_TAG]))?;
    let mut planes = Vec::new();
    for &n in &cfg.episodes {
        let prefix = data.prefix(n)?;
        let result = jacobian(cfg.estimator, &prefix, &expert, lqr.gamma())
            .map_err(|e| e.to_string())
            .and_then(|d| {
                Pgirl::new()
                    .solve_with_data(&d, &prefix)
                    .map_err(|e| e.to_string())
            });
        planes.push(match result {
            Ok(r) => Fig1Plane {
                episodes: n,
                error: Some(linf(&r.weights, &cfg.weights)),
                weights: Some(r.weights),
                failure: None,
            },
            Err(f) => Fig1Plane {
                episodes: n,
                weights: None,
                error: None,
                failure: Some(f),
            },
        });
    }
    Ok(Fig1Cell {
        expert_value,
        frontier,
        planes,
    })
}

/// Angle in degrees between two plane normals.
pub fn normal_angle_deg(a: &[f64], b: &[f64]) -> f64 {
    let dot: f64 = a.iter().zip(b).map(|(x, y)| x * y).sum();
    let na = a.iter().map(|x| x * x).sum::<f64>().sqrt();
    let nb = b.iter().map(|x| x * x).sum::<f64>().sqrt();
    (dot / (na * nb)).clamp(-1.0, 1.0).acos().to_degrees()
}

/// `fig1.csv` (the planes) and `fig1_frontier.csv` (the frontier).
pub fn to_csv(cfg: &Fig1Config, cell: &Fig1Cell) -> (String, String) {
    let mut planes = String::from(
        "episodes,omega1_hat,omega2_hat,linf_error,angle_to_true_normal_deg,omega1_true,omega2_true,expert_j1,expert_j2\n",
    );
    for p in &cell.planes {
        let w = p.weights.as_deref();
        let _ = writeln!(
            planes,
            "{},{},{},{},{},{},{},{},{}",
            p.episodes,
            csv_num(w.map(|w| w[0])),
            csv_num(w.map(|w| w[1])),
            csv_num(p.error),
            csv_num(w.map(|w| normal_angle_deg(w, &cfg.weights))),
            csv_num(Some(cfg.weights[0])),
            csv_num(Some(cfg.weights[1])),
            csv_num(Some(cell.expert_value[0])),
            csv_num(Some(cell.expert_value[1])),
        );
    }
    let mut frontier = String::from("omega1,j1,j2\n");
    for f in &cell.frontier {
        let _ = writeln!(
            frontier,
            "{},{},{}",
            csv_num(Some(f[0])),
            csv_num(Some(f[1])),
            csv_num(Some(f[2]))
        );
    }
    (planes, frontier)
}

/// The line through `center` with normal `normal`, long enough to cross a box of size `span`.
fn plane_line(center: &[f64], normal: &[f64], span: f64) -> Vec<(f64, f64)> {
    let dir = (normal[1], -normal[0]);
    let len = (dir.0 * dir.0 + dir.1 * dir.1)
        .sqrt()
        .max(f64::MIN_POSITIVE);
    let t = 4.0 * span / len;
    vec![
        (center[0] - t * dir.0, center[1] - t * dir.1),
        (center[0] + t * dir.0, center[1] + t * dir.1),
    ]
}

/// Writes `fig1.svg` and `fig1.png` into `out`.
pub fn plot(cfg: &Fig1Config, cell: &Fig1Cell, out: &Path) -> Result<Vec<PathBuf>> {
    let e = &cell.expert_value;
    let (hx, hy) = (cfg.zoom * e[0].abs(), cfg.zoom * e[1].abs());
    let x_range = (e[0] - hx, e[0] + hx);
    let y_range = (e[1] - hy, e[1] + hy);
    let span = hx.max(hy);
    let frontier: Vec<(f64, f64)> = cell.frontier.iter().map(|f| (f[1], f[2])).collect();
    let mut lines = vec![XyLine {
        label: "Pareto frontier J(K*(ω)), 50 steps".into(),
        color: PALETTE[5],
        dashed: false,
        width: 3,
        points: frontier.clone(),
    }];
    lines.push(XyLine {
        label: format!(
            "true plane, expert weights ({:.2}, {:.2})",
            cfg.weights[0], cfg.weights[1]
        ),
        color: PALETTE[7],
        dashed: true,
        width: 2,
        points: plane_line(e, &cfg.weights, span),
    });
    let colors = [PALETTE[0], PALETTE[2], PALETTE[3], PALETTE[4], PALETTE[1]];
    for (i, p) in cell.planes.iter().enumerate() {
        if let Some(w) = &p.weights {
            lines.push(XyLine {
                label: format!(
                    "N = {}: PGIRL normal ({:.4}, {:.4})",
                    p.episodes, w[0], w[1]
                ),
                color: colors[i % colors.len()],
                dashed: false,
                width: 2,
                points: plane_line(e, w, span),
            });
        }
    }
    let (fx0, fx1) = min_max(frontier.iter().map(|p| p.0));
    let (fy0, fy1) = min_max(frontier.iter().map(|p| p.1));
    let pad = |lo: f64, hi: f64| {
        let m = 0.05 * (hi - lo).max(1e-9);
        (lo - m, hi + m)
    };
    let inset = XyPlot {
        caption: String::new(),
        x_label: String::new(),
        y_label: String::new(),
        x_range: pad(fx0, fx1),
        y_range: pad(fy0, fy1),
        lines: vec![XyLine {
            label: String::new(),
            color: PALETTE[5],
            dashed: false,
            width: 2,
            points: frontier,
        }],
        markers: vec![(String::new(), PALETTE[0], (e[0], e[1]))],
        inset: None,
    };
    let plot = XyPlot {
        caption: format!(
            "Fig. 1: 2-D LQR, eNAC-PGIRL planes (zoom ±{:.0}% around the expert)",
            100.0 * cfg.zoom
        ),
        x_label: "J₁ (objective 1)".into(),
        y_label: "J₂ (objective 2)".into(),
        x_range,
        y_range,
        lines,
        markers: vec![("expert J(θ), 50 steps".into(), PALETTE[0], (e[0], e[1]))],
        inset: Some(Box::new(inset)),
    };
    write_xy_plot(&out.join("fig1"), &plot, (900, 720))
}

fn min_max(values: impl Iterator<Item = f64>) -> (f64, f64) {
    values.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
        (lo.min(v), hi.max(v))
    })
}

/// The report section.
pub fn report_section(cfg: &Fig1Config, cell: &Fig1Cell) -> String {
    let mut s =
        String::from("## Fig. 1: eNAC-PGIRL planes in the 2-D LQR (docs/method.md §7.1)\n\n");
    let _ = writeln!(
        s,
        "ω_E = ({}, {}) (our choice; the paper does not state it), expert value J^T(θ_E) = \
         ({:.4}, {:.4}); {} frontier points; one dataset, prefixes of {} episodes. Figure \
         `fig1.svg/png` (main panel ±{:.0} % around the expert, the whole frontier as an inset), \
         numbers `fig1.csv` and `fig1_frontier.csv`.\n",
        cfg.weights[0],
        cfg.weights[1],
        cell.expert_value[0],
        cell.expert_value[1],
        cell.frontier.len(),
        cfg.episodes
            .iter()
            .map(|n| n.to_string())
            .collect::<Vec<_>>()
            .join("/"),
        100.0 * cfg.zoom
    );
    s.push_str("| N | ω̂ | ‖ω̂ − ω_E‖_∞ | angle to the true normal |\n|---|---|---|---|\n");
    for p in &cell.planes {
        match (&p.weights, p.error) {
            (Some(w), Some(err)) => {
                let _ = writeln!(
                    s,
                    "| {} | ({:.4}, {:.4}) | {err:.4} | {:.3}° |",
                    p.episodes,
                    w[0],
                    w[1],
                    normal_angle_deg(w, &cfg.weights)
                );
            }
            _ => {
                let _ = writeln!(
                    s,
                    "| {} | failed: {} | | |",
                    p.episodes,
                    p.failure.as_deref().unwrap_or("?")
                );
            }
        }
    }
    let errs: Vec<f64> = cell.planes.iter().filter_map(|p| p.error).collect();
    let improving = errs.len() == cell.planes.len() && errs.windows(2).all(|w| w[1] < w[0]);
    let last = cell.planes.last();
    let _ = writeln!(
        s,
        "\n*Paper: the plane improves as N grows and is almost tangent to the frontier with 1,000 \
         trajectories.* Ours: the error {} ({}){}.\n",
        if improving {
            "falls at every step"
        } else {
            "does **not** fall at every step"
        },
        errs.iter()
            .map(|e| format!("{e:.4}"))
            .collect::<Vec<_>>()
            .join(" → "),
        match last.and_then(|p| p.weights.as_ref().map(|w| (p.episodes, w))) {
            Some((n, w)) => format!(
                "; at N = {n} the plane's normal is {:.3}° from the true one",
                normal_angle_deg(w, &cfg.weights)
            ),
            None => String::new(),
        }
    );
    s
}
