//! The core's contracts as module constants of `cbefore._core` (state and reason names and
//! codes, input events, defaults and limits), so that Python reads them instead of copying them.

use std::collections::HashMap;

use cbefore_core as core_;
use pyo3::prelude::*;

use crate::errors::config_error;

/// `linear` or `zoh` / `zero_order_hold`.
pub fn resample_method(name: &str) -> PyResult<core_::ResampleMethod> {
    match name {
        "linear" => Ok(core_::ResampleMethod::Linear),
        "zoh" | "zero_order_hold" => Ok(core_::ResampleMethod::ZeroOrderHold),
        _ => Err(config_error(format!(
            "method `{name}`: expected `linear` or `zoh`"
        ))),
    }
}

/// The Python name of a push outcome.
pub fn outcome_name(o: core_::PushOutcome) -> &'static str {
    match o {
        core_::PushOutcome::Accepted => "accepted",
        core_::PushOutcome::Duplicate => "duplicate",
        core_::PushOutcome::OutOfOrder => "out_of_order",
        core_::PushOutcome::Gap => "gap",
        core_::PushOutcome::TooSlow => "too_slow",
        core_::PushOutcome::Invalid => "invalid",
    }
}

/// Adds the constants to the module.
pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    m.add("PRESETS", core_::PRESETS.to_vec())?;
    m.add("BUILTIN_LAYOUTS", core_::BUILTIN_LAYOUTS.to_vec())?;
    m.add("PROFILE_VERSION", core_::PROFILE_VERSION)?;
    let states: Vec<&str> = core_::STATES.iter().map(|s| s.name()).collect();
    let state_codes: HashMap<&str, u8> =
        core_::STATES.iter().map(|s| (s.name(), s.code())).collect();
    let reasons: Vec<&str> = core_::REASONS.iter().map(|r| r.name()).collect();
    let reason_codes: HashMap<&str, u8> = core_::REASONS
        .iter()
        .map(|r| (r.name(), r.code()))
        .collect();
    let reason_text: HashMap<&str, &str> = core_::REASONS
        .iter()
        .map(|r| (r.name(), r.description()))
        .collect();
    m.add("STATE_NAMES", pyo3::types::PyTuple::new(py, states)?)?;
    m.add("STATE_CODES", state_codes)?;
    m.add("REASON_NAMES", pyo3::types::PyTuple::new(py, reasons)?)?;
    m.add("REASON_CODES", reason_codes)?;
    m.add("REASON_DESCRIPTIONS", reason_text)?;
    let events = [
        core_::InputEvent::Gap,
        core_::InputEvent::TooSlow,
        core_::InputEvent::RateOk,
        core_::InputEvent::InvalidInput,
        core_::InputEvent::InputOk,
    ];
    let events: Vec<&str> = events.iter().map(|e| e.name()).collect();
    m.add("INPUT_EVENTS", pyo3::types::PyTuple::new(py, events)?)?;
    m.add("ASSUMED_LOC_RANGE", core_::ASSUMED_LOC_RANGE)?;
    m.add(
        "SIGNAL_NAMES",
        pyo3::types::PyTuple::new(py, core_::Axis::NAMES)?,
    )?;
    m.add(
        "INDICATOR_KINDS",
        pyo3::types::PyTuple::new(py, core_::INDICATOR_KINDS)?,
    )?;
    m.add("DEFAULT_AR2_WINDOW_S", core_::DEFAULT_AR2_WINDOW_S)?;
    m.add("DEFAULT_AR2_LAG_S", core_::DEFAULT_AR2_LAG_S)?;
    m.add("AR2_LOC_DAMPING_RATIO", core_::AR2_LOC_DAMPING_RATIO)?;
    m.add("AR2_LOC_MODE_HZ", core_::AR2_LOC_MODE_HZ)?;
    m.add("MAX_NOMINAL_IN_LOC", core_::MAX_NOMINAL_IN_LOC)?;
    m.add("LOC_OVERLAP_QUANTILE", core_::LOC_OVERLAP_QUANTILE)?;
    m.add("DEFAULT_MAX_ATOMS", core_::DEFAULT_MAX_ATOMS)?;
    m.add(
        "DEFAULT_MIN_VALID_FRACTION",
        core_::DEFAULT_MIN_VALID_FRACTION,
    )?;
    m.add("MAX_PROFILE_BYTES", core_::MAX_PROFILE_BYTES)?;
    m.add("MAX_WINDOW", core_::MAX_WINDOW)?;
    m.add("MAX_DETECTOR_SAMPLES", core_::MAX_DETECTOR_SAMPLES)?;
    m.add("MAX_SIGNALS", core_::MAX_SIGNALS)?;
    m.add("MAX_DETECTOR_WINDOWS", core_::MAX_DETECTOR_WINDOWS)?;
    m.add("MAX_TOO_SLOW_FRACTION", core_::MAX_TOO_SLOW_FRACTION)?;
    let d = core_::ResamplerConfig::new(500.0);
    let resampler: HashMap<&str, f64> = [
        ("max_gap_s", d.max_gap_s),
        ("min_rate_fraction", d.min_rate_fraction),
        ("rate_window_s", d.rate_window_s),
        ("drop_window_s", d.drop_window_s),
        ("drop_rate_fraction", d.drop_rate_fraction),
        ("resume_rate_fraction", d.resume_rate_fraction),
        ("resume_hold_s", d.resume_hold_s),
    ]
    .into_iter()
    .collect();
    m.add("RESAMPLER_DEFAULTS", resampler)?;
    Ok(())
}
