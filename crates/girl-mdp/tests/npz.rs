//! The NumPy `.npz` reader against archives written by numpy itself (`tests/data/make_fixtures.py`).

use std::fs::File;

use girl_mdp::formats::{FormatErrorKind, read_demonstrations_npz};

fn open(name: &str) -> Result<girl_mdp::Dataset<'static>, girl_mdp::formats::FormatError> {
    let path = format!("{}/tests/data/{name}", env!("CARGO_MANIFEST_DIR"));
    read_demonstrations_npz(File::open(&path).unwrap(), name)
}

#[test]
fn numpy_written_archives_read_identically() {
    let a = open("demos_starts.npz").unwrap();
    let b = open("demos_indices_compressed.npz").unwrap();
    // Fortran order, int32 indices, int64 terminal flags and deflate decode to the same data;
    // the float32 actions are the float64 ones rounded to f32.
    assert_eq!(a.states(), b.states());
    assert_eq!(a.features(), b.features());
    assert_eq!(a.offsets(), b.offsets());
    assert_eq!(a.terminal(), b.terminal());
    let widened: Vec<f64> = a.actions().iter().map(|&x| f64::from(x as f32)).collect();
    assert_eq!(b.actions(), widened.as_slice());
    assert_eq!(a.n_episodes(), 3);
    assert_eq!(a.offsets(), &[0, 2, 5, 6]);
    assert_eq!(a.terminal(), &[false, false, true]);
    assert_eq!(a.episode(1).state(1), &[1e-3, 3.0]);
    assert_eq!(a.episode(2).features(0), &[-11.0, -12.0]);
    assert_eq!(a.episode(0).action(0), &[0.1]);
}

#[test]
fn bad_archives_are_typed_errors() {
    let e = open("demos_nan.npz").unwrap_err();
    assert_eq!(e.kind, FormatErrorKind::NonFinite);
    assert!(e.to_string().contains("episode 1, step 1"), "{e}");
    let e = open("demos_missing_phi.npz").unwrap_err();
    assert_eq!(e.kind, FormatErrorKind::MissingColumn);
    assert!(e.to_string().contains("'phi'"), "{e}");
    let e = open("demos_bad_starts.npz").unwrap_err();
    assert_eq!(e.kind, FormatErrorKind::Order);
    let e =
        read_demonstrations_npz(std::io::Cursor::new(b"not a zip".to_vec()), "x.npz").unwrap_err();
    assert_eq!(e.kind, FormatErrorKind::Syntax);
}

/// One `.npy` file (format 1.0, little-endian float64, C order) with the given shape.
fn npy(shape: &str, values: &[f64]) -> Vec<u8> {
    let mut header = format!("{{'descr': '<f8', 'fortran_order': False, 'shape': {shape}, }}");
    while (10 + header.len() + 1) % 64 != 0 {
        header.push(' ');
    }
    header.push('\n');
    let mut bytes = b"\x93NUMPY\x01\x00".to_vec();
    bytes.extend_from_slice(&(header.len() as u16).to_le_bytes());
    bytes.extend_from_slice(header.as_bytes());
    for v in values {
        bytes.extend_from_slice(&v.to_le_bytes());
    }
    bytes
}

/// An uncompressed `.npz` (what `np.savez` writes) of the named arrays.
fn npz(arrays: &[(&str, Vec<u8>)]) -> std::io::Cursor<Vec<u8>> {
    use std::io::Write;
    let mut w = zip::ZipWriter::new(std::io::Cursor::new(Vec::new()));
    let options =
        zip::write::SimpleFileOptions::default().compression_method(zip::CompressionMethod::Stored);
    for (name, bytes) in arrays {
        w.start_file(format!("{name}.npy"), options).unwrap();
        w.write_all(bytes).unwrap();
    }
    let mut cursor = w.finish().unwrap();
    cursor.set_position(0);
    cursor
}

#[test]
fn a_scalar_gamma_is_returned_and_checked() {
    use girl_mdp::formats::read_npz_demonstrations;
    let episode = |gamma: Option<Vec<u8>>| {
        let mut arrays = vec![
            ("obs", npy("(3,)", &[1.0, 0.5, -1.0])),
            ("acts", npy("(3,)", &[0.1, 0.2, 0.3])),
            ("phi", npy("(3, 2)", &[-1.0, -2.0, -3.0, -4.0, -5.0, -6.0])),
            ("episode_starts", npy("(2,)", &[0.0, 2.0])),
        ];
        if let Some(g) = gamma {
            arrays.push(("gamma", g));
        }
        read_npz_demonstrations(npz(&arrays), "g.npz")
    };
    let d = episode(None).unwrap();
    assert_eq!(d.gamma, None);
    assert_eq!(d.dataset.n_episodes(), 2);
    assert_eq!(episode(Some(npy("()", &[0.95]))).unwrap().gamma, Some(0.95));
    assert_eq!(episode(Some(npy("(1,)", &[1.0]))).unwrap().gamma, Some(1.0));
    for (shape, values) in [
        ("()", vec![0.0]),
        ("()", vec![1.5]),
        ("(2,)", vec![0.9, 0.9]),
    ] {
        let e = episode(Some(npy(shape, &values))).unwrap_err();
        assert_eq!(e.kind, FormatErrorKind::Dataset);
        assert!(e.to_string().contains("gamma"), "{e}");
        assert!(e.to_string().contains("(0, 1]"), "{e}");
    }
    // The dataset-only reader ignores a valid gamma.
    let arrays = [
        ("obs", npy("(2,)", &[1.0, 0.5])),
        ("acts", npy("(2,)", &[0.1, 0.2])),
        ("phi", npy("(2,)", &[-1.0, -2.0])),
        ("indices", npy("(0,)", &[])),
        ("gamma", npy("()", &[0.9])),
    ];
    assert_eq!(
        read_demonstrations_npz(npz(&arrays), "g.npz")
            .unwrap()
            .n_episodes(),
        1
    );
}
/// A `.npy` whose header declares `shape` of float64 but whose body holds only `body_len` zero
/// bytes.
fn npy_declared(shape: &str, body_len: usize) -> Vec<u8> {
    let mut dict = format!("{{'descr': '<f8', 'fortran_order': False, 'shape': {shape}, }}");
    while (10 + dict.len() + 1) % 64 != 0 {
        dict.push(' ');
    }
    dict.push('\n');
    let mut out = b"\x93NUMPY\x01\x00".to_vec();
    out.extend_from_slice(&(dict.len() as u16).to_le_bytes());
    out.extend_from_slice(dict.as_bytes());
    out.resize(out.len() + body_len, 0);
    out
}

