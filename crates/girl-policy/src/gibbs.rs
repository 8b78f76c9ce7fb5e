//! The Gibbs (softmax) policy over linear preferences (docs/method.md §8; paper, "Mountain Car").

use rand::{Rng, RngExt};

use girl_mdp::Dataset;

use crate::basis::{ActionBlockBasis, PolynomialBasis, StateBasis, StateBasisKind, for_each_block};
use crate::error::check_params;
use crate::{ActionSampler, DifferentiablePolicy, PolicyError, Result};

/// Largest number of actions a [`GibbsPolicy`] accepts: per-step preferences and probabilities
/// live on the stack.
pub const MAX_ACTIONS: usize = 64;

/// Gibbs policy `π_θ(b|s) = exp(h_b(s)) / Σ_c exp(h_c(s))` over `A` discrete actions with
/// preferences `h_b(s) = θ_bᵀψ(s)/τ` for every non-reference action `b` and `h_r = 0` for the
/// reference action `r` (docs/method.md §8).
///
/// - θ holds one block of `k = dim ψ` values per non-reference action, in increasing action
///   order (`d = (A − 1)·k`); the state-action features are [`ActionBlockBasis`] with
///   `reference = Some(r)`. The mountain-car policy ([`mountain_car`](Self::mountain_car)):
///   `ψ(s) = [1, p, v]`, `A = 3`, `r = 2`, `τ = 1`, `θ = [θ_0(1, p, v), θ_1(1, p, v)]`, `d = 6`.
/// - `log π(a|s) = h_a − LSE(h)`, with the log-sum-exp taken around `max_c h_c`, so large
///   preferences neither overflow nor lose the small probabilities' relative accuracy.
/// - score `∇_{θ_b} log π(a|s) = (1[a = b] − π(b|s)) ψ(s)/τ`.
///
/// Actions are integral `f64` in a one-dimensional action. An action that is not one of
/// `0..A` has probability 0: [`log_density`](DifferentiablePolicy::log_density) returns `−∞`
/// and [`score`](DifferentiablePolicy::score) writes NaN; [`check_dataset`](Self::check_dataset)
/// turns such data into a typed error first. Sampling inverts the CDF with one uniform draw
/// per step.
#[derive(Debug, Clone, PartialEq)]
pub struct GibbsPolicy {
    features: ActionBlockBasis,
    reference: usize,
    temperature: f64,
    theta: Vec<f64>,
}

impl GibbsPolicy {
    /// A Gibbs policy over `n_actions ∈ 2..=MAX_ACTIONS` actions with state basis `basis`,
    /// reference action `reference < n_actions`, temperature `τ > 0` (finite) and parameters
    /// `theta` (length `(n_actions − 1)·basis.dim()`).
    pub fn new(
        basis: impl Into<StateBasisKind>,
        n_actions: usize,
        reference: usize,
        temperature: f64,
        theta: Vec<f64>,
    ) -> Result<Self> {
        if n_actions > MAX_ACTIONS {
            return Err(PolicyError::Dimension(format!(
                "{n_actions} actions exceed the supported maximum {MAX_ACTIONS}"
            )));
        }
        let features = ActionBlockBasis::new(basis, n_actions, Some(reference))?;
        if !(temperature.is_finite() && temperature > 0.0) {
            return Err(PolicyError::InvalidParameter(
                girl_mdp::InvalidParameter::new(
                    "temperature",
                    temperature,
                    "must be finite and positive",
                ),
            ));
        }
        check_params(girl_mdp::StateActionFeatures::dim(&features), &theta)?;
        Ok(Self {
            features,
            reference,
            temperature,
            theta,
        })
    }

    /// The mountain-car expert model of docs/method.md §8: `ψ(s) = [1, p, v]`, actions `{0, 1, 2}`,
    /// reference action 2, temperature 1, `θ = [θ_0(1, p, v), θ_1(1, p, v)]` (`d = 6`).
    pub fn mountain_car(theta: Vec<f64>) -> Result<Self> {
        Self::new(PolynomialBasis::new(2, 1)?, 3, 2, 1.0, theta)
    }

