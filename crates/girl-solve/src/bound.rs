//! The error bound of Theorem 2 (paper, "Approximate Case"; docs/method.md §6).
//!
//! If the expert is optimal for a linear reward with weights `ω_E` and each estimated column
//! satisfies `‖∇_θJ_i − ĝ_i‖₂ ≤ ε_i`, then the simplex-normalized PGIRL output obeys
//! `‖ω_E − ω_A‖₂ ≤ sqrt(2(1 − sqrt(1 − (ε̄/ρ̄)²)))` when `ε̄ < ρ̄`, else `√2`, with
//! `ε̄ = max_i ε_i` and `ρ̄` the inradius of the `(q−1)`-simplex spanned by the `ĝ_i`.

use faer::Mat;

use crate::linalg::{check_finite, right_svd};
use crate::{Result, SolveError};

/// Default confidence parameter `δ = 0.05` of [`data_driven_epsilon`] (docs/method.md §6).
pub const DEFAULT_CONFIDENCE_DELTA: f64 = 0.05;

/// Relative threshold of the affine-rank test: the points are degenerate when
/// `σ_min(E) ≤ 1e-12·σ_max(E)` (docs/method.md §6).
pub const AFFINE_RANK_TOL: f64 = 1e-12;

/// The inradius `ρ̄` of the simplex spanned by the columns of a Jacobian.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize))]
pub struct Inradius {
    /// `ρ̄`: 0 when the points' affine rank is below `q − 1`; `+∞` for `q = 1` (a single point:
    /// the weights are trivially exact).
    pub radius: f64,
    /// The affine rank of the `q` points was `< q − 1` (always when `d < q − 1`).
    pub degenerate: bool,
}

/// `ρ̄` of docs/method.md §6 for the `q` columns `ĝ_i` of `d` (`d × q`): for points in general
/// position the hull is an `m`-simplex (`m = q − 1`), and its inradius is
/// `ρ̄ = 1 / Σ_{i=0}^{m} 1/h_i`, `h_i` the height of vertex `i` over the opposite facet (the
/// volume ratio `m·V_m / Σ_facets V_{m−1}` written with `V_m = F_i h_i / m`). `1/h_i = ‖∇λ_i‖`,
/// the gradient of vertex `i`'s barycentric coordinate, a row of the pseudo-inverse of the edge
/// matrix `E = [ĝ_1 − ĝ_0, …, ĝ_m − ĝ_0]`: with `E = U S Vᵀ`,
/// `‖∇λ_i‖ = ‖S⁻¹ V_{i·}ᵀ‖` for `i ≥ 1` and `‖∇λ_0‖ = ‖S⁻¹ Σ_i V_{i·}ᵀ‖` (`λ_0 = 1 − Σ_i λ_i`),
/// from one SVD of `E` (`S` scaled by `σ_max` so that nothing over- or underflows). `q = 2`: half
/// the segment length. If `σ_min(E) ≤ 1e-12·σ_max(E)` (or `d < q − 1`) then `ρ̄ = 0`.
pub fn inradius(d: &Mat<f64>) -> Result<Inradius> {
    check_finite(d.as_ref(), "the Jacobian")?;
    let (rows, q) = (d.nrows(), d.ncols());
    if rows == 0 || q == 0 {
        return Err(SolveError::EmptyJacobian { rows, cols: q });
    }
    if q == 1 {
        return Ok(Inradius {
            radius: f64::INFINITY,
            degenerate: false,
        });
    }
    let degenerate = Inradius {
        radius: 0.0,
        degenerate: true,
    };
    if rows < q - 1 {
        return Ok(degenerate);
    }
    let m = q - 1;
    let edge = |i: usize, j: usize| d[(i, j + 1)] - d[(i, 0)];
    // Scaled by a power of two (exactly) to a largest entry in [1, 2): the SVD loses accuracy
    // on entries near the ends of the f64 range (12 % at 1e-300).
    let largest = (0..m)
        .flat_map(|j| (0..rows).map(move |i| (i, j)))
        .fold(0.0f64, |a, (i, j)| a.max(edge(i, j).abs()));
    if largest == 0.0 {
        return Ok(degenerate);
    }
    // Clamped so that both factors are normal (a subnormal largest entry ends up in [2⁻⁸, 1)).
    let exponent = (largest.log2().floor() as i32).clamp(-1022, 1022);
    let (down, up) = (2f64.powi(-exponent), 2f64.powi(exponent));
    let e = Mat::from_fn(rows, m, |i, j| edge(i, j) * down);
    let svd = right_svd(e.as_ref())?;
    let (s, v) = (&svd.s, &svd.v);
    let smax = s[0];
    if !(s[m - 1] > AFFINE_RANK_TOL * smax) {
        return Ok(degenerate);
    }
    // ‖∇λ_i‖·σ_max with the singular values scaled to (1e-12, 1].
    let scaled_norm = |row: &dyn Fn(usize) -> f64| -> f64 {
        (0..m)
            .map(|k| {
                let x = row(k) * (smax / s[k]);
                x * x
            })
            .sum::<f64>()
            .sqrt()
    };
    let mut sum = scaled_norm(&|k| (0..m).map(|i| v[(i, k)]).sum());
    for i in 0..m {
        sum += scaled_norm(&|k| v[(i, k)]);
    }
    Ok(Inradius {
        radius: (smax / sum) * up,
        degenerate: false,
    })
}

