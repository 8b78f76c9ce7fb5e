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
pub struct Inradius {
    /// `ρ̄`: 0 when the points' affine rank is below `q − 1`; `+∞` for `q = 1` (a single point:
    /// the weights are trivially exact).
    pub radius: f64,
    /// The affine rank of the `q` points was `< q − 1` (always when `d < q − 1`).
    pub degenerate: bool,
}

/// `ρ̄` of docs/method.md §6 for the `q` columns `ĝ_i` of `d` (`d × q`): for points in general position
/// the hull is a `(q−1)`-simplex with inradius `(q−1)·V_{q−1} / Σ_facets V_{q−2}`,
/// `V_m = √det(EᵀE)/m! = Π σ_i(E)/m!` with `E` the `m` edge vectors from one vertex (products
/// taken in log space). `q = 2`: half the segment length. If `σ_min(E) ≤ 1e-12·σ_max(E)` (or
/// `d < q − 1`) then `ρ̄ = 0`.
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
    // log-volume of the simplex with the given vertices (column indices).
    let log_volume = |vertices: &[usize]| -> Result<Option<f64>> {
        let m = vertices.len() - 1;
        if m == 0 {
            return Ok(Some(0.0)); // V_0 = 1
        }
        let v0 = vertices[0];
        let e = Mat::from_fn(rows, m, |i, j| d[(i, vertices[j + 1])] - d[(i, v0)]);
        let s = right_svd(e.as_ref())?.s;
        let (smax, smin) = (s[0], s[m - 1]);
        if smin <= AFFINE_RANK_TOL * smax {
            return Ok(None);
        }
        let log_fact: f64 = (1..=m).map(|k| (k as f64).ln()).sum();
        Ok(Some(s.iter().map(|x| x.ln()).sum::<f64>() - log_fact))
    };
    let all: Vec<usize> = (0..q).collect();
    let Some(log_v) = log_volume(&all)? else {
        return Ok(degenerate);
    };
    let mut facets = Vec::with_capacity(q);
    for j in 0..q {
        let verts: Vec<usize> = (0..q).filter(|&i| i != j).collect();
        match log_volume(&verts)? {
            Some(lv) => facets.push(lv),
            None => return Ok(degenerate),
        }
    }
    let lmax = facets.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let log_sum = lmax + facets.iter().map(|l| (l - lmax).exp()).sum::<f64>().ln();
    Ok(Inradius {
        radius: (q - 1) as f64 * (log_v - log_sum).exp(),
        degenerate: false,
    })
}

/// Theorem 2: `sqrt(2(1 − sqrt(1 − (ε̄/ρ̄)²)))` when `ε̄ < ρ̄`, else `√2` (the diameter of the
/// simplex). Evaluated as `sqrt(2x²/(1 + sqrt(1 − x²)))`, `x = ε̄/ρ̄`, which is exact for small
/// `x`. `ε̄ = 0` gives 0; `ρ̄ = ∞` (`q = 1`) gives 0.
pub fn theorem2_bound(epsilon_bar: f64, inradius: f64) -> f64 {
    if epsilon_bar <= 0.0 {
        return 0.0;
    }
    if epsilon_bar >= inradius || inradius.is_nan() {
        return std::f64::consts::SQRT_2;
    }
    let x = epsilon_bar / inradius;
    (2.0 * x * x / (1.0 + (1.0 - x * x).sqrt())).sqrt()
}

/// The bound for a Jacobian estimate with per-column error radii.
#[derive(Debug, Clone, Copy, PartialEq)]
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
        return Err(SolveError::InvalidParameter {
            name: "epsilons",
            reason: "every ε_i must be finite and >= 0".into(),
        });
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
        return Err(SolveError::InvalidParameter {
            name: "covariances",
            reason: "at least one covariance matrix is needed".into(),
        });
    }
    if n_episodes == 0 {
        return Err(SolveError::InvalidParameter {
            name: "n_episodes",
            reason: "must be at least 1".into(),
        });
    }
    if !(delta > 0.0 && delta < 1.0) {
        return Err(SolveError::InvalidParameter {
            name: "delta",
            reason: format!("must be in (0, 1), got {delta}"),
        });
    }
    covariances
        .iter()
        .map(|c| {
            if c.nrows() != c.ncols() {
                return Err(SolveError::InvalidParameter {
                    name: "covariances",
                    reason: format!("{} x {} is not square", c.nrows(), c.ncols()),
                });
            }
            check_finite(c.as_ref(), "a covariance matrix")?;
            let tr: f64 = (0..c.nrows()).map(|i| c[(i, i)]).sum();
            Ok((q as f64 * tr.max(0.0) / (n_episodes as f64 * delta)).sqrt())
        })
        .collect()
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

    #[test]
    fn bound_formula() {
        assert_eq!(theorem2_bound(0.0, 1.0), 0.0);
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
}
