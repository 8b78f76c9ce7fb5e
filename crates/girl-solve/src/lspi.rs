//! Least-squares policy iteration (LSPI; Lagoudakis & Parr, JMLR 2003) with LSTDQ on
//! action-block features, for solving a recovered reward (docs/method.md §8 "Solving a recovered
//! reward").
//!
//! **Features.** A state basis `ψ(s) ∈ R^k` (any [`StateBasis`]; for mountain car the 49 RBFs
//! followed by a constant) replicated in one block per action: `φ(s, a) = e_a ⊗ ψ(s) ∈ R^{A·k}`
//! (150 features for mountain car), `Q_w(s, a) = wᵀφ(s, a) = w_aᵀψ(s)`.
//!
//! **LSTDQ.** For a policy `π` and samples `(s_i, a_i, s′_i)`:
//!
//! ```text
//! A = Σ_i φ(s_i, a_i) (φ(s_i, a_i) − γ φ̄′_i)ᵀ,   b = Σ_i φ(s_i, a_i) y_i,   (A + ρ I) w = b
//! ```
//!
//! with, for a non-terminal transition, `φ̄′_i = φ(s′_i, π(s′_i))` and `y_i = r(s_i, a_i)`.
//! **Terminal transitions** (docs/method.md §8 Decision: the goal is absorbing, the car stays there and
//! keeps receiving the reward of `s′`): `φ̄′_i = 0` and
//! `y_i = r(s_i, a_i) + γ r̄(s′_i)/(1 − γ)` with `r̄(s′) = max_b r(s′, b)` (`= r̂(s′)` for a
//! state reward).
//!
//! **Policy iteration.** Iteration 0 evaluates the uniform random policy
//! (`φ̄′_i = (1/A) Σ_b φ(s′_i, b)`); afterwards `π_k(s′) = argmax_b Q_{w_{k−1}}(s′, b)`, ties
//! → lowest action. Stop when the greedy actions on every non-terminal sample's next state repeat
//! those of the previous iteration (then `A`, hence `w`, would repeat exactly), or when
//! `‖w_k − w_{k−1}‖₂ ≤ 1e-8`, or after 120 improvement iterations (the last `w` is kept and the
//! cap flagged). `ρ = 1e-6`.
//!
//! **Cost.** `ψ(s_i)`, `ψ(s′_i)`, the diagonal blocks `Σ_{a_i=a} ψ_iψ_iᵀ` and the uniform-policy
//! cross blocks are computed once per sample set ([`Lspi::prepare`]) and shared by every reward
//! solved on it. Per iteration: the greedy actions (one `n × k` by `k × A` product), the cross
//! blocks `Σ_{a_i=a, π_i=b} ψ_iψ′_iᵀ` (rows gathered by `(a, b)`, one product each, `O(n k²)`
//! in total) and one LU factorization of the `A·k × A·k` system.

use faer::linalg::matmul::matmul;
use faer::linalg::solvers::Solve;
use faer::{Accum, Mat, MatRef, Par};
use girl_mdp::Dataset;
use girl_policy::StateBasis;

use crate::{Result, SolveError};

/// Default LSTDQ ridge `ρ = 1e-6` (docs/method.md §8).
pub const DEFAULT_LSPI_RIDGE: f64 = 1e-6;
/// Default cap on policy-improvement iterations, 120 (docs/method.md §8).
pub const DEFAULT_LSPI_MAX_ITERATIONS: usize = 120;
/// Default weight-change threshold `‖Δw‖₂ ≤ 1e-8` (docs/method.md §8).
pub const DEFAULT_LSPI_WEIGHT_TOLERANCE: f64 = 1e-8;

/// Clears the upper halves of the vector registers after faer's matrix products.
///
/// faer's x86-64 matrix-multiplication kernels (AVX-512 on machines that have it) return with
/// the upper register state dirty; until something executes `vzeroupper`, every later scalar
/// (legacy-SSE) instruction pays a transition penalty. Measured on an AVX-512 Xeon: the 49-RBF
/// evaluation of mountain car ran 28× slower after one `Mat` product (1.1 s instead of 40 ms
/// per 100 000 states). Any small faer routine dispatched through its SIMD layer ends with
/// `vzeroupper`, which is what this does (the norm of a 16-vector). Call it after faer work and
/// before long scalar loops; it costs tens of nanoseconds.
pub fn clear_simd_upper_state() {
    let v = faer::Col::<f64>::from_fn(16, |i| i as f64);
    std::hint::black_box(v.norm_l2());
}

