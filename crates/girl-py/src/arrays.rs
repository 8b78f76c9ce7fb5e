//! NumPy arrays in and out.
//!
//! In: an argument is a NumPy array of any real dtype (floating, integer, boolean) and any
//! memory order, or anything `numpy.asarray` turns into one (lists, tuples). A C-contiguous
//! native-endian float64 array is read in place: the dataset borrows its buffer (no copy;
//! `girl_mdp::Dataset::borrowed`), held read-only while the interpreter is detached; every other
//! array is converted once, element by element in C order, into an `f64` buffer the dataset owns. Complex, object and string arrays are a `TypeError`.
//! Shapes are not checked here: [`girl_mdp::formats::dataset_from_arrays`] does that, with the
//! messages of the `.npz` reader.
//!
//! Out: faer matrices and slices become new float64 arrays (row-major).

use faer::Mat;
use girl_mdp::formats::{ArrayValues, NpyArray};
use numpy::{
    PyArray1, PyArrayDescrMethods, PyArrayDyn, PyArrayMethods, PyReadonlyArrayDyn,
    PyUntypedArrayMethods,
};
use pyo3::exceptions::PyTypeError;
use pyo3::prelude::*;
use pyo3::types::PyString;

/// An array argument ready to be moved into a dataset.
pub(crate) enum ArrayArg<'py> {
    /// C-contiguous native float64: read in place.
    InPlace(PyReadonlyArrayDyn<'py, f64>),
    /// Converted to `f64` in C order.
    Converted(NpyArray),
}

/// What detached code receives: `Send`, borrowing the NumPy buffer of an in-place argument.
pub(crate) enum Payload<'a> {
    /// Shape and the borrowed C-order values.
    Borrowed(Vec<usize>, &'a [f64]),
    /// Already converted.
    Owned(NpyArray),
}

impl<'py> ArrayArg<'py> {
    /// The payload for detached code (takes a converted array out of `self`).
    pub(crate) fn payload(&mut self) -> Payload<'_> {
        match self {
            // C-contiguity was checked when the argument was taken, so `as_slice` succeeds.
            ArrayArg::InPlace(a) => {
                Payload::Borrowed(a.shape().to_vec(), a.as_slice().unwrap_or(&[]))
            }
            ArrayArg::Converted(a) => Payload::Owned(std::mem::replace(
                a,
                NpyArray {
                    shape: Vec::new(),
                    data: Vec::new(),
                },
            )),
        }
    }
}

impl<'a> Payload<'a> {
    /// The values for a dataset: a borrowed buffer stays borrowed (no copy).
    pub(crate) fn into_values(self) -> ArrayValues<'a> {
        match self {
            Payload::Borrowed(shape, data) => ArrayValues::borrowed(shape, data),
            Payload::Owned(a) => a.into(),
        }
    }

    /// The owned array: one copy of a borrowed buffer, none for a converted one.
    pub(crate) fn into_npy(self) -> NpyArray {
        match self {
            Payload::Borrowed(shape, data) => NpyArray {
                shape,
                data: data.to_vec(),
            },
            Payload::Owned(a) => a,
        }
    }
}

/// Converts a typed NumPy array to `f64` in C (logical) order.
fn convert_typed<'py, T, F>(obj: &Bound<'py, PyAny>, to_f64: F) -> Option<PyResult<NpyArray>>
where
    T: numpy::Element + Copy,
    F: Fn(T) -> f64,
{
    let array = obj.cast::<PyArrayDyn<T>>().ok()?;
    Some(
        array
            .try_readonly()
            .map_err(PyErr::from)
            .map(|ro| NpyArray {
                shape: ro.shape().to_vec(),
                data: ro.as_array().iter().map(|&x| to_f64(x)).collect(),
            }),
    )
}

