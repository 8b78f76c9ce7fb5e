//! From cell records to every output file: CSVs, figures, the canonical `cells.jsonl` and
//! `REPORT.md`.
//!
//! [`write_outputs`] is the only place results are written, whether the records come straight
//! from a single-machine run or from merged shard files; given the same records it writes the
//! same bytes (the report header, which names machines and run time, and the Table 1 timings are
//! the only measurements that differ between runs).

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use serde::Serialize;

use crate::grid::{CellRecord, Experiment, GridSpec, write_experiments};
use crate::provenance::Provenance;
use crate::{ExperimentError, Result, write_file};

/// Where a set of records came from, for the report header.
#[derive(Debug, Clone, PartialEq)]
pub struct RunInfo {
    /// One provenance per run that computed cells (one for a single-machine run, one or more
    /// per shard for a merge).
    pub provenance: Vec<Provenance>,
    /// Wall-clock seconds of the whole run, when known (not for a merge).
    pub elapsed_s: Option<f64>,
    /// Number of shards the records were merged from (1 for a single-machine run).
    pub shards: usize,
}

/// The first line of `cells.jsonl`: the grid the records belong to.
#[derive(Serialize)]
struct GridLine<'a> {
    fingerprint: String,
    grid: &'a GridSpec,
}

/// Checks that `records` are exactly the cells of `spec`, each once, in order.
pub fn check_complete(spec: &GridSpec, records: &[CellRecord]) -> Result<()> {
    let cells = spec.cells();
    if records.len() != cells.len() {
        return Err(ExperimentError::Config(format!(
            "{} of the grid's {} cells are present",
            records.len(),
            cells.len()
        )));
    }
    for (i, (r, k)) in records.iter().zip(&cells).enumerate() {
        if r.index != i || &r.key != k || r.key.experiment() != r.output.experiment() {
            return Err(ExperimentError::Config(format!(
                "record {i} is cell {} {}, expected {k}",
                r.index, r.key
            )));
        }
    }
    Ok(())
}

/// Writes every output of `spec` from its complete, ordered `records` into `out`: each
/// experiment's files ([`Protocol::write_outputs`](crate::protocol::Protocol::write_outputs)),
/// `cells.jsonl` and `REPORT.md` with the experiments' sections in report order. Returns the
/// files written (sorted).
pub fn write_outputs(
    spec: &GridSpec,
    records: &[CellRecord],
    out: &Path,
    info: &RunInfo,
) -> Result<Vec<PathBuf>> {
    spec.validate()?;
    check_complete(spec, records)?;
    let mut files: Vec<PathBuf> = Vec::new();
    let mut sections: Vec<String> = Vec::new();
    for o in write_experiments(spec, records, out)? {
        files.extend(o.files);
        sections.push(o.section);
    }
    let put = |name: &str, contents: &str, files: &mut Vec<PathBuf>| -> Result<()> {
        let p = out.join(name);
        write_file(&p, contents)?;
        files.push(p);
        Ok(())
    };
    put("cells.jsonl", &canonical_jsonl(spec, records)?, &mut files)?;

    let mut report = String::from("# Reproduction report\n\n");
    report.push_str(&header(info));
    let _ = writeln!(
        report,
        "- grid fingerprint: `{}` ({} cells)",
        spec.fingerprint(),
        records.len()
    );
    report.push_str(
        "\nEvery number below was computed by this run. The paper's findings are quoted in \
         italics and its numbers appear only in the Table 1 columns headed **paper**.\n",
    );
    for s in &sections {
        report.push('\n');
        report.push_str(s);
    }
    report.push_str(&not_reproduced(spec));
    put("REPORT.md", &report, &mut files)?;
    files.sort();
    Ok(files)
}

/// The records as JSON lines, grid first, sorted by cell index.
pub fn canonical_jsonl(spec: &GridSpec, records: &[CellRecord]) -> Result<String> {
    let mut s = to_json(&GridLine {
        fingerprint: spec.fingerprint(),
        grid: spec,
    })?;
    s.push('\n');
    let mut sorted: Vec<&CellRecord> = records.iter().collect();
    sorted.sort_by_key(|r| r.index);
    for r in sorted {
        s.push_str(&to_json(r)?);
        s.push('\n');
    }
    Ok(s)
}

/// One value as compact JSON.
pub(crate) fn to_json<T: Serialize + ?Sized>(v: &T) -> Result<String> {
    serde_json::to_string(v).map_err(|e| ExperimentError::Config(format!("JSON: {e}")))
}

fn header(info: &RunInfo) -> String {
    let mut s = String::new();
    match info.provenance.as_slice() {
        [] => {}
        [p] => {
            s.push_str(&p.markdown(info.elapsed_s.unwrap_or(f64::NAN)));
            if info.elapsed_s.is_none() {
                s = s.replace("- run time: NaN s\n", "- run time: n/a (merged)\n");
            }
        }
        many => {
            let first = &many[0];
            let _ = writeln!(s, "- girl version: {}", first.version);
            let _ = writeln!(s, "- master seed: {}", first.seed);
            let _ = writeln!(
                s,
                "- grid: {}",
                if first.quick {
                    "quick (reduced)"
                } else {
                    "full"
                }
            );
            let _ = writeln!(s, "- merged from {} shards, computed by:", info.shards);
            for p in many {
                let _ = writeln!(
                    s,
                    "  - `{}` on {} (rayon threads: {})",
                    p.git_revision, p.machine, p.threads
                );
            }
        }
    }
    s
}

fn not_reproduced(spec: &GridSpec) -> String {
    let selected = spec.experiments();
    let lines: Vec<String> = Experiment::ALL
        .iter()
        .filter(|e| !selected.contains(e))
        .map(|e| {
            format!(
                "- {}: not selected in this run (`cargo xtask reproduce {}`).",
                e.name(),
                e.name()
            )
        })
        .collect();
    if lines.is_empty() {
        return String::new();
    }
    format!("\n## Not in this run\n\n{}\n", lines.join("\n"))
}