/// A batch of transitions `(s_i, a_i, s′_i, terminal_i)` with discrete actions, and, where the
/// data are episodes, the action taken next in the same episode (`a_{i+1}`, for on-policy
/// evaluation of the demonstrator as in SCIRL's LSTD-μ).
#[derive(Debug, Clone, PartialEq)]
pub struct Transitions {
    state_dim: usize,
    states: Vec<f64>,
    actions: Vec<usize>,
    next_states: Vec<f64>,
    terminal: Vec<bool>,
    next_actions: Vec<Option<usize>>,
}

fn invalid(name: &'static str, reason: impl Into<String>) -> SolveError {
    SolveError::InvalidParameter(girl_mdp::InvalidParameter::without_value(
        name,
        reason.into(),
    ))
}

impl Transitions {
    /// Transitions from flat arrays: `states` and `next_states` are `n × state_dim` row-major,
    /// `actions` and `terminal` have `n` entries. No next actions are recorded.
    ///
    /// Errors: `n = 0`, `state_dim = 0`, inconsistent lengths, non-finite states.
    pub fn new(
        state_dim: usize,
        states: Vec<f64>,
        actions: Vec<usize>,
        next_states: Vec<f64>,
        terminal: Vec<bool>,
    ) -> Result<Self> {
        let n = actions.len();
        if n == 0 || state_dim == 0 {
            return Err(invalid(
                "transitions",
                format!(
                    "need at least one transition and one state component (n = {n}, state_dim = {state_dim})"
                ),
            ));
        }
        if states.len() != n * state_dim
            || next_states.len() != n * state_dim
            || terminal.len() != n
        {
            return Err(invalid(
                "transitions",
                format!(
                    "inconsistent lengths: {} states, {} next states and {} terminal flags for {n} actions of {state_dim}-D states",
                    states.len(),
                    next_states.len(),
                    terminal.len()
                ),
            ));
        }
        if states.iter().chain(&next_states).any(|v| !v.is_finite()) {
            return Err(SolveError::NonFinite {
                what: "transition states",
            });
        }
        Ok(Self {
            state_dim,
            states,
            actions,
            next_states,
            terminal,
            next_actions: vec![None; n],
        })
    }

    /// Every step of `data` as a transition: the next state of step `t` is the state of step
    /// `t + 1` in the same episode, or `final_states[i]` (`n_episodes × state_dim`, row-major)
    /// after the last step of episode `i`, which is terminal iff the episode is. The next action
    /// is recorded within episodes (none after an episode's last step).
    ///
    /// Errors: wrong `final_states` length, non-finite values, actions that are not
    /// non-negative integers.
    pub fn from_episodes(data: &Dataset, final_states: &[f64]) -> Result<Self> {
        let n_s = data.state_dim();
        if data.action_dim() != 1 {
            return Err(invalid(
                "dataset",
                format!(
                    "discrete transitions need one-dimensional actions, found {}",
                    data.action_dim()
                ),
            ));
        }
        if final_states.len() != data.n_episodes() * n_s {
            return Err(invalid(
                "final_states",
                format!(
                    "expected {} values ({} episodes x {n_s}), found {}",
                    data.n_episodes() * n_s,
                    data.n_episodes(),
                    final_states.len()
                ),
            ));
        }
        let total = data.total_steps();
        let mut actions = Vec::with_capacity(total);
        for (k, &a) in data.actions().iter().enumerate() {
            if !(a >= 0.0 && a.fract() == 0.0 && a < u32::MAX as f64) {
                return Err(invalid(
                    "dataset actions",
                    format!("step {k}: action {a} is not a non-negative integer"),
                ));
            }
            actions.push(a as usize);
        }
        let states = data.states().to_vec();
        let mut next_states = Vec::with_capacity(total * n_s);
        let mut terminal = Vec::with_capacity(total);
        let mut next_actions = Vec::with_capacity(total);
        for (e, ep) in data.episodes().enumerate() {
            let start = data.offsets()[e];
            for t in 0..ep.len() {
                if t + 1 < ep.len() {
                    next_states.extend_from_slice(ep.state(t + 1));
                    terminal.push(false);
                    next_actions.push(Some(actions[start + t + 1]));
                } else {
                    next_states.extend_from_slice(&final_states[e * n_s..(e + 1) * n_s]);
                    terminal.push(ep.is_terminal());
                    next_actions.push(None);
                }
            }
        }
        let mut tr = Self::new(n_s, states, actions, next_states, terminal)?;
        tr.next_actions = next_actions;
        Ok(tr)
    }

