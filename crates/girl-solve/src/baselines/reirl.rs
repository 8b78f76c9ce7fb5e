//! Relative-entropy IRL (Boularias, Kober & Peters, AISTATS 2011), as configured in docs/method.md §8
//! "Baselines".
//!
//! With the expert's mean discounted feature counts `μ̂_E = (1/N) Σ_i Σ_t γᵗ φ(s_t)` and the
//! discounted feature counts `f(τ_j)` of `M` trajectories of a sampling policy, the dual of the
//! relative-entropy program is maximized by sub-gradient ascent from `θ_0 = 0`:
//!
//! ```text
//! w_j(θ) = exp(θᵀf(τ_j)) / Σ_l exp(θᵀf(τ_l))          (importance weights)
//! g(θ)   = μ̂_E − Σ_j w_j(θ) f(τ_j) − ε·sign(θ)
//! θ_k    = θ_{k−1} + (α/√k) g(θ_{k−1}),   k = 1..K
//! ```
//!
//! with `α = 0.1`, `K = 500`, `ε = 0` (docs/method.md §8). The weights are computed around
//! `max_j θᵀf(τ_j)`, so large scores do not overflow. The reward is `r̂(s) = θ_Kᵀφ(s)`.
//! (The importance weights are `∝ exp(θᵀf(τ))` as docs/method.md §8 states; the sampling policy's
//! own trajectory probabilities, uniform per step, are not divided out.)

use girl_mdp::Dataset;

use super::check_nonneg;
use crate::{Result, SolveError};

/// Default step scale `α = 0.1` (steps `α/√k`; docs/method.md §8).
pub const DEFAULT_REIRL_STEP: f64 = 0.1;
/// Default number of sub-gradient iterations, 500 (docs/method.md §8).
pub const DEFAULT_REIRL_ITERATIONS: usize = 500;

/// Relative-entropy IRL parameters (module documentation).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RelativeEntropyIrl {
    step: f64,
    iterations: usize,
    epsilon: f64,
}

impl Default for RelativeEntropyIrl {
    fn default() -> Self {
        Self::new()
    }
}

/// Relative-entropy IRL's output.
#[derive(Debug, Clone, PartialEq)]
pub struct ReirlFit {
    /// `θ_K` (length `q`): the reward `r̂(s) = θᵀφ(s)`.
    pub reward_weights: Vec<f64>,
    /// `‖g(θ_{K−1})‖₂`, the last sub-gradient's norm.
    pub last_gradient_norm: f64,
    /// The effective sample size `1/Σ_j w_j²` of the final importance weights.
    pub effective_sample_size: f64,
}

/// Per-episode discounted feature counts `f(τ_i) = Σ_t γᵗ φ(s_t, a_t)`, `N × q` row-major (the
/// dataset's reward features).
pub fn discounted_feature_counts(data: &Dataset, gamma: f64) -> Result<Vec<f64>> {
    girl_mdp::Discount::new(gamma)?;
    let q = data.feature_dim();
    let mut out = vec![0.0; data.n_episodes() * q];
    for (i, ep) in data.episodes().enumerate() {
        let row = &mut out[i * q..(i + 1) * q];
        let mut disc = 1.0;
        for t in 0..ep.len() {
            for (o, f) in row.iter_mut().zip(ep.features(t)) {
                *o += disc * f;
            }
            disc *= gamma;
        }
    }
    Ok(out)
}

impl RelativeEntropyIrl {
    /// docs/method.md §8: `α = 0.1`, 500 iterations, `ε = 0`.
    pub fn new() -> Self {
        Self {
            step: DEFAULT_REIRL_STEP,
            iterations: DEFAULT_REIRL_ITERATIONS,
            epsilon: 0.0,
        }
    }

    /// The step scale `α > 0`.
    pub fn step(mut self, step: f64) -> Self {
        self.step = step;
        self
    }

