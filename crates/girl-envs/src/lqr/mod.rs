//! The multi-objective linear-quadratic regulator of docs/method.md §2, with its exact values,
//! Jacobians and eNAC target.
//!
//! Model: `s' = A s + B a`, no transition noise, no clipping, no absorbing state; `q` reward
//! features `φ_i(s, a) = −(sᵀQ_i s + aᵀR_i a)` on the pre-step state; initial state fixed or
//! uniform ([`InitialState`]). Policies are Gaussian with mean `K s` (`girl_policy::MeanModel::
//! Diagonal` or `Linear`) and fixed covariance `Σ`.

mod exact;
mod riccati;
#[cfg(test)]
mod tests;

use faer::{Mat, MatRef};
use girl_mdp::{Dataset, Environment, Transition};
use girl_policy::{ActionSampler, GaussianPolicy};
use rand::{Rng, RngExt};

use crate::linalg::{all_finite, is_diagonal, symmetrized};
use crate::{EnvError, Result};

pub use riccati::RiccatiSolution;

/// The paper's `ε` (docs/method.md §2): `Q_i = diag` with `1 − ε` at `(i, i)` and `ε` elsewhere,
/// `R_i = diag` with `ε` at `(i, i)` and `1 − ε` elsewhere.
pub const PAPER_EPSILON: f64 = 0.1;
/// The paper's discount factor `γ = 0.9` (docs/method.md §2).
pub const PAPER_GAMMA: f64 = 0.9;
/// The paper's episode length, 50 steps (docs/method.md §2).
pub const PAPER_HORIZON: usize = 50;
/// The paper's fixed initial state component, `s0 = −10·1` (docs/method.md §2, paper Fig. 2).
pub const PAPER_S0: f64 = -10.0;

/// The initial-state distribution `D` of an [`Lqr`] (docs/method.md §2).
#[derive(Debug, Clone, PartialEq)]
pub enum InitialState {
    /// Every episode starts at this state (length `n`); `M₀ = s0 s0ᵀ`.
    Fixed(Vec<f64>),
    /// Each component is drawn iid `U[−H, H]` per episode (the 1-D MLE experiment of §7.4 uses
    /// `H = 3`); `M₀ = (H²/3)·I`.
    Uniform {
        /// `H > 0`.
        half_width: f64,
    },
}

/// Which horizon an exact value or Jacobian is computed for (docs/method.md §2 "Exact values").
///
/// The two differ by `O(γ^T)`: at the paper's parameters (2-D, `ω = (0.3, 0.7)`, `T = 50`) `J^T`
/// and `J^∞` differ by 7.1e-4 and 7.6e-4 relative and `D` by 5.7e-4 (max-entry relative);
/// the expert is optimal for `J^∞`, so `D^∞ω = 0` exactly but `D^Tω ≠ 0`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Horizon {
    /// `J^T = E[Σ_{t<T} γ^t φ(s_t, a_t)]`, what Monte-Carlo estimates over `T`-step episodes
    /// converge to; allowed for `γ = 1`.
    Finite(usize),
    /// `J^∞ = E[Σ_{t≥0} γ^t φ(s_t, a_t)]`; requires `γ < 1` and `√γ·ρ(A + BK) < 1`.
    Infinite,
}

/// How the per-step costs are evaluated in [`Environment::step`].
#[derive(Debug, Clone)]
enum CostCache {
    /// Every `Q_i`, `R_i` is diagonal: their diagonals, objective-major.
    Diagonal { q: Vec<f64>, r: Vec<f64> },
    /// Dense row-major copies, objective-major.
    Dense { q: Vec<f64>, r: Vec<f64> },
}

/// Multi-objective LQR (docs/method.md §2): `s' = A s + B a`, features
/// `φ_i(s, a) = −(sᵀQ_i s + aᵀR_i a)`, discount `γ`, episodes of `horizon` steps, initial
/// states from [`InitialState`].
///
/// Built by [`Lqr::paper`] (the paper's defaults) or [`Lqr::builder`]; immutable afterwards.
/// Implements [`girl_mdp::Environment`] (stateless, never terminal) and provides the closed
/// forms used to test estimators: [`exact_values`](Lqr::exact_values),
/// [`exact_jacobian`](Lqr::exact_jacobian), [`enac_target`](Lqr::enac_target), the Riccati
/// gain [`optimal_gain`](Lqr::optimal_gain).
#[derive(Debug, Clone)]
pub struct Lqr {
    a: Mat<f64>,
    b: Mat<f64>,
    q: Vec<Mat<f64>>,
    r: Vec<Mat<f64>>,
    gamma: f64,
    horizon: usize,
    initial_state: InitialState,
    /// `A` row-major.
    a_flat: Vec<f64>,
    /// `B` row-major.
    b_flat: Vec<f64>,
    costs: CostCache,
}

