//! PGIRL (plane GIRL) for linear rewards: docs/method.md §4, paper section "Linear Reward Settings".

use faer::{Mat, MatRef};
use girl_mdp::Dataset;

use crate::linalg::{RANK_EPS, mat_vec, norm2, numerical_rank, right_svd, select_columns};
use crate::lp::{LpStatus, solve_standard};
use crate::preprocess::{
    DroppedFeature, FeatureSelection, PreprocessOptions, check_jacobian, check_not_zero,
    preprocess_dataset, preprocess_jacobian, rescaled_if_extreme,
};
use crate::qp::simplex_least_squares;
use crate::simplex::{SIGN_ZERO_TOL, normalize_to_simplex};
use crate::sparsest::{SearchMode, SparsestOptions, complement_rows, sparsest_member};
use crate::{Result, SolveError};

/// Which matrix's null space gives the weights (docs/method.md §4 step 4).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(rename_all = "snake_case"))]
pub enum PlaneVariant {
    /// The paper's construction: `G = DᵀD`, `X = (k−1) × k` with rows `G_j − G_k`, ω spanning
    /// `Null(X)` (equivalently `Gω ∝ 1`). When `G` is invertible this is the closed form
    /// `ω = G⁻¹1 / (1ᵀG⁻¹1)`, the minimizer of `ωᵀGω = ‖Dω‖²` under `Σω = 1` alone, i.e. GIRL
    /// without the sign constraint.
    #[default]
    GramPlane,
    /// The right singular vector of `D` (full SVD) with the smallest singular value; if
    /// `rank(D) < k − 1` the null basis of `D` goes to the selection of §4 step 5.
    MinNormDirection,
}

/// How one member of a null space of dimension `m > 1` is chosen (docs/method.md §4 step 5, §8).
#[derive(Debug, Clone, PartialEq, Default)]
pub enum NullSpaceSelection {
    /// The sparsest member (§4 step 5): minimize `(Σ√|ω_j|)²/‖ω‖₁` over the null space.
    #[default]
    Sparsest,
    /// §8 Decision: among `ω ≥ 0, Σω = 1, ω ∈ Null` maximize the expert's discounted feature
    /// expectation `μ̂ᵀω` (one LP; `mu` has one entry per original feature, e.g. from
    /// [`expert_feature_expectations`]). The null-space constraint is `Wω = 0` with `W` the
    /// orthonormal basis of the complement of the numerical null space (so "`Dω = 0` within
    /// the null-space tolerance"). If the LP is infeasible (0 is not in the convex hull of the
    /// columns), falls back to GIRL's `min ‖Dω‖²` on the simplex and flags it.
    MaxExpertValue {
        /// `μ̂`, length `q`.
        mu: Vec<f64>,
    },
}

/// Which branch of docs/method.md §4 produced the weights.
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize))]
#[cfg_attr(feature = "serde", serde(tag = "kind", rename_all = "snake_case"))]
#[non_exhaustive]
pub enum Branch {
    /// One feature survived pre-processing: `ω = [1]` (§4 step 4, `k = 1`).
    SingleFeature,
    /// `GramPlane` with a one-dimensional `Null(X)`.
    UniqueNullVector,
    /// `MinNormDirection` with `rank(D) ≥ k − 1`: the smallest right singular vector.
    MinNormDirection {
        /// Its singular value (0 when `d < k`, where it is an exact null vector).
        smallest_singular_value: f64,
    },
    /// §4 step 5: the sparsest member of a null space of dimension `m > 1`.
    SparsestMember {
        /// Enumeration or local search.
        mode: SearchMode,
        /// Number of distinct supports whose restricted null space was computed.
        supports_evaluated: usize,
        /// The best value of `f(ω) = (Σ√|ω_j|)²/‖ω‖₁` (1 for a single feature, at most
        /// `k − m + 1`).
        best_f: f64,
    },
    /// §8 `MaxExpertValue`: the LP was feasible.
    MaxExpertValue {
        /// `μ̂ᵀω` at the returned weights.
        expert_value: f64,
        /// Simplex pivots.
        lp_iterations: usize,
    },
    /// §8 `MaxExpertValue` whose LP was infeasible (0 is not in the convex hull of the
    /// columns of D): the weights are GIRL's `min_{ω∈Δ} ‖Dω‖²`.
    MaxExpertValueFallback {
        /// Phase-1 infeasibility of the LP (row-scaled).
        infeasibility: f64,
    },
}

