//! Demonstrations between NumPy and [`Dataset`]: the arrays of `girl.fit` and `girl.jacobian`,
//! `girl.read_demos`.

use std::fs::File;
use std::io::BufReader;
use std::path::Path;

use girl_mdp::Dataset;
use girl_mdp::formats::{
    DemonstrationArrays, dataset_from_arrays, read_demonstrations_csv, read_demonstrations_npz,
};
use numpy::PyArray1;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::arrays::{ArrayArg, Payload, array_arg, optional_array_arg, row_major};
use crate::errors::{os_error, value_error};

/// The name in-memory demonstrations go by in error messages (where the `girl` command names
/// the file).
pub(crate) const SOURCE: &str = "demonstrations";

/// The array arguments of one call, taken (and converted when needed) with the interpreter
/// attached; [`DemoArgs::payload`] hands them to detached code.
pub(crate) struct DemoArgs<'py> {
    obs: ArrayArg<'py>,
    acts: ArrayArg<'py>,
    phi: ArrayArg<'py>,
    episode_starts: ArrayArg<'py>,
    terminal: Option<ArrayArg<'py>>,
}

/// [`DemoArgs`] for detached code.
pub(crate) struct DemoPayload<'a> {
    obs: Payload<'a>,
    acts: Payload<'a>,
    phi: Payload<'a>,
    episode_starts: Payload<'a>,
    terminal: Option<Payload<'a>>,
}

impl<'py> DemoArgs<'py> {
    /// Takes the five arguments (see `crate::arrays` for what each may be).
    pub(crate) fn new(
        obs: &Bound<'py, PyAny>,
        acts: &Bound<'py, PyAny>,
        phi: &Bound<'py, PyAny>,
        episode_starts: &Bound<'py, PyAny>,
        terminal: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<Self> {
        Ok(Self {
            obs: array_arg(obs, "obs")?,
            acts: array_arg(acts, "acts")?,
            phi: array_arg(phi, "phi")?,
            episode_starts: array_arg(episode_starts, "episode_starts")?,
            terminal: optional_array_arg(terminal, "terminal")?,
        })
    }

    /// The `Send` payload (borrows the in-place buffers).
    pub(crate) fn payload(&mut self) -> DemoPayload<'_> {
        DemoPayload {
            obs: self.obs.payload(),
            acts: self.acts.payload(),
            phi: self.phi.payload(),
            episode_starts: self.episode_starts.payload(),
            terminal: self.terminal.as_mut().map(ArrayArg::payload),
        }
    }
}

impl<'a> DemoPayload<'a> {
    /// The validated dataset, with the checks and messages of the `.npz` reader; it borrows
    /// the in-place buffers.
    pub(crate) fn into_dataset(self) -> PyResult<Dataset<'a>> {
        self.into_dataset_named(SOURCE)
    }

    /// [`DemoPayload::into_dataset`] with the demonstrations called `source` in messages.
    pub(crate) fn into_dataset_named(self, source: &str) -> PyResult<Dataset<'a>> {
        let arrays = DemonstrationArrays {
            obs: self.obs.into_values(),
            acts: self.acts.into_values(),
            phi: self.phi.into_values(),
            episode_starts: Some(self.episode_starts.into_npy()),
            indices: None,
            terminal: self.terminal.map(Payload::into_npy),
        };
        dataset_from_arrays(arrays, source).map_err(value_error)
    }
}

/// Reads a demonstrations file as the `girl` command does: `.npz` by extension, CSV otherwise;
/// errors carry the path.
pub(crate) fn load(path: &Path) -> PyResult<Dataset<'static>> {
    let name = path.display().to_string();
    let file = File::open(path).map_err(|e| os_error(&e, format!("{name}: {e}")))?;
    let is_npz = path
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("npz"));
    let result = if is_npz {
        read_demonstrations_npz(BufReader::new(file), &name)
    } else {
        read_demonstrations_csv(file, &name)
    };
    result.map_err(value_error)
}

/// The dataset as the dict of arrays `girl.fit` takes: `obs` (T × n), `acts` (T × m), `phi`
/// (T × q), `episode_starts` (N, int64), `terminal` (N, bool).
pub(crate) fn to_dict<'py>(py: Python<'py>, data: &Dataset) -> PyResult<Bound<'py, PyDict>> {
    let t = data.total_steps();
    let dict = PyDict::new(py);
    dict.set_item("obs", row_major(py, data.states(), t, data.state_dim())?)?;
    dict.set_item("acts", row_major(py, data.actions(), t, data.action_dim())?)?;
    dict.set_item(
        "phi",
        row_major(py, data.features(), t, data.feature_dim())?,
    )?;
    let starts: Vec<i64> = data.offsets()[..data.n_episodes()]
        .iter()
        .map(|&o| o as i64)
        .collect();
    dict.set_item("episode_starts", PyArray1::from_vec(py, starts))?;
    dict.set_item("terminal", PyArray1::from_slice(py, data.terminal()))?;
    Ok(dict)
}
