//! Penalized maximum-likelihood fitting of a [`GibbsPolicy`] by Newton's method (docs/method.md §8;
//! paper, "Approximated Expert's Policy Parameters").
//!
//! Objective (convex in θ): `f(θ) = −Σ_t w_t log π_θ(a_t|s_t) + (λ/2)‖θ‖²`, with
//!
//! - gradient `∇_{θ_b} f = Σ_t w_t (π(b|s_t) − 1[a_t = b]) ψ(s_t)/τ + λ θ_b`,
//! - Hessian `∇²_{θ_b θ_c} f = Σ_t w_t π(b|s_t)(1[b = c] − π(c|s_t)) ψ(s_t)ψ(s_t)ᵀ/τ² + λ 1[b = c] I`,
//!
//! `b, c` the non-reference actions. The likelihood part of the Hessian is a sum of covariance
//! matrices (positive semi-definite), so with `λ > 0` the Hessian is positive definite, the
//! minimizer exists and is unique even when an action never appears in the data (its
//! unpenalized preference would diverge to −∞; docs/method.md §8 measured `‖θ‖ ~ 1e3–5e5` without the
//! penalty at 10–30 samples).
//!
//! Each Newton step solves `H Δ = −∇f` by a faer Cholesky factorization and backtracks
//! (halving, at most 60 times) until the Armijo condition
//! `f(θ + αΔ) ≤ f(θ) + 10⁻⁴ α ∇fᵀΔ + 10⁻¹² max(1, |f|)` holds (the last term absorbs the
//! rounding of `f` itself once the decrease is below it). Iteration stops when
//! `‖∇f‖∞ ≤ tol · max(1, |f|)` (`tol = 1e-10`) or after 100 Newton steps.

use faer::linalg::solvers::{DenseSolveCore, Solve};
use faer::{Mat, Side};
use girl_mdp::Dataset;

use crate::basis::StateBasis;
use crate::gibbs::{GibbsPolicy, MAX_ACTIONS, check_discrete_dataset, softmax_in_place};
use crate::{DifferentiablePolicy, PolicyError, Result};

/// Default L2 penalty `λ` of the Gibbs MLE (docs/method.md §8).
pub const DEFAULT_GIBBS_L2_PENALTY: f64 = 1e-2;

/// Settings of a Gibbs maximum-likelihood fit (see the module documentation).
///
/// ```
/// use girl_policy::GibbsMle;
/// let mle = GibbsMle::default();
/// assert_eq!(mle.l2_penalty(), 1e-2);
/// assert_eq!(mle.max_iterations(), 100);
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GibbsMle {
    l2_penalty: f64,
    max_iterations: usize,
    gradient_tolerance: f64,
}

impl Default for GibbsMle {
    /// `λ = 1e-2`, 100 Newton iterations, gradient tolerance `1e-10` (docs/method.md §8).
    fn default() -> Self {
        Self {
            l2_penalty: DEFAULT_GIBBS_L2_PENALTY,
            max_iterations: 100,
            gradient_tolerance: 1e-10,
        }
    }
}

/// The result of a [`GibbsMle`] fit.
#[derive(Debug, Clone, PartialEq)]
pub struct GibbsFit {
    /// The fitted policy (the template's basis, actions, reference and temperature, θ̂).
    pub policy: GibbsPolicy,
    /// `Σ_t w_t log π_θ̂(a_t|s_t)`, unpenalized.
    pub log_likelihood: f64,
    /// The minimized objective `−log_likelihood + (λ/2)‖θ̂‖²`.
    pub objective: f64,
    /// `‖∇f(θ̂)‖∞`.
    pub gradient_norm: f64,
    /// Newton steps taken.
    pub iterations: usize,
    /// Whether `‖∇f‖∞ ≤ tol · max(1, |f|)` was reached (false: iteration cap, or a line search
    /// that could not decrease `f`).
    pub converged: bool,
    /// Inverse Hessian of `f` at θ̂ (`d × d`, row-major): for unit weights and small `λ` the
    /// asymptotic covariance of θ̂ (inverse Fisher information).
    pub parameter_covariance: Vec<f64>,
}

