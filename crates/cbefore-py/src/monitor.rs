//! Python classes for the monitor: per-sample `step` for live use and batch `run` (GIL released,
//! zero-copy input for C-contiguous arrays, numpy outputs) for logs.

use cbefore_core as core_;
use numpy::{PyArray1, PyArrayMethods, PyReadonlyArray1, PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::prelude::*;
use pyo3::types::{PyBytes, PyDict};

use crate::convert::{bool_1d, f64_1d, f64_2d};
use crate::errors::{input_error, IntoPy};
use crate::profile::Profile;

/// One sample's result.
#[pyclass(module = "cbefore._core", frozen)]
pub struct StepResult {
    #[pyo3(get)]
    sample: u64,
    #[pyo3(get)]
    t: f64,
    state: core_::MonitorState,
    reason: core_::Reason,
    #[pyo3(get)]
    detrended: Vec<f64>,
    #[pyo3(get)]
    ews: Vec<f64>,
    prior: Vec<f64>,
    posterior: Vec<f64>,
    d: usize,
    #[pyo3(get)]
    window_probability: Vec<f64>,
    #[pyo3(get)]
    new_detection: Vec<bool>,
    #[pyo3(get)]
    active: Vec<bool>,
    #[pyo3(get)]
    dt_loc_s: Option<f64>,
    #[pyo3(get)]
    loc_now: bool,
    #[pyo3(get)]
    oscillation_amplitude: f64,
}

impl StepResult {
    fn from_output(o: &core_::StepOutput, t: f64, d: usize) -> Self {
        Self {
            sample: o.sample,
            t,
            state: o.state,
            reason: o.reason,
            detrended: o.detrended.clone(),
            ews: o.ews.clone(),
            prior: o.prior.clone(),
            posterior: o.posterior.clone(),
            d,
            window_probability: o.window_probability.clone(),
            new_detection: o.new_detection.clone(),
            active: o.active.clone(),
            dt_loc_s: o.dt_loc_s,
            loc_now: o.loc_now,
            oscillation_amplitude: o.oscillation_amplitude,
        }
    }
}

#[pymethods]
impl StepResult {
    /// State name: inactive, warming_up, nominal, forecast, loc, degraded.
    #[getter]
    fn state(&self) -> &'static str {
        self.state.name()
    }

    /// State as its integer code (see `STATE_NAMES`).
    #[getter]
    fn state_code(&self) -> u8 {
        self.state.code()
    }

    /// Why the monitor is in its state (see `REASON_NAMES`; `none` for nominal, forecast, loc).
    #[getter]
    fn reason(&self) -> &'static str {
        self.reason.name()
    }

    /// Reason as its integer code.
    #[getter]
    fn reason_code(&self) -> u8 {
        self.reason.code()
    }

    /// Priors `P(L)` as `[signal][window]` (NaN where a detector has no output).
    #[getter]
    fn prior(&self) -> Vec<Vec<f64>> {
        by_signal(&self.prior, self.d)
    }

    /// Posteriors as `[signal][window]`.
    #[getter]
    fn posterior(&self) -> Vec<Vec<f64>> {
        by_signal(&self.posterior, self.d)
    }

    /// True when a forecast or LOC-now is issued.
    #[getter]
    fn warning(&self) -> bool {
        self.dt_loc_s.is_some()
    }

    fn __repr__(&self) -> String {
        format!(
            "StepResult(sample={}, state='{}', reason='{}', dt_loc_s={:?}, window_probability={:?})",
            self.sample,
            self.state.name(),
            self.reason.name(),
            self.dt_loc_s,
            self.window_probability
        )
    }
}

/// A signal-major `k * d` vector as `[signal][window]`.
fn by_signal(v: &[f64], d: usize) -> Vec<Vec<f64>> {
    v.chunks(d.max(1)).map(|c| c.to_vec()).collect()
}

