//! Helpers shared by the subcommands: the error type, loading files, the discount, checking
//! arguments, formatting numbers, printing.

use std::fs::File;
use std::io::{BufReader, Read, Write};
use std::path::{Path, PathBuf};

use faer::Mat;
use girl_gradient::Estimator;
use girl_mdp::formats::{
    FormatError, read_demonstrations_csv_with_limit, read_npz_demonstrations_with_limit,
};
use girl_mdp::{Dataset, SizeLimit};
use girl_policy::spec::{BuiltPolicy, PolicyFileError, PolicySpec};
use serde::Serialize;
use serde_json::json;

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
    /// Writing the output on stdout failed (a full disk, a closed pipe). A closed pipe
    /// (`girl ... | head`) ends the command quietly with exit code 0 (see `main`).
    #[error("writing the output on stdout: {0}")]
    Output(#[source] std::io::Error),
    /// Standard output is closed (`>&-`): nothing could be printed.
    #[error(
        "standard output is closed (e.g. `>&-`): nothing could be printed; redirect it to a \
         file or /dev/null instead"
    )]
    StdoutClosed,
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

/// Writes `text` on stdout in one piece; a failure is an error, not a panic (`println!`
/// panics on a full disk or a closed pipe: the commands never use it).
pub(crate) fn print_out(text: &str) -> CliResult<()> {
    let mut out = std::io::stdout().lock();
    out.write_all(text.as_bytes())
        .and_then(|()| out.flush())
        .map_err(CliError::Output)
}

/// `value` as compact JSON and a newline on stdout.
pub(crate) fn print_json_line<T: Serialize + ?Sized>(value: &T) -> CliResult<()> {
    let mut text = serde_json::to_string(value)?;
    text.push('\n');
    print_out(&text)
}

/// Whether the process was started with its standard output closed (`>&-`). Rust's runtime
/// reopens a closed descriptor 0–2 on `/dev/null` (read-write) before `main`, so writes would
/// vanish silently; on Linux that descriptor is recognized through `/proc/self/fd/1` (a link
/// to `/dev/null`) and `/proc/self/fdinfo/1` (opened `O_RDWR`, which a shell's `> /dev/null`
/// never does). Elsewhere a closed stdout is not detected.
pub(crate) fn stdout_was_closed() -> bool {
    #[cfg(target_os = "linux")]
    {
        let is_null = std::fs::read_link("/proc/self/fd/1")
            .is_ok_and(|t| t == std::path::Path::new("/dev/null"));
        if !is_null {
            return false;
        }
        let Ok(info) = std::fs::read_to_string("/proc/self/fdinfo/1") else {
            return false;
        };
        info.lines()
            .find_map(|l| l.strip_prefix("flags:"))
            .and_then(|f| u32::from_str_radix(f.trim(), 8).ok())
            .is_some_and(|flags| flags & 0o3 == 0o2)
    }
    #[cfg(not(target_os = "linux"))]
    {
        false
    }
}

/// Whether this process inherited `signal` as ignored (bit `signal − 1` of `SigIgn` in
/// `/proc/self/status`; Linux). Elsewhere, or when that file cannot be read: false.
pub(crate) fn signal_ignored(signal: i32) -> bool {
    if !(1..=64).contains(&signal) {
        return false;
    }
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find_map(|l| l.strip_prefix("SigIgn:"))
                .and_then(|mask| u64::from_str_radix(mask.trim(), 16).ok())
        })
        .is_some_and(|mask| mask & (1 << (signal - 1)) != 0)
}

/// A warning on stderr (`warning: …`); a failure to write it is ignored (`eprintln!` would
/// panic on a full or closed stderr).
pub(crate) fn warn(message: impl std::fmt::Display) {
    let _ = writeln!(std::io::stderr(), "warning: {message}");
}

/// The memory limit of this run (`--max-memory`), set once by `main`.
static SIZE_LIMIT: std::sync::OnceLock<SizeLimit> = std::sync::OnceLock::new();

/// Sets the memory limit of this run (`main`, from `--max-memory`).
pub(crate) fn set_size_limit(limit: SizeLimit) {
    let _ = SIZE_LIMIT.set(limit);
}