    /// Number of transitions `n`.
    pub fn len(&self) -> usize {
        self.actions.len()
    }

    /// Always false: a batch has at least one transition.
    pub fn is_empty(&self) -> bool {
        self.actions.is_empty()
    }

    /// State dimension.
    pub fn state_dim(&self) -> usize {
        self.state_dim
    }

    /// `s_i`.
    #[inline]
    pub fn state(&self, i: usize) -> &[f64] {
        &self.states[i * self.state_dim..(i + 1) * self.state_dim]
    }

    /// `s′_i`.
    #[inline]
    pub fn next_state(&self, i: usize) -> &[f64] {
        &self.next_states[i * self.state_dim..(i + 1) * self.state_dim]
    }

    /// `a_i`.
    #[inline]
    pub fn action(&self, i: usize) -> usize {
        self.actions[i]
    }

    /// All actions.
    pub fn actions(&self) -> &[usize] {
        &self.actions
    }

    /// Whether `s′_i` is terminal (absorbing).
    #[inline]
    pub fn is_terminal(&self, i: usize) -> bool {
        self.terminal[i]
    }

    /// The action taken in `s′_i` by the demonstrator, when known.
    #[inline]
    pub fn next_action(&self, i: usize) -> Option<usize> {
        self.next_actions[i]
    }

    /// `1 + max_i a_i`: the smallest action count consistent with the data.
    pub fn min_n_actions(&self) -> usize {
        self.actions.iter().copied().max().unwrap_or(0) + 1
    }

    pub(crate) fn check_actions(&self, n_actions: usize) -> Result<()> {
        if let Some(i) = self.actions.iter().position(|&a| a >= n_actions) {
            return Err(invalid(
                "transition actions",
                format!(
                    "transition {i} has action {} but there are {n_actions} actions",
                    self.actions[i]
                ),
            ));
        }
        Ok(())
    }
}

/// A reward `r(s, a)` on the pre-step state, for LSPI and the baselines' outputs.
///
/// Implemented by closures `Fn(&[f64], usize) -> f64`, by [`LinearStateReward`] and by
/// [`LinearStateActionReward`].
pub trait Reward {
    /// `r(state, action)`.
    fn reward(&self, state: &[f64], action: usize) -> f64;
}

impl<F: Fn(&[f64], usize) -> f64> Reward for F {
    fn reward(&self, state: &[f64], action: usize) -> f64 {
        self(state, action)
    }
}

/// A linear state reward `r̂(s) = Σ_c ω_c ψ_c(s)` (docs/method.md §8: `ω` from an IRL method, `ψ` the
/// 49 reward RBFs). Evaluation allocates one buffer per call.
#[derive(Debug, Clone, PartialEq)]
pub struct LinearStateReward<B> {
    basis: B,
    weights: Vec<f64>,
}

impl<B: StateBasis> LinearStateReward<B> {
    /// `weights` has `basis.dim()` finite entries.
    pub fn new(basis: B, weights: Vec<f64>) -> Result<Self> {
        if weights.len() != basis.dim() {
            return Err(SolveError::FeatureCountMismatch {
                what: "reward weights",
                expected: basis.dim(),
                found: weights.len(),
            });
        }
        if weights.iter().any(|w| !w.is_finite()) {
            return Err(SolveError::NonFinite {
                what: "reward weights",
            });
        }
        Ok(Self { basis, weights })
    }

