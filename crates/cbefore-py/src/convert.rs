//! Argument conversion: numpy arrays of any numeric dtype / layout and Python integers become
//! the core's types, with `cbefore.InputError` / `ConfigError` (never a bare TypeError or
//! OverflowError) when they cannot. float64 arrays are borrowed without a copy.

use numpy::{PyReadonlyArray1, PyReadonlyArray2};
use pyo3::prelude::*;

use crate::errors::{config_error, input_error};

fn asarray<'py>(obj: &Bound<'py, PyAny>, dtype: &str, what: &str) -> PyResult<Bound<'py, PyAny>> {
    let np = obj.py().import("numpy")?;
    np.call_method1("asarray", (obj, dtype))
        .map_err(|e| input_error(format!("{what}: cannot convert to a {dtype} array ({e})")))
}

fn ndim(obj: &Bound<'_, PyAny>) -> String {
    obj.getattr("ndim")
        .and_then(|n| n.extract::<usize>())
        .map_or_else(|_| "?".to_string(), |n| n.to_string())
}

/// A 2-D float64 array (zero-copy when it already is one).
pub fn f64_2d<'py>(obj: &Bound<'py, PyAny>, what: &str) -> PyResult<PyReadonlyArray2<'py, f64>> {
    if let Ok(a) = obj.extract::<PyReadonlyArray2<'py, f64>>() {
        return Ok(a);
    }
    let a = asarray(obj, "float64", what)?;
    a.extract::<PyReadonlyArray2<'py, f64>>().map_err(|_| {
        input_error(format!(
            "{what}: expected a 2-D array (N, n_motors), got {}-D",
            ndim(&a)
        ))
    })
}

/// A 1-D float64 array (zero-copy when it already is one).
pub fn f64_1d<'py>(obj: &Bound<'py, PyAny>, what: &str) -> PyResult<PyReadonlyArray1<'py, f64>> {
    if let Ok(a) = obj.extract::<PyReadonlyArray1<'py, f64>>() {
        return Ok(a);
    }
    let a = asarray(obj, "float64", what)?;
    a.extract::<PyReadonlyArray1<'py, f64>>()
        .map_err(|_| input_error(format!("{what}: expected a 1-D array, got {}-D", ndim(&a))))
}

/// An optional 1-D bool array.
pub fn bool_1d<'py>(
    obj: Option<&Bound<'py, PyAny>>,
    what: &str,
) -> PyResult<Option<PyReadonlyArray1<'py, bool>>> {
    let Some(obj) = obj else { return Ok(None) };
    if obj.is_none() {
        return Ok(None);
    }
    if let Ok(a) = obj.extract::<PyReadonlyArray1<'py, bool>>() {
        return Ok(Some(a));
    }
    let a = asarray(obj, "bool", what)?;
    a.extract::<PyReadonlyArray1<'py, bool>>()
        .map(Some)
        .map_err(|_| {
            input_error(format!(
                "{what}: expected a 1-D bool array, got {}-D",
                ndim(&a)
            ))
        })
}

/// A positive window length from a Python int.
pub fn window(v: i64, field: &str) -> PyResult<usize> {
    if v < 1 {
        return Err(config_error(format!(
            "invalid configuration: `{field}` = {v}; allowed: integer >= 1"
        )));
    }
    usize::try_from(v).map_err(|_| config_error(format!("`{field}` = {v} is too large")))
}