    /// The state basis `ψ`.
    pub fn basis(&self) -> &StateBasisKind {
        self.features.basis()
    }

    /// The state-action features `φ(s, b)` with `h_b = θᵀφ(s, b)/τ`.
    pub fn state_action_basis(&self) -> &ActionBlockBasis {
        &self.features
    }

    /// Number of actions `A`.
    pub fn n_actions(&self) -> usize {
        self.features.n_actions()
    }

    /// The reference action `r` (preference 0).
    pub fn reference_action(&self) -> usize {
        self.reference
    }

    /// The temperature `τ`.
    pub fn temperature(&self) -> f64 {
        self.temperature
    }

    /// Writes the preferences `h_b(s) = θ_bᵀψ(s)/τ` (`h_r = 0`) into `h[..A]`.
    #[inline]
    pub fn preferences(&self, state: &[f64], h: &mut [f64]) {
        let a = self.n_actions();
        let k = self.basis().dim();
        h[..a].fill(0.0);
        for_each_block(self.basis(), state, |first, psi| {
            self.add_block_preferences(first, psi, k, h);
        });
        let inv_t = 1.0 / self.temperature;
        for v in &mut h[..a] {
            *v *= inv_t;
        }
    }

    #[inline]
    fn add_block_preferences(&self, first: usize, psi: &[f64], k: usize, h: &mut [f64]) {
        for b in 0..self.n_actions() {
            if let Some(block) = self.features.block_of(b) {
                let row = &self.theta[block * k + first..block * k + first + psi.len()];
                h[b] += row.iter().zip(psi).map(|(t, p)| t * p).sum::<f64>();
            }
        }
    }

    /// Writes `π(·|s)` into `probs[..A]` (sums to 1 up to rounding) and returns `log Σ_c e^{h_c}`.
    #[inline]
    pub fn probabilities(&self, state: &[f64], probs: &mut [f64]) -> f64 {
        self.preferences(state, probs);
        softmax_in_place(&mut probs[..self.n_actions()])
    }

    /// The action with the largest probability (ties → lowest action).
    pub fn greedy_action(&self, state: &[f64]) -> usize {
        let mut h = [0.0f64; MAX_ACTIONS];
        self.preferences(state, &mut h);
        let mut best = 0;
        for b in 1..self.n_actions() {
            if h[b] > h[best] {
                best = b;
            }
        }
        best
    }

    /// The action index of a stored `f64` action, if it is one of `0..A`.
    #[inline]
    pub fn action_index(&self, action: f64) -> Option<usize> {
        (action >= 0.0 && action.fract() == 0.0 && action < self.n_actions() as f64)
            .then_some(action as usize)
    }

    /// Checks that `data` has this policy's state dimension, one-dimensional actions, and every
    /// action one of `0..A`, naming the episode and step of the first bad action
    /// ([`PolicyError::NonIntegralAction`], [`PolicyError::ActionOutOfRange`]).
    pub fn check_dataset(&self, data: &Dataset) -> Result<()> {
        check_discrete_dataset(data, self.basis().state_dim(), self.n_actions())
    }
}

/// Validation shared by the policy and its MLE.
pub(crate) fn check_discrete_dataset(
    data: &Dataset,
    state_dim: usize,
    n_actions: usize,
) -> Result<()> {
    for (what, expected, found) in [
        ("state dimension", state_dim, data.state_dim()),
        ("action dimension", 1, data.action_dim()),
    ] {
        if expected != found {
            return Err(PolicyError::DatasetShape {
                what,
                expected,
                found,
            });
        }
    }
    for (episode, e) in data.episodes().enumerate() {
        for (step, &value) in e.actions().iter().enumerate() {
            if value.fract() != 0.0 {
                return Err(PolicyError::NonIntegralAction {
                    episode,
                    step,
                    value,
                });
            }
            if value < 0.0 || value >= n_actions as f64 {
                return Err(PolicyError::ActionOutOfRange {
                    episode,
                    step,
                    value,
                    n_actions,
                });
            }
        }
    }
    Ok(())
}