    /// The weights `ω`.
    pub fn weights(&self) -> &[f64] {
        &self.weights
    }

    /// `r̂(s)`.
    pub fn value(&self, state: &[f64]) -> f64 {
        let mut psi = vec![0.0; self.basis.dim()];
        self.basis.evaluate(state, &mut psi);
        psi.iter().zip(&self.weights).map(|(p, w)| p * w).sum()
    }
}

impl<B: StateBasis> Reward for LinearStateReward<B> {
    fn reward(&self, state: &[f64], _action: usize) -> f64 {
        self.value(state)
    }
}

/// A linear state-action reward on action blocks, `r̂(s, a) = w_aᵀψ(s)` (`w` is `A·k`,
/// block `a` at `a·k`); CSI's output.
#[derive(Debug, Clone, PartialEq)]
pub struct LinearStateActionReward<B> {
    basis: B,
    n_actions: usize,
    weights: Vec<f64>,
}

impl<B: StateBasis> LinearStateActionReward<B> {
    /// `weights` has `n_actions · basis.dim()` finite entries.
    pub fn new(basis: B, n_actions: usize, weights: Vec<f64>) -> Result<Self> {
        if weights.len() != n_actions * basis.dim() {
            return Err(SolveError::FeatureCountMismatch {
                what: "state-action reward weights",
                expected: n_actions * basis.dim(),
                found: weights.len(),
            });
        }
        if weights.iter().any(|w| !w.is_finite()) {
            return Err(SolveError::NonFinite {
                what: "reward weights",
            });
        }
        Ok(Self {
            basis,
            n_actions,
            weights,
        })
    }

    /// The weights `w` (`A·k`).
    pub fn weights(&self) -> &[f64] {
        &self.weights
    }

    /// Number of actions `A`.
    pub fn n_actions(&self) -> usize {
        self.n_actions
    }
}

impl<B: StateBasis> Reward for LinearStateActionReward<B> {
    fn reward(&self, state: &[f64], action: usize) -> f64 {
        let k = self.basis.dim();
        let mut psi = vec![0.0; k];
        self.basis.evaluate(state, &mut psi);
        psi.iter()
            .zip(&self.weights[action * k..(action + 1) * k])
            .map(|(p, w)| p * w)
            .sum()
    }
}

/// The greedy policy of a linear Q-function on action blocks, `π(s) = argmax_b w_bᵀψ(s)` (ties
/// → lowest action). Implements [`girl_mdp::ActionSampler`] (deterministic: draws nothing).
#[derive(Debug, Clone, PartialEq)]
pub struct GreedyPolicy<B> {
    basis: B,
    n_actions: usize,
    weights: Vec<f64>,
}

impl<B: StateBasis> GreedyPolicy<B> {
    /// The greedy policy for weights `w` (`n_actions · basis.dim()` entries, block `b` at
    /// `b·k`).
    pub fn new(basis: B, n_actions: usize, weights: Vec<f64>) -> Result<Self> {
        if n_actions == 0 || weights.len() != n_actions * basis.dim() {
            return Err(SolveError::FeatureCountMismatch {
                what: "Q-function weights",
                expected: n_actions * basis.dim(),
                found: weights.len(),
            });
        }
        Ok(Self {
            basis,
            n_actions,
            weights,
        })
    }

    /// The weights `w`.
    pub fn weights(&self) -> &[f64] {
        &self.weights
    }

    /// Number of actions.
    pub fn n_actions(&self) -> usize {
        self.n_actions
    }

    /// The state basis.
    pub fn basis(&self) -> &B {
        &self.basis
    }

    /// Writes `Q(s, b)` for every action into `q` (length `A`), using `psi` (length `k`) as
    /// scratch.
    pub fn q_values(&self, state: &[f64], psi: &mut [f64], q: &mut [f64]) {
        let k = self.basis.dim();
        self.basis.evaluate(state, psi);
        for (b, qb) in q.iter_mut().enumerate().take(self.n_actions) {
            *qb = psi
                .iter()
                .zip(&self.weights[b * k..(b + 1) * k])
                .map(|(p, w)| p * w)
                .sum();
        }
    }

