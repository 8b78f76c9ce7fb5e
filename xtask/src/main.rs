//! Repository automation.
//!
//! `cargo xtask reproduce [EXPERIMENT...] [--quick] [--out DIR] [--seed N] [--shard K/N]`
//! regenerates the paper's results (Fig. 1, Fig. 2a-d, Table 1, Fig. 3a-c, the estimator check
//! and Fig. 4) into `DIR` (default `results/`): CSV, SVG and PNG files, `cells.jsonl` and
//! `REPORT.md`. With `--shard K/N` (or inside a SLURM array job) it computes only shard `K` of
//! `N` into `DIR/shard-K-of-N.jsonl` (append-only, resumable); `cargo xtask reproduce merge
//! DIR... [--out DIR]` turns a complete set of shard files into the same results as a
//! single-machine run.

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

use girl_experiments::grid::{DEFAULT_SEED, Experiment, GridSpec, run_cells};
use girl_experiments::provenance::Provenance;
use girl_experiments::report::{RunInfo, write_outputs};
use girl_experiments::shard::{Shard, merge, run_shard};
use girl_experiments::{NoProgress, Progress};
use indicatif::{ProgressBar, ProgressStyle};

const USAGE: &str = "\
usage: cargo xtask reproduce [EXPERIMENT...] [--quick] [--out DIR] [--seed N] [--shard K/N]
                             [--threads N] [--no-progress]
       cargo xtask reproduce merge DIR_OR_FILE... [--out DIR]

EXPERIMENT: all (default) | fig1 | fig2 | table1 | fig3 | estimators | fig4 | sigma
  --quick        reduced grid (used by CI; well under a minute)
  --out DIR      output directory (default: results)
  --seed N       master seed (default: 2016)
  --shard K/N    compute only shard K of N (1-based) into DIR/shard-K-of-N.jsonl, resumable;
                 inside a SLURM array job the shard is read from SLURM_ARRAY_TASK_ID/COUNT
  --threads N    rayon threads (default: all cores; Table 1 always times one thread)
  --no-progress  no progress bar
merge: check that the shard files (shard-K-of-N.jsonl in each DIR) form one complete grid and
       write its results into --out (default: results), as a single-machine run would.";

struct Bar(ProgressBar);

impl Progress for Bar {
    fn start(&self, total: u64) {
        self.0.set_length(total);
        self.0.set_position(0);
        self.0.reset_eta();
    }
    fn tick(&self) {
        self.0.inc(1);
    }
    fn finish(&self) {
        self.0.finish_and_clear();
    }
}

#[derive(Debug)]
struct Options {
    experiments: Vec<Experiment>,
    quick: bool,
    out: PathBuf,
    seed: u64,
    shard: Option<Shard>,
    threads: Option<usize>,
    progress: bool,
    merge_inputs: Option<Vec<PathBuf>>,
}

