//! `girl fit`: reward weights from demonstrations, or from per-episode gradient samples. Parses
//! the arguments, loads the files, calls `girl_solve::IrlProblem::solve` (or
//! `girl_solve::GradientProblem::solve` for `--gradients`) and prints its `IrlSolution` (JSON:
//! its serialization plus the policy, the discount's source and the version, and for Σ-GIRL the
//! χ² test at the top level; text: the same in words).

use std::fmt::Write as _;
use std::path::PathBuf;
use std::time::Instant;

use clap::Args;
use girl_gradient::CovarianceEstimator;
use girl_solve::record::{FitRecord, GradientFitRecord};
use girl_solve::{
    Algorithm, BoundUnavailable, DataDrivenBound, GradientProblem, IrlProblem, IrlSolution,
    NullSpaceSelection, SigmaGirl, Solver, SolverDiagnostics,
};

use crate::common::{
    CliError, CliResult, blame_policy, describe_gamma_source, format_seconds, load_demos,
    load_policy, parse_estimator, print_json, print_out, resolve_gamma, warn,
};

#[derive(Args, Debug)]
pub(crate) struct FitArgs {
    /// Demonstrations (.csv or .npz).
    #[arg(
        long,
        required_unless_present = "gradients",
        conflicts_with = "gradients"
    )]
    pub(crate) demos: Option<PathBuf>,
    /// Policy file (JSON); without "theta" the parameters are fitted by maximum likelihood.
    #[arg(
        long,
        required_unless_present = "gradients",
        conflicts_with = "gradients"
    )]
    pub(crate) policy: Option<PathBuf>,
    /// Estimator: r, rb, g, gb or enac.
    #[arg(
        long,
        required_unless_present = "gradients",
        conflicts_with = "gradients"
    )]
    pub(crate) estimator: Option<String>,
    /// Per-episode policy-gradient samples instead of demonstrations, policy and estimator: a
    /// NumPy .npy (or .npz) array N x d x q (episodes x policy parameters x reward features,
    /// docs/formats.md). Works with every solver but paper-faithful GIRL.
    #[arg(long)]
    pub(crate) gradients: Option<PathBuf>,
    /// Solver: pgirl, girl or sigma-girl.
    #[arg(long, default_value = "pgirl")]
    pub(crate) solver: String,
    /// Σ-GIRL's covariance of vec(D): sample, diagonal or ledoit-wolf (docs/method.md §11.1;
    /// default sample). Only with --solver sigma-girl.
    #[arg(long)]
    pub(crate) covariance: Option<String>,
    /// Discount factor γ in (0, 1]. Required unless the demonstrations carry it: "gamma" in a
    /// meta.json next to them (girl simulate writes one) or a scalar `gamma` in the .npz. When
    /// both are present and differ, --gamma is used with a warning. Not with --gradients.
    #[arg(long, allow_hyphen_values = true, conflicts_with = "gradients")]
    pub(crate) gamma: Option<f64>,
    /// PGIRL's choice within a null space of dimension > 1 (q > d, few episodes): `sparsest`
    /// (the paper's ℓ½ member) or `max-expert-value` (maximize the expert's discounted feature
    /// expectation, docs/method.md §8).
    #[arg(long, default_value = "sparsest")]
    pub(crate) selection: String,
    /// GIRL mode: `fast` (QP on the cached Jacobian) or `reestimate` (paper-faithful search that
    /// re-estimates the gradient at every evaluation).
    #[arg(long, default_value = "fast")]
    pub(crate) girl_mode: String,
    /// Evaluation cap of the paper-faithful GIRL search.
    #[arg(long, default_value_t = girl_solve::DEFAULT_MAX_EVALUATIONS)]
    pub(crate) max_evals: usize,
    /// Confidence δ of the data-driven Theorem 2 bound (the bound holds with probability 1 − δ).
    #[arg(long, default_value_t = girl_solve::DEFAULT_CONFIDENCE_DELTA)]
    pub(crate) delta: f64,
    /// Print the results record (JSON) on stdout.
    #[arg(long)]
    pub(crate) json: bool,
}

const SOLVERS: &str = "expected pgirl, girl or sigma-girl";

/// `--covariance`, which only Σ-GIRL uses.
fn covariance_from_args(a: &FitArgs) -> CliResult<CovarianceEstimator> {
    match &a.covariance {
        None => Ok(CovarianceEstimator::Sample),
        Some(_) if a.solver != "sigma-girl" => {
            Err("--covariance applies only to --solver sigma-girl".into())
        }
        Some(text) => parse_covariance(text),
    }
}