    /// `argmax_b Q(s, b)`, ties → lowest action, with caller-provided scratch `psi` (length
    /// `k`) so that evaluation loops allocate nothing.
    pub fn action_with(&self, state: &[f64], psi: &mut [f64]) -> usize {
        let k = self.basis.dim();
        self.basis.evaluate(state, psi);
        let mut best = 0;
        let mut best_q = f64::NEG_INFINITY;
        for b in 0..self.n_actions {
            let q: f64 = psi
                .iter()
                .zip(&self.weights[b * k..(b + 1) * k])
                .map(|(p, w)| p * w)
                .sum();
            if q > best_q {
                best_q = q;
                best = b;
            }
        }
        best
    }

    /// `argmax_b Q(s, b)` (allocates the scratch buffer).
    pub fn action(&self, state: &[f64]) -> usize {
        let mut psi = vec![0.0; self.basis.dim()];
        self.action_with(state, &mut psi)
    }
}

impl<B: StateBasis> girl_mdp::ActionSampler for GreedyPolicy<B> {
    fn state_dim(&self) -> usize {
        self.basis.state_dim()
    }

    fn action_dim(&self) -> usize {
        1
    }

    fn sample_action<R: rand::Rng + ?Sized>(
        &self,
        state: &[f64],
        _rng: &mut R,
        action: &mut [f64],
    ) {
        action[0] = self.action(state) as f64;
    }
}

/// LSPI parameters (docs/method.md §8 defaults: `γ = 0.9`, ridge `1e-6`, 120 iterations, `‖Δw‖₂ ≤
/// 1e-8`).
///
/// ```
/// use girl_solve::Lspi;
/// let lspi = Lspi::new(0.9);
/// assert_eq!(lspi.max_iterations(), 120);
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Lspi {
    gamma: f64,
    ridge: f64,
    max_iterations: usize,
    weight_tolerance: f64,
}

impl Lspi {
    /// docs/method.md §8 defaults with discount `gamma ∈ (0, 1)`.
    pub fn new(gamma: f64) -> Self {
        Self {
            gamma,
            ridge: DEFAULT_LSPI_RIDGE,
            max_iterations: DEFAULT_LSPI_MAX_ITERATIONS,
            weight_tolerance: DEFAULT_LSPI_WEIGHT_TOLERANCE,
        }
    }

    /// The ridge `ρ ≥ 0` added to `A`.
    pub fn ridge(mut self, ridge: f64) -> Self {
        self.ridge = ridge;
        self
    }

    /// The cap on policy-improvement iterations (0: return the uniform-policy evaluation).
    pub fn with_max_iterations(mut self, n: usize) -> Self {
        self.max_iterations = n;
        self
    }

    /// The `‖Δw‖₂` stopping threshold (≥ 0).
    pub fn weight_tolerance(mut self, tol: f64) -> Self {
        self.weight_tolerance = tol;
        self
    }

    /// The discount `γ`.
    pub fn gamma(&self) -> f64 {
        self.gamma
    }

    /// The cap on policy-improvement iterations.
    pub fn max_iterations(&self) -> usize {
        self.max_iterations
    }

