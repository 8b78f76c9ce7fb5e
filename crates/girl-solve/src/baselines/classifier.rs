//! The large-margin multi-class classifier (behavioural cloning; docs/method.md §8 "Baselines").
//!
//! For samples `(s_i, a_i)` and score features `F_i(a) ∈ R^p` (either action blocks of a state
//! basis, `F_i(a) = e_a ⊗ ψ̃(s_i)`, or arbitrary dense per-action features such as SCIRL's
//! `μ(s_i, a)`), minimize the regularized structured hinge loss
//!
//! ```text
//! L(θ) = (λ/2)‖θ‖² + (1/n) Σ_i [ max_a (θᵀF_i(a) + m·1[a ≠ a_i]) − θᵀF_i(a_i) ]
//! ```
//!
//! (margin `m = 1`, `λ = 1e-3`) by sub-gradient descent from `θ_0 = 0`:
//! `θ_{k+1} = θ_k − η_k (λθ_k + (1/n) Σ_i (F_i(a*_i) − F_i(a_i)))`, `η_k = 1/(λ(k+1))`, where
//! `a*_i` is the loss-augmented argmax (ties → lowest action), for 1000 iterations; the result is
//! the averaged iterate `θ̄ = (1/K) Σ_{k=1..K} θ_k` (Pegasos-style; Ratliff, Bagnell & Zinkevich
//! 2006 for the structured margin). The classifier's policy is `argmax_a θ̄ᵀF(s, a)`.

use girl_policy::StateBasis;

use super::{check_nonneg, check_samples, state_features};
use crate::lspi::Transitions;
use crate::{Result, SolveError};

/// Default regularization `λ = 1e-3` (docs/method.md §8).
pub const DEFAULT_CLASSIFIER_LAMBDA: f64 = 1e-3;
/// Default number of sub-gradient iterations, 1000 (docs/method.md §8).
pub const DEFAULT_CLASSIFIER_ITERATIONS: usize = 1000;

/// Settings of the large-margin classifier (module documentation).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LargeMarginClassifier {
    lambda: f64,
    iterations: usize,
    margin: f64,
}

impl Default for LargeMarginClassifier {
    fn default() -> Self {
        Self::new()
    }
}

/// A fitted classifier.
#[derive(Debug, Clone, PartialEq)]
pub struct ClassifierFit {
    /// The averaged iterate `θ̄` (length `p`; for block features `A·k`, block `a` at `a·k`).
    pub theta: Vec<f64>,
    /// `L(θ̄)`.
    pub objective: f64,
    /// Fraction of samples whose action is the classifier's argmax (ties → lowest action).
    pub training_accuracy: f64,
}

/// The score features of the samples.
enum Features<'a> {
    /// `F_i(a) = e_a ⊗ ψ̃_i`, `psi` is `n × k`.
    Blocks { psi: &'a [f64], k: usize },
    /// `F_i(a)` stored at `((i·A + a)·p ..)`.
    Dense { f: &'a [f64], p: usize },
}

impl Features<'_> {
    fn dim(&self, n_actions: usize) -> usize {
        match self {
            Features::Blocks { k, .. } => n_actions * k,
            Features::Dense { p, .. } => *p,
        }
    }

    #[inline]
    fn score(&self, theta: &[f64], n_actions: usize, i: usize, a: usize) -> f64 {
        match self {
            Features::Blocks { psi, k } => {
                dot(&theta[a * k..(a + 1) * k], &psi[i * k..(i + 1) * k])
            }
            Features::Dense { f, p } => {
                let o = (i * n_actions + a) * p;
                dot(theta, &f[o..o + p])
            }
        }
    }

    /// `g += scale · F_i(a)`.
    #[inline]
    fn add(&self, g: &mut [f64], n_actions: usize, i: usize, a: usize, scale: f64) {
        match self {
            Features::Blocks { psi, k } => {
                for (gj, x) in g[a * k..(a + 1) * k]
                    .iter_mut()
                    .zip(&psi[i * k..(i + 1) * k])
                {
                    *gj += scale * x;
                }
            }
            Features::Dense { f, p } => {
                let o = (i * n_actions + a) * p;
                for (gj, x) in g.iter_mut().zip(&f[o..o + p]) {
                    *gj += scale * x;
                }
            }
        }
    }
}

