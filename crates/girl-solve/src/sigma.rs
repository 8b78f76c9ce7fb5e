//! Σ-GIRL (Ramponi et al., AISTATS 2020; docs/method.md §11.2–§11.3): GIRL's residual `D̂ω`
//! weighed by the inverse of its own covariance, with an asymptotic χ² test.
//!
//! `T(ω) = (D̂ω)ᵀ Σ(ω)⁻¹ (D̂ω)`, `Σ(ω) = Σ_r Σ_s ω_r ω_s Σ_rs = Cov(D̂ω)`, minimized over the
//! simplex. Numerator and `Σ(ω)` are both homogeneous of degree 2 in `ω`, so `T(cω) = T(ω)` for
//! `c > 0` and, by Euler's identity, `ωᵀ∇T(ω) = 0`: the minimum over the simplex is the minimum
//! over the whole non-negative orthant, any positive rescaling of a start is the same start, and
//! the gradient is tangent to the level sets through the origin. We minimize on the simplex by
//! the spectral projected gradient method (Birgin, Martínez & Raydan 2000: Barzilai–Borwein
//! steps, exact Euclidean projection, non-monotone Armijo line search), which converges to a
//! KKT point from any start; `T` is not convex, so several deterministic starts are run (PGIRL,
//! GIRL, the barycentre, every vertex) and each one's end point and stopping reason reported.

use faer::{Mat, MatRef};
use girl_gradient::{CovarianceEstimator, GradientSamples, JacobianCovariance};

use crate::chi2::chi_square_sf;
use crate::linalg::check_finite;
use crate::preprocess::{DroppedFeature, FeatureSelection, PreprocessOptions, preprocess_jacobian};
use crate::simplex::project_onto_simplex;
use crate::{Girl, Pgirl, Result, SolveError};

/// Pivot threshold of the Cholesky factorization of the equilibrated `Σ(ω)` (unit diagonal):
/// a pivot `≤ 1e-12` means `Σ(ω)` is singular to working precision.
const CHOLESKY_PIVOT_REL: f64 = 1e-12;

/// Digits the block sum may lose before `Σ(ω)` is re-formed from the per-episode vectors:
/// when `(Σ_r ω_r √(Σ_rr)_pp)² > 1e4·Σ(ω)_pp` for some `p`, rounding in the sum of
/// `ω_rω_sΣ_rs` is amplified more than `1e4` times.
const CANCELLATION_LIMIT: f64 = 1e4;

/// Centred per-episode vectors `X` (`N × dk`) of a factored covariance
/// `Σ(ω) = a·X(ω)ᵀX(ω) + b‖ω‖²I`, `X(ω) = Σ_r ω_r X_r`.
#[derive(Debug, Clone)]
struct Factor {
    x: Mat<f64>,
    a: f64,
    b: f64,
}

/// The Σ-GIRL objective of one agent on a set of kept features: `D̂` (`d × k`) and the
/// covariance of `vec(D̂)`, with an optional relative ridge `κ`.
///
/// `Σ(ω)` is formed from the blocks (`O(k²d²)`: the lower triangles of `Σ_rr` and
/// `Σ_rs + Σ_sr`, `r < s`, stored packed), and re-formed from the per-episode vectors
/// (`O(Nd²)`, no cancellation) when the covariance has a factored form (sample, Ledoit–Wolf) and
/// the block sum cancels by more than a factor `1e4` (features that nearly cancel episode by
/// episode); then it is equilibrated, `Σ̃ = SΣS` with `S = diag(Σ(ω))^{−1/2}` (`T` is
/// invariant under any change of parameter basis, so this changes nothing but the conditioning),
/// and the ridge is `κ` on the unit diagonal of `Σ̃`, i.e. `Σ(ω) + κ·Diag(Σ(ω))` (homogeneous of
/// degree 2 like `Σ(ω)`, so `T` stays scale-invariant).
#[derive(Debug, Clone)]
pub struct SigmaObjective {
    d: usize,
    k: usize,
    jacobian: Mat<f64>,
    /// Packed lower triangles (column-major, column `c` holding rows `c..d`) of `S_rr = Σ_rr`
    /// and `S_rs = Σ_rs + Σ_sr` (`r < s`), pair `(r, s)` at `pair[r·k + s]·tri`,
    /// `tri = d(d+1)/2`: `Σ(ω) = Σ_{r≤s} ω_rω_s S_rs`, half the work of the `k²` full blocks.
    pairs: Vec<f64>,
    /// Index of the pair `(min(r, s), max(r, s))` at `r·k + s`.
    pair: Vec<usize>,
    /// `√(Σ_rr)_pp` at index `r·d + p`.
    block_sd: Vec<f64>,
    factor: Option<Factor>,
    cancellation_limit: f64,
    ridge: f64,
}

/// Reusable buffers of one evaluation.
#[derive(Debug, Clone)]
pub(crate) struct Scratch {
    sigma: Vec<f64>,
    g: Vec<f64>,
    z: Vec<f64>,
    scale: Vec<f64>,
    xw: Mat<f64>,
    gram: Mat<f64>,
    u: Vec<f64>,
    quad: Vec<f64>,
    done: Vec<bool>,
}

impl Default for Scratch {
    fn default() -> Self {
        Self {
            sigma: Vec::new(),
            g: Vec::new(),
            z: Vec::new(),
            scale: Vec::new(),
            xw: Mat::zeros(0, 0),
            gram: Mat::zeros(0, 0),
            u: Vec::new(),
            quad: Vec::new(),
            done: Vec::new(),
        }
    }
}