    fn check(&self) -> Result<()> {
        girl_mdp::Discount::new(self.gamma)?.below_one("LSPI with absorbing goals")?;
        for (name, v) in [
            ("ridge", self.ridge),
            ("weight_tolerance", self.weight_tolerance),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(invalid(name, format!("must be finite and >= 0, got {v}")));
            }
        }
        Ok(())
    }

    /// Precomputes everything reward-independent for `samples` with state basis `basis`
    /// (`k = basis.dim()`) and `n_actions` actions: `ψ(s_i)`, `ψ(s′_i)` (zero for terminal
    /// transitions), the diagonal blocks and the uniform-policy matrix. Cost `O(n k²)`.
    pub fn prepare<B: StateBasis + Clone>(
        &self,
        samples: &Transitions,
        basis: &B,
        n_actions: usize,
    ) -> Result<LspiProblem<B>> {
        self.check()?;
        if n_actions == 0 {
            return Err(invalid("n_actions", "must be at least 1"));
        }
        samples.check_actions(n_actions)?;
        if basis.state_dim() != samples.state_dim() {
            return Err(invalid(
                "basis",
                format!(
                    "the basis expects {}-D states, the samples have {}",
                    basis.state_dim(),
                    samples.state_dim()
                ),
            ));
        }
        clear_simd_upper_state();
        let (n, k) = (samples.len(), basis.dim());
        let mut psi = Mat::<f64>::zeros(n, k);
        let mut psi_next = Mat::<f64>::zeros(n, k);
        let mut buf = vec![0.0; k];
        for i in 0..n {
            basis.evaluate(samples.state(i), &mut buf);
            for (c, &v) in buf.iter().enumerate() {
                psi[(i, c)] = v;
            }
            if !samples.is_terminal(i) {
                basis.evaluate(samples.next_state(i), &mut buf);
                for (c, &v) in buf.iter().enumerate() {
                    psi_next[(i, c)] = v;
                }
            }
        }
        if (0..k).any(|c| (0..n).any(|i| !psi[(i, c)].is_finite() || !psi_next[(i, c)].is_finite()))
        {
            return Err(SolveError::NonFinite {
                what: "LSPI state features",
            });
        }
        let by_action: Vec<Vec<usize>> = (0..n_actions)
            .map(|a| (0..n).filter(|&i| samples.action(i) == a).collect())
            .collect();
        let nonterminal_by_action: Vec<Vec<usize>> = by_action
            .iter()
            .map(|idx| {
                idx.iter()
                    .copied()
                    .filter(|&i| !samples.is_terminal(i))
                    .collect()
            })
            .collect();
        // A for the uniform policy: diagonal blocks C_a, cross blocks −(γ/A) Σ_{a_i=a} ψ_iψ′_iᵀ.
        let dim = n_actions * k;
        let mut base = Mat::<f64>::zeros(dim, dim);
        let mut uniform = Mat::<f64>::zeros(dim, dim);
        for a in 0..n_actions {
            let rows = gather(psi.as_ref(), &by_action[a]);
            let mut block = base.as_mut().submatrix_mut(a * k, a * k, k, k);
            matmul(
                block.as_mut(),
                Accum::Replace,
                rows.transpose(),
                rows.as_ref(),
                1.0,
                Par::Seq,
            );
            let nt = &nonterminal_by_action[a];
            let l = gather(psi.as_ref(), nt);
            let r = gather(psi_next.as_ref(), nt);
            let mut cross = Mat::<f64>::zeros(k, k);
            matmul(
                cross.as_mut(),
                Accum::Replace,
                l.transpose(),
                r.as_ref(),
                1.0,
                Par::Seq,
            );
            for b in 0..n_actions {
                let mut dst = uniform.as_mut().submatrix_mut(a * k, b * k, k, k);
                for j in 0..k {
                    for i in 0..k {
                        dst[(i, j)] = -self.gamma / n_actions as f64 * cross[(i, j)];
                    }
                }
            }
        }
        for j in 0..dim {
            for i in 0..dim {
                uniform[(i, j)] += base[(i, j)];
            }
        }
        Ok(LspiProblem {
            options: *self,
            basis: basis.clone(),
            n_actions,
            k,
            samples: samples.clone(),
            psi,
            psi_next,
            base,
            uniform,
            nonterminal_by_action,
        })
    }
}

/// Rows `idx` of `m` as a new matrix.
fn gather(m: MatRef<'_, f64>, idx: &[usize]) -> Mat<f64> {
    Mat::from_fn(idx.len(), m.ncols(), |r, c| m[(idx[r], c)])
}

/// Why LSPI stopped.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LspiTermination {
    /// The greedy actions on every non-terminal next state repeated the previous iteration's.
    PolicyStable,
    /// `‖w_k − w_{k−1}‖₂` fell below the tolerance.
    WeightChange,
    /// The iteration cap was reached; the last `w` is returned.
    IterationCap,
}