#[inline]
fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

impl LargeMarginClassifier {
    /// docs/method.md §8: `λ = 1e-3`, 1000 iterations, margin 1.
    pub fn new() -> Self {
        Self {
            lambda: DEFAULT_CLASSIFIER_LAMBDA,
            iterations: DEFAULT_CLASSIFIER_ITERATIONS,
            margin: 1.0,
        }
    }

    /// The regularization `λ > 0`.
    pub fn lambda(mut self, lambda: f64) -> Self {
        self.lambda = lambda;
        self
    }

    /// The number of sub-gradient iterations `K ≥ 1`.
    pub fn iterations(mut self, iterations: usize) -> Self {
        self.iterations = iterations;
        self
    }

    /// The margin `m ≥ 0` of the loss-augmented argmax.
    pub fn margin(mut self, margin: f64) -> Self {
        self.margin = margin;
        self
    }

    fn check(&self, n: usize, labels: &[usize], n_actions: usize) -> Result<()> {
        if !(self.lambda.is_finite() && self.lambda > 0.0) {
            return Err(SolveError::InvalidParameter(
                girl_mdp::InvalidParameter::without_value(
                    "lambda",
                    format!("must be finite and > 0, got {}", self.lambda),
                ),
            ));
        }
        check_nonneg("margin", self.margin)?;
        if self.iterations == 0 {
            return Err(SolveError::InvalidParameter(
                girl_mdp::InvalidParameter::without_value("iterations", "must be at least 1"),
            ));
        }
        if n == 0 || labels.len() != n || n_actions == 0 {
            return Err(SolveError::InvalidParameter(
                girl_mdp::InvalidParameter::without_value(
                    "labels",
                    format!(
                        "{} labels for {n} samples and {n_actions} actions",
                        labels.len()
                    ),
                ),
            ));
        }
        if let Some(i) = labels.iter().position(|&a| a >= n_actions) {
            return Err(SolveError::InvalidParameter(
                girl_mdp::InvalidParameter::without_value(
                    "labels",
                    format!("sample {i} has action {} of {n_actions}", labels[i]),
                ),
            ));
        }
        Ok(())
    }

    /// Fits on block features `F_i(a) = e_a ⊗ ψ̃_i` with `state_features` the `n × k` row-major
    /// `ψ̃(s_i)` and `labels` the actions `a_i < n_actions`. `θ` has `A·k` entries.
    pub fn fit_blocks(
        &self,
        state_features: &[f64],
        k: usize,
        n_actions: usize,
        labels: &[usize],
    ) -> Result<ClassifierFit> {
        let n = labels.len();
        if k == 0 || state_features.len() != n * k {
            return Err(SolveError::InvalidParameter(
                girl_mdp::InvalidParameter::without_value(
                    "state_features",
                    format!("expected {n} x {k} values, found {}", state_features.len()),
                ),
            ));
        }
        self.check(n, labels, n_actions)?;
        self.run(
            &Features::Blocks {
                psi: state_features,
                k,
            },
            n_actions,
            labels,
        )
    }

    /// Fits on dense features: `features[((i·A + a)·p)..][..p] = F_i(a)`. `θ` has `p` entries.
    pub fn fit_dense(
        &self,
        features: &[f64],
        p: usize,
        n_actions: usize,
        labels: &[usize],
    ) -> Result<ClassifierFit> {
        let n = labels.len();
        if p == 0 || features.len() != n * n_actions * p {
            return Err(SolveError::InvalidParameter(
                girl_mdp::InvalidParameter::without_value(
                    "features",
                    format!(
                        "expected {n} x {n_actions} x {p} values, found {}",
                        features.len()
                    ),
                ),
            ));
        }
        if features.iter().any(|v| !v.is_finite()) {
            return Err(SolveError::NonFinite {
                what: "classifier features",
            });
        }
        self.check(n, labels, n_actions)?;
        self.run(&Features::Dense { f: features, p }, n_actions, labels)
    }

