//! Demonstrations from a NumPy `.npz` archive (`docs/formats.md`).

use std::borrow::Cow;
use std::io::{Read, Seek};

use crate::{Dataset, MdpError, SizeLimit};

use super::{FormatError, FormatErrorKind, Location};

/// A decoded `.npy` array: values converted to `f64`, row-major, with its shape.
#[derive(Debug, Clone, PartialEq)]
pub struct NpyArray {
    /// Shape (empty for a scalar).
    pub shape: Vec<usize>,
    /// Values in C (row-major) order.
    pub data: Vec<f64>,
}

/// An array's shape and its values in C (row-major) order, owned or borrowed (e.g. a NumPy
/// buffer read in place by the Python bindings).
#[derive(Debug, Clone, PartialEq)]
pub struct ArrayValues<'a> {
    /// Shape (empty for a scalar).
    pub shape: Vec<usize>,
    /// Values in C order.
    pub data: Cow<'a, [f64]>,
}

impl<'a> ArrayValues<'a> {
    /// The array of `shape` over the caller's `data` (no copy).
    pub fn borrowed(shape: Vec<usize>, data: &'a [f64]) -> Self {
        Self {
            shape,
            data: Cow::Borrowed(data),
        }
    }
}

impl From<NpyArray> for ArrayValues<'static> {
    fn from(a: NpyArray) -> Self {
        Self {
            shape: a.shape,
            data: Cow::Owned(a.data),
        }
    }
}

fn npy_err(
    source: &str,
    array: &str,
    kind: FormatErrorKind,
    msg: impl Into<String>,
) -> FormatError {
    FormatError {
        location: Location {
            source: format!("{source} (array '{array}')"),
            line: None,
            column: None,
        },
        kind,
        message: msg.into(),
    }
}

/// Extracts the value of `key` from the header dict literal, e.g. `'descr': '<f8'`.
fn header_value<'a>(header: &'a str, key: &str) -> Option<&'a str> {
    let start = header.find(&format!("'{key}'"))? + key.len() + 2;
    let rest = header[start..].trim_start().strip_prefix(':')?.trim_start();
    let end = if rest.starts_with('(') {
        rest.find(')')? + 1
    } else if let Some(inner) = rest.strip_prefix('\'') {
        inner.find('\'')? + 2
    } else {
        rest.find([',', '}']).unwrap_or(rest.len())
    };
    Some(rest[..end].trim())
}

/// The header of a `.npy` array: what it declares, before any data is read.
#[derive(Debug, Clone, PartialEq)]
struct NpyHeader {
    shape: Vec<usize>,
    /// `shape`'s product (overflow-checked).
    count: usize,
    kind: char,
    /// Bytes per value.
    size: usize,
    big: bool,
    fortran: bool,
    /// Offset of the first data byte.
    header_end: usize,
}

/// The longest `.npy` header read (NumPy writes 64-byte-aligned headers of about 128 bytes;
/// version 1 caps them at 65535).
const MAX_HEADER_BYTES: usize = 1 << 20;

/// The total length of the magic, version and header of a `.npy` whose first 12 bytes (or
/// fewer, for a truncated file) are `prefix`.
fn npy_preamble_len(prefix: &[u8]) -> Option<usize> {
    if prefix.len() < 10 || &prefix[..6] != b"\x93NUMPY" {
        return None;
    }
    match prefix[6] {
        1 => Some(10 + u16::from_le_bytes([prefix[8], prefix[9]]) as usize),
        2 | 3 if prefix.len() >= 12 => {
            Some(12 + u32::from_le_bytes([prefix[8], prefix[9], prefix[10], prefix[11]]) as usize)
        }
        _ => None,
    }
}

/// Parses one `.npy` file (format versions 1-3; dtypes bool, signed/unsigned integers of 1-8
/// bytes, float32, float64, either byte order; C or Fortran order).
pub fn parse_npy(bytes: &[u8], source: &str, array: &str) -> Result<NpyArray, FormatError> {
    let header = parse_npy_header(bytes, source, array)?;
    decode_npy(&header, &bytes[header.header_end..], source, array)
}

