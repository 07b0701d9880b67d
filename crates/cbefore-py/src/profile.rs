//! Python classes for reference distributions, motor layouts and profiles.

use cbefore_core as core_;
use pyo3::prelude::*;

use crate::convert::{f64_1d, window as win};
use crate::errors::{config_error, IntoPy};

/// A reference distribution of an early-warning signal.
#[pyclass(module = "cbefore._core", frozen, from_py_object)]
#[derive(Clone)]
pub struct Reference {
    pub(crate) inner: core_::Reference,
}

#[pymethods]
impl Reference {
    /// Empirical reference from samples (compressed to `max_atoms` equal-mass atoms when given;
    /// `None` or 0 keeps every sample). Non-finite samples are an error.
    #[staticmethod]
    #[pyo3(signature = (samples, max_atoms=None))]
    fn empirical(samples: &Bound<'_, PyAny>, max_atoms: Option<usize>) -> PyResult<Self> {
        let samples = f64_1d(samples, "samples")?;
        let s: Vec<f64> = samples.as_array().to_vec();
        let max_atoms = max_atoms.filter(|&k| k > 0);
        Ok(Self {
            inner: core_::Reference::empirical(&s, max_atoms).py()?,
        })
    }

    /// Uniform on [lo, hi].
    #[staticmethod]
    fn uniform(lo: f64, hi: f64) -> PyResult<Self> {
        Ok(Self {
            inner: core_::Reference::uniform(lo, hi).py()?,
        })
    }

    /// Normal(mu, sigma).
    #[staticmethod]
    fn normal(mu: f64, sigma: f64) -> PyResult<Self> {
        Ok(Self {
            inner: core_::Reference::normal(mu, sigma).py()?,
        })
    }

    /// `empirical`, `uniform` or `normal`.
    #[getter]
    fn kind(&self) -> &'static str {
        self.inner.kind()
    }

    /// Mean of the distribution.
    #[getter]
    fn mean(&self) -> f64 {
        self.inner.mean()
    }

    /// Atoms of an empirical reference (None otherwise).
    #[getter]
    fn atoms(&self) -> Option<Vec<f64>> {
        match &self.inner {
            core_::Reference::Empirical(e) => Some(e.atoms().to_vec()),
            _ => None,
        }
    }

    /// Exact W1 between the original samples and the stored atoms (0 when not compressed).
    #[getter]
    fn compression_w1(&self) -> f64 {
        match &self.inner {
            core_::Reference::Empirical(e) => e.compression_w1(),
            _ => 0.0,
        }
    }

    /// Left-continuous quantile function at `u` in [0, 1].
    fn quantile(&self, u: f64) -> PyResult<f64> {
        if !(0.0..=1.0).contains(&u) {
            return Err(config_error(format!("u = {u} outside [0, 1]")));
        }
        Ok(self.inner.quantile(u))
    }

    /// Exact 1-Wasserstein distance between the empirical distribution of `values` and this
    /// reference. Non-finite values (NaN, +-inf) are left out, as in a detector window; NaN
    /// when none remain.
    fn distance(&self, values: &Bound<'_, PyAny>) -> PyResult<f64> {
        let values = f64_1d(values, "values")?;
        let mut v: Vec<f64> = values
            .as_array()
            .iter()
            .copied()
            .filter(|x| x.is_finite())
            .collect();
        v.sort_by(f64::total_cmp);
        Ok(self.inner.w1_to_sorted(&v))
    }

    fn __repr__(&self) -> String {
        match &self.inner {
            core_::Reference::Empirical(e) => {
                format!(
                    "Reference.empirical(<{} atoms of {} samples>)",
                    e.atoms().len(),
                    e.source_count()
                )
            }
            core_::Reference::Uniform { lo, hi } => format!("Reference.uniform({lo}, {hi})"),
            core_::Reference::Normal { mu, sigma } => format!("Reference.normal({mu}, {sigma})"),
        }
    }
}

/// A motor layout: ESC index -> position and spin.
#[pyclass(module = "cbefore._core", frozen, from_py_object)]
#[derive(Clone)]
pub struct MotorLayout {
    pub(crate) inner: core_::MotorLayout,
}

#[pymethods]
impl MotorLayout {
    /// A built-in layout by name (see `BUILTIN_LAYOUTS`).
    #[staticmethod]
    fn builtin(name: &str) -> PyResult<Self> {
        Ok(Self {
            inner: core_::MotorLayout::builtin(name).py()?,
        })
    }