/// Theorem 2: `sqrt(2(1 − sqrt(1 − (ε̄/ρ̄)²)))` when `ε̄ < ρ̄`, else `√2` (the diameter of the
/// simplex). Evaluated as `x·sqrt(2/(1 + sqrt(1 − x²)))`, `x = ε̄/ρ̄`, which is exact for small
/// `x` and does not underflow.
///
/// The inradius is looked at first: `ρ̄ = 0` (affinely degenerate gradients) gives `√2` for any
/// `ε̄`, even 0 — exact but degenerate gradients do not identify the weights. `ε̄ = 0` with
/// `ρ̄ > 0` gives 0, and so does `ρ̄ = ∞` (`q = 1`, one weight, trivially exact). A NaN input
/// gives NaN. A bound of 0 is a statement about exact gradients: [`data_driven_bound`] never
/// reports one for estimated gradients (see [`BoundUnavailable`]).
pub fn theorem2_bound(epsilon_bar: f64, inradius: f64) -> f64 {
    if epsilon_bar.is_nan() || inradius.is_nan() {
        return f64::NAN;
    }
    if inradius <= 0.0 || epsilon_bar >= inradius {
        return std::f64::consts::SQRT_2;
    }
    if epsilon_bar <= 0.0 {
        return 0.0;
    }
    let x = epsilon_bar / inradius;
    x * (2.0 / (1.0 + (1.0 - x * x).sqrt())).sqrt()
}

/// The bound for a Jacobian estimate with per-column error radii.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize))]
pub struct ErrorBound {
    /// `ε̄ = max_i ε_i`.
    pub epsilon_bar: f64,
    /// `ρ̄` of the estimated columns.
    pub inradius: Inradius,
    /// The bound on `‖ω_E − ω_A‖₂`.
    pub bound: f64,
    /// `ε̄ < ρ̄`: the bound is below the trivial `√2`.
    pub informative: bool,
}

/// Theorem 2 for the estimated Jacobian `d` (`ĝ_i` its columns) and the radii `ε_i`
/// (`‖∇J_i − ĝ_i‖₂ ≤ ε_i`), e.g. from [`data_driven_epsilon`].
pub fn error_bound(d: &Mat<f64>, epsilons: &[f64]) -> Result<ErrorBound> {
    if epsilons.len() != d.ncols() {
        return Err(SolveError::FeatureCountMismatch {
            what: "epsilons",
            expected: d.ncols(),
            found: epsilons.len(),
        });
    }
    if epsilons.iter().any(|e| !(e.is_finite() && *e >= 0.0)) {
        return Err(SolveError::InvalidParameter(
            girl_mdp::InvalidParameter::without_value(
                "epsilons",
                "every ε_i must be finite and >= 0",
            ),
        ));
    }
    let rho = inradius(d)?;
    let epsilon_bar = epsilons.iter().copied().fold(0.0, f64::max);
    Ok(ErrorBound {
        epsilon_bar,
        inradius: rho,
        bound: theorem2_bound(epsilon_bar, rho.radius),
        informative: epsilon_bar < rho.radius,
    })
}

