//! File formats for demonstrations (`docs/formats.md`): CSV and NumPy `.npz`, and per-episode
//! gradient samples (NumPy `.npy` / `.npz`), parsed from any
//! reader and written to any writer. This module never opens files itself: the caller names the source, and every
//! error carries that name with the line and column where the problem is.

mod npy;
mod npz;
pub use npy::{
    GRADIENTS_ARRAY, GradientArray, gradients_from_array, read_gradients_npy,
    read_gradients_npy_with_limit, read_gradients_npz, read_gradients_npz_with_limit,
};
pub use npz::{
    ArrayValues, DemonstrationArrays, NpyArray, NpzDemonstrations, dataset_from_arrays, parse_npy,
    read_demonstrations_npz, read_demonstrations_npz_with_limit, read_npz_demonstrations,
    read_npz_demonstrations_with_limit,
};

use std::cell::RefCell;
use std::collections::{HashSet, VecDeque};
use std::fmt;
use std::io::{Read, Write};
use std::rc::Rc;

use crate::{Dataset, DatasetBuilder, MdpError, SizeLimit};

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

/// At most this many characters of an input field or header name are echoed in a message.
pub const ECHO_LIMIT: usize = 40;

/// `text` as echoed in an error message: whole when short, else its first [`ECHO_LIMIT`]
/// characters followed by `…` and its length (a 200 MB field must not print 200 MB).
pub fn echo(text: &str) -> String {
    match text.char_indices().nth(ECHO_LIMIT) {
        None => text.to_string(),
        Some((cut, _)) => format!("{}… ({} bytes)", &text[..cut], text.len()),
    }
}

/// The physical-line bookkeeping of a CSV input, fed by [`TrackedReader`] as bytes are read.
///
/// The `csv` crate counts only `\n` and reports the line where it *started* reading a record
/// (before the blank lines and the `\n` of a `\r\n` it skips), so its line numbers are wrong
/// for CRLF, CR-only and blank-line files. This tracker records every line break (`\n`,
/// `\r\n` or a lone `\r`) by byte offset and maps a record's start offset to the physical
/// line of its first byte. It also follows CSV quoting to detect an unterminated quote.
#[derive(Debug, Default, PartialEq)]
struct LineTracker {
    /// `(start, end)` byte offsets of line breaks not yet passed by a query.
    breaks: VecDeque<(u64, u64)>,
    /// Line breaks already passed (dropped from `breaks`).
    passed: u64,
    /// Bytes seen so far.
    offset: u64,
    /// A `\r` at `offset - 1` whose break may still extend to `\r\n`.
    pending_cr: bool,
    quote: QuoteState,
    /// The physical line where the currently open quote was opened.
    quote_line: u64,
    eof: bool,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
enum QuoteState {
    /// Outside quotes; whether the next byte starts a field.
    #[default]
    FieldStart,
    Unquoted,
    Quoted,
    /// A `"` inside a quoted field: either the closing quote or the first of `""`.
    QuoteInQuoted,
}

impl LineTracker {
    fn feed(&mut self, bytes: &[u8]) {
        // Outside quotes, a buffer without `"` or `\r` (every buffer of an LF file without
        // quoting) only records its `\n` breaks, and the quote state after it depends on its
        // last byte alone: what `feed_bytewise` does, found by memchr's vectorized searches.
        let unquoted = matches!(self.quote, QuoteState::FieldStart | QuoteState::Unquoted);
        if !unquoted || self.pending_cr || memchr::memchr2(b'"', b'\r', bytes).is_some() {
            return self.feed_bytewise(bytes);
        }
        for at in memchr::memchr_iter(b'\n', bytes) {
            let at = self.offset + at as u64;
            self.breaks.push_back((at, at + 1));
        }
        if let Some(&last) = bytes.last() {
            self.quote = if last == b',' || last == b'\n' {
                QuoteState::FieldStart
            } else {
                QuoteState::Unquoted
            };
        }
        self.offset += bytes.len() as u64;
    }

