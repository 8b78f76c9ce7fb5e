//! The one path from demonstrations to reward weights: an [`IrlProblem`] (a dataset, the
//! expert's policy model, a policy-gradient estimator and the discount) solved by a [`Solver`]
//! into an [`IrlSolution`].
//!
//! The stages, each timed ([`Timing`]):
//! 1. **gradient** — [`girl_gradient::estimate`]: the Jacobian `D`, its standard errors and the
//!    per-column covariances, one call (docs/method.md §3, §4.1);
//! 2. **pre-processing** — the features the solver keeps and the ones it drops, with the rule
//!    (docs/method.md §4.2, on the per-step features of the dataset);
//! 3. **weights** — PGIRL (§4), GIRL on the cached `D` (§5.2), paper-faithful GIRL (§5.3) or
//!    Σ-GIRL with its χ² test (§11.2–§11.3; stage 1 then also estimates the covariance of
//!    `vec(D)`, §11.1);
//! 4. **bound** — Theorem 2 with data-driven radii on the kept columns of `D` (§6), from the
//!    covariances stage 1 returned; never a bound of 0 or a non-finite one
//!    ([`BoundUnavailable`]).
//!
//! Nothing is copied from the dataset; `D` and the covariances are moved into the solution.
//!
//! [`GradientProblem`] is the same path from per-episode gradient samples alone (no dataset, no
//! policy: e.g. gradients of a neural-network policy computed elsewhere), for PGIRL, GIRL on
//! the cached `D` and Σ-GIRL.

use std::time::Instant;

use faer::Mat;
use girl_gradient::{
    CovarianceEstimator, Estimator, GradientEstimate, GradientSamples, JacobianCovariance,
};
use girl_mdp::Dataset;
use girl_policy::DifferentiablePolicy;

use crate::bound::{
    BoundUnavailable, DEFAULT_CONFIDENCE_DELTA, DataDrivenBound, data_driven_bound,
};
use crate::general::{GeneralGirl, GeneralGirlDiagnostics, LinearReward};
use crate::girl::{Girl, GirlDiagnostics};
use crate::pgirl::{Pgirl, PgirlDiagnostics};
use crate::preprocess::{
    DroppedFeature, FeatureSelection, PreprocessOptions, preprocess_dataset, preprocess_jacobian,
};
use crate::sigma::{ChiSquareTest, SigmaGirl, SigmaGirlResult, SigmaStart};
use crate::{Result, SolveError};

/// How the weights are found. Every variant returns weights on the simplex in the caller's
/// feature numbering; more solvers may be added (the enum is `#[non_exhaustive]`).
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub enum Solver {
    /// PGIRL (docs/method.md §4) on the estimated `D`, after the pre-processing of §4.2 on the
    /// dataset's per-step features.
    Pgirl(Pgirl),
    /// GIRL on the cached `D` ("fast GIRL", docs/method.md §5.2), after the same pre-processing.
    Girl(Girl),
    /// Paper-faithful GIRL (docs/method.md §5.3): the linear reward `ωᵀφ` over all of the
    /// dataset's features, the gradient re-estimated by the problem's estimator and discount at
    /// every evaluation ([`GeneralGirl`] with its defaults otherwise). No pre-processing: every
    /// feature is kept.
    GeneralGirl {
        /// Evaluation cap per start ([`DEFAULT_MAX_EVALUATIONS`](crate::DEFAULT_MAX_EVALUATIONS) is
        /// [`GeneralGirl`]'s default).
        max_evaluations: usize,
    },
    /// Σ-GIRL (docs/method.md §11.2) with the χ² test of §11.3, after the same pre-processing
    /// as PGIRL and GIRL (so dropped features do not count in the degrees of freedom). The
    /// covariance of `vec(D)` is estimated in the gradient stage by the solver's
    /// [`SigmaGirl::covariance`] estimator (eNAC: its least-squares covariance, §3.7).
    SigmaGirl(SigmaGirl),
}

impl Default for Solver {
    /// PGIRL with the defaults of docs/method.md §4.
    fn default() -> Self {
        Solver::Pgirl(Pgirl::new())
    }
}

impl From<Pgirl> for Solver {
    fn from(p: Pgirl) -> Self {
        Solver::Pgirl(p)
    }
}

impl From<Girl> for Solver {
    fn from(g: Girl) -> Self {
        Solver::Girl(g)
    }
}

impl From<SigmaGirl> for Solver {
    fn from(s: SigmaGirl) -> Self {
        Solver::SigmaGirl(s)
    }
}

/// The algorithm family of a solution (`algorithm` in `girl fit --json`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(rename_all = "snake_case"))]
#[non_exhaustive]
pub enum Algorithm {
    /// PGIRL (docs/method.md §4).
    Pgirl,
    /// GIRL, on the cached Jacobian or paper-faithful (docs/method.md §5).
    Girl,
    /// Σ-GIRL (docs/method.md §11.2).
    #[cfg_attr(feature = "serde", serde(rename = "sigma-girl"))]
    SigmaGirl,
}

impl Algorithm {
    /// `pgirl`, `girl` or `sigma-girl`.
    pub fn name(self) -> &'static str {
        match self {
            Algorithm::Pgirl => "pgirl",
            Algorithm::Girl => "girl",
            Algorithm::SigmaGirl => "sigma-girl",
        }
    }
}

