//! Feature pre-processing, docs/method.md §4 step 2 (shared by PGIRL and linear GIRL).
//!
//! The paper ("Handling Degeneracy") eliminates linearly dependent features, features never
//! active under the policy and constant features. It acts on **features**, never on `rank(D)`
//! (§4 step 2c, a Decision: the original code pruned whenever `rank(D) < q`, which at an exactly
//! optimal expert threw away a valid column). A remaining rank deficiency is handled by the null
//! space construction of §4 steps 4–5.

use faer::MatRef;
use girl_mdp::Dataset;

use crate::linalg::{check_finite, norm2};
use crate::{Result, SolveError};

/// Why a reward feature was removed before solving. Dropped features get weight 0.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize))]
#[cfg_attr(feature = "serde", serde(tag = "rule", rename_all = "snake_case"))]
#[non_exhaustive]
pub enum DropReason {
    /// §4 step 2a: the per-step feature column is identically 0 in the data.
    ZeroInData,
    /// §4 step 2a: the feature is constant over all steps (max |φ_r − φ_r(first step)| ≤
    /// `constant_tol`·max |φ_r|), and all episodes have the same length and none is
    /// terminal (otherwise a constant feature rewards episode length and is kept).
    ConstantInData {
        /// The constant value (first step).
        value: f64,
    },
    /// §4 step 2a: in the column-pivoted QR of the per-step feature matrix (unit-norm columns),
    /// the column's residual norm when chosen was ≤ `dependence_tol`: it is a linear combination
    /// of the features chosen before it.
    LinearlyDependentInData {
        /// Residual norm of the unit-norm column after projecting out the earlier pivots.
        residual: f64,
    },
    /// §4 step 2b: `‖D_r‖₂ ≤ zero_gradient_tol · max_s ‖D_s‖₂`.
    ZeroGradient {
        /// `‖D_r‖₂ / max_s ‖D_s‖₂` (0 when every column is 0).
        relative_norm: f64,
    },
    /// §4 step 2b: the column is parallel to an earlier kept column, `cos ≥ 1 − parallel_tol`;
    /// the lowest index is kept.
    ParallelGradient {
        /// Index (in the original numbering) of the kept column it duplicates.
        #[cfg_attr(feature = "serde", serde(rename = "duplicate_of"))]
        kept: usize,
        /// The cosine between the two columns.
        cosine: f64,
    },
}

impl std::fmt::Display for DropReason {
    /// The rule in words, e.g. "identically 0 in the data".
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            DropReason::ZeroInData => f.write_str("identically 0 in the data"),
            DropReason::ConstantInData { value } => {
                write!(
                    f,
                    "constant ({value}) in the data, with equal-length episodes"
                )
            }
            DropReason::LinearlyDependentInData { residual } => write!(
                f,
                "a linear combination of the features kept before it in the data \
                 (residual {residual:.1e})"
            ),
            DropReason::ZeroGradient { relative_norm } => write!(
                f,
                "its gradient column is 0 (norm {relative_norm:.1e} of the largest)"
            ),
            DropReason::ParallelGradient { kept, cosine } => write!(
                f,
                "its gradient column points the same way as feature {kept}'s (cos {cosine:.12})"
            ),
        }
    }
}

impl std::fmt::Display for DroppedFeature {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "phi{}: {}", self.index, self.reason)
    }
}

/// Lists the dropped features of an [`SolveError::AllFeaturesDropped`] (the first 8, then a
/// count).
pub(crate) fn list_drops(dropped: &[DroppedFeature]) -> String {
    const SHOWN: usize = 8;
    let mut s: Vec<String> = dropped.iter().take(SHOWN).map(|d| d.to_string()).collect();
    if dropped.len() > SHOWN {
        s.push(format!("and {} more", dropped.len() - SHOWN));
    }
    s.join("; ")
}

/// One removed feature: its index in the original numbering `0..q` and the rule that removed it.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize))]
pub struct DroppedFeature {
    /// 0-based feature index in the caller's numbering.
    pub index: usize,
    /// The rule of docs/method.md §4 step 2 that removed it (serialized inline: `rule` and its
    /// numbers next to `index`).
    #[cfg_attr(feature = "serde", serde(flatten))]
    pub reason: DropReason,
}

