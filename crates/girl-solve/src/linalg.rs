//! Small dense linear-algebra helpers on top of faer: full SVD with a stated relative rank
//! tolerance, null-space bases, least squares on an affine face of the simplex.

use faer::{Mat, MatRef};

use crate::{Result, SolveError};

/// Machine epsilon used in every relative rank test: `2.2e-16` (docs/method.md §4 step 4).
pub const RANK_EPS: f64 = 2.2e-16;

/// The singular values (non-increasing, `min(rows, cols)` of them) and the **full** right
/// singular basis `V` (`cols × cols`) of a matrix.
#[derive(Debug, Clone)]
pub(crate) struct RightSvd {
    pub s: Vec<f64>,
    pub v: Mat<f64>,
}

/// Full SVD of `m` (any shape, possibly with zero rows). With zero rows the singular values are
/// empty and `V = I`.
pub(crate) fn right_svd(m: MatRef<'_, f64>) -> Result<RightSvd> {
    let (r, c) = (m.nrows(), m.ncols());
    if r == 0 || c == 0 {
        return Ok(RightSvd {
            s: Vec::new(),
            v: Mat::identity(c, c),
        });
    }
    let svd = m
        .svd()
        .map_err(|e| SolveError::Decomposition(format!("SVD of a {r} x {c} matrix: {e:?}")))?;
    let sd = svd.S().column_vector();
    let s: Vec<f64> = (0..sd.nrows()).map(|i| sd[i]).collect();
    Ok(RightSvd {
        s,
        v: svd.V().to_owned(),
    })
}

/// Thin SVD `m = U S Vᵀ` (U: rows × p, V: cols × p, p = min(rows, cols)).
pub(crate) fn thin_svd(m: MatRef<'_, f64>) -> Result<(Mat<f64>, Vec<f64>, Mat<f64>)> {
    let (r, c) = (m.nrows(), m.ncols());
    let svd = m
        .thin_svd()
        .map_err(|e| SolveError::Decomposition(format!("SVD of a {r} x {c} matrix: {e:?}")))?;
    let sd = svd.S().column_vector();
    let s: Vec<f64> = (0..sd.nrows()).map(|i| sd[i]).collect();
    Ok((svd.U().to_owned(), s, svd.V().to_owned()))
}

/// Numerical rank `#{σ_i > max(rows, cols)·σ_max·eps}` (docs/method.md §4 step 4). `s` must be
/// non-increasing; an all-zero matrix has rank 0.
pub(crate) fn numerical_rank(s: &[f64], rows: usize, cols: usize, eps: f64) -> usize {
    let smax = s.first().copied().unwrap_or(0.0);
    let tol = rows.max(cols) as f64 * smax * eps;
    s.iter().filter(|&&x| x > tol).count()
}

/// Euclidean norm of a slice: the plain sum of squares, re-done with scaling only when it
/// overflows or underflows.
pub(crate) fn norm2(x: &[f64]) -> f64 {
    let ss: f64 = x.iter().map(|v| v * v).sum();
    if ss.is_finite() && ss > 1e-290 {
        return ss.sqrt();
    }
    let scale = x.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    if scale == 0.0 || !scale.is_finite() {
        return scale;
    }
    let ss: f64 = x.iter().map(|v| (v / scale) * (v / scale)).sum();
    scale * ss.sqrt()
}

/// `D ω` for a `d × q` matrix.
pub(crate) fn mat_vec(d: MatRef<'_, f64>, w: &[f64]) -> Vec<f64> {
    let mut out = vec![0.0; d.nrows()];
    for j in 0..d.ncols() {
        let wj = w[j];
        if wj == 0.0 {
            continue;
        }
        for i in 0..d.nrows() {
            out[i] += d[(i, j)] * wj;
        }
    }
    out
}

/// `Dᵀ v`.
pub(crate) fn mat_t_vec(d: MatRef<'_, f64>, v: &[f64]) -> Vec<f64> {
    (0..d.ncols())
        .map(|j| (0..d.nrows()).map(|i| d[(i, j)] * v[i]).sum())
        .collect()
}

/// The columns `cols` of `d`, in that order.
pub(crate) fn select_columns(d: MatRef<'_, f64>, cols: &[usize]) -> Mat<f64> {
    Mat::from_fn(d.nrows(), cols.len(), |i, j| d[(i, cols[j])])
}

/// Returns an error if any entry of `d` is not finite.
pub(crate) fn check_finite(d: MatRef<'_, f64>, what: &'static str) -> Result<()> {
    for j in 0..d.ncols() {
        for i in 0..d.nrows() {
            if !d[(i, j)].is_finite() {
                return Err(SolveError::NonFinite { what });
            }
        }
    }
    Ok(())
}

/// An orthonormal basis `Z` (`f × (f−1)`) of `{v ∈ R^f : 1ᵀv = 0}`: the last `f − 1` columns of
/// the Householder reflector that maps `1` to `−√f e₁`.
pub(crate) fn sum_zero_basis(f: usize) -> Mat<f64> {
    if f <= 1 {
        return Mat::zeros(f, 0);
    }
    let mut u = vec![1.0; f];
    u[0] += (f as f64).sqrt();
    let beta = 2.0 / u.iter().map(|x| x * x).sum::<f64>();
    Mat::from_fn(f, f - 1, |i, j| {
        let jj = j + 1;
        let delta = if i == jj { 1.0 } else { 0.0 };
        delta - beta * u[i] * u[jj]
    })
}

