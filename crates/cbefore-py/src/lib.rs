//! `cbefore._core`: Python bindings of `cbefore-core`. Bindings only: every computation lives
//! in the core; this crate converts types, maps errors (`errors.rs`) and releases the GIL in
//! batch calls.
#![forbid(unsafe_code)]

mod ar2;
mod constants;
mod convert;
mod errors;
mod functions;
mod mavlink;
mod monitor;
mod profile;

use pyo3::prelude::*;

/// The native module.
#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    constants::register(m)?;
    m.add_class::<profile::Reference>()?;
    m.add_class::<profile::MotorLayout>()?;
    m.add_class::<profile::Profile>()?;
    m.add_class::<monitor::StepResult>()?;
    m.add_class::<monitor::RunResult>()?;
    m.add_class::<monitor::Monitor>()?;
    m.add_class::<monitor::StreamMonitor>()?;
    m.add_class::<monitor::LogVerdict>()?;
    functions::register(m)?;
    ar2::register(m)?;
    mavlink::register(m)?;
    Ok(())
}
