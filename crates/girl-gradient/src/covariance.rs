//! Per-episode gradient contributions and the full covariance of `vec(D̂)` (docs/method.md §3.7,
//! §11.1).
//!
//! For R, RB, G and GB the Jacobian estimate is the mean of per-episode contributions
//! `c_i ∈ R^{d×q}`, `D̂ = (1/N) Σ_i c_i`. [`GradientSamples`] holds the `c_i`;
//! [`GradientSamples::covariance`] estimates the `dq × dq` covariance of `vec(D̂)`, where `vec`
//! stacks the columns of `D` (entry `(p, r)` at index `r·d + p`), cross-feature blocks included.
//! Σ-GIRL (girl-solve) consumes its `d × d` blocks `Σ_rs = Cov(D̂_{·r}, D̂_{·s})`.
//!
//! Nothing here is computed unless asked: [`GradientSamples::covariance`] materializes the matrix.

use std::fmt;
use std::str::FromStr;

use faer::{Mat, MatRef};

use crate::{GradientError, Result};

/// Relative tolerance on singular values for the rank of the centred per-episode vectors:
/// `σ_k > max(N, dq) · ε · σ_max` counts (the usual LAPACK-style numerical rank).
fn rank_threshold(n: usize, dq: usize, sigma_max: f64) -> f64 {
    n.max(dq) as f64 * f64::EPSILON * sigma_max
}

/// How the covariance of `vec(D̂)` is estimated from the per-episode vectors
/// `v_i = vec(c_i) ∈ R^{dq}` (docs/method.md §11.1). All three return the covariance of the
/// **mean**, i.e. a per-episode covariance divided by `N`.
///
/// Names ([`Display`](fmt::Display), [`FromStr`]): `sample`, `diagonal`, `ledoit-wolf`
/// (parsing is case-insensitive, `_` and `-` interchangeable, `lw` accepted).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum CovarianceEstimator {
    /// `Σ̂ / N` with `Σ̂ = (1/(N−1)) Σ_i (v_i − v̄)(v_i − v̄)ᵀ` (ddof 1). Singular when the
    /// centred vectors span fewer than `dq` directions (always when `N ≤ dq`).
    #[default]
    Sample,
    /// `diag(Σ̂) / N`: the sample variances only, cross-covariances set to 0.
    Diagonal,
    /// Ledoit & Wolf (2004) shrinkage of the **centred** sample covariance
    /// `S = (1/N) Σ_i x_i x_iᵀ`, `x_i = v_i − v̄`, toward `μI`, `μ = tr S / dq`:
    /// `Σ_LW = ρ μ I + (1 − ρ) S`, `ρ = min(b², δ²) / δ²`,
    /// `δ² = ‖S − μI‖²_F`, `b² = (1/N²) Σ_i ‖x_i x_iᵀ − S‖²_F = (1/N²)(Σ_i ‖x_i‖⁴ − N‖S‖²_F)`
    /// (`ρ = 1` when `δ² = 0`), then divided by `N`. Positive definite whenever `ρ > 0` and
    /// `μ > 0`.
    LedoitWolf,
}

impl CovarianceEstimator {
    /// All three, in declaration order.
    pub const ALL: [CovarianceEstimator; 3] = [
        CovarianceEstimator::Sample,
        CovarianceEstimator::Diagonal,
        CovarianceEstimator::LedoitWolf,
    ];

    /// `sample`, `diagonal` or `ledoit-wolf`.
    pub fn name(self) -> &'static str {
        match self {
            CovarianceEstimator::Sample => "sample",
            CovarianceEstimator::Diagonal => "diagonal",
            CovarianceEstimator::LedoitWolf => "ledoit-wolf",
        }
    }
}

impl fmt::Display for CovarianceEstimator {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// The name given to [`CovarianceEstimator::from_str`] is not one of the accepted spellings.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown covariance estimator {0:?} (expected sample, diagonal or ledoit-wolf)")]
pub struct ParseCovarianceError(pub String);

impl FromStr for CovarianceEstimator {
    type Err = ParseCovarianceError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let key = s.trim().to_ascii_lowercase().replace('_', "-");
        match key.as_str() {
            "sample" => Ok(CovarianceEstimator::Sample),
            "diagonal" | "diag" => Ok(CovarianceEstimator::Diagonal),
            "ledoit-wolf" | "ledoitwolf" | "lw" => Ok(CovarianceEstimator::LedoitWolf),
            _ => Err(ParseCovarianceError(s.to_string())),
        }
    }
}