/// Diagnostics of one PGIRL solve (docs/method.md §4 step 7).
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize))]
pub struct PgirlDiagnostics {
    /// Features kept by pre-processing (original indices, increasing); `k = kept.len()`.
    pub kept: Vec<usize>,
    /// Singular values of `D` over the kept features, non-increasing (`min(d, k)` values).
    pub singular_values_d: Vec<f64>,
    /// Singular values of `X` (`(k−1) × k`), non-increasing; empty when `k = 1`.
    pub singular_values_x: Vec<f64>,
    /// Numerical rank `#{σ > max(rows, cols)·σ_max·2.2e-16}` of the matrix whose null space was
    /// used: `X` for `GramPlane`, `D` (kept columns) for `MinNormDirection`.
    pub rank: usize,
    /// Numerical rank of `D` over the kept features.
    pub rank_d: usize,
    /// `k − rank`: the dimension of the null space (0 for `MinNormDirection` when `D` has full
    /// column rank and the smallest singular direction is used).
    pub null_space_dim: usize,
    /// `‖Dω‖₂` at the returned weights (dropped features have weight 0).
    pub residual_norm: f64,
    /// Features removed by pre-processing, with the rule.
    pub dropped: Vec<DroppedFeature>,
    /// Which branch produced the weights.
    pub branch: Branch,
    /// §4 step 6: the selected vector had entries of both signs and was clipped.
    pub projected: bool,
    /// The selected null-space member before step 6: oriented by the sign rule and scaled to
    /// `‖·‖₁ = 1`, length `q` (dropped features 0).
    pub raw: Vec<f64>,
    /// With data (`solve_with_data`): `Some(true)` when the null space has dimension `> 1` and
    /// `N < min(d, k)`, so `rank(D) ≤ N` (`≤ N − 1` with baselines, docs/method.md §3) could not
    /// reach the structural rank; `None` for Jacobian-only calls.
    pub rank_limited_by_episodes: Option<bool>,
}

/// PGIRL's output: weights on the simplex (length `q`, dropped features at 0) and diagnostics.
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize))]
pub struct PgirlResult {
    /// `ω ∈ Δ^{q−1}`.
    pub weights: Vec<f64>,
    /// How they were obtained.
    pub diagnostics: PgirlDiagnostics,
}

/// PGIRL (docs/method.md §4): feature pre-processing, the Gram-plane (or min-norm) null space with a
/// relative rank tolerance, the sparsest-member (or max-expert-value) selection when the null
/// space has dimension `> 1`, and the sign rule of step 6. Cost `O(q²d + q³)` given `D`.
///
/// ```
/// use faer::Mat;
/// use girl_solve::Pgirl;
/// // docs/method.md §9: the exact 2-D Jacobian for ω_E = (0.3, 0.7).
/// let d = Mat::from_fn(2, 2, |i, j| [[-158.0775, 67.7475], [112.6202, -48.2658]][i][j]);
/// let r = Pgirl::new().solve(&d).unwrap();
/// assert!((r.weights[0] - 0.3).abs() < 1e-4 && (r.weights[1] - 0.7).abs() < 1e-4);
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct Pgirl {
    variant: PlaneVariant,
    selection: NullSpaceSelection,
    preprocess: PreprocessOptions,
    sparsest: SparsestOptions,
    rank_eps: f64,
    sign_zero_tol: f64,
    lp_feasibility_tol: f64,
}

impl Default for Pgirl {
    fn default() -> Self {
        Self::new()
    }
}

impl Pgirl {
    /// The spec's defaults: `GramPlane`, `Sparsest`, the tolerances of §4.
    pub fn new() -> Self {
        Self {
            variant: PlaneVariant::GramPlane,
            selection: NullSpaceSelection::Sparsest,
            preprocess: PreprocessOptions::default(),
            sparsest: SparsestOptions::default(),
            rank_eps: RANK_EPS,
            sign_zero_tol: SIGN_ZERO_TOL,
            lp_feasibility_tol: 1e-9,
        }
    }

    /// Selects the null-space construction (§4 step 4).
    pub fn variant(mut self, variant: PlaneVariant) -> Self {
        self.variant = variant;
        self
    }