/// Explicit `(Q_i, R_i)` lists.
type Objectives = (Vec<Mat<f64>>, Vec<Mat<f64>>);

/// Builder of an [`Lqr`]; every setting defaults to the paper's (docs/method.md §2): `A = B = I_n`,
/// `ε = 0.1` objectives, `γ = 0.9`, horizon 50, `s0 = −10·1`.
#[derive(Debug, Clone)]
pub struct LqrBuilder {
    dim: usize,
    a: Option<Mat<f64>>,
    b: Option<Mat<f64>>,
    epsilon: f64,
    objectives: Option<Objectives>,
    gamma: f64,
    horizon: usize,
    initial_state: Option<InitialState>,
}

impl LqrBuilder {
    /// Dynamics matrix `A` (`n × n`); default `I_n`.
    pub fn a(mut self, a: Mat<f64>) -> Self {
        self.a = Some(a);
        self
    }

    /// Input matrix `B` (`n × m`, any `m ≥ 1`); default `I_n` (`m = n`).
    pub fn b(mut self, b: Mat<f64>) -> Self {
        self.b = Some(b);
        self
    }

    /// The paper's `ε` (default 0.1, must lie in `[0, 1]`): `q = n` objectives with
    /// `Q_i = diag(ε, …, 1 − ε (at i), …, ε)` (`n × n`) and `R_i` the `m × m` diagonal with `ε`
    /// at `(i, i)` (when `i < m`) and `1 − ε` elsewhere. Ignored when
    /// [`objectives`](Self::objectives) is set.
    pub fn epsilon(mut self, epsilon: f64) -> Self {
        self.epsilon = epsilon;
        self
    }

    /// Explicit objectives: `φ_i(s, a) = −(sᵀ q[i] s + aᵀ r[i] a)`, overriding the `ε`
    /// construction. Each `q[i]` is `n × n`, each `r[i]` is `m × m`, all symmetric positive
    /// semidefinite; `q.len() = r.len() = q ≥ 1` (e.g. the 1-D experiment of §7.4:
    /// `q = [[1], [0]]`, `r = [[0], [1]]`).
    pub fn objectives(mut self, q: Vec<Mat<f64>>, r: Vec<Mat<f64>>) -> Self {
        self.objectives = Some((q, r));
        self
    }

    /// Discount factor `γ ∈ (0, 1]`; default 0.9.
    pub fn gamma(mut self, gamma: f64) -> Self {
        self.gamma = gamma;
        self
    }

    /// Episode length `T ≥ 1` used by [`Lqr::simulate`] and the finite-horizon eNAC pieces;
    /// default 50.
    pub fn horizon(mut self, horizon: usize) -> Self {
        self.horizon = horizon;
        self
    }

    /// Initial-state distribution; default `Fixed(vec![-10.0; n])`.
    pub fn initial_state(mut self, initial_state: InitialState) -> Self {
        self.initial_state = Some(initial_state);
        self
    }