fn parse_npy_header(bytes: &[u8], source: &str, array: &str) -> Result<NpyHeader, FormatError> {
    let bad = |msg: &str| npy_err(source, array, FormatErrorKind::Syntax, msg);
    if bytes.len() < 10 || &bytes[..6] != b"\x93NUMPY" {
        return Err(bad("not a .npy array (bad magic)"));
    }
    let major = bytes[6];
    let (header_len, offset) = match major {
        1 => (u16::from_le_bytes([bytes[8], bytes[9]]) as usize, 10usize),
        2 | 3 => {
            if bytes.len() < 12 {
                return Err(bad("truncated header"));
            }
            (
                u32::from_le_bytes([bytes[8], bytes[9], bytes[10], bytes[11]]) as usize,
                12,
            )
        }
        v => return Err(bad(&format!("unsupported .npy version {v}"))),
    };
    let header_end = offset
        .checked_add(header_len)
        .filter(|&e| e <= bytes.len())
        .ok_or_else(|| bad("truncated header"))?;
    let header =
        std::str::from_utf8(&bytes[offset..header_end]).map_err(|_| bad("header is not text"))?;
    let descr = header_value(header, "descr")
        .and_then(|d| d.strip_prefix('\'')?.strip_suffix('\''))
        .ok_or_else(|| bad("header has no 'descr'"))?;
    let fortran = match header_value(header, "fortran_order") {
        Some("True") => true,
        Some("False") => false,
        _ => return Err(bad("header has no valid 'fortran_order'")),
    };
    let shape_text = header_value(header, "shape")
        .and_then(|s| s.strip_prefix('(')?.strip_suffix(')'))
        .ok_or_else(|| bad("header has no valid 'shape'"))?;
    let shape = shape_text
        .split(',')
        .map(str::trim)
        .filter(|s| !s.is_empty())
        .map(|s| s.parse::<usize>().map_err(|_| bad("invalid shape")))
        .collect::<Result<Vec<_>, _>>()?;
    let count = shape
        .iter()
        .try_fold(1usize, |acc, &d| acc.checked_mul(d))
        .ok_or_else(|| bad("shape overflows"))?;
    let (order, kind, size) = {
        let mut chars = descr.chars();
        let order = chars.next().ok_or_else(|| bad("empty descr"))?;
        let kind = chars.next().ok_or_else(|| bad("invalid descr"))?;
        let size: usize = chars
            .as_str()
            .parse()
            .map_err(|_| bad(&format!("unsupported dtype '{descr}'")))?;
        (order, kind, size)
    };
    let big = match order {
        '<' | '|' | '=' => false,
        '>' => true,
        _ => return Err(bad(&format!("unsupported dtype '{descr}'"))),
    };
    let supported = matches!(
        (kind, size),
        ('f', 4 | 8) | ('i' | 'u', 1 | 2 | 4 | 8) | ('b', 1)
    );
    if !supported {
        return Err(bad(&format!(
            "unsupported dtype '{descr}' (use float64, float32, integers or bool)"
        )));
    }
    count
        .checked_mul(size)
        .ok_or_else(|| bad("shape overflows"))?;
    Ok(NpyHeader {
        shape,
        count,
        kind,
        size,
        big,
        fortran,
        header_end,
    })
}