/// The memory limit of this run: `--max-memory`, or [`girl_mdp::DEFAULT_MAX_BYTES`].
pub(crate) fn size_limit() -> SizeLimit {
    SIZE_LIMIT.get().copied().unwrap_or_default()
}

/// Parses `--max-memory`: a number of bytes with an optional binary suffix `K`, `M`, `G` or `T`
/// (`KiB`…, case-insensitive; `4G` = 4·2³⁰ bytes).
pub(crate) fn parse_bytes(text: &str) -> Result<u64, String> {
    let t = text.trim();
    let lower = t.to_ascii_lowercase();
    let stripped = lower
        .strip_suffix("ib")
        .or_else(|| lower.strip_suffix('b'))
        .unwrap_or(&lower);
    let (digits, shift) = match stripped.chars().last() {
        Some('k') => (&stripped[..stripped.len() - 1], 10),
        Some('m') => (&stripped[..stripped.len() - 1], 20),
        Some('g') => (&stripped[..stripped.len() - 1], 30),
        Some('t') => (&stripped[..stripped.len() - 1], 40),
        _ => (stripped, 0),
    };
    let bad = || format!("expected a number of bytes such as 500M, 4G or 1048576, got '{t}'");
    let value: f64 = digits.trim().parse().map_err(|_| bad())?;
    let bytes = value * (1u64 << shift) as f64;
    if !(value.is_finite() && value > 0.0 && bytes < u64::MAX as f64) {
        return Err(bad());
    }
    Ok(bytes as u64)
}

/// `value` as pretty JSON and a newline on stdout.
pub(crate) fn print_json<T: Serialize + ?Sized>(value: &T) -> CliResult<()> {
    let mut text = serde_json::to_string_pretty(value)?;
    text.push('\n');
    print_out(&text)
}

/// Demonstrations and the discount stored with them, if any.
pub(crate) struct Demonstrations {
    pub(crate) data: Dataset<'static>,
    /// A scalar `gamma` array in an `.npz`.
    pub(crate) npz_gamma: Option<f64>,
}

/// FNV-1a, 64 bits (Fowler–Noll–Vo): `h ← (h ⊕ byte)·0x100000001b3` from `0xcbf29ce484222325`.
/// The checksum `girl simulate` records in `meta.json` for `demos.csv` and that `girl fit`
/// and `girl jacobian` compare: it detects a truncated, modified or mismatched file (it is not
/// a cryptographic hash).
#[derive(Debug, Clone, Copy)]
pub(crate) struct Fnv1a(u64);

impl Default for Fnv1a {
    fn default() -> Self {
        Fnv1a(0xcbf2_9ce4_8422_2325)
    }
}

impl Fnv1a {
    pub(crate) fn update(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.0 = (self.0 ^ u64::from(b)).wrapping_mul(0x0000_0100_0000_01b3);
        }
    }

    /// The hash as 16 lowercase hex digits (as `meta.json` stores it).
    pub(crate) fn hex(&self) -> String {
        format!("{:016x}", self.0)
    }
}

/// Bytes handed to the hashing thread at a time, and how many such buffers circulate between
/// the reader and that thread (what bounds the memory the hashing adds).
const HASH_CHUNK: usize = 1 << 20;
const HASH_BUFFERS: usize = 4;

/// A reader that counts the bytes that pass through it and, when it has a hashing thread
/// ([`HashingReader::spawn_hasher`]), passes them on to it in chunks of [`HASH_CHUNK`], so that
/// FNV-1a, one serial multiply per byte, runs beside the parsing instead of before it.
struct HashingReader<R> {
    inner: R,
    bytes: u64,
    hasher: Option<HashFeed>,
}

/// The reader's side of the hashing thread: the chunk being filled, the channel of full
/// chunks and the channel that returns them emptied (primed with the other
/// `HASH_BUFFERS − 1` buffers, so that the reader always takes its next one from it).
struct HashFeed {
    chunk: Vec<u8>,
    full: std::sync::mpsc::SyncSender<Vec<u8>>,
    emptied: std::sync::mpsc::Receiver<Vec<u8>>,
}

