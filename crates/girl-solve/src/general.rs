//! GIRL with a general parametric reward `R(s, a; ω)`: the paper-faithful, derivative-free mode
//! of docs/method.md §5 (used for Table 1) and the general path for rewards non-linear in `ω`.
//!
//! One evaluation = the chosen policy-gradient estimator applied to the scalar reward `R(·; ω)`
//! on every step of every trajectory, giving `ĝ(ω)` and `C(ω) = ½‖ĝ(ω)‖²` (paper eq. (1),
//! `x = y = 2`). The estimator is used as its linear form in the rewards
//! ([`girl_gradient::RewardLinearForm`]: the parts that do not depend on `ω` — scores,
//! baseline denominators, eNAC's normal matrix — once per solve) and each evaluation is done in
//! double-double arithmetic, so that the rounding of `C` does not limit the search
//! (docs/method.md §5.3).
//! The default optimizer is the paper's: COBYLA ([`Optimizer::Cobyla`], NLopt's algorithm
//! through the `cobyla` crate) with the domain as constraints. On the simplex `Σω = 1` is met by
//! parametrization, `ω_q = 1 − Σ_{i<q} ω_i`, and `ω ≥ 0` by the bounds `ω_i ∈ [0, 1]` (`i < q`)
//! and the linear inequality `1 − Σ_{i<q} ω_i ≥ 0` ([`SimplexConstraints`]). Started at the
//! centre of the domain with trust radius 0.1; one run stops by NLopt's relative step rule
//! (`xtol_rel = 1e-10`: the trust radius has shrunk to `1e-10·0.1`) or at a window of
//! evaluations, and is restarted from its end point with a fresh trust radius until a restart no
//! longer lowers the best objective ([`GeneralGirl::restart`]: converged, or
//! [`SearchTermination::Stalled`]), within 20 000 evaluations per start; NLopt's `ftol_rel` is
//! available and off by default (see [`COBYLA_FTOL_REL`]). Each start reports the Frank–Wolfe
//! gap at its end point ([`StartReport::first_order_gap`]), a first-order optimality
//! certificate computed after the search.
//!
//! [`Optimizer::NelderMead`] is the earlier search: Nelder–Mead on `z ∈ R^q` with
//! `ω = map(z)` (the exact Euclidean projection onto the simplex for the simplex domain), initial
//! steps 0.1, stopped when the spread of `C` over the Nelder–Mead simplex is
//! `≤ 1e-12·max(1, C_best)` or at the cap. Two safeguards, on by default and documented on
//! [`GeneralGirl::restart`] and [`GeneralGirl::outside_penalty`], keep it from collapsing in the
//! flat regions of `C(Π_Δ(z))`; switching both off gives the literal Nelder–Mead search.
//!
//! Convexity: for rewards affine in `ω` the objective is convex (one start suffices). The
//! paper's Lemma 1 extends this to rewards convex in `ω`, which is false (docs/method.md §5), so for
//! non-linear rewards the search is local: by default 8 starts (the centre plus 7 draws from a
//! fixed-seed ChaCha8 stream), best objective returned.

use faer::Mat;
use girl_gradient::{DoubleDouble, Estimator, RewardLinearForm, StepRewards, Workspace};
use girl_mdp::{Dataset, Episode};
use girl_policy::DifferentiablePolicy;
use rand::RngExt;

use crate::cobyla_search::{CobylaProblem, LinearInequality};
use crate::simplex::project_onto_simplex;
use crate::{Result, SolveError};

/// A reward `R(s, a; ω)` with parameters `ω ∈ R^q`, evaluated on the steps of a dataset's
/// episodes (docs/method.md §1: on the pre-step state; the episode gives access to states, actions and
/// the stored reward features).
///
/// Implementations are called once per step per objective evaluation and must not allocate;
/// `Sync`, because the estimators evaluate different episodes on several threads at once.
pub trait ParametricReward: Sync {
    /// Number of parameters `q`.
    fn n_params(&self) -> usize;

    /// `R(s_t, a_t; ω)` for step `t` of `episode`.
    fn value(&self, episode: &Episode<'_>, t: usize, omega: &[f64]) -> f64;

    /// `R(s_t, a_t; ω)` as a double-double `hi + lo`, for the search's compensated objective
    /// (docs/method.md §5.3). Default: [`value`](Self::value) with `lo = 0`.
    fn value_compensated(&self, episode: &Episode<'_>, t: usize, omega: &[f64]) -> DoubleDouble {
        DoubleDouble::from_f64(self.value(episode, t, omega))
    }

    /// `∂R(s_t, a_t; ω)/∂ω` into `out` (length `q`).
    fn gradient(&self, episode: &Episode<'_>, t: usize, omega: &[f64], out: &mut [f64]);

    /// Whether `R` is affine in `ω` (then `C` is convex and one start suffices). Default false.
    fn is_affine(&self) -> bool {
        false
    }

    /// Checks once per solve that the reward can be evaluated on `data`. Default: accept.
    fn check_dataset(&self, data: &Dataset) -> Result<()> {
        let _ = data;
        Ok(())
    }
}

/// The linear reward `R(s, a; ω) = ωᵀφ(s, a)` over the dataset's stored reward features
/// (docs/method.md §1). With it, `ĝ(ω) = Dω` exactly (the estimators are linear in the reward), so the
/// paper-faithful search and [`Girl`](crate::Girl) minimize the same objective.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LinearReward {
    q: usize,
}

impl LinearReward {
    /// Linear reward over `q` features.
    pub fn new(q: usize) -> Self {
        Self { q }
    }

    /// Linear reward over all features of `data`.
    pub fn of(data: &Dataset) -> Self {
        Self {
            q: data.feature_dim(),
        }
    }
}

impl ParametricReward for LinearReward {
    fn n_params(&self) -> usize {
        self.q
    }

    #[inline]
    fn value(&self, episode: &Episode<'_>, t: usize, omega: &[f64]) -> f64 {
        episode
            .features(t)
            .iter()
            .zip(omega)
            .map(|(f, w)| f * w)
            .sum()
    }

    /// `ωᵀφ` with every product and sum error-free (one rounding into `hi + lo`).
    #[inline]
    fn value_compensated(&self, episode: &Episode<'_>, t: usize, omega: &[f64]) -> DoubleDouble {
        DoubleDouble::dot(episode.features(t), omega)
    }

    #[inline]
    fn gradient(&self, episode: &Episode<'_>, t: usize, _omega: &[f64], out: &mut [f64]) {
        out.copy_from_slice(episode.features(t));
    }

