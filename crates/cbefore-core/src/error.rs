//! The one error type of the core: every fallible constructor and step returns it.

use alloc::string::String;

/// Everything that can go wrong in `cbefore-core`.
///
/// Configuration is validated once, at construction, so a running monitor only ever
/// returns [`Error::MotorCount`] (the caller handed a vector of the wrong length) or
/// [`Error::Time`] (timestamps the resampler cannot use).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// A configuration field is outside its allowed range.
    #[error("invalid configuration: `{field}` = {value}; allowed: {allowed}")]
    InvalidConfig {
        /// Dotted path of the offending field, e.g. `cascade.threshold`.
        field: String,
        /// The value that was given, formatted.
        value: String,
        /// The allowed range or set, in words.
        allowed: String,
    },
    /// A rotor-speed vector does not match the motor layout.
    #[error("motor count mismatch: layout `{layout}` has {expected} motors, got {got} values")]
    MotorCount {
        /// Layout name.
        layout: String,
        /// Motors in the layout.
        expected: usize,
        /// Values supplied.
        got: usize,
    },
    /// An unknown name for a layout, preset or signal.
    #[error("unknown {kind} `{name}`; known: {known}")]
    UnknownName {
        /// What kind of name (layout, preset, signal).
        kind: &'static str,
        /// The name that was given.
        name: String,
        /// Comma-separated list of accepted names.
        known: String,
    },
    /// A reference distribution cannot be built from the given data.
    #[error("invalid reference distribution `{name}`: {reason}")]
    Reference {
        /// Which reference (e.g. `nominal[u_q]`).
        name: String,
        /// Why it was rejected.
        reason: String,
    },
    /// The nominal and LOC references of a signal overlap so much that the detectors cannot
    /// tell nominal flight from LOC (the telemetry does not carry the indicator's critical
    /// slowing down, e.g. heavily low-pass-filtered rotor speeds).
    #[error(
        "nominal and LOC references of `{signal}` overlap: {:.0}% of the nominal E_k is at or \
         above the LOC reference's lower quartile {loc_quantile:.3} (nominal median \
         {nominal_median:.3}; allowed: at most {:.0}%)",
        100.0 * nominal_in_loc,
        100.0 * limit
    )]
    Indistinct {
        /// Signal label.
        signal: String,
        /// Fraction of the nominal mass at or above `loc_quantile`.
        nominal_in_loc: f64,
        /// The LOC reference's lower quartile.
        loc_quantile: f64,
        /// Median of the nominal reference.
        nominal_median: f64,
        /// The largest fraction allowed.
        limit: f64,
    },
    /// A profile file is malformed, of an unknown version, or inconsistent.
    #[error("invalid profile: {0}")]
    Profile(String),
    /// A serialised monitor state could not be restored.
    #[error("invalid monitor state: {0}")]
    State(String),
    /// A timestamp the resampler cannot use (non-finite).
    #[error("invalid timestamp: {0}")]
    Time(String),
}

/// Shorthand for `Result<T, cbefore_core::Error>`.
pub type Result<T> = core::result::Result<T, Error>;

/// Builds an [`Error::InvalidConfig`].
pub(crate) fn invalid(field: &str, value: impl core::fmt::Display, allowed: &str) -> Error {
    use alloc::string::ToString;
    Error::InvalidConfig {
        field: field.to_string(),
        value: value.to_string(),
        allowed: allowed.to_string(),
    }
}