/// The output of one LSPI run.
#[derive(Debug, Clone, PartialEq)]
pub struct LspiResult {
    /// The Q-function weights `w` (`A·k`, block `a` at `a·k`).
    pub weights: Vec<f64>,
    /// Policy-improvement iterations performed after the uniform-policy evaluation.
    pub iterations: usize,
    /// Why the iteration stopped.
    pub termination: LspiTermination,
    /// Number of non-terminal samples whose greedy next action changed, per iteration.
    pub policy_changes: Vec<usize>,
}

impl LspiResult {
    /// Whether the iteration cap was hit.
    pub fn hit_cap(&self) -> bool {
        self.termination == LspiTermination::IterationCap
    }
}

/// A sample set prepared for LSPI ([`Lspi::prepare`]): solve any number of rewards on it.
#[derive(Debug, Clone)]
pub struct LspiProblem<B> {
    options: Lspi,
    basis: B,
    n_actions: usize,
    k: usize,
    samples: Transitions,
    psi: Mat<f64>,
    psi_next: Mat<f64>,
    /// Diagonal blocks `C_a` only.
    base: Mat<f64>,
    /// `A` of the uniform random policy.
    uniform: Mat<f64>,
    nonterminal_by_action: Vec<Vec<usize>>,
}

impl<B: StateBasis + Clone> LspiProblem<B> {
    /// The samples.
    pub fn samples(&self) -> &Transitions {
        &self.samples
    }

    /// The state basis `ψ`.
    pub fn basis(&self) -> &B {
        &self.basis
    }

    /// Number of actions `A`.
    pub fn n_actions(&self) -> usize {
        self.n_actions
    }

    /// Runs LSPI for `reward` (evaluated on every sample's pre-step state and action, and as
    /// `max_b r(s′, b)` at terminal next states).
    pub fn solve<R: Reward + ?Sized>(&self, reward: &R) -> Result<LspiResult> {
        clear_simd_upper_state();
        let n = self.samples.len();
        let mut rewards = vec![0.0; n];
        let mut absorbing = vec![0.0; n];
        for i in 0..n {
            rewards[i] = reward.reward(self.samples.state(i), self.samples.action(i));
            if self.samples.is_terminal(i) {
                absorbing[i] = (0..self.n_actions)
                    .map(|b| reward.reward(self.samples.next_state(i), b))
                    .fold(f64::NEG_INFINITY, f64::max);
            }
        }
        self.solve_rewards(&rewards, &absorbing)
    }

    /// Runs LSPI with precomputed per-sample rewards `r(s_i, a_i)` and absorbing rewards
    /// `r̄(s′_i)` (read only at terminal samples).
    pub fn solve_rewards(&self, rewards: &[f64], absorbing: &[f64]) -> Result<LspiResult> {
        let n = self.samples.len();
        if rewards.len() != n || absorbing.len() != n {
            return Err(invalid(
                "rewards",
                format!(
                    "expected {n} rewards and absorbing rewards, found {} and {}",
                    rewards.len(),
                    absorbing.len()
                ),
            ));
        }
        let gamma = self.options.gamma;
        let (k, na) = (self.k, self.n_actions);
        let dim = na * k;
        let mut b = Mat::<f64>::zeros(dim, 1);
        for i in 0..n {
            let mut y = rewards[i];
            if self.samples.is_terminal(i) {
                y += gamma * absorbing[i] / (1.0 - gamma);
            }
            if !y.is_finite() {
                return Err(SolveError::NonFinite { what: "rewards" });
            }
            let a = self.samples.action(i);
            for c in 0..k {
                b[(a * k + c, 0)] += self.psi[(i, c)] * y;
            }
        }
        let mut w = self.solve_system(&self.uniform, &b)?;
        let mut prev_actions: Option<Vec<usize>> = None;
        let mut policy_changes = Vec::new();
        let mut a_mat = Mat::<f64>::zeros(dim, dim);
        for iteration in 1..=self.options.max_iterations {
            let actions = self.greedy_next_actions(&w);
            if let Some(prev) = &prev_actions {
                let changed = prev.iter().zip(&actions).filter(|(x, y)| x != y).count();
                policy_changes.push(changed);
                if changed == 0 {
                    return Ok(LspiResult {
                        weights: w,
                        iterations: iteration - 1,
                        termination: LspiTermination::PolicyStable,
                        policy_changes,
                    });
                }
            } else {
                policy_changes.push(actions.len());
            }
            self.build_matrix(&actions, &mut a_mat);
            let w_new = self.solve_system(&a_mat, &b)?;
            let dw = w_new
                .iter()
                .zip(&w)
                .map(|(x, y)| (x - y) * (x - y))
                .sum::<f64>()
                .sqrt();
            w = w_new;
            prev_actions = Some(actions);
            if dw <= self.options.weight_tolerance {
                return Ok(LspiResult {
                    weights: w,
                    iterations: iteration,
                    termination: LspiTermination::WeightChange,
                    policy_changes,
                });
            }
        }
        let iterations = self.options.max_iterations;
        Ok(LspiResult {
            weights: w,
            iterations,
            termination: if iterations == 0 {
                LspiTermination::PolicyStable
            } else {
                LspiTermination::IterationCap
            },
            policy_changes,
        })
    }