    fn is_affine(&self) -> bool {
        true
    }

    fn check_dataset(&self, data: &Dataset) -> Result<()> {
        if data.feature_dim() != self.q {
            return Err(SolveError::FeatureCountMismatch {
                what: "dataset (LinearReward)",
                expected: self.q,
                found: data.feature_dim(),
            });
        }
        Ok(())
    }
}

/// The scalar reward `R(·; ω)` as a one-dimensional [`StepRewards`] source.
struct ScalarReward<'a, R: ?Sized> {
    reward: &'a R,
    omega: &'a [f64],
}

impl<R: ParametricReward + ?Sized> StepRewards for ScalarReward<'_, R> {
    fn dim(&self) -> usize {
        1
    }

    #[inline]
    fn rewards(&self, episode: &Episode<'_>, t: usize, out: &mut [f64]) {
        out[0] = self.reward.value(episode, t, self.omega);
    }
}

/// `∂R(·; ω)/∂ω` as a `q`-dimensional [`StepRewards`] source.
struct RewardGradient<'a, R: ?Sized> {
    reward: &'a R,
    omega: &'a [f64],
}

impl<R: ParametricReward + ?Sized> StepRewards for RewardGradient<'_, R> {
    fn dim(&self) -> usize {
        self.reward.n_params()
    }

    #[inline]
    fn rewards(&self, episode: &Episode<'_>, t: usize, out: &mut [f64]) {
        self.reward.gradient(episode, t, self.omega, out);
    }
}

/// The set `ω` ranges over, and how Nelder–Mead's `z ∈ R^q` maps onto it.
#[derive(Debug, Clone, PartialEq, Default)]
pub enum Domain {
    /// `ω = Π_Δ(z)`, the exact Euclidean projection onto the simplex; centre `1/q`.
    #[default]
    Simplex,
    /// `ω = clip(z, lower, upper)` componentwise; centre `(lower + upper)/2`.
    Box {
        /// Lower bounds (length `q`).
        lower: Vec<f64>,
        /// Upper bounds (length `q`, `≥ lower`).
        upper: Vec<f64>,
    },
    /// `ω = z`; the start is `1/q` (there is no centre). For linear rewards the minimizer is
    /// the trivial `ω = 0`: use this domain for rewards whose parametrization removes the scale.
    Unconstrained,
}

impl Domain {
    fn map(&self, z: &[f64]) -> Vec<f64> {
        match self {
            Domain::Simplex => project_onto_simplex(z),
            Domain::Box { lower, upper } => z
                .iter()
                .zip(lower.iter().zip(upper))
                .map(|(v, (l, u))| v.clamp(*l, *u))
                .collect(),
            Domain::Unconstrained => z.to_vec(),
        }
    }

    /// The COBYLA form of the domain: bounds, and for the simplex `Σω = 1` as the two linear
    /// inequalities `Σω − 1 ≥ 0` and `1 − Σω ≥ 0` (as NLopt's COBYLA does with an equality).
    fn cobyla_problem<'a>(
        &self,
        x0: &'a [f64],
        rho_begin: f64,
        xtol_rel: f64,
        ftol_rel: f64,
        max_evaluations: usize,
    ) -> CobylaProblem<'a> {
        let q = x0.len();
        let (bounds, constraints) = match self {
            Domain::Simplex => (
                vec![(0.0, 1.0); q],
                vec![
                    LinearInequality {
                        a: vec![1.0; q],
                        b: -1.0,
                    },
                    LinearInequality {
                        a: vec![-1.0; q],
                        b: 1.0,
                    },
                ],
            ),
            Domain::Box { lower, upper } => (
                lower.iter().copied().zip(upper.iter().copied()).collect(),
                vec![],
            ),
            Domain::Unconstrained => (vec![(f64::NEG_INFINITY, f64::INFINITY); q], vec![]),
        };
        CobylaProblem {
            x0,
            bounds,
            constraints,
            rho_begin,
            xtol_rel,
            ftol_rel,
            max_evaluations,
        }
    }

    fn centre(&self, q: usize) -> Vec<f64> {
        match self {
            Domain::Simplex | Domain::Unconstrained => vec![1.0 / q as f64; q],
            Domain::Box { lower, upper } => lower
                .iter()
                .zip(upper)
                .map(|(l, u)| 0.5 * (l + u))
                .collect(),
        }
    }

    /// A random start: Dirichlet(1) on the simplex, uniform in the box, `1/q + U[−1, 1]^q`
    /// unconstrained.
    fn draw(&self, q: usize, rng: &mut girl_mdp::rng::ChaCha8Rng) -> Vec<f64> {
        match self {
            Domain::Simplex => {
                let e: Vec<f64> = (0..q).map(|_| -(1.0 - rng.random::<f64>()).ln()).collect();
                let s: f64 = e.iter().sum();
                e.iter().map(|v| v / s).collect()
            }
            Domain::Box { lower, upper } => lower
                .iter()
                .zip(upper)
                .map(|(l, u)| l + (u - l) * rng.random::<f64>())
                .collect(),
            Domain::Unconstrained => (0..q)
                .map(|_| 1.0 / q as f64 + 2.0 * rng.random::<f64>() - 1.0)
                .collect(),
        }
    }

    fn check(&self, q: usize) -> Result<()> {
        if let Domain::Box { lower, upper } = self {
            if lower.len() != q || upper.len() != q {
                return Err(SolveError::FeatureCountMismatch {
                    what: "box bounds",
                    expected: q,
                    found: lower.len().min(upper.len()),
                });
            }
            if lower
                .iter()
                .zip(upper)
                .any(|(l, u)| !(l.is_finite() && u.is_finite() && l <= u))
            {
                return Err(SolveError::InvalidParameter(
                    girl_mdp::InvalidParameter::without_value(
                        "box bounds",
                        "bounds must be finite with lower <= upper",
                    ),
                ));
            }
        }
        Ok(())
    }
}

/// Why one search stopped.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[non_exhaustive]
pub enum SearchTermination {
    /// Nelder–Mead: the spread of `C` over the simplex fell to `≤ spread_tol·max(1, C_best)`.
    Converged,
    /// The evaluation cap was reached.
    EvaluationCap,
    /// COBYLA: the trust radius shrank to `ρ_end = xtol_rel·ρ_beg` (NLopt's `XTOL_REACHED`).
    StepTolerance,
    /// COBYLA: between two consecutive trust radii the best objective changed by less than
    /// `ftol_rel` relative (NLopt's `FTOL_REACHED`).
    ObjectiveTolerance,
    /// COBYLA: rounding errors stopped progress before a tolerance was met (NLopt's
    /// `ROUNDOFF_LIMITED`); the point is the best found, flagged as not converged.
    RoundoffLimited,
    /// COBYLA with restarts ([`GeneralGirl::stall_window`]): a whole window of evaluations,
    /// restarted from the best point with a fresh trust radius, brought no decrease of the best
    /// objective beyond [`GeneralGirl::stall_ftol`]. Fires where COBYLA cycles without
    /// shrinking its trust radius, e.g. at a vertex optimum `ω = e_j`.
    Stalled,
}