/// Data-driven error radii at confidence `1 − δ` (docs/method.md §6): `ε_i = √(q·tr(Ĉ_i)/(N·δ))`,
/// `Ĉ_i` the per-episode covariance of column `i` (docs/method.md §3; the covariance of the mean is
/// `Ĉ_i/N`). Distribution-free: Markov's inequality on `‖ĝ_i − E ĝ_i‖²` with a union bound
/// over the `q` columns. `q = covariances.len()`; for eNAC the target is `x*_i` (§3).
///
/// Errors: no covariance, non-square or non-finite matrices, `N = 0`, `δ ∉ (0, 1)`.
pub fn data_driven_epsilon(
    covariances: &[Mat<f64>],
    n_episodes: usize,
    delta: f64,
) -> Result<Vec<f64>> {
    let q = covariances.len();
    if q == 0 {
        return Err(SolveError::InvalidParameter(
            girl_mdp::InvalidParameter::without_value(
                "covariances",
                "at least one covariance matrix is needed",
            ),
        ));
    }
    if n_episodes == 0 {
        return Err(SolveError::InvalidParameter(
            girl_mdp::InvalidParameter::without_value("n_episodes", "must be at least 1"),
        ));
    }
    if !(delta > 0.0 && delta < 1.0) {
        return Err(SolveError::InvalidParameter(
            girl_mdp::InvalidParameter::without_value(
                "delta",
                format!("must be in (0, 1), got {delta}"),
            ),
        ));
    }
    covariances
        .iter()
        .map(|c| {
            if c.nrows() != c.ncols() {
                return Err(SolveError::InvalidParameter(
                    girl_mdp::InvalidParameter::without_value(
                        "covariances",
                        format!("{} x {} is not square", c.nrows(), c.ncols()),
                    ),
                ));
            }
            check_finite(c.as_ref(), "a covariance matrix")?;
            let tr: f64 = (0..c.nrows()).map(|i| c[(i, i)]).sum();
            Ok((q as f64 * tr.max(0.0) / (n_episodes as f64 * delta)).sqrt())
        })
        .collect()
}

/// What [`data_driven_bound`] states about `‖ω_E − ω̂‖₂`, with everything it was computed from
/// (`error_bound` in `girl fit --json`, `docs/formats.md`).
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize))]
pub struct DataDrivenBound {
    /// The bound on `‖ω_E − ω̂‖₂`: positive and finite, `√2` when not informative.
    #[cfg_attr(feature = "serde", serde(rename = "bound_l2"))]
    pub bound: f64,
    /// `ε̄ < ρ̄`: the bound is below the trivial `√2`, the diameter of the simplex.
    pub informative: bool,
    /// `ε̄ = max_i ε_i`.
    pub epsilon_bar: f64,
    /// The data-driven radii `ε_i`, one per kept feature (in the order of the kept features).
    pub epsilons: Vec<f64>,
    /// `ρ̄` of the kept columns of `D` (0 when degenerate).
    pub inradius: f64,
    /// The kept columns' affine rank is below `k − 1`: `ρ̄ = 0` and the bound is `√2`.
    pub degenerate: bool,
    /// The bound holds with probability at least `1 − delta`.
    pub delta: f64,
    /// The assumptions under which the bound holds, in words.
    pub assumptions: &'static str,
}

/// The assumptions of [`data_driven_bound`], as reported with it.
pub const DATA_DRIVEN_BOUND_ASSUMPTIONS: &str = "expert optimal for a linear reward in these \
    features; per-column gradient errors bounded by Markov's inequality with a union bound over \
    the kept features (docs/method.md §6)";