/// Σ-GIRL's report (`diagnostics` with `mode: "sigma"` in `girl fit --json`): the statistic,
/// the χ² test (`dof`, `p_value`, and `not_applicable` with the reason when there is no
/// p-value), the covariance that weighed the residual and every start of the search.
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize))]
pub struct SigmaGirlDiagnostics {
    /// How the covariance of `vec(D)` was estimated: `sample`, `diagonal`, `ledoit-wolf`, or
    /// `enac-least-squares` (eNAC has no per-episode samples, §3.7).
    pub covariance: &'static str,
    /// The Ledoit–Wolf shrinkage intensity `ρ` (§11.1), when that estimator was used.
    pub shrinkage: Option<f64>,
    /// Numerical rank of the centred per-episode vectors, when known (`< dq`: the `dq × dq`
    /// covariance is singular; Σ-GIRL needs only `Σ(ω)`, §11.1).
    pub covariance_rank: Option<usize>,
    /// `T = min_ω (D̂ω)ᵀ Σ(ω)⁻¹ (D̂ω)` on the kept features.
    pub statistic: f64,
    /// `dof = d − (k − 1)`, the p-value `P(χ²_dof > T)` or why there is none.
    #[cfg_attr(feature = "serde", serde(flatten))]
    pub test: ChiSquareTest,
    /// The relative ridge `κ` added to `Σ(ω)` (0 when none was needed).
    pub ridge: f64,
    /// Every start of the multi-start search, its end point, value, steps and stopping reason.
    pub starts: Vec<SigmaStart>,
}

impl SigmaGirlDiagnostics {
    fn new(r: &SigmaGirlResult, covariance: &JacobianCovariance) -> Self {
        Self {
            covariance: covariance
                .estimator()
                .map_or("enac-least-squares", CovarianceEstimator::name),
            shrinkage: covariance.shrinkage(),
            covariance_rank: covariance.rank(),
            statistic: r.statistic,
            test: r.test.clone(),
            ridge: r.ridge,
            starts: r.starts.clone(),
        }
    }
}

/// What the solver reports, by solver (`diagnostics` in `girl fit --json`; serialized with a
/// `mode` tag: `pgirl`, `fast`, `reestimate`).
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize))]
#[cfg_attr(feature = "serde", serde(tag = "mode"))]
#[non_exhaustive]
pub enum SolverDiagnostics {
    /// PGIRL's branch, singular values, ranks, residual and sign rule (docs/method.md §4.7).
    #[cfg_attr(feature = "serde", serde(rename = "pgirl"))]
    Pgirl(PgirlDiagnostics),
    /// GIRL on the cached `D` (docs/method.md §5.2).
    #[cfg_attr(feature = "serde", serde(rename = "fast"))]
    Girl {
        /// `(1/y)‖Dω‖_x^y` at the weights.
        objective: f64,
        /// Iterations, termination, regularization, `‖Dω‖_x`, kept and dropped features.
        #[cfg_attr(feature = "serde", serde(flatten))]
        diagnostics: GirlDiagnostics,
    },
    /// Paper-faithful GIRL (docs/method.md §5.3).
    #[cfg_attr(feature = "serde", serde(rename = "reestimate"))]
    GeneralGirl {
        /// `C(ω) = ½‖ĝ(ω)‖²` at the weights.
        objective: f64,
        /// `ĝ(ω)`, the re-estimated policy gradient at the weights (length `d`).
        gradient: Vec<f64>,
        /// The evaluation cap per start that was used.
        #[cfg_attr(feature = "serde", serde(rename = "max_evals"))]
        max_evaluations: usize,
        /// Evaluations, whether the cap was hit, termination, every start.
        #[cfg_attr(feature = "serde", serde(flatten))]
        diagnostics: GeneralGirlDiagnostics,
    },
    /// Σ-GIRL (docs/method.md §11.2–§11.3).
    #[cfg_attr(feature = "serde", serde(rename = "sigma"))]
    SigmaGirl(SigmaGirlDiagnostics),
}

/// Seconds spent in each stage (`timing_s` in `girl fit --json`). `solve` is everything after
/// the gradient: `preprocess`, the solver and `bound`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Timing {
    /// Reading the demonstrations, recorded by the caller (the library does no I/O).
    #[cfg_attr(
        feature = "serde",
        serde(skip_serializing_if = "Option::is_none", default)
    )]
    pub load: Option<f64>,
    /// Building the policy (and fitting θ by maximum likelihood), recorded by the caller.
    #[cfg_attr(
        feature = "serde",
        serde(skip_serializing_if = "Option::is_none", default)
    )]
    pub policy_fit: Option<f64>,
    /// [`girl_gradient::estimate`]: `D`, standard errors, covariances.
    pub gradient: f64,
    /// Pre-processing, solver and bound: from `D` to the solution.
    pub solve: f64,
    /// The feature pre-processing (part of `solve`; 0 for paper-faithful GIRL).
    pub preprocess: f64,
    /// The Theorem 2 bound (part of `solve`).
    pub bound: f64,
}

/// The solution of an [`IrlProblem`]: the weights and everything they came from. Serialized,
/// it is the results record of `girl fit --json` (`docs/formats.md`).
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize))]
pub struct IrlSolution {
    /// `ω ∈ Δ^{q−1}`, one weight per reward feature in the dataset's numbering; dropped
    /// features have weight 0.
    pub weights: Vec<f64>,
    /// The algorithm family.
    pub algorithm: Algorithm,
    /// The policy-gradient estimator (`None` for a [`GradientProblem`], whose samples came from
    /// elsewhere; then not serialized).
    #[cfg_attr(feature = "serde", serde(skip_serializing_if = "Option::is_none"))]
    pub estimator: Option<Estimator>,
    /// The discount `γ` (`None` for a [`GradientProblem`]; then not serialized).
    #[cfg_attr(feature = "serde", serde(skip_serializing_if = "Option::is_none"))]
    pub gamma: Option<f64>,
    /// Number of episodes `N`.
    pub n_episodes: usize,
    /// Number of steps over all episodes (`None` for a [`GradientProblem`]; then not
    /// serialized).
    #[cfg_attr(feature = "serde", serde(skip_serializing_if = "Option::is_none"))]
    pub total_steps: Option<usize>,
    /// The estimated `d × q` Jacobian `D` (all features; rows = policy parameters).
    #[cfg_attr(feature = "serde", serde(with = "girl_policy::serde_rows"))]
    pub jacobian: Mat<f64>,
    /// Standard errors of the entries of `D` (`None` when undefined, see
    /// [`GradientEstimate`]).
    #[cfg_attr(feature = "serde", serde(with = "girl_policy::serde_rows::option"))]
    pub stderr: Option<Mat<f64>>,
    /// The per-episode covariances `Ĉ_r` of the columns of `D` (`d × d` each), from which the
    /// bound's radii come. Not serialized (`q·d²` numbers).
    #[cfg_attr(feature = "serde", serde(skip))]
    pub covariance: Option<Vec<Mat<f64>>>,
    /// Features the solver used (increasing indices).
    pub kept: Vec<usize>,
    /// Features removed by pre-processing, with the rule (docs/method.md §4.2).
    pub dropped: Vec<DroppedFeature>,
    /// The solver's own report.
    pub diagnostics: SolverDiagnostics,
    /// Theorem 2 on `‖ω_E − ω‖₂` at confidence `1 − δ`, or why there is none.
    #[cfg_attr(feature = "serde", serde(serialize_with = "serialize_bound"))]
    pub error_bound: std::result::Result<DataDrivenBound, BoundUnavailable>,
    /// The estimator's and the solver's notes (e.g. a singular eNAC system, undefined standard
    /// errors, a singular covariance of `vec(D)`, Σ-GIRL's ridge or boundary minimizer).
    pub warnings: Vec<String>,
    /// Seconds per stage.
    #[cfg_attr(feature = "serde", serde(rename = "timing_s"))]
    pub timing: Timing,
}