impl SearchTermination {
    /// Whether a stopping rule fired (not the cap, not rounding).
    pub fn converged(self) -> bool {
        matches!(
            self,
            SearchTermination::Converged
                | SearchTermination::StepTolerance
                | SearchTermination::ObjectiveTolerance
                | SearchTermination::Stalled
        )
    }
}

/// How COBYLA meets `Σω = 1` on the simplex domain.
///
/// Measured on Table 1's 5-D data (2 datasets × 3 sizes × 5 estimators, no cap): both forms
/// reach the QP's optimum within 3.4e-7 (L∞), the eliminated one in at most 2141 evaluations
/// (median 231), the two inequalities in at most 4560 (median 313); with the paper's 500 cap the
/// inequality form stopped short in 6 of 30 runs (gaps up to 1.7e-2), the eliminated one in 1.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[non_exhaustive]
pub enum SimplexConstraints {
    /// `ω_q = 1 − Σ_{i<q} ω_i` eliminated: COBYLA works on `ω_1..ω_{q−1} ∈ [0, 1]` with the one
    /// inequality `1 − Σ_{i<q} ω_i ≥ 0` (`ω_q ≥ 0`). Every evaluated point sums to 1 exactly.
    #[default]
    Eliminated,
    /// `ω ∈ [0, 1]^q` and the equality as the two inequalities `Σω − 1 ≥ 0`, `1 − Σω ≥ 0`
    /// (what NLopt's COBYLA does with an equality constraint); points off the simplex are
    /// evaluated during the search.
    Inequalities,
}

/// The derivative-free optimizer of the paper-faithful search.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(rename_all = "snake_case"))]
#[non_exhaustive]
pub enum Optimizer {
    /// COBYLA (Powell 1994) on `ω` with the domain as constraints, NLopt's stopping rules: the
    /// paper's optimizer (docs/method.md §5.3).
    #[default]
    Cobyla,
    /// Nelder–Mead on `z` with `ω = map(z)`, the spread test, and the safeguards of
    /// [`GeneralGirl::restart`] and [`GeneralGirl::outside_penalty`].
    NelderMead,
}

/// One start of the search.
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize))]
pub struct StartReport {
    /// The start `z₀`.
    pub start: Vec<f64>,
    /// The best `ω = map(z)` found from it.
    pub weights: Vec<f64>,
    /// `C` at `weights`.
    pub objective: f64,
    /// Objective evaluations used by this start.
    pub evaluations: usize,
    /// Evaluations of this start until its lowest objective value was first reached (COBYLA;
    /// for Nelder–Mead the same as `evaluations`): the cost of the answer, `evaluations` minus
    /// this being the cost of confirming it.
    pub evaluations_to_best: usize,
    /// Restarts from the best point (see [`GeneralGirl::restart`]).
    pub restarts: usize,
    /// Why it stopped.
    pub termination: SearchTermination,
    /// The first-order optimality certificate at `weights` (simplex and box domains; `None`
    /// unconstrained): the Frank–Wolfe duality gap `max_{v ∈ domain} ∇C(ω)ᵀ(ω − v)`, which is
    /// `≥ 0`, is 0 exactly at a stationary point, and for a reward affine in `ω` (convex `C`)
    /// bounds the suboptimality, `C(ω) − min C ≤ gap`. On the simplex
    /// `gap = ∇Cᵀω − min_j ∂C/∂ω_j`. Computed after the search from `∇C = ĝᵀ ∂ĝ/∂ω`
    /// ([`GeneralGirl::objective_gradient`]); the search itself never uses it.
    pub first_order_gap: Option<f64>,
}

/// Diagnostics of a paper-faithful GIRL solve.
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize))]
pub struct GeneralGirlDiagnostics {
    /// The optimizer used.
    pub optimizer: Optimizer,
    /// Total objective evaluations (passes over the data) over all starts.
    pub evaluations: usize,
    /// Evaluations until the returned objective value was first reached: those of the starts
    /// before the best one plus the best start's [`StartReport::evaluations_to_best`].
    pub evaluations_to_best: usize,
    /// The best start's [`StartReport::first_order_gap`].
    pub first_order_gap: Option<f64>,
    /// Whether the best start stopped at the evaluation cap.
    pub cap_hit: bool,
    /// Why the best start stopped.
    pub termination: SearchTermination,
    /// Every start, in order (the centre first).
    pub starts: Vec<StartReport>,
}

/// Output of [`GeneralGirl::solve`].
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize))]
pub struct GeneralGirlResult {
    /// The best `ω` (in the domain).
    pub weights: Vec<f64>,
    /// `C(ω) = ½‖ĝ(ω)‖²`.
    pub objective: f64,
    /// `ĝ(ω)`, the estimated policy gradient at the returned weights (length `d`).
    pub gradient: Vec<f64>,
    /// Evaluations, termination, per-start reports.
    pub diagnostics: GeneralGirlDiagnostics,
}

/// Default seed of the multi-start draws (stream 1 of `girl_mdp::rng::stream(0x5A4D1F, ·)`,
/// independent of any data seed; the sparsest-member search uses stream 0 of the same seed).
pub const MULTI_START_SEED: u64 = 0x5A4D1F;

/// Default evaluation cap per start. The paper capped NLopt at 500; COBYLA, whose linear models
/// converge slowly on an ill-conditioned quadratic, needed up to 2141 evaluations on Table 1's
/// data in the tests (see [`SimplexConstraints`]) and more than 5000 on one quick-grid run, so
/// the default lets it converge and the evaluations used are reported.
pub const DEFAULT_MAX_EVALUATIONS: usize = 20_000;

/// Default `xtol_rel` of the COBYLA search: `ρ_end = 1e-10·ρ_beg` (the original code's NLopt
/// setting).
pub const COBYLA_XTOL_REL: f64 = 1e-10;

