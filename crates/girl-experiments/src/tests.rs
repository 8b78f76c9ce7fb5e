//! Tests of the grid machinery on a tiny grid (a few seconds in debug): determinism across thread
//! counts, shard/merge byte-identity, resumption, and that every output file is written.

use std::path::{Path, PathBuf};

use girl_gradient::Estimator;

use crate::grid::{CellKey, CellRecord, Experiment, GridSpec, run_cells};
use crate::provenance::Provenance;
use crate::report::{RunInfo, write_outputs};
use crate::shard::{Shard, merge, read_shard_file, run_shard};
use crate::vocabulary::Algorithm;
use crate::{NoProgress, fig1, fig2, fig3, fig4, sigma, table1};

/// A grid small enough for debug tests, covering every experiment.
fn tiny_spec(with_table1: bool) -> GridSpec {
    let mut spec = GridSpec::new(Experiment::ALL, 7, true);
    spec.fig1 = Some(fig1::Fig1Config {
        episodes: vec![5, 20],
        frontier_points: 21,
        ..fig1::Fig1Config::full()
    });
    spec.fig2 = Some(fig2::Fig2Config {
        dims: vec![2, 3],
        weights: 2,
        datasets: 2,
        episodes: vec![5, 20],
        ..fig2::Fig2Config::full()
    });
    spec.table1 = with_table1.then(|| table1::Table1Config {
        weights: vec![0.2, 0.5, 0.3],
        datasets: 2,
        episodes: vec![5, 10],
        estimators: vec![Estimator::GpomdpBaseline, Estimator::Enac],
        algorithms: vec![Algorithm::Pgirl, Algorithm::Girl, Algorithm::GirlPaper],
        max_evaluations: 40,
        expert_std: 1.0,
    });
    spec.fig3 = Some(fig3::Fig3Config {
        weights: 2,
        datasets: 1,
        episodes: vec![10, 20],
        ..fig3::Fig3Config::full()
    });
    let est = spec.estimators.as_mut().expect("selected");
    est.dims = vec![2];
    est.episodes = vec![5, 10];
    est.datasets = 3;
    spec.fig4 = Some(fig4::Fig4Grid {
        budgets: vec![10, 30],
        repetitions: 2,
        seed: 7,
        parameters: fig4::Fig4Parameters {
            lspi_episodes: 20,
            evaluation_starts: 10,
            reirl_trajectories: 10,
            reirl_trajectory_steps: 50,
            ..fig4::Fig4Parameters::default()
        },
    });
    spec.sigma = Some(sigma::SigmaConfig {
        agents_per_intention: 2,
        episodes: vec![5, 10],
        repetitions: 1,
        calibration_episodes: vec![20],
        calibration_datasets: 3,
        ..sigma::SigmaConfig::quick()
    });
    spec.validate().expect("valid tiny grid");
    spec
}

fn provenance(spec: &GridSpec) -> Provenance {
    Provenance::collect("test-revision".into(), spec.seed, spec.quick)
}

fn run_with_threads(spec: &GridSpec, threads: usize) -> Vec<CellRecord> {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .expect("thread pool");
    let cells: Vec<_> = spec.cells().into_iter().enumerate().collect();
    pool.install(|| run_cells(spec, &cells, &NoProgress, &|_| Ok(())).expect("grid runs"))
}

/// Removes what legitimately differs between two runs: wall-clock times and the machine.
fn without_timings(mut records: Vec<CellRecord>) -> Vec<CellRecord> {
    for r in &mut records {
        r.output.strip_timings();
    }
    records
}

fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("girl-experiments-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("temp dir");
    dir
}

/// Every file of `dir` (name → bytes), sorted.
fn files(dir: &Path) -> Vec<(String, Vec<u8>)> {
    let mut v: Vec<(String, Vec<u8>)> = std::fs::read_dir(dir)
        .expect("dir")
        .map(|e| e.expect("entry").path())
        .filter(|p| p.is_file())
        .map(|p| {
            (
                p.file_name().unwrap().to_string_lossy().into_owned(),
                std::fs::read(&p).expect("read"),
            )
        })
        .collect();
    v.sort();
    v
}

/// REPORT.md without its provenance header (machine, revision, run time differ by design).
fn report_body(bytes: &[u8]) -> String {
    let s = String::from_utf8(bytes.to_vec()).expect("utf-8");
    let at = s.find("\nEvery number below").expect("report body");
    s[at..].to_string()
}

#[test]
fn the_grid_is_identical_with_one_and_two_threads() {
    let spec = tiny_spec(true);
    let one = without_timings(run_with_threads(&spec, 1));
    let two = without_timings(run_with_threads(&spec, 2));
    assert_eq!(one.len(), spec.cells().len());
    assert_eq!(one, two);
    // Cells are numbered in grid order.
    assert!(one.iter().enumerate().all(|(i, r)| r.index == i));
}

