//! Helpers shared by the subcommands: loading files, checking arguments, formatting numbers.

use std::fs::File;
use std::io::BufReader;
use std::path::Path;

use faer::Mat;
use girl_experiments::policy_file::{BuiltPolicy, PolicySpec};
use girl_gradient::Estimator;
use girl_mdp::Dataset;
use girl_mdp::formats::{read_demonstrations_csv, read_demonstrations_npz};

pub(crate) type CliResult<T> = Result<T, String>;

/// Runs `$e` with `$p` bound to the concrete policy inside a `LoadedPolicy` (the policy
/// traits have generic methods, so there is no `dyn DifferentiablePolicy`).
macro_rules! with_policy {
    ($loaded:expr, $p:ident => $e:expr) => {
        match $loaded {
            girl_experiments::policy_file::LoadedPolicy::Gaussian($p) => $e,
            girl_experiments::policy_file::LoadedPolicy::Gibbs($p) => $e,
        }
    };
}

pub(crate) fn check_gamma(gamma: f64) -> CliResult<()> {
    if gamma > 0.0 && gamma <= 1.0 {
        Ok(())
    } else {
        Err(format!("--gamma must be in (0, 1], got {gamma}"))
    }
}

pub(crate) fn check_simplex(weights: &[f64], dim: usize) -> CliResult<()> {
    if weights.len() != dim {
        return Err(format!(
            "--weights has {} entries but --dim is {dim}",
            weights.len()
        ));
    }
    if let Some(w) = weights.iter().find(|w| !w.is_finite() || **w < 0.0) {
        return Err(format!(
            "--weights must be on the simplex (non-negative, summing to 1); found {w}"
        ));
    }
    let sum: f64 = weights.iter().sum();
    if (sum - 1.0).abs() > 1e-9 {
        return Err(format!(
            "--weights must be on the simplex (summing to 1); they sum to {sum}"
        ));
    }
    Ok(())
}

pub(crate) fn matrix_rows(m: &Mat<f64>) -> Vec<Vec<f64>> {
    (0..m.nrows())
        .map(|i| (0..m.ncols()).map(|j| m[(i, j)]).collect())
        .collect()
}

pub(crate) fn format_row(values: &[f64]) -> String {
    values
        .iter()
        .map(|v| format!("{v:>14.6e}"))
        .collect::<Vec<_>>()
        .join(" ")
}

pub(crate) fn write_out(path: &Path, contents: &str) -> CliResult<()> {
    std::fs::write(path, contents).map_err(|e| format!("{}: {e}", path.display()))
}

/// Reads demonstrations, choosing the format by extension (`.npz`, otherwise CSV).
pub(crate) fn load_demos(path: &Path) -> CliResult<Dataset> {
    let name = path.display().to_string();
    let file = File::open(path).map_err(|e| format!("{name}: {e}"))?;
    let is_npz = path
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("npz"));
    let result = if is_npz {
        read_demonstrations_npz(BufReader::new(file), &name)
    } else {
        read_demonstrations_csv(BufReader::new(file), &name)
    };
    result.map_err(|e| e.to_string())
}

pub(crate) fn load_policy_spec(path: &Path) -> CliResult<PolicySpec> {
    let name = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|e| format!("{name}: {e}"))?;
    PolicySpec::from_json(&text, &name).map_err(|e| e.to_string())
}

pub(crate) fn load_policy(path: &Path, data: &Dataset) -> CliResult<BuiltPolicy> {
    let spec = load_policy_spec(path)?;
    spec.build(data, &path.display().to_string())
        .map_err(|e| e.to_string())
}

pub(crate) fn parse_estimator(text: &str) -> CliResult<Estimator> {
    text.parse::<Estimator>()
        .map_err(|_| format!("unknown estimator '{text}' (expected one of r, rb, g, gb, enac)"))
}