/// Default `ftol_rel` of the COBYLA search: 0, off. NLopt tests it when the trust radius is
/// halved, and it fires when COBYLA stagnates: on Table 1's data `ftol_rel = 1e-14` (the
/// original code's setting) stopped runs after 40–60 evaluations with weights 2.8e-3–6.2e-3 from
/// the optimum.
pub const COBYLA_FTOL_REL: f64 = 0.0;

/// GIRL with a general reward, paper-faithful mode (docs/method.md §5.3): a derivative-free search
/// (COBYLA by default) on `C(ω) = ½‖ĝ(ω)‖²`, one pass over all steps per evaluation.
#[derive(Debug, Clone, PartialEq)]
pub struct GeneralGirl {
    estimator: Estimator,
    gamma: f64,
    domain: Domain,
    optimizer: Optimizer,
    simplex_constraints: SimplexConstraints,
    xtol_rel: f64,
    ftol_rel: f64,
    max_evaluations: usize,
    spread_tol: f64,
    initial_step: f64,
    starts: Option<usize>,
    seed: u64,
    restart: bool,
    stall_window: Option<usize>,
    stall_ftol: f64,
    outside_penalty: bool,
}

/// Default relative decrease of the best objective that counts as progress for the COBYLA
/// restart and stall rules ([`GeneralGirl::stall_ftol`]).
pub const COBYLA_STALL_FTOL: f64 = 1e-13;

impl GeneralGirl {
    /// Defaults of docs/method.md §5.3: simplex domain, COBYLA with `ω_q` eliminated,
    /// `xtol_rel = 1e-10`, `ftol_rel` off and initial trust radius 0.1, 20 000 evaluations per
    /// start, 1 start for affine rewards and 8 otherwise (Nelder–Mead, if chosen: spread tolerance `1e-12`,
    /// initial steps 0.1).
    pub fn new(estimator: Estimator, gamma: f64) -> Self {
        Self {
            estimator,
            gamma,
            domain: Domain::Simplex,
            optimizer: Optimizer::Cobyla,
            simplex_constraints: SimplexConstraints::Eliminated,
            xtol_rel: COBYLA_XTOL_REL,
            ftol_rel: COBYLA_FTOL_REL,
            max_evaluations: DEFAULT_MAX_EVALUATIONS,
            spread_tol: 1e-12,
            initial_step: 0.1,
            starts: None,
            seed: MULTI_START_SEED,
            restart: true,
            stall_window: None,
            stall_ftol: COBYLA_STALL_FTOL,
            outside_penalty: true,
        }
    }

    /// The domain of `ω`.
    pub fn domain(mut self, domain: Domain) -> Self {
        self.domain = domain;
        self
    }

    /// The optimizer. Default [`Optimizer::Cobyla`].
    pub fn optimizer(mut self, optimizer: Optimizer) -> Self {
        self.optimizer = optimizer;
        self
    }

    /// How COBYLA meets `Σω = 1` on the simplex. Default [`SimplexConstraints::Inequalities`].
    pub fn simplex_constraints(mut self, how: SimplexConstraints) -> Self {
        self.simplex_constraints = how;
        self
    }

    /// COBYLA's relative step tolerance: the search stops when the trust radius has shrunk to
    /// `xtol_rel·ρ_beg` (NLopt's rule). Default [`COBYLA_XTOL_REL`]; 0 disables it.
    pub fn xtol_rel(mut self, tol: f64) -> Self {
        self.xtol_rel = tol;
        self
    }

    /// COBYLA's relative objective tolerance: the search stops when the best `C` of two
    /// consecutive trust radii differ by less than `ftol_rel·|C|` (NLopt's rule). Default
    /// [`COBYLA_FTOL_REL`]; 0 disables it.
    pub fn ftol_rel(mut self, tol: f64) -> Self {
        self.ftol_rel = tol;
        self
    }

    /// Evaluation cap per start. Default [`DEFAULT_MAX_EVALUATIONS`].
    pub fn max_evaluations(mut self, n: usize) -> Self {
        self.max_evaluations = n;
        self
    }

    /// Relative spread tolerance of the Nelder–Mead stopping rule. Default `1e-12`.
    pub fn spread_tol(mut self, tol: f64) -> Self {
        self.spread_tol = tol;
        self
    }

    /// Initial step along each coordinate: COBYLA's initial trust radius `ρ_beg`, or
    /// Nelder–Mead's initial simplex edge. Default 0.1.
    pub fn initial_step(mut self, step: f64) -> Self {
        self.initial_step = step;
        self
    }

    /// Number of starts (the centre plus `n − 1` draws). Default: 1 if the reward is affine,
    /// else 8.
    pub fn starts(mut self, n: usize) -> Self {
        self.starts = Some(n);
        self
    }

    /// Restart rule (default on), for both optimizers.
    ///
    /// COBYLA: each run is limited to [`stall_window`](Self::stall_window) evaluations; when a
    /// run ends (its step tolerance, or the window), COBYLA is restarted from its end point with
    /// a fresh trust radius `ρ_beg`, the standard remedy for a trust region that has stopped
    /// shrinking (cycling) or has shrunk before the model was accurate (stalling). The search
    /// has converged ([`SearchTermination::StepTolerance`]) when a run that stopped on its step
    /// tolerance is followed by a restart that lowers the best `C` by no more than
    /// [`stall_ftol`](Self::stall_ftol) (relative); it has stalled
    /// ([`SearchTermination::Stalled`]) when a whole window brings no such decrease. Every run
    /// counts against the same evaluation cap. Off: one COBYLA run up to the cap.
    ///
    /// Nelder–Mead: when the spread test of docs/method.md §5 fires, Nelder–Mead is
    /// restarted from the mapped best point `map(z_best)` (for the simplex: the projected
    /// weights) with fresh initial steps; the search has converged only when a restart brings
    /// no decrease of `C_best` beyond the spread tolerance. Evaluations count against the same
    /// cap.
    ///
    /// Why: with `ω = Π_Δ(z)` the objective is flat in `z` wherever a coordinate is clipped to
    /// 0, so the Nelder–Mead simplex can collapse onto a face of the weight simplex (e.g.
    /// `ω_1 = 0` when `ω_E,1 = 0.0188`, the Table 1 weights) and pass the spread test at a
    /// non-stationary point. Measured on 5-D LQR data (5 estimators × 10/100/1000 episodes of
    /// one dataset): the literal search "converged" in 6 of 15 runs at 1.2–64× the fast-mode
    /// optimum, so the §5 claim "converged ⇒ agrees with the fast mode to 1e-6" failed;
    /// restarts alone left 1 of 15 (27×); with [`outside_penalty`](Self::outside_penalty) as
    /// well, 0 of 15 (all within 2e-8 relative of the optimum, all at the 500 cap). Both
    /// switches off give the literal §5 search.
    pub fn restart(mut self, on: bool) -> Self {
        self.restart = on;
        self
    }

