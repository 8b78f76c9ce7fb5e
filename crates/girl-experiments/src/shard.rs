//! Splitting a grid over machines: one append-only JSONL file per shard, resumable, merged back
//! into exactly the results of a single-machine run.
//!
//! Shard `K` of `N` (1-based) owns the cells whose grid index `i` satisfies `i mod N = K − 1`
//! (round robin, so every shard gets a similar mix of cheap and expensive cells). Its file
//! `shard-K-of-N.jsonl` holds:
//! - a `{"type":"provenance", …}` line at every start or resume: grid fingerprint and spec, the
//!   shard, the software version, git revision, machine and thread count;
//! - one `{"type":"cell", …}` line per finished cell ([`CellRecord`]), appended and flushed as
//!   soon as the cell is done, in completion order.
//!
//! Resuming reads the file, checks that it belongs to the same grid, shard and git revision,
//! drops a torn last line (a run killed mid-write), and computes only the missing cells.
//! [`merge`] checks that every file belongs to the same grid (fingerprint and spec), that every
//! cell is present exactly once, and returns the records sorted by cell index, from which
//! [`write_outputs`](crate::report::write_outputs) writes byte-identical results. Floats are
//! written in shortest round-trip form and parsed back exactly (`serde_json`'s
//! `float_roundtrip`).

use std::collections::BTreeMap;
use std::fs::{File, OpenOptions};
use std::io::{BufRead, BufReader, Write};
use std::path::{Path, PathBuf};
use std::sync::Mutex;

use serde::{Deserialize, Serialize};

use crate::grid::{CellKey, CellRecord, GridSpec, run_cells};
use crate::provenance::Provenance;
use crate::report::to_json;
use crate::{ExperimentError, Progress, Result};

/// Shard `index` (1-based) of `count`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shard {
    /// `K ∈ 1..=N`.
    pub index: usize,
    /// `N ≥ 1`.
    pub count: usize,
}

impl Shard {
    /// Shard `index` of `count`; errors unless `1 ≤ index ≤ count`.
    pub fn new(index: usize, count: usize) -> Result<Self> {
        if count == 0 || index == 0 || index > count {
            return Err(ExperimentError::Config(format!(
                "shard {index}/{count}: need 1 <= K <= N"
            )));
        }
        Ok(Self { index, count })
    }

    /// Parses `K/N`.
    pub fn parse(s: &str) -> Result<Self> {
        let bad = || ExperimentError::Config(format!("invalid shard '{s}', expected K/N"));
        let (k, n) = s.split_once('/').ok_or_else(bad)?;
        Self::new(
            k.trim().parse().map_err(|_| bad())?,
            n.trim().parse().map_err(|_| bad())?,
        )
    }

    /// The shard of a SLURM array task, from `SLURM_ARRAY_TASK_ID`, `SLURM_ARRAY_TASK_COUNT`
    /// and (if set) `SLURM_ARRAY_TASK_MIN`: `K = ID − MIN + 1`, `N = COUNT`. `None` outside an
    /// array job.
    pub fn from_slurm(get: impl Fn(&str) -> Option<String>) -> Result<Option<Self>> {
        let (Some(id), Some(count)) = (get("SLURM_ARRAY_TASK_ID"), get("SLURM_ARRAY_TASK_COUNT"))
        else {
            return Ok(None);
        };
        let num = |name: &str, v: &str| {
            v.trim().parse::<usize>().map_err(|_| {
                ExperimentError::Config(format!("{name}='{v}' is not a non-negative integer"))
            })
        };
        let id = num("SLURM_ARRAY_TASK_ID", &id)?;
        let count = num("SLURM_ARRAY_TASK_COUNT", &count)?;
        let min = match get("SLURM_ARRAY_TASK_MIN") {
            Some(m) => num("SLURM_ARRAY_TASK_MIN", &m)?,
            None => 0,
        };
        if id < min {
            return Err(ExperimentError::Config(format!(
                "SLURM_ARRAY_TASK_ID {id} is below SLURM_ARRAY_TASK_MIN {min}"
            )));
        }
        Self::new(id - min + 1, count).map(Some)
    }

    /// Whether this shard owns grid cell `i`.
    pub fn owns(&self, i: usize) -> bool {
        i % self.count == self.index - 1
    }

    /// `shard-K-of-N.jsonl`.
    pub fn file_name(&self) -> String {
        format!("shard-{}-of-{}.jsonl", self.index, self.count)
    }
}

/// The header line written at every start or resume of a shard.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ShardHeader {
    /// [`GridSpec::fingerprint`].
    pub fingerprint: String,
    /// `K`.
    pub shard: usize,
    /// `N`.
    pub shards: usize,
    /// The grid.
    pub grid: GridSpec,
    /// Who computed the following lines.
    pub provenance: Provenance,
}

