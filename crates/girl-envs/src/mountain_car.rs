//! Mountain car (Sutton & Barto; Moore 1990) as the IRL test bed of the paper's section
//! "Mountain Car" and `docs/method.md` §8: classic dynamics, the stochastic expert, the 7×7 RBF
//! reward features, expert demonstrations for a transition budget, and replay of an action
//! sequence.
//!
//! **Dynamics** (docs/method.md §8 Decision, the classic constants and evaluation order): with
//! actions `a ∈ {0, 1, 2}` (push left, none, right),
//!
//! ```text
//! v ← clip((v + (a − 1)·0.001) + cos(3p)·(−0.0025), −0.07, 0.07)
//! p ← clip(p + v, −1.2, 0.6)
//! if p = −1.2 and v < 0 then v ← 0
//! ```
//!
//! and the episode terminates after the step that makes `p ≥ 0.5` **and** `v ≥ 0` (both after
//! clipping). `cos` is [`f64::cos`]. There is no environment reward: a step emits the `q = 49`
//! reward features `φ(s)` of the pre-step state ([`RbfFeatures`]).
//!
//! **Expert** ([`MountainCarExpert`]): `a = 2` if `v ≥ 0` else `0`, replaced with probability
//! `ε = 0.1` by a uniformly random action of `{0, 1, 2}`. Demonstrations start at
//! `p ~ U[−1.2, −0.9]`, `v ~ U[−0.07, 0]` ([`StartDistribution::DEMONSTRATION`]) and last at most
//! 300 steps; for a budget of `n` transitions they are the first `n` transitions of one stream of
//! expert episodes ([`MountainCar::expert_demonstrations`]).
//!
//! Evaluation, LSPI samples and the relative-entropy IRL sampling policy start in the whole
//! valley, `p ~ U[−1.2, 0.5]`, `v ~ U[−0.07, 0.07]` ([`StartDistribution::VALLEY`]).

use girl_mdp::{ActionSampler, Dataset, DatasetBuilder, Environment, Transition};
use girl_policy::StateBasis;
use rand::{Rng, RngExt};

use crate::{EnvError, Result};

/// Lower position bound `−1.2`.
pub const MIN_POSITION: f64 = -1.2;
/// Upper position bound `0.6`.
pub const MAX_POSITION: f64 = 0.6;
/// Speed bound: `v ∈ [−0.07, 0.07]`.
pub const MAX_SPEED: f64 = 0.07;
/// The goal: an episode terminates when `p ≥ 0.5` (and `v ≥ GOAL_VELOCITY`).
pub const GOAL_POSITION: f64 = 0.5;
/// The goal velocity: termination needs `v ≥ 0`.
pub const GOAL_VELOCITY: f64 = 0.0;
/// Engine force per unit of `a − 1`.
pub const FORCE: f64 = 0.001;
/// Gravity coefficient of the `cos(3p)` term.
pub const GRAVITY: f64 = 0.0025;
/// Number of actions `{0, 1, 2}`.
pub const N_ACTIONS: usize = 3;
/// The discount factor of the IRL task, `γ = 0.9` (docs/method.md §8).
pub const MOUNTAIN_CAR_GAMMA: f64 = 0.9;
/// The expert's probability of a uniformly random action, `0.1` (paper; docs/method.md §8).
pub const EXPERT_RANDOM_ACTION_PROBABILITY: f64 = 0.1;
/// Longest demonstration episode, 300 steps (docs/method.md §8); also the evaluation cap.
pub const MAX_EPISODE_STEPS: usize = 300;
/// RBF position width `b_p = 2(1.8/4)² = 0.405` (docs/method.md §8; width = full denominator).
pub const RBF_POSITION_WIDTH: f64 = 0.405;
/// RBF velocity width `b_v = 2(0.14/4)² = 0.00245` (docs/method.md §8).
pub const RBF_VELOCITY_WIDTH: f64 = 0.00245;
/// Number of RBF centres per state component (7 × 7 = 49 features).
pub const RBF_CENTRES_PER_AXIS: usize = 7;

/// One step of the classic dynamics from `(position, velocity)` with `action ∈ {0, 1, 2}`:
/// returns `(p′, v′, terminated)`, evaluated in exactly the order of the module documentation.
///
/// `action` is not checked here (any value acts as `a − 1` force units); [`replay`] and the
/// [`Environment`] implementation validate it.
#[inline]
pub fn dynamics(position: f64, velocity: f64, action: usize) -> (f64, f64, bool) {
    let push = (action as f64 - 1.0) * FORCE;
    let mut v =
        ((velocity + push) + (3.0 * position).cos() * (-GRAVITY)).clamp(-MAX_SPEED, MAX_SPEED);
    let p = (position + v).clamp(MIN_POSITION, MAX_POSITION);
    if p == MIN_POSITION && v < 0.0 {
        v = 0.0;
    }
    let terminated = p >= GOAL_POSITION && v >= GOAL_VELOCITY;
    (p, v, terminated)
}

/// Whether a state satisfies the termination condition `p ≥ 0.5` and `v ≥ 0`.
#[inline]
pub fn is_goal(position: f64, velocity: f64) -> bool {
    position >= GOAL_POSITION && velocity >= GOAL_VELOCITY
}

