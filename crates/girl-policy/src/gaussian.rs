use faer::linalg::solvers::Solve;
use faer::{Mat, Side};
use rand::Rng;
use rand_distr::{Distribution, StandardNormal};

use crate::basis::{StateBasis, StateBasisKind, for_each_block};
use crate::error::check_params;
use crate::{ActionSampler, DifferentiablePolicy, PolicyError, Result};

/// Largest action dimension a [`GaussianPolicy`] accepts: per-step temporaries live on the stack
/// so that sampling, log-densities and scores never allocate.
pub const MAX_ACTION_DIM: usize = 64;

/// How the mean `μ_θ(s)` of a [`GaussianPolicy`] depends on the state; always linear in θ.
///
/// Every model is `μ_θ(s) = X(s) θ` with an `m × d` design `X(s)`: `diag(s)` for
/// [`Diagonal`](Self::Diagonal), `I_m ⊗ sᵀ` for [`Linear`](Self::Linear) and `I_m ⊗ ψ(s)ᵀ` for
/// [`Features`](Self::Features) (paper, "Approximated Expert's Policy Parameters"; docs/method.md §7.4).
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub enum MeanModel {
    /// `μ_j = θ_j s_j` (`m = n = d`): the LQR experiments' diagonal gain `a = diag(k) s`.
    Diagonal {
        /// State (= action) dimension.
        dim: usize,
    },
    /// `μ = K s` with `θ = K` row-major (`K` is `m × n`, `d = m·n`).
    Linear {
        /// State dimension `n`.
        state_dim: usize,
        /// Action dimension `m`.
        action_dim: usize,
    },
    /// `μ_j = θ_jᵀ ψ(s)` over a state basis `ψ(s) ∈ R^k`, `θ = [θ_0 (k), θ_1 (k), …]`
    /// (`d = m·k`, entry `j·k + l` multiplies `ψ_l`): docs/method.md §7.4's linear, degree-3 polynomial
    /// and RBF means.
    Features {
        /// The state basis `ψ`.
        basis: StateBasisKind,
        /// Action dimension `m`.
        action_dim: usize,
    },
}

impl MeanModel {
    /// `μ = θᵀψ(s)` for a one-dimensional action over `basis` (`d = k`).
    pub fn features(basis: impl Into<StateBasisKind>) -> Self {
        MeanModel::Features {
            basis: basis.into(),
            action_dim: 1,
        }
    }

    /// State dimension `n`.
    pub fn state_dim(&self) -> usize {
        match self {
            MeanModel::Diagonal { dim } => *dim,
            MeanModel::Linear { state_dim, .. } => *state_dim,
            MeanModel::Features { basis, .. } => basis.state_dim(),
        }
    }

    /// Action dimension `m`.
    pub fn action_dim(&self) -> usize {
        match self {
            MeanModel::Diagonal { dim } => *dim,
            MeanModel::Linear { action_dim, .. } | MeanModel::Features { action_dim, .. } => {
                *action_dim
            }
        }
    }

    /// Number of parameters `d`: `n`, `m·n` and `m·k` respectively.
    pub fn n_params(&self) -> usize {
        match self {
            MeanModel::Diagonal { dim } => *dim,
            MeanModel::Linear {
                state_dim,
                action_dim,
            } => state_dim.saturating_mul(*action_dim),
            MeanModel::Features { basis, action_dim } => basis.dim().saturating_mul(*action_dim),
        }
    }

    /// Number of regressors per action component: `1` (Diagonal: `μ_j = θ_j s_j`), `n` (Linear)
    /// or `k` (Features).
    pub(crate) fn regressor_dim(&self) -> usize {
        match self {
            MeanModel::Diagonal { .. } => 1,
            MeanModel::Linear { state_dim, .. } => *state_dim,
            MeanModel::Features { basis, .. } => basis.dim(),
        }
    }
}

