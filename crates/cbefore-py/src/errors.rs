//! The one place where core errors become Python exceptions (classes of `cbefore.errors`).

use cbefore_core::Error;
use pyo3::PyErr;

pyo3::import_exception!(cbefore.errors, ConfigError);
pyo3::import_exception!(cbefore.errors, InputError);
pyo3::import_exception!(cbefore.errors, ProfileError);
pyo3::import_exception!(cbefore.errors, StateError);
pyo3::import_exception!(cbefore.errors, ReferencesOverlapError);

/// Converts a core error into the matching `cbefore.errors` exception.
pub fn to_py(e: Error) -> PyErr {
    let msg = e.to_string();
    match e {
        Error::Indistinct {
            signal,
            nominal_in_loc,
            limit,
            ..
        } => ReferencesOverlapError::new_err((msg, signal, nominal_in_loc, limit)),
        Error::InvalidConfig { .. } | Error::UnknownName { .. } | Error::Reference { .. } => {
            ConfigError::new_err(msg)
        }
        Error::MotorCount { .. } | Error::Time(_) => InputError::new_err(msg),
        Error::Profile(_) => ProfileError::new_err(msg),
        Error::State(_) => StateError::new_err(msg),
        _ => ConfigError::new_err(msg),
    }
}

/// `Result<T, core::Error>` -> `PyResult<T>`.
pub trait IntoPy<T> {
    /// Maps the error with [`to_py`].
    fn py(self) -> pyo3::PyResult<T>;
}

impl<T> IntoPy<T> for Result<T, Error> {
    fn py(self) -> pyo3::PyResult<T> {
        self.map_err(to_py)
    }
}

/// An `InputError` with a message.
pub fn input_error(msg: impl Into<String>) -> PyErr {
    InputError::new_err(msg.into())
}

/// A `ConfigError` with a message.
pub fn config_error(msg: impl Into<String>) -> PyErr {
    ConfigError::new_err(msg.into())
}