fn check_action(action: usize) -> Result<()> {
    if action >= N_ACTIONS {
        return Err(EnvError::InvalidParameter(girl_mdp::InvalidParameter::new(
            "action",
            action,
            "must be 0 (left), 1 (none) or 2 (right)",
        )));
    }
    Ok(())
}

/// Replays `actions` from `start = (p, v)` with the classic [`dynamics`].
///
/// Returns `(positions, velocities, terminated_at)`: the state after each action (index `k` is
/// the state after `actions[k]`), stopping at termination; `terminated_at = Some(k)` when action
/// `k` reached the goal (the arrays then have `k + 1` entries and later actions are ignored),
/// `None` when the sequence ended first. The start itself is not included and is not checked
/// for being a goal state.
///
/// Errors: a non-finite start, or an action not in `{0, 1, 2}` (reported even after
/// termination).
pub fn replay(start: (f64, f64), actions: &[usize]) -> Result<(Vec<f64>, Vec<f64>, Option<usize>)> {
    for (name, value) in [("start position", start.0), ("start velocity", start.1)] {
        if !value.is_finite() {
            return Err(EnvError::InvalidParameter(girl_mdp::InvalidParameter::new(
                name,
                value,
                "must be finite",
            )));
        }
    }
    for &a in actions {
        check_action(a)?;
    }
    let (mut p, mut v) = start;
    let mut positions = Vec::with_capacity(actions.len());
    let mut velocities = Vec::with_capacity(actions.len());
    for (k, &a) in actions.iter().enumerate() {
        let (np, nv, done) = dynamics(p, v, a);
        (p, v) = (np, nv);
        positions.push(p);
        velocities.push(v);
        if done {
            return Ok((positions, velocities, Some(k)));
        }
    }
    Ok((positions, velocities, None))
}

/// A uniform start distribution `p ~ U[p_lo, p_hi]`, `v ~ U[v_lo, v_hi]` (drawn in that order,
/// each as `lo + (hi − lo)·u` with one `u ~ U[0, 1)`; `lo = hi` gives a fixed component).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StartDistribution {
    position: (f64, f64),
    velocity: (f64, f64),
}

impl StartDistribution {
    /// Demonstration starts (docs/method.md §8): `p ~ U[−1.2, −0.9]`, `v ~ U[−0.07, 0]`.
    pub const DEMONSTRATION: Self = Self {
        position: (-1.2, -0.9),
        velocity: (-0.07, 0.0),
    };
    /// Valley starts for evaluation, LSPI samples and the relative-entropy IRL sampling policy
    /// (docs/method.md §8): `p ~ U[−1.2, 0.5]`, `v ~ U[−0.07, 0.07]`.
    pub const VALLEY: Self = Self {
        position: (-1.2, 0.5),
        velocity: (-0.07, 0.07),
    };

    /// Uniform starts on `[p_lo, p_hi] × [v_lo, v_hi]`, which must be finite, ordered
    /// (`lo ≤ hi`) and inside the state space `[−1.2, 0.6] × [−0.07, 0.07]`.
    pub fn new(position: (f64, f64), velocity: (f64, f64)) -> Result<Self> {
        for (name, (lo, hi), (min, max)) in [
            (
                "start position range",
                position,
                (MIN_POSITION, MAX_POSITION),
            ),
            ("start velocity range", velocity, (-MAX_SPEED, MAX_SPEED)),
        ] {
            if !(lo.is_finite() && hi.is_finite() && lo <= hi) {
                return Err(EnvError::InvalidParameter(girl_mdp::InvalidParameter::new(
                    name,
                    if lo.is_finite() { hi } else { lo },
                    "bounds must be finite with lo <= hi",
                )));
            }
            if lo < min || hi > max {
                return Err(EnvError::InvalidParameter(girl_mdp::InvalidParameter::new(
                    name,
                    if lo < min { lo } else { hi },
                    "must lie inside [-1.2, 0.6] x [-0.07, 0.07]",
                )));
            }
        }
        Ok(Self { position, velocity })
    }

    /// The position range `(lo, hi)`.
    pub fn position(&self) -> (f64, f64) {
        self.position
    }

    /// The velocity range `(lo, hi)`.
    pub fn velocity(&self) -> (f64, f64) {
        self.velocity
    }

    /// Draws `(p, v)`: two uniforms from `rng`, position first.
    pub fn sample<R: Rng + ?Sized>(&self, rng: &mut R) -> (f64, f64) {
        let u: f64 = rng.random();
        let w: f64 = rng.random();
        let (pl, ph) = self.position;
        let (vl, vh) = self.velocity;
        (pl + (ph - pl) * u, vl + (vh - vl) * w)
    }
}

/// Evenly spaced points as `numpy.linspace(lo, hi, k)`: `lo + i·(hi − lo)/(k − 1)`, the last
/// exactly `hi`.
fn linspace(lo: f64, hi: f64, k: usize) -> Vec<f64> {
    if k == 1 {
        return vec![lo];
    }
    let step = (hi - lo) / (k - 1) as f64;
    let mut v: Vec<f64> = (0..k).map(|i| i as f64 * step + lo).collect();
    v[k - 1] = hi;
    v
}