/// `sample`, `diagonal` or `ledoit-wolf`.
pub(crate) fn parse_covariance(text: &str) -> CliResult<CovarianceEstimator> {
    text.parse::<CovarianceEstimator>().map_err(|_| {
        format!("unknown --covariance '{text}' (expected sample, diagonal or ledoit-wolf)").into()
    })
}

/// The solver the arguments ask for; `mu` is computed only for `max-expert-value`, which needs
/// demonstrations (`data`).
fn solver_from_args(a: &FitArgs, data: Option<(&girl_mdp::Dataset, f64)>) -> CliResult<Solver> {
    let reestimate = match a.girl_mode.as_str() {
        "fast" => false,
        "reestimate" => true,
        other => {
            return Err(
                format!("unknown --girl-mode '{other}' (expected fast or reestimate)").into(),
            );
        }
    };
    match a.solver.as_str() {
        "pgirl" | "sigma-girl" if reestimate => {
            Err("--girl-mode reestimate needs --solver girl".into())
        }
        "sigma-girl" => Ok(SigmaGirl::new().covariance(covariance_from_args(a)?).into()),
        "pgirl" => {
            let selection = match a.selection.as_str() {
                "sparsest" => NullSpaceSelection::Sparsest,
                "max-expert-value" => {
                    let Some((data, gamma)) = data else {
                        return Err("--selection max-expert-value needs demonstrations (the \
                                    expert's feature expectations), not --gradients"
                            .into());
                    };
                    NullSpaceSelection::MaxExpertValue {
                        mu: girl_solve::expert_feature_expectations(data, gamma).map_err(
                            |source| CliError::Solve {
                                demos: source_name(a),
                                source,
                            },
                        )?,
                    }
                }
                other => {
                    return Err(format!(
                        "unknown --selection '{other}' (expected sparsest or max-expert-value)"
                    )
                    .into());
                }
            };
            Ok(girl_solve::Pgirl::new().selection(selection).into())
        }
        "girl" if reestimate && a.gradients.is_some() => Err(
            "--girl-mode reestimate re-estimates the gradient from demonstrations at every \
             evaluation; with --gradients use --girl-mode fast"
                .into(),
        ),
        "girl" if reestimate => Ok(Solver::GeneralGirl {
            max_evaluations: a.max_evals,
        }),
        "girl" => Ok(girl_solve::Girl::new().into()),
        other => Err(format!("unknown solver '{other}' ({SOLVERS})").into()),
    }
}

/// The input file named in messages: the demonstrations or the gradient samples.
fn source_name(a: &FitArgs) -> String {
    a.demos
        .as_ref()
        .or(a.gradients.as_ref())
        .map(|p| p.display().to_string())
        .unwrap_or_default()
}

pub(crate) fn fit_command(a: &FitArgs) -> CliResult<()> {
    if let Some(path) = &a.gradients {
        return fit_gradients(a, path);
    }
    let (Some(demos_path), Some(policy_path), Some(estimator)) =
        (&a.demos, &a.policy, &a.estimator)
    else {
        return Err("--demos, --policy and --estimator are required without --gradients".into());
    };
    let estimator = parse_estimator(estimator)?;
    if !matches!(a.solver.as_str(), "pgirl" | "girl" | "sigma-girl") {
        return Err(format!("unknown solver '{}' ({SOLVERS})", a.solver).into());
    }
    covariance_from_args(a)?;
    if a.max_evals == 0 {
        return Err("--max-evals must be at least 1".into());
    }
    if !(a.delta > 0.0 && a.delta < 1.0) {
        return Err(format!("--delta must be in (0, 1), got {}", a.delta).into());
    }
    if let Some(g) = a.gamma {
        crate::common::check_gamma(g)?;
    }
    // A spinner on stderr; indicatif hides it when stderr is not a terminal.
    let spinner = indicatif::ProgressBar::new_spinner();
    spinner.enable_steady_tick(std::time::Duration::from_millis(120));
    spinner.set_message("loading demonstrations");
    let t_load = Instant::now();
    // load_demos draws its own byte-progress bar: the spinner waits meanwhile.
    let demos = spinner.suspend(|| load_demos(demos_path))?;
    let load = t_load.elapsed().as_secs_f64();
    let (gamma, gamma_source) = resolve_gamma(a.gamma, demos_path, &demos)?;
    let data = &demos.data;
    let solver = solver_from_args(a, Some((data, gamma)))?;

    spinner.set_message("building the policy");
    let t_policy = Instant::now();
    let built = load_policy(policy_path, data, demos_path)?;
    let policy_fit = t_policy.elapsed().as_secs_f64();

    spinner.set_message("solving");
    let mut solution = with_policy!(&built.policy, p => IrlProblem::new(data, p, estimator, gamma)
        .confidence_delta(a.delta)
        .solve(solver))
    .map_err(|source| {
        let non_finite = source.is_non_finite();
        let demos = demos_path.display().to_string();
        let error = CliError::Solve { demos, source };
        blame_policy(error, non_finite, &built, data, policy_path)
    })?;
    spinner.finish_and_clear();
    solution.timing.load = Some(load);
    solution.timing.policy_fit = Some(policy_fit);
    for w in &solution.warnings {
        warn(w);
    }
    if a.json {
        print_json(&FitRecord::new(
            &solution,
            gamma_source,
            &built.spec,
            built.fit.as_ref(),
        ))
    } else {
        let mut o = String::new();
        let _ = writeln!(
            o,
            "{} with estimator {} on {} episodes ({} steps), gamma = {} ({})",
            mode_name(&solution),
            estimator.short_name(),
            solution.n_episodes,
            data.total_steps(),
            gamma,
            describe_gamma_source(gamma_source)
        );
        describe_policy(&mut o, &built, policy_path);
        describe(&mut o, &solution, a, Some(built.fit.is_some()));
        print_out(&o)
    }
}