/// Per-episode gradient contributions `c_i ∈ R^{d×q}`, `i = 1..N`, whose mean is the Jacobian
/// estimate `D̂ = (1/N) Σ_i c_i` (docs/method.md §3.7 gives `c_i` for R, RB, G, GB).
///
/// Stored as the `N × dq` matrix whose row `i` is `v_iᵀ = vec(c_i)ᵀ`, entry `(p, r)` of `c_i` in
/// column `r·d + p`. Every entry is finite and `N, d, q ≥ 1` (checked on construction).
#[derive(Debug, Clone, PartialEq)]
pub struct GradientSamples {
    n_params: usize,
    n_features: usize,
    /// `N × dq`, row `i` = `vec(c_i)`.
    vectors: Mat<f64>,
}

impl GradientSamples {
    /// From `N·d·q` values in C order `[i][p][r]` (sigma-girl's `N × d × q` array layout:
    /// value `(i, p, r)` at `values[(i·d + p)·q + r]`).
    ///
    /// Errors: a zero dimension ([`GradientError::EmptySamples`]), `values.len() ≠ N·d·q`
    /// ([`GradientError::DimensionMismatch`]), a NaN or infinite value
    /// ([`GradientError::NonFiniteSample`], naming the first in C order).
    pub fn from_ndq(n: usize, d: usize, q: usize, values: Vec<f64>) -> Result<Self> {
        Self::check_shape(n, d, q)?;
        let expected = n
            .checked_mul(d)
            .and_then(|x| x.checked_mul(q))
            .ok_or(GradientError::EmptySamples { n, d, q })?;
        if values.len() != expected {
            return Err(GradientError::DimensionMismatch {
                what: "number of gradient sample values (N·d·q)",
                expected,
                found: values.len(),
            });
        }
        if let Some(k) = values.iter().position(|v| !v.is_finite()) {
            return Err(GradientError::NonFiniteSample {
                episode: k / (d * q),
                parameter: (k / q) % d,
                feature: k % q,
                value: values[k],
            });
        }
        let vectors = Mat::from_fn(n, d * q, |i, j| {
            let (r, p) = (j / d, j % d);
            values[(i * d + p) * q + r]
        });
        Ok(Self {
            n_params: d,
            n_features: q,
            vectors,
        })
    }

    /// From the `N × dq` matrix of vectorized contributions (row `i` = `vec(c_i)`, entry `(p, r)`
    /// in column `r·d + p`), the layout estimators produce directly.
    ///
    /// Errors as [`GradientSamples::from_ndq`]; `vectors.ncols() ≠ d·q` is a
    /// [`GradientError::DimensionMismatch`].
    pub fn from_vectors(d: usize, q: usize, vectors: Mat<f64>) -> Result<Self> {
        let n = vectors.nrows();
        Self::check_shape(n, d, q)?;
        if vectors.ncols() != d * q {
            return Err(GradientError::DimensionMismatch {
                what: "columns of the per-episode gradient vectors (d·q)",
                expected: d * q,
                found: vectors.ncols(),
            });
        }
        for i in 0..n {
            for j in 0..d * q {
                let value = vectors[(i, j)];
                if !value.is_finite() {
                    return Err(GradientError::NonFiniteSample {
                        episode: i,
                        parameter: j % d,
                        feature: j / d,
                        value,
                    });
                }
            }
        }
        Ok(Self {
            n_params: d,
            n_features: q,
            vectors,
        })
    }

    fn check_shape(n: usize, d: usize, q: usize) -> Result<()> {
        if n == 0 || d == 0 || q == 0 {
            return Err(GradientError::EmptySamples { n, d, q });
        }
        Ok(())
    }

    /// Number of episodes `N`.
    pub fn n_samples(&self) -> usize {
        self.vectors.nrows()
    }

    /// Number of policy parameters `d`.
    pub fn n_params(&self) -> usize {
        self.n_params
    }

    /// Number of reward features `q`.
    pub fn n_features(&self) -> usize {
        self.n_features
    }

