//! Per-episode policy-gradient samples from NumPy `.npy` / `.npz` files (`docs/formats.md`,
//! "Gradient samples"): an `N × d × q` array (episodes × policy parameters × reward features,
//! sigma-girl's `estimated_gradients.npy` layout), float64 or float32, C or Fortran order.
//!
//! Header parsing, dtype conversion and the size checks (declared shape against the bytes
//! present, before anything is allocated from the declared size) are [`parse_npy`]'s.

use std::io::{Read, Seek};

use super::{FormatError, FormatErrorKind, Location, parse_npy};
use crate::SizeLimit;

/// Per-episode gradient contributions as read: `values[(i·d + p)·q + r]` is entry `(p, r)` of
/// episode `i`'s contribution (C order), every value finite, `n, d, q ≥ 1`.
#[derive(Debug, Clone, PartialEq)]
pub struct GradientArray {
    /// Episodes `N`.
    pub n: usize,
    /// Policy parameters `d`.
    pub d: usize,
    /// Reward features `q`.
    pub q: usize,
    /// `N·d·q` values in C order `[i][p][r]`.
    pub values: Vec<f64>,
}

/// Name of the array [`read_gradients_npz`] looks for when the archive holds several.
pub const GRADIENTS_ARRAY: &str = "gradients";

fn whole(source: &str, kind: FormatErrorKind, message: String) -> FormatError {
    FormatError {
        location: Location {
            source: source.to_string(),
            line: None,
            column: None,
        },
        kind,
        message,
    }
}

/// Validates a decoded array (shape and C-order values, e.g. from memory) as `N × d × q`
/// gradient samples, with the checks and messages of [`read_gradients_npy`]: a shape that is
/// not 3-D or has a zero dimension, a NaN or infinite value (naming episode, parameter and
/// feature). `values.len()` must be the product of `shape`.
pub fn gradients_from_array(
    shape: &[usize],
    values: Vec<f64>,
    source: &str,
) -> Result<GradientArray, FormatError> {
    let [n, d, q] = *shape else {
        return Err(whole(
            source,
            FormatErrorKind::Dataset,
            format!(
                "gradient samples must be a 3-D array N × d × q (episodes × policy parameters \
                 × reward features), found shape {shape:?}"
            ),
        ));
    };
    if n == 0 || d == 0 || q == 0 {
        return Err(whole(
            source,
            FormatErrorKind::Empty,
            format!("gradient samples of shape ({n}, {d}, {q}) are empty"),
        ));
    }
    if let Some(k) = values.iter().position(|v| !v.is_finite()) {
        return Err(whole(
            source,
            FormatErrorKind::NonFinite,
            format!(
                "non-finite gradient sample {} at episode {}, parameter {}, feature {}",
                values[k],
                k / (d * q),
                (k / q) % d,
                k % q
            ),
        ));
    }
    Ok(GradientArray { n, d, q, values })
}

/// A pickled object (protocol ≥ 2 starts with byte 0x80) instead of a `.npy` array: say so
/// rather than "bad magic" (sigma-girl's own files are pickles under a `.npy` name).
fn pickle_hint(bytes: &[u8], source: &str) -> Option<FormatError> {
    (bytes.first() == Some(&0x80)).then(|| {
        whole(
            source,
            FormatErrorKind::Syntax,
            "this is a Python pickle, not a .npy array (never unpickled, for safety): re-save it \
             with numpy.save(path, numpy.load(path, allow_pickle=True))"
                .into(),
        )
    })
}

/// Reads `N × d × q` gradient samples from a `.npy` stream (format versions 1–3).
///
/// Errors ([`FormatError`] naming `source`): not a `.npy` (or a pickle), an unsupported dtype,
/// a truncated body, a shape that is not 3-D or has a zero dimension, a NaN or infinite value
/// (naming episode, parameter and feature).
///
/// The input is read within the default [`SizeLimit`] ([`read_gradients_npy_with_limit`]).
pub fn read_gradients_npy<R: Read>(reader: R, source: &str) -> Result<GradientArray, FormatError> {
    read_gradients_npy_with_limit(reader, source, SizeLimit::default())
}

/// [`read_gradients_npy`] within `limit`: the file's bytes and the values decoded from them (as
/// many bytes again for float64) must fit, so at most `limit / 2` bytes are read; a longer
/// input is an error, not an allocation failure.
pub fn read_gradients_npy_with_limit<R: Read>(
    reader: R,
    source: &str,
    limit: SizeLimit,
) -> Result<GradientArray, FormatError> {
    let cap = limit.max_bytes / 2;
    let mut bytes = Vec::new();
    reader
        .take(cap.saturating_add(1))
        .read_to_end(&mut bytes)
        .map_err(|e| {
            whole(
                source,
                FormatErrorKind::Syntax,
                format!("could not be read: {e}"),
            )
        })?;
    if bytes.len() as u64 > cap {
        return Err(whole(
            source,
            FormatErrorKind::Dataset,
            format!(
                "the file is larger than {} and its values would exceed the memory limit of {} \
                 (raise it with --max-memory)",
                crate::format_bytes(cap),
                crate::format_bytes(limit.max_bytes)
            ),
        ));
    }
    if let Some(e) = pickle_hint(&bytes, source) {
        return Err(e);
    }
    let array = parse_npy(&bytes, source, "gradients")?;
    gradients_from_array(&array.shape, array.data, source)
}