#[cfg(feature = "serde")]
fn serialize_bound<S: serde::Serializer>(
    bound: &std::result::Result<DataDrivenBound, BoundUnavailable>,
    s: S,
) -> std::result::Result<S::Ok, S::Error> {
    use serde::Serialize;
    /// An unavailable bound: `bound_l2: null`, the reason as a tag and in words.
    #[derive(Serialize)]
    struct Unavailable<'a> {
        bound_l2: Option<f64>,
        informative: bool,
        #[serde(flatten)]
        why: &'a BoundUnavailable,
        reason: String,
    }
    match bound {
        Ok(b) => b.serialize(s),
        Err(why) => Unavailable {
            bound_l2: None,
            informative: false,
            why,
            reason: why.to_string(),
        }
        .serialize(s),
    }
}

/// An IRL problem: demonstrations, the expert's policy model `π_θ` (known, or fitted to the
/// demonstrations beforehand), the estimator of the per-feature policy gradients and the
/// discount `γ ∈ (0, 1]`. [`solve`](Self::solve) runs the whole path of docs/method.md §4–§6.
///
/// ```
/// use girl_envs::Lqr;
/// use girl_gradient::Estimator;
/// use girl_solve::{IrlProblem, Pgirl};
///
/// // 300 episodes of the paper's 2-D LQR expert, optimal for the weights (0.3, 0.7).
/// let lqr = Lqr::paper(2)?;
/// let expert = lqr.expert_policy(&[0.3, 0.7], 1.0)?;
/// let demos = lqr.simulate(&expert, 300, 7)?;
///
/// let solution = IrlProblem::new(&demos, &expert, Estimator::GpomdpBaseline, 0.9)
///     .solve(Pgirl::new())?;
/// assert!((solution.weights[0] - 0.3).abs() < 0.05);
/// assert!((solution.weights.iter().sum::<f64>() - 1.0).abs() < 1e-12);
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
pub struct IrlProblem<'a, P: ?Sized> {
    data: &'a Dataset<'a>,
    policy: &'a P,
    estimator: Estimator,
    gamma: f64,
    confidence_delta: f64,
}

impl<'a, P: DifferentiablePolicy + ?Sized> IrlProblem<'a, P> {
    /// The problem for `data` under `policy`, with `estimator` and discount `gamma`; the bound's
    /// confidence is `1 − δ` with `δ =` [`DEFAULT_CONFIDENCE_DELTA`]. Checked by
    /// [`solve`](Self::solve).
    pub fn new(data: &'a Dataset, policy: &'a P, estimator: Estimator, gamma: f64) -> Self {
        Self {
            data,
            policy,
            estimator,
            gamma,
            confidence_delta: DEFAULT_CONFIDENCE_DELTA,
        }
    }

    /// `δ ∈ (0, 1)` of the Theorem 2 bound, which holds with probability at least `1 − δ`
    /// (docs/method.md §6.3). Default [`DEFAULT_CONFIDENCE_DELTA`] = 0.05.
    pub fn confidence_delta(mut self, delta: f64) -> Self {
        self.confidence_delta = delta;
        self
    }

    /// The demonstrations.
    pub fn data(&self) -> &'a Dataset<'a> {
        self.data
    }

    /// The estimator.
    pub fn estimator(&self) -> Estimator {
        self.estimator
    }

    /// The discount.
    pub fn gamma(&self) -> f64 {
        self.gamma
    }

    fn check(&self) -> Result<()> {
        girl_mdp::Discount::new(self.gamma)?;
        check_delta(self.confidence_delta)
    }

