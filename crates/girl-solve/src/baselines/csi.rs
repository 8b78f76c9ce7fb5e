//! CSI, cascaded supervised IRL (Klein, Piot, Geist & Pietquin, ECML 2013), as configured in
//! docs/method.md §8 "Baselines".
//!
//! 1. The large-margin classifier on the state-action features `ψ(s, a)` (action blocks of a
//!    state basis) gives a score function `q_c(s, a) = θ_cᵀψ(s, a)`, read as the expert's
//!    Q-function.
//! 2. Inverting the Bellman equation on the expert's transitions gives reward targets
//!    `r̂_i = q_c(s_i, a_i) − γ max_b q_c(s′_i, b)`, and `r̂_i = q_c(s_i, a_i)` at terminal
//!    transitions.
//! 3. Heuristic samples for the actions the expert did not take: `(s_i, b ≠ a_i)` with target
//!    `min_j r̂_j − δ` (`δ = 1`).
//! 4. Ridge regression (`ρ = 1e-5`) of all targets on `ψ(s, a)`: the state-action reward
//!    `r̂(s, a) = w_aᵀψ̃(s)` ([`crate::LinearStateActionReward`]). Every state `s_i` carries
//!    one sample per action, so each action block solves `(Σ_i ψ̃_iψ̃_iᵀ + ρI) w_a = Σ_i ψ̃_i y_{i,a}`
//!    with one shared factorization.

use faer::Mat;
use girl_policy::StateBasis;

use super::{
    LargeMarginClassifier, check_gamma, check_nonneg, check_samples, ridge_solve, state_features,
};
use crate::lspi::Transitions;
use crate::{ClassifierFit, Result, SolveError};

/// Default regression ridge `1e-5` (docs/method.md §8).
pub const DEFAULT_CSI_RIDGE: f64 = 1e-5;

/// CSI parameters (module documentation): `γ = 0.9`, ridge `1e-5`, heuristic offset 1, the default
/// classifier.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Csi {
    gamma: f64,
    ridge: f64,
    heuristic_offset: f64,
    classifier: LargeMarginClassifier,
}

/// CSI's output.
#[derive(Debug, Clone, PartialEq)]
pub struct CsiFit {
    /// `w` (`A·k`, block `a` at `a·k`): the reward `r̂(s, a) = w_aᵀψ̃(s)`.
    pub reward_weights: Vec<f64>,
    /// The Bellman targets `r̂_i` of the expert's samples.
    pub targets: Vec<f64>,
    /// The heuristic target `min_i r̂_i − δ`.
    pub heuristic_target: f64,
    /// The classification step.
    pub classifier: ClassifierFit,
}

impl Csi {
    /// docs/method.md §8 defaults with discount `gamma ∈ (0, 1)`.
    pub fn new(gamma: f64) -> Self {
        Self {
            gamma,
            ridge: DEFAULT_CSI_RIDGE,
            heuristic_offset: 1.0,
            classifier: LargeMarginClassifier::new(),
        }
    }

    /// The regression ridge `ρ ≥ 0`.
    pub fn ridge(mut self, ridge: f64) -> Self {
        self.ridge = ridge;
        self
    }

    /// The heuristic offset `δ ≥ 0` (targets `min r̂ − δ`).
    pub fn heuristic_offset(mut self, delta: f64) -> Self {
        self.heuristic_offset = delta;
        self
    }

    /// The classifier of step 1.
    pub fn classifier(mut self, classifier: LargeMarginClassifier) -> Self {
        self.classifier = classifier;
        self
    }

    /// Runs CSI (classifier included) on the expert's transitions with state basis `basis`.
    pub fn fit<B: StateBasis + ?Sized>(
        &self,
        expert: &Transitions,
        basis: &B,
        n_actions: usize,
    ) -> Result<CsiFit> {
        let fit = self.classifier.fit_transitions(expert, basis, n_actions)?;
        self.fit_with_classifier(expert, basis, n_actions, fit)
    }

    /// Steps 2–4 with an already fitted classifier (`fit.theta` on the block features of
    /// `basis`), e.g. the behavioural-cloning baseline's, to fit it only once.
    pub fn fit_with_classifier<B: StateBasis + ?Sized>(
        &self,
        expert: &Transitions,
        basis: &B,
        n_actions: usize,
        classifier: ClassifierFit,
    ) -> Result<CsiFit> {
        check_gamma(self.gamma)?;
        check_nonneg("ridge", self.ridge)?;
        check_nonneg("heuristic_offset", self.heuristic_offset)?;
        check_samples(expert, basis, n_actions)?;
        let (n, k) = (expert.len(), basis.dim());
        let theta = &classifier.theta;
        if theta.len() != n_actions * k {
            return Err(SolveError::FeatureCountMismatch {
                what: "classifier parameters",
                expected: n_actions * k,
                found: theta.len(),
            });
        }
        let psi = state_features(basis, (0..n).map(|i| expert.state(i)), n)?;
        let psi_next = state_features(basis, (0..n).map(|i| expert.next_state(i)), n)?;
        let qc = |x: &[f64], a: usize| -> f64 {
            x.iter()
                .zip(&theta[a * k..(a + 1) * k])
                .map(|(p, t)| p * t)
                .sum()
        };
        let targets: Vec<f64> = (0..n)
            .map(|i| {
                let here = qc(&psi[i * k..(i + 1) * k], expert.action(i));
                if expert.is_terminal(i) {
                    here
                } else {
                    let pn = &psi_next[i * k..(i + 1) * k];
                    let best = (0..n_actions)
                        .map(|b| qc(pn, b))
                        .fold(f64::NEG_INFINITY, f64::max);
                    here - self.gamma * best
                }
            })
            .collect();
        let heuristic_target =
            targets.iter().copied().fold(f64::INFINITY, f64::min) - self.heuristic_offset;
        // Shared Gram matrix over all states; one right-hand side per action block.
        let mut gram = Mat::<f64>::zeros(k, k);
        let mut rhs = Mat::<f64>::zeros(k, n_actions);
        for i in 0..n {
            let pi = &psi[i * k..(i + 1) * k];
            for r in 0..k {
                for c in 0..k {
                    gram[(r, c)] += pi[r] * pi[c];
                }
                for a in 0..n_actions {
                    let y = if a == expert.action(i) {
                        targets[i]
                    } else {
                        heuristic_target
                    };
                    rhs[(r, a)] += pi[r] * y;
                }
            }
        }
        let w = ridge_solve(&gram, self.ridge, &rhs, "CSI regression")?;
        let reward_weights = (0..n_actions)
            .flat_map(|a| (0..k).map(move |c| (a, c)))
            .map(|(a, c)| w[(c, a)])
            .collect();
        Ok(CsiFit {
            reward_weights,
            targets,
            heuristic_target,
            classifier,
        })
    }
}