/// Reads `N × d × q` gradient samples from a `.npz` archive: the array `gradients`, or the
/// archive's only array whatever its name. The entry is read up to its declared uncompressed
/// size plus one byte, so a corrupt size cannot make it allocate without bound.
///
/// Errors: not a zip archive, several arrays and none named `gradients`, and those of
/// [`read_gradients_npy`].
///
/// The entry's declared size is checked against the default [`SizeLimit`] before it is read
/// ([`read_gradients_npz_with_limit`]).
pub fn read_gradients_npz<R: Read + Seek>(
    reader: R,
    source: &str,
) -> Result<GradientArray, FormatError> {
    read_gradients_npz_with_limit(reader, source, SizeLimit::default())
}

/// [`read_gradients_npz`] within `limit`: twice the entry's declared uncompressed size (its
/// bytes and their decoded copy) must fit before anything is inflated.
pub fn read_gradients_npz_with_limit<R: Read + Seek>(
    reader: R,
    source: &str,
    limit: SizeLimit,
) -> Result<GradientArray, FormatError> {
    let mut archive = zip::ZipArchive::new(reader).map_err(|e| {
        whole(
            source,
            FormatErrorKind::Syntax,
            format!("not a valid .npz (zip) archive: {e}"),
        )
    })?;
    let names: Vec<String> = archive
        .file_names()
        .filter_map(|n| n.ok())
        .filter(|n| n.ends_with(".npy"))
        .map(|n| n.to_string())
        .collect();
    let wanted = format!("{GRADIENTS_ARRAY}.npy");
    let name = if names.contains(&wanted) {
        wanted
    } else if names.len() == 1 {
        names[0].clone()
    } else {
        return Err(whole(
            source,
            FormatErrorKind::MissingColumn,
            format!(
                "expected an array named '{GRADIENTS_ARRAY}' or a single array, found {names:?}"
            ),
        ));
    };
    let array_name = name.trim_end_matches(".npy").to_string();
    let inner = format!("{source} (array '{array_name}')");
    let entry = archive
        .by_name(&name)
        .map_err(|e| whole(&inner, FormatErrorKind::Syntax, e.to_string()))?;
    // The raw bytes and their decoded copy (as large for float64), as for `.npy`.
    limit
        .check(
            || format!("array '{array_name}' ({} bytes inflated)", entry.size()),
            &[usize::try_from(entry.size()).unwrap_or(usize::MAX), 2],
            1,
        )
        .map_err(|e| whole(&inner, FormatErrorKind::Dataset, e.to_string()))?;
    let declared = entry.size().saturating_add(1);
    let mut bytes = Vec::new();
    entry
        .take(declared)
        .read_to_end(&mut bytes)
        .map_err(|e| whole(&inner, FormatErrorKind::Syntax, e.to_string()))?;
    if let Some(e) = pickle_hint(&bytes, &inner) {
        return Err(e);
    }
    let array = parse_npy(&bytes, source, &array_name)?;
    gradients_from_array(&array.shape, array.data, &inner)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::{Cursor, Write};

    /// A `.npy` v1 file written by hand (the format's own description: magic, version, header
    /// length, a Python dict literal padded to 64 bytes, then the raw values).
    fn npy(descr: &str, fortran: bool, shape: &[usize], body: &[u8]) -> Vec<u8> {
        let shape_text = match shape {
            [a] => format!("({a},)"),
            _ => format!(
                "({})",
                shape
                    .iter()
                    .map(|s| s.to_string())
                    .collect::<Vec<_>>()
                    .join(", ")
            ),
        };
        let mut header = format!(
            "{{'descr': '{descr}', 'fortran_order': {}, 'shape': {shape_text}, }}",
            if fortran { "True" } else { "False" }
        );
        while (10 + header.len() + 1) % 64 != 0 {
            header.push(' ');
        }
        header.push('\n');
        let mut out = b"\x93NUMPY\x01\x00".to_vec();
        out.extend_from_slice(&(header.len() as u16).to_le_bytes());
        out.extend_from_slice(header.as_bytes());
        out.extend_from_slice(body);
        out
    }

    fn f64_bytes(v: &[f64]) -> Vec<u8> {
        v.iter().flat_map(|x| x.to_le_bytes()).collect()
    }

    #[test]
    fn c_and_fortran_order_and_float32_agree() {
        let (n, d, q) = (2, 3, 2);
        let c: Vec<f64> = (0..n * d * q).map(|k| k as f64 * 0.5 - 1.0).collect();
        let a = read_gradients_npy(
            Cursor::new(npy("<f8", false, &[n, d, q], &f64_bytes(&c))),
            "c",
        )
        .unwrap();
        assert_eq!((a.n, a.d, a.q), (n, d, q));
        assert_eq!(a.values, c);
        // The same array in Fortran order: value (i, p, r) at i + n·(p + d·r).
        let mut f = vec![0.0; n * d * q];
        for i in 0..n {
            for p in 0..d {
                for r in 0..q {
                    f[i + n * (p + d * r)] = c[(i * d + p) * q + r];
                }
            }
        }
        let b = read_gradients_npy(
            Cursor::new(npy("<f8", true, &[n, d, q], &f64_bytes(&f))),
            "f",
        )
        .unwrap();
        assert_eq!(b.values, c);
        let f32_body: Vec<u8> = c.iter().flat_map(|x| (*x as f32).to_le_bytes()).collect();
        let s =
            read_gradients_npy(Cursor::new(npy("<f4", false, &[n, d, q], &f32_body)), "s").unwrap();
        assert_eq!(s.values, c); // exactly representable halves
        let be: Vec<u8> = c.iter().flat_map(|x| x.to_be_bytes()).collect();
        let big = read_gradients_npy(Cursor::new(npy(">f8", false, &[n, d, q], &be)), "b").unwrap();
        assert_eq!(big.values, c);
    }

    #[test]
    fn bad_inputs_are_typed_errors() {
        let two_d = npy("<f8", false, &[2, 2], &f64_bytes(&[1.0; 4]));
        let e = read_gradients_npy(Cursor::new(two_d), "x.npy").unwrap_err();
        assert_eq!(e.kind, FormatErrorKind::Dataset);
        assert!(e.to_string().contains("3-D"));
        let empty = npy("<f8", false, &[0, 2, 2], &[]);
        assert_eq!(
            read_gradients_npy(Cursor::new(empty), "x")
                .unwrap_err()
                .kind,
            FormatErrorKind::Empty
        );
        let mut v = vec![0.0; 8];
        v[(2 + 1) * 2 + 1] = f64::NAN; // episode 1, parameter 1, feature 1 (d = q = 2)
        let e = read_gradients_npy(
            Cursor::new(npy("<f8", false, &[2, 2, 2], &f64_bytes(&v))),
            "x",
        )
        .unwrap_err();
        assert_eq!(e.kind, FormatErrorKind::NonFinite);
        assert!(
            e.message.contains("episode 1, parameter 1, feature 1"),
            "{e}"
        );
        // Declared shape larger than the body: refused before allocating from the shape.
        let huge = npy("<f8", false, &[1 << 40, 1 << 10, 4], &f64_bytes(&[1.0; 4]));
        assert_eq!(
            read_gradients_npy(Cursor::new(huge), "x").unwrap_err().kind,
            FormatErrorKind::Syntax
        );
        let pickle = vec![0x80, 0x02, b'c', b'n'];
        let e = read_gradients_npy(Cursor::new(pickle), "p.npy").unwrap_err();
        assert!(e.message.contains("pickle"), "{e}");
        assert!(read_gradients_npy(Cursor::new(b"not numpy".to_vec()), "x").is_err());
    }

    #[test]
    fn npz_by_name_or_single_array() {
        let c: Vec<f64> = (0..12).map(|k| k as f64).collect();
        let body = npy("<f8", false, &[2, 3, 2], &f64_bytes(&c));
        let zip = |names: &[&str]| {
            let mut buf = Cursor::new(Vec::new());
            {
                let mut w = zip::ZipWriter::new(&mut buf);
                for name in names {
                    w.start_file(
                        format!("{name}.npy"),
                        zip::write::SimpleFileOptions::default()
                            .compression_method(zip::CompressionMethod::Stored),
                    )
                    .unwrap();
                    w.write_all(&body).unwrap();
                }
                w.finish().unwrap();
            }
            buf.set_position(0);
            buf
        };
        assert_eq!(
            read_gradients_npz(zip(&["arr_0"]), "a.npz").unwrap().values,
            c
        );
        assert_eq!(
            read_gradients_npz(zip(&["other", "gradients"]), "a.npz")
                .unwrap()
                .values,
            c
        );
        let e = read_gradients_npz(zip(&["x", "y"]), "a.npz").unwrap_err();
        assert_eq!(e.kind, FormatErrorKind::MissingColumn);
    }
}