    /// Entry `(p, r)` of episode `i`'s contribution `c_i`. Panics when out of range.
    pub fn get(&self, i: usize, p: usize, r: usize) -> f64 {
        assert!(p < self.n_params && r < self.n_features);
        self.vectors[(i, r * self.n_params + p)]
    }

    /// The `N × dq` matrix of vectorized contributions (row `i` = `vec(c_i)`).
    pub fn vectors(&self) -> MatRef<'_, f64> {
        self.vectors.as_ref()
    }

    /// The Jacobian estimate `D̂ = (1/N) Σ_i c_i` (`d × q`).
    pub fn mean(&self) -> Mat<f64> {
        let (n, d) = (self.n_samples(), self.n_params);
        let mut out = Mat::zeros(d, self.n_features);
        for r in 0..self.n_features {
            for p in 0..d {
                let col = self.vectors.col(r * d + p);
                out[(p, r)] = col.iter().sum::<f64>() / n as f64;
            }
        }
        out
    }

    /// The centred vectors `x_i = v_i − v̄` as an `N × dq` matrix.
    fn centred(&self) -> Mat<f64> {
        let n = self.n_samples();
        let dq = self.vectors.ncols();
        let mut x = self.vectors.clone();
        for j in 0..dq {
            let mean = x.col(j).iter().sum::<f64>() / n as f64;
            for i in 0..n {
                x[(i, j)] -= mean;
            }
        }
        x
    }

    /// The covariance of `vec(D̂)` by `estimator` ([`CovarianceEstimator`] gives the formulas).
    ///
    /// Errors: `N < 2` ([`GradientError::TooFewSamples`]); the rank SVD not converging
    /// ([`GradientError::LinearAlgebra`]). A singular result is flagged
    /// ([`JacobianCovariance::is_singular`], with a warning), not refused.
    pub fn covariance(&self, estimator: CovarianceEstimator) -> Result<JacobianCovariance> {
        let n = self.n_samples();
        let (d, q) = (self.n_params, self.n_features);
        let dq = d * q;
        if n < 2 {
            return Err(GradientError::TooFewSamples {
                estimator,
                n_samples: n,
            });
        }
        let x = self.centred();
        let rank = centred_rank(x.as_ref())?;
        let gram = x.transpose() * &x; // Σ_i x_i x_iᵀ
        let nf = n as f64;
        let mut warnings = Vec::new();
        let mut shrinkage = None;
        let mut factor = None;
        let (matrix, singular) = match estimator {
            CovarianceEstimator::Sample => {
                let scale = 1.0 / ((nf - 1.0) * nf);
                let m = Mat::from_fn(dq, dq, |a, b| gram[(a, b)] * scale);
                factor = Some((scale, 0.0));
                if rank < dq {
                    warnings.push(format!(
                        "the per-episode gradient vectors span {rank} of {dq} directions \
                         (N = {n}): the sample covariance of vec(D) is singular"
                    ));
                }
                (m, rank < dq)
            }
            CovarianceEstimator::Diagonal => {
                let scale = 1.0 / ((nf - 1.0) * nf);
                let m = Mat::from_fn(
                    dq,
                    dq,
                    |a, b| {
                        if a == b { gram[(a, a)] * scale } else { 0.0 }
                    },
                );
                let zero = (0..dq).filter(|&a| m[(a, a)] == 0.0).count();
                if zero > 0 {
                    warnings.push(format!(
                        "{zero} of {dq} entries of vec(D) have zero sample variance: the diagonal \
                         covariance is singular"
                    ));
                }
                (m, zero > 0)
            }
            CovarianceEstimator::LedoitWolf => {
                let s = Mat::from_fn(dq, dq, |a, b| gram[(a, b)] / nf);
                let mu = (0..dq).map(|a| s[(a, a)]).sum::<f64>() / dq as f64;
                let s_norm2: f64 = s.col_iter().flat_map(|c| c.iter()).map(|v| v * v).sum();
                let delta2 = (s_norm2 - dq as f64 * mu * mu).max(0.0);
                let fourth: f64 = (0..n)
                    .map(|i| {
                        let sq: f64 = (0..dq).map(|j| x[(i, j)] * x[(i, j)]).sum();
                        sq * sq
                    })
                    .sum();
                let b2 = ((fourth - nf * s_norm2) / (nf * nf)).max(0.0);
                let rho = if delta2 > 0.0 {
                    b2.min(delta2) / delta2
                } else {
                    1.0
                };
                shrinkage = Some(rho);
                factor = Some(((1.0 - rho) / (nf * nf), rho * mu / nf));
                let m = Mat::from_fn(dq, dq, |a, b| {
                    let target = if a == b { rho * mu } else { 0.0 };
                    (target + (1.0 - rho) * s[(a, b)]) / nf
                });
                let singular = !(rho > 0.0 && mu > 0.0) && rank < dq;
                if singular {
                    warnings.push(format!(
                        "Ledoit–Wolf shrinkage intensity {rho} with μ = {mu} and {rank} of {dq} \
                         directions spanned: the covariance of vec(D) is singular"
                    ));
                }
                (m, singular)
            }
        };
        Ok(JacobianCovariance {
            matrix,
            n_params: d,
            n_features: q,
            n_samples: n,
            estimator: Some(estimator),
            rank: Some(rank),
            shrinkage,
            singular,
            warnings,
            factor: factor.map(|(scale, identity)| CovarianceFactor {
                centred: x,
                scale,
                identity,
            }),
        })
    }
}