    /// COBYLA only: evaluations per run of the restart rule (see [`restart`](Self::restart)).
    /// Default `200·(n + 1)`, `n` the number of variables COBYLA works on (`q − 1` on the
    /// simplex with `ω_q` eliminated): a window within which a converging run is expected to
    /// finish (Table 1's 5-D runs: see docs/method.md §10, D7).
    pub fn stall_window(mut self, n: usize) -> Self {
        self.stall_window = Some(n);
        self
    }

    /// COBYLA only: the relative decrease `f_best − f_new > stall_ftol·|f_best|` that counts as
    /// progress for the restart and stall rules. Default [`COBYLA_STALL_FTOL`].
    pub fn stall_ftol(mut self, tol: f64) -> Self {
        self.stall_ftol = tol;
        self
    }

    /// Nelder–Mead only. Outside penalty (default on; simplex and box domains). Nelder–Mead
    /// minimizes
    /// `C(map(z)) + ρ·‖z − map(z)‖²` with `ρ = max(1, |C(z₀)|)` fixed at the start's first
    /// evaluation; the reported objective is always `C(map(z))`. The penalty is 0 on the
    /// domain, so the minimizer is unchanged (`z* = ω*`), but it removes the flat regions of
    /// `C(Π_Δ(z))` (along `1`, and wherever a coordinate is clipped) in which the
    /// Nelder–Mead simplex otherwise collapses onto a face of the domain (see
    /// [`restart`](Self::restart) for the measurement).
    pub fn outside_penalty(mut self, on: bool) -> Self {
        self.outside_penalty = on;
        self
    }

    /// Seed of the multi-start draws. Default [`MULTI_START_SEED`].
    pub fn seed(mut self, seed: u64) -> Self {
        self.seed = seed;
        self
    }

    fn check(&self, q: usize) -> Result<()> {
        girl_mdp::Discount::new(self.gamma)?;
        if q == 0 {
            return Err(SolveError::InvalidParameter(
                girl_mdp::InvalidParameter::without_value("reward", "the reward has no parameters"),
            ));
        }
        if self.max_evaluations < q + 1 {
            return Err(SolveError::InvalidParameter(
                girl_mdp::InvalidParameter::without_value(
                    "max_evaluations",
                    format!("must be at least q + 1 = {}", q + 1),
                ),
            ));
        }
        if !(self.spread_tol.is_finite() && self.spread_tol >= 0.0) {
            return Err(SolveError::InvalidParameter(
                girl_mdp::InvalidParameter::without_value(
                    "spread_tol",
                    format!("must be finite and >= 0, got {}", self.spread_tol),
                ),
            ));
        }
        if let Some(w) = self.stall_window
            && w < q + 2
        {
            return Err(SolveError::InvalidParameter(
                girl_mdp::InvalidParameter::without_value(
                    "stall_window",
                    format!("must be at least q + 2 = {}", q + 2),
                ),
            ));
        }
        for (name, tol) in [
            ("xtol_rel", self.xtol_rel),
            ("ftol_rel", self.ftol_rel),
            ("stall_ftol", self.stall_ftol),
        ] {
            if !(tol.is_finite() && tol >= 0.0) {
                return Err(SolveError::InvalidParameter(
                    girl_mdp::InvalidParameter::new(name, tol, "must be finite and >= 0"),
                ));
            }
        }
        if !(self.initial_step.is_finite() && self.initial_step > 0.0) {
            return Err(SolveError::InvalidParameter(
                girl_mdp::InvalidParameter::without_value(
                    "initial_step",
                    format!("must be finite and > 0, got {}", self.initial_step),
                ),
            ));
        }
        if self.starts == Some(0) {
            return Err(SolveError::InvalidParameter(
                girl_mdp::InvalidParameter::without_value("starts", "must be at least 1"),
            ));
        }
        self.domain.check(q)
    }

    /// `C(ω) = ½‖ĝ(ω)‖²` and `ĝ(ω)`: the estimator applied to the scalar reward `R(·; ω)` on
    /// every step, in double-double arithmetic ([`RewardLinearForm`]; docs/method.md §5.3).
    pub fn objective<P, R>(
        &self,
        data: &Dataset,
        policy: &P,
        reward: &R,
        omega: &[f64],
    ) -> Result<(f64, Vec<f64>)>
    where
        P: DifferentiablePolicy + ?Sized,
        R: ParametricReward + ?Sized,
    {
        let mut eval = self.evaluator(data, policy, reward)?;
        Ok(eval.evaluate(data, reward, omega))
    }

    /// `∇_ω C = ĝ(ω)ᵀ ∂ĝ/∂ω`, with `∂ĝ/∂ω` (`d × q`) the estimator applied to the reward
    /// gradient `∂R/∂ω` (the estimators are linear in the reward). Counts as `1 + q` evaluations
    /// in the sense of docs/method.md §5. Returns `(C, ∇_ω C)`.
    pub fn objective_gradient<P, R>(
        &self,
        data: &Dataset,
        policy: &P,
        reward: &R,
        omega: &[f64],
    ) -> Result<(f64, Vec<f64>)>
    where
        P: DifferentiablePolicy + ?Sized,
        R: ParametricReward + ?Sized,
    {
        let (c, g) = self.objective(data, policy, reward, omega)?;
        let dg = girl_gradient::jacobian_with_rewards(
            self.estimator,
            data,
            policy,
            self.gamma,
            &RewardGradient { reward, omega },
        )?;
        let grad = (0..dg.ncols())
            .map(|j| (0..dg.nrows()).map(|i| g[i] * dg[(i, j)]).sum())
            .collect();
        Ok((c, grad))
    }

    /// The objective's linear form `κ` of this estimator on `data` (computed once per solve).
    /// A score that is not finite is reported where it occurs, by the estimator's own pass.
    fn evaluator<P, R>(&self, data: &Dataset, policy: &P, reward: &R) -> Result<Evaluator>
    where
        P: DifferentiablePolicy + ?Sized,
        R: ParametricReward + ?Sized,
    {
        match RewardLinearForm::new(self.estimator, data, policy, self.gamma) {
            Ok(form) => Ok(Evaluator {
                gradient: vec![DoubleDouble::ZERO; form.n_params()],
                form,
            }),
            Err(e) => {
                // Locate the step through the pass (its error names it).
                let centre = self.domain.centre(reward.n_params());
                let mut g = Mat::zeros(policy.n_params(), 1);
                Workspace::new().jacobian_into(
                    self.estimator,
                    data,
                    policy,
                    self.gamma,
                    &ScalarReward {
                        reward,
                        omega: &centre,
                    },
                    g.as_mut(),
                )?;
                Err(e.into())
            }
        }
    }