/// Gaussian policy `π_θ(a|s) = N(a; μ_θ(s), Σ)` with a mean linear in θ and a fixed covariance.
///
/// - `log π = −½ (a − μ)ᵀ Σ⁻¹ (a − μ) − ½ log det(2πΣ)`
/// - score `∇_θ log π = (∂μ/∂θ)ᵀ Σ⁻¹ (a − μ)`; for [`MeanModel::Diagonal`] `g_p = s_p [Σ⁻¹(a − μ)]_p`,
///   for [`MeanModel::Linear`] `g_{j·n+k} = [Σ⁻¹(a − μ)]_j s_k`, for [`MeanModel::Features`]
///   `g_{j·k+l} = [Σ⁻¹(a − μ)]_j ψ_l(s)`.
///
/// The score is linear in `Σ⁻¹`: scaling a fixed covariance by `c` scales every score by `1/c`,
/// so gradients for every reward weight scale alike and PGIRL's `ω̂` does not depend on the fixed
/// variance (docs/method.md §7.4).
///
/// Sampling draws `a = μ + L z`, `z ~ N(0, I)`, `Σ = L Lᵀ` (Cholesky, through faer), consuming
/// `m` standard normals per step.
#[derive(Debug, Clone, PartialEq)]
pub struct GaussianPolicy {
    mean: MeanModel,
    theta: Vec<f64>,
    covariance: Vec<f64>,
    /// Lower Cholesky factor of Σ, row-major.
    chol: Vec<f64>,
    /// Σ⁻¹, row-major.
    precision: Vec<f64>,
    /// `Some(1/σ²_j)` when Σ is diagonal: the per-step fast path.
    diag_precision: Option<Vec<f64>>,
    /// `−½ log det(2πΣ)`.
    log_normalizer: f64,
}

impl GaussianPolicy {
    /// A Gaussian policy with mean model `mean`, parameters `theta` (length `d`) and covariance
    /// `covariance` (`m × m`, row-major, symmetric positive definite).
    pub fn new(mean: MeanModel, theta: Vec<f64>, covariance: Vec<f64>) -> Result<Self> {
        let (n, m) = (mean.state_dim(), mean.action_dim());
        if n == 0 || m == 0 || mean.regressor_dim() == 0 {
            return Err(PolicyError::Dimension(
                "state, action and basis dimensions must be positive".into(),
            ));
        }
        if m > MAX_ACTION_DIM {
            return Err(PolicyError::Dimension(format!(
                "action dimension {m} exceeds the supported maximum {MAX_ACTION_DIM}"
            )));
        }
        check_params(mean.n_params(), &theta)?;
        if covariance.len() != m * m {
            return Err(PolicyError::CovarianceShape {
                expected: m,
                rows: covariance.len() / m,
                cols: m,
            });
        }
        if covariance.iter().any(|v| !v.is_finite()) {
            return Err(PolicyError::CovarianceNotPositiveDefinite(
                "it has non-finite entries".into(),
            ));
        }
        for i in 0..m {
            for j in 0..i {
                let (a, b) = (covariance[i * m + j], covariance[j * m + i]);
                if (a - b).abs() > 1e-12 * a.abs().max(b.abs()).max(1.0) {
                    return Err(PolicyError::CovarianceNotPositiveDefinite(format!(
                        "entries ({i},{j}) = {a} and ({j},{i}) = {b} differ"
                    )));
                }
            }
        }
        let sigma = Mat::from_fn(m, m, |i, j| covariance[i * m + j]);
        let llt = sigma.llt(Side::Lower).map_err(|_| {
            PolicyError::CovarianceNotPositiveDefinite("its Cholesky factorization failed".into())
        })?;
        let l = llt.L();
        let inv = llt.solve(Mat::<f64>::identity(m, m));
        let mut chol = vec![0.0; m * m];
        let mut precision = vec![0.0; m * m];
        let mut log_det = 0.0;
        for i in 0..m {
            log_det += 2.0 * l[(i, i)].ln();
            for j in 0..m {
                if j <= i {
                    chol[i * m + j] = l[(i, j)];
                }
                precision[i * m + j] = inv[(i, j)];
            }
        }
        let is_diag = (0..m).all(|i| (0..m).all(|j| i == j || covariance[i * m + j] == 0.0));
        let diag_precision = is_diag.then(|| (0..m).map(|i| 1.0 / covariance[i * m + i]).collect());
        let log_normalizer = -0.5 * (m as f64 * (2.0 * std::f64::consts::PI).ln() + log_det);
        Ok(Self {
            mean,
            theta,
            covariance,
            chol,
            precision,
            diag_precision,
            log_normalizer,
        })
    }

    /// Isotropic covariance `σ² I`: `a ~ N(μ_θ(s), σ² I)`.
    pub fn isotropic(mean: MeanModel, theta: Vec<f64>, std_dev: f64) -> Result<Self> {
        let m = mean.action_dim();
        let mut cov = vec![0.0; m * m];
        for i in 0..m {
            cov[i * m + i] = std_dev * std_dev;
        }
        Self::new(mean, theta, cov)
    }

    /// The mean model.
    pub fn mean_model(&self) -> &MeanModel {
        &self.mean
    }

    /// The covariance Σ, row-major `m × m`.
    pub fn covariance(&self) -> &[f64] {
        &self.covariance
    }

