//! SCIRL, structured classification-based IRL (Klein, Geist, Piot & Pietquin, NIPS 2012), as
//! configured in docs/method.md §8 "Baselines".
//!
//! 1. **LSTD-μ**: the expert's discounted feature expectation
//!    `μ(s, a) = E[Σ_t γᵗ φ(s_t) | s_0 = s, a_0 = a, π_E]` is approximated as `μ(s, a) ≈ Ξᵀψ(s, a)`
//!    on the state-action features `ψ` (action blocks, `A·k`), with `Ξ ∈ R^{A·k × q}` solving
//!    `(Σ_i ψ_i (ψ_i − γψ′_i)ᵀ + ρI) Ξ = Σ_i ψ_i y_iᵀ` over the expert's transitions:
//!    on-policy, `ψ′_i = ψ(s′_i, a_{i+1})` and `y_i = φ(s_i)`; at a terminal transition the goal
//!    is absorbing (as in LSPI, docs/method.md §8 Decision): `ψ′_i = 0`, `y_i = φ(s_i) + γφ(s′_i)/(1 − γ)`.
//!    Transitions whose next action is unknown (the end of a truncated or budget-cut episode)
//!    are left out of this regression. `ρ = 1e-5`.
//! 2. **Heuristic** for actions the expert did not take: `μ(s_i, b) = γ μ(s_i, a_i)` for
//!    `b ≠ a_i`.
//! 3. **Classification**: the large-margin classifier ([`LargeMarginClassifier`]) with score
//!    `θᵀμ(s, a)` on the expert's samples gives `θ ∈ R^q`; the reward is `r̂(s) = θᵀφ(s)`.

use faer::Mat;
use girl_policy::StateBasis;

use super::{
    LargeMarginClassifier, check_gamma, check_nonneg, check_samples, ridge_solve, state_features,
};
use crate::lspi::Transitions;
use crate::{ClassifierFit, Result, SolveError};

/// Default LSTD-μ ridge `1e-5` (docs/method.md §8).
pub const DEFAULT_SCIRL_RIDGE: f64 = 1e-5;

/// SCIRL parameters (module documentation): `γ = 0.9`, ridge `1e-5`, the default classifier.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Scirl {
    gamma: f64,
    ridge: f64,
    classifier: LargeMarginClassifier,
}

/// SCIRL's output.
#[derive(Debug, Clone, PartialEq)]
pub struct ScirlFit {
    /// `θ` (length `q`): the reward `r̂(s) = θᵀφ(s)`.
    pub reward_weights: Vec<f64>,
    /// `μ̂(s_i, a_i)` for every expert sample, `n × q` row-major.
    pub feature_expectations: Vec<f64>,
    /// Transitions used by LSTD-μ.
    pub lstd_samples: usize,
    /// The classification step.
    pub classifier: ClassifierFit,
}

impl Scirl {
    /// docs/method.md §8 defaults with discount `gamma ∈ (0, 1)`.
    pub fn new(gamma: f64) -> Self {
        Self {
            gamma,
            ridge: DEFAULT_SCIRL_RIDGE,
            classifier: LargeMarginClassifier::new(),
        }
    }

    /// The LSTD-μ ridge `ρ ≥ 0`.
    pub fn ridge(mut self, ridge: f64) -> Self {
        self.ridge = ridge;
        self
    }

    /// The classifier of step 3.
    pub fn classifier(mut self, classifier: LargeMarginClassifier) -> Self {
        self.classifier = classifier;
        self
    }

    /// Runs SCIRL on the expert's transitions with Q-feature state basis `q_basis` (`k`) and
    /// reward features `reward_basis` (`φ`, `q`), for `n_actions` actions.
    pub fn fit<B, F>(
        &self,
        expert: &Transitions,
        q_basis: &B,
        reward_basis: &F,
        n_actions: usize,
    ) -> Result<ScirlFit>
    where
        B: StateBasis + ?Sized,
        F: StateBasis + ?Sized,
    {
        check_gamma(self.gamma)?;
        check_nonneg("ridge", self.ridge)?;
        check_samples(expert, q_basis, n_actions)?;
        if reward_basis.state_dim() != expert.state_dim() {
            return Err(SolveError::InvalidParameter(
                girl_mdp::InvalidParameter::without_value(
                    "reward_basis",
                    "state dimension differs from the samples'",
                ),
            ));
        }
        let gamma = self.gamma;
        let (n, k, q) = (expert.len(), q_basis.dim(), reward_basis.dim());
        let dim = n_actions * k;
        let psi = state_features(q_basis, (0..n).map(|i| expert.state(i)), n)?;
        let psi_next = state_features(q_basis, (0..n).map(|i| expert.next_state(i)), n)?;
        let phi = state_features(reward_basis, (0..n).map(|i| expert.state(i)), n)?;
        let phi_next = state_features(reward_basis, (0..n).map(|i| expert.next_state(i)), n)?;
        let mut a = Mat::<f64>::zeros(dim, dim);
        let mut b = Mat::<f64>::zeros(dim, q);
        let mut used = 0usize;
        let mut y = vec![0.0; q];
        for i in 0..n {
            let ai = expert.action(i);
            let next = if expert.is_terminal(i) {
                None
            } else {
                match expert.next_action(i) {
                    Some(an) => Some(an),
                    None => continue,
                }
            };
            used += 1;
            let pi = &psi[i * k..(i + 1) * k];
            for r in 0..k {
                for c in 0..k {
                    a[(ai * k + r, ai * k + c)] += pi[r] * pi[c];
                }
            }
            y.copy_from_slice(&phi[i * q..(i + 1) * q]);
            match next {
                Some(an) => {
                    let pn = &psi_next[i * k..(i + 1) * k];
                    for r in 0..k {
                        for c in 0..k {
                            a[(ai * k + r, an * k + c)] -= gamma * pi[r] * pn[c];
                        }
                    }
                }
                None => {
                    for (yj, f) in y.iter_mut().zip(&phi_next[i * q..(i + 1) * q]) {
                        *yj += gamma * f / (1.0 - gamma);
                    }
                }
            }
            for r in 0..k {
                for c in 0..q {
                    b[(ai * k + r, c)] += pi[r] * y[c];
                }
            }
        }
        let xi = ridge_solve(&a, self.ridge, &b, "LSTD-mu")?;
        // μ̂(s_i, a_i) = Ξᵀψ(s_i, a_i) and the heuristic for the other actions.
        let mut mu = vec![0.0; n * q];
        let mut features = vec![0.0; n * n_actions * q];
        for i in 0..n {
            let ai = expert.action(i);
            let pi = &psi[i * k..(i + 1) * k];
            for c in 0..q {
                let mut m = 0.0;
                for r in 0..k {
                    m += xi[(ai * k + r, c)] * pi[r];
                }
                mu[i * q + c] = m;
            }
            for bact in 0..n_actions {
                let scale = if bact == ai { 1.0 } else { gamma };
                let o = (i * n_actions + bact) * q;
                for c in 0..q {
                    features[o + c] = scale * mu[i * q + c];
                }
            }
        }
        let classifier = self
            .classifier
            .fit_dense(&features, q, n_actions, expert.actions())?;
        Ok(ScirlFit {
            reward_weights: classifier.theta.clone(),
            feature_expectations: mu,
            lstd_samples: used,
            classifier,
        })
    }
}
