//! `rolling_ar2`: the core's rolling AR(2) fit (`Ar2Window`) over a whole series, GIL
//! released, numpy columns out. The definition, states and defaults live in the core.

use cbefore_core as core_;
use numpy::{PyArray1, PyUntypedArrayMethods};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::convert::{f64_1d, window as positive};
use crate::errors::{config_error, input_error, IntoPy};

/// Columns of a rolling AR(2) fit, one row per input sample (numpy arrays).
#[pyclass(module = "cbefore._core", frozen)]
pub struct Ar2Result {
    /// Coefficient of `v[t-L]` (NaN when undefined).
    #[pyo3(get)]
    a1: Py<PyAny>,
    /// Coefficient of `v[t-2L]` (NaN when undefined).
    #[pyo3(get)]
    a2: Py<PyAny>,
    /// Intercept (0 for trend "none").
    #[pyo3(get)]
    intercept: Py<PyAny>,
    /// Modulus of the complex root pair, 0 for real roots.
    #[pyo3(get)]
    modulus: Py<PyAny>,
    /// Frequency of the complex pair, cycles per sample (times the rate for Hz).
    #[pyo3(get)]
    frequency: Py<PyAny>,
    /// Standard deviation (ddof 0) of the window's values.
    #[pyo3(get)]
    rms: Py<PyAny>,
    /// Status codes (uint8), names in `AR2_STATUS_NAMES`.
    #[pyo3(get)]
    status: Py<PyAny>,
    /// The indicator E: modulus clamped to [0, 1] when oscillatory, 0 when real roots, low
    /// amplitude or flat, NaN when warming up or not finite.
    #[pyo3(get)]
    indicator: Py<PyAny>,
    /// The damping indicator `1 - zeta` of the complex pair, clamped to [0, 1] (indicator kind
    /// `ar2_damping`), with the same 0 and NaN cases as `indicator`.
    #[pyo3(get)]
    damping: Py<PyAny>,
}

const COLUMNS: [&str; 9] = [
    "a1",
    "a2",
    "intercept",
    "modulus",
    "frequency",
    "rms",
    "status",
    "indicator",
    "damping",
];

#[pymethods]
impl Ar2Result {
    /// Number of rows.
    fn __len__(&self, py: Python<'_>) -> PyResult<usize> {
        self.a1.bind(py).len()
    }

    /// All columns as a dict.
    fn to_dict<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        let cols = [
            &self.a1,
            &self.a2,
            &self.intercept,
            &self.modulus,
            &self.frequency,
            &self.rms,
            &self.status,
            &self.indicator,
            &self.damping,
        ];
        for (k, v) in COLUMNS.iter().zip(cols) {
            d.set_item(k, v.clone_ref(py))?;
        }
        Ok(d)
    }

    fn __repr__(&self, py: Python<'_>) -> PyResult<String> {
        Ok(format!("Ar2Result(rows={})", self.__len__(py)?))
    }
}

/// Rolling AR(2) fit at lags `(lag, 2 lag)` over a trailing `window` of `values` (a detrended
/// rotor-speed difference), with `levels` (the mean absolute rotor speed per sample) for the
/// amplitude floor `min_rms_fraction` (0 disables it; then `levels` may be omitted).
#[pyfunction]
#[pyo3(signature = (values, levels=None, *, window, lag, trend="constant", min_rms_fraction=0.0))]
fn rolling_ar2<'py>(
    py: Python<'py>,
    values: &Bound<'py, PyAny>,
    levels: Option<&Bound<'py, PyAny>>,
    window: i64,
    lag: i64,
    trend: &str,
    min_rms_fraction: f64,
) -> PyResult<Ar2Result> {
    let config = core_::Ar2Config {
        window: positive(window, "ar2.window")?,
        lag: positive(lag, "ar2.lag")?,
        trend: core_::Ar2Trend::from_name(trend).py()?,
        min_rms_fraction,
    };
    let mut est = core_::Ar2Window::new(config).py()?;
    let values = f64_1d(values, "values")?;
    let levels =
        match levels.filter(|l| !l.is_none()) {
            Some(l) => Some(f64_1d(l, "levels")?),
            None if min_rms_fraction > 0.0 => return Err(config_error(
                "min_rms_fraction > 0 needs `levels` (the mean absolute rotor speed per sample)",
            )),
            None => None,
        };
    if let Some(l) = &levels {
        if l.len() != values.len() {
            return Err(input_error(format!(
                "levels has {} values, values has {}",
                l.len(),
                values.len()
            )));
        }
    }
    let v = values.as_array();
    let l = levels.as_ref().map(|l| l.as_array());
    let n = v.len();
    let (mut a1, mut a2, mut c, mut r, mut f, mut rms, mut st, mut e) = (
        Vec::with_capacity(n),
        Vec::with_capacity(n),
        Vec::with_capacity(n),
        Vec::with_capacity(n),
        Vec::with_capacity(n),
        Vec::with_capacity(n),
        Vec::with_capacity(n),
        Vec::with_capacity(n),
    );
    let mut damp = Vec::with_capacity(n);
    py.detach(|| {
        for i in 0..n {
            let out = est.step(v[i], l.as_ref().map_or(f64::NAN, |l| l[i]));
            a1.push(out.a1);
            a2.push(out.a2);
            c.push(out.intercept);
            r.push(out.modulus);
            f.push(out.frequency);
            rms.push(out.rms);
            st.push(out.status.code());
            e.push(out.indicator());
            damp.push(out.damping_indicator());
        }
    });
    let col = |x: Vec<f64>| PyArray1::from_vec(py, x).into_any().unbind();
    Ok(Ar2Result {
        a1: col(a1),
        a2: col(a2),
        intercept: col(c),
        modulus: col(r),
        frequency: col(f),
        rms: col(rms),
        status: PyArray1::from_vec(py, st).into_any().unbind(),
        indicator: col(e),
        damping: col(damp),
    })
}

/// Adds `rolling_ar2`, `Ar2Result` and `AR2_STATUS_NAMES` to the module.
pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let names: Vec<&str> = core_::Ar2Status::ALL.iter().map(|s| s.name()).collect();
    m.add("AR2_STATUS_NAMES", names)?;
    m.add_class::<Ar2Result>()?;
    m.add_function(wrap_pyfunction!(rolling_ar2, m)?)?;
    Ok(())
}