    /// The number of iterations `K ≥ 1`.
    pub fn iterations(mut self, iterations: usize) -> Self {
        self.iterations = iterations;
        self
    }

    /// The ℓ1 slack `ε ≥ 0` of the feature-matching constraint.
    pub fn epsilon(mut self, epsilon: f64) -> Self {
        self.epsilon = epsilon;
        self
    }

    /// Runs the ascent with the expert's mean feature counts `expert` (length `q`, e.g.
    /// [`crate::expert_feature_expectations`]) and the sampling policy's per-trajectory counts
    /// `sampled` (`M × q` row-major, e.g. [`discounted_feature_counts`]).
    pub fn fit(&self, expert: &[f64], sampled: &[f64]) -> Result<ReirlFit> {
        if !(self.step.is_finite() && self.step > 0.0) {
            return Err(SolveError::InvalidParameter(
                girl_mdp::InvalidParameter::without_value(
                    "step",
                    format!("must be finite and > 0, got {}", self.step),
                ),
            ));
        }
        check_nonneg("epsilon", self.epsilon)?;
        if self.iterations == 0 {
            return Err(SolveError::InvalidParameter(
                girl_mdp::InvalidParameter::without_value("iterations", "must be at least 1"),
            ));
        }
        let q = expert.len();
        if q == 0 || sampled.is_empty() || !sampled.len().is_multiple_of(q) {
            return Err(SolveError::FeatureCountMismatch {
                what: "sampled feature counts",
                expected: q,
                found: sampled.len(),
            });
        }
        if expert.iter().chain(sampled).any(|v| !v.is_finite()) {
            return Err(SolveError::NonFinite {
                what: "feature counts",
            });
        }
        crate::lspi::clear_simd_upper_state();
        let m = sampled.len() / q;
        let mut theta = vec![0.0; q];
        let mut g = vec![0.0; q];
        let mut w = vec![0.0; m];
        let mut last_norm = 0.0;
        for k in 1..=self.iterations {
            self.gradient(expert, sampled, &theta, &mut w, &mut g);
            last_norm = g.iter().map(|x| x * x).sum::<f64>().sqrt();
            let eta = self.step / (k as f64).sqrt();
            for (t, gj) in theta.iter_mut().zip(&g) {
                *t += eta * gj;
            }
        }
        self.gradient(expert, sampled, &theta, &mut w, &mut g);
        let ess = 1.0 / w.iter().map(|x| x * x).sum::<f64>();
        if theta.iter().any(|v| !v.is_finite()) {
            return Err(SolveError::NonFinite {
                what: "relative-entropy IRL parameters",
            });
        }
        Ok(ReirlFit {
            reward_weights: theta,
            last_gradient_norm: last_norm,
            effective_sample_size: ess,
        })
    }

    /// Writes the importance weights into `w` and the sub-gradient into `g`.
    fn gradient(
        &self,
        expert: &[f64],
        sampled: &[f64],
        theta: &[f64],
        w: &mut [f64],
        g: &mut [f64],
    ) {
        let q = theta.len();
        for (j, wj) in w.iter_mut().enumerate() {
            *wj = sampled[j * q..(j + 1) * q]
                .iter()
                .zip(theta)
                .map(|(f, t)| f * t)
                .sum();
        }
        let max = w.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let mut total = 0.0;
        for wj in w.iter_mut() {
            *wj = (*wj - max).exp();
            total += *wj;
        }
        w.iter_mut().for_each(|wj| *wj /= total);
        g.copy_from_slice(expert);
        for (j, wj) in w.iter().enumerate() {
            for (gc, f) in g.iter_mut().zip(&sampled[j * q..(j + 1) * q]) {
                *gc -= wj * f;
            }
        }
        if self.epsilon > 0.0 {
            for (gc, t) in g.iter_mut().zip(theta) {
                if *t != 0.0 {
                    *gc -= self.epsilon * t.signum();
                }
            }
        }
    }
}