    /// The gain `K` (`m × n`, row-major) with `μ = K s` for [`MeanModel::Diagonal`] and
    /// [`MeanModel::Linear`]; for [`MeanModel::Features`] the coefficient matrix (`m × k`,
    /// row-major) with `μ = K ψ(s)`, i.e. θ itself.
    pub fn gain_matrix(&self) -> Vec<f64> {
        let (n, m) = (self.mean.state_dim(), self.mean.action_dim());
        match self.mean {
            MeanModel::Diagonal { .. } => {
                let mut k = vec![0.0; m * n];
                for j in 0..n {
                    k[j * n + j] = self.theta[j];
                }
                k
            }
            MeanModel::Linear { .. } | MeanModel::Features { .. } => self.theta.clone(),
        }
    }

    /// `−½ log det(2πΣ)`, the log-density's constant.
    pub(crate) fn log_normalizer(&self) -> f64 {
        self.log_normalizer
    }

    /// The precision `Σ⁻¹`, row-major `m × m`.
    pub fn precision(&self) -> &[f64] {
        &self.precision
    }

    /// Writes `μ_θ(state)` into `mean` (length `m`).
    #[inline]
    pub fn mean_action(&self, state: &[f64], mean: &mut [f64]) {
        match &self.mean {
            &MeanModel::Diagonal { dim } => {
                for j in 0..dim {
                    mean[j] = self.theta[j] * state[j];
                }
            }
            &MeanModel::Linear {
                state_dim,
                action_dim,
            } => {
                for j in 0..action_dim {
                    let row = &self.theta[j * state_dim..(j + 1) * state_dim];
                    mean[j] = row.iter().zip(state).map(|(k, s)| k * s).sum();
                }
            }
            MeanModel::Features { basis, action_dim } => {
                let (k, m) = (basis.dim(), *action_dim);
                mean[..m].fill(0.0);
                for_each_block(basis, state, |first, psi| {
                    for j in 0..m {
                        let row = &self.theta[j * k + first..j * k + first + psi.len()];
                        mean[j] += row.iter().zip(psi).map(|(t, p)| t * p).sum::<f64>();
                    }
                });
            }
        }
    }

    /// `μ_j = θ_jᵀψ` from already evaluated basis values `psi` (Features model only).
    #[inline]
    fn mean_from_basis(&self, psi: &[f64], mean: &mut [f64]) {
        let k = psi.len();
        for (j, mu) in mean.iter_mut().enumerate() {
            let row = &self.theta[j * k..(j + 1) * k];
            *mu = row.iter().zip(psi).map(|(t, p)| t * p).sum();
        }
    }

    /// `r = Σ⁻¹ (a − μ)` into `r[..m]`, using `tmp[..m]` for `a − μ`.
    #[inline]
    fn whitened_residual(&self, state: &[f64], action: &[f64], r: &mut [f64], tmp: &mut [f64]) {
        self.mean_action(state, tmp);
        self.whiten(action, r, tmp);
    }

    /// Given `tmp[..m] = μ`, turns it into `a − μ` and writes `r = Σ⁻¹ (a − μ)`.
    #[inline]
    fn whiten(&self, action: &[f64], r: &mut [f64], tmp: &mut [f64]) {
        let m = self.mean.action_dim();
        for j in 0..m {
            tmp[j] = action[j] - tmp[j];
        }
        match &self.diag_precision {
            Some(p) => {
                for j in 0..m {
                    r[j] = p[j] * tmp[j];
                }
            }
            None => {
                for i in 0..m {
                    let row = &self.precision[i * m..(i + 1) * m];
                    r[i] = row.iter().zip(&tmp[..m]).map(|(p, d)| p * d).sum();
                }
            }
        }
    }
}

impl ActionSampler for GaussianPolicy {
    fn state_dim(&self) -> usize {
        self.mean.state_dim()
    }

    fn action_dim(&self) -> usize {
        self.mean.action_dim()
    }

    fn sample_action<R: Rng + ?Sized>(&self, state: &[f64], rng: &mut R, action: &mut [f64]) {
        let m = self.mean.action_dim();
        let mut z = [0.0f64; MAX_ACTION_DIM];
        for zj in z.iter_mut().take(m) {
            *zj = StandardNormal.sample(rng);
        }
        self.mean_action(state, action);
        for i in 0..m {
            let row = &self.chol[i * m..i * m + i + 1];
            action[i] += row.iter().zip(&z[..=i]).map(|(l, z)| l * z).sum::<f64>();
        }
    }
}