impl SigmaObjective {
    /// The objective on the features `kept` (original indices) of `jacobian` (`d × q`), with the
    /// matching part of `covariance`, and relative ridge `ridge ≥ 0`.
    ///
    /// Errors: dimensions disagreeing ([`SolveError::FeatureCountMismatch`]), non-finite
    /// Jacobian, an index of `kept` out of range or `kept` empty
    /// ([`SolveError::InvalidParameter`]).
    pub fn new(
        jacobian: MatRef<'_, f64>,
        covariance: &JacobianCovariance,
        kept: &[usize],
        ridge: f64,
    ) -> Result<Self> {
        check_finite(jacobian, "the Jacobian")?;
        let (d, q) = (jacobian.nrows(), jacobian.ncols());
        if covariance.n_features() != q {
            return Err(SolveError::FeatureCountMismatch {
                what: "covariance of vec(D)",
                expected: q,
                found: covariance.n_features(),
            });
        }
        if covariance.n_params() != d {
            return Err(SolveError::InvalidParameter(
                girl_mdp::InvalidParameter::without_value(
                    "covariance",
                    format!(
                        "the covariance is for d = {} parameters, the Jacobian has {d} rows",
                        covariance.n_params()
                    ),
                ),
            ));
        }
        if kept.is_empty() || kept.iter().any(|&r| r >= q) {
            return Err(SolveError::InvalidParameter(
                girl_mdp::InvalidParameter::without_value(
                    "kept",
                    format!("must be non-empty indices below {q}, got {kept:?}"),
                ),
            ));
        }
        if !(ridge.is_finite() && ridge >= 0.0) {
            return Err(SolveError::InvalidParameter(
                girl_mdp::InvalidParameter::without_value(
                    "ridge",
                    format!("must be finite and >= 0, got {ridge}"),
                ),
            ));
        }
        let k = kept.len();
        let jac = Mat::from_fn(d, k, |p, a| jacobian[(p, kept[a])]);
        let column = |j: usize| kept[j / d] * d + j % d;
        let factor = covariance.factor().map(|f| {
            let x = f.centred();
            Factor {
                x: Mat::from_fn(x.nrows(), d * k, |i, j| x[(i, column(j))]),
                a: f.scale(),
                b: f.identity(),
            }
        });
        let full = covariance.matrix();
        let entry = |i: usize, j: usize| full[(column(i), column(j))];
        let tri = d * (d + 1) / 2;
        let mut pair = vec![0; k * k];
        let mut pairs = Vec::with_capacity(k * (k + 1) / 2 * tri);
        for r in 0..k {
            for s in r..k {
                pair[r * k + s] = pairs.len() / tri;
                pair[s * k + r] = pairs.len() / tri;
                for c in 0..d {
                    for p in c..d {
                        pairs.push(if r == s {
                            entry(r * d + p, r * d + c)
                        } else {
                            entry(r * d + p, s * d + c) + entry(s * d + p, r * d + c)
                        });
                    }
                }
            }
        }
        let block_sd = (0..d * k).map(|j| entry(j, j).max(0.0).sqrt()).collect();
        Ok(Self {
            d,
            k,
            jacobian: jac,
            pairs,
            pair,
            block_sd,
            factor,
            cancellation_limit: CANCELLATION_LIMIT,
            ridge,
        })
    }

    /// Number of policy parameters `d`.
    pub fn n_params(&self) -> usize {
        self.d
    }

    /// Number of features `k` the objective is defined on.
    pub fn n_features(&self) -> usize {
        self.k
    }

    /// A copy with relative ridge `ridge`.
    pub fn with_ridge(&self, ridge: f64) -> Self {
        Self {
            ridge,
            ..self.clone()
        }
    }

    /// A copy that always forms `Σ(ω)` from the per-episode vectors when it can (tests).
    #[cfg(test)]
    fn always_factored(&self) -> Self {
        Self {
            cancellation_limit: 0.0,
            ..self.clone()
        }
    }

    /// `T(ω)` (any `ω ≥ 0`, `ω ≠ 0`, length `k`), or `None` when `Σ(ω)` (with the ridge) is not
    /// positive definite.
    pub fn value(&self, w: &[f64]) -> Option<f64> {
        self.eval(w, None, &mut Scratch::default())
    }

    /// `T(ω)` and its gradient `∂T/∂ω_r = 2 D_rᵀz − zᵀ(∂Σ̂/∂ω_r)z`, `z = Σ̂(ω)⁻¹D̂ω`,
    /// `Σ̂ = Σ + κ·Diag(Σ)`, `∂Σ/∂ω_r = Σ_s ω_s (Σ_rs + Σ_sr)`; `None` when `Σ̂(ω)` is not
    /// positive definite.
    pub fn value_and_gradient(&self, w: &[f64]) -> Option<(f64, Vec<f64>)> {
        let mut grad = vec![0.0; self.k];
        let f = self.eval(w, Some(&mut grad), &mut Scratch::default())?;
        Some((f, grad))
    }