fn decode_npy(
    header: &NpyHeader,
    body: &[u8],
    source: &str,
    array: &str,
) -> Result<NpyArray, FormatError> {
    let bad = |msg: &str| npy_err(source, array, FormatErrorKind::Syntax, msg);
    let NpyHeader {
        count,
        kind,
        size,
        big,
        fortran,
        ..
    } = *header;
    let shape = header.shape.clone();
    let needed = count * size;
    if body.len() < needed {
        return Err(bad(&format!(
            "data is truncated: {} bytes for {count} values of {size} bytes",
            body.len()
        )));
    }
    let mut data = Vec::with_capacity(count);
    for chunk in body[..needed].chunks_exact(size) {
        let mut buf = [0u8; 8];
        buf[..size].copy_from_slice(chunk);
        if big {
            buf[..size].reverse();
        }
        let v = match (kind, size) {
            ('f', 8) => f64::from_le_bytes(buf),
            ('f', 4) => f64::from(f32::from_le_bytes([buf[0], buf[1], buf[2], buf[3]])),
            ('u', _) | ('b', _) => u64::from_le_bytes(buf) as f64,
            ('i', _) => {
                // Sign-extend from `size` bytes.
                let shift = 64 - 8 * size as u32;
                ((u64::from_le_bytes(buf) << shift) as i64 >> shift) as f64
            }
            _ => unreachable!("dtype checked above"),
        };
        data.push(v);
    }
    if fortran && shape.len() >= 2 {
        data = fortran_to_c(&data, &shape);
    }
    Ok(NpyArray { shape, data })
}

/// Reorders Fortran-order (column-major) values of an array of any rank into C order: the
/// value at multi-index `(i_0, …, i_{k−1})` sits at `Σ_j i_j·Π_{l<j} shape_l` in Fortran order.
fn fortran_to_c(data: &[f64], shape: &[usize]) -> Vec<f64> {
    let mut out = Vec::with_capacity(data.len());
    let mut index = vec![0usize; shape.len()];
    let mut strides = vec![1usize; shape.len()];
    for j in 1..shape.len() {
        strides[j] = strides[j - 1] * shape[j - 1];
    }
    for _ in 0..data.len() {
        let offset: usize = index.iter().zip(&strides).map(|(i, s)| i * s).sum();
        out.push(data[offset]);
        // Advance the C-order multi-index (last axis fastest).
        for j in (0..shape.len()).rev() {
            index[j] += 1;
            if index[j] < shape[j] {
                break;
            }
            index[j] = 0;
        }
    }
    out
}

/// Reads demonstrations from a `.npz` archive with arrays `obs` (`total_steps × n`), `acts`
/// (`total_steps × m`), `phi` (`total_steps × q`) — 1-D arrays mean dimension 1 — and either
/// `episode_starts` (N offsets of each episode's first row, starting at 0) or `indices` (the
/// N−1 split points, as `numpy.split` uses them); optional `terminal` (N booleans). The
/// dataset only: [`read_npz_demonstrations`] also returns the discount the archive may hold.
///
/// The memory the arrays need is checked against the default [`SizeLimit`] before any is
/// inflated ([`read_demonstrations_npz_with_limit`] takes another).
pub fn read_demonstrations_npz<R: Read + Seek>(
    reader: R,
    source: &str,
) -> Result<Dataset<'static>, FormatError> {
    read_npz_demonstrations(reader, source).map(|d| d.dataset)
}

/// The contents of a demonstrations `.npz`: the episodes and, when the archive has a scalar
/// `gamma` array, the discount they were collected under.
#[derive(Debug, Clone, PartialEq)]
pub struct NpzDemonstrations {
    /// The episodes.
    pub dataset: Dataset<'static>,
    /// The optional scalar `gamma` (shape `()` or `(1,)`), checked to be in `(0, 1]`.
    pub gamma: Option<f64>,
}

/// [`read_demonstrations_npz`] plus the optional scalar `gamma` (e.g.
/// `np.savez(..., gamma=0.9)`); a `gamma` that is not one number in `(0, 1]` is an error naming
/// the array.
pub fn read_npz_demonstrations<R: Read + Seek>(
    reader: R,
    source: &str,
) -> Result<NpzDemonstrations, FormatError> {
    read_npz_demonstrations_with_limit(reader, source, SizeLimit::default())
}

/// [`read_demonstrations_npz`] with an explicit memory limit.
pub fn read_demonstrations_npz_with_limit<R: Read + Seek>(
    reader: R,
    source: &str,
    limit: SizeLimit,
) -> Result<Dataset<'static>, FormatError> {
    read_npz_demonstrations_with_limit(reader, source, limit).map(|d| d.dataset)
}

