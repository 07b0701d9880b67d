//! Building blocks exposed as functions: rotor-speed differences, rolling detrend, rolling
//! AC1, the EWS of a rotor-speed array, and 1-D Wasserstein distance.

use cbefore_core as core_;
use numpy::{PyArray1, PyArray2, PyArrayMethods, PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::prelude::*;

use crate::convert::{f64_1d, f64_2d, window as win};
use crate::errors::{input_error, IntoPy};
use crate::profile::extract_layout;

fn diffs(layout: &core_::MotorLayout, rpm: &PyReadonlyArray2<'_, f64>) -> PyResult<Vec<[f64; 3]>> {
    let view = rpm.as_array();
    if view.shape()[1] != layout.motor_count() {
        return Err(input_error(format!(
            "rotor speeds have {} columns; layout `{}` has {} motors",
            view.shape()[1],
            layout.name(),
            layout.motor_count()
        )));
    }
    let mut buf = vec![0.0; layout.motor_count()];
    let mut out = Vec::with_capacity(view.shape()[0]);
    for row in view.rows() {
        for (d, s) in buf.iter_mut().zip(row.iter()) {
            *d = *s;
        }
        let s = layout.signals(&buf).py()?;
        out.push([s.roll, s.pitch, s.yaw]);
    }
    Ok(out)
}

/// `(N, 3)` rotor-speed differences `u_p, u_q, u_r` (paper eq. 2, general layout form).
#[pyfunction]
fn rotor_speed_differences<'py>(
    py: Python<'py>,
    rpm: &Bound<'py, PyAny>,
    layout: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let rpm = f64_2d(rpm, "rpm")?;
    let layout = extract_layout(layout)?;
    let d = diffs(&layout, &rpm)?;
    let n = d.len();
    let flat: Vec<f64> = d.into_iter().flatten().collect();
    PyArray1::from_vec(py, flat).reshape([n, 3])
}

/// Trailing moving-average detrend: `x - rolling(window).mean()`, NaN for the first window-1.
#[pyfunction]
fn rolling_detrend<'py>(
    py: Python<'py>,
    x: &Bound<'py, PyAny>,
    window: i64,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let x = f64_1d(x, "x")?;
    let mut d = core_::MovingAverageDetrend::new(win(window, "detrend_window")?).py()?;
    let v = x.as_array();
    let out: Vec<f64> = py.detach(|| v.iter().map(|&s| d.step(s)).collect());
    Ok(PyArray1::from_vec(py, out))
}

/// Rolling lag-1 autocorrelation over `window` samples (pandas `autocorr` semantics; NaN when
/// undefined).
#[pyfunction]
fn rolling_ac1<'py>(
    py: Python<'py>,
    x: &Bound<'py, PyAny>,
    window: i64,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let x = f64_1d(x, "x")?;
    let mut a = core_::Ac1Window::new(win(window, "ac1_window")?).py()?;
    let v = x.as_array();
    let out: Vec<f64> = py.detach(|| v.iter().map(|&s| a.step(s)).collect());
    Ok(PyArray1::from_vec(py, out))
}

/// `(N, 3)` early-warning signals: AC1 of the detrended `u_p, u_q, u_r` of a rotor-speed array.
#[pyfunction]
#[pyo3(signature = (rpm, *, layout, detrend_window, ac1_window))]
fn ews<'py>(
    py: Python<'py>,
    rpm: &Bound<'py, PyAny>,
    layout: &Bound<'py, PyAny>,
    detrend_window: i64,
    ac1_window: i64,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let rpm = f64_2d(rpm, "rpm")?;
    let detrend_window = win(detrend_window, "detrend_window")?;
    let ac1_window = win(ac1_window, "ac1_window")?;
    let layout = extract_layout(layout)?;
    let d = diffs(&layout, &rpm)?;
    let mut det: Vec<core_::MovingAverageDetrend> = (0..3)
        .map(|_| core_::MovingAverageDetrend::new(detrend_window))
        .collect::<Result<_, _>>()
        .py()?;
    let mut ac: Vec<core_::Ac1Window> = (0..3)
        .map(|_| core_::Ac1Window::new(ac1_window))
        .collect::<Result<_, _>>()
        .py()?;
    let n = d.len();
    let flat: Vec<f64> = py.detach(|| {
        let mut out = Vec::with_capacity(n * 3);
        for s in &d {
            for k in 0..3 {
                out.push(ac[k].step(det[k].step(s[k])));
            }
        }
        out
    });
    PyArray1::from_vec(py, flat).reshape([n, 3])
}

/// 1-Wasserstein distance between two 1-D samples (`scipy.stats.wasserstein_distance`
/// semantics, unweighted); NaN when either is empty or holds NaN/inf.
#[pyfunction]
fn wasserstein_distance(u: &Bound<'_, PyAny>, v: &Bound<'_, PyAny>) -> PyResult<f64> {
    let u = f64_1d(u, "u")?;
    let v = f64_1d(v, "v")?;
    let a: Vec<f64> = u.as_array().to_vec();
    let b: Vec<f64> = v.as_array().to_vec();
    if u.len() == 0 || v.len() == 0 {
        return Ok(f64::NAN);
    }
    Ok(core_::wasserstein_1d(&a, &b))
}

/// Adds the functions to the module.
pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(rotor_speed_differences, m)?)?;
    m.add_function(wrap_pyfunction!(rolling_detrend, m)?)?;
    m.add_function(wrap_pyfunction!(rolling_ac1, m)?)?;
    m.add_function(wrap_pyfunction!(ews, m)?)?;
    m.add_function(wrap_pyfunction!(wasserstein_distance, m)?)?;
    Ok(())
}