/// `girl fit --gradients FILE`: the samples' mean is `D`, no demonstrations or policy.
fn fit_gradients(a: &FitArgs, path: &std::path::Path) -> CliResult<()> {
    if !matches!(a.solver.as_str(), "pgirl" | "girl" | "sigma-girl") {
        return Err(format!("unknown solver '{}' ({SOLVERS})", a.solver).into());
    }
    covariance_from_args(a)?;
    if !(a.delta > 0.0 && a.delta < 1.0) {
        return Err(format!("--delta must be in (0, 1), got {}", a.delta).into());
    }
    let solver = solver_from_args(a, None)?;
    let t_load = Instant::now();
    let samples = crate::cluster::load_gradients(path)?;
    let load = t_load.elapsed().as_secs_f64();
    let name = path.display().to_string();
    let mut solution = GradientProblem::new(&samples)
        .confidence_delta(a.delta)
        .solve(solver)
        .map_err(|source| CliError::Solve {
            demos: name.clone(),
            source,
        })?;
    solution.timing.load = Some(load);
    for w in &solution.warnings {
        warn(w);
    }
    if a.json {
        print_json(&GradientFitRecord::new(&solution, &name))
    } else {
        let mut o = String::new();
        let _ = writeln!(
            o,
            "{} on {} per-episode gradient samples from {name} (d = {} policy parameters, q = {} \
             reward features; no estimator or discount: D is the samples' mean)",
            mode_name(&solution),
            solution.n_episodes,
            samples.n_params(),
            samples.n_features(),
        );
        describe(&mut o, &solution, a, None);
        print_out(&o)
    }
}

fn mode_name(s: &IrlSolution) -> &'static str {
    match (&s.algorithm, &s.diagnostics) {
        (Algorithm::Girl, SolverDiagnostics::GeneralGirl { .. }) => "girl (paper-faithful)",
        (Algorithm::Girl, _) => "girl (fast, on the cached Jacobian)",
        (Algorithm::SigmaGirl, _) => "sigma-girl",
        (alg, _) => alg.name(),
    }
}

fn describe_policy(
    o: &mut String,
    built: &girl_policy::spec::BuiltPolicy,
    policy_path: &std::path::Path,
) {
    match &built.fit {
        Some(f) => {
            let _ = writeln!(
                o,
                "policy: theta fitted by maximum likelihood (log-likelihood {:.6}, {} iteration{}, {})",
                f.log_likelihood,
                f.iterations,
                if f.iterations == 1 { "" } else { "s" },
                if f.converged {
                    "converged"
                } else {
                    "NOT converged"
                }
            );
        }
        None => {
            let _ = writeln!(o, "policy: theta as given in {}", policy_path.display());
        }
    }
}