/// [`read_npz_demonstrations`] with an explicit memory limit.
///
/// Two passes over the archive: first only the header of every array is read, and the declared
/// shapes are checked against each other (`obs`, `acts` and `phi` must have the same number of
/// rows; the episode arrays at most one entry per row) and their total decoded size against
/// `limit`; then each array is inflated, never past the size its header declares. A 1 MB
/// archive declaring 1 GiB of zeros is so rejected after reading a few hundred bytes.
pub fn read_npz_demonstrations_with_limit<R: Read + Seek>(
    reader: R,
    source: &str,
    limit: SizeLimit,
) -> Result<NpzDemonstrations, FormatError> {
    let whole = |kind, msg: String| FormatError {
        location: Location {
            source: source.to_string(),
            line: None,
            column: None,
        },
        kind,
        message: msg,
    };
    let mut archive = zip::ZipArchive::new(reader).map_err(|e| {
        whole(
            FormatErrorKind::Syntax,
            format!("not a valid .npz (zip) archive: {e}"),
        )
    })?;
    const NAMES: [&str; 7] = [
        "obs",
        "acts",
        "phi",
        "episode_starts",
        "indices",
        "terminal",
        "gamma",
    ];
    // Pass 1: headers only.
    let mut headers: Vec<Option<NpyHeader>> = Vec::with_capacity(NAMES.len());
    for name in NAMES {
        let mut entry = match archive.by_name(&format!("{name}.npy")) {
            Ok(e) => e,
            Err(zip::result::ZipError::FileNotFound) => {
                headers.push(None);
                continue;
            }
            Err(e) => {
                return Err(npy_err(
                    source,
                    name,
                    FormatErrorKind::Syntax,
                    e.to_string(),
                ));
            }
        };
        let io = |e: std::io::Error| npy_err(source, name, FormatErrorKind::Syntax, e.to_string());
        let mut prefix = Vec::with_capacity(12);
        (&mut entry).take(12).read_to_end(&mut prefix).map_err(io)?;
        let total = npy_preamble_len(&prefix)
            .unwrap_or(prefix.len())
            .min(MAX_HEADER_BYTES);
        let mut head = prefix;
        (&mut entry)
            .take((total - head.len().min(total)) as u64)
            .read_to_end(&mut head)
            .map_err(io)?;
        headers.push(Some(parse_npy_header(&head, source, name)?));
    }
    let missing = |name: &str| {
        whole(
            FormatErrorKind::MissingColumn,
            format!("missing array '{name}'"),
        )
    };
    for (name, h) in NAMES.iter().zip(&headers).take(3) {
        if h.is_none() {
            return Err(missing(name));
        }
    }
    // Declared shapes against each other, before anything is inflated.
    let rows = |i: usize| headers[i].as_ref().and_then(|h| h.shape.first().copied());
    let t_declared = rows(0).unwrap_or(1);
    for i in [1, 2] {
        if let Some(t) = rows(i)
            && t != t_declared
        {
            return Err(npy_err(
                source,
                NAMES[i],
                FormatErrorKind::Dataset,
                format!("has {t} rows but 'obs' has {t_declared}"),
            ));
        }
    }
    for i in 3..6 {
        if let Some(h) = &headers[i]
            && h.count > t_declared.saturating_add(1)
        {
            return Err(npy_err(
                source,
                NAMES[i],
                FormatErrorKind::Dataset,
                format!("has {} entries for a dataset of {t_declared} rows", h.count),
            ));
        }
    }
    // Decoded f64 values plus the raw bytes of the largest array, which is in memory at the
    // same time as its decoded copy.
    let values: usize = headers
        .iter()
        .flatten()
        .fold(0usize, |a, h| a.saturating_add(h.count));
    let raw = headers
        .iter()
        .flatten()
        .map(|h| h.count.saturating_mul(h.size))
        .max()
        .unwrap_or(0);
    let bytes = values.saturating_mul(8).saturating_add(raw);
    limit
        .check(|| "the arrays of this .npz".to_string(), &[bytes], 1)
        .map_err(|e| whole(FormatErrorKind::Dataset, e.to_string()))?;
    // Pass 2: inflate each array, at most as many bytes as its header declares.
    let mut arrays: Vec<Option<NpyArray>> = Vec::with_capacity(NAMES.len());
    for (name, h) in NAMES.iter().zip(&headers) {
        let Some(h) = h else {
            arrays.push(None);
            continue;
        };
        let io = |e: std::io::Error| npy_err(source, name, FormatErrorKind::Syntax, e.to_string());
        let mut entry = archive
            .by_name(&format!("{name}.npy"))
            .map_err(|e| npy_err(source, name, FormatErrorKind::Syntax, e.to_string()))?;
        let body_len = h.count * h.size;
        let mut bytes = Vec::with_capacity(h.header_end + body_len);
        (&mut entry)
            .take((h.header_end + body_len) as u64)
            .read_to_end(&mut bytes)
            .map_err(io)?;
        let body = bytes.get(h.header_end..).unwrap_or(&[]);
        arrays.push(Some(decode_npy(h, body, source, name)?));
    }
    let mut arrays = arrays.into_iter();
    let mut next = || arrays.next().flatten();
    let (obs, acts, phi) = (next().unwrap(), next().unwrap(), next().unwrap());
    let (starts, indices, terminal) = (next(), next(), next());
    let gamma = next()
        .map(|g: NpyArray| match g.data.as_slice() {
            [v] if g.shape.len() <= 1 && *v > 0.0 && *v <= 1.0 => Ok(*v),
            _ => Err(npy_err(
                source,
                "gamma",
                FormatErrorKind::Dataset,
                format!(
                    "must be one number in (0, 1] (a scalar), found shape {:?} with values {:?}",
                    g.shape,
                    &g.data[..g.data.len().min(4)]
                ),
            )),
        })
        .transpose()?;

    let arrays = DemonstrationArrays {
        obs: obs.into(),
        acts: acts.into(),
        phi: phi.into(),
        episode_starts: starts,
        indices,
        terminal,
    };
    let dataset = dataset_from_arrays(arrays, source)?;
    Ok(NpzDemonstrations { dataset, gamma })
}

