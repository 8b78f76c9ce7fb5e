//! `girl jacobian`: the per-feature policy-gradient Jacobian D with its standard errors
//! (`girl_gradient::estimate`; JSON: its serialization plus the discount and its source).

use std::fmt::Write as _;
use std::path::PathBuf;

use clap::Args;
use girl_solve::record::JacobianRecord;

use crate::common::{
    CliError, CliResult, blame_policy, describe_gamma_source, format_row, load_demos, load_policy,
    matrix_rows, parse_estimator, print_json, print_out, resolve_gamma,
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
    /// Discount factor γ in (0, 1]. Required unless the demonstrations carry it (see `girl fit
    /// --help`).
    #[arg(long, allow_hyphen_values = true)]
    pub(crate) gamma: Option<f64>,
    /// Print JSON on stdout.
    #[arg(long)]
    pub(crate) json: bool,
}

pub(crate) fn jacobian_command(a: &JacobianArgs) -> CliResult<()> {
    if let Some(g) = a.gamma {
        crate::common::check_gamma(g)?;
    }
    let estimator = parse_estimator(&a.estimator)?;
    let demos = load_demos(&a.demos)?;
    let (gamma, gamma_source) = resolve_gamma(a.gamma, &a.demos, &demos)?;
    let data = &demos.data;
    let built = load_policy(&a.policy, data, &a.demos)?;
    let est = with_policy!(&built.policy, p => girl_gradient::estimate(estimator, data, p, gamma))
        .map_err(|source| {
            let non_finite = source.is_non_finite();
            let demos = a.demos.display().to_string();
            let error = CliError::Gradient { demos, source };
            blame_policy(error, non_finite, &built, data, &a.policy)
        })?;
    for w in &est.warnings {
        crate::common::warn(w);
    }
    if a.json {
        return print_json(&JacobianRecord::new(&est, gamma, gamma_source));
    }
    let mut o = String::new();
    let _ = writeln!(
        o,
        "{} episodes, estimator {}, gamma = {} ({}); rows = policy parameters, columns = reward \
         features",
        est.n_episodes,
        estimator.short_name(),
        gamma,
        describe_gamma_source(gamma_source)
    );
    if built.fit.is_some() {
        let _ = writeln!(o, "policy: theta fitted by maximum likelihood");
    }
    let _ = writeln!(o, "jacobian:");
    for row in matrix_rows(&est.jacobian) {
        let _ = writeln!(o, "{}", format_row(&row));
    }
    if let Some(se) = &est.stderr {
        let _ = writeln!(o, "standard errors:");
        for row in matrix_rows(se) {
            let _ = writeln!(o, "{}", format_row(&row));
        }
    }
    print_out(&o)
}