/// Columns of many samples (numpy arrays, one row per processed uniform-rate sample).
#[pyclass(module = "cbefore._core", frozen)]
pub struct RunResult {
    #[pyo3(get)]
    t: Py<PyAny>,
    #[pyo3(get)]
    sample: Py<PyAny>,
    #[pyo3(get)]
    state: Py<PyAny>,
    /// Reason codes (`REASON_NAMES`).
    #[pyo3(get)]
    reason: Py<PyAny>,
    #[pyo3(get)]
    detrended: Py<PyAny>,
    #[pyo3(get)]
    ews: Py<PyAny>,
    /// Priors `P(L)`, `(N, K, d)`.
    #[pyo3(get)]
    prior: Py<PyAny>,
    #[pyo3(get)]
    posterior: Py<PyAny>,
    #[pyo3(get)]
    window_probability: Py<PyAny>,
    #[pyo3(get)]
    new_detection: Py<PyAny>,
    #[pyo3(get)]
    active: Py<PyAny>,
    #[pyo3(get)]
    dt_loc_s: Py<PyAny>,
    #[pyo3(get)]
    loc_now: Py<PyAny>,
    /// The oscillation advisory's amplitude per row (NaN while undefined).
    #[pyo3(get)]
    oscillation_amplitude: Py<PyAny>,
    /// Input-level events `(t, kind)` as the core reports them (`INPUT_EVENTS`).
    #[pyo3(get)]
    events: Vec<(f64, String)>,
}

#[pymethods]
impl RunResult {
    /// Number of rows.
    fn __len__(&self, py: Python<'_>) -> PyResult<usize> {
        self.t.bind(py).len()
    }

    /// All columns as a dict.
    fn to_dict<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        for (k, v) in [
            ("t", &self.t),
            ("sample", &self.sample),
            ("state", &self.state),
            ("reason", &self.reason),
            ("detrended", &self.detrended),
            ("ews", &self.ews),
            ("prior", &self.prior),
            ("posterior", &self.posterior),
            ("window_probability", &self.window_probability),
            ("new_detection", &self.new_detection),
            ("active", &self.active),
            ("dt_loc_s", &self.dt_loc_s),
            ("loc_now", &self.loc_now),
            ("oscillation_amplitude", &self.oscillation_amplitude),
        ] {
            d.set_item(k, v.clone_ref(py))?;
        }
        Ok(d)
    }
}

/// Column accumulators filled without the GIL.
#[derive(Default)]
struct Columns {
    n: usize,
    k: usize,
    d: usize,
    t: Vec<f64>,
    sample: Vec<u64>,
    state: Vec<u8>,
    reason: Vec<u8>,
    detrended: Vec<f64>,
    ews: Vec<f64>,
    prior: Vec<f64>,
    posterior: Vec<f64>,
    window_probability: Vec<f64>,
    new_detection: Vec<bool>,
    active: Vec<bool>,
    dt_loc_s: Vec<f64>,
    loc_now: Vec<bool>,
    oscillation_amplitude: Vec<f64>,
    events: Vec<(f64, String)>,
}

impl Columns {
    fn with_capacity(n: usize, k: usize, d: usize) -> Self {
        Self {
            n: 0,
            k,
            d,
            t: Vec::with_capacity(n),
            sample: Vec::with_capacity(n),
            state: Vec::with_capacity(n),
            reason: Vec::with_capacity(n),
            detrended: Vec::with_capacity(n * k),
            ews: Vec::with_capacity(n * k),
            prior: Vec::with_capacity(n * k * d),
            posterior: Vec::with_capacity(n * k * d),
            window_probability: Vec::with_capacity(n * d),
            new_detection: Vec::with_capacity(n * d),
            active: Vec::with_capacity(n * d),
            dt_loc_s: Vec::with_capacity(n),
            loc_now: Vec::with_capacity(n),
            oscillation_amplitude: Vec::with_capacity(n),
            events: Vec::new(),
        }
    }