/// The arrays of the `.npz` demonstration format, decoded: read from an archive by
/// [`read_npz_demonstrations`], or handed over from memory (the Python bindings' NumPy arrays).
///
/// `obs` (`total_steps × n`), `acts` (`total_steps × m`) and `phi` (`total_steps × q`) are 1-D
/// (dimension 1) or 2-D; the episodes are given by either `episode_starts` (the `N` offsets of
/// each episode's first row, starting at 0) or `indices` (the `N − 1` split points, as
/// `numpy.split` uses them); `terminal` (`N` values 0/1) is optional, all episodes truncated
/// when absent. The three value arrays may be borrowed for `'a` (the dataset then borrows them
/// too, [`Dataset::borrowed`]).
#[derive(Debug, Clone, PartialEq)]
pub struct DemonstrationArrays<'a> {
    /// States, one row per step.
    pub obs: ArrayValues<'a>,
    /// Actions, one row per step.
    pub acts: ArrayValues<'a>,
    /// Reward features, one row per step.
    pub phi: ArrayValues<'a>,
    /// Row of each episode's first step (`N` entries, the first 0).
    pub episode_starts: Option<NpyArray>,
    /// Split points between episodes (`N − 1` entries).
    pub indices: Option<NpyArray>,
    /// Whether each episode ended in a terminal state (`N` entries 0/1).
    pub terminal: Option<NpyArray>,
}