impl DifferentiablePolicy for GaussianPolicy {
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
        // Diagonal gain and Σ (the paper's LQR expert): Σ_j w_j (a_j − θ_j s_j)² in the
        // general path's order of operations (the same bits), without its two zeroed
        // MAX_ACTION_DIM buffers (which cost more than the arithmetic at small m).
        if let (MeanModel::Diagonal { dim }, Some(p)) = (&self.mean, &self.diag_precision) {
            let quad: f64 = state[..*dim]
                .iter()
                .zip(action)
                .zip(self.theta.iter().zip(p))
                .map(|((&s, &a), (&k, &w))| {
                    let d = a - k * s;
                    (w * d) * d
                })
                .sum();
            return self.log_normalizer - 0.5 * quad;
        }
        let m = self.mean.action_dim();
        let mut r = [0.0f64; MAX_ACTION_DIM];
        let mut diff = [0.0f64; MAX_ACTION_DIM];
        self.whitened_residual(state, action, &mut r, &mut diff);
        let quad: f64 = r[..m].iter().zip(&diff[..m]).map(|(a, b)| a * b).sum();
        self.log_normalizer - 0.5 * quad
    }

    // Inlined into the estimators' per-step loops (a call with this function's stack frame
    // cost about as much as the rest of a 5-D GB step); the general case stays out of line.
    #[inline]
    fn score(&self, state: &[f64], action: &[f64], out: &mut [f64]) {
        // The paper's LQR expert (diagonal gain, diagonal Σ): g_p = s_p (a_p − θ_p s_p)/σ²_p
        // needs no temporaries; this is the estimators' hot path.
        if let (MeanModel::Diagonal { dim }, Some(p)) = (&self.mean, &self.diag_precision) {
            for (((o, &s), &a), (&k, &w)) in out[..*dim]
                .iter_mut()
                .zip(state)
                .zip(action)
                .zip(self.theta.iter().zip(p))
            {
                *o = diagonal_score(s, a, k, w);
            }
            return;
        }
        self.score_general(state, action, out);
    }

    // The diagonal fast path of `score` over all steps, the same operations in the same order
    // (the same bits), in rows of a compile-time width up to 8 (no loop over the components)
    // and of the run-time width above; inlined so that it is compiled inside the estimators'
    // dispatched SIMD kernels. The general case stays out of line.
    #[inline(always)]
    fn score_steps(&self, states: &[f64], actions: &[f64], out: &mut [f64]) {
        if let (MeanModel::Diagonal { dim }, Some(p)) = (&self.mean, &self.diag_precision) {
            let (k, w) = (&self.theta[..], &p[..]);
            match *dim {
                1 => return diagonal_scores::<1>(k, w, states, actions, out),
                2 => return diagonal_scores::<2>(k, w, states, actions, out),
                3 => return diagonal_scores::<3>(k, w, states, actions, out),
                4 => return diagonal_scores::<4>(k, w, states, actions, out),
                5 => return diagonal_scores::<5>(k, w, states, actions, out),
                6 => return diagonal_scores::<6>(k, w, states, actions, out),
                7 => return diagonal_scores::<7>(k, w, states, actions, out),
                8 => return diagonal_scores::<8>(k, w, states, actions, out),
                n => return diagonal_scores_wide(&k[..n], &w[..n], states, actions, out),
            }
        }
        self.score_steps_general(states, actions, out);
    }
}

/// The diagonal model's score component `s·w·(a − k·s)` (state `s`, action `a`, gain `k`,
/// precision `w`), in the one order of operations that [`GaussianPolicy::score`] and both
/// batched paths share, so that they agree to the bit.
#[inline(always)]
fn diagonal_score(s: f64, a: f64, k: f64, w: f64) -> f64 {
    s * w * (a - k * s)
}

/// `g_{t,p} = s_{t,p} w_p (a_{t,p} − k_p s_{t,p})` for the rows `t` of `out` (`T × N`,
/// `T = out.len() / N`), in [`GaussianPolicy::score`]'s order of operations.
///
/// # Panics
///
/// If `k`, `w` are shorter than `N` or `states`, `actions` than `T·N`.
#[inline(always)]
fn diagonal_scores<const N: usize>(
    k: &[f64],
    w: &[f64],
    states: &[f64],
    actions: &[f64],
    out: &mut [f64],
) {
    let k: &[f64; N] = k[..N].try_into().expect("N gains");
    let w: &[f64; N] = w[..N].try_into().expect("N precisions");
    let (rows, _) = out.as_chunks_mut::<N>();
    let len = rows.len() * N;
    let (s_rows, _) = states[..len].as_chunks::<N>();
    let (a_rows, _) = actions[..len].as_chunks::<N>();
    for ((o, s), a) in rows.iter_mut().zip(s_rows).zip(a_rows) {
        for j in 0..N {
            o[j] = diagonal_score(s[j], a[j], k[j], w[j]);
        }
    }
}

