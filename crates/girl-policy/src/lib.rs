//! Differentiable policies `π_θ(a|s)`, their scores `∇_θ log π_θ(a|s)`, and their
//! maximum-likelihood fit to demonstrations.
//!
//! What belongs here:
//! - the [`DifferentiablePolicy`] trait;
//! - state bases `ψ(s)` ([`StateBasis`]: [`LinearBasis`], [`PolynomialBasis`],
//!   [`GaussianRbfBasis`] with the paper's grid [`GaussianRbfBasis::paper_rbf_1d`], custom
//!   bases through [`StateBasisKind::Custom`]) and per-action blocks of them
//!   ([`ActionBlockBasis`]);
//! - the [`GaussianPolicy`] with a mean linear in θ ([`MeanModel`]: diagonal or full gain on the
//!   state, or `θᵀψ(s)` over a basis) and a fixed covariance, and its closed-form MLE
//!   ([`GaussianMle`]: weighted, generalized least squares with optional ridge, optionally
//!   fitting Σ);
//! - the [`GibbsPolicy`] (softmax over linear preferences with a temperature and a reference
//!   action) and its penalized MLE by Newton's method ([`GibbsMle`]);
//! - with the `serde` feature (on by default): the policy-file schema of `docs/formats.md`
//!   ([`spec`]: JSON ↔ Gaussian/Gibbs policies, θ fitted by MLE when absent) and the
//!   list-of-rows serialization of matrices shared by the workspace ([`serde_rows`]).
//!
//! The fits implement the paper's section "Approximated Expert's Policy Parameters"
//! (`θ̂ = argmax_θ Π_t π_θ(a_t|s_t)`) with the parameters of `docs/method.md` §7.4 (Gaussian, fixed
//! variance 2; linear, degree-3 polynomial and 5-RBF means) and §8 (mountain-car Gibbs policy,
//! `λ = 1e-2`). Every score is analytic and written into a caller-provided buffer, so estimators
//! can evaluate it per step without allocating.
//!
//! What never belongs here: environments, rollouts of a particular environment, gradient
//! estimation over episodes, file I/O or printing.

mod basis;
mod error;
mod gaussian;
mod gaussian_mle;
mod gibbs;
mod gibbs_mle;
#[cfg(feature = "serde")]
pub mod serde_rows;
#[cfg(feature = "serde")]
pub mod spec;

pub use basis::{
    ActionBlockBasis, GaussianRbfBasis, LinearBasis, MAX_DEFAULT_RANGE_DIM, PolynomialBasis,
    SharedBasis, StateBasis, StateBasisKind,
};
pub use error::PolicyError;
pub use gaussian::{GaussianPolicy, MAX_ACTION_DIM, MeanModel};
pub use gaussian_mle::{CovarianceFit, GaussianFit, GaussianMle};
pub use gibbs::{GibbsPolicy, MAX_ACTIONS};
pub use gibbs_mle::{DEFAULT_GIBBS_L2_PENALTY, GibbsFit, GibbsMle};
pub use girl_mdp::ActionSampler;

/// Result alias for this crate.
pub type Result<T, E = PolicyError> = std::result::Result<T, E>;

/// A stochastic policy `π_θ(a|s)` differentiable in its parameters `θ ∈ R^d`.
///
/// Sampling comes from the [`ActionSampler`] supertrait. Implementations must not allocate in
/// [`log_density`](Self::log_density) or [`score`](Self::score): estimators call them once per
/// step. `Sync`, because the estimators evaluate the score of different episodes on several
/// threads at once.
pub trait DifferentiablePolicy: ActionSampler + Sync {
    /// Number of parameters `d`.
    fn n_params(&self) -> usize;
    /// The parameters `θ`.
    fn params(&self) -> &[f64];
    /// Replaces `θ` (length `d`, finite), keeping everything else.
    fn set_params(&mut self, theta: &[f64]) -> Result<()>;
    /// `log π_θ(action | state)`.
    fn log_density(&self, state: &[f64], action: &[f64]) -> f64;
    /// Writes the score `g = ∇_θ log π_θ(action | state)` into `out` (length `d`).
    fn score(&self, state: &[f64], action: &[f64], out: &mut [f64]);

    /// The scores of `T` steps at once: row `t` of `out` (`T × d`, row-major) is
    /// `g_t = ∇_θ log π_θ(a_t | s_t)` for row `t` of `states` (`T × n`) and of `actions`
    /// (`T × m`), `T = out.len() / d`.
    ///
    /// Equal to [`score`](Self::score) step by step, to the bit (the default does exactly
    /// that); implementations override it with a tight loop over the steps where the per-step
    /// call dominates (the estimators call it once per episode). Must not allocate.
    ///
    /// # Panics
    ///
    /// If `states` or `actions` hold fewer than `T` rows.
    #[inline]
    fn score_steps(&self, states: &[f64], actions: &[f64], out: &mut [f64]) {
        score_each_step(self, states, actions, out);
    }
}