/// Result of [`face_least_squares`].
#[derive(Debug, Clone)]
pub(crate) struct FaceSolution {
    /// The minimizer on the affine face (length `f`, sums to 1).
    pub x: Vec<f64>,
    /// Whether `A Z` has full numerical column rank (the minimizer on the affine hull is unique).
    pub unique: bool,
}

/// Minimizes `‖A x‖²` over the affine set `{x ∈ R^f : 1ᵀx = 1}`, with `A = [D; √δ I]` (the
/// identity block only when `delta > 0`), by the null-space method `x = 1/f + Z y`, `Z` from
/// [`sum_zero_basis`], `y` the minimum-norm least-squares solution of `A Z y = −A 1/f` (so `x`
/// is also the minimum-`‖x‖₂` minimizer on the affine set, since `Z ⟂ 1`). Working on `D`
/// rather than on `DᵀD` keeps the error at `eps·cond(D)`.
pub(crate) fn face_least_squares(d: MatRef<'_, f64>, delta: f64) -> Result<FaceSolution> {
    let f = d.ncols();
    if f == 1 {
        return Ok(FaceSolution {
            x: vec![1.0],
            unique: true,
        });
    }
    let extra = if delta > 0.0 { f } else { 0 };
    let rows = d.nrows() + extra;
    let sd = delta.max(0.0).sqrt();
    let a = Mat::from_fn(rows, f, |i, j| {
        if i < d.nrows() {
            d[(i, j)]
        } else if i - d.nrows() == j {
            sd
        } else {
            0.0
        }
    });
    let z = sum_zero_basis(f);
    let az = &a * &z;
    let x0 = 1.0 / f as f64;
    let rhs: Vec<f64> = (0..rows)
        .map(|i| -(0..f).map(|j| a[(i, j)]).sum::<f64>() * x0)
        .collect();
    let (u, s, v) = thin_svd(az.as_ref())?;
    let rank = numerical_rank(&s, rows, f - 1, RANK_EPS);
    let mut y = vec![0.0; f - 1];
    for k in 0..rank {
        let coef: f64 = (0..rows).map(|i| u[(i, k)] * rhs[i]).sum::<f64>() / s[k];
        for j in 0..f - 1 {
            y[j] += v[(j, k)] * coef;
        }
    }
    let x: Vec<f64> = (0..f)
        .map(|i| x0 + (0..f - 1).map(|j| z[(i, j)] * y[j]).sum::<f64>())
        .collect();
    Ok(FaceSolution {
        x,
        unique: rank == f - 1,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn full_svd_of_a_wide_matrix_has_a_null_vector() {
        // 1 x 2 matrix: the full V is 2 x 2 and its last column spans the null space.
        let m = Mat::from_fn(1, 2, |_, j| [3.0, 4.0][j]);
        let r = right_svd(m.as_ref()).unwrap();
        assert_eq!(r.s.len(), 1);
        assert!((r.s[0] - 5.0).abs() < 1e-14);
        assert_eq!((r.v.nrows(), r.v.ncols()), (2, 2));
        let n = [r.v[(0, 1)], r.v[(1, 1)]];
        assert!((3.0 * n[0] + 4.0 * n[1]).abs() < 1e-14);
        assert_eq!(numerical_rank(&r.s, 1, 2, RANK_EPS), 1);
    }

    #[test]
    fn singular_values_are_non_increasing() {
        let m = Mat::from_fn(4, 3, |i, j| ((i * 3 + j) as f64).sin());
        let r = right_svd(m.as_ref()).unwrap();
        assert!(r.s.windows(2).all(|w| w[0] >= w[1]));
    }

    #[test]
    fn sum_zero_basis_is_orthonormal_and_orthogonal_to_ones() {
        for f in 2..6 {
            let z = sum_zero_basis(f);
            for a in 0..f - 1 {
                let s: f64 = (0..f).map(|i| z[(i, a)]).sum();
                assert!(s.abs() < 1e-14);
                for b in 0..f - 1 {
                    let dot: f64 = (0..f).map(|i| z[(i, a)] * z[(i, b)]).sum();
                    let want = if a == b { 1.0 } else { 0.0 };
                    assert!((dot - want).abs() < 1e-14);
                }
            }
        }
    }

    #[test]
    fn face_least_squares_matches_closed_form() {
        // D with invertible G: x = G⁻¹1 / 1ᵀG⁻¹1. For D = diag(1, 2): G = diag(1, 4),
        // G⁻¹1 = (1, 1/4), x = (0.8, 0.2).
        let d = Mat::from_fn(2, 2, |i, j| if i == j { [1.0, 2.0][i] } else { 0.0 });
        let s = face_least_squares(d.as_ref(), 0.0).unwrap();
        assert!(s.unique);
        assert!((s.x[0] - 0.8).abs() < 1e-15 && (s.x[1] - 0.2).abs() < 1e-15);
        // Duplicated column: not unique, minimum-norm member splits evenly.
        let d = Mat::from_fn(2, 3, |i, j| [[1.0, 1.0, 0.0], [0.0, 0.0, 2.0]][i][j]);
        let s = face_least_squares(d.as_ref(), 0.0).unwrap();
        assert!(!s.unique);
        assert!((s.x[0] - 0.4).abs() < 1e-14 && (s.x[1] - 0.4).abs() < 1e-14);
        assert!((s.x[2] - 0.2).abs() < 1e-14);
    }
}