    pub(crate) fn eval(&self, w: &[f64], grad: Option<&mut [f64]>, s: &mut Scratch) -> Option<f64> {
        let (d, k) = (self.d, self.k);
        debug_assert_eq!(w.len(), k);
        s.g.clear();
        s.g.resize(d, 0.0);
        for (a, &wa) in w.iter().enumerate() {
            if wa != 0.0 {
                for p in 0..d {
                    s.g[p] += wa * self.jacobian[(p, a)];
                }
            }
        }
        // Lower triangle of Σ(ω) = Σ_{a≤b} ω_aω_b S_ab (the upper one is never read).
        s.sigma.clear();
        s.sigma.resize(d * d, 0.0);
        let tri = d * (d + 1) / 2;
        for (a, &wa) in w.iter().enumerate() {
            for (b, &wb) in w.iter().enumerate().skip(a) {
                let c = wa * wb;
                if c == 0.0 {
                    continue;
                }
                let packed = &self.pairs[self.pair[a * k + b] * tri..][..tri];
                let mut start = 0;
                for col in 0..d {
                    let len = d - col;
                    let src = &packed[start..start + len];
                    let dst = &mut s.sigma[col * d + col..(col + 1) * d];
                    for (x, &v) in dst.iter_mut().zip(src) {
                        *x += c * v;
                    }
                    start += len;
                }
            }
        }
        let cancels = (0..d).any(|p| {
            let bound: f64 = (0..k).map(|r| w[r].abs() * self.block_sd[r * d + p]).sum();
            !(bound * bound <= self.cancellation_limit * s.sigma[p * d + p])
        });
        let factor = self.factor.as_ref().filter(|_| cancels);
        if let Some(Factor { x, a, b }) = factor {
            let n = x.nrows();
            if s.xw.nrows() != n || s.xw.ncols() != d {
                s.xw = Mat::zeros(n, d);
                s.gram = Mat::zeros(d, d);
            }
            s.xw.fill(0.0);
            for (r, &wr) in w.iter().enumerate() {
                if wr == 0.0 {
                    continue;
                }
                for p in 0..d {
                    let src = x.col(r * d + p);
                    let dst = s.xw.col_mut(p);
                    for (o, &v) in dst.iter_mut().zip(src.iter()) {
                        *o += wr * v;
                    }
                }
            }
            faer::linalg::matmul::matmul(
                s.gram.as_mut(),
                faer::Accum::Replace,
                s.xw.transpose(),
                s.xw.as_ref(),
                *a,
                faer::Par::Seq,
            );
            let ww: f64 = w.iter().map(|v| v * v).sum();
            for col in 0..d {
                for row in 0..d {
                    s.sigma[col * d + row] = s.gram[(row, col)];
                }
                s.sigma[col * d + col] += b * ww;
            }
        }
        // Equilibrate: Σ̃ = SΣS, S = diag(Σ)^{-1/2}; ridge κ on the unit diagonal.
        s.scale.clear();
        for p in 0..d {
            let v = s.sigma[p * d + p];
            if !(v > 0.0 && v.is_finite()) {
                return None;
            }
            s.scale.push(1.0 / v.sqrt());
        }
        for col in 0..d {
            let sc = s.scale[col];
            for (x, &sr) in s.sigma[col * d + col..(col + 1) * d]
                .iter_mut()
                .zip(&s.scale[col..])
            {
                *x *= sr * sc;
            }
            s.sigma[col * d + col] = 1.0 + self.ridge;
        }
        cholesky_in_place(&mut s.sigma, d)?;
        s.z.clear();
        s.z.extend(s.g.iter().zip(&s.scale).map(|(g, sc)| g * sc));
        cholesky_solve(&s.sigma, d, &mut s.z);
        let f: f64 =
            s.g.iter()
                .zip(&s.scale)
                .zip(&s.z)
                .map(|((g, sc), z)| g * sc * z)
                .sum();
        if !f.is_finite() {
            return None;
        }
        let Some(grad) = grad else {
            return Some(f);
        };
        // z = S z̃ = Σ̂⁻¹ g.
        for (z, sc) in s.z.iter_mut().zip(&s.scale) {
            *z *= sc;
        }
        let kappa = self.ridge;
        match factor {
            None => {
                // Q_ab = zᵀS_ab z for every pair with a non-zero weight on either side; then
                // Σ_s ω_s zᵀΣ_rs z = ω_r Q_rr + ½ Σ_{s≠r} ω_s Q_rs (Σ_rs = Σ_srᵀ).
                let tri = d * (d + 1) / 2;
                let n_pairs = k * (k + 1) / 2;
                s.quad.clear();
                s.quad.resize(n_pairs, 0.0);
                s.done.clear();
                s.done.resize(n_pairs, false);
                for a in 0..k {
                    for b in a..k {
                        let i = self.pair[a * k + b];
                        if w[a] == 0.0 && w[b] == 0.0 || s.done[i] {
                            continue;
                        }
                        s.done[i] = true;
                        let packed = &self.pairs[i * tri..][..tri];
                        let mut start = 0;
                        let mut q = 0.0;
                        for col in 0..d {
                            let len = d - col;
                            let zc = s.z[col];
                            let v = dot(&packed[start..start + len], &s.z[col..]);
                            q += zc * (2.0 * v - packed[start] * zc);
                            start += len;
                        }
                        s.quad[i] = q;
                    }
                }
                for (r, gr) in grad.iter_mut().enumerate() {
                    let dz = (0..d).map(|p| self.jacobian[(p, r)] * s.z[p]).sum::<f64>();
                    let mut quad = 0.0;
                    for (b, &wb) in w.iter().enumerate() {
                        if wb != 0.0 {
                            let qrb = s.quad[self.pair[r * k + b]];
                            quad += if b == r { wb * qrb } else { 0.5 * wb * qrb };
                        }
                    }
                    let mut diag = 0.0;
                    if kappa > 0.0 {
                        for p in 0..d {
                            // (∂Σ/∂ω_r)_pp = 2 Σ_b ω_b (Σ_rb)_pp
                            // (p, p) is the first entry of packed column p.
                            let at = d * p - p * p.saturating_sub(1) / 2;
                            let dpp: f64 = (0..k)
                                .map(|b| {
                                    let v = self.pairs[self.pair[r * k + b] * tri + at];
                                    if b == r { w[b] * v } else { 0.5 * w[b] * v }
                                })
                                .sum();
                            diag += s.z[p] * s.z[p] * dpp;
                        }
                    }
                    *gr = 2.0 * dz - 2.0 * quad - 2.0 * kappa * diag;
                }
            }
            Some(Factor { x, a, b }) => {
                let n = x.nrows();
                // u = X(ω) z
                s.u.clear();
                s.u.resize(n, 0.0);
                for p in 0..d {
                    let zp = s.z[p];
                    for (ui, &v) in s.u.iter_mut().zip(s.xw.col(p).iter()) {
                        *ui += zp * v;
                    }
                }
                let zz: f64 = s.z.iter().map(|v| v * v).sum();
                for (r, gr) in grad.iter_mut().enumerate() {
                    let mut dz = 0.0;
                    let mut quad = 0.0; // (X_r z)·u
                    let mut diag = 0.0;
                    for p in 0..d {
                        dz += self.jacobian[(p, r)] * s.z[p];
                        let xr = x.col(r * d + p).try_as_col_major().expect("contiguous");
                        let xr = xr.as_slice();
                        quad += s.z[p] * dot(xr, &s.u);
                        if kappa > 0.0 {
                            let xw = s.xw.col(p).try_as_col_major().expect("contiguous");
                            let dot_w = dot(xr, xw.as_slice());
                            // (∂Σ/∂ω_r)_pp = 2a (X_r)_{·p}·X(ω)_{·p} + 2bω_r
                            diag += s.z[p] * s.z[p] * (a * dot_w + b * w[r]);
                        }
                    }
                    *gr = 2.0 * dz - 2.0 * (a * quad + b * w[r] * zz) - 2.0 * kappa * diag;
                }
            }
        }
        Some(f)
    }
}

/// In-place Cholesky `A = LLᵀ` of a column-major `n × n` matrix with unit-scale diagonal (lower
/// triangle used and overwritten by `L`); `None` when a pivot is `≤ CHOLESKY_PIVOT_REL` or not
/// finite.
///
/// Left-looking by columns: column `j` is updated by `a[j.., j] −= L[j, m]·L[j.., m]` for every
/// `m < j`, contiguous multiply-adds the compiler vectorizes (the dot-product form, strided along
/// rows, was most of an evaluation's time at `d = 50`). A fixed order: the result does not
/// depend on the machine or the number of threads.
fn cholesky_in_place(a: &mut [f64], n: usize) -> Option<()> {
    for j in 0..n {
        let (left, right) = a.split_at_mut(j * n);
        let col = &mut right[j..n];
        for m in 0..j {
            let lm = &left[m * n + j..m * n + n];
            let ljm = lm[0];
            if ljm != 0.0 {
                for (x, &l) in col.iter_mut().zip(lm) {
                    *x -= ljm * l;
                }
            }
        }
        let pivot = col[0];
        if !(pivot > CHOLESKY_PIVOT_REL) {
            return None;
        }
        let ljj = pivot.sqrt();
        col[0] = ljj;
        let inv = 1.0 / ljj;
        for x in &mut col[1..] {
            *x *= inv;
        }
    }
    Some(())
}

/// `Σ_i a_i b_i` with four partial sums (a fixed association, so deterministic, and not bound
/// by the latency of one chain of additions).
fn dot(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len().min(b.len());
    let (a, b) = (&a[..n], &b[..n]);
    let mut acc = [0.0f64; 4];
    let chunks = n / 4;
    for c in 0..chunks {
        let (x, y) = (&a[4 * c..4 * c + 4], &b[4 * c..4 * c + 4]);
        for l in 0..4 {
            acc[l] += x[l] * y[l];
        }
    }
    let mut tail = 0.0;
    for i in 4 * chunks..n {
        tail += a[i] * b[i];
    }
    (acc[0] + acc[1]) + (acc[2] + acc[3]) + tail
}

