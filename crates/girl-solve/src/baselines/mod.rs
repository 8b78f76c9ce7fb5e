//! The IRL baselines of the paper's mountain-car comparison (section "Mountain Car", Fig. 4;
//! docs/method.md §8 "Baselines"), each returning a reward (or, for the classifier, a policy) that
//! LSPI ([`crate::Lspi`]) then solves:
//!
//! - [`LargeMarginClassifier`]: multi-class large-margin classification of the expert's actions
//!   (behavioural cloning; also the classification step of SCIRL and CSI);
//! - [`Scirl`]: structured classification-based IRL (Klein et al., NIPS 2012): LSTD-μ feature
//!   expectations, a heuristic for unseen actions, the classifier on `θᵀμ(s, a)`, reward `θᵀφ`;
//! - [`Csi`]: cascaded supervised IRL (Klein et al., ECML 2013): the classifier's score as a
//!   Q-function, inverted through the Bellman equation on the expert's transitions, with
//!   heuristic samples for unseen actions, regressed on state-action features;
//! - [`RelativeEntropyIrl`]: relative-entropy IRL (Boularias, Kober & Peters, AISTATS 2011):
//!   sub-gradient ascent on the dual with importance weights over trajectories of a sampling
//!   policy, reward `θᵀφ`.
//!
//! The paper gives none of their parameters; every value below is a named parameter whose
//! default is the choice of docs/method.md §8 (and none of them draws random numbers: data come in).
//! Shared state-action features are action blocks of a state basis,
//! `ψ(s, a) = e_a ⊗ ψ̃(s)` (mountain car: the 49 RBFs and a constant per action, 150).

mod classifier;
mod csi;
mod reirl;
mod scirl;

pub use classifier::{
    ClassifierFit, DEFAULT_CLASSIFIER_ITERATIONS, DEFAULT_CLASSIFIER_LAMBDA, LargeMarginClassifier,
};
pub use csi::{Csi, CsiFit, DEFAULT_CSI_RIDGE};
pub use reirl::{
    DEFAULT_REIRL_ITERATIONS, DEFAULT_REIRL_STEP, ReirlFit, RelativeEntropyIrl,
    discounted_feature_counts,
};
pub use scirl::{DEFAULT_SCIRL_RIDGE, Scirl, ScirlFit};

use faer::Mat;
use girl_policy::StateBasis;

use crate::lspi::Transitions;
use crate::{Result, SolveError};

/// `ψ̃(s_i)` for every transition, `n × k` row-major.
pub(crate) fn state_features<B: StateBasis + ?Sized>(
    basis: &B,
    states: impl Iterator<Item = impl AsRef<[f64]>>,
    n: usize,
) -> Result<Vec<f64>> {
    crate::lspi::clear_simd_upper_state();
    let k = basis.dim();
    let mut out = vec![0.0; n * k];
    for (i, s) in states.enumerate() {
        basis.evaluate(s.as_ref(), &mut out[i * k..(i + 1) * k]);
    }
    if out.iter().any(|v| !v.is_finite()) {
        return Err(SolveError::NonFinite {
            what: "state features",
        });
    }
    Ok(out)
}

pub(crate) fn check_samples<B: StateBasis + ?Sized>(
    samples: &Transitions,
    basis: &B,
    n_actions: usize,
) -> Result<()> {
    if n_actions == 0 {
        return Err(SolveError::InvalidParameter(
            girl_mdp::InvalidParameter::without_value("n_actions", "must be at least 1"),
        ));
    }
    samples.check_actions(n_actions)?;
    if basis.state_dim() != samples.state_dim() {
        return Err(SolveError::InvalidParameter(
            girl_mdp::InvalidParameter::without_value(
                "basis",
                format!(
                    "the basis expects {}-D states, the samples have {}",
                    basis.state_dim(),
                    samples.state_dim()
                ),
            ),
        ));
    }
    Ok(())
}

/// Solves the symmetric positive-definite system `(M + ρI) X = B` (`M` symmetric PSD) by LU,
/// returning an error on a non-finite solution.
pub(crate) fn ridge_solve(
    m: &Mat<f64>,
    ridge: f64,
    b: &Mat<f64>,
    what: &'static str,
) -> Result<Mat<f64>> {
    use faer::linalg::solvers::Solve;
    let mut a = m.clone();
    for i in 0..a.nrows() {
        a[(i, i)] += ridge;
    }
    let x = a.partial_piv_lu().solve(b);
    crate::lspi::clear_simd_upper_state();
    for j in 0..x.ncols() {
        for i in 0..x.nrows() {
            if !x[(i, j)].is_finite() {
                return Err(SolveError::Decomposition(format!(
                    "{what}: singular system"
                )));
            }
        }
    }
    Ok(x)
}

pub(crate) fn check_nonneg(name: &'static str, v: f64) -> Result<()> {
    if !(v.is_finite() && v >= 0.0) {
        return Err(SolveError::InvalidParameter(
            girl_mdp::InvalidParameter::new(name, v, "must be finite and >= 0"),
        ));
    }
    Ok(())
}

pub(crate) fn check_gamma(gamma: f64) -> Result<()> {
    girl_mdp::Discount::new(gamma)?.below_one("an infinite-horizon baseline")?;
    Ok(())
}