/// Tolerances of docs/method.md §4 step 2. Every field is a named parameter with the spec's value as
/// its default.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct PreprocessOptions {
    /// §4 step 2b: drop column r if `‖D_r‖₂ ≤ zero_gradient_tol·max_s ‖D_s‖₂`. Default `1e-12`.
    pub zero_gradient_tol: f64,
    /// §4 step 2b: columns with `cos ≥ 1 − parallel_tol` are parallel. Default `1e-12`.
    ///
    /// Only same-direction columns count (`cos ≥ 1 − tol`, not `|cos|`). A literal reading of the paper's rule uses
    /// `|cos|`, but two **anti**-parallel columns are exactly the 2-D optimal-expert case of
    /// §9 (`D ω_E = 0` with both weights positive): dropping one of them is the rank-pruning
    /// pitfall that the Decision of §4 step 2c forbids. A positively parallel pair cannot
    /// cancel, so one of the two carries no information and dropping it loses nothing.
    pub parallel_tol: f64,
    /// §4 step 2a: relative tolerance of the constant-feature test. Default `1e-12`.
    pub constant_tol: f64,
    /// §4 step 2a: residual-norm threshold of the column-pivoted QR. Default `1e-10`.
    pub dependence_tol: f64,
    /// Pivot ties in the QR: residual norms within this relative distance of the largest count
    /// as equal, and the lowest index wins (§4 step 2a "ties → lowest index"). Default `1e-12`.
    pub pivot_tie_tol: f64,
}

impl Default for PreprocessOptions {
    fn default() -> Self {
        Self {
            zero_gradient_tol: 1e-12,
            parallel_tol: 1e-12,
            constant_tol: 1e-12,
            dependence_tol: 1e-10,
            pivot_tie_tol: 1e-12,
        }
    }
}

impl PreprocessOptions {
    pub(crate) fn check(&self) -> Result<()> {
        for (name, v) in [
            ("zero_gradient_tol", self.zero_gradient_tol),
            ("parallel_tol", self.parallel_tol),
            ("constant_tol", self.constant_tol),
            ("dependence_tol", self.dependence_tol),
            ("pivot_tie_tol", self.pivot_tie_tol),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(SolveError::InvalidParameter(
                    girl_mdp::InvalidParameter::new(name, v, "must be finite and >= 0"),
                ));
            }
        }
        Ok(())
    }
}

/// The outcome of pre-processing: which features are kept (increasing original indices) and
/// which were dropped, with the reason.
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize))]
pub struct FeatureSelection {
    /// Kept feature indices, increasing.
    pub kept: Vec<usize>,
    /// Dropped features, increasing index.
    pub dropped: Vec<DroppedFeature>,
}

impl FeatureSelection {
    /// Checks that the selection fits a problem with `q` features: kept indices increasing,
    /// in range, and disjoint from the dropped ones, at least one kept.
    pub(crate) fn check_against(&self, q: usize) -> Result<()> {
        let bad = |reason: String| {
            SolveError::InvalidParameter(girl_mdp::InvalidParameter::without_value(
                "selection",
                reason,
            ))
        };
        if self.kept.is_empty() {
            return Err(SolveError::AllFeaturesDropped {
                dropped: self.dropped.clone(),
            });
        }
        if self.kept.windows(2).any(|w| w[0] >= w[1]) {
            return Err(bad("kept indices must be strictly increasing".into()));
        }
        if let Some(&last) = self.kept.last()
            && last >= q
        {
            return Err(bad(format!(
                "kept index {last} out of range for {q} features"
            )));
        }
        if self
            .dropped
            .iter()
            .any(|d| self.kept.binary_search(&d.index).is_ok())
        {
            return Err(bad("a feature is both kept and dropped".into()));
        }
        Ok(())
    }

    fn from_drops(q: usize, mut dropped: Vec<DroppedFeature>) -> Result<Self> {
        dropped.sort_by_key(|d| d.index);
        let mut is_dropped = vec![false; q];
        for d in &dropped {
            is_dropped[d.index] = true;
        }
        let kept: Vec<usize> = (0..q).filter(|&r| !is_dropped[r]).collect();
        if kept.is_empty() {
            return Err(SolveError::AllFeaturesDropped { dropped });
        }
        Ok(Self { kept, dropped })
    }
}

