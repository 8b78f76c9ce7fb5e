//! Linear GIRL on a cached Jacobian (docs/method.md §5, "Linear fast mode"; paper eq. (1)).

use faer::{Mat, MatRef};
use girl_mdp::Dataset;

use crate::linalg::{mat_vec, select_columns};
use crate::lp::{LpStatus, solve_standard};
use crate::preprocess::{
    DroppedFeature, FeatureSelection, PreprocessOptions, check_jacobian, check_not_zero,
    preprocess_dataset, preprocess_jacobian,
};
use crate::qp::simplex_least_squares;
use crate::{Result, SolveError};

/// The norm `x` of the GIRL objective `(1/y)‖Dω‖_x^y` (docs/method.md §5).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(rename_all = "snake_case"))]
pub enum GirlNorm {
    /// `x = 1`: an LP, `min Σ t_p s.t. −t ≤ Dω ≤ t`, `ω ∈ Δ`.
    L1,
    /// `x = 2` (default): the convex QP `min ‖Dω‖²` on the simplex.
    #[default]
    L2,
    /// `x = ∞`: an LP, `min t s.t. −t ≤ Dω ≤ t`, `ω ∈ Δ`.
    Inf,
}

impl GirlNorm {
    /// `‖v‖_x`.
    pub fn norm(self, v: &[f64]) -> f64 {
        match self {
            GirlNorm::L1 => v.iter().map(|x| x.abs()).sum(),
            GirlNorm::L2 => crate::linalg::norm2(v),
            GirlNorm::Inf => v.iter().fold(0.0f64, |m, x| m.max(x.abs())),
        }
    }
}

/// How the solve ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[non_exhaustive]
pub enum GirlTermination {
    /// Optimal, and the minimizer is unique on its face: the exact unregularized face solution
    /// (QP), or an optimal vertex (LP).
    Optimal,
    /// Optimal, but the minimizer is not unique (`G` singular on the optimal face: duplicated
    /// features, `q > d`): the minimizer of `‖ω‖₂ `, from the problem regularized with
    /// `G + δI` (docs/method.md §5).
    OptimalMinNorm,
    /// The active-set or simplex iteration cap was reached; the last feasible iterate is
    /// returned.
    IterationLimit,
}

/// Diagnostics of a linear GIRL solve.
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize))]
pub struct GirlDiagnostics {
    /// Features kept by pre-processing (original indices, increasing).
    pub kept: Vec<usize>,
    /// Features removed by pre-processing, with the rule (docs/method.md §4 step 2).
    pub dropped: Vec<DroppedFeature>,
    /// Active-set iterations (QP) or simplex pivots (LP).
    pub iterations: usize,
    /// How the solve ended.
    pub termination: GirlTermination,
    /// The regularization `δ = 1e-12·tr(G)/k` of the QP's first stage (0 for the LPs). It
    /// biases the result only when `termination == OptimalMinNorm`.
    pub delta: f64,
    /// `‖Dω‖_x` at the returned weights.
    pub gradient_norm: f64,
    /// The weights are those of the regularized problem `G + δI` (the unregularized polish on
    /// the optimal face was rejected); otherwise they are the exact face solution.
    pub regularized: bool,
}

/// Linear GIRL's output.
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize))]
pub struct GirlResult {
    /// `ω ∈ Δ^{q−1}`, dropped features at 0.
    pub weights: Vec<f64>,
    /// `(1/y)‖Dω‖_x^y` at `weights`.
    pub objective: f64,
    /// How it was obtained.
    pub diagnostics: GirlDiagnostics,
}

/// Linear GIRL (docs/method.md §5): `ω^A = argmin_{ω∈Δ} (1/y)‖Dω‖_x^y`, on a cached `D` after the
/// pre-processing of §4 step 2. `y` does not change the minimizer.
///
/// - `x = 2`: exact primal active-set method on the `k × k` problem (each face a least-squares
///   problem on `D` by SVD), then a polish without regularization; the minimizer of least
///   `‖ω‖₂` when it is not unique (regularized with `δ = 1e-12·tr(G)/k`, reported).
/// - `x ∈ {1, ∞}`: the LPs of §5 by a dense two-phase simplex method with Bland's rule; when
///   the optimum is not unique an optimal vertex is returned.
///
/// When the closed form `ω = G⁻¹1/(1ᵀG⁻¹1)` of PGIRL is non-negative, GIRL (`x = 2`) agrees
/// with it.
#[derive(Debug, Clone, PartialEq)]
pub struct Girl {
    norm: GirlNorm,
    exponent: f64,
    preprocess: PreprocessOptions,
    delta_rel: f64,
    max_iterations: usize,
}