    /// A generic layout: one `(x_forward, y_right, spin)` per ESC, spin `"cw"` or `"ccw"`.
    #[new]
    fn new(name: &str, motors: Vec<(f64, f64, String)>) -> PyResult<Self> {
        let motors = motors
            .into_iter()
            .map(|(x, y, s)| {
                let spin = match s.to_ascii_lowercase().as_str() {
                    "cw" => Ok(core_::Spin::Cw),
                    "ccw" => Ok(core_::Spin::Ccw),
                    _ => Err(config_error(format!("spin `{s}`: expected `cw` or `ccw`"))),
                }?;
                Ok(core_::Motor { x, y, spin })
            })
            .collect::<PyResult<Vec<_>>>()?;
        Ok(Self {
            inner: core_::MotorLayout::new(name, motors).py()?,
        })
    }

    /// Layout name.
    #[getter]
    fn name(&self) -> String {
        self.inner.name().to_string()
    }

    /// Number of motors.
    #[getter]
    fn motor_count(&self) -> usize {
        self.inner.motor_count()
    }

    /// `(x, y, spin)` per ESC.
    #[getter]
    fn motors(&self) -> Vec<(f64, f64, &'static str)> {
        self.inner
            .motors()
            .iter()
            .map(|m| {
                (
                    m.x,
                    m.y,
                    if m.spin == core_::Spin::Cw {
                        "cw"
                    } else {
                        "ccw"
                    },
                )
            })
            .collect()
    }

    fn __repr__(&self) -> String {
        format!(
            "MotorLayout('{}', {} motors)",
            self.inner.name(),
            self.inner.motor_count()
        )
    }
}

fn ref_input(obj: &Bound<'_, PyAny>, what: &str) -> PyResult<core_::ReferenceInput> {
    if let Ok(r) = obj.extract::<Reference>() {
        return Ok(core_::ReferenceInput::Distribution(r.inner));
    }
    let a = f64_1d(obj, what).map_err(|e| {
        config_error(format!(
            "`{what}` must be a Reference, samples, or a mapping of signal -> either ({e})"
        ))
    })?;
    Ok(core_::ReferenceInput::Samples(a.as_array().to_vec()))
}

/// A Reference, samples, or a per-signal mapping of either, as the core's reference set.
fn ref_set(obj: &Bound<'_, PyAny>, what: &str) -> PyResult<core_::ReferenceSet> {
    if let Ok(d) = obj.cast::<pyo3::types::PyDict>() {
        let mut entries = Vec::with_capacity(d.len());
        for (k, v) in d.iter() {
            let key: String = k
                .extract()
                .map_err(|_| config_error(format!("`{what}` keys must be signal names")))?;
            let one = ref_input(&v, &format!("{what}[{key}]"))?;
            entries.push((key, one));
        }
        return Ok(core_::ReferenceSet::PerSignal(entries));
    }
    Ok(core_::ReferenceSet::All(ref_input(obj, what)?))
}

/// Configuration + layout + references: everything a monitor needs, as a versioned JSON file.
#[pyclass(module = "cbefore._core", frozen, from_py_object)]
#[derive(Clone)]
pub struct Profile {
    pub(crate) inner: core_::Profile,
}

