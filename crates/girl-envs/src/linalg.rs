//! Small dense helpers on top of faer: discounted Stein (Lyapunov) equations, spectral radius,
//! traces and structure tests.

use faer::{Mat, MatRef};

use crate::{EnvError, Result};

/// Maximum number of doubling steps in [`stein`]; 2^100 terms of the series.
const MAX_DOUBLINGS: usize = 100;

/// Solves the discounted Stein equation `X = S + γ GᵀXG` where `G = F` (`dual = false`) or
/// `G = Fᵀ` (`dual = true`, i.e. `X = S + γ F X Fᵀ`).
///
/// Smith's doubling: with `H₀ = √γ G`, `X₀ = S`, `X_{j+1} = X_j + H_jᵀ X_j H_j`,
/// `H_{j+1} = H_j²`, so `X_j = Σ_{k<2^j} γ^k (Gᵀ)^k S G^k`. It stops once `‖H_j‖_F² ≤ 1e-18`,
/// where the neglected tail `H_jᵀ X H_j` is below rounding. The caller must have checked
/// `√γ ρ(F) < 1`; `O(n³)` per doubling.
pub(crate) fn stein(
    f: MatRef<'_, f64>,
    gamma: f64,
    s: MatRef<'_, f64>,
    dual: bool,
) -> Result<Mat<f64>> {
    let sg = gamma.sqrt();
    let mut h = if dual {
        Mat::from_fn(f.nrows(), f.ncols(), |i, j| sg * f[(j, i)])
    } else {
        Mat::from_fn(f.nrows(), f.ncols(), |i, j| sg * f[(i, j)])
    };
    let mut x = s.to_owned();
    for _ in 0..MAX_DOUBLINGS {
        let hn2 = h.squared_norm_l2();
        if !hn2.is_finite() {
            break;
        }
        x = &x + h.transpose() * &x * &h;
        if hn2 <= 1e-18 {
            return Ok(x);
        }
        h = &h * &h;
    }
    Err(EnvError::Linalg(
        "the doubling iteration for the discounted Lyapunov equation did not converge \
         (closed loop at the stability limit)"
            .into(),
    ))
}

/// Spectral radius `ρ(F) = max |λ_i(F)|`.
pub(crate) fn spectral_radius(f: MatRef<'_, f64>) -> Result<f64> {
    if is_diagonal(f) {
        return Ok((0..f.nrows()).map(|i| f[(i, i)].abs()).fold(0.0, f64::max));
    }
    let eig = f
        .eigenvalues()
        .map_err(|e| EnvError::Linalg(format!("eigenvalues of A + BK: {e:?}")))?;
    Ok(eig.iter().map(|z| z.re.hypot(z.im)).fold(0.0, f64::max))
}

/// Whether `m` is square with all off-diagonal entries exactly zero.
pub(crate) fn is_diagonal(m: MatRef<'_, f64>) -> bool {
    m.nrows() == m.ncols()
        && (0..m.nrows()).all(|i| (0..m.ncols()).all(|j| i == j || m[(i, j)] == 0.0))
}

/// `tr(A B)` for `A` (`r × c`) and `B` (`c × r`) without forming the product.
pub(crate) fn trace_product(a: MatRef<'_, f64>, b: MatRef<'_, f64>) -> f64 {
    let mut t = 0.0;
    for i in 0..a.nrows() {
        for k in 0..a.ncols() {
            t += a[(i, k)] * b[(k, i)];
        }
    }
    t
}

/// `(M + Mᵀ)/2`.
pub(crate) fn symmetrized(m: &Mat<f64>) -> Mat<f64> {
    Mat::from_fn(m.nrows(), m.ncols(), |i, j| 0.5 * (m[(i, j)] + m[(j, i)]))
}

/// Whether every entry is finite.
pub(crate) fn all_finite(m: MatRef<'_, f64>) -> bool {
    (0..m.ncols()).all(|j| (0..m.nrows()).all(|i| m[(i, j)].is_finite()))
}

/// Frobenius norm.
pub(crate) fn frobenius(m: MatRef<'_, f64>) -> f64 {
    m.norm_l2()
}