/// Solves `LLᵀx = b` in place (`L` from [`cholesky_in_place`]): forward substitution by columns
/// (contiguous multiply-adds), back substitution by dot products along the columns of `L`.
fn cholesky_solve(l: &[f64], n: usize, x: &mut [f64]) {
    for j in 0..n {
        let xj = x[j] / l[j * n + j];
        x[j] = xj;
        if xj != 0.0 {
            for (xi, &lij) in x[j + 1..n].iter_mut().zip(&l[j * n + j + 1..j * n + n]) {
                *xi -= lij * xj;
            }
        }
    }
    for i in (0..n).rev() {
        let v = x[i] - dot(&l[i * n + i + 1..i * n + n], &x[i + 1..n]);
        x[i] = v / l[i * n + i];
    }
}

/// Why one projected-gradient run stopped (serialized as its [`name`](Self::name)).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize))]
#[cfg_attr(feature = "serde", serde(rename_all = "kebab-case"))]
#[non_exhaustive]
pub enum SigmaTermination {
    /// The projected gradient `‖Π_Δ(ω − ∇T) − ω‖_∞` fell below
    /// `gradient_tolerance·max(1, T)`: a KKT point.
    ProjectedGradient,
    /// `T` decreased by less than `objective_tolerance·max(1, T)` over 5 consecutive accepted
    /// steps.
    ObjectiveStalled,
    /// The line search could not decrease `T` along the projected direction (to working
    /// precision): stationary up to rounding.
    LineSearchFailed,
    /// `max_iterations` reached; the last iterate is returned.
    IterationLimit,
}

impl SigmaTermination {
    /// `projected-gradient`, `objective-stalled`, `line-search-failed`, `iteration-limit`.
    pub fn name(self) -> &'static str {
        match self {
            SigmaTermination::ProjectedGradient => "projected-gradient",
            SigmaTermination::ObjectiveStalled => "objective-stalled",
            SigmaTermination::LineSearchFailed => "line-search-failed",
            SigmaTermination::IterationLimit => "iteration-limit",
        }
    }
}

/// Where a start came from (serialized as its `Display` form: `pgirl`, `girl`, `barycenter`,
/// `vertex 2`, `given`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StartOrigin {
    /// PGIRL's weights on `D̂` (docs/method.md §4).
    Pgirl,
    /// GIRL's weights (`x = 2`) on `D̂` (docs/method.md §5).
    Girl,
    /// The barycentre `1/k`.
    Barycenter,
    /// The vertex `e_r` (original feature index).
    Vertex(usize),
    /// Given by the caller (the clustering's warm starts).
    Given,
}

impl std::fmt::Display for StartOrigin {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            StartOrigin::Pgirl => f.write_str("pgirl"),
            StartOrigin::Girl => f.write_str("girl"),
            StartOrigin::Barycenter => f.write_str("barycenter"),
            StartOrigin::Vertex(r) => write!(f, "vertex {r}"),
            StartOrigin::Given => f.write_str("given"),
        }
    }
}

#[cfg(feature = "serde")]
impl serde::Serialize for StartOrigin {
    fn serialize<S: serde::Serializer>(&self, s: S) -> std::result::Result<S::Ok, S::Error> {
        s.collect_str(self)
    }
}

/// One start of the multi-start search and where it ended.
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize))]
pub struct SigmaStart {
    /// Where the start came from.
    pub origin: StartOrigin,
    /// The start on the simplex (length `q`, dropped features 0).
    pub start: Vec<f64>,
    /// The end point (length `q`).
    pub end: Vec<f64>,
    /// `T` at the end point.
    pub objective: f64,
    /// Accepted steps.
    pub iterations: usize,
    /// Why it stopped.
    pub termination: SigmaTermination,
}

/// The asymptotic χ² test of "the expert is optimal for some reward in the span of the kept
/// features" (docs/method.md §11.3).
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize))]
pub struct ChiSquareTest {
    /// `d − (k − 1)`, `k` kept features (may be `≤ 0`, then the test is not applicable).
    pub dof: i64,
    /// `P(χ²_dof > T)`; `None` when not applicable.
    pub p_value: Option<f64>,
    /// Why the test is not applicable, when it is not.
    pub not_applicable: Option<String>,
}

/// Σ-GIRL's output.
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize))]
pub struct SigmaGirlResult {
    /// `ω ∈ Δ^{q−1}` minimizing `T`, dropped features at 0.
    pub weights: Vec<f64>,
    /// The statistic `T = min_ω T(ω)`.
    pub statistic: f64,
    /// The χ² test.
    pub test: ChiSquareTest,
    /// Every start and its end point, in the order run (PGIRL, GIRL, barycentre, vertices).
    pub starts: Vec<SigmaStart>,
    /// Features kept by the pre-processing of docs/method.md §4 step 2b (on `D̂`).
    pub kept: Vec<usize>,
    /// Features dropped, with the rule.
    pub dropped: Vec<DroppedFeature>,
    /// The relative ridge `κ` added to `Σ(ω)` (`0` when none was needed).
    pub ridge: f64,
    /// Notes: ridge, boundary solution, starts that failed.
    pub warnings: Vec<String>,
}

/// Options of the projected-gradient runs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct SpgOptions {
    pub max_iterations: usize,
    pub gradient_tolerance: f64,
    pub objective_tolerance: f64,
}

pub(crate) struct SpgOutcome {
    pub w: Vec<f64>,
    pub f: f64,
    pub iterations: usize,
    pub termination: SigmaTermination,
}