fn parse(args: &[String]) -> Result<Options, String> {
    let mut opts = Options {
        experiments: Vec::new(),
        quick: false,
        out: PathBuf::from("results"),
        seed: DEFAULT_SEED,
        shard: None,
        threads: None,
        progress: true,
        merge_inputs: None,
    };
    let mut positional: Vec<String> = Vec::new();
    let mut i = 0;
    while i < args.len() {
        let a = &args[i];
        i += 1;
        let (flag, inline) = match a.split_once('=') {
            Some((f, v)) if f.starts_with("--") => (f, Some(v.to_string())),
            _ => (a.as_str(), None),
        };
        let mut take = || -> Result<String, String> {
            if let Some(v) = &inline {
                return Ok(v.clone());
            }
            let v = args.get(i).ok_or_else(|| format!("{flag} needs a value"))?;
            i += 1;
            Ok(v.clone())
        };
        match flag {
            "--quick" => opts.quick = true,
            "--no-progress" => opts.progress = false,
            "--out" => opts.out = take()?.into(),
            "--seed" => {
                let v = take()?;
                opts.seed = v.parse().map_err(|_| format!("invalid seed '{v}'"))?;
            }
            "--shard" => {
                opts.shard = Some(Shard::parse(&take()?).map_err(|e| e.to_string())?);
            }
            "--threads" => {
                let v = take()?;
                opts.threads = Some(
                    v.parse()
                        .ok()
                        .filter(|n| *n > 0)
                        .ok_or(format!("invalid thread count '{v}'"))?,
                );
            }
            "-h" | "--help" => return Err(String::new()),
            s if s.starts_with('-') => return Err(format!("unknown option '{s}'")),
            _ => positional.push(a.clone()),
        }
    }
    if positional.first().map(String::as_str) == Some("merge") {
        if positional.len() < 2 {
            return Err("merge needs at least one directory or shard file".into());
        }
        if opts.shard.is_some() {
            return Err("--shard makes no sense with merge".into());
        }
        opts.merge_inputs = Some(positional[1..].iter().map(PathBuf::from).collect());
        return Ok(opts);
    }
    for p in &positional {
        match p.as_str() {
            "all" => opts.experiments.extend(Experiment::ALL),
            name => opts.experiments.push(
                Experiment::from_name(name)
                    .ok_or_else(|| format!("unknown experiment '{name}'"))?,
            ),
        }
    }
    if positional.is_empty() {
        opts.experiments.extend(Experiment::ALL);
    }
    opts.experiments.sort();
    opts.experiments.dedup();
    if opts.shard.is_none() {
        opts.shard = Shard::from_slurm(|k| std::env::var(k).ok()).map_err(|e| e.to_string())?;
        if let Some(s) = opts.shard {
            eprintln!(
                "SLURM array job: computing shard {}/{} (pass --shard to override)",
                s.index, s.count
            );
        }
    }
    Ok(opts)
}

fn git_revision() -> String {
    let run = |args: &[&str]| {
        std::process::Command::new("git")
            .args(args)
            .output()
            .ok()
            .filter(|o| o.status.success())
            .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
    };
    match run(&["rev-parse", "HEAD"]) {
        Some(rev) => {
            let dirty = run(&["status", "--porcelain", "--untracked-files=no"])
                .is_some_and(|s| !s.is_empty());
            if dirty { format!("{rev}-dirty") } else { rev }
        }
        None => "unknown".into(),
    }
}

fn progress(opts: &Options) -> Result<Box<dyn Progress>, String> {
    if !opts.progress {
        return Ok(Box::new(NoProgress));
    }
    let bar = ProgressBar::new(0).with_style(
        ProgressStyle::with_template(
            "{msg} [{bar:30}] {pos}/{len} cells, {elapsed} elapsed, ETA {eta}",
        )
        .map_err(|e| e.to_string())?
        .progress_chars("=> "),
    );
    bar.set_message("reproduce");
    Ok(Box::new(Bar(bar)))
}

fn print_files(files: &[PathBuf]) {
    for f in files {
        eprintln!("  {}", f.display());
    }
}