    /// Behavioural cloning on transitions: block features of `basis` at each `s_i`, labels
    /// `a_i`. The classifier's policy is `GreedyPolicy::new(basis, n_actions, fit.theta)`.
    pub fn fit_transitions<B: StateBasis + ?Sized>(
        &self,
        samples: &Transitions,
        basis: &B,
        n_actions: usize,
    ) -> Result<ClassifierFit> {
        check_samples(samples, basis, n_actions)?;
        let n = samples.len();
        let psi = state_features(basis, (0..n).map(|i| samples.state(i)), n)?;
        self.fit_blocks(&psi, basis.dim(), n_actions, samples.actions())
    }

    fn run(&self, f: &Features<'_>, n_actions: usize, labels: &[usize]) -> Result<ClassifierFit> {
        crate::lspi::clear_simd_upper_state();
        let n = labels.len();
        let p = f.dim(n_actions);
        let lambda = self.lambda;
        let mut theta = vec![0.0; p];
        let mut avg = vec![0.0; p];
        let mut g = vec![0.0; p];
        let inv_n = 1.0 / n as f64;
        for k in 0..self.iterations {
            for (gj, t) in g.iter_mut().zip(&theta) {
                *gj = lambda * t;
            }
            for (i, &ai) in labels.iter().enumerate() {
                let star = self.augmented_argmax(f, &theta, n_actions, i, ai);
                if star != ai {
                    f.add(&mut g, n_actions, i, star, inv_n);
                    f.add(&mut g, n_actions, i, ai, -inv_n);
                }
            }
            let eta = 1.0 / (lambda * (k + 1) as f64);
            for (t, gj) in theta.iter_mut().zip(&g) {
                *t -= eta * gj;
            }
            for (m, t) in avg.iter_mut().zip(&theta) {
                *m += t;
            }
        }
        let inv_k = 1.0 / self.iterations as f64;
        avg.iter_mut().for_each(|m| *m *= inv_k);
        if avg.iter().any(|v| !v.is_finite()) {
            return Err(SolveError::NonFinite {
                what: "classifier parameters",
            });
        }
        let mut loss = 0.0;
        let mut correct = 0usize;
        for (i, &ai) in labels.iter().enumerate() {
            let star = self.augmented_argmax(f, &avg, n_actions, i, ai);
            let aug =
                f.score(&avg, n_actions, i, star) + if star != ai { self.margin } else { 0.0 };
            loss += aug - f.score(&avg, n_actions, i, ai);
            let best = (1..n_actions).fold(0, |b, a| {
                if f.score(&avg, n_actions, i, a) > f.score(&avg, n_actions, i, b) {
                    a
                } else {
                    b
                }
            });
            correct += usize::from(best == ai);
        }
        let objective = 0.5 * lambda * dot(&avg, &avg) + loss * inv_n;
        Ok(ClassifierFit {
            theta: avg,
            objective,
            training_accuracy: correct as f64 * inv_n,
        })
    }

    #[inline]
    fn augmented_argmax(
        &self,
        f: &Features<'_>,
        theta: &[f64],
        n_actions: usize,
        i: usize,
        ai: usize,
    ) -> usize {
        let mut best = 0;
        let mut best_v = f64::NEG_INFINITY;
        for a in 0..n_actions {
            let v = f.score(theta, n_actions, i, a) + if a != ai { self.margin } else { 0.0 };
            if v > best_v {
                best_v = v;
                best = a;
            }
        }
        best
    }
}