/// Numerical rank of the centred `N × dq` matrix (singular values above
/// `max(N, dq)·ε·σ_max`).
fn centred_rank(x: MatRef<'_, f64>) -> Result<usize> {
    let sv = x
        .singular_values()
        .map_err(|e| GradientError::LinearAlgebra(format!("{e:?}")))?;
    let Some(&largest) = sv.first() else {
        return Ok(0);
    };
    if largest == 0.0 {
        return Ok(0);
    }
    let threshold = rank_threshold(x.nrows(), x.ncols(), largest);
    Ok(sv.iter().filter(|&&s| s > threshold).count())
}

/// The `dq × dq` covariance of `vec(D̂)` (`vec` stacks the columns of `D`: entry `(p, r)` at
/// index `r·d + p`), i.e. the covariance of the **mean** of the per-episode contributions.
///
/// Block `(r, s)` ([`JacobianCovariance::block`]) is the `d × d` matrix
/// `Σ_rs = Cov(D̂_{·r}, D̂_{·s})`; Σ-GIRL uses `Σ(ω) = Σ_r Σ_s ω_r ω_s Σ_rs = Cov(D̂ω)`.
#[derive(Debug, Clone, PartialEq)]
pub struct JacobianCovariance {
    matrix: Mat<f64>,
    n_params: usize,
    n_features: usize,
    n_samples: usize,
    estimator: Option<CovarianceEstimator>,
    rank: Option<usize>,
    shrinkage: Option<f64>,
    singular: bool,
    warnings: Vec<String>,
    factor: Option<CovarianceFactor>,
}

/// A factored form `M = scale·XᵀX + identity·I` of a covariance of `vec(D̂)`, with `X` the
/// `N × dq` centred per-episode vectors (`x_i = v_i − v̄` in row `i`): sample
/// (`scale = 1/(N(N−1))`, `identity = 0`) and Ledoit–Wolf (`scale = (1−ρ)/N²`,
/// `identity = ρμ/N`). It lets Σ-GIRL form `Σ(ω) = scale·X(ω)ᵀX(ω) + identity·‖ω‖²·I` from
/// `X(ω) = Σ_r ω_r X_r` without the cancellation of summing the blocks `ω_rω_sΣ_rs` when features
/// nearly cancel episode by episode.
#[derive(Debug, Clone, PartialEq)]
pub struct CovarianceFactor {
    centred: Mat<f64>,
    scale: f64,
    identity: f64,
}

impl CovarianceFactor {
    /// The `N × dq` centred per-episode vectors `X` (column `r·d + p`).
    pub fn centred(&self) -> MatRef<'_, f64> {
        self.centred.as_ref()
    }

    /// The coefficient of `XᵀX`.
    pub fn scale(&self) -> f64 {
        self.scale
    }

    /// The coefficient of `I`.
    pub fn identity(&self) -> f64 {
        self.identity
    }
}