    /// Selects the rule for null spaces of dimension `> 1` (§4 step 5, §8).
    pub fn selection(mut self, selection: NullSpaceSelection) -> Self {
        self.selection = selection;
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

    /// Sparsest-member search parameters (§4 step 5).
    pub fn sparsest_options(mut self, options: SparsestOptions) -> Self {
        self.sparsest = options;
        self
    }

    /// The `eps` of the relative rank tolerance `max(rows, cols)·σ_max·eps`. Default `2.2e-16`.
    pub fn rank_eps(mut self, eps: f64) -> Self {
        self.rank_eps = eps;
        self
    }

    /// §4 step 6 zero threshold, relative to `‖ω‖₁`. Default `1e-12`.
    pub fn sign_zero_tol(mut self, tol: f64) -> Self {
        self.sign_zero_tol = tol;
        self
    }

    /// Phase-1 threshold above which the `MaxExpertValue` LP is infeasible. Default `1e-9`.
    pub fn lp_feasibility_tol(mut self, tol: f64) -> Self {
        self.lp_feasibility_tol = tol;
        self
    }

    fn check(&self) -> Result<()> {
        self.preprocess.check()?;
        self.sparsest.check()?;
        for (name, v) in [
            ("rank_eps", self.rank_eps),
            ("sign_zero_tol", self.sign_zero_tol),
            ("lp_feasibility_tol", self.lp_feasibility_tol),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(SolveError::InvalidParameter(
                    girl_mdp::InvalidParameter::new(name, v, "must be finite and >= 0"),
                ));
            }
        }
        Ok(())
    }

    /// PGIRL on a Jacobian alone (`d × q`), with the pre-processing of §4 step 2b.
    pub fn solve(&self, d: &Mat<f64>) -> Result<PgirlResult> {
        self.check()?;
        check_jacobian(d.as_ref())?;
        check_not_zero(d.as_ref())?;
        let selection = preprocess_jacobian(d.as_ref(), &self.preprocess)?;
        self.solve_selected(d.as_ref(), selection, None)
    }

    /// PGIRL with the per-step features of the dataset the Jacobian was estimated from: the
    /// pre-processing of §4 step 2a (zero, constant and linearly dependent features in the
    /// data), and `rank_limited_by_episodes` in the diagnostics.
    pub fn solve_with_data(&self, d: &Mat<f64>, data: &Dataset) -> Result<PgirlResult> {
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
        self.solve_selected(d.as_ref(), selection, Some(data.n_episodes()))
    }

    /// PGIRL with a feature selection computed beforehand (e.g. [`preprocess_dataset`] once
    /// per dataset, reused across estimators and prefixes of the same episodes). `n_episodes`
    /// enables `rank_limited_by_episodes`.
    pub fn solve_with_selection(
        &self,
        d: &Mat<f64>,
        selection: &FeatureSelection,
        n_episodes: Option<usize>,
    ) -> Result<PgirlResult> {
        self.check()?;
        check_jacobian(d.as_ref())?;
        selection.check_against(d.ncols())?;
        self.solve_selected(d.as_ref(), selection.clone(), n_episodes)
    }

    fn solve_selected(
        &self,
        d: MatRef<'_, f64>,
        selection: FeatureSelection,
        n_episodes: Option<usize>,
    ) -> Result<PgirlResult> {
        check_not_zero(d)?;
        let rescaled = rescaled_if_extreme(d);
        let d = rescaled.as_ref().map_or(d, |m| m.as_ref());
        let q = d.ncols();
        if let NullSpaceSelection::MaxExpertValue { mu } = &self.selection {
            if mu.len() != q {
                return Err(SolveError::FeatureCountMismatch {
                    what: "mu (MaxExpertValue)",
                    expected: q,
                    found: mu.len(),
                });
            }
            if mu.iter().any(|v| !v.is_finite()) {
                return Err(SolveError::NonFinite { what: "mu" });
            }
        }
        let kept = selection.kept.clone();
        let k = kept.len();
        let dk = select_columns(d, &kept);
        let svd_d = right_svd(dk.as_ref())?;
        let rank_d = numerical_rank(&svd_d.s, dk.nrows(), k, self.rank_eps);

        // X = rows G_j − G_k, j < k.
        let (singular_values_x, svd_x, rank_x) = if k > 1 {
            let g = dk.transpose() * &dk;
            let x = Mat::from_fn(k - 1, k, |i, j| g[(i, j)] - g[(k - 1, j)]);
            let svd_x = right_svd(x.as_ref())?;
            let rank_x = numerical_rank(&svd_x.s, k - 1, k, self.rank_eps);
            (svd_x.s.clone(), Some(svd_x), rank_x)
        } else {
            (Vec::new(), None, 0)
        };

        let (raw_k, branch, rank, null_space_dim): (Vec<f64>, Branch, usize, usize) = if k == 1 {
            (vec![1.0], Branch::SingleFeature, rank_d, 1 - rank_d.min(1))
        } else {
            let (v, rank) = match self.variant {
                PlaneVariant::GramPlane => (&svd_x.as_ref().expect("k > 1").v, rank_x),
                PlaneVariant::MinNormDirection => (&svd_d.v, rank_d),
            };
            let m = k - rank;
            if m <= 1 {
                let last: Vec<f64> = (0..k).map(|i| v[(i, k - 1)]).collect();
                let branch = match self.variant {
                    PlaneVariant::GramPlane => Branch::UniqueNullVector,
                    PlaneVariant::MinNormDirection => Branch::MinNormDirection {
                        smallest_singular_value: if dk.nrows() >= k { svd_d.s[k - 1] } else { 0.0 },
                    },
                };
                (last, branch, rank, m)
            } else {
                let w = complement_rows(v.as_ref(), rank);
                let (raw, branch) = self.select(dk.as_ref(), w.as_ref(), &kept)?;
                (raw, branch, rank, m)
            }
        };

        let normalized =
            normalize_to_simplex(&raw_k, self.sign_zero_tol).ok_or(SolveError::NoValidSupport)?;
        let mut weights = vec![0.0; q];
        let mut raw = vec![0.0; q];
        for (a, &j) in kept.iter().enumerate() {
            weights[j] = normalized.weights[a];
            raw[j] = normalized.raw[a];
        }
        let residual_norm = norm2(&mat_vec(d, &weights));
        let rank_limited_by_episodes =
            n_episodes.map(|n| null_space_dim > 1 && n < dk.nrows().min(k));
        Ok(PgirlResult {
            weights,
            diagnostics: PgirlDiagnostics {
                kept,
                singular_values_d: svd_d.s,
                singular_values_x,
                rank,
                rank_d,
                null_space_dim,
                residual_norm,
                dropped: selection.dropped,
                branch,
                projected: normalized.projected,
                raw,
                rank_limited_by_episodes,
            },
        })
    }