/// Per-step data in the form Newton's method needs.
struct Problem<'a> {
    template: &'a GibbsPolicy,
    /// `T × k`, row-major.
    psi: Vec<f64>,
    actions: Vec<usize>,
    weights: Option<&'a [f64]>,
    k: usize,
    lambda: f64,
}

impl GibbsMle {
    /// The default parameters ([`Default`]).
    pub fn new() -> Self {
        Self::default()
    }

    /// Sets the L2 penalty `λ ≥ 0` (`λ = 0` is plain MLE, which may not exist).
    pub fn with_l2_penalty(mut self, l2_penalty: f64) -> Self {
        self.l2_penalty = l2_penalty;
        self
    }

    /// Sets the maximum number of Newton steps.
    pub fn with_max_iterations(mut self, max_iterations: usize) -> Self {
        self.max_iterations = max_iterations;
        self
    }

    /// Sets the relative gradient tolerance `tol` of the stopping rule.
    pub fn with_gradient_tolerance(mut self, tolerance: f64) -> Self {
        self.gradient_tolerance = tolerance;
        self
    }

    /// The L2 penalty `λ`.
    pub fn l2_penalty(&self) -> f64 {
        self.l2_penalty
    }

    /// The maximum number of Newton steps.
    pub fn max_iterations(&self) -> usize {
        self.max_iterations
    }

    /// The relative gradient tolerance.
    pub fn gradient_tolerance(&self) -> f64 {
        self.gradient_tolerance
    }

    /// Fits θ of `template` (basis, actions, reference and temperature kept; Newton starts from
    /// the template's θ, e.g. zeros) to every step of `data`.
    ///
    /// Errors: invalid parameters, a dataset with the wrong dimensions or with an action that is
    /// not an integer in `0..A` (naming episode and step), or a Hessian that is not positive
    /// definite (possible only with `λ = 0`).
    pub fn fit(&self, template: &GibbsPolicy, data: &Dataset) -> Result<GibbsFit> {
        self.fit_impl(template, data, None)
    }

    /// [`fit`](Self::fit) with one weight `w_t ≥ 0` per step (finite, not all zero).
    pub fn fit_weighted(
        &self,
        template: &GibbsPolicy,
        data: &Dataset,
        weights: &[f64],
    ) -> Result<GibbsFit> {
        crate::error::check_step_weights(data, weights)?;
        self.fit_impl(template, data, Some(weights))
    }

    fn check(&self) -> Result<()> {
        if !(self.l2_penalty.is_finite() && self.l2_penalty >= 0.0) {
            return Err(PolicyError::InvalidParameter(
                girl_mdp::InvalidParameter::new(
                    "l2_penalty",
                    self.l2_penalty,
                    "must be finite and non-negative",
                ),
            ));
        }
        if !(self.gradient_tolerance.is_finite() && self.gradient_tolerance > 0.0) {
            return Err(PolicyError::InvalidParameter(
                girl_mdp::InvalidParameter::new(
                    "gradient_tolerance",
                    self.gradient_tolerance,
                    "must be finite and positive",
                ),
            ));
        }
        Ok(())
    }

