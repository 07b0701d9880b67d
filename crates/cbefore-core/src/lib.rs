//! # cbefore-core
//!
//! Streaming implementation of the Cascaded Bayesian Forecaster (C-BeFore) of
//! "Critical slowing down for predicting controller induced loss of control in quadrotors":
//! rotor speeds -> rotor-speed differences ([`layout`]) -> moving-average detrend ([`detrend`])
//! -> an indicator per signal ([`indicator`]: rolling lag-1 autocorrelation, [`ac1`], or the
//! modulus of a rolling AR(2) fit's complex roots, [`ar2`]) -> Bayesian LOC detectors comparing windows of AC1
//! with nominal and LOC references by exact 1-Wasserstein distance ([`reference`], [`detector`])
//! -> a cascade of window sizes that turns early detections into a time-to-LOC forecast
//! ([`cascade`]), gated by an activity rule ([`gate`]) and owned by a [`Monitor`], which also
//! runs the bounded-oscillation advisory ([`oscillation`]).
//! [`StreamMonitor`] adds the streaming resampler for timestamped telemetry.
//!
//! The crate is pure computation: no I/O, no clock (time is passed in), no allocation per
//! sample after construction, deterministic (same input, same output bit for bit). It builds
//! without `std` (with `alloc`) via `default-features = false`.
//!
//! NaN policy: an undefined number (warm-up, stuck signal, non-finite input) is NaN in the
//! outputs, never a made-up 0; detectors leave NaN values out of their windows and count them.
//!
//! ```
//! use cbefore_core::{Monitor, MonitorConfig, MotorLayout, Reference, SignalReferences};
//! let config = MonitorConfig::preset("cinego").unwrap();
//! let layout = MotorLayout::builtin("betaflight-quadx").unwrap();
//! let refs = (0..3).map(|_| SignalReferences {
//!     loc: Reference::uniform(0.9, 1.0).unwrap(),
//!     nominal: Reference::normal(0.4, 0.2).unwrap(),
//! }).collect();
//! let mut m = Monitor::new(config, layout, refs).unwrap();
//! let out = m.step(&[20_000.0, 20_100.0, 19_900.0, 20_050.0], Some(true)).unwrap();
//! assert_eq!(out.state.name(), "inactive"); // settling after take-off
//! ```
#![cfg_attr(not(feature = "std"), no_std)]
#![forbid(unsafe_code)]

extern crate alloc;

pub mod ac1;
pub mod ar2;
pub mod builder;
pub mod cascade;
pub mod config;
pub mod detector;
pub mod detrend;
pub mod error;
pub mod gate;
pub mod indicator;
pub mod layout;
pub mod monitor;
pub mod oscillation;
pub mod profile;
pub mod reference;
pub mod resample;
pub mod ring;
pub mod status;
pub mod stream;

pub use ac1::{lag1_autocorrelation, Ac1Window};
pub use ar2::{Ar2Config, Ar2Output, Ar2Status, Ar2Trend, Ar2Window};
pub use builder::{
    assumed_loc_reference, assumed_loc_reference_for, Ar2Overrides, ConfigOverrides, IndicatorKind,
    ProfileBuilder, ReferenceInput, ReferenceSet, Separation, ASSUMED_LOC_RANGE, DEFAULT_AR2_LAG_S,
    DEFAULT_AR2_WINDOW_S, DEFAULT_MAX_ATOMS, LOC_OVERLAP_QUANTILE, MAX_NOMINAL_IN_LOC,
};
pub use cascade::{Cascade, CascadeOutput};
pub use config::{
    ActivityGateConfig, EwsSpec, MonitorConfig, DEFAULT_MIN_VALID_FRACTION, MAX_DETECTOR_SAMPLES,
    MAX_DETECTOR_WINDOWS, MAX_SIGNALS, MAX_WINDOW, PRESETS,
};
pub use detector::{posterior, BayesianDetector, DetectorOutput, SortedWindow};
pub use detrend::MovingAverageDetrend;
pub use error::{Error, Result};
pub use gate::{ActivityGate, GateEvent};
pub use indicator::{
    Indicator, IndicatorWindow, AR2_LOC_DAMPING_RATIO, AR2_LOC_MODE_HZ, INDICATOR_KINDS,
};
pub use layout::{Axis, AxisSignals, Motor, MotorLayout, Spin, BUILTIN_LAYOUTS};
pub use monitor::{Monitor, SignalReferences, StepOutput};
pub use oscillation::{OscillationConfig, OscillationRule};
pub use profile::{
    Profile, MAX_PROFILE_BYTES, PROFILE_FORMAT, PROFILE_VERSION, PROFILE_VERSION_V1,
};
pub use reference::{wasserstein_1d, Empirical, Reference, W1Table};
pub use resample::{
    Arrival, PushOutcome, RateMeter, ResampleMethod, Resampler, ResamplerConfig, ResamplerStats,
};
pub use status::{MonitorState, Reason, Status, REASONS, STATES};
pub use stream::{
    InputEvent, InputHealth, LogVerdict, StreamMonitor, StreamStats, MAX_TOO_SLOW_FRACTION,
};
