//! How Rust errors become Python exceptions, and the guard that keeps a panic from reaching the
//! interpreter.
//!
//! Bad values raise `ValueError` with the message the `girl` command prints for the same input
//! (the library error's `Display`); wrong types raise `TypeError`; files that cannot be opened
//! raise the `OSError` subclass of their kind (`FileNotFoundError`, `PermissionError`, ...).
//! A panic — a bug — becomes a `RuntimeError` that says so, never PyO3's `PanicException`.

use std::panic::{AssertUnwindSafe, catch_unwind};

use pyo3::exceptions::{PyOSError, PyRuntimeError, PyValueError};
use pyo3::prelude::*;

/// `ValueError(message)`.
pub(crate) fn value_error(message: impl std::fmt::Display) -> PyErr {
    PyValueError::new_err(message.to_string())
}

/// The `OSError` subclass Python raises for `kind` (`FileNotFoundError` for a missing file,
/// ...), with `message` as its text.
pub(crate) fn os_error(error: &std::io::Error, message: String) -> PyErr {
    use pyo3::exceptions::{PyFileNotFoundError, PyIsADirectoryError, PyPermissionError};
    match error.kind() {
        std::io::ErrorKind::NotFound => PyFileNotFoundError::new_err(message),
        std::io::ErrorKind::PermissionDenied => PyPermissionError::new_err(message),
        std::io::ErrorKind::IsADirectory => PyIsADirectoryError::new_err(message),
        _ => PyOSError::new_err(message),
    }
}

/// Runs `work` with the interpreter detached (`Python::detach`: other Python threads run, and
/// several fits proceed in parallel), turning a panic inside into a `RuntimeError` that names it
/// as a bug.
pub(crate) fn detached<T, F>(py: Python<'_>, work: F) -> PyResult<T>
where
    T: Send,
    F: FnOnce() -> PyResult<T> + Send,
{
    py.detach(|| catch_unwind(AssertUnwindSafe(work)))
        .unwrap_or_else(|payload| {
            let what = payload
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| payload.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "unknown panic".into());
            Err(PyRuntimeError::new_err(format!(
                "internal error in girl (a bug, please report it): {what}"
            )))
        })
}