impl HashFeed {
    /// Sends the current chunk and takes an emptied one. `false` if the thread is gone (it only
    /// ends when the reader drops its sender).
    fn send(&mut self) -> bool {
        let Ok(next) = self.emptied.recv() else {
            return false;
        };
        let full = std::mem::replace(&mut self.chunk, next);
        self.full.send(full).is_ok()
    }
}

impl<R: Read> HashingReader<R> {
    /// A reader that only counts bytes.
    fn counting(inner: R) -> Self {
        Self {
            inner,
            bytes: 0,
            hasher: None,
        }
    }

    /// Starts, in `scope`, the thread that hashes what this reader passes on; the hash of
    /// every byte read comes from [`HashingReader::finish`].
    fn spawn_hasher<'s>(
        &mut self,
        scope: &'s std::thread::Scope<'s, '_>,
    ) -> std::thread::ScopedJoinHandle<'s, Fnv1a> {
        let (full, chunks) = std::sync::mpsc::sync_channel::<Vec<u8>>(HASH_BUFFERS);
        let (give_back, emptied) = std::sync::mpsc::channel();
        for _ in 1..HASH_BUFFERS {
            // Not touched until filled: reserving costs no page faults.
            let _ = give_back.send(Vec::with_capacity(HASH_CHUNK));
        }
        self.hasher = Some(HashFeed {
            chunk: Vec::with_capacity(HASH_CHUNK),
            full,
            emptied,
        });
        scope.spawn(move || {
            let mut hash = Fnv1a::default();
            for mut chunk in chunks {
                hash.update(&chunk);
                chunk.clear();
                // The reader may have stopped taking chunks back: nothing to do then.
                let _ = give_back.send(chunk);
            }
            hash
        })
    }

    /// Bytes read, and the hashing thread's FNV-1a of them (waiting for it) if it has one.
    fn finish(
        mut self,
        hasher: Option<std::thread::ScopedJoinHandle<'_, Fnv1a>>,
    ) -> (u64, Option<Fnv1a>) {
        // The last, partial chunk (no buffer to take back for it); the thread ends once `feed`,
        // its sender, is dropped.
        if let Some(feed) = self.hasher.take()
            && !feed.chunk.is_empty()
        {
            let _ = feed.full.send(feed.chunk);
        }
        let hash = hasher.map(|h| {
            h.join()
                .unwrap_or_else(|panic| std::panic::resume_unwind(panic))
        });
        (self.bytes, hash)
    }
}

impl<R: Read> Read for HashingReader<R> {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        let k = self.inner.read(buf)?;
        self.bytes += k as u64;
        if let Some(feed) = &mut self.hasher {
            let mut rest = &buf[..k];
            while !rest.is_empty() {
                let take = (HASH_CHUNK - feed.chunk.len()).min(rest.len());
                feed.chunk.extend_from_slice(&rest[..take]);
                rest = &rest[take..];
                if feed.chunk.len() == HASH_CHUNK && !feed.send() {
                    return Err(std::io::Error::other("the checksum thread stopped"));
                }
            }
        }
        Ok(k)
    }
}

/// A byte-progress bar on stderr for reading `len` bytes of `what`; indicatif hides it when
/// stderr is not a terminal.
fn load_progress(len: u64, what: &str) -> indicatif::ProgressBar {
    let bar = indicatif::ProgressBar::new(len);
    if let Ok(style) = indicatif::ProgressStyle::with_template(
        "{msg} {wide_bar} {bytes}/{total_bytes} ({bytes_per_sec}, {eta})",
    ) {
        bar.set_style(style);
    }
    bar.set_message(format!("reading {what}"));
    bar
}