    /// The greedy policy of `weights` (e.g. [`LspiResult::weights`]).
    pub fn greedy_policy(&self, weights: Vec<f64>) -> Result<GreedyPolicy<B>> {
        GreedyPolicy::new(self.basis.clone(), self.n_actions, weights)
    }

    /// Greedy next actions for every non-terminal sample, flattened in the order of
    /// `nonterminal_by_action` (action-major).
    fn greedy_next_actions(&self, w: &[f64]) -> Vec<usize> {
        let (k, na) = (self.k, self.n_actions);
        let wm = Mat::from_fn(k, na, |c, b| w[b * k + c]);
        let mut q = Mat::<f64>::zeros(self.samples.len(), na);
        matmul(
            q.as_mut(),
            Accum::Replace,
            self.psi_next.as_ref(),
            wm.as_ref(),
            1.0,
            Par::Seq,
        );
        clear_simd_upper_state();
        let mut out = Vec::new();
        for idx in &self.nonterminal_by_action {
            for &i in idx {
                let mut best = 0;
                for b in 1..na {
                    if q[(i, b)] > q[(i, best)] {
                        best = b;
                    }
                }
                out.push(best);
            }
        }
        out
    }

    /// `A` for the policy whose greedy next actions are `actions` (order of
    /// `greedy_next_actions`).
    fn build_matrix(&self, actions: &[usize], a_mat: &mut Mat<f64>) {
        let (k, na) = (self.k, self.n_actions);
        a_mat.copy_from(&self.base);
        let mut pos = 0;
        for (a, idx) in self.nonterminal_by_action.iter().enumerate() {
            let acts = &actions[pos..pos + idx.len()];
            pos += idx.len();
            for b in 0..na {
                let sel: Vec<usize> = idx
                    .iter()
                    .zip(acts)
                    .filter(|(_, pi)| **pi == b)
                    .map(|(i, _)| *i)
                    .collect();
                if sel.is_empty() {
                    continue;
                }
                let l = gather(self.psi.as_ref(), &sel);
                let r = gather(self.psi_next.as_ref(), &sel);
                let block = a_mat.as_mut().submatrix_mut(a * k, b * k, k, k);
                matmul(
                    block,
                    Accum::Add,
                    l.transpose(),
                    r.as_ref(),
                    -self.options.gamma,
                    Par::Seq,
                );
            }
        }
    }

    /// Solves `(A + ρI) w = b` by one LU factorization with partial pivoting.
    fn solve_system(&self, a: &Mat<f64>, b: &Mat<f64>) -> Result<Vec<f64>> {
        let dim = a.nrows();
        let mut m = a.clone();
        for i in 0..dim {
            m[(i, i)] += self.options.ridge;
        }
        let x = m.partial_piv_lu().solve(b);
        clear_simd_upper_state();
        let w: Vec<f64> = (0..dim).map(|i| x[(i, 0)]).collect();
        if w.iter().any(|v| !v.is_finite()) {
            return Err(SolveError::Decomposition(
                "the LSTDQ system (A + ridge I) w = b is singular".into(),
            ));
        }
        Ok(w)
    }
}