/// docs/method.md §4 step 2b, for Jacobian-only calls: drop column r if
/// `‖D_r‖₂ ≤ zero_gradient_tol·max_s ‖D_s‖₂`; among parallel columns (`cos ≥ 1 − parallel_tol`,
/// see [`PreprocessOptions::parallel_tol`] for why anti-parallel columns are kept) keep the
/// lowest index. Never prunes on `rank(D)` (§4 step 2c).
///
/// Errors: empty or non-finite `D`; [`SolveError::AllFeaturesDropped`] when every column is 0.
pub fn preprocess_jacobian(
    d: MatRef<'_, f64>,
    options: &PreprocessOptions,
) -> Result<FeatureSelection> {
    options.check()?;
    check_jacobian(d)?;
    let q = d.ncols();
    let cols: Vec<Vec<f64>> = (0..q)
        .map(|j| (0..d.nrows()).map(|i| d[(i, j)]).collect())
        .collect();
    let norms: Vec<f64> = cols.iter().map(|c| norm2(c)).collect();
    let max_norm = norms.iter().fold(0.0f64, |m, &n| m.max(n));
    let mut dropped = Vec::new();
    let mut kept: Vec<usize> = Vec::new();
    for r in 0..q {
        if norms[r] <= options.zero_gradient_tol * max_norm {
            dropped.push(DroppedFeature {
                index: r,
                reason: DropReason::ZeroGradient {
                    relative_norm: if max_norm > 0.0 {
                        norms[r] / max_norm
                    } else {
                        0.0
                    },
                },
            });
            continue;
        }
        let parallel = kept.iter().find_map(|&s| {
            let dot: f64 = cols[r].iter().zip(&cols[s]).map(|(a, b)| a * b).sum();
            let cosine = dot / (norms[r] * norms[s]);
            (cosine >= 1.0 - options.parallel_tol).then_some((s, cosine))
        });
        match parallel {
            Some((s, cosine)) => dropped.push(DroppedFeature {
                index: r,
                reason: DropReason::ParallelGradient { kept: s, cosine },
            }),
            None => kept.push(r),
        }
    }
    FeatureSelection::from_drops(q, dropped)
}

