//! The gradient-samples readers (`.npy`, `.npz`) on hostile input: arbitrary and mutated bytes
//! never panic, and sizes are checked against the memory limit before anything is inflated.

use std::io::{Cursor, Write};

use girl_mdp::SizeLimit;
use girl_mdp::formats::{
    read_gradients_npy, read_gradients_npy_with_limit, read_gradients_npz,
    read_gradients_npz_with_limit,
};
use proptest::prelude::*;

/// A `.npy` v1 of little-endian float64 with the given shape text and values.
fn npy(shape: &str, values: &[f64]) -> Vec<u8> {
    let mut header = format!("{{'descr': '<f8', 'fortran_order': False, 'shape': {shape}, }}");
    while (10 + header.len() + 1) % 64 != 0 {
        header.push(' ');
    }
    header.push('\n');
    let mut out = b"\x93NUMPY\x01\x00".to_vec();
    out.extend_from_slice(&(header.len() as u16).to_le_bytes());
    out.extend_from_slice(header.as_bytes());
    for v in values {
        out.extend_from_slice(&v.to_le_bytes());
    }
    out
}

/// A zip archive holding `files`, deflated when `compress`.
fn npz(files: &[(&str, Vec<u8>)], compress: bool) -> Vec<u8> {
    let mut buf = Cursor::new(Vec::new());
    {
        let mut w = zip::ZipWriter::new(&mut buf);
        let method = if compress {
            zip::CompressionMethod::Deflated
        } else {
            zip::CompressionMethod::Stored
        };
        for (name, bytes) in files {
            w.start_file(
                format!("{name}.npy"),
                zip::write::SimpleFileOptions::default().compression_method(method),
            )
            .unwrap();
            w.write_all(bytes).unwrap();
        }
        w.finish().unwrap();
    }
    buf.into_inner()
}

fn sample() -> Vec<u8> {
    npy(
        "(2, 3, 2)",
        &(0..12).map(|k| k as f64 - 5.5).collect::<Vec<_>>(),
    )
}

#[test]
fn the_memory_limit_is_checked_before_reading() {
    let file = sample();
    let values = read_gradients_npy(file.as_slice(), "g.npy").unwrap().values;
    assert_eq!(values.len(), 12);
    // The file is 224 bytes: a limit of 200 (at most 100 bytes read) refuses it, 500 reads it.
    assert_eq!(file.len(), 224);
    assert!(read_gradients_npy_with_limit(file.as_slice(), "g.npy", SizeLimit::new(500)).is_ok());
    let e =
        read_gradients_npy_with_limit(file.as_slice(), "g.npy", SizeLimit::new(200)).unwrap_err();
    assert!(e.to_string().starts_with("g.npy: "), "{e}");
    assert!(e.to_string().contains("memory limit of 200 B"), "{e}");
    // A deflated archive whose one array inflates to 64 MiB of zeros, under a 16 MiB limit:
    // refused from the entry's declared size.
    let zeros = vec![0u8; 64 << 20];
    let archive = npz(&[("gradients", zeros)], true);
    assert!(archive.len() < 1 << 20);
    let e = read_gradients_npz_with_limit(Cursor::new(archive), "g.npz", SizeLimit::new(16 << 20))
        .unwrap_err();
    assert!(e.to_string().contains("limit is 16.0 MiB"), "{e}");
    let ok = npz(&[("gradients", sample())], true);
    assert_eq!(
        read_gradients_npz(Cursor::new(ok), "g.npz").unwrap().values,
        values
    );
}

proptest! {
    #![proptest_config(ProptestConfig {
        cases: 256,
        rng_seed: proptest::test_runner::RngSeed::Fixed(21),
        ..ProptestConfig::default()
    })]
    /// Arbitrary bytes never panic either reader.
    #[test]
    fn arbitrary_bytes_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..600)) {
        let _ = read_gradients_npy(bytes.as_slice(), "fuzz.npy");
        let _ = read_gradients_npz(Cursor::new(bytes), "fuzz.npz");
    }

    /// A valid `.npy` with one byte changed never panics the reader.
    #[test]
    fn mutated_npy_never_panics(at in 0usize..224, byte in any::<u8>()) {
        let mut file = sample();
        let at = at % file.len();
        file[at] = byte;
        let _ = read_gradients_npy(file.as_slice(), "fuzz.npy");
    }

    /// A valid `.npz` (stored or deflated) with one byte changed never panics the reader.
    #[test]
    fn mutated_npz_never_panics(compress in any::<bool>(), at in 0usize..2000, byte in any::<u8>()) {
        let mut file = npz(&[("gradients", sample())], compress);
        let at = at % file.len();
        file[at] = byte;
        let _ = read_gradients_npz(Cursor::new(file), "fuzz.npz");
    }
}