    /// Runs the search (see the module docs) and returns the best start.
    pub fn solve<P, R>(&self, data: &Dataset, policy: &P, reward: &R) -> Result<GeneralGirlResult>
    where
        P: DifferentiablePolicy + ?Sized,
        R: ParametricReward + ?Sized,
    {
        let q = reward.n_params();
        self.check(q)?;
        reward.check_dataset(data)?;
        let n_starts = self
            .starts
            .unwrap_or(if reward.is_affine() { 1 } else { 8 });
        let mut rng = girl_mdp::rng::stream(self.seed, 1);
        let mut starts = vec![self.domain.centre(q)];
        while starts.len() < n_starts {
            starts.push(self.domain.draw(q, &mut rng));
        }
        let mut eval = self.evaluator(data, policy, reward)?;
        let mut reports = Vec::with_capacity(n_starts);
        let mut best: Option<(usize, Vec<f64>)> = None; // (report index, gradient)
        for z0 in starts {
            let outcome = match self.optimizer {
                Optimizer::Cobyla => {
                    let mut f =
                        |omega: &[f64]| -> Result<f64> { Ok(eval.evaluate(data, reward, omega).0) };
                    self.cobyla(&mut f, &z0)?
                }
                Optimizer::NelderMead => {
                    // Penalty weight for the distance outside the domain (see
                    // `outside_penalty`).
                    let mut rho: Option<f64> = None;
                    let penalize = self.outside_penalty && self.domain != Domain::Unconstrained;
                    let mut f = |z: &[f64]| -> Result<f64> {
                        let omega = self.domain.map(z);
                        let c = eval.evaluate(data, reward, &omega).0;
                        if !penalize {
                            return Ok(c);
                        }
                        let r = *rho.get_or_insert(c.abs().max(1.0));
                        let dist2: f64 = z.iter().zip(&omega).map(|(a, b)| (a - b) * (a - b)).sum();
                        Ok(c + r * dist2)
                    };
                    nelder_mead_with_restarts(
                        &mut f,
                        &z0,
                        |z: &[f64]| self.domain.map(z),
                        self.initial_step,
                        self.max_evaluations,
                        self.spread_tol,
                        self.restart,
                    )?
                }
            };
            // COBYLA ends on the domain up to rounding (its constraints are linear, so modelled
            // exactly); the map (projection, clip) removes that rounding.
            let weights = self.domain.map(&outcome.x);
            let (objective, grad) = eval.evaluate(data, reward, &weights);
            let first_order_gap = self.first_order_gap(data, policy, reward, &weights)?;
            reports.push(StartReport {
                start: z0,
                weights,
                objective,
                evaluations: outcome.evaluations,
                evaluations_to_best: outcome.evaluations_to_best,
                restarts: outcome.restarts,
                termination: outcome.termination,
                first_order_gap,
            });
            let idx = reports.len() - 1;
            let better = match &best {
                None => true,
                Some((b, _)) => objective < reports[*b].objective,
            };
            if better {
                best = Some((idx, grad));
            }
        }
        let (b, gradient) = best.expect("at least one start");
        let r = &reports[b];
        let evaluations_to_best =
            reports[..b].iter().map(|s| s.evaluations).sum::<usize>() + r.evaluations_to_best;
        Ok(GeneralGirlResult {
            weights: r.weights.clone(),
            objective: r.objective,
            gradient,
            diagnostics: GeneralGirlDiagnostics {
                optimizer: self.optimizer,
                evaluations: reports.iter().map(|s| s.evaluations).sum(),
                evaluations_to_best,
                first_order_gap: r.first_order_gap,
                cap_hit: r.termination == SearchTermination::EvaluationCap,
                termination: r.termination,
                starts: reports,
            },
        })
    }
}

impl GeneralGirl {
    /// The Frank–Wolfe gap at `omega` (see [`StartReport::first_order_gap`]).
    fn first_order_gap<P, R>(
        &self,
        data: &Dataset,
        policy: &P,
        reward: &R,
        omega: &[f64],
    ) -> Result<Option<f64>>
    where
        P: DifferentiablePolicy + ?Sized,
        R: ParametricReward + ?Sized,
    {
        if self.domain == Domain::Unconstrained {
            return Ok(None);
        }
        let (_, grad) = self.objective_gradient(data, policy, reward, omega)?;
        Ok(Some(frank_wolfe_gap(&self.domain, &grad, omega)))
    }

    /// COBYLA from `x0` with the restart and stall rules of [`GeneralGirl::restart`] (see
    /// [`Optimizer::Cobyla`] and [`SimplexConstraints`]).
    fn cobyla(&self, f: &mut dyn FnMut(&[f64]) -> Result<f64>, x0: &[f64]) -> Result<NmOutcome> {
        let q = x0.len();
        let eliminate = self.domain == Domain::Simplex
            && self.simplex_constraints == SimplexConstraints::Eliminated
            && q > 1;
        let n = if eliminate { q - 1 } else { q };
        let window = if self.restart {
            self.stall_window.unwrap_or(200 * (n + 1))
        } else {
            self.max_evaluations
        };
        // The full ω (or point of the domain) between runs.
        let mut w = x0.to_vec();
        let mut fx = f64::INFINITY;
        let mut evaluations = 0usize;
        let mut evaluations_to_best = 0usize;
        let mut restarts = 0usize;
        // How the previous run stopped, if on its own tolerance (not the window).
        let mut previous: Option<SearchTermination> = None;
        let termination = loop {
            let budget = window.min(self.max_evaluations - evaluations);
            // With elimination COBYLA works on y = ω_1..ω_{q−1}, ω_q = 1 − Σy.
            let lift = |y: &[f64]| -> Vec<f64> {
                let mut v = y.to_vec();
                if eliminate {
                    v.push(1.0 - y.iter().sum::<f64>());
                }
                v
            };
            let y0 = if eliminate { &w[..q - 1] } else { &w[..] };
            let mut problem = self.domain.cobyla_problem(
                y0,
                self.initial_step,
                self.xtol_rel,
                self.ftol_rel,
                budget,
            );
            if eliminate {
                problem.bounds = vec![(0.0, 1.0); q - 1];
                problem.constraints = vec![LinearInequality {
                    a: vec![-1.0; q - 1],
                    b: 1.0,
                }];
            }
            let out = crate::cobyla_search::minimize(|y: &[f64]| f(&lift(y)), &problem)?;
            let progress = !fx.is_finite() || fx - out.fx > self.stall_ftol * fx.abs();
            if out.fx < fx {
                evaluations_to_best = evaluations + out.evaluations_to_best;
                fx = out.fx;
                w = lift(&out.x);
            }
            evaluations += out.evaluations;
            let window_ended = out.termination == SearchTermination::EvaluationCap;
            if !self.restart {
                break out.termination;
            }
            if window_ended && evaluations >= self.max_evaluations {
                break SearchTermination::EvaluationCap;
            }
            if !progress {
                // A restart (or a whole window) brought nothing: converged if this run or the
                // one before stopped on its tolerance at this value, else stalled.
                break match (window_ended, previous) {
                    (false, _) => out.termination,
                    (true, Some(t)) => t,
                    (true, None) => SearchTermination::Stalled,
                };
            }
            if self.max_evaluations - evaluations < n + 2 {
                break SearchTermination::EvaluationCap;
            }
            previous = (!window_ended).then_some(out.termination);
            restarts += 1;
        };
        Ok(NmOutcome {
            x: w,
            fx,
            evaluations,
            evaluations_to_best,
            restarts,
            termination,
        })
    }
}