impl JacobianCovariance {
    /// A covariance computed directly by an estimator (e.g. eNAC's least-squares covariance):
    /// `matrix` is the `dq × dq` covariance of `vec(D̂)` (already the covariance of the
    /// estimate, not per episode), `n_samples` the episodes it came from. `estimator` is `None`
    /// for such direct computations. The matrix is symmetrized (`(M + Mᵀ)/2`); it is flagged
    /// singular when a diagonal entry is `≤ 0`, or its smallest eigenvalue is
    /// `≤ dq·ε·λ_max`.
    ///
    /// Errors: `d` or `q` zero ([`GradientError::EmptySamples`]), `matrix` not `dq × dq`
    /// ([`GradientError::DimensionMismatch`]), a non-finite entry or an asymmetry larger than
    /// `1e-8·max|M|` ([`GradientError::InvalidCovariance`]).
    pub fn from_matrix(
        matrix: Mat<f64>,
        d: usize,
        q: usize,
        n_samples: usize,
        estimator: Option<CovarianceEstimator>,
        mut warnings: Vec<String>,
    ) -> Result<Self> {
        if d == 0 || q == 0 {
            return Err(GradientError::EmptySamples { n: n_samples, d, q });
        }
        let dq = d * q;
        if matrix.nrows() != dq || matrix.ncols() != dq {
            return Err(GradientError::DimensionMismatch {
                what: "size of the covariance of vec(D) (d·q)",
                expected: dq,
                found: if matrix.nrows() != dq {
                    matrix.nrows()
                } else {
                    matrix.ncols()
                },
            });
        }
        let mut max_abs = 0.0f64;
        for a in 0..dq {
            for b in 0..dq {
                let v = matrix[(a, b)];
                if !v.is_finite() {
                    return Err(GradientError::InvalidCovariance(format!(
                        "entry ({a}, {b}) is not finite ({v})"
                    )));
                }
                max_abs = max_abs.max(v.abs());
            }
        }
        for a in 0..dq {
            for b in 0..a {
                if (matrix[(a, b)] - matrix[(b, a)]).abs() > 1e-8 * max_abs {
                    return Err(GradientError::InvalidCovariance(format!(
                        "not symmetric: entries ({a}, {b}) = {} and ({b}, {a}) = {}",
                        matrix[(a, b)],
                        matrix[(b, a)]
                    )));
                }
            }
        }
        let matrix = Mat::from_fn(dq, dq, |a, b| 0.5 * (matrix[(a, b)] + matrix[(b, a)]));
        let eig = matrix
            .self_adjoint_eigenvalues(faer::Side::Lower)
            .map_err(|e| GradientError::LinearAlgebra(format!("{e:?}")))?;
        let lmax = eig.last().copied().unwrap_or(0.0);
        let lmin = eig.first().copied().unwrap_or(0.0);
        let singular = lmax <= 0.0 || lmin <= dq as f64 * f64::EPSILON * lmax;
        if singular {
            warnings.push(format!(
                "the covariance of vec(D) is singular (eigenvalues from {lmin:e} to {lmax:e})"
            ));
        }
        Ok(Self {
            matrix,
            n_params: d,
            n_features: q,
            n_samples,
            estimator,
            rank: None,
            shrinkage: None,
            singular,
            warnings,
            factor: None,
        })
    }

    /// The factored form `scale·XᵀX + identity·I` when the estimator has one (sample,
    /// Ledoit–Wolf); `None` for the diagonal estimator and [`JacobianCovariance::from_matrix`].
    pub fn factor(&self) -> Option<&CovarianceFactor> {
        self.factor.as_ref()
    }

