//! Where a result came from: software version, git revision, machine, seed, run time.

use std::fmt::Write as _;

use serde::{Deserialize, Serialize};

/// The CPU model (from `/proc/cpuinfo`, else the architecture), logical core count and OS.
pub fn machine_description() -> String {
    let cpu = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("model name"))
                .and_then(|l| l.split(':').nth(1))
                .map(|m| m.trim().to_string())
        })
        .unwrap_or_else(|| std::env::consts::ARCH.to_string());
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    format!("{cpu}, {cores} logical cores, {}", std::env::consts::OS)
}

/// The 1-minute load average from `/proc/loadavg`, where the OS provides it.
pub fn load_average() -> Option<f64> {
    std::fs::read_to_string("/proc/loadavg")
        .ok()?
        .split_whitespace()
        .next()?
        .parse()
        .ok()
}

/// A provenance record written at the top of every report and of every shard file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Provenance {
    /// `CARGO_PKG_VERSION` of girl-experiments.
    pub version: String,
    /// `git rev-parse HEAD` (with `-dirty` if the tree has changes), or "unknown".
    pub git_revision: String,
    /// CPU model and logical core count.
    pub machine: String,
    /// Rayon threads used.
    pub threads: usize,
    /// Master seed of the run.
    pub seed: u64,
    /// Whether the reduced (`--quick`) grid ran.
    pub quick: bool,
}

impl Provenance {
    /// Collects the record for a run with `seed`; `git_revision` is supplied by the caller
    /// (xtask knows the repository; the library does not spawn processes).
    pub fn collect(git_revision: String, seed: u64, quick: bool) -> Self {
        Self {
            version: env!("CARGO_PKG_VERSION").to_string(),
            git_revision,
            machine: machine_description(),
            threads: rayon::current_num_threads(),
            seed,
            quick,
        }
    }

    /// Markdown lines for a report header; `elapsed_s` is the wall-clock run time.
    pub fn markdown(&self, elapsed_s: f64) -> String {
        let mut s = String::new();
        let _ = writeln!(s, "- girl version: {}", self.version);
        let _ = writeln!(s, "- git revision: `{}`", self.git_revision);
        let _ = writeln!(
            s,
            "- machine: {} (rayon threads: {})",
            self.machine, self.threads
        );
        let _ = writeln!(s, "- master seed: {}", self.seed);
        let _ = writeln!(
            s,
            "- grid: {}",
            if self.quick {
                "quick (reduced)"
            } else {
                "full"
            }
        );
        let _ = writeln!(s, "- run time: {elapsed_s:.1} s");
        s
    }
}