/// docs/method.md §4 step 2a, on the per-step reward features of a dataset (`total_steps × q`,
/// step-major), in this order:
/// 1. drop feature r if its column is identically 0 (every entry exactly 0);
/// 2. if all episodes have the same length and none is terminal, drop r if it is constant:
///    `max_t |φ_r(t) − φ_r(0)| ≤ constant_tol·max_t |φ_r(t)|` (relative, with no absolute
///    floor, so that the selection is invariant to the scale of each feature: data scaled by
///    `1e-30` keep the features they kept at scale 1);
/// 3. column-pivoted QR of the remaining columns scaled to unit norm: at each step the column
///    with the largest residual norm is chosen (near-ties within `pivot_tie_tol` → lowest
///    index); once that residual is ≤ `dependence_tol`, it and every remaining column depend on
///    the earlier pivots and are dropped. (Computed in one streaming pass as a blocked
///    Householder QR `F = QR` of the scaled data, which preserves every projection and residual
///    norm, then pivoted Gram–Schmidt with re-orthogonalization on the `c × c` factor `R`.)
///
/// The Jacobian is not looked at (use [`preprocess_jacobian`] for that).
pub fn preprocess_dataset(
    dataset: &Dataset,
    options: &PreprocessOptions,
) -> Result<FeatureSelection> {
    options.check()?;
    let q = dataset.feature_dim();
    let n = dataset.total_steps();
    let feats = dataset.features();
    let lengths: Vec<usize> = dataset.offsets().windows(2).map(|w| w[1] - w[0]).collect();
    let constant_test =
        lengths.iter().all(|&l| l == lengths[0]) && dataset.terminal().iter().all(|&t| !t);

    // Per-feature max |φ|, spread around the first step and sum of squares: computed when
    // the dataset was built, in the pass that checked the features for finiteness.
    let summary = dataset.feature_summary();
    let (max_abs, spread, sumsq) = (summary.max_abs(), summary.spread(), summary.sum_sq());
    let first = &feats[..q];

    let mut dropped = Vec::new();
    let mut kept_idx: Vec<usize> = Vec::new();
    for r in 0..q {
        if max_abs[r] == 0.0 {
            dropped.push(DroppedFeature {
                index: r,
                reason: DropReason::ZeroInData,
            });
        } else if constant_test && spread[r] <= options.constant_tol * max_abs[r] {
            dropped.push(DroppedFeature {
                index: r,
                reason: DropReason::ConstantInData { value: first[r] },
            });
        } else {
            kept_idx.push(r);
        }
    }
    if kept_idx.is_empty() {
        return FeatureSelection::from_drops(q, dropped);
    }
    // Unit-norm scaling (scaled by max |φ| first, so the norm cannot overflow or underflow).
    let unit_scale = |sumsq: &[f64]| -> Vec<f64> {
        kept_idx
            .iter()
            .map(|&r| {
                let m = max_abs[r];
                let ss = if sumsq[r].is_finite() && sumsq[r] > 1e-290 {
                    sumsq[r] / (m * m)
                } else {
                    feats
                        .chunks_exact(q)
                        .map(|row| (row[r] / m) * (row[r] / m))
                        .sum()
                };
                1.0 / (m * ss.sqrt())
            })
            .collect()
    };
    // Fast exit: if the scaled Gram matrix is safely non-singular (λ_min > GRAM_SKIP_TOL,
    // far above its rounding error n·eps), every residual norm is ≥ σ_min(F) ≫ dependence_tol
    // and nothing can be dropped: the orthogonal QR below is skipped. Tried first on the
    // leading rows only: the Gram of all rows is that of the leading ones plus a positive
    // semi-definite matrix, so with both scaled by the norms of all rows its λ_min is at least
    // the leading rows' — when they pass, all rows pass, at a fraction of the cost.
    let lead = n.min(GRAM_LEAD_ROWS.max(16 * q));
    let gram_of = |rows: usize| -> Vec<f64> {
        // FᵀF of the leading `rows` rows (faer's product on the step-major data, no copy).
        let fm = faer::MatRef::from_row_major_slice(&feats[..rows * q], rows, q);
        let gm = fm.transpose() * fm;
        // faer's product leaves the upper vector state dirty; the scalar loops below would
        // pay the AVX/SSE transition penalty on every instruction (see
        // `clear_simd_upper_state`).
        crate::lspi::clear_simd_upper_state();
        (0..q * q).map(|k| gm[(k / q, k % q)]).collect() // row-major
    };
    if lead < n {
        let inv_norm = unit_scale(sumsq);
        if gram_is_safely_regular(&gram_of(lead), q, &kept_idx, &inv_norm, lead) {
            return FeatureSelection::from_drops(q, dropped);
        }
    }
    let gram = gram_of(n);
    let sumsq: Vec<f64> = (0..q).map(|r| gram[r * q + r]).collect();
    let inv_norm = unit_scale(&sumsq);
    if gram_is_safely_regular(&gram, q, &kept_idx, &inv_norm, n) {
        return FeatureSelection::from_drops(q, dropped);
    }
    let candidates: Vec<(usize, Vec<f64>)> = kept_idx
        .iter()
        .zip(r_factor(feats, q, &kept_idx, &inv_norm))
        .map(|(&r, col)| (r, col))
        .collect();

    // Column-pivoted modified Gram–Schmidt with re-orthogonalization.
    let mut remaining: Vec<(usize, Vec<f64>)> = candidates;
    while !remaining.is_empty() {
        let residuals: Vec<f64> = remaining.iter().map(|(_, c)| norm2(c)).collect();
        let max_res = residuals.iter().fold(0.0f64, |m, &v| m.max(v));
        if max_res <= options.dependence_tol {
            for ((index, _), residual) in remaining.iter().zip(&residuals) {
                dropped.push(DroppedFeature {
                    index: *index,
                    reason: DropReason::LinearlyDependentInData {
                        residual: *residual,
                    },
                });
            }
            break;
        }
        // remaining is kept in increasing index order: the first near-maximal one wins.
        let pick = residuals
            .iter()
            .position(|&v| v >= max_res * (1.0 - options.pivot_tie_tol))
            .unwrap_or(0);
        let (_, mut pivot) = remaining.remove(pick);
        let nrm = norm2(&pivot);
        pivot.iter_mut().for_each(|v| *v /= nrm);
        for (_, c) in remaining.iter_mut() {
            // Two passes ("twice is enough") against the new pivot; earlier pivots were
            // already projected out of c the same way.
            for _ in 0..2 {
                let dot: f64 = c.iter().zip(&pivot).map(|(a, b)| a * b).sum();
                c.iter_mut().zip(&pivot).for_each(|(a, b)| *a -= dot * b);
            }
        }
    }
    FeatureSelection::from_drops(q, dropped)
}

/// Smallest eigenvalue of the unit-diagonal Gram matrix above which the QR is skipped. Its
/// square root (1e-3) is far above `dependence_tol` (1e-10), and the Gram's rounding error
/// (`n·eps`, 1e-11 at 50 000 steps) far below it.
const GRAM_SKIP_TOL: f64 = 1e-6;

/// Leading rows whose Gram matrix is tried first for the fast exit of §4 step 2a (at least
/// `16·q`); all rows when it is inconclusive.
const GRAM_LEAD_ROWS: usize = 2048;

