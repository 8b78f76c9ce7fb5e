//! File formats for demonstrations (`docs/formats.md`): CSV and NumPy `.npz`, and per-episode
//! gradient samples (NumPy `.npy` / `.npz`), parsed from any
//! reader and written to any writer. This module never opens files itself: the caller names the source, and every
//! error carries that name with the line and column where the problem is.

mod npy;
mod npz;
pub use npy::{GRADIENTS_ARRAY, GradientArray, read_gradients_npy, read_gradients_npz};
pub use npz::{
    NpyArray, NpzDemonstrations, parse_npy, read_demonstrations_npz, read_npz_demonstrations,
};

use std::collections::HashSet;
use std::fmt;
use std::io::{Read, Write};

use crate::{Dataset, DatasetBuilder, MdpError};

/// Where in an input a problem is.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct Location {
    /// The input's name (usually its path).
    pub source: String,
    /// 1-based line, when known.
    pub line: Option<u64>,
    /// 1-based column and its header name, when known.
    pub column: Option<(usize, String)>,
}

impl fmt::Display for Location {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.source)?;
        if let Some(line) = self.line {
            write!(f, ", line {line}")?;
        }
        if let Some((col, name)) = &self.column {
            write!(f, ", column {col} ({name})")?;
        }
        Ok(())
    }
}

/// What kind of problem a [`FormatError`] reports.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum FormatErrorKind {
    /// No data rows (or no header).
    Empty,
    /// A required column is absent.
    MissingColumn,
    /// A column name is not part of the format.
    UnknownColumn,
    /// A column appears twice.
    DuplicateColumn,
    /// A row has a different number of fields than the header.
    RaggedRow,
    /// A field is not a number (or not an integer where one is required).
    NotANumber,
    /// A field is NaN or infinite.
    NonFinite,
    /// Steps are not consecutive from 0, or an episode's rows are not contiguous.
    Order,
    /// A terminal flag is not 0/1, or is set on a step that is not the episode's last.
    Terminal,
    /// The input is not valid CSV or UTF-8, or could not be read.
    Syntax,
    /// The assembled dataset is invalid.
    Dataset,
}

/// A problem in an input file, with its location.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{location}: {message}")]
pub struct FormatError {
    /// Where.
    pub location: Location,
    /// What kind of problem.
    pub kind: FormatErrorKind,
    /// A human-readable description.
    pub message: String,
}