    /// Estimates `D`, finds the weights with `solver` and bounds their error (the stages of
    /// the module documentation).
    ///
    /// Errors: invalid `γ` or `δ`; the estimator's errors ([`SolveError::Gradient`]: dimensions
    /// of the policy and the data, too few episodes, non-finite scores); the solver's errors
    /// (e.g. [`SolveError::AllFeaturesDropped`]). An unavailable bound is not an error: it is
    /// [`IrlSolution::error_bound`].
    pub fn solve(&self, solver: impl Into<Solver>) -> Result<IrlSolution> {
        self.check()?;
        let solver = solver.into();
        let t_gradient = Instant::now();
        // Σ-GIRL also needs the full covariance of vec(D), from the same pass.
        let (estimate, full_covariance) = match &solver {
            Solver::SigmaGirl(sigma) => {
                let (estimate, full) = crate::cluster::estimate_with_full_covariance(
                    self.estimator,
                    self.data,
                    self.policy,
                    self.gamma,
                    sigma.covariance_estimator(),
                )?;
                (estimate, Some(full))
            }
            _ => (
                girl_gradient::estimate(self.estimator, self.data, self.policy, self.gamma)?,
                None,
            ),
        };
        let GradientEstimate {
            jacobian,
            stderr,
            covariance,
            n_episodes,
            estimator,
            mut warnings,
        } = estimate;
        let gradient = t_gradient.elapsed().as_secs_f64();

        let t_solve = Instant::now();
        let mut preprocess = 0.0;
        let mut preprocessed = |options: &PreprocessOptions| -> Result<FeatureSelection> {
            let t = Instant::now();
            let selection = preprocess_dataset(self.data, options)?;
            preprocess = t.elapsed().as_secs_f64();
            Ok(selection)
        };
        let cached = solve_on_jacobian(
            &solver,
            &jacobian,
            full_covariance.as_ref(),
            n_episodes,
            &mut warnings,
            &mut preprocessed,
        )?;
        let (algorithm, weights, kept, dropped, diagnostics) = match (cached, &solver) {
            (Some(outcome), _) => outcome,
            (None, Solver::GeneralGirl { max_evaluations }) => {
                let r = GeneralGirl::new(self.estimator, self.gamma)
                    .max_evaluations(*max_evaluations)
                    .solve(self.data, self.policy, &LinearReward::of(self.data))?;
                let kept = (0..self.data.feature_dim()).collect();
                let diagnostics = SolverDiagnostics::GeneralGirl {
                    objective: r.objective,
                    gradient: r.gradient,
                    max_evaluations: *max_evaluations,
                    diagnostics: r.diagnostics,
                };
                (Algorithm::Girl, r.weights, kept, Vec::new(), diagnostics)
            }
            (None, _) => unreachable!("solve_on_jacobian handles every other solver"),
        };

        Ok(finish(
            (jacobian, stderr, covariance, warnings),
            (algorithm, weights, kept, dropped, diagnostics),
            Provenance {
                estimator: Some(estimator),
                gamma: Some(self.gamma),
                total_steps: Some(self.data.total_steps()),
            },
            n_episodes,
            self.confidence_delta,
            Stages {
                gradient,
                preprocess,
                solve_start: t_solve,
            },
        ))
    }
}

/// `D̂`, its standard errors, per-column covariances and notes, from gradient samples.
type Moments = (
    Mat<f64>,
    Option<Mat<f64>>,
    Option<Vec<Mat<f64>>>,
    Vec<String>,
);

/// What a solver branch returns: algorithm, weights, kept, dropped, diagnostics.
type Outcome = (
    Algorithm,
    Vec<f64>,
    Vec<usize>,
    Vec<DroppedFeature>,
    SolverDiagnostics,
);

/// The solvers that work on a cached `D̂` (PGIRL, GIRL on `D̂`, Σ-GIRL), shared by
/// [`IrlProblem::solve`] and [`GradientProblem::solve`]; `None` for [`Solver::GeneralGirl`],
/// which re-estimates the gradient and is each problem's own business. `preprocessed` runs the
/// problem's pre-processing (on the data or on `D̂`) and times it; `full_covariance` is present
/// exactly when the solver is Σ-GIRL.
fn solve_on_jacobian(
    solver: &Solver,
    jacobian: &Mat<f64>,
    full_covariance: Option<&JacobianCovariance>,
    n_episodes: usize,
    warnings: &mut Vec<String>,
    preprocessed: &mut dyn FnMut(&PreprocessOptions) -> Result<FeatureSelection>,
) -> Result<Option<Outcome>> {
    Ok(Some(match solver {
        Solver::Pgirl(pgirl) => {
            let selection = preprocessed(pgirl.preprocess())?;
            let r = pgirl.solve_with_selection(jacobian, &selection, Some(n_episodes))?;
            let FeatureSelection { kept, dropped } = selection;
            let diagnostics = SolverDiagnostics::Pgirl(r.diagnostics);
            (Algorithm::Pgirl, r.weights, kept, dropped, diagnostics)
        }
        Solver::Girl(girl) => {
            let selection = preprocessed(girl.preprocess())?;
            let r = girl.solve_with_selection(jacobian, &selection)?;
            let FeatureSelection { kept, dropped } = selection;
            let diagnostics = SolverDiagnostics::Girl {
                objective: r.objective,
                diagnostics: r.diagnostics,
            };
            (Algorithm::Girl, r.weights, kept, dropped, diagnostics)
        }
        Solver::SigmaGirl(sigma) => {
            let selection = preprocessed(sigma.preprocess())?;
            let full = full_covariance.expect("the gradient stage estimates it for Σ-GIRL");
            let r = sigma.solve_with_selection(jacobian, full, &selection)?;
            sigma_outcome(r, full, warnings)
        }
        Solver::GeneralGirl { .. } => return Ok(None),
    }))
}

/// Σ-GIRL's result as a solver branch's outcome; its notes and the covariance's go to
/// `warnings`.
fn sigma_outcome(
    r: SigmaGirlResult,
    covariance: &JacobianCovariance,
    warnings: &mut Vec<String>,
) -> Outcome {
    let diagnostics = SolverDiagnostics::SigmaGirl(SigmaGirlDiagnostics::new(&r, covariance));
    warnings.extend(covariance.warnings().iter().cloned());
    warnings.extend(r.warnings);
    (
        Algorithm::SigmaGirl,
        r.weights,
        r.kept,
        r.dropped,
        diagnostics,
    )
}

fn check_delta(delta: f64) -> Result<()> {
    if !(delta > 0.0 && delta < 1.0) {
        return Err(SolveError::InvalidParameter(
            girl_mdp::InvalidParameter::new("confidence_delta", delta, "must be in (0, 1)"),
        ));
    }
    Ok(())
}

/// Where `D̂` came from: an estimator on demonstrations ([`IrlProblem`]) or nothing the
/// solution can name (per-episode gradient samples, [`GradientProblem`]).
struct Provenance {
    estimator: Option<Estimator>,
    gamma: Option<f64>,
    total_steps: Option<usize>,
}

