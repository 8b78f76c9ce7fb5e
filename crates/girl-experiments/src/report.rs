//! From cell records to every output file: CSVs, figures, the canonical `cells.jsonl` and
//! `REPORT.md`.
//!
//! [`write_outputs`] is the only place results are written, whether the records come straight
//! from a single-machine run or from merged shard files; given the same records it writes the
//! same bytes (the report header, which names machines and run time, and the Table 1 timings are
//! the only measurements that differ between runs).

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use serde::Serialize;

use crate::grid::{CellKey, CellOutput, CellRecord, Experiment, GridSpec};
use crate::provenance::Provenance;
use crate::{ExperimentError, Result, estimators, fig1, fig2, fig3, table1, write_file};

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
    /// Sections computed outside the grid (Fig. 4, which runs on one machine), appended after
    /// the grid's sections in this order.
    pub extra_sections: Vec<ExtraSection>,
}

/// A report section computed outside the grid.
#[derive(Debug, Clone, PartialEq)]
pub struct ExtraSection {
    /// The experiment's command-line name (e.g. `fig4`).
    pub name: String,
    /// Its Markdown, starting with a `##` heading.
    pub markdown: String,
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
        if r.index != i || &r.key != k || r.key.experiment() != output_experiment(&r.output) {
            return Err(ExperimentError::Config(format!(
                "record {i} is cell {} {:?}, expected {:?}",
                r.index, r.key, k
            )));
        }
    }
    Ok(())
}

fn output_experiment(o: &CellOutput) -> Experiment {
    match o {
        CellOutput::Fig1(_) => Experiment::Fig1,
        CellOutput::Fig2(_) => Experiment::Fig2,
        CellOutput::Table1(_) => Experiment::Table1,
        CellOutput::Fig3(_) => Experiment::Fig3,
        CellOutput::Estimators(_) => Experiment::Estimators,
    }
}

/// Writes every output of `spec` from its complete, ordered `records` into `out`; returns the
/// files written (sorted).
pub fn write_outputs(
    spec: &GridSpec,
    records: &[CellRecord],
    out: &Path,
    info: &RunInfo,
) -> Result<Vec<PathBuf>> {
    check_complete(spec, records)?;
    let mut files: Vec<PathBuf> = Vec::new();
    let mut sections: Vec<String> = Vec::new();
    let put = |name: &str, contents: &str, files: &mut Vec<PathBuf>| -> Result<()> {
        let p = out.join(name);
        write_file(&p, contents)?;
        files.push(p);
        Ok(())
    };

    if let Some(cfg) = &spec.fig1 {
        let cell = records
            .iter()
            .find_map(|r| match &r.output {
                CellOutput::Fig1(c) => Some(c),
                _ => None,
            })
            .expect("checked complete");
        let (planes, frontier) = fig1::to_csv(cfg, cell);
        put("fig1.csv", &planes, &mut files)?;
        put("fig1_frontier.csv", &frontier, &mut files)?;
        files.extend(fig1::plot(cfg, cell, out)?);
        sections.push(fig1::report_section(cfg, cell));
    }

    if let Some(cfg) = &spec.fig2 {
        let mut by_dim: BTreeMap<usize, fig2::DimCells<'_>> = BTreeMap::new();
        for r in records {
            if let (
                CellKey::Fig2 {
                    dim,
                    weights,
                    dataset,
                },
                CellOutput::Fig2(c),
            ) = (&r.key, &r.output)
            {
                by_dim
                    .entry(*dim)
                    .or_default()
                    .push((*weights, *dataset, c));
            }
        }
        let by_dim: Vec<(usize, fig2::DimCells<'_>)> = cfg
            .dims
            .iter()
            .map(|d| (*d, by_dim.remove(d).unwrap_or_default()))
            .collect();
        let rows = fig2::aggregate(cfg, &by_dim);
        let paired = fig2::paired_baseline_differences(cfg, &by_dim);
        put("fig2.csv", &fig2::to_csv(&rows), &mut files)?;
        put("fig2_pairs.csv", &fig2::pairs_csv(&by_dim), &mut files)?;
        files.extend(fig2::plot(cfg, &rows, out)?);
        sections.push(fig2::report_section(cfg, &rows, &paired));
    }

    if let Some(cfg) = &spec.table1 {
        let cells: Vec<&table1::Table1Cell> = records
            .iter()
            .filter_map(|r| match &r.output {
                CellOutput::Table1(c) => Some(c),
                _ => None,
            })
            .collect();
        let rows = table1::aggregate(cfg, &cells);
        let mut machines: Vec<String> = cells.iter().map(|c| c.machine.clone()).collect();
        machines.sort();
        machines.dedup();
        put("table1.csv", &table1::to_csv(&rows), &mut files)?;
        put("table1_runs.csv", &table1::runs_csv(&cells), &mut files)?;
        files.extend(table1::plot(cfg, &rows, out)?);
        let loads: Vec<f64> = cells.iter().filter_map(|c| c.load_average).collect();
        let load = (!loads.is_empty()).then(|| {
            (
                loads.iter().copied().fold(f64::INFINITY, f64::min),
                loads.iter().copied().fold(f64::NEG_INFINITY, f64::max),
            )
        });
        sections.push(table1::report_section(cfg, &rows, &machines, load));
    }

    if let Some(cfg) = &spec.fig3 {
        let cells: Vec<(usize, usize, &fig3::Fig3Cell)> = records
            .iter()
            .filter_map(|r| match (&r.key, &r.output) {
                (CellKey::Fig3 { weights, dataset }, CellOutput::Fig3(c)) => {
                    Some((*weights, *dataset, c))
                }
                _ => None,
            })
            .collect();
        let rows = fig3::aggregate(cfg, &cells);
        put("fig3.csv", &fig3::to_csv(&rows), &mut files)?;
        put("fig3_pairs.csv", &fig3::pairs_csv(&cells), &mut files)?;
        files.extend(fig3::plot(cfg, &rows, out)?);
        sections.push(fig3::report_section(cfg, &rows));
    }

    if let Some(grid) = &spec.estimators {
        let cells: Vec<&estimators::EstimatorCell> = records
            .iter()
            .filter_map(|r| match &r.output {
                CellOutput::Estimators(c) => Some(c),
                _ => None,
            })
            .collect();
        let rows = estimators::summarize_cells(grid, &cells)?;
        put("estimators.csv", &estimators::to_csv(&rows), &mut files)?;
        sections.push(estimators::report_section(&rows));
    }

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
    for s in sections
        .iter()
        .chain(info.extra_sections.iter().map(|e| &e.markdown))
    {
        report.push('\n');
        report.push_str(s);
    }
    report.push_str(&not_reproduced(spec, info));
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

fn not_reproduced(spec: &GridSpec, info: &RunInfo) -> String {
    let selected = spec.experiments();
    let mut lines = Vec::new();
    if !info.extra_sections.iter().any(|e| e.name == "fig4") {
        lines.push(
            "- fig4 (Fig. 4, mountain car): not in this run; `cargo xtask reproduce fig4` \
             computes it on one machine (it is not sharded)."
                .to_string(),
        );
    }
    for e in Experiment::ALL {
        if !selected.contains(&e) {
            lines.push(format!(
                "- {}: not selected in this run (`cargo xtask reproduce {}`).",
                e.name(),
                e.name()
            ));
        }
    }
    if lines.is_empty() {
        return String::new();
    }
    format!("\n## Not in this run\n\n{}\n", lines.join("\n"))
}