/// The reward features of docs/method.md §8: a grid of Gaussian RBFs over the state `(p, v)`,
/// position-major (`c = n_v·i_p + i_v`), optionally followed by a constant 1 (LSPI's and the
/// baselines' per-action state features).
///
/// `φ_c(s) = exp(−(p − c_p)²/b_p − (v − c_v)²/b_v)`, evaluated as written (two divisions, one
/// `exp`). The paper's grid ([`paper`](Self::paper)): centres `p ∈ linspace(−1.2, 0.6, 7)`,
/// `v ∈ linspace(−0.07, 0.07, 7)`, widths `b_p = 0.405`, `b_v = 0.00245`; 49 features.
/// Implements [`StateBasis`] on the state `[p, v]`.
#[derive(Debug, Clone, PartialEq)]
pub struct RbfFeatures {
    position_centres: Vec<f64>,
    velocity_centres: Vec<f64>,
    position_width: f64,
    velocity_width: f64,
    constant: bool,
}

impl RbfFeatures {
    /// The paper's 7×7 grid (49 features, no constant).
    pub fn paper() -> Self {
        Self {
            position_centres: linspace(MIN_POSITION, MAX_POSITION, RBF_CENTRES_PER_AXIS),
            velocity_centres: linspace(-MAX_SPEED, MAX_SPEED, RBF_CENTRES_PER_AXIS),
            position_width: RBF_POSITION_WIDTH,
            velocity_width: RBF_VELOCITY_WIDTH,
            constant: false,
        }
    }

    /// A grid with the given centres (each non-empty, finite) and widths (finite, positive).
    pub fn new(
        position_centres: Vec<f64>,
        velocity_centres: Vec<f64>,
        position_width: f64,
        velocity_width: f64,
    ) -> Result<Self> {
        for (name, c) in [
            ("position centres", &position_centres),
            ("velocity centres", &velocity_centres),
        ] {
            if c.is_empty() {
                return Err(EnvError::DimensionMismatch {
                    what: format!("number of RBF {name}"),
                    expected: 1,
                    found: 0,
                });
            }
            if let Some(&x) = c.iter().find(|x| !x.is_finite()) {
                return Err(EnvError::InvalidParameter(girl_mdp::InvalidParameter::new(
                    "RBF centre",
                    x,
                    "must be finite",
                )));
            }
        }
        for (name, b) in [
            ("position width", position_width),
            ("velocity width", velocity_width),
        ] {
            if !(b.is_finite() && b > 0.0) {
                return Err(EnvError::InvalidParameter(girl_mdp::InvalidParameter::new(
                    name,
                    b,
                    "must be finite and positive",
                )));
            }
        }
        Ok(Self {
            position_centres,
            velocity_centres,
            position_width,
            velocity_width,
            constant: false,
        })
    }

    /// The same grid followed by a constant feature 1 (`dim = n_p·n_v + 1`).
    pub fn with_constant(mut self) -> Self {
        self.constant = true;
        self
    }

    /// Whether a constant feature follows the RBFs.
    pub fn has_constant(&self) -> bool {
        self.constant
    }

    /// Number of RBFs `n_p·n_v` (without the constant).
    pub fn n_rbf(&self) -> usize {
        self.position_centres.len() * self.velocity_centres.len()
    }

    /// The position centres.
    pub fn position_centres(&self) -> &[f64] {
        &self.position_centres
    }

    /// The velocity centres.
    pub fn velocity_centres(&self) -> &[f64] {
        &self.velocity_centres
    }

    /// `(b_p, b_v)`.
    pub fn widths(&self) -> (f64, f64) {
        (self.position_width, self.velocity_width)
    }

    /// The centre `(c_p, c_v)` of RBF `c` (position-major).
    pub fn centre(&self, c: usize) -> (f64, f64) {
        let nv = self.velocity_centres.len();
        (self.position_centres[c / nv], self.velocity_centres[c % nv])
    }

    /// Writes the features of `(p, v)` into `out` (length [`StateBasis::dim`]).
    #[inline]
    pub fn evaluate_pv(&self, p: f64, v: f64, out: &mut [f64]) {
        let (bp, bv) = (self.position_width, self.velocity_width);
        let mut c = 0;
        for &cp in &self.position_centres {
            let dp = p - cp;
            let ep = -(dp * dp) / bp;
            for &cv in &self.velocity_centres {
                let dv = v - cv;
                out[c] = (ep - (dv * dv) / bv).exp();
                c += 1;
            }
        }
        if self.constant {
            out[c] = 1.0;
        }
    }
}

impl StateBasis for RbfFeatures {
    fn state_dim(&self) -> usize {
        2
    }

    fn dim(&self) -> usize {
        self.n_rbf() + usize::from(self.constant)
    }

    fn evaluate(&self, state: &[f64], out: &mut [f64]) {
        self.evaluate_pv(state[0], state[1], out);
    }

    fn evaluate_range(&self, state: &[f64], first: usize, out: &mut [f64]) {
        let mut all = [0.0f64; 1024];
        let k = self.dim();
        if k <= all.len() {
            self.evaluate_pv(state[0], state[1], &mut all[..k]);
            out.copy_from_slice(&all[first..first + out.len()]);
        } else {
            let mut v = vec![0.0; k];
            self.evaluate_pv(state[0], state[1], &mut v);
            out.copy_from_slice(&v[first..first + out.len()]);
        }
    }
}

/// The mountain-car MDP without reward (docs/method.md §8): state `[p, v]`, one discrete action
/// stored as an integral `f64`, reward features [`RbfFeatures`] on the pre-step state, starts
/// from a [`StartDistribution`].
#[derive(Debug, Clone, PartialEq)]
pub struct MountainCar {
    start: StartDistribution,
    features: RbfFeatures,
}