/// Spectral projected gradient on the simplex (non-monotone over the last 10 values, Armijo
/// constant `1e-4`, BB step clamped to `[1e-30, 1e30]`). `eval` returns `T` and fills the
/// gradient, or `None` when undefined (the line search then backtracks). `None` when `eval`
/// fails at the start.
pub(crate) fn spg<F>(mut eval: F, start: &[f64], opt: &SpgOptions) -> Option<SpgOutcome>
where
    F: FnMut(&[f64], &mut [f64]) -> Option<f64>,
{
    const MEMORY: usize = 10;
    const ARMIJO: f64 = 1e-4;
    let k = start.len();
    let mut x = project_onto_simplex(start);
    let mut g = vec![0.0; k];
    let mut f = eval(&x, &mut g)?;
    let mut history = vec![f];
    let mut gn = vec![0.0; k];
    let pg_norm = |x: &[f64], g: &[f64]| -> f64 {
        let z: Vec<f64> = x.iter().zip(g).map(|(a, b)| a - b).collect();
        project_onto_simplex(&z)
            .iter()
            .zip(x)
            .fold(0.0f64, |m, (p, a)| m.max((p - a).abs()))
    };
    let mut pg = pg_norm(&x, &g);
    let mut alpha = if pg > 0.0 { 1.0 / pg } else { 1.0 };
    let mut stalled = 0;
    for it in 0..opt.max_iterations {
        if pg <= opt.gradient_tolerance * f.max(1.0) {
            return Some(SpgOutcome {
                w: x,
                f,
                iterations: it,
                termination: SigmaTermination::ProjectedGradient,
            });
        }
        let trial: Vec<f64> = x.iter().zip(&g).map(|(a, b)| a - alpha * b).collect();
        let dir: Vec<f64> = project_onto_simplex(&trial)
            .iter()
            .zip(&x)
            .map(|(p, a)| p - a)
            .collect();
        let slope: f64 = dir.iter().zip(&g).map(|(a, b)| a * b).sum();
        let fmax = history.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let mut lambda = 1.0;
        let accepted = loop {
            let xn: Vec<f64> = x
                .iter()
                .zip(&dir)
                .map(|(a, b)| (a + lambda * b).max(0.0))
                .collect();
            if let Some(fnew) = eval(&xn, &mut gn)
                && fnew <= fmax + ARMIJO * lambda * slope
            {
                break Some((xn, fnew));
            }
            lambda *= 0.5;
            if lambda < 1e-20 || !(slope < 0.0) {
                break None;
            }
        };
        let Some((xn, fnew)) = accepted else {
            return Some(SpgOutcome {
                w: x,
                f,
                iterations: it,
                termination: SigmaTermination::LineSearchFailed,
            });
        };
        let mut sty = 0.0;
        let mut sts = 0.0;
        for a in 0..k {
            let s = xn[a] - x[a];
            sty += s * (gn[a] - g[a]);
            sts += s * s;
        }
        alpha = if sty > 0.0 {
            (sts / sty).clamp(1e-30, 1e30)
        } else {
            1e30f64.min(alpha * 10.0)
        };
        if f - fnew <= opt.objective_tolerance * f.max(1.0) {
            stalled += 1;
        } else {
            stalled = 0;
        }
        x = xn;
        f = fnew;
        std::mem::swap(&mut g, &mut gn);
        history.push(f);
        if history.len() > MEMORY {
            history.remove(0);
        }
        pg = pg_norm(&x, &g);
        if stalled >= 5 {
            return Some(SpgOutcome {
                w: x,
                f,
                iterations: it + 1,
                termination: SigmaTermination::ObjectiveStalled,
            });
        }
    }
    Some(SpgOutcome {
        w: x,
        f,
        iterations: opt.max_iterations,
        termination: SigmaTermination::IterationLimit,
    })
}

/// Σ-GIRL (docs/method.md §11.2): `ω = argmin_{ω ∈ Δ} (D̂ω)ᵀ Σ(ω)⁻¹ (D̂ω)` on the features kept
/// by the pre-processing of §4 step 2b, multi-start spectral projected gradient (see the module
/// documentation), and the χ² test of §11.3.
///
/// Singular `Σ(ω)`: the search first runs without regularization; if `Σ(ω)` is not positive
/// definite at any point it is rerun from scratch with the ridge
/// `Σ(ω) + κ·Diag(Σ(ω))` (`κ = ridge`, default `1e-8`), a warning is added and the test is
/// flagged not applicable.
#[derive(Debug, Clone, PartialEq)]
pub struct SigmaGirl {
    preprocess: PreprocessOptions,
    ridge: f64,
    spg: SpgOptions,
    covariance: CovarianceEstimator,
}

impl Default for SigmaGirl {
    fn default() -> Self {
        Self::new()
    }
}

impl SigmaGirl {
    /// Defaults: ridge `1e-8`, at most 2000 steps per start, projected-gradient tolerance
    /// `1e-9·max(1, T)`, objective tolerance `1e-14·max(1, T)`, the sample covariance of
    /// `vec(D̂)` when [`IrlProblem`](crate::IrlProblem) or
    /// [`GradientProblem`](crate::GradientProblem) estimates it.
    pub fn new() -> Self {
        Self {
            preprocess: PreprocessOptions::default(),
            ridge: 1e-8,
            spg: SpgOptions {
                max_iterations: 2000,
                gradient_tolerance: 1e-9,
                objective_tolerance: 1e-14,
            },
            covariance: CovarianceEstimator::Sample,
        }
    }

    /// How [`IrlProblem`](crate::IrlProblem) and [`GradientProblem`](crate::GradientProblem)
    /// estimate the covariance of `vec(D̂)` for this solver (docs/method.md §11.1; default
    /// [`CovarianceEstimator::Sample`]). [`solve`](Self::solve) takes the covariance itself and
    /// [`solve_samples`](Self::solve_samples) its estimator explicitly.
    pub fn covariance(mut self, estimator: CovarianceEstimator) -> Self {
        self.covariance = estimator;
        self
    }

    /// The covariance estimator set by [`covariance`](Self::covariance).
    pub fn covariance_estimator(&self) -> CovarianceEstimator {
        self.covariance
    }

    /// The pre-processing options (docs/method.md §4 step 2b).
    pub(crate) fn preprocess(&self) -> &PreprocessOptions {
        &self.preprocess
    }

    /// The pre-processing tolerances (docs/method.md §4 step 2b).
    pub fn preprocess_options(mut self, options: PreprocessOptions) -> Self {
        self.preprocess = options;
        self
    }

    /// The relative ridge `κ` used when `Σ(ω)` is singular.
    pub fn ridge(mut self, ridge: f64) -> Self {
        self.ridge = ridge;
        self
    }

    /// Maximum accepted steps per start.
    pub fn max_iterations(mut self, n: usize) -> Self {
        self.spg.max_iterations = n;
        self
    }

    /// Projected-gradient tolerance (relative to `max(1, T)`).
    pub fn gradient_tolerance(mut self, tol: f64) -> Self {
        self.spg.gradient_tolerance = tol;
        self
    }