/// One line of a shard file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "lowercase")]
enum Line {
    Provenance(Box<ShardHeader>),
    Cell(CellRecord),
}

/// A parsed shard file.
#[derive(Debug, Clone, PartialEq)]
pub struct ShardFile {
    /// The file.
    pub path: PathBuf,
    /// Its provenance lines, in order (at least one).
    pub headers: Vec<ShardHeader>,
    /// Its cell lines, in file order.
    pub records: Vec<CellRecord>,
    /// Length in bytes of the valid prefix (a torn last line is excluded).
    pub valid_len: u64,
    /// Whether the last line was torn (no newline and not parseable) and ignored.
    pub torn_tail: bool,
}

fn shard_err(path: &Path, message: String) -> ExperimentError {
    ExperimentError::Shard {
        path: path.to_path_buf(),
        message,
    }
}

fn io_err(path: &Path) -> impl Fn(std::io::Error) -> ExperimentError + '_ {
    move |source| ExperimentError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// Reads a shard file. A last line without a newline that does not parse (a run killed while
/// writing) is ignored; any other malformed line is an error naming the line.
pub fn read_shard_file(path: &Path) -> Result<ShardFile> {
    let file = File::open(path).map_err(io_err(path))?;
    let mut reader = BufReader::new(file);
    let mut headers = Vec::new();
    let mut records = Vec::new();
    let mut valid_len = 0u64;
    let mut torn_tail = false;
    let mut line = String::new();
    let mut number = 0usize;
    loop {
        line.clear();
        let read = reader.read_line(&mut line).map_err(io_err(path))?;
        if read == 0 {
            break;
        }
        number += 1;
        let complete = line.ends_with('\n');
        match serde_json::from_str::<Line>(line.trim_end()) {
            Ok(_) if !complete => {
                // Parseable but unterminated: the newline was lost; treat as torn and redo it.
                torn_tail = true;
                break;
            }
            Ok(Line::Provenance(h)) => headers.push(*h),
            Ok(Line::Cell(r)) => records.push(r),
            Err(_) if !complete => {
                torn_tail = true;
                break;
            }
            Err(e) => return Err(shard_err(path, format!("line {number}: {e}"))),
        }
        valid_len += read as u64;
    }
    if headers.is_empty() && !records.is_empty() {
        return Err(shard_err(
            path,
            "no provenance line before the cells".into(),
        ));
    }
    Ok(ShardFile {
        path: path.to_path_buf(),
        headers,
        records,
        valid_len,
        torn_tail,
    })
}

/// What [`run_shard`] did.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ShardRun {
    /// The shard file.
    pub path: PathBuf,
    /// Cells this shard owns.
    pub owned: usize,
    /// Cells already in the file when it started (resumed).
    pub resumed: usize,
    /// Cells computed now.
    pub computed: usize,
}

