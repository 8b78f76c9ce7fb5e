//! Helpers shared by the subcommands: the error type, loading files, the discount, checking
//! arguments, formatting numbers, printing.

use std::fs::File;
use std::io::{BufReader, Write};
use std::path::{Path, PathBuf};

use faer::Mat;
use girl_gradient::Estimator;
use girl_mdp::Dataset;
use girl_mdp::formats::{FormatError, read_demonstrations_csv, read_npz_demonstrations};
use girl_policy::spec::{BuiltPolicy, PolicyFileError, PolicySpec};
use serde::Serialize;

/// Everything a subcommand can fail with. `Display` is the message the user sees after
/// `error: `; the wrapped library error stays reachable through `source()`.
#[derive(Debug, thiserror::Error)]
pub(crate) enum CliError {
    /// A file could not be opened or read.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// Writing the output on stdout failed (a full disk, a closed pipe).
    #[error("writing the output: {0}")]
    Output(#[source] std::io::Error),
    /// Malformed demonstrations (the message names file, line and column).
    #[error(transparent)]
    Demonstrations(#[from] FormatError),
    /// A malformed policy file, or one that does not fit the demonstrations.
    #[error(transparent)]
    PolicyFile(#[from] PolicyFileError),
    /// The gradient estimation on the demonstrations failed.
    #[error("{demos}: {source}")]
    Gradient {
        /// The demonstrations file.
        demos: String,
        /// The cause.
        source: girl_gradient::GradientError,
    },
    /// The IRL problem could not be solved.
    #[error("{demos}: {source}")]
    Solve {
        /// The demonstrations file.
        demos: String,
        /// The cause.
        source: girl_solve::SolveError,
    },
    /// No discount was given and the demonstrations carry none.
    #[error(
        "no discount for {demos}: pass --gamma (in (0, 1]), or put \"gamma\" in a meta.json \
         next to the demonstrations (girl simulate writes one), or a scalar `gamma` array in \
         the .npz"
    )]
    MissingGamma {
        /// The demonstrations file.
        demos: String,
    },
    /// A `meta.json` next to the demonstrations is malformed.
    #[error("{}: {message}", path.display())]
    Meta {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// JSON output could not be produced.
    #[error("serializing the output: {0}")]
    Json(#[from] serde_json::Error),
    /// An invalid argument value, or any other message.
    #[error("{0}")]
    Message(String),
}

impl From<String> for CliError {
    fn from(message: String) -> Self {
        CliError::Message(message)
    }
}

impl From<&str> for CliError {
    fn from(message: &str) -> Self {
        CliError::Message(message.to_string())
    }
}

pub(crate) type CliResult<T> = Result<T, CliError>;

/// Runs `$e` with `$p` bound to the concrete policy inside a `LoadedPolicy`, so the estimators
/// are monomorphized for it (no per-step dispatch).
macro_rules! with_policy {
    ($loaded:expr, $p:ident => $e:expr) => {
        match $loaded {
            girl_policy::spec::LoadedPolicy::Gaussian($p) => $e,
            girl_policy::spec::LoadedPolicy::Gibbs($p) => $e,
        }
    };
}

pub(crate) fn check_gamma(gamma: f64) -> CliResult<()> {
    girl_mdp::Discount::new(gamma)
        .map(|_| ())
        .map_err(|e| e.renamed("--gamma").to_string().into())
}

pub(crate) fn check_simplex(weights: &[f64], dim: usize) -> CliResult<()> {
    if weights.len() != dim {
        return Err(format!("--weights has {} entries but --dim is {dim}", weights.len()).into());
    }
    if let Some(w) = weights.iter().find(|w| !w.is_finite() || **w < 0.0) {
        return Err(format!(
            "--weights must be on the simplex (non-negative, summing to 1); found {w}"
        )
        .into());
    }
    let sum: f64 = weights.iter().sum();
    if (sum - 1.0).abs() > 1e-9 {
        return Err(
            format!("--weights must be on the simplex (summing to 1); they sum to {sum}").into(),
        );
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

/// A duration in seconds with a unit that keeps three significant digits readable.
pub(crate) fn format_seconds(s: f64) -> String {
    if s >= 1.0 {
        format!("{s:.2} s")
    } else if s >= 1e-3 {
        format!("{:.2} ms", s * 1e3)
    } else {
        format!("{:.0} µs", s * 1e6)
    }
}

pub(crate) fn write_out(path: &Path, contents: &str) -> CliResult<()> {
    std::fs::write(path, contents).map_err(|source| CliError::Io {
        path: path.to_path_buf(),
        source,
    })
}

/// Writes `text` on stdout in one piece; a failure is an error, not a panic.
pub(crate) fn print_out(text: &str) -> CliResult<()> {
    let mut out = std::io::stdout().lock();
    out.write_all(text.as_bytes())
        .and_then(|()| out.flush())
        .map_err(CliError::Output)
}

/// `value` as pretty JSON and a newline on stdout.
pub(crate) fn print_json<T: Serialize + ?Sized>(value: &T) -> CliResult<()> {
    let mut text = serde_json::to_string_pretty(value)?;
    text.push('\n');
    print_out(&text)
}

/// Demonstrations and the discount stored with them, if any.
pub(crate) struct Demonstrations {
    pub(crate) data: Dataset,
    /// A scalar `gamma` array in an `.npz`.
    pub(crate) npz_gamma: Option<f64>,
}

/// Reads demonstrations, choosing the format by extension (`.npz`, otherwise CSV).
pub(crate) fn load_demos(path: &Path) -> CliResult<Demonstrations> {
    let name = path.display().to_string();
    let file = File::open(path).map_err(|source| CliError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let is_npz = path
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("npz"));
    Ok(if is_npz {
        let d = read_npz_demonstrations(BufReader::new(file), &name)?;
        Demonstrations {
            data: d.dataset,
            npz_gamma: d.gamma,
        }
    } else {
        Demonstrations {
            data: read_demonstrations_csv(BufReader::new(file), &name)?,
            npz_gamma: None,
        }
    })
}

/// Where the discount came from (`gamma_source` in the JSON records).
#[derive(Debug, Clone, Serialize, PartialEq)]
#[serde(rename_all = "snake_case")]
pub(crate) enum GammaSource {
    /// `--gamma`.
    Flag,
    /// `gamma` in the `meta.json` next to the demonstrations.
    MetaJson,
    /// The `.npz`'s scalar `gamma`.
    Npz,
}

impl GammaSource {
    pub(crate) fn describe(&self) -> &'static str {
        match self {
            GammaSource::Flag => "from --gamma",
            GammaSource::MetaJson => "from meta.json",
            GammaSource::Npz => "from the .npz",
        }
    }
}

/// `gamma` in the `meta.json` next to `demos`, if that file exists and has one.
fn meta_gamma(demos: &Path) -> CliResult<Option<f64>> {
    let path = demos
        .parent()
        .unwrap_or_else(|| Path::new("."))
        .join("meta.json");
    let text = match std::fs::read_to_string(&path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(source) => return Err(CliError::Io { path, source }),
    };
    let meta: serde_json::Value = serde_json::from_str(&text).map_err(|e| CliError::Meta {
        path: path.clone(),
        message: format!("not valid JSON: {e}"),
    })?;
    match meta.get("gamma") {
        None | Some(serde_json::Value::Null) => Ok(None),
        Some(v) => match v.as_f64() {
            Some(g) if g > 0.0 && g <= 1.0 => Ok(Some(g)),
            _ => Err(CliError::Meta {
                path,
                message: format!("\"gamma\" must be a number in (0, 1], found {v}"),
            }),
        },
    }
}

/// The discount: `--gamma` if given, else the one stored with the demonstrations (the
/// `.npz`'s scalar `gamma`, or `gamma` in `meta.json` next to the demonstrations file). Both
/// stored values must agree. When `--gamma` disagrees with a stored value, `--gamma` is used
/// and a warning says so on stderr. Without any, the error says where γ can come from.
pub(crate) fn resolve_gamma(
    flag: Option<f64>,
    demos_path: &Path,
    demos: &Demonstrations,
) -> CliResult<(f64, GammaSource)> {
    let meta = meta_gamma(demos_path)?;
    let stored = match (demos.npz_gamma, meta) {
        (Some(a), Some(b)) if a != b => {
            return Err(format!(
                "{}: the .npz says gamma = {a} but meta.json next to it says {b}; pass --gamma",
                demos_path.display()
            )
            .into());
        }
        (Some(a), _) => Some((a, GammaSource::Npz)),
        (None, Some(b)) => Some((b, GammaSource::MetaJson)),
        (None, None) => None,
    };
    match (flag, stored) {
        (Some(g), stored) => {
            check_gamma(g)?;
            if let Some((s, source)) = stored
                && s != g
            {
                eprintln!(
                    "warning: --gamma {g} differs from the discount stored with the \
                     demonstrations ({s}, {}); using --gamma",
                    source.describe().trim_start_matches("from ")
                );
            }
            Ok((g, GammaSource::Flag))
        }
        (None, Some(stored)) => Ok(stored),
        (None, None) => Err(CliError::MissingGamma {
            demos: demos_path.display().to_string(),
        }),
    }
}

pub(crate) fn load_policy_spec(path: &Path) -> CliResult<PolicySpec> {
    let name = path.display().to_string();
    let file = File::open(path).map_err(|source| CliError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    Ok(PolicySpec::from_reader(BufReader::new(file), &name)?)
}

pub(crate) fn load_policy(path: &Path, data: &Dataset) -> CliResult<BuiltPolicy> {
    let spec = load_policy_spec(path)?;
    Ok(spec.build(data, &path.display().to_string())?)
}

pub(crate) fn parse_estimator(text: &str) -> CliResult<Estimator> {
    text.parse::<Estimator>().map_err(|_| {
        format!("unknown estimator '{text}' (expected one of r, rb, g, gb, enac)").into()
    })
}