/// The stage times measured before the bound: the gradient, the pre-processing, and the start
/// of the solve stage (which includes the bound).
struct Stages {
    gradient: f64,
    preprocess: f64,
    solve_start: Instant,
}

/// The last stage of both problems: the Theorem 2 bound on the kept features, then the
/// solution with every stage's time.
fn finish(
    (jacobian, stderr, covariance, warnings): Moments,
    (algorithm, weights, kept, dropped, diagnostics): Outcome,
    provenance: Provenance,
    n_episodes: usize,
    confidence_delta: f64,
    stages: Stages,
) -> IrlSolution {
    let t_bound = Instant::now();
    let error_bound = bound_on_kept(
        &jacobian,
        covariance.as_deref(),
        &kept,
        n_episodes,
        confidence_delta,
    );
    let bound = t_bound.elapsed().as_secs_f64();
    let solve = stages.solve_start.elapsed().as_secs_f64();
    IrlSolution {
        weights,
        algorithm,
        estimator: provenance.estimator,
        gamma: provenance.gamma,
        n_episodes,
        total_steps: provenance.total_steps,
        jacobian,
        stderr,
        covariance,
        kept,
        dropped,
        diagnostics,
        error_bound,
        warnings,
        timing: Timing {
            load: None,
            policy_fit: None,
            gradient: stages.gradient,
            solve,
            preprocess: stages.preprocess,
            bound,
        },
    }
}
/// Theorem 2 on the kept columns (docs/method.md §6), with the union bound over them.
fn bound_on_kept(
    jacobian: &Mat<f64>,
    covariance: Option<&[Mat<f64>]>,
    kept: &[usize],
    n_episodes: usize,
    delta: f64,
) -> std::result::Result<DataDrivenBound, BoundUnavailable> {
    let covariance = covariance.ok_or(BoundUnavailable::NoCovariance)?;
    if kept.len() == jacobian.ncols() {
        return data_driven_bound(jacobian, covariance, n_episodes, delta);
    }
    let kept_d = Mat::from_fn(jacobian.nrows(), kept.len(), |i, j| jacobian[(i, kept[j])]);
    let kept_cov: Vec<Mat<f64>> = kept.iter().map(|&r| covariance[r].clone()).collect();
    data_driven_bound(&kept_d, &kept_cov, n_episodes, delta)
}

/// An IRL problem given by per-episode policy-gradient samples alone: `c_i ∈ R^{d×q}`,
/// `i = 1..N` ([`GradientSamples`], e.g. read from an `N × d × q` `.npy`, docs/formats.md),
/// whose mean is the Jacobian `D̂`. No dataset and no policy are needed, so gradients of any
/// policy computed elsewhere (a neural network in PyTorch) can be used.
///
/// The stages of [`IrlProblem::solve`], from the samples: **gradient** — `D̂ = (1/N) Σ_i c_i`,
/// standard errors `sd_{ddof=1}(c_{·,p,r})/√N` and per-column covariances
/// `Ĉ_r = cov_{ddof=1}(c_{·,·,r})` (docs/method.md §3.7), for Σ-GIRL also the covariance of
/// `vec(D̂)` (§11.1); **pre-processing** — §4 step 2b on `D̂` (zero and positively parallel
/// columns; there are no per-step features); **weights** — PGIRL, GIRL on `D̂` or Σ-GIRL
/// (paper-faithful GIRL re-estimates the gradient from demonstrations and is refused);
/// **bound** — Theorem 2 with data-driven radii (§6). The solution has no estimator, discount
/// or step count.
///
/// ```
/// use girl_gradient::GradientSamples;
/// use girl_solve::{GradientProblem, SigmaGirl};
///
/// // N = 50 samples of a 3 × 2 Jacobian whose columns cancel at ω = (0.5, 0.5), plus noise.
/// let (n, d, q) = (50, 3, 2);
/// let mut values = Vec::new();
/// for i in 0..n {
///     for p in 0..d {
///         let noise = ((i * 7 + p * 3) % 11) as f64 / 11.0 - 0.5;
///         let base = 1.0 + p as f64;
///         values.extend([base + 0.1 * noise, -base + 0.05 * noise * noise]);
///     }
/// }
/// let samples = GradientSamples::from_ndq(n, d, q, values)?;
/// let solution = GradientProblem::new(&samples).solve(SigmaGirl::new())?;
/// assert!((solution.weights[0] - 0.5).abs() < 0.05);
/// assert!(solution.estimator.is_none());
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
pub struct GradientProblem<'a> {
    samples: &'a GradientSamples,
    confidence_delta: f64,
}

impl<'a> GradientProblem<'a> {
    /// The problem for `samples`; the bound's confidence is `1 − δ`,
    /// `δ =` [`DEFAULT_CONFIDENCE_DELTA`].
    pub fn new(samples: &'a GradientSamples) -> Self {
        Self {
            samples,
            confidence_delta: DEFAULT_CONFIDENCE_DELTA,
        }
    }

    /// `δ ∈ (0, 1)` of the Theorem 2 bound (docs/method.md §6.3).
    pub fn confidence_delta(mut self, delta: f64) -> Self {
        self.confidence_delta = delta;
        self
    }