    /// [`feed`](Self::feed) one byte at a time: the line-break and quoting state machine.
    fn feed_bytewise(&mut self, bytes: &[u8]) {
        for &b in bytes {
            let at = self.offset;
            if self.pending_cr {
                self.pending_cr = false;
                if b == b'\n' {
                    // Extend the `\r` break to `\r\n`.
                    if let Some(last) = self.breaks.back_mut() {
                        last.1 = at + 1;
                    }
                    self.offset += 1;
                    continue;
                }
            }
            let newline = b == b'\n' || b == b'\r';
            if newline {
                self.breaks.push_back((at, at + 1));
                self.pending_cr = b == b'\r';
            }
            self.quote = match (self.quote, b) {
                (QuoteState::FieldStart, b'"') => {
                    self.quote_line = self.passed + self.breaks.len() as u64 + 1;
                    QuoteState::Quoted
                }
                (QuoteState::Quoted, b'"') => QuoteState::QuoteInQuoted,
                (QuoteState::Quoted, _) => QuoteState::Quoted,
                (QuoteState::QuoteInQuoted, b'"') => QuoteState::Quoted,
                (_, b',') => QuoteState::FieldStart,
                (_, _) if newline => QuoteState::FieldStart,
                _ => QuoteState::Unquoted,
            };
            self.offset += 1;
        }
    }

    /// The 1-based physical line of the first byte at or after `byte` that is not a line
    /// break (where a record that the `csv` crate positions at `byte` really starts). Queries
    /// must come with non-decreasing offsets.
    fn line_at(&mut self, byte: u64) -> u64 {
        // A break that starts before `byte` but ends after it is a `\r\n` whose `\r` ended the
        // previous record: the record starts after its end.
        let mut cursor = byte;
        while let Some(&(start, end)) = self.breaks.front() {
            if start < byte {
                self.breaks.pop_front();
                self.passed += 1;
                cursor = cursor.max(end);
            } else {
                break;
            }
        }
        // Blank lines the parser skipped at the record's start.
        let mut skipped = 0;
        for &(start, end) in &self.breaks {
            if start == cursor {
                skipped += 1;
                cursor = end;
            } else {
                break;
            }
        }
        self.passed + skipped + 1
    }

