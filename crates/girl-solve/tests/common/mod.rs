//! Independent truths for the solver tests: the per-dimension closed form of the paper's
//! multi-objective LQR (docs/method.md §2, "With A = B = I the problem decouples per dimension"),
//! infinite and finite horizon, and small helpers.
#![allow(dead_code)]

use faer::Mat;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

pub const GAMMA: f64 = 0.9;
pub const EPS: f64 = 0.1;
pub const S0: f64 = -10.0;

/// Diagonal entry j of Q_r and R_r (docs/method.md §2).
fn qr_entries(r: usize, j: usize) -> (f64, f64) {
    if r == j {
        (1.0 - EPS, EPS)
    } else {
        (EPS, 1.0 - EPS)
    }
}

/// Optimal scalar gain for (Q, R) = (ε + (1−2ε)ω_j, (1−ε) − (1−2ε)ω_j), A = B = 1, discount γ,
/// from the closed-form root of γP² + ((1−γ)R − γQ)P − QR = 0.
pub fn optimal_gain(w: &[f64]) -> Vec<f64> {
    w.iter()
        .map(|&wj| {
            let q = EPS + (1.0 - 2.0 * EPS) * wj;
            let r = (1.0 - EPS) - (1.0 - 2.0 * EPS) * wj;
            let b = (1.0 - GAMMA) * r - GAMMA * q;
            let p = (-b + (b * b + 4.0 * GAMMA * q * r).sqrt()) / (2.0 * GAMMA);
            -GAMMA * p / (r + GAMMA * p)
        })
        .collect()
}

/// Exact infinite-horizon Jacobian D[j][r] = ∂J_r/∂k_j, s0 = −10·1, Σ = I:
/// J_r = −Σ_j [s0² P_{r,j} + (R_r(jj) + γP_{r,j})/(1−γ)], P_{r,j} = (a + k²b)/(1 − γ(1+k)²).
pub fn exact_jacobian_inf(k: &[f64]) -> Mat<f64> {
    let n = k.len();
    Mat::from_fn(n, n, |j, r| {
        let (a, b) = qr_entries(r, j);
        let kj = k[j];
        let den = 1.0 - GAMMA * (1.0 + kj) * (1.0 + kj);
        let num = a + kj * kj * b;
        let dp = (2.0 * kj * b * den + num * 2.0 * GAMMA * (1.0 + kj)) / (den * den);
        -(S0 * S0 + GAMMA / (1.0 - GAMMA)) * dp
    })
}

/// Exact finite-horizon (T steps) Jacobian by the recursion of docs/method.md §2, per dimension:
/// P⁽ʰ⁾ = a + k²b + γ(1+k)²P⁽ʰ⁻¹⁾, c⁽ʰ⁾ = b + γP⁽ʰ⁻¹⁾ + γc⁽ʰ⁻¹⁾, J = −Σ_j[s0²P⁽ᵀ⁾ + c⁽ᵀ⁾].
pub fn exact_jacobian_finite(k: &[f64], horizon: usize) -> Mat<f64> {
    let n = k.len();
    Mat::from_fn(n, n, |j, r| {
        let (a, b) = qr_entries(r, j);
        let kj = k[j];
        let (mut p, mut dp, mut dc) = (0.0f64, 0.0f64, 0.0f64);
        for _ in 0..horizon {
            let np = a + kj * kj * b + GAMMA * (1.0 + kj) * (1.0 + kj) * p;
            let ndp = 2.0 * kj * b + GAMMA * (2.0 * (1.0 + kj) * p + (1.0 + kj) * (1.0 + kj) * dp);
            let ndc = GAMMA * dp + GAMMA * dc;
            p = np;
            dp = ndp;
            dc = ndc;
        }
        -(S0 * S0 * dp + dc)
    })
}

/// Dirichlet(1) draw (normalized −log U), docs/method.md §7.2.
pub fn random_simplex(rng: &mut ChaCha8Rng, q: usize) -> Vec<f64> {
    let e: Vec<f64> = (0..q).map(|_| -(1.0 - rng.random::<f64>()).ln()).collect();
    let s: f64 = e.iter().sum();
    e.iter().map(|v| v / s).collect()
}

pub fn rng(seed: u64) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(seed)
}

pub fn linf(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .fold(0.0f64, |m, (x, y)| m.max((x - y).abs()))
}

pub fn mat(rows: &[&[f64]]) -> Mat<f64> {
    Mat::from_fn(rows.len(), rows[0].len(), |i, j| rows[i][j])
}

pub fn mat_vec(d: &Mat<f64>, w: &[f64]) -> Vec<f64> {
    (0..d.nrows())
        .map(|i| (0..d.ncols()).map(|j| d[(i, j)] * w[j]).sum())
        .collect()
}

pub fn norm2(v: &[f64]) -> f64 {
    v.iter().map(|x| x * x).sum::<f64>().sqrt()
}

pub fn assert_on_simplex(w: &[f64]) {
    assert!(w.iter().all(|v| *v >= 0.0 && v.is_finite()), "{w:?}");
    let s: f64 = w.iter().sum();
    assert!((s - 1.0).abs() < 1e-12, "sum {s}");
}

/// A random d × q Jacobian with D ω = 0 for the given ω (rank q − 1 when d ≥ q − 1).
pub fn jacobian_with_null(rng: &mut ChaCha8Rng, d: usize, w: &[f64]) -> Mat<f64> {
    let q = w.len();
    let a = Mat::from_fn(d, q, |_, _| rng.random::<f64>() * 2.0 - 1.0);
    let ww: f64 = w.iter().map(|x| x * x).sum();
    let aw = mat_vec(&a, w);
    Mat::from_fn(d, q, |i, j| a[(i, j)] - aw[i] * w[j] / ww)
}