/// Runs (or resumes) shard `shard` of `spec`, appending to `dir/shard-K-of-N.jsonl`.
///
/// Refuses to resume a file of another grid, shard or git revision (results would mix code
/// versions). [`Progress::start`] receives the number of cells still to compute.
pub fn run_shard(
    spec: &GridSpec,
    shard: Shard,
    dir: &Path,
    provenance: &Provenance,
    progress: &dyn Progress,
) -> Result<ShardRun> {
    spec.validate()?;
    std::fs::create_dir_all(dir).map_err(io_err(dir))?;
    let path = dir.join(shard.file_name());
    let fingerprint = spec.fingerprint();
    let mut done: BTreeMap<usize, CellKey> = BTreeMap::new();
    if path.exists() {
        let existing = read_shard_file(&path)?;
        for h in &existing.headers {
            if h.fingerprint != fingerprint || &h.grid != spec {
                return Err(shard_err(
                    &path,
                    format!(
                        "belongs to grid {} but this run is grid {fingerprint}: use another \
                         --out directory or delete the file",
                        h.fingerprint
                    ),
                ));
            }
            if (h.shard, h.shards) != (shard.index, shard.count) {
                return Err(shard_err(
                    &path,
                    format!(
                        "holds shard {}/{}, not {}/{}",
                        h.shard, h.shards, shard.index, shard.count
                    ),
                ));
            }
            if h.provenance.git_revision != provenance.git_revision {
                return Err(shard_err(
                    &path,
                    format!(
                        "was computed at git revision {}, this is {}: results would mix code \
                         versions; delete the file to start over",
                        h.provenance.git_revision, provenance.git_revision
                    ),
                ));
            }
        }
        if existing.torn_tail {
            let f = OpenOptions::new()
                .write(true)
                .open(&path)
                .map_err(io_err(&path))?;
            f.set_len(existing.valid_len).map_err(io_err(&path))?;
        }
        for r in existing.records {
            done.insert(r.index, r.key);
        }
    }
    let cells = spec.cells();
    for (i, key) in &done {
        if cells.get(*i) != Some(key) || !shard.owns(*i) {
            return Err(shard_err(
                &path,
                format!("cell {i} {key} is not cell {i} of this shard"),
            ));
        }
    }
    let owned: Vec<(usize, CellKey)> = cells
        .into_iter()
        .enumerate()
        .filter(|(i, _)| shard.owns(*i))
        .collect();
    let pending: Vec<(usize, CellKey)> = owned
        .iter()
        .filter(|(i, _)| !done.contains_key(i))
        .cloned()
        .collect();
    let mut file = OpenOptions::new()
        .create(true)
        .append(true)
        .open(&path)
        .map_err(io_err(&path))?;
    let header = Line::Provenance(Box::new(ShardHeader {
        fingerprint,
        shard: shard.index,
        shards: shard.count,
        grid: spec.clone(),
        provenance: provenance.clone(),
    }));
    writeln!(file, "{}", to_json(&header)?).map_err(io_err(&path))?;
    file.flush().map_err(io_err(&path))?;
    let file = Mutex::new(file);
    let sink = |r: &CellRecord| -> Result<()> {
        let line = to_json(&Line::Cell(r.clone()))?;
        let mut f = file.lock().expect("no panics while holding the lock");
        writeln!(f, "{line}").map_err(io_err(&path))?;
        f.flush().map_err(io_err(&path))
    };
    progress.start(pending.len() as u64);
    let computed = run_cells(spec, &pending, progress, &sink)?.len();
    progress.finish();
    Ok(ShardRun {
        path: path.clone(),
        owned: owned.len(),
        resumed: done.len(),
        computed,
    })
}

/// The result of [`merge`].
#[derive(Debug, Clone, PartialEq)]
pub struct Merged {
    /// The common grid.
    pub spec: GridSpec,
    /// Every cell, sorted by index.
    pub records: Vec<CellRecord>,
    /// The provenance lines of every file, in file order.
    pub provenance: Vec<Provenance>,
    /// Number of shards `N`.
    pub shards: usize,
    /// The shard files read.
    pub files: Vec<PathBuf>,
}

/// The shard files under `inputs`: each input is a shard file or a directory whose
/// `shard-*-of-*.jsonl` files are taken (sorted by name).
pub fn shard_files(inputs: &[PathBuf]) -> Result<Vec<PathBuf>> {
    let mut files = Vec::new();
    for input in inputs {
        if input.is_dir() {
            let mut found: Vec<PathBuf> = std::fs::read_dir(input)
                .map_err(io_err(input))?
                .filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|p| {
                    p.file_name().and_then(|n| n.to_str()).is_some_and(|n| {
                        n.starts_with("shard-") && n.contains("-of-") && n.ends_with(".jsonl")
                    })
                })
                .collect();
            found.sort();
            files.extend(found);
        } else {
            files.push(input.clone());
        }
    }
    if files.is_empty() {
        return Err(ExperimentError::Config(format!(
            "no shard files (shard-K-of-N.jsonl) under {}",
            inputs
                .iter()
                .map(|p| p.display().to_string())
                .collect::<Vec<_>>()
                .join(", ")
        )));
    }
    Ok(files)
}