    /// The line of a quote left open at the end of the input, if any.
    fn unterminated_quote(&self) -> Option<u64> {
        (self.eof && self.quote == QuoteState::Quoted).then_some(self.quote_line)
    }
}

/// A reader that feeds every byte it passes on to a [`LineTracker`].
struct TrackedReader<R> {
    inner: R,
    tracker: Rc<RefCell<LineTracker>>,
}

impl<R: Read> Read for TrackedReader<R> {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        let n = self.inner.read(buf)?;
        let mut t = self.tracker.borrow_mut();
        if n == 0 && !buf.is_empty() {
            t.eof = true;
        }
        t.feed(&buf[..n]);
        Ok(n)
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

fn layout(source: &str, line: u64, header: &csv::StringRecord) -> Result<Layout, FormatError> {
    let at = |col: usize, name: &str| Location {
        source: source.to_string(),
        line: Some(line),
        column: Some((col + 1, name.to_string())),
    };
    let mut found: Vec<(Column, usize)> = Vec::new();
    let mut names = Vec::new();
    for (i, raw) in header.iter().enumerate() {
        let name = raw.trim();
        let shown = echo(name);
        let name = shown.as_str();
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
                line: Some(line),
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

/// Bytes the CSV reader asks its source for at a time: the reader buffers its input itself,
/// so a caller need not wrap a file in a `BufReader` (which would copy every byte once more).
const CSV_BUFFER: usize = 1 << 16;

/// Reads demonstrations in the CSV format of `docs/formats.md`:
/// a header `episode,step,s0..s{n-1},a0..a{m-1},phi0..phi{q-1}[,terminal]` (any column order),
/// then one row per step, rows grouped by episode, steps consecutive from 0. `terminal` (0/1)
/// may be 1 only on an episode's last row. `source` names the input in error messages.
///
/// Line numbers in errors are physical lines of the input (line breaks `\n`, `\r\n` or `\r`,
/// blank lines counted); echoed input is cut to [`ECHO_LIMIT`] characters.
///
/// The input is read in blocks of 64 KiB: a file needs no `BufReader`. The values read are
/// held within the default [`SizeLimit`] ([`read_demonstrations_csv_with_limit`] takes
/// another).
pub fn read_demonstrations_csv<R: Read>(
    reader: R,
    source: &str,
) -> Result<Dataset<'static>, FormatError> {
    read_demonstrations_csv_with_limit(reader, source, SizeLimit::default())
}

/// [`read_demonstrations_csv`] within `limit`: before each row is stored, the values stored so
/// far (`rows · (n + m + q)` numbers of 8 bytes, twice over for the growth of the arrays) are
/// checked against it, so an input too large for the limit is an error naming the line where
/// it was reached, not an allocation failure.
pub fn read_demonstrations_csv_with_limit<R: Read>(
    reader: R,
    source: &str,
    limit: SizeLimit,
) -> Result<Dataset<'static>, FormatError> {
    let tracker = Rc::new(RefCell::new(LineTracker::default()));
    let mut rdr = csv::ReaderBuilder::new()
        .has_headers(true)
        .flexible(false)
        .buffer_capacity(CSV_BUFFER)
        .from_reader(TrackedReader {
            inner: reader,
            tracker: Rc::clone(&tracker),
        });
    let loc = |line: Option<u64>| Location {
        source: source.to_string(),
        line,
        column: None,
    };
    let physical = |byte: u64| tracker.borrow_mut().line_at(byte);
    // Any failure while a quote is still open at the end of the input is that quote's fault:
    // the field swallowed the rest of the file.
    let unterminated = || {
        tracker.borrow().unterminated_quote().map(|line| {
            FormatError::new(
                loc(Some(line)),
                FormatErrorKind::Syntax,
                "a quoted field is not terminated (a '\"' is opened on this line and never closed)",
            )
        })
    };
    let map_csv = |e: csv::Error| {
        if let Some(u) = unterminated() {
            return u;
        }
        let line = e.position().map(|p| physical(p.byte()));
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
    let parsed = (|| -> Result<Dataset<'static>, FormatError> {
        let header = rdr.headers().map_err(map_csv)?.clone();
        let header_line = header.position().map_or(1, |p| physical(p.byte()));
        if header.is_empty() || (header.len() == 1 && header[0].trim().is_empty()) {
            return Err(FormatError::new(
                loc(None),
                FormatErrorKind::Empty,
                "the file is empty (no header)",
            ));
        }
        let lay = layout(source, header_line, &header).map_err(|e| unterminated().unwrap_or(e))?;
        let (n, m, q) = (lay.states.len(), lay.actions.len(), lay.features.len());
        let mut builder = DatasetBuilder::new(n, m, q);
        let (mut state, mut action, mut features) = (vec![0.0; n], vec![0.0; m], vec![0.0; q]);
        let mut seen: HashSet<i64> = HashSet::new();
        let mut current: Option<(i64, u64)> = None; // (episode id, next expected step)
        let mut terminal_pending: Option<u64> = None; // line of a terminal=1 row
        let mut record = csv::StringRecord::new();
        let mut rows: usize = 0;
        loop {
            match rdr.read_record(&mut record) {
                Ok(true) => {}
                Ok(false) => break,
                Err(e) => return Err(map_csv(e)),
            }
            let line = record.position().map_or(0, |p| physical(p.byte()));
            rows += 1;
            if rows.is_power_of_two() {
                limit
                    .check(
                        || format!("{rows} rows of {} values", n + m + q),
                        &[rows, n + m + q, 2],
                        8,
                    )
                    .map_err(|e| {
                        FormatError::new(loc(Some(line)), FormatErrorKind::Dataset, e.to_string())
                    })?;
            }
            let field_loc = |i: usize| Location {
                source: source.to_string(),
                line: Some(line),
                column: Some((i + 1, lay.names[i].clone())),
            };
            // Fields are read without surrounding whitespace. Trimmed here, field by field, not
            // by the `csv` reader: its `Trim::All` builds a new record for every row.
            let field = |i: usize| record[i].trim();
            let integer = |i: usize| -> Result<i64, FormatError> {
                field(i).parse::<i64>().map_err(|_| {
                    FormatError::new(
                        field_loc(i),
                        FormatErrorKind::NotANumber,
                        format!("'{}' is not an integer", echo(field(i))),
                    )
                })
            };
            let number = |i: usize| -> Result<f64, FormatError> {
                let v = field(i).parse::<f64>().map_err(|_| {
                    FormatError::new(
                        field_loc(i),
                        FormatErrorKind::NotANumber,
                        format!("'{}' is not a number", echo(field(i))),
                    )
                })?;
                if !v.is_finite() {
                    return Err(FormatError::new(
                        field_loc(i),
                        FormatErrorKind::NonFinite,
                        format!("'{}' is not finite", echo(field(i))),
                    ));
                }
                Ok(v)
            };
            let episode = integer(lay.episode)?;
            let step = integer(lay.step)?;
            let terminal = match lay.terminal {
                None => false,
                Some(i) => match field(i) {
                    "0" | "" => false,
                    "1" => true,
                    other => {
                        return Err(FormatError::new(
                            field_loc(i),
                            FormatErrorKind::Terminal,
                            format!("terminal must be 0 or 1, found '{}'", echo(other)),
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
    })();
    parsed.map_err(|e| unterminated().unwrap_or(e))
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

    fn read(s: &str) -> Result<Dataset<'static>, FormatError> {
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

    /// Whitespace around names and values (spaces, tabs, a no-break space, inside quotes too)
    /// is not part of them: the file reads as its clean twin, and an error echoes the value
    /// without it. A header of blanks is an empty file.
    #[test]
    fn whitespace_around_fields_is_ignored() {
        let clean = read(
            "episode,step,s0,a0,phi0,terminal\n\
             0,0,1.5,0.1,-1,0\n\
             0,1,2.5,0.2,-3,1\n",
        )
        .unwrap();
        let padded = read(
            " episode ,\tstep, s0 ,a0\u{a0},phi0 , terminal\n\
             0 , 0,\t1.5\t,0.1,\" -1 \",0\n\
             \u{a0}0,1 ,2.5,  0.2,-3,1 \n",
        )
        .unwrap();
        assert_eq!(padded, clean);
        let e = err("episode,step,s0,a0,phi0\n0,0, 1.5x ,0.1,-1\n");
        assert!(e.message.contains("'1.5x' is not a number"), "{e}");
        assert_eq!(err(" \n").kind, FormatErrorKind::Empty);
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

    #[test]
    fn line_numbers_are_physical_for_crlf_cr_and_blank_lines() {
        // The bad field is on physical line 4 in each variant.
        for (name, text) in [
            (
                "LF",
                "episode,step,s0,a0,phi0\n0,0,1,2,3\n0,1,1,2,3\n0,2,1,x,3\n",
            ),
            (
                "CRLF",
                "episode,step,s0,a0,phi0\r\n0,0,1,2,3\r\n0,1,1,2,3\r\n0,2,1,x,3\r\n",
            ),
            (
                "CR",
                "episode,step,s0,a0,phi0\r0,0,1,2,3\r0,1,1,2,3\r0,2,1,x,3\r",
            ),
            ("blank", "episode,step,s0,a0,phi0\n0,0,1,2,3\n\n0,1,1,x,3\n"),
            (
                "blank CRLF",
                "episode,step,s0,a0,phi0\r\n\r\n0,0,1,2,3\r\n0,1,1,x,3\r\n",
            ),
        ] {
            let e = err(text);
            assert_eq!(e.kind, FormatErrorKind::NotANumber, "{name}: {e}");
            assert_eq!(e.location.line, Some(4), "{name}: {e}");
        }
        // A ragged row after blank lines, in a CRLF file.
        let e = err("episode,step,s0,a0,phi0\r\n0,0,1,2,3\r\n\r\n\r\n0,1,1,2\r\n");
        assert_eq!(e.kind, FormatErrorKind::RaggedRow);
        assert_eq!(e.location.line, Some(5), "{e}");
        // The header itself, after a blank line.
        let e = err("\nepisode,step,s0,b0,phi0\n0,0,1,2,3\n");
        assert_eq!(e.kind, FormatErrorKind::UnknownColumn);
        assert_eq!(e.location.line, Some(2), "{e}");
    }

    #[test]
    fn echoed_input_is_truncated() {
        let long = "7".repeat(10_000) + "x";
        let e = err(&format!("episode,step,s0,a0,phi0\n0,0,1,{long},3\n"));
        assert_eq!(e.kind, FormatErrorKind::NotANumber);
        assert!(e.to_string().len() < 200, "{e}");
        assert!(e.message.contains("(10001 bytes)"), "{e}");
        let e = err(&format!("episode,step,s0,a0,phi0,{long}\n"));
        assert_eq!(e.kind, FormatErrorKind::UnknownColumn);
        assert!(e.to_string().len() < 300, "{e}");
        assert_eq!(echo("short"), "short");
        // Cut on a character boundary.
        assert!(echo(&"é".repeat(100)).starts_with(&"é".repeat(ECHO_LIMIT)));
    }

    #[test]
    fn an_unterminated_quote_is_named_with_its_line() {
        let e = err("episode,step,s0,a0,phi0\n0,0,1,2,3\n0,1,\"1,2,3\n0,2,1,2,3\n");
        assert_eq!(e.kind, FormatErrorKind::Syntax, "{e}");
        assert_eq!(e.location.line, Some(3), "{e}");
        assert!(e.message.contains("not terminated"), "{e}");
        let e = err("episode,step,\"s0,a0,phi0\n0,0,1,2,3\n");
        assert!(e.message.contains("not terminated"), "{e}");
        assert_eq!(e.location.line, Some(1), "{e}");
        // Properly quoted fields (with an escaped quote) are not mistaken for one.
        let d = read("episode,step,s0,a0,phi0\n0,0,\"1\",2,3\n").unwrap();
        assert_eq!(d.states(), &[1.0]);
        let e = err("episode,step,s0,a0,phi0\n0,0,\"1\"\"\",2,3\n");
        assert_eq!(e.kind, FormatErrorKind::NotANumber, "{e}");
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 256, rng_seed: proptest::test_runner::RngSeed::Fixed(5), ..ProptestConfig::default() })]
        /// The tracker fed in buffers (its eight-bytes-at-a-time path wherever a buffer has no
        /// quote or `\r`) ends in the state of the byte-by-byte machine fed the whole input:
        /// the same breaks, offset, quote state and quote line.
        #[test]
        fn buffered_line_tracking_matches_the_bytewise_machine(
            plain in proptest::collection::vec(
                proptest::sample::select(b"a1.,,\n\n ".to_vec()),
                0..300,
            ),
            specials in proptest::collection::vec(
                (0usize..300, proptest::sample::select(b"\"\r\n".to_vec())),
                0..4,
            ),
            cuts in proptest::collection::vec(0usize..300, 0..6),
        ) {
            // Mostly plain text (the fast path), with up to three quotes or carriage returns.
            let mut bytes = plain;
            for (at, b) in specials {
                bytes.insert(at.min(bytes.len()), b);
            }
            let mut cuts: Vec<usize> = cuts.into_iter().map(|c| c.min(bytes.len())).collect();
            cuts.push(0);
            cuts.push(bytes.len());
            cuts.sort_unstable();
            let mut buffered = LineTracker::default();
            for w in cuts.windows(2) {
                buffered.feed(&bytes[w[0]..w[1]]);
            }
            let mut bytewise = LineTracker::default();
            bytewise.feed_bytewise(&bytes);
            prop_assert_eq!(buffered, bytewise);
        }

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