/// Reads demonstrations, choosing the format by extension (`.npz`, otherwise CSV), within the
/// run's memory limit ([`size_limit`]), showing the bytes read on stderr when it is a terminal.
/// When a `meta.json` next to a CSV file describes it (`girl simulate` records the file's rows,
/// episodes, bytes and FNV-1a checksum), the file must match it: a truncated or modified
/// `demos.csv`, or one from another run, is refused.
pub(crate) fn load_demos(path: &Path) -> CliResult<Demonstrations> {
    let name = path.display().to_string();
    let io_err = |source| CliError::Io {
        path: path.to_path_buf(),
        source,
    };
    let file = File::open(path).map_err(io_err)?;
    let len = file.metadata().map(|m| m.len()).unwrap_or(0);
    let is_npz = path
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("npz"));
    let bar = load_progress(len, &name);
    let limit = size_limit();
    // Read before the file, so that the file is hashed only when it will be checked; its
    // errors are reported after the file's own, as the check comes after the load.
    let meta_record = if is_npz { Ok(None) } else { demos_record(path) };
    let result = if is_npz {
        read_npz_demonstrations_with_limit(BufReader::new(bar.wrap_read(file)), &name, limit).map(
            |d| {
                (
                    Demonstrations {
                        data: d.dataset,
                        npz_gamma: d.gamma,
                    },
                    None,
                )
            },
        )
    } else {
        // The checksum only matters when a `meta.json` record describes this file.
        let hashing = matches!(meta_record, Ok(Some(_)));
        std::thread::scope(|scope| {
            let mut reader = HashingReader::counting(bar.wrap_read(file));
            let hasher = hashing.then(|| reader.spawn_hasher(scope));
            let read = read_demonstrations_csv_with_limit(&mut reader, &name, limit);
            let (bytes, hash) = reader.finish(hasher);
            read.map(|data| {
                (
                    Demonstrations {
                        data,
                        npz_gamma: None,
                    },
                    hash.map(|h| (h, bytes)),
                )
            })
        })
    };
    bar.finish_and_clear();
    let (demos, hash) = result?;
    if let (Some((meta_path, record)), Some((hash, bytes))) = (meta_record?, hash) {
        check_against_meta(path, &demos.data, &meta_path, &record, hash, bytes)?;
    }
    Ok(demos)
}

/// The `meta.json` next to `demos`, parsed, if that file exists.
fn read_meta(demos: &Path) -> CliResult<Option<(PathBuf, serde_json::Value)>> {
    let path = demos
        .parent()
        .unwrap_or_else(|| Path::new("."))
        .join("meta.json");
    let text = match std::fs::read_to_string(&path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(source) => return Err(CliError::Io { path, source }),
    };
    let meta =
        serde_json::from_str(text.trim_start_matches('\u{feff}')).map_err(|e| CliError::Meta {
            path: path.clone(),
            message: format!("not valid JSON: {e}"),
        })?;
    Ok(Some((path, meta)))
}

/// The `"demos"` record of the `meta.json` next to `demos` (written by `girl simulate`) when it
/// describes this file, with the `meta.json` path.
fn demos_record(demos: &Path) -> CliResult<Option<(PathBuf, serde_json::Value)>> {
    let Some((meta_path, mut meta)) = read_meta(demos)? else {
        return Ok(None);
    };
    let Some(record) = meta.get_mut("demos").map(serde_json::Value::take) else {
        return Ok(None);
    };
    let file_name = demos.file_name().and_then(|f| f.to_str());
    if record.get("file").and_then(|f| f.as_str()) != file_name {
        return Ok(None);
    }
    Ok(Some((meta_path, record)))
}

/// Checks that `demos` has the rows, episodes, bytes and checksum its `meta.json` record
/// ([`demos_record`]) says.
fn check_against_meta(
    demos: &Path,
    data: &Dataset,
    meta_path: &Path,
    record: &serde_json::Value,
    hash: Fnv1a,
    bytes: u64,
) -> CliResult<()> {
    let found = json!({
        "rows": data.total_steps(),
        "episodes": data.n_episodes(),
        "bytes": bytes,
        "fnv1a64": hash.hex(),
    });
    let mismatched: Vec<String> = ["rows", "episodes", "bytes", "fnv1a64"]
        .iter()
        .filter(|k| record.get(**k) != found.get(**k))
        .map(|k| {
            format!(
                "{k}: meta.json says {}, the file has {}",
                record.get(*k).unwrap_or(&serde_json::Value::Null),
                found[*k]
            )
        })
        .collect();
    if mismatched.is_empty() {
        return Ok(());
    }
    Err(CliError::Meta {
        path: meta_path.to_path_buf(),
        message: format!(
            "{} does not match the set girl simulate wrote ({}): the file was cut short, \
             modified or comes from another run. Re-run girl simulate, or delete the \
             \"demos\" entry of meta.json to use the file as it is",
            demos.display(),
            mismatched.join("; ")
        ),
    })
}

