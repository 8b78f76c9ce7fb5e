//! The discounted Riccati iteration and the paper's expert policy (docs/method.md §2).

use faer::linalg::solvers::Solve;
use faer::{Mat, Side};
use girl_policy::{GaussianPolicy, MeanModel};

use super::Lqr;
use crate::linalg::{all_finite, frobenius, symmetrized};
use crate::{EnvError, Result};

/// Iteration cap of the Riccati iteration (docs/method.md §2 Decision).
pub(crate) const RICCATI_MAX_ITERATIONS: usize = 10_000;
/// Relative tolerance of the Riccati stopping rule (docs/method.md §2 Decision).
pub(crate) const RICCATI_TOLERANCE: f64 = 1e-14;
/// Tolerance on `Σω = 1` for weights on the simplex.
pub(crate) const SIMPLEX_TOLERANCE: f64 = 1e-9;

/// The converged discounted Riccati iteration for one weight vector (see
/// [`Lqr::riccati`]).
#[derive(Debug, Clone)]
pub struct RiccatiSolution {
    /// The optimal gain `K = −γ(R + γBᵀPB)⁻¹BᵀPA` (`m × n`, `a = K s`).
    pub gain: Mat<f64>,
    /// The value matrix `P = Q + KᵀRK + γ(A + BK)ᵀP(A + BK)` (`n × n`, symmetric): the optimal
    /// noise-free cost-to-go is `sᵀPs`.
    pub value_matrix: Mat<f64>,
    /// Iterations performed until the stopping rule held.
    pub iterations: usize,
}

impl Lqr {
    /// Checks that `weights` has one finite entry per objective, all `≥ 0`, summing to 1 within
    /// 1e-9 (the simplex of docs/method.md §1).
    pub fn check_weights(&self, weights: &[f64]) -> Result<()> {
        let q = self.n_objectives();
        if weights.len() != q {
            return Err(EnvError::WeightsLength {
                expected: q,
                found: weights.len(),
            });
        }
        if let Some(i) = weights.iter().position(|w| !(w.is_finite() && *w >= 0.0)) {
            return Err(EnvError::WeightsNotOnSimplex {
                reason: format!("weight {i} is {} (must be finite and >= 0)", weights[i]),
            });
        }
        let sum: f64 = weights.iter().sum();
        if (sum - 1.0).abs() > SIMPLEX_TOLERANCE {
            return Err(EnvError::WeightsNotOnSimplex {
                reason: format!("the weights sum to {sum}, not 1 (tolerance 1e-9)"),
            });
        }
        Ok(())
    }

    /// The scalarized costs `(Q, R) = (Σ ω_i Q_i, Σ ω_i R_i)`.
    pub(crate) fn scalarized(&self, weights: &[f64]) -> (Mat<f64>, Mat<f64>) {
        let (n, m) = (self.state_dim(), self.action_dim());
        let mut q = Mat::<f64>::zeros(n, n);
        let mut r = Mat::<f64>::zeros(m, m);
        for (i, &w) in weights.iter().enumerate() {
            q += w * &self.q[i];
            r += w * &self.r[i];
        }
        (q, r)
    }