impl Default for Girl {
    fn default() -> Self {
        Self::new()
    }
}

impl Girl {
    /// Defaults: `x = y = 2`, `δ = 1e-12·tr(G)/k`, the pre-processing tolerances of §4.
    pub fn new() -> Self {
        Self {
            norm: GirlNorm::L2,
            exponent: 2.0,
            preprocess: PreprocessOptions::default(),
            delta_rel: 1e-12,
            max_iterations: 10_000,
        }
    }

    /// The norm `x`.
    pub fn norm(mut self, norm: GirlNorm) -> Self {
        self.norm = norm;
        self
    }

    /// The exponent `y ≥ 1` of the reported objective (default 2).
    pub fn exponent(mut self, y: f64) -> Self {
        self.exponent = y;
        self
    }

    /// Pre-processing tolerances (§4 step 2).
    pub fn preprocess_options(mut self, options: PreprocessOptions) -> Self {
        self.preprocess = options;
        self
    }

    /// The pre-processing tolerances in use.
    pub(crate) fn preprocess(&self) -> &PreprocessOptions {
        &self.preprocess
    }

    /// The relative regularization of the QP, `δ = delta_rel·tr(G)/k`. Default `1e-12`.
    pub fn delta_rel(mut self, delta_rel: f64) -> Self {
        self.delta_rel = delta_rel;
        self
    }

    /// Iteration cap of the active-set method. Default 10 000. (The LPs use the simplex
    /// method's own cap, `50·(rows + columns) + 1000` pivots.)
    pub fn max_iterations(mut self, n: usize) -> Self {
        self.max_iterations = n;
        self
    }

    fn check(&self) -> Result<()> {
        self.preprocess.check()?;
        if !(self.exponent.is_finite() && self.exponent >= 1.0) {
            return Err(SolveError::InvalidParameter(
                girl_mdp::InvalidParameter::without_value(
                    "exponent",
                    format!("must be >= 1, got {}", self.exponent),
                ),
            ));
        }
        if !(self.delta_rel.is_finite() && self.delta_rel > 0.0) {
            return Err(SolveError::InvalidParameter(
                girl_mdp::InvalidParameter::without_value(
                    "delta_rel",
                    format!("must be finite and > 0, got {}", self.delta_rel),
                ),
            ));
        }
        if self.max_iterations == 0 {
            return Err(SolveError::InvalidParameter(
                girl_mdp::InvalidParameter::without_value("max_iterations", "must be at least 1"),
            ));
        }
        Ok(())
    }

    /// The objective `(1/y)‖Dω‖_x^y` for this configuration.
    pub fn objective(&self, d: &Mat<f64>, weights: &[f64]) -> f64 {
        self.norm
            .norm(&mat_vec(d.as_ref(), weights))
            .powf(self.exponent)
            / self.exponent
    }

    /// GIRL on a Jacobian alone, with the pre-processing of §4 step 2b.
    pub fn solve(&self, d: &Mat<f64>) -> Result<GirlResult> {
        self.check()?;
        check_jacobian(d.as_ref())?;
        check_not_zero(d.as_ref())?;
        let selection = preprocess_jacobian(d.as_ref(), &self.preprocess)?;
        self.solve_selected(d, selection)
    }

    /// GIRL with the per-step features of the dataset the Jacobian came from (§4 step 2a).
    pub fn solve_with_data(&self, d: &Mat<f64>, data: &Dataset) -> Result<GirlResult> {
        self.check()?;
        check_jacobian(d.as_ref())?;
        if data.feature_dim() != d.ncols() {
            return Err(SolveError::FeatureCountMismatch {
                what: "dataset",
                expected: d.ncols(),
                found: data.feature_dim(),
            });
        }
        let selection = preprocess_dataset(data, &self.preprocess)?;
        self.solve_selected(d, selection)
    }