impl Default for MountainCar {
    fn default() -> Self {
        Self::paper()
    }
}

/// Episodes of a mountain-car policy together with the state that follows each episode's last
/// step (the terminal state, or the state at truncation), so that every step is a complete
/// transition `(s, a, s′)`.
#[derive(Debug, Clone, PartialEq)]
pub struct Demonstrations {
    /// The episodes (states `[p, v]`, actions, the reward features of the pre-step state,
    /// terminal flags).
    pub dataset: Dataset<'static>,
    /// The state after the last step of each episode: `n_episodes × 2`, row-major.
    pub final_states: Vec<f64>,
}

impl Demonstrations {
    /// Total number of transitions.
    pub fn n_transitions(&self) -> usize {
        self.dataset.total_steps()
    }

    /// The next state of global step `k`: the following step's state within its episode, or the
    /// episode's final state.
    pub fn next_state(&self, k: usize) -> [f64; 2] {
        let offsets = self.dataset.offsets();
        let e = offsets.partition_point(|&o| o <= k) - 1;
        if k + 1 < offsets[e + 1] {
            let s = &self.dataset.states()[(k + 1) * 2..(k + 2) * 2];
            [s[0], s[1]]
        } else {
            [self.final_states[2 * e], self.final_states[2 * e + 1]]
        }
    }

    /// The first `n ≥ 1` transitions (docs/method.md §8 "Expert samples"): whole episodes, then the
    /// episode containing transition `n` cut after it and marked non-terminal (unless it ends
    /// exactly there, when it keeps its flag). Equal to generating the stream with budget `n`.
    pub fn first_transitions(&self, n: usize) -> Result<Demonstrations> {
        let total = self.n_transitions();
        if n == 0 || n > total {
            return Err(EnvError::InvalidParameter(girl_mdp::InvalidParameter::new(
                "transition budget",
                n,
                "must be between 1 and the number of available transitions",
            )));
        }
        let d = &self.dataset;
        let offsets = d.offsets();
        let e_last = offsets.partition_point(|&o| o < n) - 1;
        let mut new_offsets = offsets[..=e_last].to_vec();
        new_offsets.push(n);
        let mut terminal = d.terminal()[..e_last].to_vec();
        let complete = offsets[e_last + 1] == n;
        terminal.push(complete && d.terminal()[e_last]);
        let mut final_states = self.final_states[..2 * e_last].to_vec();
        final_states.extend_from_slice(&self.next_state(n - 1));
        let q = d.feature_dim();
        let dataset = Dataset::new(
            d.state_dim(),
            d.action_dim(),
            q,
            d.states()[..2 * n].to_vec(),
            d.actions()[..n].to_vec(),
            d.features()[..q * n].to_vec(),
            new_offsets,
            terminal,
        )?;
        Ok(Demonstrations {
            dataset,
            final_states,
        })
    }
}

impl MountainCar {
    /// The demonstration setting of docs/method.md §8: [`StartDistribution::DEMONSTRATION`] and the
    /// paper's 49 RBFs.
    pub fn paper() -> Self {
        Self {
            start: StartDistribution::DEMONSTRATION,
            features: RbfFeatures::paper(),
        }
    }

    /// A mountain car with the given start distribution and reward features.
    pub fn new(start: StartDistribution, features: RbfFeatures) -> Self {
        Self { start, features }
    }

    /// The same car with another start distribution.
    pub fn with_start(mut self, start: StartDistribution) -> Self {
        self.start = start;
        self
    }

    /// The start distribution.
    pub fn start(&self) -> &StartDistribution {
        &self.start
    }

    /// The reward features `φ`.
    pub fn features(&self) -> &RbfFeatures {
        &self.features
    }

    fn check_policy<P: ActionSampler + ?Sized>(policy: &P) -> Result<()> {
        for (what, expected, found) in [
            ("policy state dimension", 2, policy.state_dim()),
            ("policy action dimension", 1, policy.action_dim()),
        ] {
            if expected != found {
                return Err(EnvError::DimensionMismatch {
                    what: what.into(),
                    expected,
                    found,
                });
            }
        }
        Ok(())
    }

    /// Runs episodes of `policy` from this car's start distribution, each at most
    /// `max_episode_len` steps (ending early, terminal, at the goal), until `n_episodes`
    /// episodes are complete or, if `max_transitions` is `Some(n)`, `n` transitions have been
    /// recorded (the last episode is then cut there and non-terminal unless it reached the goal
    /// on its last step). Random draws, in order per episode: the start (position, velocity),
    /// then per step the policy's draws.
    fn run<P, R>(
        &self,
        policy: &P,
        n_episodes: Option<usize>,
        max_transitions: Option<usize>,
        max_episode_len: usize,
        rng: &mut R,
    ) -> Result<Demonstrations>
    where
        P: ActionSampler + ?Sized,
        R: Rng + ?Sized,
    {
        Self::check_policy(policy)?;
        if max_episode_len == 0 {
            return Err(EnvError::InvalidParameter(girl_mdp::InvalidParameter::new(
                "max_episode_len",
                0,
                "must be at least 1",
            )));
        }
        let q = self.features.dim();
        let mut builder = DatasetBuilder::new(2, 1, q);
        let mut final_states = Vec::new();
        let mut phi = vec![0.0; q];
        let mut next = [0.0; 2];
        let mut action = [0.0];
        let mut steps = 0usize;
        let mut episodes = 0usize;
        loop {
            if n_episodes.is_some_and(|n| episodes >= n)
                || max_transitions.is_some_and(|n| steps >= n)
            {
                break;
            }
            let (p, v) = self.start.sample(rng);
            let mut state = [p, v];
            let mut terminal = false;
            for _ in 0..max_episode_len {
                policy.sample_action(&state, rng, &mut action);
                let outcome = self.step(&state, &action, rng, &mut next, &mut phi);
                builder.push_step(&state, &action, &phi)?;
                state = next;
                steps += 1;
                if outcome == Transition::Terminal {
                    terminal = true;
                    break;
                }
                if max_transitions.is_some_and(|n| steps >= n) {
                    break;
                }
            }
            builder.end_episode(terminal)?;
            final_states.extend_from_slice(&state);
            episodes += 1;
        }
        Ok(Demonstrations {
            dataset: builder.build()?,
            final_states,
        })
    }

