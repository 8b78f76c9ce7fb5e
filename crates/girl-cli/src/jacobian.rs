//! `girl jacobian`: the per-feature policy-gradient Jacobian D with its standard errors.

use std::path::PathBuf;

use clap::Args;
use serde_json::json;

use crate::common::{
    CliResult, check_gamma, format_row, load_demos, load_policy, matrix_rows, parse_estimator,
};

#[derive(Args, Debug)]
pub(crate) struct JacobianArgs {
    /// Demonstrations (.csv or .npz).
    #[arg(long)]
    pub(crate) demos: PathBuf,
    /// Policy file (JSON); without "theta" the parameters are fitted by maximum likelihood.
    #[arg(long)]
    pub(crate) policy: PathBuf,
    /// Estimator: r, rb, g, gb or enac.
    #[arg(long)]
    pub(crate) estimator: String,
    /// Discount factor γ in (0, 1].
    #[arg(long, default_value_t = 0.9, allow_hyphen_values = true)]
    pub(crate) gamma: f64,
    /// Print JSON on stdout.
    #[arg(long)]
    pub(crate) json: bool,
}

pub(crate) fn jacobian_command(a: &JacobianArgs) -> CliResult<()> {
    check_gamma(a.gamma)?;
    let estimator = parse_estimator(&a.estimator)?;
    let data = load_demos(&a.demos)?;
    let built = load_policy(&a.policy, &data)?;
    let est =
        with_policy!(&built.policy, p => girl_gradient::estimate(estimator, &data, p, a.gamma))
            .map_err(|e| format!("{}: {e}", a.demos.display()))?;
    for w in &est.warnings {
        eprintln!("warning: {w}");
    }
    if a.json {
        println!(
            "{}",
            json!({
                "jacobian": matrix_rows(&est.jacobian),
                "stderr": est.stderr.as_ref().map(matrix_rows),
                "n_episodes": est.n_episodes,
                "estimator": estimator.short_name(),
            })
        );
    } else {
        println!(
            "{} episodes, estimator {}; rows = policy parameters, columns = reward features",
            est.n_episodes,
            estimator.short_name()
        );
        println!("jacobian:");
        for row in matrix_rows(&est.jacobian) {
            println!("{}", format_row(&row));
        }
        if let Some(se) = &est.stderr {
            println!("standard errors:");
            for row in matrix_rows(se) {
                println!("{}", format_row(&row));
            }
        }
    }
    Ok(())
}
