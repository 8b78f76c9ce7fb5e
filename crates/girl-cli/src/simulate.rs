//! `girl simulate lqr`: demonstrations of the LQR expert written to a directory.

use std::fs::File;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

use clap::{Args, Subcommand};
use girl_envs::InitialState;
use girl_experiments::policy_file::PolicySpec;
use girl_mdp::Dataset;
use girl_mdp::formats::write_demonstrations_csv;
use serde_json::{Value, json};

use crate::common::{CliError, CliResult, Fnv1a, print_json_line, print_out, size_limit};
use crate::lqr::{LqrArgs, Objectives, build_lqr, check_initial_scale};
use crate::mountain_car::SimulateMountainCarArgs;

#[derive(Subcommand, Debug)]
pub(crate) enum SimulateCommand {
    /// Demonstrations of the LQR expert optimal for --weights (writes demos.csv, policy.json,
    /// meta.json into --out). The paper's Fig. 3 setting: --dim 1 --weights 0.4,0.6
    /// --s0-uniform 3.
    Lqr(SimulateLqrArgs),
    /// Demonstrations of the mountain-car expert (push in the direction of motion, random action
    /// with probability 0.1; starts p ~ U[-1.2, -0.9], v ~ U[-0.07, 0]).
    #[command(name = "mountain-car")]
    MountainCar(SimulateMountainCarArgs),
}

#[derive(Args, Debug)]
pub(crate) struct SimulateLqrArgs {
    #[command(flatten)]
    pub(crate) lqr: LqrArgs,
    /// Expert weights on the simplex, comma-separated (one per objective: --dim entries for
    /// the paper's objectives, 2 for --objectives state-action).
    #[arg(
        long,
        value_delimiter = ',',
        allow_hyphen_values = true,
        required = true
    )]
    pub(crate) weights: Vec<f64>,
    /// Number of episodes.
    #[arg(long)]
    pub(crate) episodes: usize,
    /// Seed of the simulation.
    #[arg(long)]
    pub(crate) seed: u64,
    /// Output directory.
    #[arg(long)]
    pub(crate) out: PathBuf,
    /// Steps per episode.
    #[arg(long, default_value_t = 50)]
    pub(crate) horizon: usize,
    /// Draw each initial-state component from U[-H, H] per episode instead of --s0.
    #[arg(long, value_name = "H", allow_hyphen_values = true)]
    pub(crate) s0_uniform: Option<f64>,
    /// Print a JSON summary on stdout.
    #[arg(long)]
    pub(crate) json: bool,
}

pub(crate) fn simulate_lqr(a: &SimulateLqrArgs) -> CliResult<()> {
    a.lqr.check()?;
    let objectives = Objectives::resolve(a.lqr.objectives, a.lqr.dim, a.weights.len());
    objectives.check_weights(&a.weights, a.lqr.dim)?;
    if a.episodes == 0 {
        return Err("--episodes must be at least 1".into());
    }
    if a.horizon == 0 {
        return Err("--horizon must be at least 1".into());
    }
    let initial = match a.s0_uniform {
        Some(h) if h > 0.0 && h.is_finite() => {
            check_initial_scale("--s0-uniform", h, a.lqr.dim)?;
            InitialState::Uniform { half_width: h }
        }
        Some(h) => return Err(format!("--s0-uniform must be positive, got {h}").into()),
        None => InitialState::Fixed(vec![a.lqr.s0; a.lqr.dim]),
    };
    let lqr = build_lqr(&a.lqr, objectives, a.horizon, initial)?;
    let expert = lqr
        .expert_policy(&a.weights, a.lqr.std)
        .map_err(|e| e.to_string())?;
    let start = Instant::now();
    let spinner = progress_spinner(format!("simulating {} episodes", a.episodes));
    // `Lqr::simulate`'s own rollout (the stream `rng::stream(seed, 0)`), within --max-memory.
    let mut rng = girl_mdp::rng::stream(a.seed, 0);
    let data =
        girl_mdp::rollout_with_limit(&lqr, &expert, a.episodes, a.horizon, &mut rng, size_limit());
    spinner.finish_and_clear();
    let data = data.map_err(|e| match e {
        girl_mdp::MdpError::NonFinite { .. } => format!(
            "the simulation diverged ({e}): --s0 {}, --s0-uniform {:?} or --std {} is too \
             large for f64 over {} steps",
            a.lqr.s0, a.s0_uniform, a.lqr.std, a.horizon
        ),
        other => other.to_string(),
    })?;
    let spec = PolicySpec::from_gaussian(&expert, None).ok_or("unexpected policy model")?;
    let policy_json = serde_json::to_string_pretty(&spec).map_err(|e| e.to_string())?;
    let meta = json!({
        "environment": "lqr",
        "dim": a.lqr.dim,
        "objectives": objectives.name(),
        "n_objectives": objectives.count(a.lqr.dim),
        "weights": a.weights,
        "episodes": a.episodes,
        "horizon": a.horizon,
        "gamma": a.lqr.gamma,
        "s0": if a.s0_uniform.is_some() { Value::Null } else { json!(a.lqr.s0) },
        "s0_uniform": a.s0_uniform,
        "std": a.lqr.std,
        "seed": a.seed,
        "version": env!("CARGO_PKG_VERSION"),
    });
    write_simulation(&a.out, &data, &policy_json, meta)?;
    if a.json {
        print_json_line(
            &json!({"out": a.out, "episodes": a.episodes, "steps": data.total_steps(),
                   "gains": girl_policy::DifferentiablePolicy::params(&expert),
                   "elapsed_s": start.elapsed().as_secs_f64()}),
        )
    } else {
        print_out(&format!(
            "wrote {} episodes ({} steps) to {}/{{demos.csv, policy.json, meta.json}}\n",
            a.episodes,
            data.total_steps(),
            a.out.display()
        ))
    }
}