    fn push(&mut self, t: f64, o: &core_::StepOutput) {
        self.n += 1;
        self.t.push(t);
        self.sample.push(o.sample);
        self.state.push(o.state.code());
        self.reason.push(o.reason.code());
        self.detrended.extend_from_slice(&o.detrended);
        self.ews.extend_from_slice(&o.ews);
        self.prior.extend_from_slice(&o.prior);
        self.posterior.extend_from_slice(&o.posterior);
        self.window_probability
            .extend_from_slice(&o.window_probability);
        self.new_detection.extend_from_slice(&o.new_detection);
        self.active.extend_from_slice(&o.active);
        self.dt_loc_s.push(o.dt_loc_s.unwrap_or(f64::NAN));
        self.loc_now.push(o.loc_now);
        self.oscillation_amplitude.push(o.oscillation_amplitude);
    }

    fn into_result(self, py: Python<'_>) -> PyResult<RunResult> {
        let (n, k, d) = (self.n, self.k, self.d);
        let a1 = |v: Vec<f64>| PyArray1::from_vec(py, v).into_any().unbind();
        Ok(RunResult {
            t: a1(self.t),
            sample: PyArray1::from_vec(py, self.sample).into_any().unbind(),
            state: PyArray1::from_vec(py, self.state).into_any().unbind(),
            reason: PyArray1::from_vec(py, self.reason).into_any().unbind(),
            detrended: PyArray1::from_vec(py, self.detrended)
                .reshape([n, k])?
                .into_any()
                .unbind(),
            ews: PyArray1::from_vec(py, self.ews)
                .reshape([n, k])?
                .into_any()
                .unbind(),
            prior: PyArray1::from_vec(py, self.prior)
                .reshape([n, k, d])?
                .into_any()
                .unbind(),
            posterior: PyArray1::from_vec(py, self.posterior)
                .reshape([n, k, d])?
                .into_any()
                .unbind(),
            window_probability: PyArray1::from_vec(py, self.window_probability)
                .reshape([n, d])?
                .into_any()
                .unbind(),
            new_detection: PyArray1::from_vec(py, self.new_detection)
                .reshape([n, d])?
                .into_any()
                .unbind(),
            active: PyArray1::from_vec(py, self.active)
                .reshape([n, d])?
                .into_any()
                .unbind(),
            dt_loc_s: a1(self.dt_loc_s),
            loc_now: PyArray1::from_vec(py, self.loc_now).into_any().unbind(),
            oscillation_amplitude: a1(self.oscillation_amplitude),
            events: self.events,
        })
    }
}

fn check_armed(armed: &Option<PyReadonlyArray1<'_, bool>>, n: usize) -> PyResult<()> {
    if let Some(a) = armed {
        if a.len() != n {
            return Err(input_error(format!(
                "armed has {} values for {n} samples",
                a.len()
            )));
        }
    }
    Ok(())
}

fn check_rpm(rpm: &PyReadonlyArray2<'_, f64>, motors: usize, layout: &str) -> PyResult<()> {
    let shape = rpm.shape();
    if shape[1] != motors {
        return Err(input_error(format!(
            "rotor speeds have {} columns; layout `{layout}` has {motors} motors",
            shape[1]
        )));
    }
    Ok(())
}

/// The C-BeFore monitor: one uniform-rate rotor-speed sample per `step`.
#[pyclass(module = "cbefore._core")]
pub struct Monitor {
    inner: core_::Monitor,
    profile: core_::Profile,
}

#[pymethods]
impl Monitor {
    /// A monitor for `profile`.
    #[new]
    fn new(profile: &Profile) -> PyResult<Self> {
        Ok(Self {
            inner: profile.inner.monitor().py()?,
            profile: profile.inner.clone(),
        })
    }

    /// `Monitor(Profile.from_preset(preset, **kwargs))`.
    #[staticmethod]
    #[pyo3(signature = (preset, **kwargs))]
    fn from_preset(
        py: Python<'_>,
        preset: &str,
        kwargs: Option<&Bound<'_, PyDict>>,
    ) -> PyResult<Self> {
        let p = py
            .get_type::<Profile>()
            .call_method("from_preset", (preset,), kwargs)?;
        let p: PyRef<'_, Profile> = p.extract()?;
        Self::new(&p)
    }

    /// The profile.
    #[getter]
    fn profile(&self) -> Profile {
        Profile {
            inner: self.profile.clone(),
        }
    }