#[test]
fn three_shards_merge_into_the_single_machine_results_byte_for_byte() {
    let spec = tiny_spec(false);
    let single_dir = temp_dir("single");
    let records = run_with_threads(&spec, 2);
    let info = RunInfo {
        provenance: vec![provenance(&spec)],
        elapsed_s: Some(1.0),
        shards: 1,
    };
    let written = write_outputs(&spec, &records, &single_dir, &info).expect("outputs");
    for f in &written {
        let len = std::fs::metadata(f).expect("written").len();
        assert!(len > 0, "{} is empty", f.display());
    }

    let shard_dir = temp_dir("shards");
    for k in 1..=3 {
        let shard = Shard::new(k, 3).unwrap();
        let run = run_shard(&spec, shard, &shard_dir, &provenance(&spec), &NoProgress)
            .expect("shard runs");
        assert_eq!(run.resumed, 0);
        assert_eq!(run.computed, run.owned);
    }
    let merged = merge(std::slice::from_ref(&shard_dir)).expect("merge");
    assert_eq!(merged.shards, 3);
    assert_eq!(
        without_timings(merged.records.clone()),
        without_timings(records.clone())
    );
    let merged_dir = temp_dir("merged");
    write_outputs(
        &merged.spec,
        &merged.records,
        &merged_dir,
        &RunInfo {
            provenance: merged.provenance.clone(),
            elapsed_s: None,
            shards: merged.shards,
        },
    )
    .expect("merged outputs");

    let (a, b) = (files(&single_dir), files(&merged_dir));
    assert_eq!(
        a.iter().map(|f| &f.0).collect::<Vec<_>>(),
        b.iter().map(|f| &f.0).collect::<Vec<_>>()
    );
    for ((name, x), (_, y)) in a.iter().zip(&b) {
        if name == "REPORT.md" {
            assert_eq!(report_body(x), report_body(y));
        } else {
            assert!(
                x == y,
                "{name} differs between the single run and the merge"
            );
        }
    }
    for dir in [single_dir, shard_dir, merged_dir] {
        let _ = std::fs::remove_dir_all(dir);
    }
}

#[test]
fn a_killed_shard_resumes_and_foreign_files_are_refused() {
    let spec = tiny_spec(true);
    let dir = temp_dir("resume");
    let shard = Shard::new(1, 2).unwrap();
    let prov = provenance(&spec);
    let first = run_shard(&spec, shard, &dir, &prov, &NoProgress).expect("shard runs");
    let path = first.path.clone();
    let full = read_shard_file(&path).expect("readable");
    assert_eq!(full.records.len(), first.owned);

    // Simulate a kill: keep the first two cells and half of the third line.
    let text = std::fs::read_to_string(&path).unwrap();
    let lines: Vec<&str> = text.split_inclusive('\n').collect();
    let mut torn: String = lines[..3].concat();
    torn.push_str(&lines[3][..lines[3].len() / 2]);
    std::fs::write(&path, torn).unwrap();
    let parsed = read_shard_file(&path).expect("torn tail tolerated");
    assert!(parsed.torn_tail);
    assert_eq!(parsed.records.len(), 2);

    let again = run_shard(&spec, shard, &dir, &prov, &NoProgress).expect("resumes");
    assert_eq!(again.resumed, 2);
    assert_eq!(again.computed, first.owned - 2);
    let resumed = read_shard_file(&path).expect("readable");
    assert_eq!(resumed.headers.len(), 2);
    assert!(!resumed.torn_tail);
    let mut a = without_timings(full.records);
    let mut b = without_timings(resumed.records);
    a.sort_by_key(|r| r.index);
    b.sort_by_key(|r| r.index);
    assert_eq!(a, b);

    // The other shard is missing: the merge names it.
    let err = merge(std::slice::from_ref(&dir)).unwrap_err().to_string();
    assert!(err.contains("incomplete shards: 2 of 2"), "{err}");
    run_shard(&spec, Shard::new(2, 2).unwrap(), &dir, &prov, &NoProgress).expect("shard 2");
    let merged = merge(std::slice::from_ref(&dir)).expect("complete");
    assert_eq!(merged.records.len(), spec.cells().len());

    // Another grid, another revision, another shard count: refused.
    let mut other = spec.clone();
    other.seed += 1;
    let err = run_shard(&other, shard, &dir, &prov, &NoProgress).unwrap_err();
    assert!(err.to_string().contains("belongs to grid"), "{err}");
    let mut later = prov.clone();
    later.git_revision = "another-revision".into();
    let err = run_shard(&spec, shard, &dir, &later, &NoProgress).unwrap_err();
    assert!(err.to_string().contains("git revision"), "{err}");
    let other_dir = temp_dir("resume-other");
    run_shard(
        &other,
        Shard::new(1, 1).unwrap(),
        &other_dir,
        &prov,
        &NoProgress,
    )
    .expect("other grid");
    let err = merge(&[dir.clone(), other_dir.clone()]).unwrap_err();
    assert!(err.to_string().contains("grid"), "{err}");
    for d in [dir, other_dir] {
        let _ = std::fs::remove_dir_all(d);
    }
}