    /// The discounted Riccati iteration for `Q = Σ ω_i Q_i`, `R = Σ ω_i R_i` (docs/method.md §2):
    /// from `P₀ = Q` (one step of value iteration from `P = 0`, so the iterates increase
    /// monotonically to the stabilizing solution), repeat
    /// `K_k = −γ(R + γBᵀP_kB)⁻¹BᵀP_kA`, `P_{k+1} = Q + K_kᵀRK_k + γ(A + BK_k)ᵀP_k(A + BK_k)`
    /// (symmetrized) until `‖P_{k+1} − P_k‖_F ≤ 1e-14·max(‖P_{k+1}‖_F, ‖Q‖_F + ‖R‖_F)` (the
    /// Decision of §2), and return `P = P_{k+1}` with the gain `K` computed from it.
    ///
    /// Errors: weights not on the simplex ([`EnvError::WeightsLength`],
    /// [`EnvError::WeightsNotOnSimplex`]); `γ = 1` ([`EnvError::UndiscountedInfiniteHorizon`]);
    /// `R + γBᵀPB` not positive definite at some iteration ([`EnvError::NotPositiveDefinite`]);
    /// no convergence within 10 000 iterations or divergence
    /// ([`EnvError::RiccatiNotConverged`]).
    pub fn riccati(&self, weights: &[f64]) -> Result<RiccatiSolution> {
        self.check_weights(weights)?;
        if self.gamma >= 1.0 {
            return Err(EnvError::UndiscountedInfiniteHorizon);
        }
        let g = self.gamma;
        let (q, r) = self.scalarized(weights);
        let floor = frobenius(q.as_ref()) + frobenius(r.as_ref());
        let (a, b) = (&self.a, &self.b);
        let gain = |p: &Mat<f64>, iteration: usize| -> Result<Mat<f64>> {
            let h = symmetrized(&(&r + g * (b.transpose() * p * b)));
            let llt = h
                .llt(Side::Lower)
                .map_err(|_| EnvError::NotPositiveDefinite {
                    what: format!("R + γBᵀPB at Riccati iteration {iteration}"),
                    semidefinite: false,
                })?;
            let rhs = (-g) * (b.transpose() * p * a);
            Ok(llt.solve(&rhs))
        };
        let mut p = q.clone();
        let mut last_change = f64::NAN;
        for k in 0..RICCATI_MAX_ITERATIONS {
            let kk = gain(&p, k)?;
            let f = a + b * &kk;
            let next =
                symmetrized(&(&q + kk.transpose() * &r * &kk + g * (f.transpose() * &p * &f)));
            last_change = frobenius((&next - &p).as_ref());
            let scale = frobenius(next.as_ref()).max(floor);
            if !last_change.is_finite() || !all_finite(next.as_ref()) {
                return Err(EnvError::RiccatiNotConverged {
                    iterations: k + 1,
                    last_change,
                });
            }
            p = next;
            if last_change <= RICCATI_TOLERANCE * scale {
                let gain = gain(&p, k + 1)?;
                return Ok(RiccatiSolution {
                    gain,
                    value_matrix: p,
                    iterations: k + 1,
                });
            }
        }
        Err(EnvError::RiccatiNotConverged {
            iterations: RICCATI_MAX_ITERATIONS,
            last_change,
        })
    }

    /// The optimal gain `K` (`m × n`, `a = K s`) for `Q = Σ ω_i Q_i`, `R = Σ ω_i R_i` under
    /// discount `γ`: the [`riccati`](Self::riccati) iteration (docs/method.md §2; `P₀ = Q`,
    /// stopping rule of the §2 Decision, error after 10 000 iterations or when `R + γBᵀPB` is
    /// not positive definite). `weights` must lie on the simplex (finite, `≥ 0`, summing to 1
    /// within 1e-9); requires `γ < 1`.
    pub fn optimal_gain(&self, weights: &[f64]) -> Result<Mat<f64>> {
        Ok(self.riccati(weights)?.gain)
    }

    /// The paper's expert (docs/method.md §2): `a ~ N(K s, std²·I)` with `K` the
    /// [`optimal_gain`](Self::optimal_gain) for `weights`.
    ///
    /// The mean model is `MeanModel::Diagonal` (θ = diag K, `d = n`) when the problem
    /// [`is_decoupled`](Self::is_decoupled) (`A`, `B` and every `Q_i`, `R_i` diagonal, so `K`
    /// is diagonal), otherwise `MeanModel::Linear` (θ = K row-major, `d = m·n`).
    pub fn expert_policy(&self, weights: &[f64], std: f64) -> Result<GaussianPolicy> {
        let k = self.optimal_gain(weights)?;
        let (n, m) = (self.state_dim(), self.action_dim());
        let policy = if self.is_decoupled() {
            GaussianPolicy::isotropic(
                MeanModel::Diagonal { dim: n },
                (0..n).map(|j| k[(j, j)]).collect(),
                std,
            )?
        } else {
            GaussianPolicy::isotropic(
                MeanModel::Linear {
                    state_dim: n,
                    action_dim: m,
                },
                (0..m)
                    .flat_map(|i| (0..n).map(move |j| (i, j)))
                    .map(|(i, j)| k[(i, j)])
                    .collect(),
                std,
            )?
        };
        Ok(policy)
    }
}