/// Replaces `h` by `softmax(h)` and returns `LSE(h) = log Σ e^{h_c}`, computed around `max h`.
#[inline]
pub(crate) fn softmax_in_place(h: &mut [f64]) -> f64 {
    let max = h.iter().fold(f64::NEG_INFINITY, |a, &b| a.max(b));
    let mut sum = 0.0;
    for v in h.iter_mut() {
        *v = (*v - max).exp();
        sum += *v;
    }
    let inv = 1.0 / sum;
    for v in h.iter_mut() {
        *v *= inv;
    }
    max + sum.ln()
}

impl ActionSampler for GibbsPolicy {
    fn state_dim(&self) -> usize {
        self.basis().state_dim()
    }

    fn action_dim(&self) -> usize {
        1
    }

    fn sample_action<R: Rng + ?Sized>(&self, state: &[f64], rng: &mut R, action: &mut [f64]) {
        let a = self.n_actions();
        let mut p = [0.0f64; MAX_ACTIONS];
        self.probabilities(state, &mut p);
        let u: f64 = rng.random();
        let mut cumulative = 0.0;
        // Rounding can leave the total a hair below u: fall back to the last action with
        // positive probability.
        let mut chosen = (0..a).rev().find(|&b| p[b] > 0.0).unwrap_or(a - 1);
        for b in 0..a {
            cumulative += p[b];
            if u < cumulative {
                chosen = b;
                break;
            }
        }
        action[0] = chosen as f64;
    }
}

impl DifferentiablePolicy for GibbsPolicy {
    fn n_params(&self) -> usize {
        self.theta.len()
    }

    fn params(&self) -> &[f64] {
        &self.theta
    }

    fn set_params(&mut self, theta: &[f64]) -> Result<()> {
        check_params(self.theta.len(), theta)?;
        self.theta.copy_from_slice(theta);
        Ok(())
    }

    fn log_density(&self, state: &[f64], action: &[f64]) -> f64 {
        let Some(a) = self.action_index(action[0]) else {
            return f64::NEG_INFINITY;
        };
        let mut h = [0.0f64; MAX_ACTIONS];
        self.preferences(state, &mut h);
        let ha = h[a];
        ha - softmax_in_place(&mut h[..self.n_actions()])
    }

