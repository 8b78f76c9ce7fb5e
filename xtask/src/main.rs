//! Repository automation.
//!
//! `cargo xtask reproduce [EXPERIMENT] [--quick] [--out DIR] [--seed N]` regenerates the
//! paper's results into `DIR` (default `results/`) with a `REPORT.md`.

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

use girl_experiments::{Progress, estimators, provenance::Provenance, write_file};
use indicatif::{ProgressBar, ProgressStyle};

const USAGE: &str = "\
usage: cargo xtask reproduce [EXPERIMENT] [--quick] [--out DIR] [--seed N]

EXPERIMENT: all (default) | estimators | fig1 | fig2 | fig3 | table1 | fig4
  --quick    reduced grid (used by CI; under a minute)
  --out DIR  output directory (default: results)
  --seed N   master seed (default: 2016)";

/// Experiments of the paper that are not reproduced yet, with the issue that adds them.
const NOT_YET: &[(&str, &str)] = &[
    ("fig1", "Fig. 1 (2-D Pareto frontier and eNAC-PGIRL planes)"),
    ("fig2", "Fig. 2a-d (weight error vs episodes, exact expert)"),
    ("table1", "Table 1 (computational times)"),
    ("fig3", "Fig. 3a-c (weight error with an MLE-fitted expert)"),
    (
        "fig4",
        "Fig. 4 (mountain car against SCIRL, CSI, REIRL, a classifier)",
    ),
];

struct Bar(ProgressBar);

impl Progress for Bar {
    fn start(&self, total: u64) {
        self.0.set_length(total);
        self.0.reset();
    }
    fn tick(&self) {
        self.0.inc(1);
    }
    fn finish(&self) {
        self.0.finish_and_clear();
    }
}

struct Options {
    experiment: String,
    quick: bool,
    out: PathBuf,
    seed: u64,
}

fn parse(args: &[String]) -> Result<Options, String> {
    let mut opts = Options {
        experiment: "all".into(),
        quick: false,
        out: PathBuf::from("results"),
        seed: 2016,
    };
    let mut it = args.iter();
    while let Some(a) = it.next() {
        match a.as_str() {
            "--quick" => opts.quick = true,
            "--out" => opts.out = it.next().ok_or("--out needs a directory")?.into(),
            "--seed" => {
                let v = it.next().ok_or("--seed needs a number")?;
                opts.seed = v.parse().map_err(|_| format!("invalid seed '{v}'"))?;
            }
            "-h" | "--help" => return Err(String::new()),
            s if s.starts_with("--out=") => opts.out = s["--out=".len()..].into(),
            s if s.starts_with("--seed=") => {
                let v = &s["--seed=".len()..];
                opts.seed = v.parse().map_err(|_| format!("invalid seed '{v}'"))?;
            }
            s if s.starts_with('-') => return Err(format!("unknown option '{s}'")),
            s => opts.experiment = s.to_string(),
        }
    }
    let known = ["all", "estimators"]
        .iter()
        .copied()
        .chain(NOT_YET.iter().map(|(k, _)| *k));
    if !known.clone().any(|k| k == opts.experiment) {
        return Err(format!("unknown experiment '{}'", opts.experiment));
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
            let dirty = run(&["status", "--porcelain"]).is_some_and(|s| !s.is_empty());
            if dirty { format!("{rev}-dirty") } else { rev }
        }
        None => "unknown".into(),
    }
}

fn reproduce(opts: &Options) -> Result<(), String> {
    let start = Instant::now();
    let bar = ProgressBar::new(0).with_style(
        ProgressStyle::with_template("{msg} [{bar:30}] {pos}/{len} cells, ETA {eta}")
            .map_err(|e| e.to_string())?
            .progress_chars("=> "),
    );
    let progress = Bar(bar);
    let mut sections = Vec::new();
    let want = |name: &str| opts.experiment == "all" || opts.experiment == name;

    if want("estimators") {
        progress.0.set_message("estimators");
        let grid = if opts.quick {
            estimators::EstimatorGrid::quick(opts.seed)
        } else {
            estimators::EstimatorGrid::full(opts.seed)
        };
        let rows = estimators::run(&grid, &progress).map_err(|e| e.to_string())?;
        write_file(&opts.out.join("estimators.csv"), &estimators::to_csv(&rows))
            .map_err(|e| e.to_string())?;
        sections.push(estimators::report_section(&rows));
    }
    let missing: Vec<&str> = NOT_YET
        .iter()
        .filter(|(k, _)| want(k))
        .map(|(_, what)| *what)
        .collect();
    if !missing.is_empty() {
        let mut s = String::from("## Not reproduced yet\n\n");
        for m in &missing {
            s.push_str(&format!(
                "- {m}: not implemented yet, no numbers are shown.\n"
            ));
            eprintln!("not reproduced yet: {m}");
        }
        sections.push(s);
    }

    let provenance = Provenance::collect(git_revision(), opts.seed, opts.quick);
    let mut report = String::from("# Reproduction report\n\n");
    report.push_str(&provenance.markdown(start.elapsed().as_secs_f64()));
    for s in sections {
        report.push('\n');
        report.push_str(&s);
    }
    let path = opts.out.join("REPORT.md");
    write_file(&path, &report).map_err(|e| e.to_string())?;
    eprintln!(
        "wrote {} in {:.1} s",
        path.display(),
        start.elapsed().as_secs_f64()
    );
    Ok(())
}

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let result = match args.first().map(String::as_str) {
        Some("reproduce") => parse(&args[1..]).and_then(|o| reproduce(&o)),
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