fn gram_is_safely_regular(
    gram: &[f64],
    q: usize,
    kept: &[usize],
    inv_norm: &[f64],
    n: usize,
) -> bool {
    let c = kept.len();
    if (n as f64) * f64::EPSILON * 1e3 > GRAM_SKIP_TOL || !gram.iter().all(|g| g.is_finite()) {
        return false;
    }
    let g = faer::Mat::from_fn(c, c, |i, j| {
        let (a, b) = if kept[i] >= kept[j] {
            (kept[i], kept[j])
        } else {
            (kept[j], kept[i])
        };
        let (sa, sb) = if kept[i] >= kept[j] {
            (inv_norm[i], inv_norm[j])
        } else {
            (inv_norm[j], inv_norm[i])
        };
        gram[a * q + b] * sa * sb
    });
    match g.self_adjoint_eigenvalues(faer::Side::Lower) {
        Ok(ev) => ev.first().is_some_and(|&l| l > GRAM_SKIP_TOL),
        Err(_) => false,
    }
}

/// Rows of the streaming QR processed per block.
const QR_BLOCK_ROWS: usize = 256;

/// The `c × c` triangular factor `R` of `F = QR`, `F` the `n × c` matrix of the selected
/// columns `cols` of the step-major `feats` (`q` per row) scaled by `scale`, by a blocked
/// (TSQR-style) Householder QR: each block of rows is stacked under the current `R` and
/// re-factorized, so the data are read once, in order. Returns the columns of `R` (length `c`;
/// `R` has fewer non-zero rows when `n < c`).
fn r_factor(feats: &[f64], q: usize, cols: &[usize], scale: &[f64]) -> Vec<Vec<f64>> {
    let c = cols.len();
    if c == 0 {
        return Vec::new();
    }
    let rows: Vec<&[f64]> = feats.chunks_exact(q).collect();
    let mut r = vec![0.0; c * c]; // column-major c × c
    let mut buf: Vec<f64> = Vec::with_capacity((c + QR_BLOCK_ROWS) * c);
    for block in rows.chunks(QR_BLOCK_ROWS) {
        let m = c + block.len();
        buf.clear();
        buf.resize(m * c, 0.0);
        for j in 0..c {
            let col = &mut buf[j * m..(j + 1) * m];
            col[..c].copy_from_slice(&r[j * c..(j + 1) * c]);
            for (t, row) in block.iter().enumerate() {
                col[c + t] = row[cols[j]] * scale[j];
            }
        }
        householder_in_place(&mut buf, m, c);
        for j in 0..c {
            for i in 0..c {
                r[j * c + i] = if i <= j { buf[j * m + i] } else { 0.0 };
            }
        }
    }
    (0..c).map(|j| r[j * c..(j + 1) * c].to_vec()).collect()
}

/// Householder QR of the column-major `m × c` matrix `a` in place: on return its upper
/// triangle holds `R` (the reflectors are discarded).
fn householder_in_place(a: &mut [f64], m: usize, c: usize) {
    let mut v = vec![0.0; m];
    for k in 0..c.min(m) {
        let x = &a[k * m + k..(k + 1) * m];
        let norm = norm2(x);
        if norm == 0.0 {
            continue;
        }
        let alpha = if x[0] > 0.0 { -norm } else { norm };
        let len = m - k;
        v[..len].copy_from_slice(x);
        v[0] -= alpha;
        let beta: f64 = v[..len].iter().map(|t| t * t).sum();
        a[k * m + k] = alpha;
        for i in k + 1..m {
            a[k * m + i] = 0.0;
        }
        if beta == 0.0 {
            continue;
        }
        for j in k + 1..c {
            let col = &mut a[j * m + k..(j + 1) * m];
            let s: f64 = v[..len].iter().zip(col.iter()).map(|(p, q)| p * q).sum();
            let f = 2.0 * s / beta;
            col.iter_mut().zip(&v[..len]).for_each(|(y, p)| *y -= f * p);
        }
    }
}

/// Refuses a Jacobian whose every entry is exactly 0 ([`SolveError::ZeroJacobian`]): every
/// weight vector is then a solution, and returning one would dress up a degenerate problem
/// (e.g. demonstrations whose states are all 0, where the score `Σ⁻¹(a − Ks)s` vanishes).
pub(crate) fn check_not_zero(d: MatRef<'_, f64>) -> Result<()> {
    if (0..d.ncols()).all(|j| (0..d.nrows()).all(|i| d[(i, j)] == 0.0)) {
        return Err(SolveError::ZeroJacobian {
            rows: d.nrows(),
            cols: d.ncols(),
        });
    }
    Ok(())
}