    /// `n_episodes` episodes of `policy`, each at most `max_episode_len` steps, drawing
    /// everything from `rng` (per episode: the start, then the policy's draws step by step).
    pub fn rollouts<P, R>(
        &self,
        policy: &P,
        n_episodes: usize,
        max_episode_len: usize,
        rng: &mut R,
    ) -> Result<Demonstrations>
    where
        P: ActionSampler + ?Sized,
        R: Rng + ?Sized,
    {
        if n_episodes == 0 {
            return Err(EnvError::InvalidParameter(girl_mdp::InvalidParameter::new(
                "n_episodes",
                0,
                "must be at least 1",
            )));
        }
        self.run(policy, Some(n_episodes), None, max_episode_len, rng)
    }

    /// Expert demonstrations for a budget of `n_transitions ≥ 1` (docs/method.md §8 "Expert
    /// samples"): the first `n_transitions` transitions of a stream of episodes of `policy`
    /// (each at most `max_episode_len` steps; the paper's is [`MAX_EPISODE_STEPS`]), the last
    /// episode cut at the budget and marked non-terminal. The stream does not depend on the
    /// budget, so smaller budgets with the same `rng` state are prefixes of larger ones
    /// ([`Demonstrations::first_transitions`]).
    pub fn expert_demonstrations<P, R>(
        &self,
        policy: &P,
        n_transitions: usize,
        max_episode_len: usize,
        rng: &mut R,
    ) -> Result<Demonstrations>
    where
        P: ActionSampler + ?Sized,
        R: Rng + ?Sized,
    {
        if n_transitions == 0 {
            return Err(EnvError::InvalidParameter(girl_mdp::InvalidParameter::new(
                "n_transitions",
                0,
                "must be at least 1",
            )));
        }
        self.run(policy, None, Some(n_transitions), max_episode_len, rng)
    }

    /// `n_episodes` episodes of `policy` (at most [`MAX_EPISODE_STEPS`] steps each) as a
    /// dataset with the reward features as `φ`, drawn from the single stream
    /// `girl_mdp::rng::stream(seed, 0)` (the `girl simulate mountain-car` command).
    pub fn simulate<P: ActionSampler + ?Sized>(
        &self,
        policy: &P,
        n_episodes: usize,
        seed: u64,
    ) -> Result<Dataset<'static>> {
        let mut rng = girl_mdp::rng::stream(seed, 0);
        Ok(self
            .rollouts(policy, n_episodes, MAX_EPISODE_STEPS, &mut rng)?
            .dataset)
    }
}

impl Environment for MountainCar {
    fn state_dim(&self) -> usize {
        2
    }

    fn action_dim(&self) -> usize {
        1
    }

    fn feature_dim(&self) -> usize {
        self.features.dim()
    }

    /// Draws `(p, v)` from the start distribution.
    fn reset<R: Rng + ?Sized>(&self, rng: &mut R, state: &mut [f64]) {
        let (p, v) = self.start.sample(rng);
        state[0] = p;
        state[1] = v;
    }

    /// Writes `φ(state)` (pre-step) and the next state of the classic [`dynamics`]; terminal when
    /// the next state satisfies `p ≥ 0.5` and `v ≥ 0`. Deterministic (consumes no randomness).
    ///
    /// # Panics
    /// If `action[0]` is not `0`, `1` or `2` (policies of this module never produce one).
    fn step<R: Rng + ?Sized>(
        &self,
        state: &[f64],
        action: &[f64],
        _rng: &mut R,
        next_state: &mut [f64],
        features: &mut [f64],
    ) -> Transition {
        let a = action[0];
        assert!(
            a == 0.0 || a == 1.0 || a == 2.0,
            "mountain-car action {a} is not 0, 1 or 2"
        );
        self.features.evaluate_pv(state[0], state[1], features);
        let (p, v, done) = dynamics(state[0], state[1], a as usize);
        next_state[0] = p;
        next_state[1] = v;
        if done {
            Transition::Terminal
        } else {
            Transition::Continue
        }
    }
}

/// The demonstrating expert (docs/method.md §8): pushes in the direction of motion, `a = 2` if
/// `v ≥ 0` else `0`; with probability `ε` (0.1 for the paper) the action is instead uniform on
/// `{0, 1, 2}`.
///
/// Draws per step: one `u ~ U[0, 1)`; if `u < ε`, one uniform action index.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MountainCarExpert {
    epsilon: f64,
}