/// A spinner with `message` on stderr (hidden when stderr is not a terminal).
pub(crate) fn progress_spinner(message: String) -> indicatif::ProgressBar {
    let spinner = indicatif::ProgressBar::new_spinner();
    spinner.enable_steady_tick(std::time::Duration::from_millis(120));
    spinner.set_message(message);
    spinner
}

/// A writer that hashes (FNV-1a) and counts the bytes and lines written through it, and moves
/// a progress bar by the lines.
struct HashingWriter<W> {
    inner: W,
    hash: Fnv1a,
    bytes: u64,
    bar: indicatif::ProgressBar,
}

impl<W: Write> Write for HashingWriter<W> {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        let k = self.inner.write(buf)?;
        self.hash.update(&buf[..k]);
        self.bytes += k as u64;
        self.bar
            .inc(buf[..k].iter().filter(|b| **b == b'\n').count() as u64);
        Ok(k)
    }

    fn flush(&mut self) -> std::io::Result<()> {
        self.inner.flush()
    }
}

/// Writes the output set of `girl simulate` (`demos.csv`, `policy.json`, `meta.json`) into
/// `out`, all or nothing: the three files are written (and synced) into a temporary directory
/// next to the target, then renamed into place, so an interrupted or failed run never leaves a
/// partial set under `out`. A new `out` is the temporary directory renamed (one atomic rename).
/// An existing `out` keeps any other files: its `meta.json` is removed first and the new one
/// is renamed in last, after `demos.csv` and `policy.json`, so a `meta.json` always describes
/// the `demos.csv` beside it. `meta.json` gains a `"demos"` record — the file's rows, episodes,
/// bytes and FNV-1a 64 checksum — that `girl fit` and `girl jacobian` check the file against.
pub(crate) fn write_simulation(
    out: &Path,
    data: &Dataset,
    policy_json: &str,
    mut meta: Value,
) -> CliResult<()> {
    let io = |path: &Path| {
        let path = path.to_path_buf();
        move |source: std::io::Error| CliError::Io { path, source }
    };
    let exists = out.exists();
    if exists && !out.is_dir() {
        return Err(format!("--out {}: exists and is not a directory", out.display()).into());
    }
    let tag = format!(".girl-tmp-{}", std::process::id());
    let tmp = if exists {
        out.join(tag)
    } else {
        let parent = match out.parent() {
            Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
            _ => PathBuf::from("."),
        };
        std::fs::create_dir_all(&parent).map_err(io(&parent))?;
        let name = out
            .file_name()
            .ok_or_else(|| format!("--out {}: not a directory name", out.display()))?;
        parent.join(format!(".{}{tag}", name.to_string_lossy()))
    };
    let _ = std::fs::remove_dir_all(&tmp);
    remove_pending_output_on_interrupt();
    let mut pending = PENDING_OUTPUT.lock().unwrap_or_else(|e| e.into_inner());
    std::fs::create_dir(&tmp).map_err(io(&tmp))?;
    *pending = Some(tmp.clone());
    // An interrupt from here on removes `tmp` (see `remove_pending_output_on_interrupt`); it
    // waits for this lock, which is held again while the set is renamed into place.
    drop(pending);
    let written = (|| -> CliResult<()> {
        let demos = tmp.join("demos.csv");
        let file = File::create(&demos).map_err(io(&demos))?;
        let bar = indicatif::ProgressBar::new(data.total_steps() as u64 + 1);
        if let Ok(style) = indicatif::ProgressStyle::with_template(
            "writing demos.csv {wide_bar} {pos}/{len} rows ({eta})",
        ) {
            bar.set_style(style);
        }
        let mut w = std::io::BufWriter::new(HashingWriter {
            inner: file,
            hash: Fnv1a::default(),
            bytes: 0,
            bar,
        });
        write_demonstrations_csv(data, &mut w).map_err(io(&demos))?;
        let w = w.into_inner().map_err(|e| CliError::Io {
            path: demos.clone(),
            source: e.into_error(),
        })?;
        w.bar.finish_and_clear();
        w.inner.sync_all().map_err(io(&demos))?;
        meta["demos"] = json!({
            "file": "demos.csv",
            "rows": data.total_steps(),
            "episodes": data.n_episodes(),
            "bytes": w.bytes,
            "fnv1a64": w.hash.hex(),
        });
        let meta_text = serde_json::to_string_pretty(&meta)?;
        for (name, text) in [
            ("policy.json", policy_json),
            ("meta.json", meta_text.as_str()),
        ] {
            let path = tmp.join(name);
            let mut f = File::create(&path).map_err(io(&path))?;
            f.write_all(text.as_bytes())
                .and_then(|()| f.sync_all())
                .map_err(io(&path))?;
        }
        Ok(())
    })();
    let mut pending = PENDING_OUTPUT.lock().unwrap_or_else(|e| e.into_inner());
    *pending = None;
    if let Err(e) = written {
        let _ = std::fs::remove_dir_all(&tmp);
        return Err(e);
    }
    commit_simulation(out, &tmp, exists)
}