/// `d` multiplied by the power of two that brings its largest entry to `[1, 2)`, when that
/// entry is so small (below `2^-400`) or so large (above `2^400`) that the Gram products of the
/// solvers would underflow or overflow; `None` otherwise (the common case, left bit-identical).
/// A positive scale changes neither the null space nor the simplex minimizer, so the weights
/// are those of `d`. This is where a policy covariance of `1e300·I` lost every digit: its
/// scores are ~1e-300, `DᵀD` underflowed to 0 and PGIRL returned a vertex of the simplex.
pub(crate) fn rescaled_if_extreme(d: MatRef<'_, f64>) -> Option<faer::Mat<f64>> {
    let max = (0..d.ncols())
        .flat_map(|j| (0..d.nrows()).map(move |i| d[(i, j)].abs()))
        .fold(0.0f64, f64::max);
    if !(max > 0.0 && max.is_finite()) || (2f64.powi(-400)..=2f64.powi(400)).contains(&max) {
        return None;
    }
    // 2^-e with e = floor(log2 max), built in two steps so that neither factor over/underflows.
    let e = max.log2().floor() as i32;
    let (half, rest) = (-e / 2, -e - (-e / 2));
    let (s1, s2) = (2f64.powi(half), 2f64.powi(rest));
    Some(faer::Mat::from_fn(d.nrows(), d.ncols(), |i, j| {
        d[(i, j)] * s1 * s2
    }))
}

pub(crate) fn check_jacobian(d: MatRef<'_, f64>) -> Result<()> {
    if d.nrows() == 0 || d.ncols() == 0 {
        return Err(SolveError::EmptyJacobian {
            rows: d.nrows(),
            cols: d.ncols(),
        });
    }
    check_finite(d, "the Jacobian")
}

#[cfg(test)]
mod tests {
    use super::*;
    use faer::Mat;

