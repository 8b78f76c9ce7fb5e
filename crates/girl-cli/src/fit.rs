//! `girl fit`: reward weights from demonstrations (PGIRL or GIRL) with diagnostics and the
//! Theorem 2 bound.

use std::path::PathBuf;
use std::time::Instant;

use clap::Args;
use faer::Mat;
use serde_json::{Value, json};

use crate::common::{
    CliResult, check_gamma, load_demos, load_policy, matrix_rows, parse_estimator,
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
    /// Discount factor γ in (0, 1].
    #[arg(long, default_value_t = 0.9, allow_hyphen_values = true)]
    pub(crate) gamma: f64,
    /// PGIRL's choice within a null space of dimension > 1 (q > d, few episodes): `sparsest`
    /// (the paper's ℓ½ member) or `max-expert-value` (maximize the expert's discounted feature
    /// expectation, settings.md §8).
    #[arg(long, default_value = "sparsest")]
    pub(crate) selection: String,
    /// GIRL mode: `fast` (QP on the cached Jacobian) or `reestimate` (paper-faithful search that
    /// re-estimates the gradient at every evaluation).
    #[arg(long, default_value = "fast")]
    pub(crate) girl_mode: String,
    /// Evaluation cap of the paper-faithful GIRL search.
    #[arg(long, default_value_t = 500)]
    pub(crate) max_evals: usize,
    /// Confidence δ of the data-driven Theorem 2 bound (the bound holds with probability 1 − δ).
    #[arg(long, default_value_t = girl_solve::DEFAULT_CONFIDENCE_DELTA)]
    pub(crate) delta: f64,
    /// Print the results record (JSON) on stdout.
    #[arg(long)]
    pub(crate) json: bool,
}

pub(crate) fn dropped_json(dropped: &[girl_solve::DroppedFeature]) -> Value {
    use girl_solve::DropReason;
    Value::Array(
        dropped
            .iter()
            .map(|f| {
                let (rule, extra) = match f.reason {
                    DropReason::ZeroInData => ("zero_in_data", json!({})),
                    DropReason::ConstantInData { value } => {
                        ("constant_in_data", json!({ "value": value }))
                    }
                    DropReason::LinearlyDependentInData { residual } => (
                        "linearly_dependent_in_data",
                        json!({ "residual": residual }),
                    ),
                    DropReason::ZeroGradient { relative_norm } => {
                        ("zero_gradient", json!({ "relative_norm": relative_norm }))
                    }
                    DropReason::ParallelGradient { kept, cosine } => (
                        "parallel_gradient",
                        json!({ "duplicate_of": kept, "cosine": cosine }),
                    ),
                    _ => ("other", json!({ "detail": format!("{:?}", f.reason) })),
                };
                let mut v = json!({ "index": f.index, "rule": rule });
                if let (Value::Object(m), Value::Object(e)) = (&mut v, extra) {
                    m.extend(e);
                }
                v
            })
            .collect(),
    )
}

pub(crate) fn branch_json(branch: &girl_solve::Branch) -> Value {
    use girl_solve::Branch;
    match branch {
        Branch::SingleFeature => json!({ "kind": "single_feature" }),
        Branch::UniqueNullVector => json!({ "kind": "unique_null_vector" }),
        Branch::MinNormDirection {
            smallest_singular_value,
        } => {
            json!({ "kind": "min_norm_direction", "smallest_singular_value": smallest_singular_value })
        }
        Branch::SparsestMember {
            mode,
            supports_evaluated,
            best_f,
        } => json!({
            "kind": "sparsest_member",
            "mode": format!("{mode:?}").to_lowercase(),
            "supports_evaluated": supports_evaluated,
            "best_f": best_f,
        }),
        Branch::MaxExpertValue {
            expert_value,
            lp_iterations,
        } => {
            json!({ "kind": "max_expert_value", "expert_value": expert_value, "lp_iterations": lp_iterations })
        }
        Branch::MaxExpertValueFallback { infeasibility } => {
            json!({ "kind": "max_expert_value_fallback", "infeasibility": infeasibility })
        }
        other => json!({ "kind": format!("{other:?}") }),
    }
}

