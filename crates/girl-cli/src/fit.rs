//! `girl fit`: reward weights from demonstrations. Parses the arguments, loads the files, calls
//! `girl_solve::IrlProblem::solve` and prints its `IrlSolution` (JSON: its serialization plus
//! the policy, the discount's source and the version; text: the same in words).

use std::fmt::Write as _;
use std::path::PathBuf;
use std::time::Instant;

use clap::Args;
use girl_policy::spec::{FitInfo, PolicySpec};
use girl_solve::{
    Algorithm, BoundUnavailable, DataDrivenBound, IrlProblem, IrlSolution, NullSpaceSelection,
    Solver, SolverDiagnostics,
};
use serde::Serialize;

use crate::common::{
    CliError, CliResult, GammaSource, format_seconds, load_demos, load_policy, parse_estimator,
    print_json, print_out, resolve_gamma,
};

#[derive(Args, Debug)]
pub(crate) struct FitArgs {
    /// Demonstrations (.csv or .npz).
    #[arg(long)]
    pub(crate) demos: PathBuf,
    /// Policy file (JSON); without "theta" the parameters are fitted by maximum likelihood.
    #[arg(long)]
    pub(crate) policy: PathBuf,
    /// Estimator: r, rb, g, gb or enac.
    #[arg(long)]
    pub(crate) estimator: String,
    /// Solver: pgirl or girl.
    #[arg(long, default_value = "pgirl")]
    pub(crate) solver: String,
    /// Discount factor γ in (0, 1]. Required unless the demonstrations carry it: "gamma" in a
    /// meta.json next to them (girl simulate writes one) or a scalar `gamma` in the .npz. When
    /// both are present and differ, --gamma is used with a warning.
    #[arg(long, allow_hyphen_values = true)]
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

/// The results record of `girl fit --json` (docs/formats.md): the library's solution with the
/// policy that was used and where γ came from.
#[derive(Serialize)]
struct FitRecord<'a> {
    #[serde(flatten)]
    solution: &'a IrlSolution,
    gamma_source: &'a GammaSource,
    policy: &'a PolicySpec,
    policy_fit: Option<&'a FitInfo>,
    version: &'static str,
}

/// The solver the arguments ask for; `mu` is computed only for `max-expert-value`.
fn solver_from_args(a: &FitArgs, data: &girl_mdp::Dataset, gamma: f64) -> CliResult<Solver> {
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
        "pgirl" if reestimate => Err("--girl-mode reestimate needs --solver girl".into()),
        "pgirl" => {
            let selection = match a.selection.as_str() {
                "sparsest" => NullSpaceSelection::Sparsest,
                "max-expert-value" => NullSpaceSelection::MaxExpertValue {
                    mu: girl_solve::expert_feature_expectations(data, gamma).map_err(|source| {
                        CliError::Solve {
                            demos: a.demos.display().to_string(),
                            source,
                        }
                    })?,
                },
                other => {
                    return Err(format!(
                        "unknown --selection '{other}' (expected sparsest or max-expert-value)"
                    )
                    .into());
                }
            };
            Ok(girl_solve::Pgirl::new().selection(selection).into())
        }
        "girl" if reestimate => Ok(Solver::GeneralGirl {
            max_evaluations: a.max_evals,
        }),
        "girl" => Ok(girl_solve::Girl::new().into()),
        other => Err(format!("unknown solver '{other}' (expected pgirl or girl)").into()),
    }
}

pub(crate) fn fit_command(a: &FitArgs) -> CliResult<()> {
    let estimator = parse_estimator(&a.estimator)?;
    if !matches!(a.solver.as_str(), "pgirl" | "girl") {
        return Err(format!("unknown solver '{}' (expected pgirl or girl)", a.solver).into());
    }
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
    let demos = load_demos(&a.demos)?;
    let load = t_load.elapsed().as_secs_f64();
    let (gamma, gamma_source) = resolve_gamma(a.gamma, &a.demos, &demos)?;
    let data = &demos.data;
    let solver = solver_from_args(a, data, gamma)?;

    spinner.set_message("building the policy");
    let t_policy = Instant::now();
    let built = load_policy(&a.policy, data)?;
    let policy_fit = t_policy.elapsed().as_secs_f64();

    spinner.set_message("solving");
    let mut solution = with_policy!(&built.policy, p => IrlProblem::new(data, p, estimator, gamma)
        .confidence_delta(a.delta)
        .solve(solver))
    .map_err(|source| CliError::Solve {
        demos: a.demos.display().to_string(),
        source,
    })?;
    spinner.finish_and_clear();
    solution.timing.load = Some(load);
    solution.timing.policy_fit = Some(policy_fit);
    for w in &solution.warnings {
        eprintln!("warning: {w}");
    }
    if a.json {
        print_json(&FitRecord {
            solution: &solution,
            gamma_source: &gamma_source,
            policy: &built.spec,
            policy_fit: built.fit.as_ref(),
            version: env!("CARGO_PKG_VERSION"),
        })
    } else {
        print_out(&describe(&solution, &gamma_source, &built, a))
    }
}

/// The human-readable report: what the JSON says in flags, in words.
fn describe(
    s: &IrlSolution,
    gamma_source: &GammaSource,
    built: &girl_policy::spec::BuiltPolicy,
    a: &FitArgs,
) -> String {
    let mut o = String::new();
    let mode = match (&s.algorithm, &s.diagnostics) {
        (Algorithm::Girl, SolverDiagnostics::GeneralGirl { .. }) => "girl (paper-faithful)",
        (Algorithm::Girl, _) => "girl (fast, on the cached Jacobian)",
        (alg, _) => alg.name(),
    };
    let _ = writeln!(
        o,
        "{mode} with estimator {} on {} episodes ({} steps), gamma = {} ({})",
        s.estimator.short_name(),
        s.n_episodes,
        s.total_steps,
        s.gamma,
        gamma_source.describe()
    );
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
            let _ = writeln!(o, "policy: theta as given in {}", a.policy.display());
        }
    }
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
    let _ = writeln!(
        o,
        "time: load {}, policy {} {}, gradient {}, solve {} (pre-processing {}, bound {})",
        format_seconds(t.load.unwrap_or(0.0)),
        if built.fit.is_some() { "fit" } else { "build" },
        format_seconds(t.policy_fit.unwrap_or(0.0)),
        format_seconds(t.gradient),
        format_seconds(t.solve),
        format_seconds(t.preprocess),
        format_seconds(t.bound)
    );
    o
}