impl Default for MountainCarExpert {
    fn default() -> Self {
        Self::paper()
    }
}

impl MountainCarExpert {
    /// The paper's expert, `ε = 0.1`.
    pub fn paper() -> Self {
        Self {
            epsilon: EXPERT_RANDOM_ACTION_PROBABILITY,
        }
    }

    /// An expert with random-action probability `ε ∈ [0, 1]`.
    pub fn new(epsilon: f64) -> Result<Self> {
        if !(0.0..=1.0).contains(&epsilon) {
            return Err(EnvError::InvalidParameter(girl_mdp::InvalidParameter::new(
                "expert random-action probability",
                epsilon,
                "must lie in [0, 1]",
            )));
        }
        Ok(Self { epsilon })
    }

    /// The random-action probability `ε`.
    pub fn epsilon(&self) -> f64 {
        self.epsilon
    }

    /// The deterministic part: `2` if `v ≥ 0`, else `0`.
    #[inline]
    pub fn greedy_action(velocity: f64) -> usize {
        if velocity >= 0.0 { 2 } else { 0 }
    }
}

impl ActionSampler for MountainCarExpert {
    fn state_dim(&self) -> usize {
        2
    }

    fn action_dim(&self) -> usize {
        1
    }

    fn sample_action<R: Rng + ?Sized>(&self, state: &[f64], rng: &mut R, action: &mut [f64]) {
        let u: f64 = rng.random();
        let a = if u < self.epsilon {
            rng.random_range(0..N_ACTIONS)
        } else {
            Self::greedy_action(state[1])
        };
        action[0] = a as f64;
    }
}

/// The uniformly random policy on `{0, 1, 2}` (the random reference line, LSPI's sampling
/// policy and relative-entropy IRL's sampling policy): one uniform action index per step.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct UniformRandomPolicy;

impl ActionSampler for UniformRandomPolicy {
    fn state_dim(&self) -> usize {
        2
    }

    fn action_dim(&self) -> usize {
        1
    }