#[pymethods]
impl Profile {
    /// A profile from one of the paper's presets (Table 3) by the core's `ProfileBuilder`.
    ///
    /// `nominal` is required (a Reference, finite samples of E_k, or a per-signal mapping);
    /// `loc` defaults to the paper's assumed uniform [0.9, 1.0] (`ASSUMED_LOC_RANGE`). Samples
    /// are compressed to `max_atoms` equal-mass atoms (default `DEFAULT_MAX_ATOMS`; 0 keeps
    /// every sample). `rate_hz` rescales every window to another telemetry rate, keeping its
    /// duration. Keyword overrides change single fields; `signals` picks the rotor-speed
    /// differences (`u_p`, `u_q`, `u_r`) or the collective `u_t` to stack. `indicator`
    /// (`ac1`, the presets', or `ar2`) is set on every signal, with `ar2_window_s`,
    /// `ar2_lag_s` (seconds), `ar2_trend` (`constant`/`none`) and `ar2_min_rms_fraction` for
    /// `ar2`; without `loc` each signal gets its indicator's assumed LOC reference.
    /// `forecast_horizons_s` (one per detector window, the last 0) replaces the paper's
    /// `(D_d - D_w) / rate`.
    #[staticmethod]
    #[pyo3(signature = (preset, *, layout, nominal, loc=None, rate_hz=None, name=None,
        threshold=None, detector_windows=None, detrend_window=None, ac1_window=None, signals=None,
        idle_speed=None, settle_time_s=None, use_armed_flag=None, min_valid_fraction=None,
        max_atoms=None, provenance=None, indicator=None, ar2_window_s=None, ar2_lag_s=None,
        ar2_trend=None, ar2_min_rms_fraction=None, forecast_horizons_s=None))]
    #[allow(clippy::too_many_arguments)]
    fn from_preset(
        preset: &str,
        layout: &Bound<'_, PyAny>,
        nominal: &Bound<'_, PyAny>,
        loc: Option<&Bound<'_, PyAny>>,
        rate_hz: Option<f64>,
        name: Option<String>,
        threshold: Option<f64>,
        detector_windows: Option<Vec<i64>>,
        detrend_window: Option<i64>,
        ac1_window: Option<i64>,
        signals: Option<Vec<String>>,
        idle_speed: Option<f64>,
        settle_time_s: Option<f64>,
        use_armed_flag: Option<bool>,
        min_valid_fraction: Option<f64>,
        max_atoms: Option<usize>,
        provenance: Option<String>,
        indicator: Option<String>,
        ar2_window_s: Option<f64>,
        ar2_lag_s: Option<f64>,
        ar2_trend: Option<String>,
        ar2_min_rms_fraction: Option<f64>,
        forecast_horizons_s: Option<Vec<f64>>,
    ) -> PyResult<Self> {
        let overrides = core_::ConfigOverrides {
            indicator: indicator
                .map(|n| core_::IndicatorKind::from_name(&n))
                .transpose()
                .py()?,
            ar2: core_::Ar2Overrides {
                window_s: ar2_window_s,
                lag_s: ar2_lag_s,
                trend: ar2_trend
                    .map(|n| core_::Ar2Trend::from_name(&n))
                    .transpose()
                    .py()?,
                min_rms_fraction: ar2_min_rms_fraction,
            },
            forecast_horizons_s,
            rate_hz,
            threshold,
            detector_windows: detector_windows
                .map(|w| w.into_iter().map(|v| win(v, "detector_windows")).collect())
                .transpose()?,
            detrend_window: detrend_window
                .map(|v| win(v, "detrend_window"))
                .transpose()?,
            ac1_window: ac1_window.map(|v| win(v, "ac1_window")).transpose()?,
            signals: signals
                .map(|names| names.iter().map(|n| core_::Axis::from_name(n)).collect())
                .transpose()
                .py()?,
            idle_speed,
            settle_time_s,
            use_armed_flag,
            min_valid_fraction,
        };
        let mut b = core_::ProfileBuilder::new(preset, extract_layout(layout)?)
            .overrides(overrides)
            .nominal(ref_set(nominal, "nominal")?)
            .max_atoms(match max_atoms {
                None => Some(core_::DEFAULT_MAX_ATOMS),
                Some(0) => None,
                Some(k) => Some(k),
            });
        if let Some(l) = loc.filter(|l| !l.is_none()) {
            b = b.loc(ref_set(l, "loc")?);
        }
        if let Some(n) = &name {
            b = b.name(n);
        }
        if let Some(p) = &provenance {
            b = b.provenance(p);
        }
        Ok(Self {
            inner: b.build().py()?,
        })
    }

    /// Parses and validates a JSON profile document.
    #[staticmethod]
    fn from_json(text: &str) -> PyResult<Self> {
        Ok(Self {
            inner: core_::Profile::from_json(text).py()?,
        })
    }

    /// The profile as pretty JSON (bit-exact round trip).
    fn to_json(&self) -> PyResult<String> {
        self.inner.to_json().py()
    }

    /// Profile name.
    #[getter]
    fn name(&self) -> String {
        self.inner.name.clone()
    }

    /// Provenance text.
    #[getter]
    fn provenance(&self) -> String {
        self.inner.provenance.clone()
    }

    /// Sample rate, Hz.
    #[getter]
    fn sample_rate_hz(&self) -> f64 {
        self.inner.config.sample_rate_hz
    }

    /// Detector windows, samples.
    #[getter]
    fn detector_windows(&self) -> Vec<usize> {
        self.inner.config.detector_windows.clone()
    }

    /// Threshold lambda.
    #[getter]
    fn threshold(&self) -> f64 {
        self.inner.config.threshold
    }

    /// Signal labels (`u_p/ma25/ac50`, ...).
    #[getter]
    fn signals(&self) -> Vec<String> {
        self.inner
            .config
            .signals
            .iter()
            .map(|s| s.label())
            .collect()
    }

    /// `(signal, detrend_window, indicator_window)` per signal (the indicator window is the
    /// AC1 `W_AC` or the AR(2) `N`, samples; see `indicators` for the kind).
    #[getter]
    fn ews_specs(&self) -> Vec<(&'static str, usize, usize)> {
        self.inner
            .config
            .signals
            .iter()
            .map(|s| (s.signal.name(), s.detrend_window, s.indicator.window()))
            .collect()
    }

    /// The indicator of each signal as a dict: `kind` (`ac1`, `ar2_modulus` or
    /// `ar2_damping`), `window` (samples) and, for the AR(2) kinds, `lag` (samples), `trend`,
    /// `min_rms_fraction`.
    #[getter]
    fn indicators<'py>(&self, py: Python<'py>) -> PyResult<Vec<Bound<'py, pyo3::types::PyDict>>> {
        self.inner
            .config
            .signals
            .iter()
            .map(|s| {
                let d = pyo3::types::PyDict::new(py);
                d.set_item("kind", s.indicator.kind())?;
                d.set_item("window", s.indicator.window())?;
                if let Some(c) = s.indicator.ar2() {
                    d.set_item("lag", c.lag)?;
                    d.set_item("trend", c.trend.name())?;
                    d.set_item("min_rms_fraction", c.min_rms_fraction)?;
                }
                Ok(d)
            })
            .collect()
    }

    /// Forecast horizon of each detector window, s: the configured ones, or the paper's
    /// `(D_d - D_w) / rate` (the last is 0).
    #[getter]
    fn forecast_horizons_s(&self) -> Vec<f64> {
        let c = &self.inner.config;
        match &c.forecast_horizons_s {
            Some(given) => given.clone(),
            None => c
                .horizon_samples()
                .iter()
                .map(|&v| v as f64 / c.sample_rate_hz)
                .chain([0.0])
                .collect(),
        }
    }

    /// The core's overlap measure per signal: `(signal, loc_quantile, nominal_in_loc,
    /// nominal_median)`, the fraction of the nominal reference at or above the LOC
    /// reference's `LOC_OVERLAP_QUANTILE` quantile.
    fn separation(&self) -> Vec<(String, f64, f64, f64)> {
        self.inner
            .separation()
            .into_iter()
            .map(|s| (s.signal, s.loc_quantile, s.nominal_in_loc, s.nominal_median))
            .collect()
    }

    /// Raises `ReferencesOverlapError` for the first signal whose nominal reference has more
    /// than `MAX_NOMINAL_IN_LOC` of its mass in the LOC reference's range; returns
    /// `separation()` otherwise.
    fn check_separation(&self) -> PyResult<Vec<(String, f64, f64, f64)>> {
        self.inner.check_separation().py()?;
        Ok(self.separation())
    }

    /// Samples from activation until every detector reports.
    #[getter]
    fn warmup_samples(&self) -> usize {
        self.inner.config.warmup_samples()
    }

    /// Gate settings `(idle_speed, settle_time_s, use_armed_flag)`.
    #[getter]
    fn gate(&self) -> (f64, f64, bool) {
        let g = self.inner.config.gate;
        (g.idle_speed, g.settle_time_s, g.use_armed_flag)
    }

    /// The motor layout.
    #[getter]
    fn layout(&self) -> MotorLayout {
        MotorLayout {
            inner: self.inner.layout.clone(),
        }
    }

    /// `(loc, nominal)` references per signal.
    #[getter]
    fn references(&self) -> Vec<(Reference, Reference)> {
        self.inner
            .references
            .iter()
            .map(|r| {
                (
                    Reference {
                        inner: r.loc.clone(),
                    },
                    Reference {
                        inner: r.nominal.clone(),
                    },
                )
            })
            .collect()
    }

    fn __eq__(&self, other: &Self) -> bool {
        self.inner == other.inner
    }

    fn __repr__(&self) -> String {
        format!(
            "Profile('{}', {} Hz, layout={}, windows={:?}, threshold={})",
            self.inner.name,
            self.inner.config.sample_rate_hz,
            self.inner.layout.name(),
            self.inner.config.detector_windows,
            self.inner.config.threshold
        )
    }

    fn __reduce__(slf: &Bound<'_, Self>) -> PyResult<(Py<PyAny>, (String,))> {
        let py = slf.py();
        let ctor = py.get_type::<Profile>().getattr("from_json")?.unbind();
        Ok((ctor, (slf.get().inner.to_json().py()?,)))
    }
}

/// A layout given as a MotorLayout or a built-in name.
pub fn extract_layout(obj: &Bound<'_, PyAny>) -> PyResult<core_::MotorLayout> {
    if let Ok(l) = obj.extract::<MotorLayout>() {
        return Ok(l.inner);
    }
    if let Ok(name) = obj.extract::<String>() {
        return core_::MotorLayout::builtin(&name).py();
    }
    Err(config_error(
        "layout must be a MotorLayout or a built-in layout name",
    ))
}