pub(crate) fn fit_command(a: &FitArgs) -> CliResult<()> {
    check_gamma(a.gamma)?;
    let estimator = parse_estimator(&a.estimator)?;
    let solver = match a.solver.as_str() {
        "pgirl" | "girl" => a.solver.as_str(),
        other => return Err(format!("unknown solver '{other}' (expected pgirl or girl)")),
    };
    let reestimate = match a.girl_mode.as_str() {
        "fast" => false,
        "reestimate" => true,
        other => {
            return Err(format!(
                "unknown --girl-mode '{other}' (expected fast or reestimate)"
            ));
        }
    };
    if reestimate && solver != "girl" {
        return Err("--girl-mode reestimate needs --solver girl".into());
    }
    if a.max_evals == 0 {
        return Err("--max-evals must be at least 1".into());
    }
    if !(a.delta > 0.0 && a.delta < 1.0) {
        return Err(format!("--delta must be in (0, 1), got {}", a.delta));
    }
    // A spinner on stderr; indicatif hides it when stderr is not a terminal.
    let spinner = indicatif::ProgressBar::new_spinner();
    spinner.enable_steady_tick(std::time::Duration::from_millis(120));
    spinner.set_message("loading demonstrations");
    let t0 = Instant::now();
    let data = load_demos(&a.demos)?;
    let t_load = t0.elapsed().as_secs_f64();
    let t_mle = Instant::now();
    spinner.set_message("building the policy");
    let built = load_policy(&a.policy, &data)?;
    let t_fit_policy = t_mle.elapsed().as_secs_f64();

    let t1 = Instant::now();
    let est =
        with_policy!(&built.policy, p => girl_gradient::estimate(estimator, &data, p, a.gamma))
            .map_err(|e| format!("{}: {e}", a.demos.display()))?;
    let t_gradient = t1.elapsed().as_secs_f64();
    for w in &est.warnings {
        eprintln!("warning: {w}");
    }

    let t2 = Instant::now();
    let (weights, diagnostics, kept) = if solver == "pgirl" {
        let selection = match a.selection.as_str() {
            "sparsest" => girl_solve::NullSpaceSelection::Sparsest,
            "max-expert-value" => girl_solve::NullSpaceSelection::MaxExpertValue {
                mu: girl_solve::expert_feature_expectations(&data, a.gamma)
                    .map_err(|e| e.to_string())?,
            },
            other => {
                return Err(format!(
                    "unknown --selection '{other}' (expected sparsest or max-expert-value)"
                ));
            }
        };
        let r = girl_solve::Pgirl::new()
            .selection(selection)
            .solve_with_data(&est.jacobian, &data)
            .map_err(|e| e.to_string())?;
        let d = &r.diagnostics;
        let diag = json!({
            "kept": d.kept,
            "dropped": dropped_json(&d.dropped),
            "singular_values_d": d.singular_values_d,
            "singular_values_x": d.singular_values_x,
            "rank": d.rank,
            "rank_d": d.rank_d,
            "null_space_dim": d.null_space_dim,
            "residual_norm": d.residual_norm,
            "branch": branch_json(&d.branch),
            "projected": d.projected,
            "raw": d.raw,
            "rank_limited_by_episodes": d.rank_limited_by_episodes,
        });
        (r.weights.clone(), diag, d.kept.clone())
    } else if reestimate {
        let girl = girl_solve::GeneralGirl::new(estimator, a.gamma).max_evaluations(a.max_evals);
        let reward = girl_solve::LinearReward::of(&data);
        let r = with_policy!(&built.policy, p => girl.solve(&data, p, &reward))
            .map_err(|e| e.to_string())?;
        let d = &r.diagnostics;
        let diag = json!({
            "mode": "reestimate",
            "objective": r.objective,
            "evaluations": d.evaluations,
            "cap_hit": d.cap_hit,
            "max_evals": a.max_evals,
            "termination": format!("{:?}", d.termination),
            "gradient": r.gradient,
        });
        let all: Vec<usize> = (0..data.feature_dim()).collect();
        (r.weights.clone(), diag, all)
    } else {
        let r = girl_solve::Girl::new()
            .solve_with_data(&est.jacobian, &data)
            .map_err(|e| e.to_string())?;
        let d = &r.diagnostics;
        let diag = json!({
            "mode": "fast",
            "kept": d.kept,
            "dropped": dropped_json(&d.dropped),
            "objective": r.objective,
            "iterations": d.iterations,
            "termination": format!("{:?}", d.termination),
            "delta": d.delta,
            "gradient_norm": d.gradient_norm,
            "regularized": d.regularized,
        });
        (r.weights.clone(), diag, d.kept.clone())
    };
    let t_solve = t2.elapsed().as_secs_f64();
    spinner.finish_and_clear();

    // Theorem 2 on the kept features, with data-driven radii at confidence 1 − δ.
    let bound = est.covariance.as_ref().and_then(|cov| {
        let kept_cov: Vec<Mat<f64>> = kept.iter().map(|&r| cov[r].clone()).collect();
        let kept_d = Mat::from_fn(est.jacobian.nrows(), kept.len(), |i, j| {
            est.jacobian[(i, kept[j])]
        });
        let eps = girl_solve::data_driven_epsilon(&kept_cov, est.n_episodes, a.delta).ok()?;
        let b = girl_solve::error_bound(&kept_d, &eps).ok()?;
        Some(json!({
            "bound_l2": b.bound,
            "informative": b.informative,
            "epsilon_bar": b.epsilon_bar,
            "epsilons": eps,
            "inradius": b.inradius.radius,
            "degenerate": b.inradius.degenerate,
            "delta": a.delta,
            "assumptions": "expert optimal for a linear reward in these features; per-column \
                            gradient errors bounded by Markov's inequality with a union bound \
                            over the kept features (settings.md §6)",
        }))
    });

    let record = json!({
        "weights": weights,
        "algorithm": solver,
        "estimator": estimator.short_name(),
        "gamma": a.gamma,
        "n_episodes": est.n_episodes,
        "total_steps": data.total_steps(),
        "jacobian": matrix_rows(&est.jacobian),
        "stderr": est.stderr.as_ref().map(matrix_rows),
        "diagnostics": diagnostics,
        "error_bound": bound,
        "warnings": est.warnings,
        "policy": serde_json::to_value(&built.spec).map_err(|e| e.to_string())?,
        "policy_fit": built.fit.map(|f| json!({
            "log_likelihood": f.log_likelihood,
            "iterations": f.iterations,
            "converged": f.converged,
        })),
        "timing_s": {
            "load": t_load,
            "policy_fit": t_fit_policy,
            "gradient": t_gradient,
            "solve": t_solve,
        },
        "version": env!("CARGO_PKG_VERSION"),
    });
    if a.json {
        println!(
            "{}",
            serde_json::to_string_pretty(&record).map_err(|e| e.to_string())?
        );
    } else {
        println!(
            "{solver} with estimator {} on {} episodes ({} steps)",
            estimator.short_name(),
            est.n_episodes,
            data.total_steps()
        );
        println!("{:>8} {:>12}", "feature", "weight");
        for (i, w) in weights.iter().enumerate() {
            println!("{:>8} {:>12.6}", format!("phi{i}"), w);
        }
        if let Some(b) = &record["error_bound"].as_object() {
            println!(
                "Theorem 2 bound on ||w_E - w||_2 (confidence {:.0}%): {:.4}",
                100.0 * (1.0 - a.delta),
                b["bound_l2"].as_f64().unwrap_or(f64::NAN)
            );
        }
        println!(
            "time: load {:.3} s, gradient {:.3} s, solve {:.3} s",
            t_load, t_gradient, t_solve
        );
    }
    Ok(())
}