/// Reads and checks the shard files under `inputs` (see the module documentation).
pub fn merge(inputs: &[PathBuf]) -> Result<Merged> {
    let files = shard_files(inputs)?;
    let mut spec: Option<(GridSpec, String, usize, PathBuf)> = None;
    let mut provenance = Vec::new();
    let mut by_index: BTreeMap<usize, (CellRecord, PathBuf)> = BTreeMap::new();
    let mut revisions: Vec<String> = Vec::new();
    for path in &files {
        let f = read_shard_file(path)?;
        if f.headers.is_empty() {
            return Err(shard_err(path, "empty shard file".into()));
        }
        for h in &f.headers {
            if h.grid.fingerprint() != h.fingerprint {
                return Err(shard_err(
                    path,
                    format!(
                        "its grid hashes to {}, not the recorded fingerprint {} (edited?)",
                        h.grid.fingerprint(),
                        h.fingerprint
                    ),
                ));
            }
            match &spec {
                None => {
                    spec = Some((
                        h.grid.clone(),
                        h.fingerprint.clone(),
                        h.shards,
                        path.clone(),
                    ))
                }
                Some((_, fp, n, first)) => {
                    if &h.fingerprint != fp {
                        return Err(shard_err(
                            path,
                            format!(
                                "belongs to grid {}, but {} belongs to grid {fp}",
                                h.fingerprint,
                                first.display()
                            ),
                        ));
                    }
                    if h.shards != *n {
                        return Err(shard_err(
                            path,
                            format!("is a shard of {}, but {} of {n}", h.shards, first.display()),
                        ));
                    }
                }
            }
            if !revisions.contains(&h.provenance.git_revision) {
                revisions.push(h.provenance.git_revision.clone());
            }
            provenance.push(h.provenance.clone());
        }
        for r in f.records {
            match by_index.get(&r.index) {
                None => {
                    by_index.insert(r.index, (r, path.clone()));
                }
                Some((prev, prev_path)) => {
                    // Measurements (wall-clock times) legitimately differ between two
                    // computations; any other difference means the shards disagree.
                    let result = |o: &crate::grid::CellOutput| {
                        let mut o = o.clone();
                        o.strip_timings();
                        o
                    };
                    if prev.key != r.key || result(&prev.output) != result(&r.output) {
                        return Err(shard_err(
                            path,
                            format!(
                                "cell {} differs from its copy in {}",
                                r.index,
                                prev_path.display()
                            ),
                        ));
                    }
                }
            }
        }
    }
    let (spec, _, shards, _) = spec.expect("at least one header");
    if revisions.len() > 1 {
        return Err(ExperimentError::Config(format!(
            "the shards were computed at different git revisions ({}): results would mix code \
             versions",
            revisions.join(", ")
        )));
    }
    spec.validate()?;
    let cells = spec.cells();
    let missing: Vec<usize> = (0..cells.len())
        .filter(|i| !by_index.contains_key(i))
        .collect();
    if !missing.is_empty() {
        let mut incomplete: Vec<usize> = missing.iter().map(|i| i % shards + 1).collect();
        incomplete.sort_unstable();
        incomplete.dedup();
        return Err(ExperimentError::Config(format!(
            "{} of {} cells are missing (first: {}); incomplete shards: {} of {shards}",
            missing.len(),
            cells.len(),
            missing
                .iter()
                .take(5)
                .map(|i| i.to_string())
                .collect::<Vec<_>>()
                .join(", "),
            incomplete
                .iter()
                .map(|k| k.to_string())
                .collect::<Vec<_>>()
                .join(", ")
        )));
    }
    let mut records = Vec::with_capacity(cells.len());
    for (i, key) in cells.iter().enumerate() {
        let (r, path) = by_index.remove(&i).expect("checked above");
        if &r.key != key {
            return Err(shard_err(
                &path,
                format!("cell {i} is {}, but the grid's cell {i} is {key}", r.key),
            ));
        }
        records.push(r);
    }
    if let Some((i, (_, path))) = by_index.into_iter().next() {
        return Err(shard_err(
            &path,
            format!("cell {i} is outside the grid of {} cells", cells.len()),
        ));
    }
    Ok(Merged {
        spec,
        records,
        provenance,
        shards,
        files,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shard_parsing_and_ownership() {
        let s = Shard::parse("2/3").unwrap();
        assert_eq!((s.index, s.count), (2, 3));
        assert!(s.owns(1) && s.owns(4) && !s.owns(0) && !s.owns(2));
        assert!(Shard::parse("0/3").is_err());
        assert!(Shard::parse("4/3").is_err());
        assert!(Shard::parse("x").is_err());
        assert_eq!(s.file_name(), "shard-2-of-3.jsonl");
    }

    #[test]
    fn slurm_environment() {
        let env = |vars: &'static [(&'static str, &'static str)]| {
            move |k: &str| {
                vars.iter()
                    .find(|(n, _)| *n == k)
                    .map(|(_, v)| v.to_string())
            }
        };
        assert_eq!(Shard::from_slurm(env(&[])).unwrap(), None);
        let s = Shard::from_slurm(env(&[
            ("SLURM_ARRAY_TASK_ID", "0"),
            ("SLURM_ARRAY_TASK_COUNT", "4"),
            ("SLURM_ARRAY_TASK_MIN", "0"),
        ]))
        .unwrap()
        .unwrap();
        assert_eq!((s.index, s.count), (1, 4));
        let s = Shard::from_slurm(env(&[
            ("SLURM_ARRAY_TASK_ID", "4"),
            ("SLURM_ARRAY_TASK_COUNT", "4"),
            ("SLURM_ARRAY_TASK_MIN", "1"),
        ]))
        .unwrap()
        .unwrap();
        assert_eq!((s.index, s.count), (4, 4));
        assert!(
            Shard::from_slurm(env(&[
                ("SLURM_ARRAY_TASK_ID", "x"),
                ("SLURM_ARRAY_TASK_COUNT", "4")
            ]))
            .is_err()
        );
    }
}