/// Why [`data_driven_bound`] reports no bound. A bound of 0 or a non-finite one is never
/// reported: 0 would claim exact weights from estimated gradients.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[cfg_attr(feature = "serde", derive(serde::Serialize))]
#[cfg_attr(
    feature = "serde",
    serde(tag = "unavailable", rename_all = "snake_case")
)]
#[non_exhaustive]
pub enum BoundUnavailable {
    /// The estimator gave no per-episode covariances (one episode; eNAC with `N ≤ rank Ψ`).
    #[error("no per-episode covariances (too few episodes for this estimator)")]
    NoCovariance,
    /// Every data-driven radius is 0: all episodes contribute the same gradient (e.g. every
    /// state is 0), so the sampling error cannot be estimated.
    #[error(
        "every data-driven error radius is 0 (all episodes contribute the same gradient), \
         so the sampling error cannot be estimated"
    )]
    ZeroErrorRadius,
    /// One feature was kept: its weight is 1 by construction (`ρ̄ = ∞`) and Theorem 2 says
    /// nothing about the features dropped by pre-processing.
    #[error("only one feature was kept: its weight is 1 by construction")]
    SingleFeature,
    /// `ε̄`, `ρ̄` or the bound is NaN or infinite (e.g. covariances that overflow).
    #[error("not finite: epsilon_bar = {epsilon_bar}, inradius = {inradius}")]
    NonFinite {
        /// `ε̄` (may be NaN or infinite).
        epsilon_bar: f64,
        /// `ρ̄` (may be NaN).
        inradius: f64,
    },
    /// The radii or the inradius could not be computed.
    #[error("{reason}")]
    Failed {
        /// The solver error, in words.
        reason: String,
    },
}