/// [`DifferentiablePolicy::score_steps`] by one [`score`](DifferentiablePolicy::score) call per
/// step: the default, and the fallback of overrides outside their fast path.
#[inline]
pub(crate) fn score_each_step<P: DifferentiablePolicy + ?Sized>(
    policy: &P,
    states: &[f64],
    actions: &[f64],
    out: &mut [f64],
) {
    let (n, m, d) = (policy.state_dim(), policy.action_dim(), policy.n_params());
    if d == 0 {
        return;
    }
    for (t, g) in out.chunks_exact_mut(d).enumerate() {
        let (s, a) = (&states[t * n..(t + 1) * n], &actions[t * m..(t + 1) * m]);
        policy.score(s, a, g);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `policy.score_steps` against `policy.score` at each of the rows, to the bit (the rows
    /// of `out` start as a sentinel, so a row left unwritten is caught).
    pub(crate) fn assert_steps_are_scores(
        policy: &impl DifferentiablePolicy,
        states: &[f64],
        actions: &[f64],
    ) {
        let (n, m, d) = (policy.state_dim(), policy.action_dim(), policy.n_params());
        let steps = states.len() / n;
        let mut batched = vec![f64::NAN; steps * d];
        policy.score_steps(states, actions, &mut batched);
        let mut g = vec![0.0; d];
        for t in 0..steps {
            policy.score(
                &states[t * n..(t + 1) * n],
                &actions[t * m..(t + 1) * m],
                &mut g,
            );
            let row = &batched[t * d..(t + 1) * d];
            let same = row.iter().zip(&g).all(|(x, y)| x.to_bits() == y.to_bits());
            assert!(same, "step {t}: {row:?} vs {g:?}");
        }
    }

    /// The default (per-step) implementation, on a Gibbs policy over 4 actions with a degree-3
    /// basis, including an action outside the policy's set (a NaN score row).
    #[test]
    fn gibbs_score_steps_is_score_at_every_step() {
        let basis = PolynomialBasis::new(2, 3).unwrap();
        let d = 3 * basis.dim();
        let theta: Vec<f64> = (0..d).map(|i| (i as f64 * 0.37).sin()).collect();
        let policy = GibbsPolicy::new(basis, 4, 1, 0.7, theta).unwrap();
        let states: Vec<f64> = (0..14).map(|i| (i as f64 * 0.61).cos() * 2.0).collect();
        let actions = [0.0, 3.0, 1.0, 2.0, 2.0, 0.0, 1.0];
        assert_steps_are_scores(&policy, &states, &actions);
        let mut bad = vec![0.0; 2 * d];
        policy.score_steps(&states[..4], &[1.0, 7.0], &mut bad);
        assert!(bad[..d].iter().all(|x| x.is_finite()) && bad[d..].iter().all(|x| x.is_nan()));
    }

    /// [`spec::LoadedPolicy`] forwards to the policy it holds (the Gaussian's batched
    /// diagonal path, the Gibbs default).
    #[cfg(feature = "serde")]
    #[test]
    fn loaded_policies_forward_score_steps() {
        let states: Vec<f64> = (0..18).map(|i| (i as f64 * 0.43).sin() * 3.0).collect();
        let gaussian =
            GaussianPolicy::isotropic(MeanModel::Diagonal { dim: 3 }, vec![-0.4, 0.9, -1.3], 1.5)
                .unwrap();
        let actions: Vec<f64> = (0..18).map(|i| (i as f64 * 0.29).cos()).collect();
        let loaded = spec::LoadedPolicy::Gaussian(gaussian.clone());
        assert_steps_are_scores(&loaded, &states, &actions);
        let (mut direct, mut forwarded) = (vec![0.0; 18], vec![0.0; 18]);
        gaussian.score_steps(&states, &actions, &mut direct);
        loaded.score_steps(&states, &actions, &mut forwarded);
        assert_eq!(direct, forwarded);
        let gibbs = GibbsPolicy::new(
            LinearBasis::new(2).unwrap(),
            3,
            0,
            1.0,
            vec![0.5, -1.0, 2.0, 0.25],
        )
        .unwrap();
        let loaded = spec::LoadedPolicy::Gibbs(gibbs);
        assert_steps_are_scores(
            &loaded,
            &states,
            &[0.0, 1.0, 2.0, 2.0, 1.0, 0.0, 1.0, 2.0, 0.0],
        );
    }
}