    /// Validates everything and builds the [`Lqr`].
    ///
    /// Errors: `n = 0`, `T = 0`, `ε ∉ [0, 1]` or `H ≤ 0` ([`EnvError::InvalidParameter`]);
    /// `γ ∉ (0, 1]` ([`EnvError::InvalidParameter`] from [`girl_mdp::Discount::new`]); wrong shapes or a fixed `s0` of the wrong
    /// length ([`EnvError::DimensionMismatch`]); non-finite entries
    /// ([`EnvError::NonFinite`]); a `Q_i` or `R_i` that is not symmetric (relative tolerance
    /// 1e-12, [`EnvError::NotSymmetric`]; within it the matrix is symmetrized) or not positive
    /// semidefinite (smallest eigenvalue below `−1e-12·max(1, ‖·‖)`,
    /// [`EnvError::NotPositiveDefinite`]).
    pub fn build(self) -> Result<Lqr> {
        let n = self.dim;
        if n == 0 {
            return Err(EnvError::InvalidParameter(girl_mdp::InvalidParameter::new(
                "dim",
                0,
                "the state dimension must be positive",
            )));
        }
        let a = self.a.unwrap_or_else(|| Mat::identity(n, n));
        let b = self.b.unwrap_or_else(|| Mat::identity(n, n));
        check_shape("rows of A", n, a.nrows())?;
        check_shape("columns of A", n, a.ncols())?;
        check_shape("rows of B", n, b.nrows())?;
        let m = b.ncols();
        if m == 0 {
            return Err(EnvError::DimensionMismatch {
                what: "columns of B (action dimension, must be positive)".into(),
                expected: 1,
                found: 0,
            });
        }
        if !all_finite(a.as_ref()) {
            return Err(EnvError::NonFinite { what: "A".into() });
        }
        if !all_finite(b.as_ref()) {
            return Err(EnvError::NonFinite { what: "B".into() });
        }
        let (q, r) = match self.objectives {
            Some((q, r)) => {
                if q.is_empty() {
                    return Err(EnvError::DimensionMismatch {
                        what: "number of objectives (must be positive)".into(),
                        expected: 1,
                        found: 0,
                    });
                }
                check_shape("number of R_i (one per Q_i)", q.len(), r.len())?;
                (q, r)
            }
            None => {
                let eps = self.epsilon;
                if !(0.0..=1.0).contains(&eps) {
                    return Err(EnvError::InvalidParameter(girl_mdp::InvalidParameter::new(
                        "epsilon",
                        eps,
                        "must lie in [0, 1]",
                    )));
                }
                paper_objectives(n, m, eps)
            }
        };
        let mut qs = Vec::with_capacity(q.len());
        let mut rs = Vec::with_capacity(r.len());
        for (i, (qi, ri)) in q.into_iter().zip(r).enumerate() {
            qs.push(check_psd(&format!("Q_{}", i + 1), qi, n)?);
            rs.push(check_psd(&format!("R_{}", i + 1), ri, m)?);
        }
        girl_mdp::Discount::new(self.gamma)?;
        if self.horizon == 0 {
            return Err(EnvError::InvalidParameter(girl_mdp::InvalidParameter::new(
                "horizon",
                0,
                "episodes need at least one step",
            )));
        }
        let initial_state = self
            .initial_state
            .unwrap_or_else(|| InitialState::Fixed(vec![PAPER_S0; n]));
        match &initial_state {
            InitialState::Fixed(s0) => {
                check_shape("length of the fixed initial state", n, s0.len())?;
                if s0.iter().any(|v| !v.is_finite()) {
                    return Err(EnvError::NonFinite {
                        what: "the fixed initial state".into(),
                    });
                }
            }
            InitialState::Uniform { half_width } => {
                if !(half_width.is_finite() && *half_width > 0.0) {
                    return Err(EnvError::InvalidParameter(girl_mdp::InvalidParameter::new(
                        "half_width",
                        *half_width,
                        "must be positive and finite",
                    )));
                }
            }
        }
        let costs = if qs.iter().all(|x| is_diagonal(x.as_ref()))
            && rs.iter().all(|x| is_diagonal(x.as_ref()))
        {
            CostCache::Diagonal {
                q: qs.iter().flat_map(|x| (0..n).map(|j| x[(j, j)])).collect(),
                r: rs.iter().flat_map(|x| (0..m).map(|j| x[(j, j)])).collect(),
            }
        } else {
            CostCache::Dense {
                q: qs.iter().flat_map(row_major).collect(),
                r: rs.iter().flat_map(row_major).collect(),
            }
        };
        Ok(Lqr {
            a_flat: row_major(&a),
            b_flat: row_major(&b),
            a,
            b,
            q: qs,
            r: rs,
            gamma: self.gamma,
            horizon: self.horizon,
            initial_state,
            costs,
        })
    }
}

fn row_major(m: &Mat<f64>) -> Vec<f64> {
    (0..m.nrows())
        .flat_map(|i| (0..m.ncols()).map(move |j| m[(i, j)]))
        .collect()
}

fn check_shape(what: &str, expected: usize, found: usize) -> Result<()> {
    if expected != found {
        return Err(EnvError::DimensionMismatch {
            what: what.into(),
            expected,
            found,
        });
    }
    Ok(())
}