/// Σ-GIRL's χ² test in words (docs/method.md §11.3).
fn describe_sigma(o: &mut String, d: &girl_solve::SigmaGirlDiagnostics) {
    let shrink = d
        .shrinkage
        .map(|rho| format!(", shrinkage intensity {rho:.3}"))
        .unwrap_or_default();
    let _ = writeln!(
        o,
        "Σ-GIRL statistic T = {:.6} (covariance of vec(D): {}{shrink}; {} starts, best of them \
         kept)",
        d.statistic,
        d.covariance,
        d.starts.len()
    );
    match (d.test.p_value, &d.test.not_applicable) {
        (Some(p), _) => {
            let verdict = if p < 0.05 {
                "the gradients are unlikely if the expert is optimal for a reward in the span of \
                 the kept features: rejected at the 5% level"
            } else {
                "no evidence at the 5% level against the expert being optimal for a reward in \
                 the span of the kept features"
            };
            let _ = writeln!(
                o,
                "chi-square test with {} degree{} of freedom: p-value {p:.4}; {verdict}",
                d.test.dof,
                if d.test.dof == 1 { "" } else { "s" }
            );
        }
        (None, reason) => {
            let _ = writeln!(
                o,
                "chi-square test: not applicable ({})",
                reason.as_deref().unwrap_or("no reason given")
            );
        }
    }
}

/// The human-readable report of a solution: weights, dropped features, the solver's notes, the
/// bound and the timings (`policy_fitted`: whether θ was fitted, `None` without a policy).
fn describe(o: &mut String, s: &IrlSolution, a: &FitArgs, policy_fitted: Option<bool>) {
    let _ = writeln!(o, "{:>8} {:>12}", "feature", "weight");
    for (i, w) in s.weights.iter().enumerate() {
        let _ = writeln!(o, "{:>8} {:>12.6}", format!("phi{i}"), w);
    }
    if s.dropped.is_empty() {
        let _ = writeln!(o, "no feature dropped by pre-processing");
    } else {
        let _ = writeln!(o, "dropped (weight 0):");
        for d in &s.dropped {
            let _ = writeln!(o, "  phi{}: {}", d.index, d.reason);
        }
    }
    match &s.diagnostics {
        SolverDiagnostics::Pgirl(d) => {
            if d.projected {
                let _ = writeln!(
                    o,
                    "note: the null vector had entries of both signs; the negative ones were \
                     clipped to 0 (docs/method.md §4.6)"
                );
            }
            if d.null_space_dim > 1 {
                let _ = writeln!(
                    o,
                    "note: the null space has dimension {}; one member was selected \
                     (docs/method.md §4.5){}",
                    d.null_space_dim,
                    if d.rank_limited_by_episodes == Some(true) {
                        ", and there are fewer episodes than the rank needs"
                    } else {
                        ""
                    }
                );
            }
        }
        SolverDiagnostics::SigmaGirl(d) => describe_sigma(o, d),
        SolverDiagnostics::GeneralGirl {
            diagnostics,
            max_evaluations,
            ..
        } if diagnostics.cap_hit => {
            let _ = writeln!(
                o,
                "note: the search stopped at its cap of {max_evaluations} evaluations"
            );
        }
        _ => {}
    }
    let confidence = 100.0 * (1.0 - a.delta);
    match &s.error_bound {
        Ok(DataDrivenBound {
            bound,
            informative: true,
            epsilon_bar,
            inradius,
            ..
        }) => {
            let _ = writeln!(
                o,
                "Theorem 2 bound on ||w_E - w||_2 (confidence {confidence:.0}%): {bound:.4} \
                 (informative: error radius {epsilon_bar:.3e} < inradius {inradius:.3e})"
            );
        }
        Ok(b) => {
            let why = if b.degenerate {
                "the gradients' simplex is degenerate".to_string()
            } else {
                format!(
                    "the error radius {:.3e} is not below the inradius {:.3e}",
                    b.epsilon_bar, b.inradius
                )
            };
            let _ = writeln!(
                o,
                "Theorem 2 bound on ||w_E - w||_2 (confidence {confidence:.0}%): {:.4}, the \
                 trivial sqrt(2) (the diameter of the simplex; not informative: {why})",
                b.bound
            );
        }
        Err(BoundUnavailable::SingleFeature) => {
            let _ = writeln!(
                o,
                "Theorem 2 bound: none ({})",
                BoundUnavailable::SingleFeature
            );
        }
        Err(why) => {
            let _ = writeln!(o, "Theorem 2 bound: unavailable ({why})");
        }
    }
    let t = &s.timing;
    let policy = match policy_fitted {
        Some(fitted) => format!(
            ", policy {} {}",
            if fitted { "fit" } else { "build" },
            format_seconds(t.policy_fit.unwrap_or(0.0))
        ),
        None => String::new(),
    };
    let _ = writeln!(
        o,
        "time: load {}{policy}, gradient {}, solve {} (pre-processing {}, bound {})",
        format_seconds(t.load.unwrap_or(0.0)),
        format_seconds(t.gradient),
        format_seconds(t.solve),
        format_seconds(t.preprocess),
        format_seconds(t.bound)
    );
}