pub(crate) use girl_solve::record::GammaSource;

/// Where the discount came from, in words (`from --gamma`, ...).
pub(crate) fn describe_gamma_source(source: GammaSource) -> &'static str {
    match source {
        GammaSource::Flag => "from --gamma",
        GammaSource::MetaJson => "from meta.json",
        GammaSource::Npz => "from the .npz",
    }
}

/// `gamma` in the `meta.json` next to `demos`, if that file exists and has one.
fn meta_gamma(demos: &Path) -> CliResult<Option<f64>> {
    let Some((path, meta)) = read_meta(demos)? else {
        return Ok(None);
    };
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
                warn(format_args!(
                    "--gamma {g} differs from the discount stored with the \
                     demonstrations ({s}, {}); using --gamma",
                    describe_gamma_source(source).trim_start_matches("from ")
                ));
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

/// The policy file at `path` built for `data` (read from `demos`), fitting θ when the file has
/// none, within the run's memory limit; errors of the demonstrations name `demos`. Built for
/// the estimators (`PolicySpec::build_for_estimation`): their pass checks the scores, and
/// [`blame_policy`] turns what it finds into the policy file's error.
pub(crate) fn load_policy(path: &Path, data: &Dataset, demos: &Path) -> CliResult<BuiltPolicy> {
    let spec = load_policy_spec(path)?;
    Ok(spec.build_for_estimation(
        data,
        &path.display().to_string(),
        &demos.display().to_string(),
        size_limit(),
    )?)
}

/// `error`, unless the estimation met a value that is not finite (`non_finite`) and the policy
/// built by [`load_policy`] from the file at `path` is not finite on some step of `data`: then
/// that, the policy file's error naming the step (the error `PolicySpec::build_for` gives).
pub(crate) fn blame_policy(
    error: CliError,
    non_finite: bool,
    built: &BuiltPolicy,
    data: &Dataset,
    path: &Path,
) -> CliError {
    if non_finite && let Some(e) = built.numerics_error(data, &path.display().to_string()) {
        return e.into();
    }
    error
}

pub(crate) fn parse_estimator(text: &str) -> CliResult<Estimator> {
    text.parse::<Estimator>().map_err(|_| {
        format!("unknown estimator '{text}' (expected one of r, rb, g, gb, enac)").into()
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// FNV-1a 64 of `bytes`, written out from its definition.
    fn fnv1a(bytes: &[u8]) -> u64 {
        bytes.iter().fold(0xcbf2_9ce4_8422_2325, |h: u64, &b| {
            (h ^ u64::from(b)).wrapping_mul(0x0000_0100_0000_01b3)
        })
    }

    /// The hashing thread's checksum and the byte count equal FNV-1a of the whole input, for
    /// inputs of zero, one and several chunks (more than the circulating buffers, with a
    /// partial last one), read in odd-sized pieces; without a thread only bytes are counted.
    #[test]
    fn the_hashing_thread_hashes_every_byte_in_order() {
        for len in [0, 1, HASH_CHUNK - 1, HASH_CHUNK, 6 * HASH_CHUNK + 12_345] {
            let bytes: Vec<u8> = (0..len).map(|i| (i * 31 % 251) as u8).collect();
            let (read, bytes_read, hash) = std::thread::scope(|scope| {
                let mut reader = HashingReader::counting(bytes.as_slice());
                let hasher = Some(reader.spawn_hasher(scope));
                let mut read = Vec::new();
                let mut piece = vec![0u8; 7_777];
                loop {
                    let k = reader.read(&mut piece).unwrap();
                    if k == 0 {
                        break;
                    }
                    read.extend_from_slice(&piece[..k]);
                }
                let (n, hash) = reader.finish(hasher);
                (read, n, hash)
            });
            assert_eq!(read, bytes);
            assert_eq!(bytes_read, len as u64);
            assert_eq!(hash.map(|h| h.0), Some(fnv1a(&bytes)), "{len} bytes");
        }
        let mut counting = HashingReader::counting(&b"abc"[..]);
        std::io::copy(&mut counting, &mut std::io::sink()).unwrap();
        let (n, hash) = counting.finish(None);
        assert_eq!((n, hash.map(|h| h.0)), (3, None));
    }
}