/// Checks that `x` is `dim × dim`, finite, symmetric and positive semidefinite; returns it
/// symmetrized.
fn check_psd(what: &str, x: Mat<f64>, dim: usize) -> Result<Mat<f64>> {
    check_shape(&format!("rows of {what}"), dim, x.nrows())?;
    check_shape(&format!("columns of {what}"), dim, x.ncols())?;
    if !all_finite(x.as_ref()) {
        return Err(EnvError::NonFinite { what: what.into() });
    }
    let scale = x.norm_max().max(1.0);
    for i in 0..dim {
        for j in 0..i {
            if (x[(i, j)] - x[(j, i)]).abs() > 1e-12 * scale {
                return Err(EnvError::NotSymmetric { what: what.into() });
            }
        }
    }
    let x = symmetrized(&x);
    if !is_diagonal(x.as_ref()) || (0..dim).any(|i| x[(i, i)] < 0.0) {
        let eig = x
            .self_adjoint_eigenvalues(faer::Side::Lower)
            .map_err(|e| EnvError::Linalg(format!("eigenvalues of {what}: {e:?}")))?;
        let min = eig.iter().copied().fold(f64::INFINITY, f64::min);
        if min < -1e-12 * scale {
            return Err(EnvError::NotPositiveDefinite {
                what: what.into(),
                semidefinite: true,
            });
        }
    }
    Ok(x)
}

/// The `ε` objectives of docs/method.md §2 (see [`LqrBuilder::epsilon`]).
fn paper_objectives(n: usize, m: usize, eps: f64) -> (Vec<Mat<f64>>, Vec<Mat<f64>>) {
    let q = (0..n)
        .map(|i| {
            Mat::from_fn(n, n, |j, k| {
                if j != k {
                    0.0
                } else if j == i {
                    1.0 - eps
                } else {
                    eps
                }
            })
        })
        .collect();
    let r = (0..n)
        .map(|i| {
            Mat::from_fn(m, m, |j, k| {
                if j != k {
                    0.0
                } else if j == i {
                    eps
                } else {
                    1.0 - eps
                }
            })
        })
        .collect();
    (q, r)
}

impl Lqr {
    /// The paper's `dim`-dimensional LQR (docs/method.md §2): `A = B = I_n`, `q = n` objectives
    /// with `ε = 0.1`, `γ = 0.9`, horizon 50, fixed `s0 = −10` in every component.
    pub fn paper(dim: usize) -> Result<Lqr> {
        Lqr::builder(dim).build()
    }

    /// A builder starting from the paper's defaults (see [`LqrBuilder`]).
    pub fn builder(dim: usize) -> LqrBuilder {
        LqrBuilder {
            dim,
            a: None,
            b: None,
            epsilon: PAPER_EPSILON,
            objectives: None,
            gamma: PAPER_GAMMA,
            horizon: PAPER_HORIZON,
            initial_state: None,
        }
    }

    /// State dimension `n`.
    pub fn state_dim(&self) -> usize {
        self.a.nrows()
    }

    /// Action dimension `m` (columns of `B`).
    pub fn action_dim(&self) -> usize {
        self.b.ncols()
    }

    /// Number of objectives (reward features) `q`.
    pub fn n_objectives(&self) -> usize {
        self.q.len()
    }

    /// Discount factor `γ`.
    pub fn gamma(&self) -> f64 {
        self.gamma
    }

    /// Episode length `T` of [`simulate`](Self::simulate) and of the eNAC pieces.
    pub fn horizon(&self) -> usize {
        self.horizon
    }

    /// The initial-state distribution.
    pub fn initial_state(&self) -> &InitialState {
        &self.initial_state
    }