/// [`diagonal_scores`] for more than 8 components (`N = k.len()` at run time): the same
/// operations in the same order, row by row.
#[inline(always)]
fn diagonal_scores_wide(k: &[f64], w: &[f64], states: &[f64], actions: &[f64], out: &mut [f64]) {
    let n = k.len();
    let w = &w[..n];
    let rows = out
        .chunks_exact_mut(n)
        .zip(states.chunks_exact(n))
        .zip(actions.chunks_exact(n));
    for ((o, s), a) in rows {
        // Equal lengths, so that the loop compiles without bounds checks, vectorized.
        let (o, s, a) = (&mut o[..n], &s[..n], &a[..n]);
        for j in 0..n {
            o[j] = diagonal_score(s[j], a[j], k[j], w[j]);
        }
    }
}

impl GaussianPolicy {
    /// [`DifferentiablePolicy::score_steps`] outside its fast path: per step, for every mean
    /// model but the diagonal one.
    #[inline(never)]
    fn score_steps_general(&self, states: &[f64], actions: &[f64], out: &mut [f64]) {
        crate::score_each_step(self, states, actions, out);
    }

    /// [`DifferentiablePolicy::score`] for every mean model and covariance but the diagonal
    /// fast path.
    #[inline(never)]
    fn score_general(&self, state: &[f64], action: &[f64], out: &mut [f64]) {
        let mut r = [0.0f64; MAX_ACTION_DIM];
        let mut diff = [0.0f64; MAX_ACTION_DIM];
        if let MeanModel::Features { basis, action_dim } = &self.mean {
            // ψ(s) goes into the first block of `out` (d = m·k ≥ k) and is spread over the
            // blocks from the last one down, so block 0 is overwritten last, in place.
            let (k, m) = (basis.dim(), *action_dim);
            basis.evaluate(state, &mut out[..k]);
            self.mean_from_basis(&out[..k], &mut diff[..m]);
            self.whiten(action, &mut r, &mut diff);
            for j in (0..m).rev() {
                for l in 0..k {
                    out[j * k + l] = r[j] * out[l];
                }
            }
            return;
        }
        self.whitened_residual(state, action, &mut r, &mut diff);
        match self.mean {
            MeanModel::Diagonal { dim } => {
                for p in 0..dim {
                    out[p] = state[p] * r[p];
                }
            }
            MeanModel::Linear {
                state_dim,
                action_dim,
            } => {
                for j in 0..action_dim {
                    for k in 0..state_dim {
                        out[j * state_dim + k] = r[j] * state[k];
                    }
                }
            }
            MeanModel::Features { .. } => unreachable!("handled above"),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use girl_mdp::rng::stream;
    use proptest::prelude::*;

    /// Central finite difference of the log-density in θ.
    fn fd_score(policy: &GaussianPolicy, s: &[f64], a: &[f64]) -> Vec<f64> {
        let theta = policy.params().to_vec();
        (0..theta.len())
            .map(|p| {
                let h = 1e-5 * theta[p].abs().max(1.0);
                let mut plus = policy.clone();
                let mut minus = policy.clone();
                let mut t = theta.clone();
                t[p] += h;
                plus.set_params(&t).unwrap();
                t[p] -= 2.0 * h;
                minus.set_params(&t).unwrap();
                (plus.log_density(s, a) - minus.log_density(s, a)) / (2.0 * h)
            })
            .collect()
    }

    /// A random SPD matrix `B Bᵀ + 0.5 I` from entries in [-1, 1].
    fn spd(m: usize, entries: &[f64]) -> Vec<f64> {
        let mut c = vec![0.0; m * m];
        for i in 0..m {
            for j in 0..m {
                c[i * m + j] = (0..m)
                    .map(|k| entries[i * m + k] * entries[j * m + k])
                    .sum();
            }
            c[i * m + i] += 0.5;
        }
        c
    }

    fn check_score(policy: &GaussianPolicy, s: &[f64], a: &[f64]) {
        let mut g = vec![0.0; policy.n_params()];
        policy.score(s, a, &mut g);
        let fd = fd_score(policy, s, a);
        for (x, y) in g.iter().zip(&fd) {
            let tol = 1e-6 * x.abs().max(y.abs()).max(1.0);
            assert!(
                (x - y).abs() <= tol,
                "score {g:?} vs finite differences {fd:?}"
            );
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 64, rng_seed: proptest::test_runner::RngSeed::Fixed(11), ..ProptestConfig::default() })]

        #[test]
        fn diagonal_score_matches_finite_differences(
            n in 1usize..5,
            values in proptest::collection::vec(-2.0f64..2.0, 64),
            full_cov in any::<bool>(),
        ) {
            let theta = values[..n].to_vec();
            let s = &values[8..8 + n];
            let a = &values[16..16 + n];
            let cov = if full_cov { spd(n, &values[24..24 + n * n]) } else {
                let mut c = vec![0.0; n * n];
                for i in 0..n { c[i * n + i] = 0.3 + values[40 + i].abs(); }
                c
            };
            let p = GaussianPolicy::new(MeanModel::Diagonal { dim: n }, theta, cov).unwrap();
            check_score(&p, s, a);
        }

        #[test]
        fn linear_score_matches_finite_differences(
            n in 1usize..4,
            m in 1usize..4,
            values in proptest::collection::vec(-2.0f64..2.0, 64),
        ) {
            let theta = values[..n * m].to_vec();
            let s = &values[20..20 + n];
            let a = &values[24..24 + m];
            let cov = spd(m, &values[30..30 + m * m]);
            let p = GaussianPolicy::new(MeanModel::Linear { state_dim: n, action_dim: m }, theta, cov).unwrap();
            check_score(&p, s, a);
        }
    }