    /// Sample rate, Hz.
    #[getter]
    fn sample_rate_hz(&self) -> f64 {
        self.inner.config().sample_rate_hz
    }

    /// Samples processed since construction or `reset`.
    #[getter]
    fn samples_seen(&self) -> u64 {
        self.inner.samples_seen()
    }

    /// Sets the tilt `max(|roll|, |pitch|)`, deg (NaN: unknown) for the samples that follow;
    /// the oscillation advisory needs it.
    fn set_tilt(&mut self, tilt_deg: f64) {
        self.inner.set_tilt(tilt_deg);
    }

    /// The tilt last set, deg (NaN: unknown).
    #[getter]
    fn tilt(&self) -> f64 {
        self.inner.tilt()
    }

    /// Feeds one sample (ESC order of the layout) with the armed flag if known.
    #[pyo3(signature = (rpm, armed=None))]
    fn step(&mut self, rpm: Vec<f64>, armed: Option<bool>) -> PyResult<StepResult> {
        let d = self.inner.window_count();
        let rate = self.inner.config().sample_rate_hz;
        let out = self.inner.step(&rpm, armed).py()?;
        Ok(StepResult::from_output(out, out.sample as f64 / rate, d))
    }

    /// Feeds every row of an `(N, n_motors)` array; returns numpy columns. Bit-identical to
    /// calling `step` row by row. Releases the GIL; C-contiguous float64 input is not copied.
    #[pyo3(signature = (rpm, armed=None))]
    fn run(
        &mut self,
        py: Python<'_>,
        rpm: &Bound<'_, PyAny>,
        armed: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<RunResult> {
        let rpm = f64_2d(rpm, "rpm")?;
        let armed = bool_1d(armed, "armed")?;
        let motors = self.inner.layout().motor_count();
        check_rpm(&rpm, motors, self.inner.layout().name())?;
        let n = rpm.shape()[0];
        check_armed(&armed, n)?;
        let view = rpm.as_array();
        let armed_view = armed.as_ref().map(|a| a.as_array());
        let inner = &mut self.inner;
        let (k, d) = (inner.signal_count(), inner.window_count());
        let rate = inner.config().sample_rate_hz;
        let cols = py.detach(|| -> Result<Columns, core_::Error> {
            let mut cols = Columns::with_capacity(n, k, d);
            let mut row_buf = vec![0.0; motors];
            for (i, row) in view.rows().into_iter().enumerate() {
                let a = armed_view.as_ref().map(|a| a[i]);
                let out = match row.as_slice() {
                    Some(s) => inner.step(s, a)?,
                    None => {
                        for (dst, src) in row_buf.iter_mut().zip(row.iter()) {
                            *dst = *src;
                        }
                        inner.step(&row_buf, a)?
                    }
                };
                cols.push(out.sample as f64 / rate, out);
            }
            Ok(cols)
        });
        cols.py()?.into_result(py)
    }

    /// Restarts all windows and the activity gate (keeps the sample counter).
    fn restart(&mut self) {
        self.inner.restart();
    }

    /// Back to the state right after construction.
    fn reset(&mut self) {
        self.inner.reset();
    }

    /// The complete state as bytes (bit-exact).
    fn state_bytes<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyBytes>> {
        let b = self.inner.to_state_bytes().py()?;
        Ok(PyBytes::new(py, &b))
    }

    /// Restores the mutable state written by `state_bytes()` of a monitor of the same profile.
    fn restore_state(&mut self, state: &[u8]) -> PyResult<()> {
        self.inner.restore_state(state).py()
    }

    /// Restores a monitor from `profile_json` and `state_bytes()`.
    #[staticmethod]
    fn from_state(profile_json: &str, state: &[u8]) -> PyResult<Self> {
        let profile = core_::Profile::from_json(profile_json).py()?;
        let mut inner = profile.monitor().py()?;
        inner.restore_state(state).py()?;
        Ok(Self { inner, profile })
    }

    fn __copy__(&self) -> Self {
        Self {
            inner: self.inner.clone(),
            profile: self.profile.clone(),
        }
    }

    fn __deepcopy__(&self, _memo: &Bound<'_, PyAny>) -> Self {
        self.__copy__()
    }

    fn __reduce__(slf: &Bound<'_, Self>) -> PyResult<Reduce> {
        let py = slf.py();
        let me = slf.borrow();
        let ctor = py.get_type::<Monitor>().getattr("from_state")?.unbind();
        let json = me.profile.to_json().py()?;
        let state = PyBytes::new(py, &me.inner.to_state_bytes().py()?)
            .into_any()
            .unbind();
        Ok((ctor, (json, state)))
    }

    fn __repr__(&self) -> String {
        format!(
            "Monitor(profile='{}', state='{}')",
            self.profile.name,
            self.inner.output().state.name()
        )
    }
}

/// `(callable, args)` for pickle.
type Reduce = (Py<PyAny>, (String, Py<PyAny>));

/// Cleaning + resampler + monitor for timestamped telemetry (the one path of the daemon,
/// replay, calibration and evaluation). Rows with a non-finite or negative rotor speed are
/// dropped and counted (`stats`); the input's health and events come from the core.
///
/// Too-slow input is refused, never upsampled: the 1 s rate below `min_rate_fraction` or the
/// 0.1 s rate below `drop_rate_fraction` of the profile's rate trips `too_slow` at once; it
/// clears after both stayed at or above `resume_rate_fraction` / `drop_rate_fraction` for
/// `resume_hold_s` (docs/algorithm.md section 8).
#[pyclass(module = "cbefore._core")]
pub struct StreamMonitor {
    inner: core_::StreamMonitor,
    profile: core_::Profile,
}

#[pymethods]
impl StreamMonitor {
    /// Stream monitor for `profile`; resampling `method` is `linear` or `zoh`. The other
    /// settings default to the core's (`RESAMPLER_DEFAULTS`; docs/algorithm.md section 8).
    #[new]
    #[pyo3(signature = (
        profile, *, method="linear", max_gap_s=None, min_rate_fraction=None, rate_window_s=None,
        drop_window_s=None, drop_rate_fraction=None, resume_rate_fraction=None,
        resume_hold_s=None,
    ))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        profile: &Profile,
        method: &str,
        max_gap_s: Option<f64>,
        min_rate_fraction: Option<f64>,
        rate_window_s: Option<f64>,
        drop_window_s: Option<f64>,
        drop_rate_fraction: Option<f64>,
        resume_rate_fraction: Option<f64>,
        resume_hold_s: Option<f64>,
    ) -> PyResult<Self> {
        let d = core_::ResamplerConfig::new(profile.inner.config.sample_rate_hz);
        let cfg = core_::ResamplerConfig {
            method: crate::constants::resample_method(method)?,
            max_gap_s: max_gap_s.unwrap_or(d.max_gap_s),
            min_rate_fraction: min_rate_fraction.unwrap_or(d.min_rate_fraction),
            rate_window_s: rate_window_s.unwrap_or(d.rate_window_s),
            drop_window_s: drop_window_s.unwrap_or(d.drop_window_s),
            drop_rate_fraction: drop_rate_fraction.unwrap_or(d.drop_rate_fraction),
            resume_rate_fraction: resume_rate_fraction.unwrap_or(d.resume_rate_fraction),
            resume_hold_s: resume_hold_s.unwrap_or(d.resume_hold_s),
            ..d
        };
        let monitor = profile.inner.monitor().py()?;
        Ok(Self {
            inner: core_::StreamMonitor::new(monitor, cfg).py()?,
            profile: profile.inner.clone(),
        })
    }

    /// The profile.
    #[getter]
    fn profile(&self) -> Profile {
        Profile {
            inner: self.profile.clone(),
        }
    }

    /// Input health: no_data, ok, gap, too_slow, invalid_input.
    #[getter]
    fn health(&self) -> &'static str {
        self.inner.health().name()
    }

    /// `(state, reason)` to show now: `degraded` with the input's reason (gap, too_slow,
    /// invalid_input) while the input is unusable, else the monitor's last state and reason.
    #[getter]
    fn status(&self) -> (&'static str, &'static str) {
        let s = self.inner.status();
        (s.state.name(), s.reason.name())
    }

    /// The input events (`INPUT_EVENTS`) of the last `push` or `tick`.
    #[getter]
    fn events(&self) -> Vec<&'static str> {
        self.inner.events().iter().map(|e| e.name()).collect()
    }

    /// The offline decision about everything pushed so far (docs/algorithm.md section 8).
    fn verdict(&self) -> LogVerdict {
        LogVerdict::from(self.inner.verdict())
    }

    /// Measured input rate over the trailing window, Hz (None until known).
    #[getter]
    fn measured_rate_hz(&self) -> Option<f64> {
        self.inner.resampler().measured_rate_hz()
    }

    /// Input rate over the short drop window, Hz (None until known).
    #[getter]
    fn recent_rate_hz(&self) -> Option<f64> {
        self.inner.resampler().recent_rate_hz()
    }

    /// The lower of the two known rate estimates, Hz: what explains a too_slow state.
    #[getter]
    fn limiting_rate_hz(&self) -> Option<f64> {
        self.inner.resampler().limiting_rate_hz()
    }

    /// Rate the profile needs over the 1 s window, Hz.
    #[getter]
    fn required_rate_hz(&self) -> f64 {
        self.inner.required_rate_hz()
    }

    /// Counters: accepted, duplicates, out_of_order, gaps, too_slow, emitted (resampler),
    /// non_finite_rows, negative_rows (dropped by cleaning).
    #[getter]
    fn stats<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let s = self.inner.stats();
        let r = s.resampler;
        let d = PyDict::new(py);
        for (k, v) in [
            ("accepted", r.accepted),
            ("duplicates", r.duplicates),
            ("out_of_order", r.out_of_order),
            ("gaps", r.gaps),
            ("too_slow", r.too_slow),
            ("emitted", r.emitted),
            ("non_finite_rows", s.non_finite_rows),
            ("negative_rows", s.negative_rows),
        ] {
            d.set_item(k, v)?;
        }
        Ok(d)
    }

    /// Sets the tilt `max(|roll|, |pitch|)`, deg (NaN: unknown) for the rows pushed next; the
    /// oscillation advisory needs it.
    fn set_tilt(&mut self, tilt_deg: f64) {
        self.inner.set_tilt(tilt_deg);
    }

    /// The tilt last set, deg (NaN: unknown).
    #[getter]
    fn tilt(&self) -> f64 {
        self.inner.monitor().tilt()
    }

    /// Feeds one telemetry sample at `t_s` (seconds, any origin); returns the results of the
    /// uniform-rate samples it completed (often 0 or 1) and the push outcome.
    #[pyo3(signature = (t_s, rpm, armed=None))]
    fn push(
        &mut self,
        t_s: f64,
        rpm: Vec<f64>,
        armed: Option<bool>,
    ) -> PyResult<(Vec<StepResult>, &'static str)> {
        let d = self.inner.monitor().window_count();
        let mut out = Vec::new();
        let o = self
            .inner
            .push(t_s, &rpm, armed, |tg, s| {
                out.push(StepResult::from_output(s, tg, d))
            })
            .py()?;
        Ok((out, crate::constants::outcome_name(o)))
    }

    /// Tells the stream the time is `now_s` without a sample; True when a gap (or an
    /// invalid-input spell: rows arrive, none usable) starts and the windows restart.
    fn tick(&mut self, now_s: f64) -> PyResult<bool> {
        if !now_s.is_finite() {
            return Err(input_error(format!("now_s = {now_s} is not finite")));
        }
        Ok(self.inner.tick(now_s))
    }

    /// Feeds arrays `t (N,)`, `rpm (N, n_motors)`, optionally `armed (N,)` and `tilt_deg (N,)`
    /// (each row's tilt, NaN unknown, set before the row as `set_tilt` does); returns columns
    /// of the processed samples and the input events. Releases the GIL.
    #[pyo3(signature = (t_s, rpm, armed=None, tilt_deg=None))]
    fn push_many(
        &mut self,
        py: Python<'_>,
        t_s: &Bound<'_, PyAny>,
        rpm: &Bound<'_, PyAny>,
        armed: Option<&Bound<'_, PyAny>>,
        tilt_deg: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<RunResult> {
        let tilt = match tilt_deg {
            Some(o) if !o.is_none() => Some(f64_1d(o, "tilt_deg")?),
            _ => None,
        };
        let t_s = f64_1d(t_s, "t_s")?;
        let rpm = f64_2d(rpm, "rpm")?;
        let armed = bool_1d(armed, "armed")?;
        let motors = self.inner.monitor().layout().motor_count();
        check_rpm(&rpm, motors, self.inner.monitor().layout().name())?;
        let n = rpm.shape()[0];
        if t_s.len() != n {
            return Err(input_error(format!(
                "t_s has {} values for {n} rows",
                t_s.len()
            )));
        }
        check_armed(&armed, n)?;
        if let Some(a) = &tilt {
            if a.len() != n {
                return Err(input_error(format!(
                    "tilt_deg has {} values for {n} rows",
                    a.len()
                )));
            }
        }
        let tilt_view = tilt.as_ref().map(|a| a.as_array());
        let tv = t_s.as_array();
        let view = rpm.as_array();
        let armed_view = armed.as_ref().map(|a| a.as_array());
        let inner = &mut self.inner;
        let (k, d) = (
            inner.monitor().signal_count(),
            inner.monitor().window_count(),
        );
        let cols = py.detach(|| -> Result<Columns, core_::Error> {
            let mut cols = Columns::with_capacity((n as f64 * 1.1) as usize + 16, k, d);
            let mut row_buf = vec![0.0; motors];
            for (i, row) in view.rows().into_iter().enumerate() {
                let a = armed_view.as_ref().map(|a| a[i]);
                // Borrow C-contiguous rows; copy only strided ones.
                let speeds: &[f64] = match row.as_slice() {
                    Some(s) => s,
                    None => {
                        for (dst, src) in row_buf.iter_mut().zip(row.iter()) {
                            *dst = *src;
                        }
                        &row_buf
                    }
                };
                let t = tv[i];
                if let Some(tilt) = &tilt_view {
                    inner.set_tilt(tilt[i]);
                }
                inner.push(t, speeds, a, |tg, s| cols.push(tg, s))?;
                for e in inner.events() {
                    cols.events.push((t, e.name().to_string()));
                }
            }
            Ok(cols)
        });
        cols.py()?.into_result(py)
    }

    /// Back to the state right after construction (counters kept).
    fn reset(&mut self) {
        self.inner.reset();
    }
}