    /// The samples.
    pub fn samples(&self) -> &'a GradientSamples {
        self.samples
    }

    /// `D̂`, its standard errors and per-column covariances from the samples (`None` for
    /// `N = 1`, with a warning).
    fn moments(&self) -> Moments {
        let s = self.samples;
        let (n, d, q) = (s.n_samples(), s.n_params(), s.n_features());
        let jacobian = s.mean();
        if n < 2 {
            let note = "standard errors and covariances are undefined with one sample".to_string();
            return (jacobian, None, None, vec![note]);
        }
        let v = s.vectors();
        let nf = n as f64;
        let covariance: Vec<Mat<f64>> = (0..q)
            .map(|r| {
                let x = Mat::from_fn(n, d, |i, p| v[(i, r * d + p)] - jacobian[(p, r)]);
                let mut c = x.transpose() * &x;
                for a in 0..d {
                    for b in 0..d {
                        c[(a, b)] /= nf - 1.0;
                    }
                }
                c
            })
            .collect();
        let stderr = Mat::from_fn(d, q, |p, r| (covariance[r][(p, p)].max(0.0) / nf).sqrt());
        (jacobian, Some(stderr), Some(covariance), Vec::new())
    }

    /// Finds the weights with `solver` and bounds their error (the stages of the type's
    /// documentation).
    ///
    /// Errors: invalid `δ`; [`Solver::GeneralGirl`] ([`SolveError::InvalidParameter`]: it needs
    /// demonstrations); Σ-GIRL with one sample ([`SolveError::Gradient`]); the solver's errors.
    pub fn solve(&self, solver: impl Into<Solver>) -> Result<IrlSolution> {
        check_delta(self.confidence_delta)?;
        let solver = solver.into();
        let t_gradient = Instant::now();
        let (jacobian, stderr, covariance, mut warnings) = self.moments();
        let full_covariance = match &solver {
            Solver::SigmaGirl(sigma) => {
                Some(self.samples.covariance(sigma.covariance_estimator())?)
            }
            _ => None,
        };
        let gradient = t_gradient.elapsed().as_secs_f64();
        let n_episodes = self.samples.n_samples();

        let t_solve = Instant::now();
        let mut preprocess = 0.0;
        let mut preprocessed = |options: &PreprocessOptions| -> Result<FeatureSelection> {
            let t = Instant::now();
            let selection = preprocess_jacobian(jacobian.as_ref(), options)?;
            preprocess = t.elapsed().as_secs_f64();
            Ok(selection)
        };
        let cached = solve_on_jacobian(
            &solver,
            &jacobian,
            full_covariance.as_ref(),
            n_episodes,
            &mut warnings,
            &mut preprocessed,
        )?;
        let Some((algorithm, weights, kept, dropped, diagnostics)) = cached else {
            // Solver::GeneralGirl: it re-estimates the gradient from demonstrations.
            return Err(SolveError::InvalidParameter(
                girl_mdp::InvalidParameter::without_value(
                    "solver",
                    "paper-faithful GIRL re-estimates the gradient from the demonstrations at every \
                     evaluation, and per-episode gradient samples are not demonstrations: use \
                     PGIRL, GIRL on the cached Jacobian or Σ-GIRL",
                ),
            ));
        };

        Ok(finish(
            (jacobian, stderr, covariance, warnings),
            (algorithm, weights, kept, dropped, diagnostics),
            Provenance {
                estimator: None,
                gamma: None,
                total_steps: None,
            },
            n_episodes,
            self.confidence_delta,
            Stages {
                gradient,
                preprocess,
                solve_start: t_solve,
            },
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use girl_gradient::EstimateOptions;

    /// Two features over `n` episodes of 3 steps with 1-D states and actions; the policy is a
    /// unit-variance Gaussian `a = θ s`.
    fn toy(n: usize, zero_states: bool) -> (Dataset<'static>, girl_policy::GaussianPolicy) {
        let steps = 3;
        let total = n * steps;
        let s: Vec<f64> = (0..total)
            .map(|k| {
                if zero_states {
                    0.0
                } else {
                    ((k * 7919) % 13) as f64 / 6.0 - 1.0
                }
            })
            .collect();
        let a: Vec<f64> = (0..total)
            .map(|k| ((k * 104729) % 17) as f64 / 8.0 - 1.0)
            .collect();
        let phi: Vec<f64> = (0..total)
            .flat_map(|k| {
                [
                    -(s[k] * s[k]) - 0.1 * a[k] * a[k],
                    -0.1 * s[k] * s[k] - a[k] * a[k] + 0.3 * a[k],
                ]
            })
            .collect();
        let offsets: Vec<usize> = (0..=n).map(|i| i * steps).collect();
        let data = Dataset::new(1, 1, 2, s, a, phi, offsets, vec![false; n]).unwrap();
        let policy = girl_policy::GaussianPolicy::new(
            girl_policy::MeanModel::Diagonal { dim: 1 },
            vec![-0.5],
            vec![1.0],
        )
        .unwrap();
        (data, policy)
    }

    #[test]
    fn every_solver_returns_simplex_weights_and_the_same_jacobian() {
        let (data, policy) = toy(40, false);
        let problem = IrlProblem::new(&data, &policy, Estimator::GpomdpBaseline, 0.9);
        let direct =
            girl_gradient::estimate(Estimator::GpomdpBaseline, &data, &policy, 0.9).unwrap();
        for solver in [
            Solver::Pgirl(Pgirl::new()),
            Solver::Girl(Girl::new()),
            Solver::GeneralGirl {
                max_evaluations: 300,
            },
            Solver::SigmaGirl(SigmaGirl::new()),
            Solver::SigmaGirl(SigmaGirl::new().covariance(CovarianceEstimator::LedoitWolf)),
        ] {
            let s = problem.solve(solver.clone()).unwrap();
            assert_eq!(s.jacobian, direct.jacobian, "{solver:?}");
            assert_eq!(s.stderr, direct.stderr);
            assert_eq!(s.weights.len(), 2);
            assert!(s.weights.iter().all(|w| *w >= 0.0));
            assert!((s.weights.iter().sum::<f64>() - 1.0).abs() < 1e-12);
            assert_eq!(s.n_episodes, 40);
            assert_eq!(s.total_steps, Some(120));
            assert!(s.timing.solve + 1e-9 >= s.timing.preprocess + s.timing.bound);
            // The solvers themselves, called directly, give the same weights.
            let expected = match &solver {
                Solver::Pgirl(p) => p.solve_with_data(&direct.jacobian, &data).unwrap().weights,
                Solver::Girl(g) => g.solve_with_data(&direct.jacobian, &data).unwrap().weights,
                Solver::GeneralGirl { max_evaluations } => {
                    GeneralGirl::new(Estimator::GpomdpBaseline, 0.9)
                        .max_evaluations(*max_evaluations)
                        .solve(&data, &policy, &LinearReward::of(&data))
                        .unwrap()
                        .weights
                }
                Solver::SigmaGirl(sigma) => {
                    let full = girl_gradient::estimate_with_options(
                        Estimator::GpomdpBaseline,
                        &data,
                        &policy,
                        0.9,
                        EstimateOptions {
                            full_covariance: Some(sigma.covariance_estimator()),
                        },
                    )
                    .unwrap()
                    .covariance
                    .unwrap();
                    let selection =
                        preprocess_dataset(&data, &PreprocessOptions::default()).unwrap();
                    sigma
                        .solve_with_selection(&direct.jacobian, &full, &selection)
                        .unwrap()
                        .weights
                }
            };
            assert_eq!(s.weights, expected, "{solver:?}");
            // And the bound is the data-driven bound of the kept columns.
            let eps = crate::data_driven_epsilon(
                direct.covariance.as_ref().unwrap(),
                40,
                DEFAULT_CONFIDENCE_DELTA,
            )
            .unwrap();
            let b = crate::error_bound(&direct.jacobian, &eps).unwrap();
            let got = s.error_bound.as_ref().unwrap();
            assert_eq!(got.bound, b.bound);
            assert_eq!(got.epsilons, eps);
        }
    }

    /// The samples path reproduces the dataset path: `D̂`, standard errors, per-column
    /// covariances and the weights of PGIRL, GIRL and Σ-GIRL from GB's per-episode
    /// contributions equal those of the dataset path with GB (to rounding: the samples' mean is
    /// summed in another order than the estimator's chunks).
    #[test]
    fn gradient_samples_alone_give_the_dataset_path_solution() {
        // The 2-D paper LQR (d = 2: with d = 1 every pair of columns is parallel, and the
        // Jacobian's pre-processing of the samples path would drop one).
        let lqr = girl_envs::Lqr::paper(2).unwrap();
        let policy = lqr.expert_policy(&[0.3, 0.7], 1.0).unwrap();
        let data = lqr.simulate(&policy, 60, 11).unwrap();
        let problem = IrlProblem::new(&data, &policy, Estimator::GpomdpBaseline, 0.9);
        let samples =
            girl_gradient::gradient_samples(Estimator::GpomdpBaseline, &data, &policy, 0.9)
                .unwrap();
        let from_samples = GradientProblem::new(&samples);
        let close = |a: f64, b: f64| (a - b).abs() <= 1e-9 * (1.0 + a.abs().max(b.abs()));
        for solver in [
            Solver::Pgirl(Pgirl::new()),
            Solver::Girl(Girl::new()),
            Solver::SigmaGirl(SigmaGirl::new()),
        ] {
            let a = problem.solve(solver.clone()).unwrap();
            let b = from_samples.solve(solver.clone()).unwrap();
            assert_eq!(a.algorithm, b.algorithm);
            assert_eq!(b.estimator, None);
            assert_eq!(b.gamma, None);
            assert_eq!(b.total_steps, None);
            assert_eq!(b.n_episodes, 60);
            for p in 0..a.jacobian.nrows() {
                for r in 0..2 {
                    assert!(close(a.jacobian[(p, r)], b.jacobian[(p, r)]));
                    let (sa, sb) = (a.stderr.as_ref().unwrap(), b.stderr.as_ref().unwrap());
                    assert!(close(sa[(p, r)], sb[(p, r)]), "{solver:?}");
                    let (ca, cb) = (
                        a.covariance.as_ref().unwrap(),
                        b.covariance.as_ref().unwrap(),
                    );
                    assert!(close(ca[r][(p, p)], cb[r][(p, p)]));
                }
            }
            for r in 0..2 {
                assert!(
                    (a.weights[r] - b.weights[r]).abs() < 1e-7,
                    "{solver:?}: {:?} vs {:?}",
                    a.weights,
                    b.weights
                );
            }
            assert_eq!(a.kept, b.kept);
        }
        // Paper-faithful GIRL needs demonstrations.
        let e = from_samples
            .solve(Solver::GeneralGirl {
                max_evaluations: 10,
            })
            .unwrap_err();
        assert!(e.to_string().contains("demonstrations"), "{e}");
        assert!(!e.to_string().contains("  "), "runs of spaces in: {e}");
        let e = from_samples
            .confidence_delta(0.0)
            .solve(Pgirl::new())
            .unwrap_err();
        assert!(matches!(e, SolveError::InvalidParameter(ref p) if p.name == "confidence_delta"));
        // One sample: no covariance, so no Σ-GIRL (an error) and no bound (not an error).
        let one = GradientSamples::from_ndq(1, 1, 2, vec![1.0, -1.0]).unwrap();
        let one = GradientProblem::new(&one);
        assert!(matches!(
            one.solve(SigmaGirl::new()).unwrap_err(),
            SolveError::Gradient(girl_gradient::GradientError::TooFewSamples { .. })
        ));
        let s = one.solve(Girl::new()).unwrap();
        assert_eq!(s.error_bound, Err(BoundUnavailable::NoCovariance));
        assert!(s.stderr.is_none());
    }

    /// Σ-GIRL's statistic in the solution is `T` at the returned weights, evaluated directly
    /// from `D̂` and the covariance blocks: `(D̂ω)ᵀ Σ(ω)⁻¹ (D̂ω)`.
    #[test]
    fn sigma_statistic_is_the_objective_at_the_weights() {
        use faer::linalg::solvers::Solve;
        let (data, policy) = toy(80, false);
        let s = IrlProblem::new(&data, &policy, Estimator::GpomdpBaseline, 0.9)
            .solve(SigmaGirl::new())
            .unwrap();
        let SolverDiagnostics::SigmaGirl(diag) = &s.diagnostics else {
            panic!("{:?}", s.diagnostics);
        };
        let full = girl_gradient::estimate_with_options(
            Estimator::GpomdpBaseline,
            &data,
            &policy,
            0.9,
            EstimateOptions {
                full_covariance: Some(CovarianceEstimator::Sample),
            },
        )
        .unwrap()
        .covariance
        .unwrap();
        let (d, w) = (s.jacobian.nrows(), &s.weights);
        let mut sigma = Mat::<f64>::zeros(d, d);
        for r in 0..2 {
            for t in 0..2 {
                let b = full.block(r, t);
                for i in 0..d {
                    for j in 0..d {
                        sigma[(i, j)] += w[r] * w[t] * b[(i, j)];
                    }
                }
            }
        }
        let g = &s.jacobian * Mat::from_fn(2, 1, |r, _| w[r]);
        let t = (g.transpose() * sigma.partial_piv_lu().solve(&g))[(0, 0)];
        assert!(
            (diag.statistic - t).abs() <= 1e-8 * t.max(1e-300),
            "{} vs {t}",
            diag.statistic
        );
        assert_eq!(diag.covariance, "sample");
        assert_eq!(diag.test.dof, 1 - (2 - 1));
        assert!(!diag.starts.is_empty());
    }

    #[test]
    fn invalid_discount_and_confidence_are_errors() {
        let (data, policy) = toy(5, false);
        for gamma in [0.0, 1.5, f64::NAN] {
            let e = IrlProblem::new(&data, &policy, Estimator::Gpomdp, gamma)
                .solve(Solver::default())
                .unwrap_err();
            assert!(matches!(
                e,
                SolveError::InvalidParameter(ref p) if p.name == "gamma"
            ));
        }
        let e = IrlProblem::new(&data, &policy, Estimator::Gpomdp, 0.9)
            .confidence_delta(1.0)
            .solve(Solver::default())
            .unwrap_err();
        assert!(matches!(
            e,
            SolveError::InvalidParameter(ref p) if p.name == "confidence_delta"
        ));
    }

    #[test]
    fn all_zero_states_give_no_bound_rather_than_a_bound_of_zero() {
        // Every state 0: the diagonal Gaussian's score is (a − θs)·s = 0, so D = 0 and every
        // covariance is 0. The old path printed "bound 0" here.
        let (data, policy) = toy(10, true);
        let r = IrlProblem::new(&data, &policy, Estimator::Gpomdp, 0.9).solve(Girl::new());
        match r {
            Ok(s) => assert_eq!(s.error_bound, Err(BoundUnavailable::ZeroErrorRadius)),
            Err(e) => assert!(
                matches!(
                    e,
                    SolveError::ZeroJacobian { .. } | SolveError::AllFeaturesDropped { .. }
                ),
                "{e}"
            ),
        }
    }

    #[cfg(feature = "serde")]
    #[test]
    fn serializes_with_the_results_record_field_names() {
        let (data, policy) = toy(40, false);
        let s = IrlProblem::new(&data, &policy, Estimator::GpomdpBaseline, 0.9)
            .solve(Pgirl::new())
            .unwrap();
        let v = serde_json::to_value(&s).unwrap();
        for key in [
            "weights",
            "algorithm",
            "estimator",
            "gamma",
            "n_episodes",
            "total_steps",
            "jacobian",
            "stderr",
            "kept",
            "dropped",
            "diagnostics",
            "error_bound",
            "warnings",
            "timing_s",
        ] {
            assert!(v.get(key).is_some(), "missing {key}: {v}");
        }
        assert!(v.get("covariance").is_none());
        assert_eq!(v["algorithm"], "pgirl");
        assert_eq!(v["estimator"], "gb");
        assert_eq!(v["diagnostics"]["mode"], "pgirl");
        assert_eq!(v["jacobian"][0][1].as_f64().unwrap(), s.jacobian[(0, 1)]);
        assert!(v["timing_s"].get("load").is_none());
        let no_bound = IrlSolution {
            error_bound: Err(BoundUnavailable::ZeroErrorRadius),
            ..s
        };
        let v = serde_json::to_value(&no_bound).unwrap();
        assert!(v["error_bound"]["bound_l2"].is_null());
        assert_eq!(v["error_bound"]["unavailable"], "zero_error_radius");
        assert!(
            v["error_bound"]["reason"]
                .as_str()
                .unwrap()
                .contains("radius is 0")
        );
    }

    #[cfg(feature = "serde")]
    #[test]
    fn sigma_diagnostics_serialize_the_test_and_every_start() {
        let (data, policy) = toy(40, false);
        let s = IrlProblem::new(&data, &policy, Estimator::GpomdpBaseline, 0.9)
            .solve(SigmaGirl::new())
            .unwrap();
        let v = serde_json::to_value(&s).unwrap();
        assert_eq!(v["algorithm"], "sigma-girl");
        let diag = &v["diagnostics"];
        assert_eq!(diag["mode"], "sigma");
        assert_eq!(diag["covariance"], "sample");
        assert!(diag["statistic"].as_f64().is_some());
        // d = 1, k = 2: dof = 0, so the test is not applicable and says why.
        assert_eq!(diag["dof"], 0);
        assert!(diag["p_value"].is_null());
        assert!(diag["not_applicable"].as_str().unwrap().contains("≤ 0"));
        let starts = diag["starts"].as_array().unwrap();
        assert!(starts.len() >= 3);
        for st in starts {
            for key in [
                "origin",
                "start",
                "end",
                "objective",
                "iterations",
                "termination",
            ] {
                assert!(st.get(key).is_some(), "{key}: {st}");
            }
        }
        assert!(
            [
                "projected-gradient",
                "objective-stalled",
                "line-search-failed",
                "iteration-limit"
            ]
            .contains(&starts[0]["termination"].as_str().unwrap())
        );
        // A samples-only solution carries no estimator, discount or step count.
        let samples =
            girl_gradient::gradient_samples(Estimator::GpomdpBaseline, &data, &policy, 0.9)
                .unwrap();
        let v = serde_json::to_value(GradientProblem::new(&samples).solve(Girl::new()).unwrap())
            .unwrap();
        for key in ["estimator", "gamma", "total_steps"] {
            assert!(v.get(key).is_none(), "{key}: {v}");
        }
        assert_eq!(v["n_episodes"], 40);
    }
}