    /// GIRL with a feature selection computed beforehand (e.g. [`preprocess_dataset`] once per
    /// dataset).
    ///
    /// [`preprocess_dataset`]: crate::preprocess_dataset
    pub fn solve_with_selection(
        &self,
        d: &Mat<f64>,
        selection: &FeatureSelection,
    ) -> Result<GirlResult> {
        self.check()?;
        check_jacobian(d.as_ref())?;
        selection.check_against(d.ncols())?;
        self.solve_selected(d, selection.clone())
    }

    fn solve_selected(&self, d: &Mat<f64>, selection: FeatureSelection) -> Result<GirlResult> {
        check_not_zero(d.as_ref())?;
        let q = d.ncols();
        let kept = selection.kept.clone();
        let dk = select_columns(d.as_ref(), &kept);
        let (wk, iterations, termination, delta, regularized) = match self.norm {
            GirlNorm::L2 => {
                let out = simplex_least_squares(dk.as_ref(), self.delta_rel, self.max_iterations)?;
                let termination = if !out.converged {
                    GirlTermination::IterationLimit
                } else if out.unique {
                    GirlTermination::Optimal
                } else {
                    GirlTermination::OptimalMinNorm
                };
                (out.w, out.iterations, termination, out.delta, !out.polished)
            }
            GirlNorm::L1 | GirlNorm::Inf => {
                let (w, it, term) = lp_girl(dk.as_ref(), self.norm);
                (w, it, term, 0.0, false)
            }
        };
        let mut weights = vec![0.0; q];
        for (a, &j) in kept.iter().enumerate() {
            weights[j] = wk[a];
        }
        let gradient_norm = self.norm.norm(&mat_vec(d.as_ref(), &weights));
        Ok(GirlResult {
            objective: gradient_norm.powf(self.exponent) / self.exponent,
            weights,
            diagnostics: GirlDiagnostics {
                kept,
                dropped: selection.dropped,
                iterations,
                termination,
                delta,
                gradient_norm,
                regularized,
            },
        })
    }
}

/// The LPs of docs/method.md §5 on `D` scaled to unit max-entry. Variables
/// `[ω (k), t (d or 1), s⁺ (d), s⁻ (d)]`, rows `Dω − t + s⁺ = 0`, `−Dω − t + s⁻ = 0`,
/// `1ᵀω = 1`.
fn lp_girl(d: MatRef<'_, f64>, norm: GirlNorm) -> (Vec<f64>, usize, GirlTermination) {
    let (rows, k) = (d.nrows(), d.ncols());
    let scale = (0..k)
        .flat_map(|j| (0..rows).map(move |i| (i, j)))
        .fold(0.0f64, |m, (i, j)| m.max(d[(i, j)].abs()));
    let scale = if scale > 0.0 { scale } else { 1.0 };
    let nt = if norm == GirlNorm::L1 { rows } else { 1 };
    let n = k + nt + 2 * rows;
    let mut a = vec![vec![0.0; n]; 2 * rows + 1];
    for p in 0..rows {
        for j in 0..k {
            a[p][j] = d[(p, j)] / scale;
            a[rows + p][j] = -d[(p, j)] / scale;
        }
        let t = if norm == GirlNorm::L1 { k + p } else { k };
        a[p][t] = -1.0;
        a[rows + p][t] = -1.0;
        a[p][k + nt + p] = 1.0;
        a[rows + p][k + nt + rows + p] = 1.0;
    }
    for j in 0..k {
        a[2 * rows][j] = 1.0;
    }
    let mut b = vec![0.0; 2 * rows + 1];
    b[2 * rows] = 1.0;
    let mut c = vec![0.0; n];
    for t in 0..nt {
        c[k + t] = 1.0;
    }
    let sol = solve_standard(&a, &b, &c, 1e-9);
    let termination = match sol.status {
        LpStatus::Optimal => GirlTermination::Optimal,
        _ => GirlTermination::IterationLimit,
    };
    if sol.status != LpStatus::Optimal {
        return (vec![1.0 / k as f64; k], sol.iterations, termination);
    }
    let mut w: Vec<f64> = sol.x[..k].to_vec();
    let s: f64 = w.iter().sum();
    w.iter_mut().for_each(|v| *v /= s);
    (w, sol.iterations, termination)
}