    fn ds(
        features: Vec<f64>,
        q: usize,
        offsets: Vec<usize>,
        terminal: Vec<bool>,
    ) -> Dataset<'static> {
        let n = *offsets.last().unwrap();
        Dataset::new(
            1,
            1,
            q,
            vec![0.0; n],
            vec![0.0; n],
            features,
            offsets,
            terminal,
        )
        .unwrap()
    }

    #[test]
    fn jacobian_rules_zero_and_parallel_but_not_anti_parallel() {
        // col 0; col 1 = 2·col 0 (parallel → dropped); col 2 = −col 0 (anti-parallel → kept);
        // col 3 tiny (zero); col 4 independent.
        let base = [1.0, -2.0, 0.5];
        let other = [0.3, 0.1, -0.7];
        let d = Mat::from_fn(3, 5, |i, j| match j {
            0 => base[i],
            1 => 2.0 * base[i],
            2 => -base[i],
            3 => 1e-14 * other[i],
            _ => other[i],
        });
        let sel = preprocess_jacobian(d.as_ref(), &PreprocessOptions::default()).unwrap();
        assert_eq!(sel.kept, vec![0, 2, 4]);
        assert_eq!(sel.dropped.len(), 2);
        assert!(matches!(
            sel.dropped[0],
            DroppedFeature {
                index: 1,
                reason: DropReason::ParallelGradient { kept: 0, .. }
            }
        ));
        assert!(matches!(
            sel.dropped[1],
            DroppedFeature {
                index: 3,
                reason: DropReason::ZeroGradient { .. }
            }
        ));
    }

    #[test]
    fn all_zero_jacobian_is_an_error() {
        let d = Mat::<f64>::zeros(2, 3);
        assert_eq!(
            preprocess_jacobian(d.as_ref(), &PreprocessOptions::default()),
            Err(SolveError::AllFeaturesDropped {
                dropped: (0..3)
                    .map(|index| DroppedFeature {
                        index,
                        reason: DropReason::ZeroGradient { relative_norm: 0.0 }
                    })
                    .collect()
            })
        );
        let e = preprocess_jacobian(d.as_ref(), &PreprocessOptions::default()).unwrap_err();
        let msg = e.to_string();
        assert!(
            msg.starts_with(
                "feature pre-processing (docs/method.md §4 step 2) dropped every reward feature: "
            ),
            "{msg}"
        );
        // Each feature is named with the rule that dropped it.
        for k in 0..3 {
            assert!(
                msg.contains(&format!(
                    "phi{k}: {}",
                    DropReason::ZeroGradient { relative_norm: 0.0 }
                )),
                "{msg}"
            );
        }
    }

    #[test]
    fn data_rules_zero_constant_dependent() {
        // q = 5 over 2 episodes of 3 steps: f0 varies, f1 = 0, f2 = constant 2, f3 = 3·f0 − f4,
        // f4 varies independently.
        let f0 = [1.0, 2.0, 0.5, -1.0, 0.0, 3.0];
        let f4 = [0.2, -0.1, 0.7, 0.4, 1.0, -2.0];
        let mut feats = Vec::new();
        for t in 0..6 {
            feats.extend_from_slice(&[f0[t], 0.0, 2.0, 3.0 * f0[t] - f4[t], f4[t]]);
        }
        let d = ds(feats.clone(), 5, vec![0, 3, 6], vec![false, false]);
        let sel = preprocess_dataset(&d, &PreprocessOptions::default()).unwrap();
        assert_eq!(sel.kept.len(), 2);
        let reasons: Vec<_> = sel.dropped.iter().map(|x| (x.index, x.reason)).collect();
        assert_eq!(reasons[0], (1, DropReason::ZeroInData));
        assert_eq!(reasons[1], (2, DropReason::ConstantInData { value: 2.0 }));
        assert_eq!(sel.dropped.len(), 3);
        assert!(matches!(
            sel.dropped[2].reason,
            DropReason::LinearlyDependentInData { residual } if residual <= 1e-10
        ));
        // Terminal episodes: the constant feature rewards length and is kept.
        let d = ds(feats, 5, vec![0, 3, 6], vec![true, false]);
        let sel = preprocess_dataset(&d, &PreprocessOptions::default()).unwrap();
        assert!(sel.kept.contains(&2));
    }

    #[test]
    fn data_scaled_by_1e_minus_30_keeps_its_features() {
        // The data of `data_rules_zero_constant_dependent` at scale 1e-30 (and 1e30, 1e-300):
        // the same selection. The constant test used an absolute floor max(1, max |φ|) and
        // dropped every feature at 1e-30.
        let f0 = [1.0, 2.0, 0.5, -1.0, 0.0, 3.0];
        let f4 = [0.2, -0.1, 0.7, 0.4, 1.0, -2.0];
        let row = |t: usize| [f0[t], 0.0, 2.0, 3.0 * f0[t] - f4[t], f4[t]];
        let reference = {
            let feats: Vec<f64> = (0..6).flat_map(row).collect();
            preprocess_dataset(
                &ds(feats, 5, vec![0, 3, 6], vec![false, false]),
                &PreprocessOptions::default(),
            )
            .unwrap()
        };
        for scale in [1e-30, 1e30, 1e-300, 1e300] {
            let feats: Vec<f64> = (0..6).flat_map(|t| row(t).map(|v| v * scale)).collect();
            let d = ds(feats, 5, vec![0, 3, 6], vec![false, false]);
            let sel = preprocess_dataset(&d, &PreprocessOptions::default()).unwrap();
            assert_eq!(sel.kept, reference.kept, "scale {scale}");
            let idx: Vec<usize> = sel.dropped.iter().map(|x| x.index).collect();
            let ref_idx: Vec<usize> = reference.dropped.iter().map(|x| x.index).collect();
            assert_eq!(idx, ref_idx, "scale {scale}");
        }
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig {
            cases: 128,
            rng_seed: proptest::test_runner::RngSeed::Fixed(12),
            ..proptest::prelude::ProptestConfig::default()
        })]
        /// Pre-processing of the data is invariant to the scale of each feature: multiplying
        /// feature r by any c_r ∈ [1e-30, 1e30] keeps and drops the same features, for every
        /// rule (zero, constant, linearly dependent, independent).
        #[test]
        fn data_preprocessing_is_invariant_to_each_features_scale(
            values in proptest::collection::vec(-10.0f64..10.0, 24),
            exponents in proptest::collection::vec(-30i32..=30, 5),
            mantissas in proptest::collection::vec(1.0f64..10.0, 5),
            constant in -5.0f64..5.0,
        ) {
            // 2 episodes x 6 steps; features: varying, zero, constant, dependent (f0 - 2 f4),
            // varying.
            let build = |scales: &[f64]| {
                let mut feats = Vec::new();
                for t in 0..12 {
                    let (a, b) = (values[t], values[12 + t]);
                    let raw = [a, 0.0, constant, a - 2.0 * b, b];
                    feats.extend(raw.iter().zip(scales).map(|(v, c)| v * c));
                }
                ds(feats, 5, vec![0, 6, 12], vec![false, false])
            };
            let opts = PreprocessOptions::default();
            let base = preprocess_dataset(&build(&[1.0; 5]), &opts);
            let scales: Vec<f64> = exponents
                .iter()
                .zip(&mantissas)
                .map(|(&e, &m)| m * 10f64.powi(e))
                .collect();
            let scaled = preprocess_dataset(&build(&scales), &opts);
            match (base, scaled) {
                (Ok(a), Ok(b)) => {
                    proptest::prop_assert_eq!(&a.kept, &b.kept);
                    let ia: Vec<usize> = a.dropped.iter().map(|x| x.index).collect();
                    let ib: Vec<usize> = b.dropped.iter().map(|x| x.index).collect();
                    proptest::prop_assert_eq!(ia, ib);
                }
                (a, b) => proptest::prop_assert!(false, "{a:?} vs {b:?}"),
            }
        }
    }

    #[test]
    fn near_dependence_is_resolved_by_the_orthogonal_qr() {
        // f2 = f0 + f1 + h·g: with h = 1e-5 the Gram is near-singular (λ_min ~ 1e-10, the QR
        // path runs) but the residual ~1e-5 > 1e-10 keeps f2; with h = 1e-13 it is dropped.
        let n = 40;
        let f0: Vec<f64> = (0..n).map(|t| (t as f64 * 0.37).sin()).collect();
        let f1: Vec<f64> = (0..n).map(|t| (t as f64 * 0.11).cos()).collect();
        let g: Vec<f64> = (0..n).map(|t| ((t * t) as f64 * 0.05).sin()).collect();
        for (h, dropped) in [(1e-5, false), (1e-13, true)] {
            let mut feats = Vec::new();
            for t in 0..n {
                feats.extend_from_slice(&[f0[t], f1[t], f0[t] + f1[t] + h * g[t]]);
            }
            let d = ds(feats, 3, vec![0, 20, 40], vec![true, false]);
            let sel = preprocess_dataset(&d, &PreprocessOptions::default()).unwrap();
            assert_eq!(sel.dropped.len(), usize::from(dropped), "h = {h}");
        }
    }

    #[test]
    fn long_data_take_the_leading_rows_fast_exit_only_when_all_rows_agree() {
        // 3000 steps (more than GRAM_LEAD_ROWS): independent features are all kept through
        // the leading-rows test; an exact dependence f2 = f0 + f1 is still dropped (the
        // leading rows are singular, so every row is examined); and a dependence confined to
        // the leading rows (f2 = f0 + f1 there, not after) must not drop f2.
        let n = 3000;
        assert!(n > GRAM_LEAD_ROWS);
        let f0: Vec<f64> = (0..n).map(|t| (t as f64 * 0.37).sin()).collect();
        let f1: Vec<f64> = (0..n).map(|t| (t as f64 * 0.11).cos()).collect();
        let g: Vec<f64> = (0..n).map(|t| ((t * t) as f64 * 0.05).sin()).collect();
        let cases: [(&dyn Fn(usize) -> f64, usize); 3] = [
            (&|t| g[t], 0),
            (&|t| f0[t] + f1[t], 1),
            (
                &|t| f0[t] + f1[t] + if t < GRAM_LEAD_ROWS { 0.0 } else { g[t] },
                0,
            ),
        ];
        for (k, (third, n_dropped)) in cases.iter().enumerate() {
            let mut feats = Vec::new();
            for t in 0..n {
                feats.extend_from_slice(&[f0[t], f1[t], third(t)]);
            }
            let d = ds(feats, 3, vec![0, 1000, 3000], vec![true, false]);
            let sel = preprocess_dataset(&d, &PreprocessOptions::default()).unwrap();
            assert_eq!(sel.dropped.len(), *n_dropped, "case {k}: {sel:?}");
            if *n_dropped == 1 {
                assert!(matches!(
                    sel.dropped[0].reason,
                    DropReason::LinearlyDependentInData { .. }
                ));
            }
        }
    }

    #[test]
    fn duplicated_data_feature_keeps_the_lowest_index() {
        let f = [1.0, 2.0, 0.5, -1.0];
        let g = [0.0, 1.0, 1.0, 0.3];
        let mut feats = Vec::new();
        for t in 0..4 {
            feats.extend_from_slice(&[g[t], f[t], f[t]]);
        }
        let d = ds(feats, 3, vec![0, 2, 4], vec![false, false]);
        let sel = preprocess_dataset(&d, &PreprocessOptions::default()).unwrap();
        assert_eq!(sel.kept, vec![0, 1]);
        assert_eq!(sel.dropped[0].index, 2);
    }
}