impl FormatError {
    fn new(location: Location, kind: FormatErrorKind, message: impl Into<String>) -> Self {
        Self {
            location,
            kind,
            message: message.into(),
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Column {
    Episode,
    Step,
    Terminal,
    State(usize),
    Action(usize),
    Feature(usize),
}

fn parse_column(name: &str) -> Option<Column> {
    let indexed = |prefix: &str| {
        name.strip_prefix(prefix)
            .filter(|d| !d.is_empty() && d.bytes().all(|b| b.is_ascii_digit()))
            .filter(|d| d.len() == 1 || !d.starts_with('0'))
            .and_then(|d| d.parse::<usize>().ok())
    };
    match name {
        "episode" => Some(Column::Episode),
        "step" => Some(Column::Step),
        "terminal" => Some(Column::Terminal),
        _ => indexed("phi")
            .map(Column::Feature)
            .or_else(|| indexed("s").map(Column::State))
            .or_else(|| indexed("a").map(Column::Action)),
    }
}

/// The parsed header: which field holds what.
struct Layout {
    names: Vec<String>,
    episode: usize,
    step: usize,
    terminal: Option<usize>,
    states: Vec<usize>,
    actions: Vec<usize>,
    features: Vec<usize>,
}

fn layout(source: &str, header: &csv::StringRecord) -> Result<Layout, FormatError> {
    let at = |col: usize, name: &str| Location {
        source: source.to_string(),
        line: Some(1),
        column: Some((col + 1, name.to_string())),
    };
    let mut found: Vec<(Column, usize)> = Vec::new();
    let mut names = Vec::new();
    for (i, raw) in header.iter().enumerate() {
        let name = raw.trim();
        names.push(name.to_string());
        let col = parse_column(name).ok_or_else(|| {
            FormatError::new(
                at(i, name),
                FormatErrorKind::UnknownColumn,
                format!(
                    "unknown column '{name}' (expected episode, step, s<k>, a<k>, phi<k>, terminal)"
                ),
            )
        })?;
        if found.iter().any(|(c, _)| *c == col) {
            return Err(FormatError::new(
                at(i, name),
                FormatErrorKind::DuplicateColumn,
                format!("column '{name}' appears twice"),
            ));
        }
        found.push((col, i));
    }
    let missing = |what: &str| {
        FormatError::new(
            Location {
                source: source.to_string(),
                line: Some(1),
                column: None,
            },
            FormatErrorKind::MissingColumn,
            format!("missing column '{what}'"),
        )
    };
    let single = |c: Column, name: &str| {
        found
            .iter()
            .find(|(x, _)| *x == c)
            .map(|(_, i)| *i)
            .ok_or_else(|| missing(name))
    };
    let block = |prefix: &str, make: fn(usize) -> Column| -> Result<Vec<usize>, FormatError> {
        let count = found
            .iter()
            .filter(|(c, _)| std::mem::discriminant(c) == std::mem::discriminant(&make(0)))
            .count();
        if count == 0 {
            return Err(missing(&format!("{prefix}0")));
        }
        (0..count)
            .map(|k| single(make(k), &format!("{prefix}{k}")))
            .collect()
    };
    Ok(Layout {
        episode: single(Column::Episode, "episode")?,
        step: single(Column::Step, "step")?,
        terminal: single(Column::Terminal, "terminal").ok(),
        states: block("s", Column::State)?,
        actions: block("a", Column::Action)?,
        features: block("phi", Column::Feature)?,
        names,
    })
}

/// Reads demonstrations in the CSV format of `docs/formats.md`:
/// a header `episode,step,s0..s{n-1},a0..a{m-1},phi0..phi{q-1}[,terminal]` (any column order),
/// then one row per step, rows grouped by episode, steps consecutive from 0. `terminal` (0/1)
/// may be 1 only on an episode's last row. `source` names the input in error messages.
pub fn read_demonstrations_csv<R: Read>(reader: R, source: &str) -> Result<Dataset, FormatError> {
    let mut rdr = csv::ReaderBuilder::new()
        .has_headers(true)
        .flexible(false)
        .trim(csv::Trim::All)
        .from_reader(reader);
    let loc = |line: Option<u64>| Location {
        source: source.to_string(),
        line,
        column: None,
    };
    let map_csv = |e: csv::Error| {
        let line = e.position().map(|p| p.line());
        match e.kind() {
            csv::ErrorKind::UnequalLengths {
                expected_len, len, ..
            } => FormatError::new(
                loc(line),
                FormatErrorKind::RaggedRow,
                format!("row has {len} fields but the header has {expected_len}"),
            ),
            _ => FormatError::new(loc(line), FormatErrorKind::Syntax, e.to_string()),
        }
    };
    let header = rdr.headers().map_err(map_csv)?.clone();
    if header.is_empty() || (header.len() == 1 && header[0].is_empty()) {
        return Err(FormatError::new(
            loc(None),
            FormatErrorKind::Empty,
            "the file is empty (no header)",
        ));
    }
    let lay = layout(source, &header)?;
    let (n, m, q) = (lay.states.len(), lay.actions.len(), lay.features.len());
    let mut builder = DatasetBuilder::new(n, m, q);
    let (mut state, mut action, mut features) = (vec![0.0; n], vec![0.0; m], vec![0.0; q]);
    let mut seen: HashSet<i64> = HashSet::new();
    let mut current: Option<(i64, u64)> = None; // (episode id, next expected step)
    let mut terminal_pending: Option<u64> = None; // line of a terminal=1 row
    let mut record = csv::StringRecord::new();
    loop {
        match rdr.read_record(&mut record) {
            Ok(true) => {}
            Ok(false) => break,
            Err(e) => return Err(map_csv(e)),
        }
        let line = record.position().map_or(0, |p| p.line());
        let field_loc = |i: usize| Location {
            source: source.to_string(),
            line: Some(line),
            column: Some((i + 1, lay.names[i].clone())),
        };
        let integer = |i: usize| -> Result<i64, FormatError> {
            record[i].parse::<i64>().map_err(|_| {
                FormatError::new(
                    field_loc(i),
                    FormatErrorKind::NotANumber,
                    format!("'{}' is not an integer", &record[i]),
                )
            })
        };
        let number = |i: usize| -> Result<f64, FormatError> {
            let v = record[i].parse::<f64>().map_err(|_| {
                FormatError::new(
                    field_loc(i),
                    FormatErrorKind::NotANumber,
                    format!("'{}' is not a number", &record[i]),
                )
            })?;
            if !v.is_finite() {
                return Err(FormatError::new(
                    field_loc(i),
                    FormatErrorKind::NonFinite,
                    format!("'{}' is not finite", &record[i]),
                ));
            }
            Ok(v)
        };
        let episode = integer(lay.episode)?;
        let step = integer(lay.step)?;
        let terminal = match lay.terminal {
            None => false,
            Some(i) => match &record[i] {
                "0" | "" => false,
                "1" => true,
                other => {
                    return Err(FormatError::new(
                        field_loc(i),
                        FormatErrorKind::Terminal,
                        format!("terminal must be 0 or 1, found '{other}'"),
                    ));
                }
            },
        };
        let order_err = |msg: String| {
            FormatError::new(
                Location {
                    source: source.to_string(),
                    line: Some(line),
                    column: Some((lay.step + 1, lay.names[lay.step].clone())),
                },
                FormatErrorKind::Order,
                msg,
            )
        };
        match current {
            Some((id, next)) if id == episode => {
                if let Some(tline) = terminal_pending {
                    return Err(FormatError::new(
                        field_loc(lay.terminal.unwrap_or(lay.step)),
                        FormatErrorKind::Terminal,
                        format!(
                            "episode {episode} continues after the terminal step on line {tline}"
                        ),
                    ));
                }
                if step as u64 != next || step < 0 {
                    return Err(order_err(format!(
                        "episode {episode}: expected step {next}, found {step}"
                    )));
                }
                current = Some((id, next + 1));
            }
            _ => {
                if current.is_some() {
                    builder
                        .end_episode(terminal_pending.is_some())
                        .map_err(|e| dataset_err(source, line, e))?;
                }
                if !seen.insert(episode) {
                    return Err(FormatError::new(
                        field_loc(lay.episode),
                        FormatErrorKind::Order,
                        format!(
                            "rows of episode {episode} are not contiguous (it appeared before)"
                        ),
                    ));
                }
                if step != 0 {
                    return Err(order_err(format!(
                        "episode {episode} starts at step {step}, expected 0"
                    )));
                }
                current = Some((episode, 1));
                terminal_pending = None;
            }
        }
        if terminal {
            terminal_pending = Some(line);
        }
        for (dst, cols) in [
            (&mut state, &lay.states),
            (&mut action, &lay.actions),
            (&mut features, &lay.features),
        ] {
            for (k, &i) in cols.iter().enumerate() {
                dst[k] = number(i)?;
            }
        }
        builder
            .push_step(&state, &action, &features)
            .map_err(|e| dataset_err(source, line, e))?;
    }
    if current.is_none() {
        return Err(FormatError::new(
            loc(None),
            FormatErrorKind::Empty,
            "the file has a header but no data rows",
        ));
    }
    builder
        .end_episode(terminal_pending.is_some())
        .map_err(|e| dataset_err(source, 0, e))?;
    builder.build().map_err(|e| dataset_err(source, 0, e))
}

fn dataset_err(source: &str, line: u64, e: MdpError) -> FormatError {
    FormatError::new(
        Location {
            source: source.to_string(),
            line: (line > 0).then_some(line),
            column: None,
        },
        FormatErrorKind::Dataset,
        e.to_string(),
    )
}

/// Writes `data` in the CSV format read by [`read_demonstrations_csv`], with a `terminal`
/// column. Numbers use Rust's shortest round-trip representation, so reading back is exact.
pub fn write_demonstrations_csv<W: Write>(data: &Dataset, mut writer: W) -> std::io::Result<()> {
    let (n, m, q) = (data.state_dim(), data.action_dim(), data.feature_dim());
    let mut header = String::from("episode,step");
    for (prefix, count) in [("s", n), ("a", m), ("phi", q)] {
        for k in 0..count {
            header.push_str(&format!(",{prefix}{k}"));
        }
    }
    header.push_str(",terminal\n");
    writer.write_all(header.as_bytes())?;
    let mut line = String::new();
    for (i, e) in data.episodes().enumerate() {
        for t in 0..e.len() {
            line.clear();
            line.push_str(&format!("{i},{t}"));
            for v in e.state(t).iter().chain(e.action(t)).chain(e.features(t)) {
                line.push_str(&format!(",{v}"));
            }
            let last = t + 1 == e.len();
            line.push_str(if last && e.is_terminal() {
                ",1\n"
            } else {
                ",0\n"
            });
            writer.write_all(line.as_bytes())?;
        }
    }
    writer.flush()
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn read(s: &str) -> Result<Dataset, FormatError> {
        read_demonstrations_csv(s.as_bytes(), "demos.csv")
    }

    #[test]
    fn reads_a_small_file() {
        let d = read(
            "episode,step,s0,a0,phi0,phi1,terminal\n\
             0,0,1.5,0.1,-1,-2,0\n\
             0,1,2.5,0.2,-3,-4,1\n\
             7,0,0,1,0,0,0\n",
        )
        .unwrap();
        assert_eq!(d.n_episodes(), 2);
        assert_eq!(d.terminal(), &[true, false]);
        assert_eq!(d.episode(0).features(1), &[-3.0, -4.0]);
        assert_eq!(d.episode(1).len(), 1);
    }

    #[test]
    fn round_trips_exactly() {
        let d = Dataset::new(
            2,
            1,
            1,
            vec![0.1, -1e-300, 1.0 / 3.0, 5e10, 2.0, 3.0],
            vec![std::f64::consts::PI, -0.0, 7.0],
            vec![1.0, 2.0, 3.0],
            vec![0, 2, 3],
            vec![true, false],
        )
        .unwrap();
        let mut buf = Vec::new();
        write_demonstrations_csv(&d, &mut buf).unwrap();
        let back = read_demonstrations_csv(buf.as_slice(), "x").unwrap();
        assert_eq!(back, d);
    }

    fn err(s: &str) -> FormatError {
        read(s).unwrap_err()
    }

    #[test]
    fn errors_name_line_and_column() {
        let e = err("episode,step,s0,a0,phi0\n0,0,1,abc,3\n");
        assert_eq!(e.kind, FormatErrorKind::NotANumber);
        assert_eq!(
            e.to_string(),
            "demos.csv, line 2, column 4 (a0): 'abc' is not a number"
        );
        let e = err("episode,step,s0,a0,phi0\n0,0,1,2,3\n0,1,1,2,NaN\n");
        assert_eq!(e.kind, FormatErrorKind::NonFinite);
        assert_eq!(e.location.line, Some(3));
        assert_eq!(e.location.column, Some((5, "phi0".into())));
        let e = err("episode,step,s0,a0,phi0\n0,0,1,2,3\n0,2,1,2,3\n");
        assert_eq!(e.kind, FormatErrorKind::Order);
        assert!(e.message.contains("expected step 1, found 2"), "{e}");
        let e = err("episode,step,s0,a0,phi0\n0,0,1,2,3\n1,0,1,2,3\n0,1,1,2,3\n");
        assert_eq!(e.kind, FormatErrorKind::Order);
        let e = err("episode,step,s0,a0,phi0\n0,0,1,2\n");
        assert_eq!(e.kind, FormatErrorKind::RaggedRow);
        assert_eq!(e.location.line, Some(2));
        assert_eq!(err("").kind, FormatErrorKind::Empty);
        assert_eq!(
            err("episode,step,s0,a0,phi0\n").kind,
            FormatErrorKind::Empty
        );
        let e = err("episode,step,s0,a0\n0,0,1,2\n");
        assert_eq!(e.kind, FormatErrorKind::MissingColumn);
        assert!(e.message.contains("phi0"));
        let e = err("episode,step,s0,s2,a0,phi0\n0,0,1,1,2,3\n");
        assert_eq!(e.kind, FormatErrorKind::MissingColumn);
        assert!(e.message.contains("s1"));
        let e = err("episode,step,s0,act0,phi0\n0,0,1,2,3\n");
        assert_eq!(e.kind, FormatErrorKind::UnknownColumn);
        assert_eq!(e.location.column, Some((4, "act0".into())));
        let e = err("episode,step,s0,a0,phi0,terminal\n0,0,1,2,3,1\n0,1,1,2,3,0\n");
        assert_eq!(e.kind, FormatErrorKind::Terminal);
        let e = err("episode,step,s0,a0,phi0,terminal\n0,0,1,2,3,2\n");
        assert_eq!(e.kind, FormatErrorKind::Terminal);
        let e = err("episode,step,s0,a0,phi0\n0,1,1,2,3\n");
        assert_eq!(e.kind, FormatErrorKind::Order);
        let e = err("episode,step,s0,a0,phi0\n0.5,0,1,2,3\n");
        assert_eq!(e.kind, FormatErrorKind::NotANumber);
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 256, rng_seed: proptest::test_runner::RngSeed::Fixed(5), ..ProptestConfig::default() })]
        #[test]
        fn arbitrary_bytes_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..400)) {
            let _ = read_demonstrations_csv(bytes.as_slice(), "fuzz");
        }

        #[test]
        fn mutated_valid_files_never_panic(cut in 0usize..120, insert in any::<u8>()) {
            let mut s = b"episode,step,s0,a0,phi0,terminal\n0,0,1,2,3,0\n0,1,1,2,3,1\n1,0,4,5,6,0\n".to_vec();
            let cut = cut.min(s.len());
            s.insert(cut, insert);
            let _ = read_demonstrations_csv(s.as_slice(), "fuzz");
        }
    }
}