/// `max_{v ∈ domain} gᵀ(ω − v)` for the simplex (`gᵀω − min_j g_j`) and the box
/// (`Σ_j g_j ω_j − min(g_j l_j, g_j u_j)`); 0 unconstrained (not used there).
fn frank_wolfe_gap(domain: &Domain, g: &[f64], omega: &[f64]) -> f64 {
    let at: f64 = g.iter().zip(omega).map(|(a, b)| a * b).sum();
    let best_vertex = match domain {
        Domain::Simplex => g.iter().copied().fold(f64::INFINITY, f64::min),
        Domain::Box { lower, upper } => g
            .iter()
            .zip(lower.iter().zip(upper))
            .map(|(gi, (l, u))| (gi * l).min(gi * u))
            .sum(),
        Domain::Unconstrained => return 0.0,
    };
    // Rounding can make it slightly negative at an exact optimum.
    (at - best_vertex).max(0.0)
}

/// [`GeneralGirl`]'s objective: the estimator's linear form and a buffer for `ĝ`.
struct Evaluator {
    form: RewardLinearForm,
    gradient: Vec<DoubleDouble>,
}

impl Evaluator {
    /// `(C(ω), ĝ(ω))`, `C` from the unrounded `ĝ`.
    fn evaluate<R: ParametricReward + ?Sized>(
        &mut self,
        data: &Dataset,
        reward: &R,
        omega: &[f64],
    ) -> (f64, Vec<f64>) {
        let c = self.form.evaluate(
            data,
            |ep, t| reward.value_compensated(ep, t, omega),
            &mut self.gradient,
        );
        (c, self.gradient.iter().map(|g| g.to_f64()).collect())
    }
}

struct NmOutcome {
    x: Vec<f64>,
    fx: f64,
    evaluations: usize,
    evaluations_to_best: usize,
    restarts: usize,
    termination: SearchTermination,
}

/// [`nelder_mead`] with the restart rule of [`GeneralGirl::restart`]: after a converged run,
/// restart from `map(x_best)`; stop when a restart does not lower the best value by more than
/// `tol·max(1, |f_best|)`, or at the evaluation cap (shared by all runs).
fn nelder_mead_with_restarts<F, M>(
    f: &mut F,
    x0: &[f64],
    map: M,
    step: f64,
    max_evals: usize,
    tol: f64,
    restart: bool,
) -> Result<NmOutcome>
where
    F: FnMut(&[f64]) -> Result<f64>,
    M: Fn(&[f64]) -> Vec<f64>,
{
    let n = x0.len();
    let mut out = nelder_mead(f, x0, step, max_evals, tol)?;
    if !restart {
        return Ok(out);
    }
    while out.termination == SearchTermination::Converged {
        let remaining = max_evals - out.evaluations;
        if remaining < n + 1 {
            out.termination = SearchTermination::EvaluationCap;
            break;
        }
        let again = nelder_mead(f, &map(&out.x), step, remaining, tol)?;
        let improved = out.fx - again.fx > tol * again.fx.abs().max(1.0);
        out.evaluations += again.evaluations;
        out.evaluations_to_best = out.evaluations;
        out.restarts += 1;
        if again.fx < out.fx {
            out.x = again.x;
            out.fx = again.fx;
        }
        out.termination = again.termination;
        if !improved {
            break;
        }
    }
    Ok(out)
}