fn reproduce(opts: &Options) -> Result<(), String> {
    let start = Instant::now();
    let err = |e: girl_experiments::ExperimentError| e.to_string();
    let spec = GridSpec::new(&opts.experiments, opts.seed, opts.quick);
    spec.validate().map_err(err)?;
    let progress = progress(opts)?;
    let provenance = Provenance::collect(git_revision(), opts.seed, opts.quick);
    if let Some(shard) = opts.shard {
        let run =
            run_shard(&spec, shard, &opts.out, &provenance, progress.as_ref()).map_err(err)?;
        eprintln!(
            "shard {}/{}: {} cells owned, {} already done, {} computed now, in {:.1} s -> {}",
            shard.index,
            shard.count,
            run.owned,
            run.resumed,
            run.computed,
            start.elapsed().as_secs_f64(),
            run.path.display()
        );
        eprintln!(
            "when every shard is done: cargo xtask reproduce merge {} --out DIR",
            opts.out.display()
        );
        return Ok(());
    }
    let cells: Vec<_> = spec.cells().into_iter().enumerate().collect();
    progress.start(cells.len() as u64);
    let records = run_cells(&spec, &cells, progress.as_ref(), &|_| Ok(())).map_err(err)?;
    progress.finish();
    if !cells.is_empty() {
        eprintln!(
            "{} cells in {:.1} s",
            records.len(),
            start.elapsed().as_secs_f64()
        );
    }
    let info = RunInfo {
        provenance: vec![provenance],
        elapsed_s: Some(start.elapsed().as_secs_f64()),
        shards: 1,
    };
    let files = write_outputs(&spec, &records, &opts.out, &info).map_err(err)?;
    eprintln!(
        "done in {:.1} s; wrote {} files into {}:",
        start.elapsed().as_secs_f64(),
        files.len(),
        opts.out.display()
    );
    print_files(&files);
    Ok(())
}

fn merge_shards(opts: &Options, inputs: &[PathBuf]) -> Result<(), String> {
    let err = |e: girl_experiments::ExperimentError| e.to_string();
    let merged = merge(inputs).map_err(err)?;
    let info = RunInfo {
        provenance: merged.provenance.clone(),
        elapsed_s: None,
        shards: merged.shards,
    };
    let files = write_outputs(&merged.spec, &merged.records, &opts.out, &info).map_err(err)?;
    eprintln!(
        "merged {} cells from {} files ({} shards); wrote {} files into {}:",
        merged.records.len(),
        merged.files.len(),
        merged.shards,
        files.len(),
        opts.out.display()
    );
    print_files(&files);
    Ok(())
}

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let result = match args.first().map(String::as_str) {
        Some("reproduce") => parse(&args[1..]).and_then(|o| {
            if let Some(n) = o.threads {
                rayon::ThreadPoolBuilder::new()
                    .num_threads(n)
                    .build_global()
                    .map_err(|e| e.to_string())?;
            }
            match &o.merge_inputs {
                Some(inputs) => merge_shards(&o, inputs),
                None => reproduce(&o),
            }
        }),
        _ => Err(String::new()),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(msg) if msg.is_empty() => {
            eprintln!("{USAGE}");
            if args.iter().any(|a| a == "-h" || a == "--help") {
                ExitCode::SUCCESS
            } else {
                ExitCode::from(2)
            }
        }
        Err(msg) => {
            eprintln!("error: {msg}\n\n{USAGE}");
            ExitCode::FAILURE
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn args(s: &str) -> Vec<String> {
        s.split_whitespace().map(String::from).collect()
    }

    #[test]
    fn parses_experiments_and_flags() {
        let o = parse(&args("fig2 table1 --quick --out=x --seed 7 --shard 2/3")).unwrap();
        assert_eq!(o.experiments, vec![Experiment::Fig2, Experiment::Table1]);
        assert!(o.quick);
        assert_eq!(o.out, PathBuf::from("x"));
        assert_eq!(o.seed, 7);
        assert_eq!(o.shard, Some(Shard::new(2, 3).unwrap()));
        let all = parse(&args("")).unwrap();
        let mut expected = Experiment::ALL.to_vec();
        expected.sort();
        assert_eq!(all.experiments, expected);
        let m = parse(&args("merge a b --out c")).unwrap();
        assert_eq!(m.merge_inputs, Some(vec!["a".into(), "b".into()]));
        assert!(parse(&args("fig9")).is_err());
        assert!(parse(&args("--shard 4/3")).is_err());
        assert!(parse(&args("merge")).is_err());
        assert!(parse(&args("--threads 0")).is_err());
        assert_eq!(parse(&args("--help")).unwrap_err(), "");
    }
}