/// Moves the finished set from `tmp` into `out` (the caller holds [`PENDING_OUTPUT`], so an
/// interrupt waits until the set is whole).
fn commit_simulation(out: &Path, tmp: &Path, exists: bool) -> CliResult<()> {
    let io = |path: &Path| {
        let path = path.to_path_buf();
        move |source: std::io::Error| CliError::Io { path, source }
    };
    if !exists {
        return std::fs::rename(tmp, out).map_err(|e| {
            let _ = std::fs::remove_dir_all(tmp);
            io(out)(e)
        });
    }
    let meta_path = out.join("meta.json");
    match std::fs::remove_file(&meta_path) {
        Err(e) if e.kind() != std::io::ErrorKind::NotFound => return Err(io(&meta_path)(e)),
        _ => {}
    }
    for name in ["demos.csv", "policy.json", "meta.json"] {
        let target = out.join(name);
        std::fs::rename(tmp.join(name), &target).map_err(io(&target))?;
    }
    let _ = std::fs::remove_dir(tmp);
    Ok(())
}

/// The temporary directory `girl simulate` is writing into, if any.
static PENDING_OUTPUT: std::sync::Mutex<Option<PathBuf>> = std::sync::Mutex::new(None);

/// Installs the interrupt handler of `girl simulate` (once): on SIGINT or SIGTERM it removes the
/// temporary directory being written (after a rename in progress has finished), says so on
/// stderr and exits with status 128 + the signal number, as the signal itself would have. A
/// signal the process inherited as ignored (`nohup`, a background job of a non-interactive
/// shell) stays ignored. Without this an interrupted run left its hidden `.girl-tmp-PID`
/// directory behind; failing to install it only loses that clean-up.
fn remove_pending_output_on_interrupt() {
    #[cfg(unix)]
    {
        static INSTALLED: std::sync::Once = std::sync::Once::new();
        INSTALLED.call_once(|| {
            use signal_hook::consts::signal::{SIGINT, SIGTERM};
            let wanted: Vec<i32> = [SIGINT, SIGTERM]
                .into_iter()
                .filter(|&s| !crate::common::signal_ignored(s))
                .collect();
            let Ok(mut signals) = signal_hook::iterator::Signals::new(&wanted) else {
                return;
            };
            std::thread::spawn(move || {
                if let Some(signal) = signals.forever().next() {
                    let pending = PENDING_OUTPUT.lock().unwrap_or_else(|e| e.into_inner());
                    let removed = pending
                        .as_ref()
                        .is_some_and(|tmp| std::fs::remove_dir_all(tmp).is_ok());
                    let _ = writeln!(
                        std::io::stderr(),
                        "error: interrupted{}",
                        if removed {
                            "; nothing was written to the output directory"
                        } else {
                            ""
                        }
                    );
                    std::process::exit(128 + signal);
                }
            });
        });
    }
}