    fn score(&self, state: &[f64], action: &[f64], out: &mut [f64]) {
        let Some(a) = self.action_index(action[0]) else {
            out.fill(f64::NAN);
            return;
        };
        let n_actions = self.n_actions();
        let k = self.basis().dim();
        // ψ(s) into the first block of `out` (d = (A−1)·k ≥ k), spread from the last block down.
        self.basis().evaluate(state, &mut out[..k]);
        let mut p = [0.0f64; MAX_ACTIONS];
        self.add_block_preferences(0, &out[..k], k, &mut p);
        let inv_t = 1.0 / self.temperature;
        for v in &mut p[..n_actions] {
            *v *= inv_t;
        }
        softmax_in_place(&mut p[..n_actions]);
        for b in (0..n_actions).rev() {
            if let Some(block) = self.features.block_of(b) {
                let c = (f64::from(u8::from(a == b)) - p[b]) * inv_t;
                for l in 0..k {
                    out[block * k + l] = c * out[l];
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{GaussianRbfBasis, LinearBasis};
    use girl_mdp::DatasetBuilder;
    use girl_mdp::rng::stream;
    use proptest::prelude::*;

    fn fd_score(policy: &GibbsPolicy, s: &[f64], a: &[f64]) -> Vec<f64> {
        let theta = policy.params().to_vec();
        (0..theta.len())
            .map(|p| {
                let h = 1e-6 * theta[p].abs().max(1.0);
                let (mut plus, mut minus) = (policy.clone(), policy.clone());
                let mut t = theta.clone();
                t[p] += h;
                plus.set_params(&t).unwrap();
                t[p] -= 2.0 * h;
                minus.set_params(&t).unwrap();
                (plus.log_density(s, a) - minus.log_density(s, a)) / (2.0 * h)
            })
            .collect()
    }

    /// `log(e^{h_a} / Σ_c e^{h_c})` straight from the definition, no log-sum-exp.
    fn naive_log_density(policy: &GibbsPolicy, s: &[f64], a: usize) -> f64 {
        let k = policy.basis().dim();
        let mut psi = vec![0.0; k];
        policy.basis().evaluate(s, &mut psi);
        let theta = policy.params();
        let (r, tau) = (policy.reference_action(), policy.temperature());
        let h: Vec<f64> = (0..policy.n_actions())
            .map(|b| {
                if b == r {
                    return 0.0;
                }
                let block = if b > r { b - 1 } else { b };
                (0..k).map(|l| theta[block * k + l] * psi[l]).sum::<f64>() / tau
            })
            .collect();
        (h[a].exp() / h.iter().map(|x| x.exp()).sum::<f64>()).ln()
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 128, rng_seed: proptest::test_runner::RngSeed::Fixed(21), ..ProptestConfig::default() })]

        #[test]
        fn score_matches_finite_differences_and_log_density_the_definition(
            n_actions in 2usize..6,
            reference_pick in 0usize..6,
            action_pick in 0usize..6,
            temperature in 0.3f64..3.0,
            rbf in any::<bool>(),
            values in proptest::collection::vec(-2.0f64..2.0, 40),
        ) {
            let reference = reference_pick % n_actions;
            let basis: StateBasisKind = if rbf {
                GaussianRbfBasis::new(2, values[30..36].to_vec(), 0.8).unwrap().into()
            } else {
                PolynomialBasis::new(2, 1).unwrap().into()
            };
            let d = (n_actions - 1) * basis.dim();
            let p = GibbsPolicy::new(basis, n_actions, reference, temperature, values[..d].to_vec())
                .unwrap();
            let s = &values[36..38];
            let a = action_pick % n_actions;
            let mut g = vec![0.0; d];
            p.score(s, &[a as f64], &mut g);
            let fd = fd_score(&p, s, &[a as f64]);
            for (x, y) in g.iter().zip(&fd) {
                prop_assert!((x - y).abs() <= 1e-6 * x.abs().max(1.0), "{g:?} vs {fd:?}");
            }
            let ll = p.log_density(s, &[a as f64]);
            prop_assert!((ll - naive_log_density(&p, s, a)).abs() <= 1e-12 * ll.abs().max(1.0));
            let mut probs = [0.0; MAX_ACTIONS];
            p.probabilities(s, &mut probs);
            prop_assert!((probs[..n_actions].iter().sum::<f64>() - 1.0).abs() < 1e-14);
            prop_assert!((probs[a].ln() - ll).abs() < 1e-12 * ll.abs().max(1.0));
        }
    }

    #[test]
    fn mountain_car_layout_matches_method_section_8() {
        let theta = vec![1.0, 2.0, 30.0, -0.5, 0.25, 10.0];
        let p = GibbsPolicy::mountain_car(theta.clone()).unwrap();
        assert_eq!(
            (p.n_params(), p.n_actions(), p.reference_action()),
            (6, 3, 2)
        );
        assert_eq!(
            (p.state_dim(), p.action_dim(), p.temperature()),
            (2, 1, 1.0)
        );
        let s = [-0.5, 0.02];
        let mut h = [0.0; 3];
        p.preferences(&s, &mut h);
        assert!((h[0] - (1.0 - 1.0 + 0.6)).abs() < 1e-15);
        assert!((h[1] - (-0.5 - 0.125 + 0.2)).abs() < 1e-15);
        assert_eq!(h[2], 0.0);
        assert_eq!(p.greedy_action(&s), 0);
    }

    #[test]
    fn log_sum_exp_survives_huge_preferences() {
        let p = GibbsPolicy::new(LinearBasis::new(1).unwrap(), 3, 0, 1.0, vec![1e4, -1e4]).unwrap();
        // h = (0, 1e4 s, −1e4 s): a naive exp overflows at s = 1.
        let s = [1.0];
        assert_eq!(p.log_density(&s, &[1.0]), 0.0);
        assert!((p.log_density(&s, &[0.0]) + 1e4).abs() < 1e-9);
        assert!((p.log_density(&s, &[2.0]) + 2e4).abs() < 1e-9);
        let mut g = [0.0; 2];
        p.score(&s, &[0.0], &mut g);
        assert!(g.iter().all(|v| v.is_finite()));
        assert!((g[0] + 1.0).abs() < 1e-12 && g[1].abs() < 1e-12);
    }

    #[test]
    fn sampling_frequencies_match_the_probabilities() {
        let p = GibbsPolicy::mountain_car(vec![0.3, 1.0, 20.0, -0.2, 0.5, 5.0]).unwrap();
        let s = [-0.4, 0.03];
        let mut probs = [0.0; 3];
        p.probabilities(&s, &mut probs);
        let mut rng = stream(22, 0);
        let n = 60_000;
        let mut counts = [0usize; 3];
        let mut a = [0.0];
        for _ in 0..n {
            p.sample_action(&s, &mut rng, &mut a);
            counts[a[0] as usize] += 1;
        }
        for b in 0..3 {
            let freq = counts[b] as f64 / n as f64;
            let se = (probs[b] * (1.0 - probs[b]) / n as f64).sqrt();
            assert!(
                (freq - probs[b]).abs() < 4.0 * se,
                "{counts:?} vs {probs:?}"
            );
        }
    }

    #[test]
    fn invalid_actions_and_parameters() {
        let p = GibbsPolicy::mountain_car(vec![0.0; 6]).unwrap();
        assert_eq!(p.log_density(&[0.0, 0.0], &[3.0]), f64::NEG_INFINITY);
        assert_eq!(p.log_density(&[0.0, 0.0], &[0.5]), f64::NEG_INFINITY);
        let mut g = [0.0; 6];
        p.score(&[0.0, 0.0], &[-1.0], &mut g);
        assert!(g.iter().all(|v| v.is_nan()));
        assert_eq!(
            GibbsPolicy::mountain_car(vec![0.0; 5]),
            Err(PolicyError::ParamLength {
                expected: 6,
                found: 5
            })
        );
        assert!(matches!(
            GibbsPolicy::new(LinearBasis::new(1).unwrap(), 2, 0, 0.0, vec![0.0]),
            Err(PolicyError::InvalidParameter(p)) if p.name == "temperature"
        ));
        assert!(matches!(
            GibbsPolicy::new(LinearBasis::new(1).unwrap(), 1, 0, 1.0, vec![]),
            Err(PolicyError::Dimension(_))
        ));
        let mut b = DatasetBuilder::new(2, 1, 1);
        for a in [0.0, 2.0] {
            b.push_step(&[0.0, 0.0], &[a], &[0.0]).unwrap();
        }
        b.end_episode(false).unwrap();
        for a in [1.0, 1.5] {
            b.push_step(&[0.0, 0.0], &[a], &[0.0]).unwrap();
        }
        b.end_episode(false).unwrap();
        b.push_step(&[0.0, 0.0], &[3.0], &[0.0]).unwrap();
        b.end_episode(false).unwrap();
        let data = b.build().unwrap();
        assert_eq!(
            p.check_dataset(&data),
            Err(PolicyError::NonIntegralAction {
                episode: 1,
                step: 1,
                value: 1.5
            })
        );
        assert_eq!(p.check_dataset(&data.prefix(1).unwrap()), Ok(()));
        let mut b = DatasetBuilder::new(2, 1, 1);
        b.push_step(&[0.0, 0.0], &[3.0], &[0.0]).unwrap();
        b.end_episode(false).unwrap();
        assert_eq!(
            p.check_dataset(&b.build().unwrap()),
            Err(PolicyError::ActionOutOfRange {
                episode: 0,
                step: 0,
                value: 3.0,
                n_actions: 3
            })
        );
    }

    #[test]
    fn gibbs_policies_are_send_and_sync() {
        fn assert_send_sync<T: Send + Sync>() {}
        assert_send_sync::<GibbsPolicy>();
    }
}