    fn check(&self) -> Result<()> {
        if !(self.ridge.is_finite() && self.ridge > 0.0) {
            return Err(SolveError::InvalidParameter(
                girl_mdp::InvalidParameter::without_value(
                    "ridge",
                    format!("must be finite and > 0, got {}", self.ridge),
                ),
            ));
        }
        if self.spg.max_iterations == 0 {
            return Err(SolveError::InvalidParameter(
                girl_mdp::InvalidParameter::without_value("max_iterations", "must be at least 1"),
            ));
        }
        for (name, v) in [
            ("gradient_tolerance", self.spg.gradient_tolerance),
            ("objective_tolerance", self.spg.objective_tolerance),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(SolveError::InvalidParameter(
                    girl_mdp::InvalidParameter::new(name, v, "must be finite and >= 0"),
                ));
            }
        }
        Ok(())
    }

    /// Σ-GIRL on per-episode samples: `D̂ = samples.mean()` and the covariance by `estimator`.
    pub fn solve_samples(
        &self,
        samples: &GradientSamples,
        estimator: CovarianceEstimator,
    ) -> Result<SigmaGirlResult> {
        let covariance = samples.covariance(estimator)?;
        self.solve(&samples.mean(), &covariance)
    }

    /// Σ-GIRL on a Jacobian estimate `D̂` (`d × q`) and the covariance of `vec(D̂)`, on the
    /// features kept by the pre-processing of docs/method.md §4 step 2b applied to `D̂`.
    pub fn solve(
        &self,
        jacobian: &Mat<f64>,
        covariance: &JacobianCovariance,
    ) -> Result<SigmaGirlResult> {
        self.check()?;
        check_finite(jacobian.as_ref(), "the Jacobian")?;
        let selection = preprocess_jacobian(jacobian.as_ref(), &self.preprocess)?;
        self.solve_selected(jacobian, covariance, selection)
    }

    /// Σ-GIRL with a feature selection computed beforehand (e.g.
    /// [`preprocess_dataset`](crate::preprocess_dataset) on the demonstrations `D̂` came from,
    /// §4 step 2a): the features it drops get weight 0 and do not count in the degrees of
    /// freedom (§11.3).
    ///
    /// Errors: as [`solve`](Self::solve); a selection that does not fit `q` features
    /// ([`SolveError::InvalidParameter`]) or keeps none ([`SolveError::AllFeaturesDropped`]).
    pub fn solve_with_selection(
        &self,
        jacobian: &Mat<f64>,
        covariance: &JacobianCovariance,
        selection: &FeatureSelection,
    ) -> Result<SigmaGirlResult> {
        self.check()?;
        check_finite(jacobian.as_ref(), "the Jacobian")?;
        selection.check_against(jacobian.ncols())?;
        self.solve_selected(jacobian, covariance, selection.clone())
    }

    fn solve_selected(
        &self,
        jacobian: &Mat<f64>,
        covariance: &JacobianCovariance,
        selection: FeatureSelection,
    ) -> Result<SigmaGirlResult> {
        let (d, q) = (jacobian.nrows(), jacobian.ncols());
        let kept = selection.kept.clone();
        let k = kept.len();
        let objective = SigmaObjective::new(jacobian.as_ref(), covariance, &kept, 0.0)?;
        let mut warnings = Vec::new();

        // Starts, each restricted to the kept features and renormalized (the scale does not
        // matter, T is scale-invariant).
        let mut starts: Vec<(StartOrigin, Vec<f64>)> = Vec::new();
        let restrict = |w: &[f64]| -> Option<Vec<f64>> {
            let v: Vec<f64> = kept.iter().map(|&r| w[r].max(0.0)).collect();
            let s: f64 = v.iter().sum();
            (s > 0.0).then(|| v.iter().map(|x| x / s).collect())
        };
        match Pgirl::new()
            .preprocess_options(self.preprocess)
            .solve(jacobian)
        {
            Ok(r) => match restrict(&r.weights) {
                Some(w) => starts.push((StartOrigin::Pgirl, w)),
                None => warnings.push("PGIRL start: no weight on a kept feature".into()),
            },
            Err(e) => warnings.push(format!("PGIRL start skipped: {e}")),
        }
        match Girl::new()
            .preprocess_options(self.preprocess)
            .solve(jacobian)
        {
            Ok(r) => match restrict(&r.weights) {
                Some(w) => starts.push((StartOrigin::Girl, w)),
                None => warnings.push("GIRL start: no weight on a kept feature".into()),
            },
            Err(e) => warnings.push(format!("GIRL start skipped: {e}")),
        }
        starts.push((StartOrigin::Barycenter, vec![1.0 / k as f64; k]));
        if k > 1 {
            for (a, &r) in kept.iter().enumerate() {
                let mut e = vec![0.0; k];
                e[a] = 1.0;
                starts.push((StartOrigin::Vertex(r), e));
            }
        }

        let mut ridge = 0.0;
        let mut runs = self.run_starts(&objective, &starts);
        if runs.is_none() {
            ridge = self.ridge;
            warnings.push(format!(
                "Σ(ω) is singular for some ω on the simplex: the search was rerun with the ridge \
                 Σ(ω) + {ridge:e}·Diag(Σ(ω))"
            ));
            runs = self.run_starts(&objective.with_ridge(ridge), &starts);
        }
        let Some(runs) = runs else {
            return Err(SolveError::Decomposition(format!(
                "Σ(ω) is not positive definite even with the ridge {ridge:e}"
            )));
        };
        let expand = |w: &[f64]| -> Vec<f64> {
            let mut out = vec![0.0; q];
            for (a, &r) in kept.iter().enumerate() {
                out[r] = w[a];
            }
            out
        };
        let mut best = 0;
        for (i, run) in runs.iter().enumerate() {
            if run.f < runs[best].f {
                best = i;
            }
        }
        let report: Vec<SigmaStart> = starts
            .iter()
            .zip(&runs)
            .map(|((origin, s), run)| SigmaStart {
                origin: *origin,
                start: expand(s),
                end: expand(&run.w),
                objective: run.f,
                iterations: run.iterations,
                termination: run.termination,
            })
            .collect();
        let weights = expand(&runs[best].w);
        let statistic = runs[best].f;
        let zeros = runs[best].w.iter().filter(|&&v| v == 0.0).count();
        if zeros > 0 && k > 1 {
            warnings.push(format!(
                "the minimizer is on the boundary of the simplex ({zeros} kept weights are 0): \
                 under the null T is then a χ̄² mixture between χ²(dof) and χ²(dof + {zeros}), \
                 and the χ²(dof) p-value is a lower bound"
            ));
        }
        let test = chi_square_test(statistic, d, k, covariance, ridge);
        Ok(SigmaGirlResult {
            weights,
            statistic,
            test,
            starts: report,
            kept,
            dropped: selection.dropped,
            ridge,
            warnings,
        })
    }

    /// Runs every start; `None` when `Σ(ω)` was not positive definite at some start.
    fn run_starts(
        &self,
        objective: &SigmaObjective,
        starts: &[(StartOrigin, Vec<f64>)],
    ) -> Option<Vec<SpgOutcome>> {
        let mut scratch = Scratch::default();
        let mut failed = false;
        let mut runs = Vec::with_capacity(starts.len());
        for (_, s) in starts {
            let run = spg(
                |w, g| {
                    let v = objective.eval(w, Some(g), &mut scratch);
                    failed |= v.is_none();
                    v
                },
                s,
                &self.spg,
            )?;
            runs.push(run);
        }
        (!failed).then_some(runs)
    }
}