    fn fit_impl(
        &self,
        template: &GibbsPolicy,
        data: &Dataset,
        weights: Option<&[f64]>,
    ) -> Result<GibbsFit> {
        self.check()?;
        let basis = template.basis();
        check_discrete_dataset(data, basis.state_dim(), template.n_actions())?;
        let (n, k, steps) = (basis.state_dim(), basis.dim(), data.total_steps());
        let mut psi = vec![0.0; steps * k];
        for t in 0..steps {
            basis.evaluate(
                &data.states()[t * n..(t + 1) * n],
                &mut psi[t * k..(t + 1) * k],
            );
        }
        let problem = Problem {
            template,
            psi,
            actions: data.actions().iter().map(|&a| a as usize).collect(),
            weights,
            k,
            lambda: self.l2_penalty,
        };
        let d = template.n_params();
        let mut theta = template.params().to_vec();
        let mut iterations = 0;
        let mut converged = false;
        let (mut f, mut grad, mut hess) = problem.derivatives(&theta);
        loop {
            let gnorm = grad.iter().fold(0.0f64, |a, g| a.max(g.abs()));
            if gnorm <= self.gradient_tolerance * f.abs().max(1.0) {
                converged = true;
                break;
            }
            if iterations >= self.max_iterations {
                break;
            }
            let llt = hess.llt(Side::Lower).map_err(|_| {
                PolicyError::Linalg(
                    "the Gibbs MLE Hessian is not positive definite (use l2_penalty > 0)".into(),
                )
            })?;
            let rhs = Mat::from_fn(d, 1, |i, _| -grad[i]);
            let delta = llt.solve(&rhs);
            let slope: f64 = (0..d).map(|i| grad[i] * delta[(i, 0)]).sum();
            let slack = 1e-12 * f.abs().max(1.0);
            let mut alpha = 1.0;
            let mut accepted = None;
            let mut trial = vec![0.0; d];
            for _ in 0..60 {
                for i in 0..d {
                    trial[i] = theta[i] + alpha * delta[(i, 0)];
                }
                let f_trial = problem.objective(&trial);
                if f_trial <= f + 1e-4 * alpha * slope + slack {
                    accepted = Some(f_trial);
                    break;
                }
                alpha *= 0.5;
            }
            if accepted.is_none() {
                break;
            }
            iterations += 1;
            theta.copy_from_slice(&trial);
            (f, grad, hess) = problem.derivatives(&theta);
        }
        let gradient_norm = grad.iter().fold(0.0f64, |a, g| a.max(g.abs()));
        let parameter_covariance = match hess.llt(Side::Lower) {
            Ok(llt) => {
                let inv = llt.inverse();
                (0..d * d).map(|i| inv[(i / d, i % d)]).collect()
            }
            Err(_) => vec![f64::NAN; d * d],
        };
        let mut policy = template.clone();
        policy.set_params(&theta)?;
        let penalty = 0.5 * self.l2_penalty * theta.iter().map(|t| t * t).sum::<f64>();
        Ok(GibbsFit {
            policy,
            log_likelihood: penalty - f,
            objective: f,
            gradient_norm,
            iterations,
            converged,
            parameter_covariance,
        })
    }
}

