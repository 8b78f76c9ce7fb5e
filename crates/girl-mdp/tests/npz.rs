//! The NumPy `.npz` reader against archives written by numpy itself (`tests/data/make_fixtures.py`).

use std::fs::File;

use girl_mdp::formats::{FormatErrorKind, read_demonstrations_npz};

fn open(name: &str) -> Result<girl_mdp::Dataset, girl_mdp::formats::FormatError> {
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