/// The χ² test of docs/method.md §11.3: `dof = d − (k − 1)`.
fn chi_square_test(
    statistic: f64,
    d: usize,
    k: usize,
    covariance: &JacobianCovariance,
    ridge: f64,
) -> ChiSquareTest {
    let dof = d as i64 - (k as i64 - 1);
    let reason = if dof <= 0 {
        Some(format!(
            "d − (k − 1) = {d} − ({k} − 1) = {dof} ≤ 0: with no more policy parameters than free \
             weights some ω makes D̂ω vanish, so T carries no evidence"
        ))
    } else if ridge > 0.0 {
        Some("Σ(ω) was singular and regularized by a ridge: T is not asymptotically χ²".to_string())
    } else if covariance.estimator() == Some(CovarianceEstimator::Diagonal) {
        Some(
            "the diagonal covariance ignores correlations between entries of D̂: T is not \
             asymptotically χ²"
                .to_string(),
        )
    } else {
        None
    };
    let p_value = match reason {
        None => Some(chi_square_sf(statistic, dof as usize)),
        Some(_) => None,
    };
    ChiSquareTest {
        dof,
        p_value,
        not_applicable: reason,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use faer::linalg::solvers::Solve;

    fn lcg(len: usize, seed: u64) -> Vec<f64> {
        let mut s = seed;
        (0..len)
            .map(|_| {
                s = s
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                ((s >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
            })
            .collect()
    }

    /// A random positive definite `dq × dq` covariance and a `d × q` Jacobian.
    fn random_problem(d: usize, q: usize, seed: u64) -> (Mat<f64>, JacobianCovariance) {
        let n = d * q;
        let a = lcg(n * n, seed);
        let a = Mat::from_fn(n, n, |i, j| a[i * n + j]);
        let mut m = a.as_ref() * a.transpose();
        for i in 0..n {
            m[(i, i)] += 0.5;
        }
        let jv = lcg(d * q, seed + 1);
        let jac = Mat::from_fn(d, q, |p, r| jv[p * q + r]);
        (
            jac,
            JacobianCovariance::from_matrix(m, d, q, 100, None, vec![]).unwrap(),
        )
    }

    /// Direct evaluation with faer's dense solve: `Σ(ω) = (ω ⊗ I)ᵀ M (ω ⊗ I)`.
    fn direct(jac: &Mat<f64>, cov: &JacobianCovariance, w: &[f64]) -> f64 {
        let (d, q) = (jac.nrows(), jac.ncols());
        let wk = Mat::from_fn(d * q, d, |i, j| if i % d == j { w[i / d] } else { 0.0 });
        let sigma = wk.transpose() * cov.matrix() * &wk;
        let g = jac * Mat::from_fn(q, 1, |r, _| w[r]);
        let z = sigma.partial_piv_lu().solve(&g);
        (g.transpose() * z)[(0, 0)]
    }

    #[test]
    fn objective_matches_direct_evaluation_and_is_scale_invariant() {
        let (jac, cov) = random_problem(4, 3, 7);
        let obj = SigmaObjective::new(jac.as_ref(), &cov, &[0, 1, 2], 0.0).unwrap();
        for w in [[0.2, 0.3, 0.5], [1.0, 0.0, 0.0], [0.1, 0.8, 0.1]] {
            let v = obj.value(&w).unwrap();
            let want = direct(&jac, &cov, &w);
            assert!((v - want).abs() < 1e-10 * want.abs(), "{v} vs {want}");
            for c in [1e-3, 7.0, 1e4] {
                let ws: Vec<f64> = w.iter().map(|x| x * c).collect();
                let vs = obj.value(&ws).unwrap();
                assert!((vs - v).abs() < 1e-10 * v, "scale {c}: {vs} vs {v}");
            }
        }
    }

    /// Interior and boundary points (zero weights: the pairs with both weights zero are
    /// skipped, yet the gradient along a zero weight is needed by the projection).
    #[test]
    fn gradient_matches_central_differences_and_euler() {
        let points = [
            [0.1, 0.4, 0.2, 0.3],
            [0.0, 0.6, 0.4, 0.0],
            [0.0, 0.0, 1.0, 0.0],
        ];
        for (ridge, w) in [0.0, 1e-2]
            .into_iter()
            .flat_map(|r| points.iter().map(move |w| (r, *w)))
        {
            let (jac, cov) = random_problem(5, 4, 11);
            let obj = SigmaObjective::new(jac.as_ref(), &cov, &[0, 1, 2, 3], ridge).unwrap();
            let (f, g) = obj.value_and_gradient(&w).unwrap();
            for r in 0..4 {
                let h = 1e-6;
                let mut wp = w;
                let mut wm = w;
                wp[r] += h;
                wm[r] -= h;
                let fd = (obj.value(&wp).unwrap() - obj.value(&wm).unwrap()) / (2.0 * h);
                assert!(
                    (fd - g[r]).abs() < 1e-6 * (1.0 + g[r].abs()) * f.max(1.0),
                    "ridge {ridge} r {r}: fd {fd} vs {}",
                    g[r]
                );
            }
            // Euler: T is homogeneous of degree 0, so ωᵀ∇T = 0.
            let euler: f64 = w.iter().zip(&g).map(|(a, b)| a * b).sum();
            let scale: f64 = g.iter().map(|v| v.abs()).sum();
            assert!(euler.abs() < 1e-10 * scale, "ωᵀ∇T = {euler}");
        }
    }

    fn samples(n: usize, d: usize, q: usize, seed: u64) -> GradientSamples {
        GradientSamples::from_ndq(n, d, q, lcg(n * d * q, seed)).unwrap()
    }

    /// The factored form (per-episode vectors) and the blocks give the same objective, and the
    /// factored gradient matches central differences, with and without ridge, for the sample
    /// and Ledoit–Wolf covariances.
    #[test]
    fn factored_objective_matches_blocks_and_finite_differences() {
        let (n, d, q) = (40, 4, 3);
        let s = samples(n, d, q, 17);
        let mean = s.mean();
        for est in [CovarianceEstimator::Sample, CovarianceEstimator::LedoitWolf] {
            let cov = s.covariance(est).unwrap();
            assert!(cov.factor().is_some());
            let blocks =
                JacobianCovariance::from_matrix(cov.matrix().to_owned(), d, q, n, None, vec![])
                    .unwrap();
            for ridge in [0.0, 1e-2] {
                let f = SigmaObjective::new(mean.as_ref(), &cov, &[0, 1, 2], ridge)
                    .unwrap()
                    .always_factored();
                let b = SigmaObjective::new(mean.as_ref(), &blocks, &[0, 1, 2], ridge).unwrap();
                for w in [[0.2, 0.5, 0.3], [0.0, 0.7, 0.3]] {
                    let (vf, gf) = f.value_and_gradient(&w).unwrap();
                    let (vb, gb) = b.value_and_gradient(&w).unwrap();
                    assert!((vf - vb).abs() < 1e-10 * vb, "{est} {ridge}: {vf} vs {vb}");
                    if ridge == 0.0 {
                        assert!((vf - direct(&mean, &cov, &w)).abs() < 1e-10 * vf);
                    }
                    for r in 0..q {
                        assert!((gf[r] - gb[r]).abs() < 1e-8 * (1.0 + gb[r].abs()));
                        let h = 1e-6;
                        let (mut wp, mut wm) = (w, w);
                        wp[r] += h;
                        wm[r] -= h;
                        let fd = (f.value(&wp).unwrap() - f.value(&wm).unwrap()) / (2.0 * h);
                        assert!(
                            (fd - gf[r]).abs() < 1e-6 * (1.0 + gf[r].abs()) * vf.max(1.0),
                            "{est} ridge {ridge} r {r}: fd {fd} vs {}",
                            gf[r]
                        );
                    }
                }
            }
        }
    }

    /// Two features that cancel episode by episode up to 1e-7 (as two agents' features do in
    /// real gridworld data): summing the blocks `ω_rω_sΣ_rs` loses about 14 digits at
    /// `ω = (½, ½, 0)`, the factored form does not. The truth is computed by forming
    /// `c_iω` first, straight from the samples.
    #[test]
    fn nearly_cancelling_features_are_evaluated_accurately() {
        let (n, d) = (60, 3);
        let base = lcg(n * d * 2, 5);
        let small = lcg(n * d, 6);
        let mut v = Vec::new();
        for i in 0..n {
            for p in 0..d {
                let c0 = base[(i * d + p) * 2];
                v.extend([c0, -c0 + 1e-7 * small[i * d + p], base[(i * d + p) * 2 + 1]]);
            }
        }
        let s = GradientSamples::from_ndq(n, d, 3, v).unwrap();
        let cov = s.covariance(CovarianceEstimator::Sample).unwrap();
        let obj = SigmaObjective::new(s.mean().as_ref(), &cov, &[0, 1, 2], 0.0).unwrap();
        let w = [0.5, 0.5, 0.0];
        let cw: Vec<Vec<f64>> = (0..n)
            .map(|i| {
                (0..d)
                    .map(|p| 0.5 * s.get(i, p, 0) + 0.5 * s.get(i, p, 1))
                    .collect()
            })
            .collect();
        let mean: Vec<f64> = (0..d)
            .map(|p| cw.iter().map(|c| c[p]).sum::<f64>() / n as f64)
            .collect();
        let sigma = Mat::from_fn(d, d, |a, b| {
            cw.iter()
                .map(|c| (c[a] - mean[a]) * (c[b] - mean[b]))
                .sum::<f64>()
                / ((n - 1) * n) as f64
        });
        let g = Mat::from_fn(d, 1, |p, _| mean[p]);
        let truth = (g.transpose() * sigma.partial_piv_lu().solve(&g))[(0, 0)];
        let got = obj.value(&w).unwrap();
        assert!((got - truth).abs() < 1e-6 * truth, "{got} vs {truth}");
    }

    /// Every block `Σ_rs = I`: `Σ(ω) = (1ᵀω)² I`, which is `I` on the simplex, so
    /// `T(ω) = ‖D̂ω‖²` there and Σ-GIRL must agree with GIRL (x = 2), whose objective is
    /// `½‖D̂ω‖²`. (The dq × dq matrix `11ᵀ ⊗ I` itself has rank d: singular, yet `Σ(ω)` is not.)
    #[test]
    fn identity_blocks_reduce_to_girl() {
        let (d, q) = (6, 4);
        let jv = lcg(d * q, 3);
        let jac = Mat::from_fn(d, q, |p, r| jv[p * q + r]);
        let m = Mat::from_fn(d * q, d * q, |i, j| if i % d == j % d { 1.0 } else { 0.0 });
        let cov = JacobianCovariance::from_matrix(m, d, q, 50, None, vec![]).unwrap();
        assert!(cov.is_singular());
        let sigma = SigmaGirl::new().solve(&jac, &cov).unwrap();
        let girl = Girl::new().solve(&jac).unwrap();
        assert_eq!(sigma.ridge, 0.0);
        for r in 0..q {
            assert!(
                (sigma.weights[r] - girl.weights[r]).abs() < 1e-6,
                "{:?} vs {:?}",
                sigma.weights,
                girl.weights
            );
        }
        assert!((sigma.statistic - 2.0 * girl.objective).abs() < 1e-9 * sigma.statistic.max(1e-12));
    }

    /// A known optimum: a Jacobian with an exact positive null vector has `T = 0` there.
    #[test]
    fn exact_null_vector_is_found_with_zero_statistic() {
        let (d, q) = (5, 3);
        let (mut jac, cov) = random_problem(d, q, 21);
        let w_true = [0.2, 0.5, 0.3];
        // Make column 2 = −(0.2·col0 + 0.5·col1)/0.3 so that D ω_true = 0.
        for p in 0..d {
            jac[(p, 2)] = -(w_true[0] * jac[(p, 0)] + w_true[1] * jac[(p, 1)]) / w_true[2];
        }
        let r = SigmaGirl::new().solve(&jac, &cov).unwrap();
        for a in 0..q {
            assert!((r.weights[a] - w_true[a]).abs() < 1e-6, "{:?}", r.weights);
        }
        assert!(r.statistic < 1e-12);
        assert_eq!(r.test.dof, 3);
        assert!((r.test.p_value.unwrap() - 1.0).abs() < 1e-9);
        assert_eq!(r.starts.len(), 2 + 1 + 3);
    }

    #[test]
    fn dof_not_applicable_when_d_small() {
        let (jac, cov) = random_problem(2, 3, 5);
        let r = SigmaGirl::new().solve(&jac, &cov).unwrap();
        assert_eq!(r.test.dof, 0);
        assert!(r.test.p_value.is_none());
        assert!(r.test.not_applicable.as_deref().unwrap().contains("≤ 0"));
    }

    #[test]
    fn singular_sigma_uses_ridge_and_flags_the_test() {
        // N = 3 episodes in d = 4: Σ(ω) has rank ≤ 2 for every ω.
        let (n, d, q) = (3, 4, 2);
        let v = lcg(n * d * q, 9);
        let s = GradientSamples::from_ndq(n, d, q, v).unwrap();
        let r = SigmaGirl::new()
            .solve_samples(&s, CovarianceEstimator::Sample)
            .unwrap();
        assert!(r.ridge > 0.0);
        assert!(r.test.p_value.is_none());
        assert!(r.warnings.iter().any(|w| w.contains("ridge")));
        assert!((r.weights.iter().sum::<f64>() - 1.0).abs() < 1e-12);
    }

    #[test]
    fn multistart_reports_every_start_and_the_best_is_minimal() {
        let (jac, cov) = random_problem(6, 4, 33);
        let r = SigmaGirl::new().solve(&jac, &cov).unwrap();
        let obj = SigmaObjective::new(jac.as_ref(), &cov, &r.kept, 0.0).unwrap();
        for s in &r.starts {
            assert!(r.statistic <= s.objective);
            let w: Vec<f64> = r.kept.iter().map(|&k| s.end[k]).collect();
            assert!((obj.value(&w).unwrap() - s.objective).abs() < 1e-12 * s.objective.max(1.0));
        }
        // No point on a fine grid of the simplex is lower than the reported minimum.
        let steps = 30;
        for i in 0..=steps {
            for j in 0..=steps - i {
                for l in 0..=steps - i - j {
                    let m = steps - i - j - l;
                    let w = [i, j, l, m].map(|v| v as f64 / steps as f64);
                    if let Some(v) = obj.value(&w) {
                        assert!(v >= r.statistic - 1e-9 * r.statistic.max(1.0));
                    }
                }
            }
        }
    }
}