    /// The `dq × dq` covariance of `vec(D̂)`.
    pub fn matrix(&self) -> MatRef<'_, f64> {
        self.matrix.as_ref()
    }

    /// Block `Σ_rs = Cov(D̂_{·r}, D̂_{·s})` (`d × d`: rows `r·d..(r+1)·d`, columns
    /// `s·d..(s+1)·d` of [`JacobianCovariance::matrix`]). Panics when `r` or `s ≥ q`.
    pub fn block(&self, r: usize, s: usize) -> MatRef<'_, f64> {
        assert!(r < self.n_features && s < self.n_features);
        let d = self.n_params;
        self.matrix.as_ref().submatrix(r * d, s * d, d, d)
    }

    /// Number of policy parameters `d`.
    pub fn n_params(&self) -> usize {
        self.n_params
    }

    /// Number of reward features `q`.
    pub fn n_features(&self) -> usize {
        self.n_features
    }

    /// Episodes the estimate came from, `N`.
    pub fn n_samples(&self) -> usize {
        self.n_samples
    }

    /// The estimator used; `None` when computed directly (see [`JacobianCovariance::from_matrix`]).
    pub fn estimator(&self) -> Option<CovarianceEstimator> {
        self.estimator
    }

    /// Numerical rank of the centred per-episode vectors `v_i − v̄` (at most `min(N − 1, dq)`);
    /// `None` when computed directly.
    pub fn rank(&self) -> Option<usize> {
        self.rank
    }

    /// The Ledoit–Wolf shrinkage intensity `ρ ∈ [0, 1]`; `None` for the other estimators.
    pub fn shrinkage(&self) -> Option<f64> {
        self.shrinkage
    }

    /// Whether the matrix is singular (the sample covariance with fewer than `dq` directions
    /// spanned, a zero variance on the diagonal, ...): its inverse does not exist and solvers
    /// must regularize (Σ-GIRL adds a ridge and says so).
    pub fn is_singular(&self) -> bool {
        self.singular
    }

    /// Human-readable notes (singularity and why).
    pub fn warnings(&self) -> &[String] {
        &self.warnings
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Deterministic pseudo-random values without a dependency (a 64-bit LCG).
    fn lcg_values(len: usize, seed: u64) -> Vec<f64> {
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

    /// The naive covariance of the mean: entry (a, b) by explicit double loops over episodes,
    /// straight from the C-order array.
    fn naive_sample(n: usize, d: usize, q: usize, v: &[f64]) -> Vec<Vec<f64>> {
        let at = |i: usize, a: usize| {
            let (r, p) = (a / d, a % d);
            v[(i * d + p) * q + r]
        };
        let dq = d * q;
        let mean: Vec<f64> = (0..dq)
            .map(|a| (0..n).map(|i| at(i, a)).sum::<f64>() / n as f64)
            .collect();
        (0..dq)
            .map(|a| {
                (0..dq)
                    .map(|b| {
                        (0..n)
                            .map(|i| (at(i, a) - mean[a]) * (at(i, b) - mean[b]))
                            .sum::<f64>()
                            / ((n - 1) as f64 * n as f64)
                    })
                    .collect()
            })
            .collect()
    }

    #[test]
    fn names_round_trip() {
        for e in CovarianceEstimator::ALL {
            assert_eq!(e.to_string().parse::<CovarianceEstimator>(), Ok(e));
        }
        assert_eq!(
            "Ledoit_Wolf".parse::<CovarianceEstimator>(),
            Ok(CovarianceEstimator::LedoitWolf)
        );
        assert!("full".parse::<CovarianceEstimator>().is_err());
    }

    #[test]
    fn layout_mean_and_sample_covariance_match_naive() {
        let (n, d, q) = (7, 3, 2);
        let v = lcg_values(n * d * q, 1);
        let s = GradientSamples::from_ndq(n, d, q, v.clone()).unwrap();
        assert_eq!(s.get(4, 2, 1), v[(4 * d + 2) * q + 1]);
        let mean = s.mean();
        for p in 0..d {
            for r in 0..q {
                let m: f64 = (0..n).map(|i| v[(i * d + p) * q + r]).sum::<f64>() / n as f64;
                assert!((mean[(p, r)] - m).abs() < 1e-15);
            }
        }
        let cov = s.covariance(CovarianceEstimator::Sample).unwrap();
        let naive = naive_sample(n, d, q, &v);
        for (a, row) in naive.iter().enumerate() {
            for (b, &x) in row.iter().enumerate() {
                assert!((cov.matrix()[(a, b)] - x).abs() < 1e-14, "({a},{b})");
            }
        }
        // Block (r, s) entry (p, p') is Cov(D_{p r}, D_{p' s}).
        assert_eq!(cov.block(1, 0)[(2, 1)], cov.matrix()[(d + 2, 1)]);
        assert_eq!(cov.rank(), Some(d * q)); // 6 generic vectors centred: rank min(6, 6)
        assert!(!cov.is_singular());
        let diag = s.covariance(CovarianceEstimator::Diagonal).unwrap();
        for a in 0..d * q {
            for b in 0..d * q {
                let expected = if a == b { naive[a][a] } else { 0.0 };
                assert!((diag.matrix()[(a, b)] - expected).abs() < 1e-14);
            }
        }
    }

    #[test]
    fn singular_sample_covariance_is_flagged() {
        let (n, d, q) = (4, 3, 2); // 3 centred directions in 6 dimensions
        let s = GradientSamples::from_ndq(n, d, q, lcg_values(n * d * q, 2)).unwrap();
        let cov = s.covariance(CovarianceEstimator::Sample).unwrap();
        assert_eq!(cov.rank(), Some(3));
        assert!(cov.is_singular());
        assert!(cov.warnings()[0].contains("span 3 of 6"));
        let lw = s.covariance(CovarianceEstimator::LedoitWolf).unwrap();
        assert!(!lw.is_singular());
        let rho = lw.shrinkage().unwrap();
        assert!(rho > 0.0 && rho <= 1.0);
        let eig = lw
            .matrix()
            .self_adjoint_eigenvalues(faer::Side::Lower)
            .unwrap();
        assert!(eig[0] > 0.0);
    }

    /// Known case 1: two episodes, `x_1 = −x_2 = u`. Then `x_i x_iᵀ = S = uuᵀ` for both, `b² = 0`,
    /// `ρ = 0` and Ledoit–Wolf returns the (1/N-normalized) sample covariance `uuᵀ / N`.
    #[test]
    fn ledoit_wolf_two_episodes_does_not_shrink() {
        let u = [1.0, -2.0, 0.5];
        let centre = [3.0, 1.0, -1.0];
        let mut v = Vec::new();
        for sign in [1.0, -1.0] {
            for k in 0..3 {
                v.push(centre[k] + sign * u[k]);
            }
        }
        let s = GradientSamples::from_ndq(2, 3, 1, v).unwrap();
        let lw = s.covariance(CovarianceEstimator::LedoitWolf).unwrap();
        assert_eq!(lw.shrinkage(), Some(0.0));
        for a in 0..3 {
            for b in 0..3 {
                assert!((lw.matrix()[(a, b)] - u[a] * u[b] / 2.0).abs() < 1e-15);
            }
        }
    }

    /// Known case 2, worked by hand in 2 dimensions with 4 episodes
    /// `x = (±1, 0), (0, ±2)` (already centred): `S = diag(1/2, 2)`, `μ = 5/4`,
    /// `δ² = 2·(3/4)² = 9/8`, `Σ‖x_i‖⁴ = 1 + 1 + 16 + 16 = 34`, `‖S‖² = 17/4`,
    /// `b² = (34 − 17)/16 = 17/16`, `ρ = (17/16)/(9/8) = 17/18`;
    /// `Σ_LW = diag(ρμ + (1−ρ)/2, ρμ + 2(1−ρ)) / 4`.
    #[test]
    fn ledoit_wolf_hand_worked_case() {
        let v = vec![1.0, 0.0, -1.0, 0.0, 0.0, 2.0, 0.0, -2.0];
        let s = GradientSamples::from_ndq(4, 2, 1, v).unwrap();
        let lw = s.covariance(CovarianceEstimator::LedoitWolf).unwrap();
        let rho = 17.0 / 18.0;
        assert!((lw.shrinkage().unwrap() - rho).abs() < 1e-15);
        let mu = 1.25;
        let m = lw.matrix();
        assert!((m[(0, 0)] - (rho * mu + (1.0 - rho) * 0.5) / 4.0).abs() < 1e-15);
        assert!((m[(1, 1)] - (rho * mu + (1.0 - rho) * 2.0) / 4.0).abs() < 1e-15);
        assert!(m[(0, 1)].abs() < 1e-15);
    }

    /// Ledoit–Wolf against a naive evaluation of its definition with explicit loops over the
    /// outer products `x_i x_iᵀ` (no use of the `Σ‖x‖⁴ − N‖S‖²` identity).
    #[test]
    fn ledoit_wolf_matches_naive_definition() {
        let (n, d, q) = (9, 2, 2);
        let v = lcg_values(n * d * q, 3);
        let s = GradientSamples::from_ndq(n, d, q, v.clone()).unwrap();
        let lw = s.covariance(CovarianceEstimator::LedoitWolf).unwrap();
        let dq = d * q;
        let at = |i: usize, a: usize| v[(i * d + a % d) * q + a / d];
        let mean: Vec<f64> = (0..dq)
            .map(|a| (0..n).map(|i| at(i, a)).sum::<f64>() / n as f64)
            .collect();
        let x = |i: usize, a: usize| at(i, a) - mean[a];
        let sm = |a: usize, b: usize| (0..n).map(|i| x(i, a) * x(i, b)).sum::<f64>() / n as f64;
        let mu = (0..dq).map(|a| sm(a, a)).sum::<f64>() / dq as f64;
        let mut delta2 = 0.0;
        let mut b2 = 0.0;
        for a in 0..dq {
            for b in 0..dq {
                let t = if a == b { mu } else { 0.0 };
                delta2 += (sm(a, b) - t).powi(2);
                for i in 0..n {
                    b2 += (x(i, a) * x(i, b) - sm(a, b)).powi(2);
                }
            }
        }
        b2 /= (n * n) as f64;
        let rho = b2.min(delta2) / delta2;
        assert!((lw.shrinkage().unwrap() - rho).abs() < 1e-12);
        for a in 0..dq {
            for b in 0..dq {
                let t = if a == b { rho * mu } else { 0.0 };
                let expected = (t + (1.0 - rho) * sm(a, b)) / n as f64;
                assert!((lw.matrix()[(a, b)] - expected).abs() < 1e-14);
            }
        }
    }

    #[test]
    fn factor_reproduces_the_matrix() {
        let (n, d, q) = (6, 2, 3);
        let s = GradientSamples::from_ndq(n, d, q, lcg_values(n * d * q, 4)).unwrap();
        for e in [CovarianceEstimator::Sample, CovarianceEstimator::LedoitWolf] {
            let c = s.covariance(e).unwrap();
            let f = c.factor().unwrap();
            let xtx = f.centred().transpose() * f.centred();
            for a in 0..d * q {
                for b in 0..d * q {
                    let id = if a == b { f.identity() } else { 0.0 };
                    let m = f.scale() * xtx[(a, b)] + id;
                    assert!((m - c.matrix()[(a, b)]).abs() < 1e-15, "{e}");
                }
            }
        }
        assert!(
            s.covariance(CovarianceEstimator::Diagonal)
                .unwrap()
                .factor()
                .is_none()
        );
    }

    #[test]
    fn bad_input_is_a_typed_error() {
        assert!(matches!(
            GradientSamples::from_ndq(2, 0, 1, vec![]),
            Err(GradientError::EmptySamples { .. })
        ));
        assert!(matches!(
            GradientSamples::from_ndq(2, 2, 1, vec![0.0; 3]),
            Err(GradientError::DimensionMismatch { .. })
        ));
        let mut v = vec![0.0; 12];
        v[(3 + 2) * 2 + 1] = f64::NAN; // episode 1, parameter 2, feature 1 (d = 3, q = 2)
        assert!(matches!(
            GradientSamples::from_ndq(2, 3, 2, v),
            Err(GradientError::NonFiniteSample {
                episode: 1,
                parameter: 2,
                feature: 1,
                ..
            })
        ));
        let one = GradientSamples::from_ndq(1, 2, 1, vec![1.0, 2.0]).unwrap();
        assert!(matches!(
            one.covariance(CovarianceEstimator::Sample),
            Err(GradientError::TooFewSamples { n_samples: 1, .. })
        ));
        let asym = Mat::from_fn(2, 2, |a, b| if a < b { 1.0 } else { 0.0 });
        assert!(matches!(
            JacobianCovariance::from_matrix(asym, 2, 1, 10, None, vec![]),
            Err(GradientError::InvalidCovariance(_))
        ));
        let id =
            JacobianCovariance::from_matrix(Mat::identity(4, 4), 2, 2, 10, None, vec![]).unwrap();
        assert!(!id.is_singular());
        assert_eq!(id.block(1, 1)[(0, 0)], 1.0);
        assert_eq!(id.block(0, 1)[(0, 0)], 0.0);
    }
}