/// Theorem 2 with data-driven radii (docs/method.md §6) for the kept columns `d` (`d × k`) of an
/// estimated Jacobian and their per-episode covariances: `ε_i` from [`data_driven_epsilon`]
/// at confidence `1 − δ` (a union bound over the `k` kept features), `ρ̄` from [`inradius`],
/// the bound from [`theorem2_bound`].
///
/// Returns [`BoundUnavailable`] instead of a bound that is 0 or not finite, when one feature is
/// kept, and when the radii or the inradius cannot be computed.
pub fn data_driven_bound(
    d: &Mat<f64>,
    covariances: &[Mat<f64>],
    n_episodes: usize,
    delta: f64,
) -> std::result::Result<DataDrivenBound, BoundUnavailable> {
    let failed = |e: SolveError| BoundUnavailable::Failed {
        reason: e.to_string(),
    };
    if d.ncols() == 1 {
        return Err(BoundUnavailable::SingleFeature);
    }
    if covariances.len() != d.ncols() {
        return Err(failed(SolveError::FeatureCountMismatch {
            what: "covariances",
            expected: d.ncols(),
            found: covariances.len(),
        }));
    }
    let epsilons = match data_driven_epsilon(covariances, n_episodes, delta) {
        Ok(e) => e,
        Err(SolveError::NonFinite { .. }) => {
            return Err(BoundUnavailable::NonFinite {
                epsilon_bar: f64::NAN,
                inradius: f64::NAN,
            });
        }
        Err(e) => return Err(failed(e)),
    };
    let epsilon_bar = epsilons.iter().copied().fold(0.0, f64::max);
    let rho = inradius(d).map_err(failed)?;
    if !epsilon_bar.is_finite() || rho.radius.is_nan() {
        return Err(BoundUnavailable::NonFinite {
            epsilon_bar,
            inradius: rho.radius,
        });
    }
    if epsilon_bar <= 0.0 {
        return Err(BoundUnavailable::ZeroErrorRadius);
    }
    let bound = theorem2_bound(epsilon_bar, rho.radius);
    if !(bound.is_finite() && bound > 0.0) {
        return Err(BoundUnavailable::NonFinite {
            epsilon_bar,
            inradius: rho.radius,
        });
    }
    Ok(DataDrivenBound {
        bound,
        informative: epsilon_bar < rho.radius,
        epsilon_bar,
        epsilons,
        inradius: rho.radius,
        degenerate: rho.degenerate,
        delta,
        assumptions: DATA_DRIVEN_BOUND_ASSUMPTIONS,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn inradius_of_known_simplices() {
        // Segment of length 5: half of it.
        let d = Mat::from_fn(2, 2, |i, j| [[0.0, 3.0], [0.0, 4.0]][i][j]);
        assert!((inradius(&d).unwrap().radius - 2.5).abs() < 1e-14);
        // 3-4-5 right triangle: r = (3 + 4 − 5)/2 = 1.
        let d = Mat::from_fn(2, 3, |i, j| [[0.0, 3.0, 0.0], [0.0, 0.0, 4.0]][i][j]);
        assert!((inradius(&d).unwrap().radius - 1.0).abs() < 1e-14);
        // Regular n-simplex e_1..e_q (edge √2): r = √2/√(2n(n+1)), n = q − 1; here in R^{q+1}.
        for q in 2..12 {
            let d = Mat::from_fn(q + 1, q, |i, j| if i == j { 1.0 } else { 0.0 });
            let n = (q - 1) as f64;
            let want = 2f64.sqrt() / (2.0 * n * (n + 1.0)).sqrt();
            assert!((inradius(&d).unwrap().radius - want).abs() < 1e-13 * want);
        }
        // Collinear points in 2-D: degenerate. d < q − 1: degenerate.
        let d = Mat::from_fn(2, 3, |i, j| [[0.0, 1.0, 2.0], [0.0, 1.0, 2.0]][i][j]);
        assert!(inradius(&d).unwrap().degenerate);
        let d = Mat::from_fn(2, 4, |i, j| (i * 4 + j * j) as f64);
        assert_eq!(inradius(&d).unwrap().radius, 0.0);
    }

    /// `det(a)` by Gaussian elimination with partial pivoting (`a` is `n × n`, row-major).
    fn determinant(mut a: Vec<f64>, n: usize) -> f64 {
        let mut det = 1.0;
        for c in 0..n {
            let p = (c..n)
                .max_by(|&i, &j| a[i * n + c].abs().total_cmp(&a[j * n + c].abs()))
                .unwrap();
            if p != c {
                for k in 0..n {
                    a.swap(c * n + k, p * n + k);
                }
                det = -det;
            }
            let pivot = a[c * n + c];
            det *= pivot;
            for i in c + 1..n {
                let f = a[i * n + c] / pivot;
                for k in c..n {
                    a[i * n + k] -= f * a[c * n + k];
                }
            }
        }
        det
    }

    /// `√det(EᵀE)` of the simplex on columns `vertices` of `d` (`m!·V_m`; 1 for one point).
    fn scaled_volume(d: &Mat<f64>, vertices: &[usize]) -> f64 {
        let m = vertices.len() - 1;
        let edge = |i: usize, k: usize| d[(i, vertices[k + 1])] - d[(i, vertices[0])];
        let gram: Vec<f64> = (0..m * m)
            .map(|jk| {
                (0..d.nrows())
                    .map(|i| edge(i, jk / m) * edge(i, jk % m))
                    .sum()
            })
            .collect();
        determinant(gram, m).sqrt()
    }

    #[test]
    fn inradius_is_the_volume_ratio_on_random_simplices() {
        use rand::{RngExt, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0x00da_d105);
        for _ in 0..300 {
            let q = rng.random_range(2..9usize);
            let rows = rng.random_range(q - 1..q + 4);
            let d = Mat::from_fn(rows, q, |_, _| rng.random_range(-1.0..1.0));
            // ρ̄ = m·V_m / Σ_facets V_{m−1} = √det(EᵀE) / Σ_j √det(E_jᵀE_j) (the m! cancel).
            let all: Vec<usize> = (0..q).collect();
            let facets: f64 = (0..q)
                .map(|j| scaled_volume(&d, &[&all[..j], &all[j + 1..]].concat()))
                .sum();
            let want = scaled_volume(&d, &all) / facets;
            let got = inradius(&d).unwrap();
            assert!(!got.degenerate);
            assert!(
                (got.radius - want).abs() <= 1e-10 * want,
                "q = {q}, rows = {rows}: {} against {want}",
                got.radius
            );
            // Scale-equivariant, with no over- or underflow at extreme scales.
            for scale in [1e-300, 1e300, 2f64.powi(-1000), 2f64.powi(1000)] {
                let scaled = inradius(&(&d * faer::Scale(scale))).unwrap().radius;
                let rel = (scaled / scale - got.radius).abs() / got.radius;
                assert!(
                    rel <= 1e-13,
                    "q = {q}, rows = {rows}, scale {scale:e}: {rel:e}"
                );
            }
        }
    }

    #[test]
    fn bound_formula() {
        assert_eq!(theorem2_bound(0.0, 1.0), 0.0);
        // The inradius comes first: degenerate gradients give √2 even with ε̄ = 0.
        assert_eq!(theorem2_bound(0.0, 0.0), std::f64::consts::SQRT_2);
        assert!(theorem2_bound(f64::NAN, 1.0).is_nan());
        assert!(theorem2_bound(0.1, f64::NAN).is_nan());
        // No underflow for tiny ratios.
        assert!(theorem2_bound(1e-300, 1e10) > 0.0);
        assert_eq!(theorem2_bound(1.0, 1.0), std::f64::consts::SQRT_2);
        assert_eq!(theorem2_bound(2.0, 0.0), std::f64::consts::SQRT_2);
        let x: f64 = 0.6;
        let direct = (2.0 * (1.0 - (1.0 - x * x).sqrt())).sqrt();
        assert!((theorem2_bound(0.6, 1.0) - direct).abs() < 1e-15);
        assert!((theorem2_bound(1e-9, 1.0) - 1e-9).abs() < 1e-22);
    }

    #[test]
    fn data_driven_formula() {
        let c = vec![
            Mat::from_fn(2, 2, |i, j| if i == j { 2.0 } else { 0.5 }),
            Mat::from_fn(2, 2, |i, j| if i == j { 0.5 } else { 0.0 }),
        ];
        let e = data_driven_epsilon(&c, 100, 0.05).unwrap();
        assert!((e[0] - (2.0f64 * 4.0 / 5.0).sqrt()).abs() < 1e-15);
        assert!((e[1] - (2.0f64 * 1.0 / 5.0).sqrt()).abs() < 1e-15);
        assert!(data_driven_epsilon(&c, 0, 0.05).is_err());
        assert!(data_driven_epsilon(&c, 10, 1.0).is_err());
    }

    #[test]
    fn data_driven_bound_never_reports_zero_or_non_finite() {
        // Segment of length 5 in R²: ρ̄ = 2.5.
        let d = Mat::from_fn(2, 2, |i, j| [[0.0, 3.0], [0.0, 4.0]][i][j]);
        let cov = |v: f64| vec![Mat::from_fn(2, 2, |i, j| if i == j { v } else { 0.0 }); 2];
        // ε_i = √(2·2v/(100·0.05)) = √(0.8 v): v = 1.25 gives ε̄ = 1 < 2.5.
        let b = data_driven_bound(&d, &cov(1.25), 100, 0.05).unwrap();
        assert!((b.epsilon_bar - 1.0).abs() < 1e-15);
        assert!(b.informative && !b.degenerate);
        assert!((b.bound - theorem2_bound(1.0, 2.5)).abs() < 1e-15);
        // Zero covariances (every episode identical): no bound, not a bound of 0.
        assert_eq!(
            data_driven_bound(&d, &cov(0.0), 100, 0.05),
            Err(BoundUnavailable::ZeroErrorRadius)
        );
        // Zero covariances and a degenerate (zero) Jacobian: still no bound.
        let zero = Mat::zeros(2, 2);
        assert_eq!(
            data_driven_bound(&zero, &cov(0.0), 100, 0.05),
            Err(BoundUnavailable::ZeroErrorRadius)
        );
        // Degenerate gradients with noise: the trivial √2, flagged.
        let b = data_driven_bound(&zero, &cov(1.0), 100, 0.05).unwrap();
        assert_eq!(b.bound, std::f64::consts::SQRT_2);
        assert!(b.degenerate && !b.informative);
        // Overflowing covariances.
        assert!(matches!(
            data_driven_bound(&d, &cov(f64::MAX), 1, 0.05),
            Err(BoundUnavailable::NonFinite { .. })
        ));
        assert!(matches!(
            data_driven_bound(&d, &cov(f64::INFINITY), 100, 0.05),
            Err(BoundUnavailable::NonFinite { .. })
        ));
        // One kept feature.
        let one = Mat::from_fn(2, 1, |i, _| i as f64 + 1.0);
        assert_eq!(
            data_driven_bound(&one, &cov(1.0)[..1], 100, 0.05),
            Err(BoundUnavailable::SingleFeature)
        );
    }
}