    /// §4 step 5 / §8 on the kept features; `w` is the orthonormal complement basis (`r × k`).
    fn select(
        &self,
        dk: MatRef<'_, f64>,
        w: MatRef<'_, f64>,
        kept: &[usize],
    ) -> Result<(Vec<f64>, Branch)> {
        match &self.selection {
            NullSpaceSelection::Sparsest => {
                let out = sparsest_member(w, &self.sparsest)?;
                Ok((
                    out.omega,
                    Branch::SparsestMember {
                        mode: out.mode,
                        supports_evaluated: out.supports_evaluated,
                        best_f: out.best_f,
                    },
                ))
            }
            NullSpaceSelection::MaxExpertValue { mu } => {
                let k = kept.len();
                let mu_k: Vec<f64> = kept.iter().map(|&j| mu[j]).collect();
                let mut a: Vec<Vec<f64>> = (0..w.nrows())
                    .map(|i| (0..k).map(|j| w[(i, j)]).collect())
                    .collect();
                a.push(vec![1.0; k]);
                let mut b = vec![0.0; w.nrows()];
                b.push(1.0);
                let c: Vec<f64> = mu_k.iter().map(|v| -v).collect();
                let lp = solve_standard(&a, &b, &c, self.lp_feasibility_tol);
                if lp.status == LpStatus::Optimal {
                    // c = −μ, and Σx = 1 up to rounding.
                    let expert_value = -lp.objective / lp.x.iter().sum::<f64>();
                    Ok((
                        lp.x,
                        Branch::MaxExpertValue {
                            expert_value,
                            lp_iterations: lp.iterations,
                        },
                    ))
                } else {
                    let qp = simplex_least_squares(dk, 1e-12, 1000 + 20 * k)?;
                    Ok((
                        qp.w,
                        Branch::MaxExpertValueFallback {
                            infeasibility: lp.infeasibility,
                        },
                    ))
                }
            }
        }
    }
}

/// The expert's discounted feature expectation `μ̂ = (1/N) Σ_i Σ_t γᵗ φ(s_t, a_t)` (docs/method.md §8,
/// the objective of `MaxExpertValue`), length `q`.
pub fn expert_feature_expectations(data: &Dataset, gamma: f64) -> Result<Vec<f64>> {
    girl_mdp::Discount::new(gamma)?;
    let q = data.feature_dim();
    let mut mu = vec![0.0; q];
    for ep in data.episodes() {
        let mut disc = 1.0;
        for t in 0..ep.len() {
            for (m, f) in mu.iter_mut().zip(ep.features(t)) {
                *m += disc * f;
            }
            disc *= gamma;
        }
    }
    let n = data.n_episodes() as f64;
    mu.iter_mut().for_each(|m| *m /= n);
    Ok(mu)
}