/// Nelder–Mead (standard coefficients: reflection 1, expansion 2, contraction ½, shrink ½) from
/// the simplex `{x0, x0 + step·e_i}`; stops when `max f − min f ≤ tol·max(1, |f_best|)` over
/// the vertices, or when `max_evals` evaluations have been made.
fn nelder_mead<F>(f: &mut F, x0: &[f64], step: f64, max_evals: usize, tol: f64) -> Result<NmOutcome>
where
    F: FnMut(&[f64]) -> Result<f64>,
{
    let n = x0.len();
    let mut evals = 0usize;
    let mut pts: Vec<Vec<f64>> = Vec::with_capacity(n + 1);
    let mut vals: Vec<f64> = Vec::with_capacity(n + 1);
    pts.push(x0.to_vec());
    for i in 0..n {
        let mut p = x0.to_vec();
        p[i] += step;
        pts.push(p);
    }
    for p in &pts {
        vals.push(f(p)?);
        evals += 1;
    }
    let termination = loop {
        // Order vertices by value (stable: ties keep their order).
        let mut order: Vec<usize> = (0..=n).collect();
        order.sort_by(|&a, &b| vals[a].total_cmp(&vals[b]));
        pts = order.iter().map(|&i| pts[i].clone()).collect();
        vals = order.iter().map(|&i| vals[i]).collect();
        let (fbest, fworst) = (vals[0], vals[n]);
        if fworst - fbest <= tol * fbest.abs().max(1.0) {
            break SearchTermination::Converged;
        }
        if evals >= max_evals {
            break SearchTermination::EvaluationCap;
        }
        let centroid: Vec<f64> = (0..n)
            .map(|j| pts[..n].iter().map(|p| p[j]).sum::<f64>() / n as f64)
            .collect();
        let along = |t: f64, from: &[f64]| -> Vec<f64> {
            centroid
                .iter()
                .zip(from)
                .map(|(c, x)| c + t * (x - c))
                .collect()
        };
        let xr = along(-1.0, &pts[n]);
        let fr = f(&xr)?;
        evals += 1;
        if fr < vals[0] {
            if evals >= max_evals {
                pts[n] = xr;
                vals[n] = fr;
                continue;
            }
            let xe = along(-2.0, &pts[n]);
            let fe = f(&xe)?;
            evals += 1;
            if fe < fr {
                pts[n] = xe;
                vals[n] = fe;
            } else {
                pts[n] = xr;
                vals[n] = fr;
            }
            continue;
        }
        if fr < vals[n - 1] {
            pts[n] = xr;
            vals[n] = fr;
            continue;
        }
        if evals >= max_evals {
            continue;
        }
        // Contraction: outside if the reflection improved on the worst, else inside.
        let (xc, accept_if) = if fr < vals[n] {
            (along(-0.5, &pts[n]), fr)
        } else {
            (along(0.5, &pts[n]), vals[n])
        };
        let fc = f(&xc)?;
        evals += 1;
        if fc <= accept_if {
            pts[n] = xc;
            vals[n] = fc;
            continue;
        }
        // Shrink towards the best vertex.
        for i in 1..=n {
            if evals >= max_evals {
                break;
            }
            let p: Vec<f64> = pts[0]
                .iter()
                .zip(&pts[i])
                .map(|(b, x)| b + 0.5 * (x - b))
                .collect();
            vals[i] = f(&p)?;
            pts[i] = p;
            evals += 1;
        }
    };
    Ok(NmOutcome {
        x: pts[0].clone(),
        fx: vals[0],
        evaluations: evals,
        evaluations_to_best: evals,
        restarts: 0,
        termination,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `C(ω) = ½‖Aω‖²` on the 3-simplex with columns `a_1 = (1, 0)`, `a_2 = (2, 0)`,
    /// `a_3 = (1.5, 1)`: `∇C(e_1) = Aᵀa_1 = (1, 2, 1.5)`, smallest at `j = 1`, so the unique
    /// minimizer is the vertex `e_1` (Frank–Wolfe gap 0 there, `C* = ½`).
    fn vertex_quadratic(w: &[f64]) -> f64 {
        let (x, y) = (w[0] + 2.0 * w[1] + 1.5 * w[2], w[2]);
        0.5 * (x * x + y * y)
    }

    #[test]
    fn cobyla_with_restarts_stops_at_a_vertex_optimum() {
        let girl = GeneralGirl::new(Estimator::Gpomdp, 0.9);
        let mut evals = 0;
        let mut f = |w: &[f64]| -> Result<f64> {
            evals += 1;
            Ok(vertex_quadratic(w))
        };
        let out = girl.cobyla(&mut f, &[1.0 / 3.0; 3]).unwrap();
        assert!(out.termination.converged(), "{:?}", out.termination);
        assert_ne!(out.termination, SearchTermination::EvaluationCap);
        assert!(out.evaluations < DEFAULT_MAX_EVALUATIONS);
        assert_eq!(out.evaluations, evals);
        assert!(out.evaluations_to_best <= out.evaluations);
        assert!((out.x[0] - 1.0).abs() < 1e-9, "{:?}", out.x);
        assert!((out.fx - 0.5).abs() < 1e-9);
        // The certificate: ∇C = AᵀAω; 0 at e_1, and at the centre ≥ C(centre) − C*.
        let grad = |w: &[f64]| {
            let (x, y) = (w[0] + 2.0 * w[1] + 1.5 * w[2], w[2]);
            vec![x, 2.0 * x, 1.5 * x + y]
        };
        assert!(frank_wolfe_gap(&Domain::Simplex, &grad(&out.x), &out.x) < 1e-8);
        let c = [1.0 / 3.0; 3];
        let gap = frank_wolfe_gap(&Domain::Simplex, &grad(&c), &c);
        assert!(gap >= vertex_quadratic(&c) - 0.5, "{gap}");
    }

    #[test]
    fn cobyla_stall_rule_fires_on_a_flat_objective() {
        // A constant objective: no run ever improves, COBYLA's own rules may or may not fire;
        // either way the search must stop long before the cap, by a rule, not the cap.
        let girl = GeneralGirl::new(Estimator::Gpomdp, 0.9).stall_window(50);
        let mut f = |_w: &[f64]| -> Result<f64> { Ok(1.0) };
        let out = girl.cobyla(&mut f, &[0.25; 4]).unwrap();
        assert!(out.termination.converged(), "{:?}", out.termination);
        assert!(out.evaluations <= 100, "{}", out.evaluations);
        // Without restarts the same search is one run up to the cap.
        let single = GeneralGirl::new(Estimator::Gpomdp, 0.9)
            .restart(false)
            .max_evaluations(300);
        let out = single.cobyla(&mut f, &[0.25; 4]).unwrap();
        assert_eq!(out.restarts, 0);
        assert!(out.evaluations <= 300);
    }

    #[test]
    fn frank_wolfe_gap_on_the_box() {
        let d = Domain::Box {
            lower: vec![0.0, -1.0],
            upper: vec![1.0, 2.0],
        };
        // g = (1, −1) at ω = (0.5, 0): the best vertex is (0, 2), gap = gᵀ(ω − v) = 0.5 + 2.
        assert!((frank_wolfe_gap(&d, &[1.0, -1.0], &[0.5, 0.0]) - 2.5).abs() < 1e-15);
        assert_eq!(frank_wolfe_gap(&d, &[1.0, -1.0], &[0.0, 2.0]), 0.0);
    }

    #[test]
    fn nelder_mead_minimizes_a_quadratic() {
        let mut f = |x: &[f64]| -> Result<f64> {
            Ok((x[0] - 1.0).powi(2) + 10.0 * (x[1] + 0.5).powi(2) + 3.0)
        };
        let out = nelder_mead(&mut f, &[0.0, 0.0], 0.1, 2000, 1e-14).unwrap();
        assert_eq!(out.termination, SearchTermination::Converged);
        assert!((out.x[0] - 1.0).abs() < 1e-5 && (out.x[1] + 0.5).abs() < 1e-5);
        let out = nelder_mead(&mut f, &[0.0, 0.0], 0.1, 20, 1e-14).unwrap();
        assert_eq!(out.termination, SearchTermination::EvaluationCap);
        assert!(out.evaluations <= 20);
    }
}