impl Problem<'_> {
    /// Non-reference preferences of step `t` into `h[..A]` and the softmax into `p`; returns
    /// `−log π(a_t|s_t)`.
    #[inline]
    fn step(&self, theta: &[f64], t: usize, p: &mut [f64]) -> f64 {
        let policy = self.template;
        let (a_count, k) = (policy.n_actions(), self.k);
        let features = policy.state_action_basis();
        let psi = &self.psi[t * k..(t + 1) * k];
        let inv_t = 1.0 / policy.temperature();
        for b in 0..a_count {
            p[b] = match features.block_of(b) {
                Some(block) => {
                    let row = &theta[block * k..(block + 1) * k];
                    row.iter().zip(psi).map(|(x, y)| x * y).sum::<f64>() * inv_t
                }
                None => 0.0,
            };
        }
        let ha = p[self.actions[t]];
        softmax_in_place(&mut p[..a_count]) - ha
    }

    fn penalty(&self, theta: &[f64]) -> f64 {
        0.5 * self.lambda * theta.iter().map(|t| t * t).sum::<f64>()
    }

    fn objective(&self, theta: &[f64]) -> f64 {
        let mut p = [0.0f64; MAX_ACTIONS];
        let mut f = 0.0;
        for t in 0..self.actions.len() {
            let w = self.weights.map_or(1.0, |w| w[t]);
            if w != 0.0 {
                f += w * self.step(theta, t, &mut p);
            }
        }
        f + self.penalty(theta)
    }

    /// Objective, gradient and Hessian (`d × d`) at θ.
    fn derivatives(&self, theta: &[f64]) -> (f64, Vec<f64>, Mat<f64>) {
        let policy = self.template;
        let (a_count, k, d) = (policy.n_actions(), self.k, theta.len());
        let features = policy.state_action_basis();
        let blocks = d / k;
        let inv_t = 1.0 / policy.temperature();
        let mut p = [0.0f64; MAX_ACTIONS];
        let mut pb = [0.0f64; MAX_ACTIONS]; // probabilities indexed by block
        let mut f = 0.0;
        let mut grad = vec![0.0; d];
        let mut hess = vec![0.0; d * d];
        let mut outer = vec![0.0; k * k];
        for t in 0..self.actions.len() {
            let w = self.weights.map_or(1.0, |w| w[t]);
            if w == 0.0 {
                continue;
            }
            f += w * self.step(theta, t, &mut p);
            let psi = &self.psi[t * k..(t + 1) * k];
            let at = self.actions[t];
            for b in 0..a_count {
                if let Some(block) = features.block_of(b) {
                    pb[block] = p[b];
                    let c = w * (p[b] - f64::from(u8::from(b == at))) * inv_t;
                    for l in 0..k {
                        grad[block * k + l] += c * psi[l];
                    }
                }
            }
            let scale = w * inv_t * inv_t;
            for l in 0..k {
                for ll in 0..k {
                    outer[l * k + ll] = scale * psi[l] * psi[ll];
                }
            }
            for b in 0..blocks {
                for c in b..blocks {
                    let coef = pb[b] * (f64::from(u8::from(b == c)) - pb[c]);
                    for l in 0..k {
                        let row = (b * k + l) * d + c * k;
                        for ll in 0..k {
                            hess[row + ll] += coef * outer[l * k + ll];
                        }
                    }
                }
            }
        }
        for i in 0..d {
            grad[i] += self.lambda * theta[i];
        }
        f += self.penalty(theta);
        // Upper blocks were accumulated; mirror them and add λI.
        let h = Mat::from_fn(d, d, |i, j| {
            let (bi, bj) = (i / k, j / k);
            let v = if bi <= bj {
                hess[i * d + j]
            } else {
                hess[j * d + i]
            };
            v + if i == j { self.lambda } else { 0.0 }
        });
        (f, grad, h)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gaussian_mle::tests::simulate;
    use girl_mdp::DatasetBuilder;
    use rand::RngExt;

    /// Mountain-car-like states: p ~ U[−1.2, 0.6], v ~ U[−0.07, 0.07].
    fn mountain_car_states(rng: &mut girl_mdp::rng::ChaCha8Rng, s: &mut [f64]) {
        s[0] = rng.random_range(-1.2..0.6);
        s[1] = rng.random_range(-0.07..0.07);
    }

    /// A known expert: pushes left (0) when v < 0, right (2) when v > 0, rarely coasts (1).
    fn expert() -> GibbsPolicy {
        GibbsPolicy::mountain_car(vec![-0.5, -0.4, -40.0, -1.0, 0.3, -15.0]).unwrap()
    }

    /// `−Σ_t g_t + λθ` from the policy's own scores.
    fn gradient_from_scores(policy: &GibbsPolicy, data: &Dataset, lambda: f64) -> Vec<f64> {
        let d = policy.n_params();
        let n = data.state_dim();
        let mut grad: Vec<f64> = policy.params().iter().map(|t| lambda * t).collect();
        let mut g = vec![0.0; d];
        for t in 0..data.total_steps() {
            policy.score(
                &data.states()[t * n..(t + 1) * n],
                &data.actions()[t..t + 1],
                &mut g,
            );
            for i in 0..d {
                grad[i] -= g[i];
            }
        }
        grad
    }

    #[test]
    fn recovers_a_known_policy_within_four_standard_errors() {
        let truth = expert();
        let data = simulate(&truth, 400, 50, 31, mountain_car_states);
        let template = GibbsPolicy::mountain_car(vec![0.0; 6]).unwrap();
        let fit = GibbsMle::default().fit(&template, &data).unwrap();
        assert!(fit.converged, "{fit:?}");
        assert!(fit.iterations < 30);
        let d = 6;
        let z: Vec<f64> = (0..d)
            .map(|i| {
                (fit.policy.params()[i] - truth.params()[i])
                    / fit.parameter_covariance[i * d + i].sqrt()
            })
            .collect();
        println!("gibbs: iterations {} z = {z:.3?}", fit.iterations);
        assert!(z.iter().all(|z| z.abs() < 4.0), "{z:?}");
        // The gradient is zero at the solution (checked with the policy's own scores).
        let grad = gradient_from_scores(&fit.policy, &data, DEFAULT_GIBBS_L2_PENALTY);
        let tol = 1e-10 * fit.objective.abs().max(1.0);
        assert!(grad.iter().all(|g| g.abs() <= tol), "{grad:?}");
        assert!(fit.gradient_norm <= tol);
        // The log-likelihood matches a direct computation.
        let direct: f64 = (0..data.total_steps())
            .map(|t| {
                let s = &data.states()[2 * t..2 * t + 2];
                let mut h = [0.0; 3];
                fit.policy.preferences(s, &mut h);
                let a = data.actions()[t] as usize;
                (h[a].exp() / h.iter().map(|x| x.exp()).sum::<f64>()).ln()
            })
            .sum();
        assert!((fit.log_likelihood - direct).abs() <= 1e-10 * direct.abs());
        let penalty = 0.5 * 1e-2 * fit.policy.params().iter().map(|t| t * t).sum::<f64>();
        assert!((fit.objective - (penalty - fit.log_likelihood)).abs() < 1e-9);
    }

    #[test]
    fn actions_never_taken_still_have_a_finite_penalized_fit() {
        let truth = expert();
        let full = simulate(&truth, 5, 20, 32, mountain_car_states);
        let mut b = DatasetBuilder::new(2, 1, 1);
        for t in 0..full.total_steps() {
            if full.actions()[t] != 1.0 {
                b.push_step(
                    &full.states()[2 * t..2 * t + 2],
                    &full.actions()[t..t + 1],
                    &[0.0],
                )
                .unwrap();
            }
        }
        b.end_episode(false).unwrap();
        let data = b.build().unwrap();
        assert!(data.actions().iter().all(|&a| a != 1.0));
        let template = GibbsPolicy::mountain_car(vec![0.0; 6]).unwrap();
        let fit = GibbsMle::default().fit(&template, &data).unwrap();
        assert!(fit.converged);
        let norm = fit
            .policy
            .params()
            .iter()
            .map(|t| t * t)
            .sum::<f64>()
            .sqrt();
        assert!(norm.is_finite() && norm < 1e4, "{norm}");
        // Coasting is (much) less likely than either push everywhere in the data.
        let mut probs = [0.0; 3];
        fit.policy.probabilities(&data.states()[..2], &mut probs);
        assert!(probs[1] < probs[0].max(probs[2]));
        let grad = gradient_from_scores(&fit.policy, &data, DEFAULT_GIBBS_L2_PENALTY);
        assert!(
            grad.iter()
                .all(|g| g.abs() <= 1e-10 * fit.objective.abs().max(1.0))
        );
        // Ten samples (one partial episode in docs/method.md §8) work too.
        let tiny = data.prefix(1).unwrap();
        let mut b = DatasetBuilder::new(2, 1, 1);
        for t in 0..10 {
            b.push_step(
                &tiny.states()[2 * t..2 * t + 2],
                &tiny.actions()[t..t + 1],
                &[0.0],
            )
            .unwrap();
        }
        b.end_episode(false).unwrap();
        let fit = GibbsMle::default()
            .fit(&template, &b.build().unwrap())
            .unwrap();
        assert!(fit.converged);
    }

    #[test]
    fn iteration_cap_and_determinism() {
        let data = simulate(&expert(), 20, 50, 33, mountain_car_states);
        let template = GibbsPolicy::mountain_car(vec![0.0; 6]).unwrap();
        let capped = GibbsMle::default()
            .with_max_iterations(1)
            .fit(&template, &data)
            .unwrap();
        assert_eq!((capped.iterations, capped.converged), (1, false));
        let a = GibbsMle::default().fit(&template, &data).unwrap();
        let b = GibbsMle::default().fit(&template, &data).unwrap();
        assert_eq!(a, b);
        let other = simulate(&expert(), 20, 50, 34, mountain_car_states);
        assert_ne!(a, GibbsMle::default().fit(&template, &other).unwrap());
        // Starting from the solution takes no step.
        let again = GibbsMle::default().fit(&a.policy, &data).unwrap();
        assert_eq!((again.iterations, again.converged), (0, true));
    }

    #[test]
    fn integer_weights_are_repeated_steps() {
        let data = simulate(&expert(), 3, 20, 35, mountain_car_states);
        let weights: Vec<f64> = (0..60).map(|t| f64::from(t % 3)).collect();
        let mut b = DatasetBuilder::new(2, 1, 1);
        for t in 0..60 {
            for _ in 0..(t % 3) {
                b.push_step(
                    &data.states()[2 * t..2 * t + 2],
                    &data.actions()[t..t + 1],
                    &[0.0],
                )
                .unwrap();
            }
        }
        b.end_episode(false).unwrap();
        let template = GibbsPolicy::mountain_car(vec![0.0; 6]).unwrap();
        let w = GibbsMle::default()
            .fit_weighted(&template, &data, &weights)
            .unwrap();
        let r = GibbsMle::default()
            .fit(&template, &b.build().unwrap())
            .unwrap();
        for (x, y) in w.policy.params().iter().zip(r.policy.params()) {
            assert!((x - y).abs() < 1e-8 * x.abs().max(1.0), "{x} vs {y}");
        }
        assert!(matches!(
            GibbsMle::default().fit_weighted(&template, &data, &weights[1..]),
            Err(PolicyError::InvalidWeights(_))
        ));
    }

    #[test]
    fn bad_data_and_options_are_typed_errors() {
        let template = GibbsPolicy::mountain_car(vec![0.0; 6]).unwrap();
        let mut b = DatasetBuilder::new(2, 1, 1);
        b.push_step(&[0.0, 0.0], &[0.0], &[0.0]).unwrap();
        b.end_episode(false).unwrap();
        b.push_step(&[0.0, 0.0], &[2.0], &[0.0]).unwrap();
        b.push_step(&[0.0, 0.0], &[7.0], &[0.0]).unwrap();
        b.end_episode(false).unwrap();
        let data = b.build().unwrap();
        assert_eq!(
            GibbsMle::default().fit(&template, &data),
            Err(PolicyError::ActionOutOfRange {
                episode: 1,
                step: 1,
                value: 7.0,
                n_actions: 3
            })
        );
        let ok = data.prefix(1).unwrap();
        assert!(matches!(
            GibbsMle::default()
                .with_l2_penalty(-1.0)
                .fit(&template, &ok),
            Err(PolicyError::InvalidParameter(p)) if p.name == "l2_penalty"
        ));
        assert!(matches!(
            GibbsMle::default()
                .with_gradient_tolerance(0.0)
                .fit(&template, &ok),
            Err(PolicyError::InvalidParameter(_))
        ));
        let mut b = DatasetBuilder::new(1, 1, 1);
        b.push_step(&[0.0], &[0.0], &[0.0]).unwrap();
        b.end_episode(false).unwrap();
        assert!(matches!(
            GibbsMle::default().fit(&template, &b.build().unwrap()),
            Err(PolicyError::DatasetShape { .. })
        ));
    }
}