#[test]
fn every_figure_is_written_as_svg_and_png() {
    let spec = tiny_spec(true);
    let dir = temp_dir("plots");
    let records = run_with_threads(&spec, 2);
    let info = RunInfo {
        provenance: vec![provenance(&spec)],
        elapsed_s: Some(1.0),
        shards: 1,
    };
    write_outputs(&spec, &records, &dir, &info).expect("outputs");
    for stem in [
        "fig1",
        "fig2a",
        "fig2b",
        "table1",
        "fig3a",
        "fig3b",
        "fig3c",
        "fig4",
        "sigma_clustering",
    ] {
        let svg = std::fs::read_to_string(dir.join(format!("{stem}.svg"))).expect("svg");
        assert!(svg.contains("<svg") && svg.contains("<text"), "{stem}.svg");
        let png = std::fs::read(dir.join(format!("{stem}.png"))).expect("png");
        assert!(
            png.len() > 1000 && png.starts_with(b"\x89PNG"),
            "{stem}.png"
        );
    }
    for csv in [
        "fig1.csv",
        "fig1_frontier.csv",
        "fig2.csv",
        "fig2_pairs.csv",
        "table1.csv",
        "table1_runs.csv",
        "fig3.csv",
        "fig3_pairs.csv",
        "estimators.csv",
        "fig4.csv",
        "fig4_cells.csv",
        "sigma_clustering.csv",
        "sigma_calibration.csv",
        "cells.jsonl",
    ] {
        let text = std::fs::read_to_string(dir.join(csv)).expect(csv);
        assert!(text.lines().count() > 1, "{csv}");
    }
    let report = std::fs::read_to_string(dir.join("REPORT.md")).unwrap();
    for heading in [
        "## Fig. 1",
        "## Fig. 2a-d",
        "## Table 1",
        "## Fig. 3a-c",
        "## Fig. 4",
        "## Σ-GIRL and multiple intentions",
    ] {
        assert!(report.contains(heading), "{heading}");
    }
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn seeds_depend_on_random_factors_only() {
    // The same Fig. 2 cell computed inside two different grids is the same.
    let spec = tiny_spec(false);
    let mut smaller = spec.clone();
    smaller.fig2.as_mut().unwrap().dims = vec![3];
    smaller.fig1 = None;
    let key = CellKey::Fig2(fig2::Fig2Key {
        dim: 3,
        weights: 1,
        dataset: 0,
    });
    assert_eq!(
        crate::grid::run_cell(&spec, &key).unwrap(),
        crate::grid::run_cell(&smaller, &key).unwrap()
    );
    assert_ne!(spec.fingerprint(), smaller.fingerprint());
    let w = fig2::expert_weights(7, 5, 3);
    assert!((w.iter().sum::<f64>() - 1.0).abs() < 1e-12 && w.iter().all(|v| *v >= 0.0));
}

#[test]
fn each_experiment_has_one_name_as_field_tag_and_command() {
    let spec = tiny_spec(true);
    let json: serde_json::Value = serde_json::to_value(&spec).unwrap();
    for &e in Experiment::ALL {
        assert_eq!(Experiment::from_name(e.name()), Some(e));
        assert_eq!(serde_json::to_value(e).unwrap(), e.name());
        assert!(json[e.name()].is_object(), "GridSpec field {}", e.name());
    }
    let cells = spec.cells();
    for &e in Experiment::ALL {
        let key = cells.iter().find(|k| k.experiment() == e).expect("a cell");
        let v = serde_json::to_value(key).unwrap();
        assert_eq!(v["experiment"], e.name(), "{key}");
        let back: CellKey = serde_json::from_value(v).unwrap();
        assert_eq!(&back, key);
    }
}

#[test]
fn a_failing_cell_keeps_its_source_and_bad_input_is_an_error() {
    use std::error::Error as _;
    let spec = tiny_spec(false);
    let foreign = CellKey::Fig2(fig2::Fig2Key {
        dim: 99,
        weights: 0,
        dataset: 0,
    });
    let err = run_cells(&spec, &[(4, foreign)], &NoProgress, &|_| Ok(())).unwrap_err();
    assert!(
        matches!(&err, crate::ExperimentError::Cell { index: 4, .. }),
        "{err}"
    );
    let source = err.source().expect("the cause is kept").to_string();
    assert!(source.contains("not a cell of this fig2 grid"), "{source}");
    assert!(err.to_string().contains("\"dim\":99"), "{err}");

    // An invalid configuration is an error from any cell, not a panic.
    let mut bad = spec.clone();
    bad.fig1.as_mut().unwrap().episodes.clear();
    let err = crate::grid::run_cell(&bad, &CellKey::Fig1(fig1::Fig1Key)).unwrap_err();
    assert!(err.to_string().contains("fig1"), "{err}");
    assert!(fig1::run_cell(&bad.fig1.clone().unwrap(), 7).is_err());
    let mut bad = spec.clone();
    bad.fig4.as_mut().unwrap().budgets.clear();
    let key = CellKey::Fig4(fig4::Fig4Key { repetition: 0 });
    assert!(crate::grid::run_cell(&bad, &key).is_err());
    let mut none = spec.clone();
    none.fig4 = None;
    assert!(crate::grid::run_cell(&none, &key).is_err());
}