    fn sample_action<R: Rng + ?Sized>(&self, _state: &[f64], rng: &mut R, action: &mut [f64]) {
        action[0] = rng.random_range(0..N_ACTIONS) as f64;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use girl_mdp::rng::stream;

    /// The dynamics written out independently, line by line from docs/method.md §8 (clipping as
    /// `max`/`min`, like `numpy.clip`).
    #[allow(clippy::manual_clamp)]
    fn reference_step(p: f64, v: f64, a: usize) -> (f64, f64, bool) {
        let mut v = v + (a as f64 - 1.0) * 0.001;
        v += (3.0 * p).cos() * -0.0025;
        v = v.max(-0.07).min(0.07);
        let mut p = p + v;
        p = p.max(-1.2).min(0.6);
        if p == -1.2 && v < 0.0 {
            v = 0.0;
        }
        (p, v, p >= 0.5 && v >= 0.0)
    }

    /// The classic-control implementation's grouping: `v += (a − 1)·force + cos(3p)·(−gravity)`.
    fn gym_step(p: f64, v: f64, a: usize) -> (f64, f64, bool) {
        let mut v = v + ((a as f64 - 1.0) * 0.001 + (3.0 * p).cos() * (-0.0025));
        v = v.clamp(-0.07, 0.07);
        let p = (p + v).clamp(-1.2, 0.6);
        if p == -1.2 && v < 0.0 {
            v = 0.0;
        }
        (p, v, p >= 0.5 && v >= 0.0)
    }

    /// Random and expert action sequences from many starts (9 000 steps in total).
    fn sequences() -> Vec<((f64, f64), Vec<usize>)> {
        let mut rng = stream(11, 0);
        let mut out = Vec::new();
        for k in 0..30 {
            let start = StartDistribution::VALLEY.sample(&mut rng);
            let actions: Vec<usize> = if k % 2 == 0 {
                (0..300).map(|_| rng.random_range(0..3)).collect()
            } else {
                // Mostly "push with the motion", replayed open loop.
                (0..300)
                    .map(|i| if (i / 20) % 2 == 0 { 2 } else { 0 })
                    .collect()
            };
            out.push((start, actions));
        }
        out
    }

    #[test]
    fn replay_matches_an_independent_implementation_bit_for_bit() {
        let (mut steps, mut max_gym_diff, mut terminated) = (0usize, 0.0f64, 0usize);
        for (start, actions) in sequences() {
            let (pos, vel, done) = replay(start, &actions).unwrap();
            let (mut p, mut v) = start;
            let (mut gp, mut gv) = start;
            let mut expected_done = None;
            for (k, &a) in actions.iter().enumerate() {
                let (np, nv, d) = reference_step(p, v, a);
                (p, v) = (np, nv);
                assert_eq!(pos[k].to_bits(), p.to_bits(), "position at step {k}");
                assert_eq!(vel[k].to_bits(), v.to_bits(), "velocity at step {k}");
                let (ngp, ngv, _) = gym_step(gp, gv, a);
                (gp, gv) = (ngp, ngv);
                max_gym_diff = max_gym_diff.max((gp - p).abs()).max((gv - v).abs());
                steps += 1;
                if d {
                    expected_done = Some(k);
                    break;
                }
            }
            assert_eq!(done, expected_done);
            assert_eq!(pos.len(), done.map_or(actions.len(), |k| k + 1));
            terminated += usize::from(done.is_some());
        }
        assert!(steps > 1000 && terminated > 0);
        // The standard implementation groups the two velocity increments differently: the
        // trajectories agree to rounding (docs/method.md §8 measured 1.2e-14).
        assert!(max_gym_diff < 1e-9, "{max_gym_diff}");
        eprintln!(
            "replay: {steps} steps bit-identical; max |diff| to the gym grouping {max_gym_diff:.2e}"
        );
    }

    #[test]
    fn environment_step_is_the_replayed_dynamics() {
        let car = MountainCar::paper().with_start(StartDistribution::VALLEY);
        let mut rng = stream(3, 0);
        let mut next = [0.0; 2];
        let mut phi = vec![0.0; 49];
        let mut expected_phi = vec![0.0; 49];
        for (start, actions) in sequences().into_iter().take(4) {
            let (pos, vel, done) = replay(start, &actions).unwrap();
            let mut s = [start.0, start.1];
            for k in 0..pos.len() {
                let out = car.step(&s, &[actions[k] as f64], &mut rng, &mut next, &mut phi);
                car.features().evaluate(&s, &mut expected_phi);
                assert_eq!(
                    phi, expected_phi,
                    "features are those of the pre-step state"
                );
                assert_eq!(next, [pos[k], vel[k]]);
                assert_eq!(out == Transition::Terminal, done == Some(k));
                s = next;
            }
        }
    }

    #[test]
    fn termination_and_clipping_semantics() {
        // Reaches p ≥ 0.5 with v ≥ 0: terminal.
        let (p, v, done) = dynamics(0.49, 0.07, 2);
        assert!(p >= 0.5 && v > 0.0 && done);
        // p ≥ 0.5 but moving left after the step: not terminal.
        let (p, v, done) = dynamics(0.56, -0.01, 0);
        assert!(p >= 0.5 && v < 0.0 && !done, "{p} {v}");
        // Velocity exactly 0 after clipping counts as v ≥ 0: p = 0.6 bound, v clipped to 0.07.
        let (p, v, done) = dynamics(0.59, 0.07, 2);
        assert_eq!((p, v), (0.6, 0.07));
        assert!(done);
        // Left wall: position clipped to −1.2 and a negative velocity zeroed; a positive one kept.
        let (p, v, done) = dynamics(-1.19, -0.05, 0);
        assert_eq!((p, v), (-1.2, 0.0));
        assert!(!done);
        let (p, v, _) = dynamics(-1.2, 0.0, 2);
        assert!(p > -1.2 && v > 0.0);
        // Speed is clipped before the position update.
        let (_, v, _) = dynamics(0.0, -0.0699, 0);
        assert_eq!(v, -0.07);
        // Termination stops replay and ignores later actions.
        let (pos, _, done) = replay((0.49, 0.07), &[2, 0, 0]).unwrap();
        assert_eq!((pos.len(), done), (1, Some(0)));
        assert!(replay((0.0, 0.0), &[1, 3]).is_err());
        assert!(replay((f64::NAN, 0.0), &[1]).is_err());
        assert_eq!(replay((0.0, 0.0), &[]).unwrap(), (vec![], vec![], None));
    }

    #[test]
    fn rbf_features_follow_the_paper_grid() {
        let f = RbfFeatures::paper();
        assert_eq!(f.dim(), 49);
        assert!((RBF_POSITION_WIDTH - 2.0 * (1.8f64 / 4.0).powi(2)).abs() < 1e-15);
        assert!((RBF_VELOCITY_WIDTH - 2.0 * (0.14f64 / 4.0).powi(2)).abs() < 1e-18);
        assert_eq!(f.position_centres()[0], -1.2);
        assert_eq!(f.position_centres()[6], 0.6);
        assert!((f.position_centres()[3] - -0.3).abs() < 1e-15);
        assert!(f.velocity_centres()[3].abs() < 1e-17);
        // Position-major: c = 7·i_p + i_v.
        assert_eq!(f.centre(7 * 6), (0.6, -0.07));
        assert_eq!(f.centre(6), (-1.2, 0.07));
        let mut out = vec![0.0; 49];
        let (cp, cv) = f.centre(17);
        f.evaluate(&[cp, cv], &mut out);
        assert_eq!(out[17], 1.0);
        let (p, v) = (-0.5, 0.01);
        f.evaluate(&[p, v], &mut out);
        for (c, &o) in out.iter().enumerate() {
            let (cp, cv) = f.centre(c);
            let e = (-(p - cp).powi(2) / 0.405 - (v - cv).powi(2) / 0.00245).exp();
            assert!((o - e).abs() <= 1e-15 * e.max(1e-300), "feature {c}");
            assert!(o > 0.0 && o <= 1.0);
        }
        let g = RbfFeatures::paper().with_constant();
        let mut out2 = vec![0.0; 50];
        g.evaluate(&[p, v], &mut out2);
        assert_eq!(&out2[..49], &out[..]);
        assert_eq!(out2[49], 1.0);
        let mut part = vec![0.0; 5];
        g.evaluate_range(&[p, v], 45, &mut part);
        assert_eq!(&part[..], &out2[45..50]);
        assert!(RbfFeatures::new(vec![], vec![0.0], 1.0, 1.0).is_err());
        assert!(RbfFeatures::new(vec![0.0], vec![0.0], 0.0, 1.0).is_err());
    }

    #[test]
    fn expert_episodes_last_about_46_5_steps() {
        let car = MountainCar::paper();
        let n = 2000;
        let d = car
            .rollouts(
                &MountainCarExpert::paper(),
                n,
                MAX_EPISODE_STEPS,
                &mut stream(5, 0),
            )
            .unwrap();
        let lens: Vec<f64> = d.dataset.episodes().map(|e| e.len() as f64).collect();
        let mean = lens.iter().sum::<f64>() / n as f64;
        let sd = (lens.iter().map(|l| (l - mean).powi(2)).sum::<f64>() / (n - 1) as f64).sqrt();
        let se = sd / (n as f64).sqrt();
        // docs/method.md §8 measured ≈ 46.5 steps; allow four standard errors plus the rounding of
        // the quoted value.
        let tol = 4.0 * se + 0.05;
        eprintln!("expert episodes: mean {mean:.2} steps, sd {sd:.2}, se {se:.3}, tol {tol:.3}");
        assert!((mean - 46.5).abs() <= tol, "mean {mean}, tol {tol}");
        assert!(d.dataset.terminal().iter().all(|&t| t));
        // Actions are the rule's except for about ε·2/3 of the steps.
        let deviations = (0..d.dataset.total_steps())
            .filter(|&k| {
                let v = d.dataset.states()[2 * k + 1];
                d.dataset.actions()[k] != MountainCarExpert::greedy_action(v) as f64
            })
            .count() as f64
            / d.dataset.total_steps() as f64;
        assert!((deviations - 0.1 * 2.0 / 3.0).abs() < 0.01, "{deviations}");
    }

    #[test]
    fn expert_demonstrations_respect_the_budget_and_are_prefixes() {
        let car = MountainCar::paper();
        let expert = MountainCarExpert::paper();
        let big = car
            .expert_demonstrations(&expert, 3000, MAX_EPISODE_STEPS, &mut stream(9, 0))
            .unwrap();
        assert_eq!(big.n_transitions(), 3000);
        let eps = big.dataset.n_episodes();
        assert!((50..=80).contains(&eps), "{eps} episodes");
        for n in [10, 30, 100, 300, 1000] {
            let small = car
                .expert_demonstrations(&expert, n, MAX_EPISODE_STEPS, &mut stream(9, 0))
                .unwrap();
            assert_eq!(small.n_transitions(), n);
            assert_eq!(small, big.first_transitions(n).unwrap(), "budget {n}");
            let last = small.dataset.n_episodes() - 1;
            // Every episode but the last is complete and terminal.
            assert!(small.dataset.terminal()[..last].iter().all(|&t| t));
            if n <= 30 {
                assert_eq!(small.dataset.n_episodes(), 1);
                assert!(!small.dataset.terminal()[0]);
            }
        }
        // Next states are the dynamics applied to each transition.
        for k in 0..big.n_transitions() {
            let s = &big.dataset.states()[2 * k..2 * k + 2];
            let a = big.dataset.actions()[k] as usize;
            let (p, v, _) = dynamics(s[0], s[1], a);
            assert_eq!(big.next_state(k), [p, v], "transition {k}");
        }
        assert!(big.first_transitions(0).is_err());
        assert!(big.first_transitions(3001).is_err());
        assert!(
            car.expert_demonstrations(&expert, 0, 300, &mut stream(9, 0))
                .is_err()
        );
    }

    #[test]
    fn start_distributions_and_policies() {
        let mut rng = stream(1, 2);
        for _ in 0..1000 {
            let (p, v) = StartDistribution::DEMONSTRATION.sample(&mut rng);
            assert!((-1.2..=-0.9).contains(&p) && (-0.07..=0.0).contains(&v));
        }
        let fixed = StartDistribution::new((-0.5, -0.5), (0.0, 0.0)).unwrap();
        assert_eq!(fixed.sample(&mut rng), (-0.5, 0.0));
        assert!(StartDistribution::new((-1.3, 0.0), (0.0, 0.0)).is_err());
        assert!(StartDistribution::new((0.0, -0.1), (0.0, 0.0)).is_err());
        assert!(MountainCarExpert::new(1.5).is_err());
        // With ε = 0 the expert is the deterministic rule.
        let e0 = MountainCarExpert::new(0.0).unwrap();
        let mut a = [0.0];
        e0.sample_action(&[0.0, -0.01], &mut rng, &mut a);
        assert_eq!(a, [0.0]);
        e0.sample_action(&[0.0, 0.0], &mut rng, &mut a);
        assert_eq!(a, [2.0]);
        // The random policy rarely reaches the goal within 300 steps from the demonstration starts.
        let car = MountainCar::paper();
        let sim = car.simulate(&UniformRandomPolicy, 50, 4).unwrap();
        assert_eq!(sim.n_episodes(), 50);
        assert_eq!(sim, car.simulate(&UniformRandomPolicy, 50, 4).unwrap());
        assert_eq!(sim.feature_dim(), 49);
        // The generic rollout of girl-mdp agrees with the car's own.
        let via_mdp =
            girl_mdp::rollout(&car, &MountainCarExpert::paper(), 5, 300, &mut stream(8, 0))
                .unwrap();
        let own = car
            .rollouts(&MountainCarExpert::paper(), 5, 300, &mut stream(8, 0))
            .unwrap();
        assert_eq!(via_mdp, own.dataset);
    }
}