    /// Dynamics matrix `A` (`n × n`).
    pub fn a(&self) -> MatRef<'_, f64> {
        self.a.as_ref()
    }

    /// Input matrix `B` (`n × m`).
    pub fn b(&self) -> MatRef<'_, f64> {
        self.b.as_ref()
    }

    /// State cost `Q_i` of objective `i` (0-based, `n × n`); panics if `i ≥ q`.
    pub fn q(&self, i: usize) -> MatRef<'_, f64> {
        self.q[i].as_ref()
    }

    /// Action cost `R_i` of objective `i` (0-based, `m × m`); panics if `i ≥ q`.
    pub fn r(&self, i: usize) -> MatRef<'_, f64> {
        self.r[i].as_ref()
    }

    /// `M₀ = E[s0 s0ᵀ]`: `s0 s0ᵀ` for a fixed start, `(H²/3)·I` for `s0 ~ U[−H, H]ⁿ`
    /// (docs/method.md §2).
    pub fn initial_second_moment(&self) -> Mat<f64> {
        let n = self.state_dim();
        match &self.initial_state {
            InitialState::Fixed(s0) => Mat::from_fn(n, n, |i, j| s0[i] * s0[j]),
            InitialState::Uniform { half_width } => {
                let v = half_width * half_width / 3.0;
                Mat::from_fn(n, n, |i, j| if i == j { v } else { 0.0 })
            }
        }
    }

    /// Whether `A` and `B` are diagonal (so `B` is square) and every `Q_i`, `R_i` is diagonal:
    /// then the problem decouples per dimension and every Riccati gain is diagonal.
    pub fn is_decoupled(&self) -> bool {
        is_diagonal(self.a.as_ref())
            && is_diagonal(self.b.as_ref())
            && matches!(self.costs, CostCache::Diagonal { .. })
    }

    /// Simulates `n_episodes` episodes of [`horizon`](Self::horizon) steps with `policy`
    /// through [`girl_mdp::rollout`], drawing everything (initial states, then per step the
    /// action's `m` standard normals) from the single stream `girl_mdp::rng::stream(seed, 0)`.
    /// Each step records the pre-step state, the action and the `q` features `φ_i(s_t, a_t)`;
    /// no episode is terminal.
    ///
    /// Errors: policy dimensions different from the LQR's ([`EnvError::DimensionMismatch`]),
    /// `n_episodes = 0` or a diverging rollout with non-finite values ([`EnvError::Mdp`]).
    pub fn simulate(
        &self,
        policy: &GaussianPolicy,
        n_episodes: usize,
        seed: u64,
    ) -> Result<Dataset<'static>> {
        check_shape(
            "policy state dimension",
            self.state_dim(),
            ActionSampler::state_dim(policy),
        )?;
        check_shape(
            "policy action dimension",
            self.action_dim(),
            ActionSampler::action_dim(policy),
        )?;
        let mut rng = girl_mdp::rng::stream(seed, 0);
        Ok(girl_mdp::rollout(
            self,
            policy,
            n_episodes,
            self.horizon,
            &mut rng,
        )?)
    }
}

impl Environment for Lqr {
    fn state_dim(&self) -> usize {
        self.a.nrows()
    }

    fn action_dim(&self) -> usize {
        self.b.ncols()
    }

    fn feature_dim(&self) -> usize {
        self.q.len()
    }

    /// Fixed: copies `s0`. Uniform: `n` draws `U[−H, H]`, component by component.
    fn reset<R: Rng + ?Sized>(&self, rng: &mut R, state: &mut [f64]) {
        match &self.initial_state {
            InitialState::Fixed(s0) => state.copy_from_slice(s0),
            InitialState::Uniform { half_width } => {
                let h = *half_width;
                for s in state.iter_mut() {
                    *s = rng.random_range(-h..=h);
                }
            }
        }
    }

    /// `φ_i = −(sᵀQ_i s + aᵀR_i a)` on the pre-step `s`, `s' = A s + B a`; never terminal and
    /// consumes no randomness.
    fn step<R: Rng + ?Sized>(
        &self,
        state: &[f64],
        action: &[f64],
        _rng: &mut R,
        next_state: &mut [f64],
        features: &mut [f64],
    ) -> Transition {
        let (n, m) = (self.a.nrows(), self.b.ncols());
        for i in 0..n {
            let ar = &self.a_flat[i * n..(i + 1) * n];
            let br = &self.b_flat[i * m..(i + 1) * m];
            next_state[i] = ar.iter().zip(state).map(|(x, y)| x * y).sum::<f64>()
                + br.iter().zip(action).map(|(x, y)| x * y).sum::<f64>();
        }
        match &self.costs {
            CostCache::Diagonal { q, r } => {
                for (i, f) in features.iter_mut().enumerate() {
                    let qs: f64 = q[i * n..(i + 1) * n]
                        .iter()
                        .zip(state)
                        .map(|(c, s)| c * s * s)
                        .sum();
                    let ra: f64 = r[i * m..(i + 1) * m]
                        .iter()
                        .zip(action)
                        .map(|(c, a)| c * a * a)
                        .sum();
                    *f = -(qs + ra);
                }
            }
            CostCache::Dense { q, r } => {
                for (i, f) in features.iter_mut().enumerate() {
                    let qi = &q[i * n * n..(i + 1) * n * n];
                    let ri = &r[i * m * m..(i + 1) * m * m];
                    *f = -(quadratic(qi, state) + quadratic(ri, action));
                }
            }
        }
        Transition::Continue
    }
}

/// `xᵀ M x` for a row-major square `M`.
#[inline]
fn quadratic(m: &[f64], x: &[f64]) -> f64 {
    let n = x.len();
    let mut t = 0.0;
    for i in 0..n {
        let row: f64 = m[i * n..(i + 1) * n]
            .iter()
            .zip(x)
            .map(|(c, y)| c * y)
            .sum();
        t += x[i] * row;
    }
    t
}