#[test]
fn declared_shapes_are_checked_against_each_other_and_the_limit_before_inflating() {
    use girl_mdp::SizeLimit;
    use girl_mdp::formats::read_demonstrations_npz_with_limit;
    // 'obs' declares 2^27 rows (1 GiB of float64) while 'acts' and 'phi' declare 4: refused on
    // the headers alone, naming the disagreeing array.
    let huge = "(134217728,)";
    let file = npz(&[
        ("obs", npy_declared(huge, 1 << 20)),
        ("acts", npy_declared("(4,)", 32)),
        ("phi", npy_declared("(4,)", 32)),
        ("episode_starts", npy_declared("(1,)", 8)),
    ]);
    let e = read_demonstrations_npz(file, "big.npz").unwrap_err();
    assert_eq!(e.kind, FormatErrorKind::Dataset);
    assert!(e.to_string().contains("'acts'"), "{e}");
    assert!(
        e.to_string().contains("has 4 rows but 'obs' has 134217728"),
        "{e}"
    );
    // Consistent declarations of 3 GiB: refused by the memory limit, not after allocating.
    let file = npz(&[
        ("obs", npy_declared(huge, 64)),
        ("acts", npy_declared(huge, 64)),
        ("phi", npy_declared(huge, 64)),
        ("episode_starts", npy_declared("(1,)", 8)),
    ]);
    let e =
        read_demonstrations_npz_with_limit(file, "big.npz", SizeLimit::new(100 << 20)).unwrap_err();
    assert!(e.to_string().contains("limit is 100.0 MiB"), "{e}");
    // An episode array longer than the data.
    let file = npz(&[
        ("obs", npy_declared("(4,)", 32)),
        ("acts", npy_declared("(4,)", 32)),
        ("phi", npy_declared("(4,)", 32)),
        ("episode_starts", npy_declared(huge, 8)),
    ]);
    let e = read_demonstrations_npz(file, "x.npz").unwrap_err();
    assert!(e.to_string().contains("'episode_starts'"), "{e}");
    // A body shorter than its header declares is a truncation, not a crash.
    let file = npz(&[
        ("obs", npy_declared("(4,)", 8)),
        ("acts", npy_declared("(4,)", 32)),
        ("phi", npy_declared("(4,)", 32)),
        ("episode_starts", npy_declared("(1,)", 8)),
    ]);
    let e = read_demonstrations_npz(file, "x.npz").unwrap_err();
    assert!(e.to_string().contains("truncated"), "{e}");
    // The same arrays with full bodies read.
    let file = npz(&[
        ("obs", npy_declared("(4,)", 32)),
        ("acts", npy_declared("(4,)", 32)),
        ("phi", npy_declared("(4,)", 32)),
        ("episode_starts", npy_declared("(1,)", 8)),
    ]);
    assert_eq!(
        read_demonstrations_npz(file, "x.npz")
            .unwrap()
            .total_steps(),
        4
    );
}

proptest::proptest! {
    #![proptest_config(proptest::prelude::ProptestConfig {
        cases: 256,
        rng_seed: proptest::test_runner::RngSeed::Fixed(13),
        ..proptest::prelude::ProptestConfig::default()
    })]
    /// Arbitrary bytes, and valid archives with one byte changed, never panic the reader.
    #[test]
    fn arbitrary_bytes_never_panic(bytes in proptest::collection::vec(proptest::prelude::any::<u8>(), 0..600)) {
        let _ = read_demonstrations_npz(std::io::Cursor::new(bytes), "fuzz.npz");
    }

    #[test]
    fn mutated_archives_never_panic(at in 0usize..2000, byte in proptest::prelude::any::<u8>()) {
        let mut file = npz(&[
            ("obs", npy_declared("(4,)", 32)),
            ("acts", npy_declared("(4,)", 32)),
            ("phi", npy_declared("(4,)", 32)),
            ("episode_starts", npy_declared("(1,)", 8)),
        ])
        .into_inner();
        let at = at % file.len();
        file[at] = byte;
        let _ = read_demonstrations_npz(std::io::Cursor::new(file), "fuzz.npz");
    }
}