/// The offline decision about a whole log (`StreamMonitor.verdict()`).
#[pyclass(module = "cbefore._core", frozen)]
pub struct LogVerdict {
    /// `usable`, `too_slow` or `no_valid_rows`.
    #[pyo3(get)]
    kind: &'static str,
    /// Mean input rate over the too-slow samples, Hz (`too_slow` only).
    #[pyo3(get)]
    rate_hz: Option<f64>,
    /// The rate the profile needs, Hz (`too_slow` only).
    #[pyo3(get)]
    required_hz: Option<f64>,
}

impl From<core_::LogVerdict> for LogVerdict {
    fn from(v: core_::LogVerdict) -> Self {
        let (kind, rate_hz, required_hz) = match v {
            core_::LogVerdict::Usable => ("usable", None, None),
            core_::LogVerdict::TooSlow {
                rate_hz,
                required_hz,
            } => ("too_slow", Some(rate_hz), Some(required_hz)),
            core_::LogVerdict::NoValidRows => ("no_valid_rows", None, None),
        };
        Self {
            kind,
            rate_hz,
            required_hz,
        }
    }
}

#[pymethods]
impl LogVerdict {
    fn __repr__(&self) -> String {
        format!(
            "LogVerdict('{}', rate_hz={:?}, required_hz={:?})",
            self.kind, self.rate_hz, self.required_hz
        )
    }
}
