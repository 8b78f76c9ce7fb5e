//! The one path from demonstrations to reward weights: an [`IrlProblem`] (a dataset, the
//! expert's policy model, a policy-gradient estimator and the discount) solved by a [`Solver`]
//! into an [`IrlSolution`].
//!
//! The stages, each timed ([`Timing`]):
//! 1. **gradient** — [`girl_gradient::estimate`]: the Jacobian `D`, its standard errors and the
//!    per-column covariances, one call (docs/method.md §3, §4.1);
//! 2. **pre-processing** — the features the solver keeps and the ones it drops, with the rule
//!    (docs/method.md §4.2, on the per-step features of the dataset);
//! 3. **weights** — PGIRL (§4), GIRL on the cached `D` (§5.2) or paper-faithful GIRL (§5.3);
//! 4. **bound** — Theorem 2 with data-driven radii on the kept columns of `D` (§6), from the
//!    covariances stage 1 returned; never a bound of 0 or a non-finite one
//!    ([`BoundUnavailable`]).
//!
//! Nothing is copied from the dataset; `D` and the covariances are moved into the solution.

use std::time::Instant;

use faer::Mat;
use girl_gradient::{Estimator, GradientEstimate};
use girl_mdp::Dataset;
use girl_policy::DifferentiablePolicy;

use crate::bound::{
    BoundUnavailable, DEFAULT_CONFIDENCE_DELTA, DataDrivenBound, data_driven_bound,
};
use crate::general::{GeneralGirl, GeneralGirlDiagnostics, LinearReward};
use crate::girl::{Girl, GirlDiagnostics};
use crate::pgirl::{Pgirl, PgirlDiagnostics};
use crate::preprocess::{DroppedFeature, FeatureSelection, PreprocessOptions, preprocess_dataset};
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
}

impl Algorithm {
    /// `pgirl` or `girl`.
    pub fn name(self) -> &'static str {
        match self {
            Algorithm::Pgirl => "pgirl",
            Algorithm::Girl => "girl",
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
    /// The policy-gradient estimator.
    pub estimator: Estimator,
    /// The discount `γ`.
    pub gamma: f64,
    /// Number of episodes `N`.
    pub n_episodes: usize,
    /// Number of steps over all episodes.
    pub total_steps: usize,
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
    /// The estimator's notes (e.g. a singular eNAC system, undefined standard errors).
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
    data: &'a Dataset,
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
    pub fn data(&self) -> &'a Dataset {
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
        if !(self.confidence_delta > 0.0 && self.confidence_delta < 1.0) {
            return Err(SolveError::InvalidParameter(
                girl_mdp::InvalidParameter::new(
                    "confidence_delta",
                    self.confidence_delta,
                    "must be in (0, 1)",
                ),
            ));
        }
        Ok(())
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
        let GradientEstimate {
            jacobian,
            stderr,
            covariance,
            n_episodes,
            estimator,
            warnings,
        } = girl_gradient::estimate(self.estimator, self.data, self.policy, self.gamma)?;
        let gradient = t_gradient.elapsed().as_secs_f64();

        let t_solve = Instant::now();
        let mut preprocess = 0.0;
        let mut preprocessed = |options: &PreprocessOptions| -> Result<FeatureSelection> {
            let t = Instant::now();
            let selection = preprocess_dataset(self.data, options)?;
            preprocess = t.elapsed().as_secs_f64();
            Ok(selection)
        };
        let (algorithm, weights, kept, dropped, diagnostics) = match &solver {
            Solver::Pgirl(pgirl) => {
                let selection = preprocessed(pgirl.preprocess())?;
                let r = pgirl.solve_with_selection(&jacobian, &selection, Some(n_episodes))?;
                let FeatureSelection { kept, dropped } = selection;
                let diagnostics = SolverDiagnostics::Pgirl(r.diagnostics);
                (Algorithm::Pgirl, r.weights, kept, dropped, diagnostics)
            }
            Solver::Girl(girl) => {
                let selection = preprocessed(girl.preprocess())?;
                let r = girl.solve_with_selection(&jacobian, &selection)?;
                let FeatureSelection { kept, dropped } = selection;
                let diagnostics = SolverDiagnostics::Girl {
                    objective: r.objective,
                    diagnostics: r.diagnostics,
                };
                (Algorithm::Girl, r.weights, kept, dropped, diagnostics)
            }
            Solver::GeneralGirl { max_evaluations } => {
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
        };

        let t_bound = Instant::now();
        let error_bound = self.bound(&jacobian, covariance.as_deref(), &kept, n_episodes);
        let bound = t_bound.elapsed().as_secs_f64();
        let solve = t_solve.elapsed().as_secs_f64();

        Ok(IrlSolution {
            weights,
            algorithm,
            estimator,
            gamma: self.gamma,
            n_episodes,
            total_steps: self.data.total_steps(),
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
                gradient,
                solve,
                preprocess,
                bound,
            },
        })
    }

    /// Theorem 2 on the kept columns (docs/method.md §6), with the union bound over them.
    fn bound(
        &self,
        jacobian: &Mat<f64>,
        covariance: Option<&[Mat<f64>]>,
        kept: &[usize],
        n_episodes: usize,
    ) -> std::result::Result<DataDrivenBound, BoundUnavailable> {
        let covariance = covariance.ok_or(BoundUnavailable::NoCovariance)?;
        if kept.len() == jacobian.ncols() {
            return data_driven_bound(jacobian, covariance, n_episodes, self.confidence_delta);
        }
        let kept_d = Mat::from_fn(jacobian.nrows(), kept.len(), |i, j| jacobian[(i, kept[j])]);
        let kept_cov: Vec<Mat<f64>> = kept.iter().map(|&r| covariance[r].clone()).collect();
        data_driven_bound(&kept_d, &kept_cov, n_episodes, self.confidence_delta)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Two features over `n` episodes of 3 steps with 1-D states and actions; the policy is a
    /// unit-variance Gaussian `a = θ s`.
    fn toy(n: usize, zero_states: bool) -> (Dataset, girl_policy::GaussianPolicy) {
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
        ] {
            let s = problem.solve(solver.clone()).unwrap();
            assert_eq!(s.jacobian, direct.jacobian, "{solver:?}");
            assert_eq!(s.stderr, direct.stderr);
            assert_eq!(s.weights.len(), 2);
            assert!(s.weights.iter().all(|w| *w >= 0.0));
            assert!((s.weights.iter().sum::<f64>() - 1.0).abs() < 1e-12);
            assert_eq!(s.n_episodes, 40);
            assert_eq!(s.total_steps, 120);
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
}