    /// One of the three bases of docs/method.md §7.4, generalized to `n`-D states.
    fn basis_for(kind: usize, n: usize, values: &[f64]) -> StateBasisKind {
        match kind {
            0 => crate::LinearBasis::new(n).unwrap().into(),
            1 => crate::PolynomialBasis::new(n, 3).unwrap().into(),
            _ => crate::GaussianRbfBasis::new(n, values[..3 * n].to_vec(), 0.7)
                .unwrap()
                .into(),
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 96, rng_seed: proptest::test_runner::RngSeed::Fixed(12), ..ProptestConfig::default() })]

        #[test]
        fn features_score_matches_finite_differences(
            kind in 0usize..3,
            n in 1usize..3,
            m in 1usize..4,
            values in proptest::collection::vec(-2.0f64..2.0, 64),
        ) {
            let basis = basis_for(kind, n, &values[40..]);
            let k = basis.dim();
            let theta = values[..m * k].to_vec();
            let s = &values[30..30 + n];
            let a = &values[33..33 + m];
            let cov = spd(m, &values[50..50 + m * m]);
            let p = GaussianPolicy::new(MeanModel::Features { basis, action_dim: m }, theta, cov).unwrap();
            check_score(&p, s, a);
        }

        #[test]
        fn scaling_the_fixed_variance_scales_the_score(
            kind in 0usize..3,
            values in proptest::collection::vec(-2.0f64..2.0, 16),
            variance in 0.1f64..10.0,
            factor in 0.1f64..10.0,
        ) {
            let basis = basis_for(kind, 1, &values[8..]);
            let theta = values[..basis.dim()].to_vec();
            let model = MeanModel::features(basis);
            let p1 = GaussianPolicy::new(model.clone(), theta.clone(), vec![variance]).unwrap();
            let p2 = GaussianPolicy::new(model, theta, vec![variance * factor]).unwrap();
            let (mut g1, mut g2) = (vec![0.0; p1.n_params()], vec![0.0; p1.n_params()]);
            p1.score(&values[12..13], &values[13..14], &mut g1);
            p2.score(&values[12..13], &values[13..14], &mut g2);
            for (x, y) in g1.iter().zip(&g2) {
                prop_assert!((x - factor * y).abs() <= 1e-12 * x.abs().max(1.0));
            }
        }
    }

    /// `score_steps` against `score` step by step, to the bit (`T` rows from `values`).
    fn check_score_steps(policy: &GaussianPolicy, steps: usize, values: &[f64]) {
        let (n, m) = (policy.state_dim(), policy.action_dim());
        let value = |i: usize| values[i % values.len()] * (1.0 + i as f64 / 7.0);
        let states: Vec<f64> = (0..steps * n).map(value).collect();
        let actions: Vec<f64> = (0..steps * m).map(|i| value(i + 3 * n + 1)).collect();
        crate::tests::assert_steps_are_scores(policy, &states, &actions);
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 96, rng_seed: proptest::test_runner::RngSeed::Fixed(13), ..ProptestConfig::default() })]

        /// Every mean model and covariance kind: the diagonal fast path for 1..=8 components
        /// (compile-time widths) and 9 (run-time width), full covariances, linear and feature
        /// means.
        #[test]
        fn score_steps_is_score_at_every_step(
            model in 0usize..6,
            n in 1usize..10,
            m in 1usize..4,
            steps in 0usize..7,
            values in proptest::collection::vec(-2.0f64..2.0, 128),
        ) {
            let diag_cov = |m: usize| {
                let mut c = vec![0.0; m * m];
                for i in 0..m { c[i * m + i] = 0.3 + values[100 + i].abs(); }
                c
            };
            let policy = match model {
                0 => GaussianPolicy::new(MeanModel::Diagonal { dim: n }, values[..n].to_vec(), diag_cov(n)),
                1 => {
                    let n = n.min(4);
                    GaussianPolicy::new(MeanModel::Diagonal { dim: n }, values[..n].to_vec(), spd(n, &values[40..40 + n * n]))
                }
                2 => {
                    let n = n.min(4);
                    let model = MeanModel::Linear { state_dim: n, action_dim: m };
                    GaussianPolicy::new(model, values[..n * m].to_vec(), spd(m, &values[40..40 + m * m]))
                }
                _ => {
                    let basis = basis_for(model - 3, n.min(2), &values[60..]);
                    let k = basis.dim();
                    let model = MeanModel::Features { basis, action_dim: m };
                    GaussianPolicy::new(model, values[..m * k].to_vec(), diag_cov(m))
                }
            }.unwrap();
            check_score_steps(&policy, steps, &values);
        }
    }

    #[test]
    fn linear_features_agree_with_the_linear_model() {
        let theta = vec![0.5, -1.0, 2.0, 0.25, 1.5, -0.75];
        let cov = vec![1.0, 0.3, 0.3, 0.5];
        let linear = GaussianPolicy::new(
            MeanModel::Linear {
                state_dim: 3,
                action_dim: 2,
            },
            theta.clone(),
            cov.clone(),
        )
        .unwrap();
        let features = GaussianPolicy::new(
            MeanModel::Features {
                basis: crate::LinearBasis::new(3).unwrap().into(),
                action_dim: 2,
            },
            theta,
            cov,
        )
        .unwrap();
        let (s, a) = ([0.3, -1.2, 2.0], [0.1, -0.4]);
        assert!((linear.log_density(&s, &a) - features.log_density(&s, &a)).abs() < 1e-13);
        let (mut g1, mut g2) = ([0.0; 6], [0.0; 6]);
        linear.score(&s, &a, &mut g1);
        features.score(&s, &a, &mut g2);
        for (x, y) in g1.iter().zip(&g2) {
            assert!((x - y).abs() < 1e-13);
        }
        assert_eq!(linear.gain_matrix(), features.gain_matrix());
        let (mut x1, mut x2) = ([0.0; 2], [0.0; 2]);
        linear.sample_action(&s, &mut stream(5, 0), &mut x1);
        features.sample_action(&s, &mut stream(5, 0), &mut x2);
        for (x, y) in x1.iter().zip(&x2) {
            assert!((x - y).abs() < 1e-13);
        }
    }

    #[test]
    fn rbf_mean_matches_the_paper_formula() {
        let theta = vec![1.0, -2.0, 0.5, 3.0, -1.0];
        let p = GaussianPolicy::isotropic(
            MeanModel::features(crate::GaussianRbfBasis::paper_rbf_1d()),
            theta.clone(),
            2f64.sqrt(),
        )
        .unwrap();
        let s: f64 = 0.7;
        let centres: [f64; 5] = [-4.16, -2.08, 0.0, 2.08, 4.16];
        let mu: f64 = (0..5)
            .map(|j| theta[j] * (-(s - centres[j]) * (s - centres[j]) / 0.512).exp())
            .sum();
        let mut out = [0.0];
        p.mean_action(&[s], &mut out);
        assert!((out[0] - mu).abs() < 1e-13);
        let a = 1.3;
        let expected =
            -0.5 * (a - mu) * (a - mu) / 2.0 - 0.5 * (2.0 * std::f64::consts::PI * 2.0).ln();
        assert!((p.log_density(&[s], &[a]) - expected).abs() < 1e-13);
    }

    #[test]
    fn gaussian_policies_are_send_and_sync() {
        fn assert_send_sync<T: Send + Sync>() {}
        assert_send_sync::<GaussianPolicy>();
        assert_send_sync::<MeanModel>();
    }

    /// The diagonal fast path gives the general path's bits: a linear mean with a diagonal
    /// gain matrix is the same policy through the general path; both match the closed form.
    #[test]
    fn diagonal_log_density_is_the_general_paths() {
        let (theta, var) = ([-0.5, 0.25, -1.5], [2.0, 0.5, 3.0]);
        let cov = (0..9)
            .map(|k| if k % 4 == 0 { var[k / 4] } else { 0.0 })
            .collect::<Vec<_>>();
        let diag = GaussianPolicy::new(MeanModel::Diagonal { dim: 3 }, theta.to_vec(), cov.clone())
            .unwrap();
        let gain = (0..9)
            .map(|k| if k % 4 == 0 { theta[k / 4] } else { 0.0 })
            .collect::<Vec<_>>();
        let linear = GaussianPolicy::new(
            MeanModel::Linear {
                state_dim: 3,
                action_dim: 3,
            },
            gain,
            cov,
        )
        .unwrap();
        let (s, a) = ([0.3, -1.2, 2.0], [0.1, 0.7, -2.5]);
        let (fast, general) = (diag.log_density(&s, &a), linear.log_density(&s, &a));
        assert_eq!(fast.to_bits(), general.to_bits());
        let closed: f64 = (0..3)
            .map(|j| {
                let z = a[j] - theta[j] * s[j];
                -0.5 * z * z / var[j] - 0.5 * (2.0 * std::f64::consts::PI * var[j]).ln()
            })
            .sum();
        assert!((fast - closed).abs() < 1e-13, "{fast} vs {closed}");
    }

    #[test]
    fn log_density_matches_the_closed_form_in_one_dimension() {
        let p = GaussianPolicy::isotropic(MeanModel::Diagonal { dim: 1 }, vec![-0.5], 2.0).unwrap();
        let (s, a) = (3.0, 0.25);
        let mu = -1.5;
        let expected = -0.5 * ((a - mu) / 2.0f64).powi(2)
            - (2.0f64 * (2.0 * std::f64::consts::PI).sqrt()).ln();
        assert!((p.log_density(&[s], &[a]) - expected).abs() < 1e-14);
    }

    #[test]
    fn samples_have_the_requested_mean_and_covariance() {
        let cov = vec![1.0, 0.6, 0.6, 2.0];
        let p = GaussianPolicy::new(
            MeanModel::Linear {
                state_dim: 2,
                action_dim: 2,
            },
            vec![1.0, 0.0, 0.5, -1.0],
            cov.clone(),
        )
        .unwrap();
        let s = [1.0, 2.0];
        let mut rng = stream(3, 0);
        let n = 20_000;
        let mut a = [0.0; 2];
        let (mut m0, mut m1, mut c00, mut c01, mut c11) = (0.0, 0.0, 0.0, 0.0, 0.0);
        for _ in 0..n {
            p.sample_action(&s, &mut rng, &mut a);
            let (d0, d1) = (a[0] - 1.0, a[1] - (-1.5));
            m0 += d0;
            m1 += d1;
            c00 += d0 * d0;
            c01 += d0 * d1;
            c11 += d1 * d1;
        }
        let nf = n as f64;
        // Standard errors: sqrt(Σ_jj / n) for means, about sqrt(2) Σ_jj / sqrt(n) for variances.
        assert!((m0 / nf).abs() < 4.0 * (1.0 / nf).sqrt());
        assert!((m1 / nf).abs() < 4.0 * (2.0 / nf).sqrt());
        assert!((c00 / nf - 1.0).abs() < 4.0 * 2f64.sqrt() / nf.sqrt());
        assert!((c11 / nf - 2.0).abs() < 4.0 * 2.0 * 2f64.sqrt() / nf.sqrt());
        assert!((c01 / nf - 0.6).abs() < 4.0 * (1.0f64 * 2.0 + 0.36).sqrt() / nf.sqrt());
    }

    #[test]
    fn bad_inputs_are_typed_errors() {
        let d = MeanModel::Diagonal { dim: 2 };
        assert_eq!(
            GaussianPolicy::isotropic(d.clone(), vec![0.0], 1.0),
            Err(PolicyError::ParamLength {
                expected: 2,
                found: 1
            })
        );
        assert!(matches!(
            GaussianPolicy::isotropic(d.clone(), vec![0.0, f64::NAN], 1.0),
            Err(PolicyError::NonFiniteParam { index: 1, .. })
        ));
        assert!(matches!(
            GaussianPolicy::new(d.clone(), vec![0.0; 2], vec![1.0, 2.0, 2.0, 1.0]),
            Err(PolicyError::CovarianceNotPositiveDefinite(_))
        ));
        assert!(matches!(
            GaussianPolicy::new(d.clone(), vec![0.0; 2], vec![1.0, 0.5, 0.0, 1.0]),
            Err(PolicyError::CovarianceNotPositiveDefinite(_))
        ));
        assert!(matches!(
            GaussianPolicy::new(d, vec![0.0; 2], vec![1.0; 3]),
            Err(PolicyError::CovarianceShape { .. })
        ));
    }

    #[test]
    fn errors_are_send_and_sync() {
        fn assert_send_sync<T: Send + Sync + std::error::Error>() {}
        assert_send_sync::<PolicyError>();
        assert_send_sync::<girl_mdp::MdpError>();
    }
}