/// Assembles and validates a [`Dataset`] from the demonstration arrays, with the checks and
/// messages of the `.npz` reader (`source` names the input; each message names the array):
/// shapes, row counts, episode boundaries, terminal flags, then every [`Dataset`] invariant
/// (finite values).
pub fn dataset_from_arrays<'a>(
    arrays: DemonstrationArrays<'a>,
    source: &str,
) -> Result<Dataset<'a>, FormatError> {
    let whole = |kind, msg: String| FormatError {
        location: Location {
            source: source.to_string(),
            line: None,
            column: None,
        },
        kind,
        message: msg,
    };
    let missing = |name: &str| {
        whole(
            FormatErrorKind::MissingColumn,
            format!("missing array '{name}'"),
        )
    };
    let DemonstrationArrays {
        obs,
        acts,
        phi,
        episode_starts: starts,
        indices,
        terminal,
    } = arrays;

    let matrix = |a: &ArrayValues<'a>, name: &str| -> Result<(usize, usize), FormatError> {
        match a.shape.as_slice() {
            [t] => Ok((*t, 1)),
            [t, c] => Ok((*t, *c)),
            s => Err(npy_err(
                source,
                name,
                FormatErrorKind::Dataset,
                format!("expected a 1-D or 2-D array, found shape {s:?}"),
            )),
        }
    };
    let (t_obs, n) = matrix(&obs, "obs")?;
    let (t_acts, m) = matrix(&acts, "acts")?;
    let (t_phi, q) = matrix(&phi, "phi")?;
    if t_obs == 0 {
        return Err(whole(FormatErrorKind::Empty, "'obs' has no rows".into()));
    }
    for (t, name) in [(t_acts, "acts"), (t_phi, "phi")] {
        if t != t_obs {
            return Err(npy_err(
                source,
                name,
                FormatErrorKind::Dataset,
                format!("has {t} rows but 'obs' has {t_obs}"),
            ));
        }
    }
    let as_index = |v: f64, name: &str| -> Result<usize, FormatError> {
        if v.fract() == 0.0 && v >= 0.0 && v <= t_obs as f64 {
            Ok(v as usize)
        } else {
            Err(npy_err(
                source,
                name,
                FormatErrorKind::Order,
                format!("{v} is not a row index in 0..={t_obs}"),
            ))
        }
    };
    let mut offsets: Vec<usize> = match (starts, indices) {
        (Some(_), Some(_)) => {
            return Err(whole(
                FormatErrorKind::Dataset,
                "give either 'episode_starts' or 'indices', not both".into(),
            ));
        }
        (None, None) => return Err(missing("episode_starts' or 'indices")),
        (Some(s), None) => {
            let o = s
                .data
                .iter()
                .map(|&v| as_index(v, "episode_starts"))
                .collect::<Result<Vec<_>, _>>()?;
            if o.first() != Some(&0) {
                return Err(npy_err(
                    source,
                    "episode_starts",
                    FormatErrorKind::Order,
                    "must start with 0",
                ));
            }
            o
        }
        (None, Some(s)) => std::iter::once(Ok(0))
            .chain(s.data.iter().map(|&v| as_index(v, "indices")))
            .collect::<Result<Vec<_>, _>>()?,
    };
    offsets.push(t_obs);
    if let Some(i) = offsets.windows(2).position(|w| w[1] <= w[0]) {
        return Err(whole(
            FormatErrorKind::Order,
            format!(
                "episode {i} is empty or the episode boundaries are not increasing (rows {} and {})",
                offsets[i],
                offsets[i + 1]
            ),
        ));
    }
    let n_episodes = offsets.len() - 1;
    let terminal = match terminal {
        None => vec![false; n_episodes],
        Some(t) => {
            if t.data.len() != n_episodes {
                return Err(npy_err(
                    source,
                    "terminal",
                    FormatErrorKind::Terminal,
                    format!("has {} entries for {n_episodes} episodes", t.data.len()),
                ));
            }
            t.data
                .iter()
                .map(|&v| match v {
                    0.0 => Ok(false),
                    1.0 => Ok(true),
                    other => Err(npy_err(
                        source,
                        "terminal",
                        FormatErrorKind::Terminal,
                        format!("entries must be 0/1 or booleans, found {other}"),
                    )),
                })
                .collect::<Result<Vec<_>, _>>()?
        }
    };
    Dataset::from_cow(n, m, q, obs.data, acts.data, phi.data, offsets, terminal).map_err(|e| {
        let kind = match e {
            MdpError::NonFinite { .. } => FormatErrorKind::NonFinite,
            _ => FormatErrorKind::Dataset,
        };
        whole(kind, e.to_string())
    })
}