/// Takes the argument `name` (e.g. `"obs"`) as a real numeric array (see the module docs).
pub(crate) fn array_arg<'py>(obj: &Bound<'py, PyAny>, name: &str) -> PyResult<ArrayArg<'py>> {
    if let Ok(a) = obj.cast::<PyArrayDyn<f64>>()
        && a.is_c_contiguous()
    {
        return Ok(ArrayArg::InPlace(a.try_readonly()?));
    }
    if let Some(r) = convert_typed::<f64, _>(obj, |x| x)
        .or_else(|| convert_typed::<f32, _>(obj, f64::from))
        .or_else(|| convert_typed::<i64, _>(obj, |x| x as f64))
        .or_else(|| convert_typed::<i32, _>(obj, f64::from))
        .or_else(|| convert_typed::<i16, _>(obj, f64::from))
        .or_else(|| convert_typed::<i8, _>(obj, f64::from))
        .or_else(|| convert_typed::<u64, _>(obj, |x| x as f64))
        .or_else(|| convert_typed::<u32, _>(obj, f64::from))
        .or_else(|| convert_typed::<u16, _>(obj, f64::from))
        .or_else(|| convert_typed::<u8, _>(obj, f64::from))
        .or_else(|| convert_typed::<bool, _>(obj, f64::from))
    {
        return r.map(ArrayArg::Converted);
    }
    // Not an array of a native real dtype: lists, tuples, float16, long double, big-endian.
    if obj.is_instance_of::<PyString>() {
        return Err(PyTypeError::new_err(format!(
            "{name} must be an array of numbers, got str"
        )));
    }
    let py = obj.py();
    let numpy = py.import("numpy")?;
    let array = numpy.getattr("asarray")?.call1((obj,)).map_err(|e| {
        PyTypeError::new_err(format!(
            "{name} must be an array of numbers: {}",
            e.value(py)
        ))
    })?;
    let array = array
        .cast_into::<numpy::PyUntypedArray>()
        .map_err(|_| PyTypeError::new_err(format!("{name} must be an array of numbers")))?;
    let dtype = array.dtype();
    if !matches!(dtype.kind(), b'f' | b'i' | b'u' | b'b') {
        return Err(PyTypeError::new_err(format!(
            "{name} must be an array of real numbers, got {} of dtype {}",
            obj.get_type().name()?,
            dtype.str()?
        )));
    }
    let converted = array.call_method1("astype", ("float64",))?;
    convert_typed::<f64, _>(&converted, |x| x)
        .unwrap_or_else(|| Err(PyTypeError::new_err(format!("{name}: not convertible"))))
        .map(ArrayArg::Converted)
}

/// An optional array argument (`None` means absent).
pub(crate) fn optional_array_arg<'py>(
    obj: Option<&Bound<'py, PyAny>>,
    name: &str,
) -> PyResult<Option<ArrayArg<'py>>> {
    match obj {
        Some(o) if !o.is_none() => array_arg(o, name).map(Some),
        _ => Ok(None),
    }
}

/// A new `rows × cols` float64 array from a faer matrix.
pub(crate) fn matrix<'py>(py: Python<'py>, m: &Mat<f64>) -> PyResult<Bound<'py, PyAny>> {
    let (r, c) = (m.nrows(), m.ncols());
    let data: Vec<f64> = (0..r)
        .flat_map(|i| (0..c).map(move |j| m[(i, j)]))
        .collect();
    Ok(PyArray1::from_vec(py, data).reshape([r, c])?.into_any())
}

/// A new 1-D float64 array.
pub(crate) fn vector<'py>(py: Python<'py>, v: &[f64]) -> Bound<'py, PyAny> {
    PyArray1::from_slice(py, v).into_any()
}

/// A new `rows × cols` float64 array from row-major values.
pub(crate) fn row_major<'py>(
    py: Python<'py>,
    values: &[f64],
    rows: usize,
    cols: usize,
) -> PyResult<Bound<'py, PyAny>> {
    Ok(PyArray1::from_slice(py, values)
        .reshape([rows, cols])?
        .into_any())
}
