//! Building a [`Profile`] from one of the paper's presets: configuration overrides, the
//! signals to stack, and reference distributions given as distributions or samples, with the
//! paper's assumed LOC reference as the default. Validated once, in [`ProfileBuilder::build`];
//! the Python `Profile.from_preset` is a thin wrapper of it.
//!
//! ```
//! use cbefore_core::{ConfigOverrides, MotorLayout, ProfileBuilder, Reference, ReferenceSet};
//! let profile = ProfileBuilder::new("cinego", MotorLayout::builtin("ardupilot-quadx").unwrap())
//!     .overrides(ConfigOverrides { rate_hz: Some(200.0), ..ConfigOverrides::default() })
//!     .nominal(ReferenceSet::all(Reference::normal(0.4, 0.2).unwrap()))
//!     .build()
//!     .unwrap();
//! assert_eq!(profile.config.detector_windows, vec![60, 200, 300]);
//! assert_eq!(profile.references[0].loc, cbefore_core::assumed_loc_reference());
//! ```

use alloc::format;
use alloc::string::{String, ToString};
use alloc::vec::Vec;

use crate::ar2::{Ar2Config, Ar2Trend};
use crate::config::{EwsSpec, MonitorConfig};
use crate::error::{invalid, Error, Result};
use crate::indicator::Indicator;
use crate::layout::{Axis, MotorLayout};
use crate::monitor::SignalReferences;
use crate::profile::Profile;
use crate::reference::Reference;

/// Equal-mass atoms an empirical reference is compressed to by default (the compression's
/// exact W1 error is kept with the reference).
pub const DEFAULT_MAX_ATOMS: usize = 1000;

/// The paper's assumed LOC distribution of `E_k` when no LOC flight exists: U[0.9, 1.0].
pub const ASSUMED_LOC_RANGE: (f64, f64) = (0.9, 1.0);

/// Default AR(2) window when `--indicator ar2` is chosen without a window, seconds (the
/// study's 1-1.5 s; [`Ar2Config::default`] at 500 Hz).
pub const DEFAULT_AR2_WINDOW_S: f64 = 1.25;
/// Default AR(2) lag, seconds (10 ms; [`Ar2Config::default`] at 500 Hz).
pub const DEFAULT_AR2_LAG_S: f64 = 0.01;

/// Most of the nominal reference's mass allowed at or above the LOC reference's lower
/// quartile ([`LOC_OVERLAP_QUANTILE`]). Beyond it the typical (median) nominal value looks like
/// LOC and the profile cannot tell nominal flight from LOC ([`Profile::check_separation`]).
/// Measured (docs/algorithm.md section 13): real unfiltered Betaflight flights 0-41 % with AC1,
/// the same rotor speeds low-pass filtered at 40 Hz 94-100 %.
pub const MAX_NOMINAL_IN_LOC: f64 = 0.5;
/// The LOC reference quantile [`MAX_NOMINAL_IN_LOC`] is measured from.
pub const LOC_OVERLAP_QUANTILE: f64 = 0.25;

/// The paper's assumed LOC reference, `Reference::uniform(0.9, 1.0)` (of AC1).
pub fn assumed_loc_reference() -> Reference {
    Reference::Uniform {
        lo: ASSUMED_LOC_RANGE.0,
        hi: ASSUMED_LOC_RANGE.1,
    }
}

/// The assumed LOC reference of `spec`'s indicator at `rate_hz`: uniform on
/// [`Indicator::assumed_loc_range`] (the paper's U[0.9, 1] for AC1).
pub fn assumed_loc_reference_for(spec: &EwsSpec, rate_hz: f64) -> Reference {
    let (lo, hi) = spec.indicator.assumed_loc_range(rate_hz);
    Reference::Uniform { lo, hi }
}

/// The indicator kind to put on every stacked signal.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum IndicatorKind {
    /// Lag-1 autocorrelation (the paper's).
    Ac1,
    /// AR(2) root modulus.
    Ar2Modulus,
    /// AR(2) damping `1 - zeta` of the root pair.
    Ar2Damping,
}

impl IndicatorKind {
    /// Parses `ac1`, `ar2` / `ar2_modulus`, or `ar2d` / `ar2_damping`.
    pub fn from_name(name: &str) -> Result<Self> {
        match name {
            "ac1" => Ok(Self::Ac1),
            "ar2" | "ar2_modulus" => Ok(Self::Ar2Modulus),
            "ar2d" | "ar2_damping" => Ok(Self::Ar2Damping),
            _ => Err(Error::UnknownName {
                kind: "indicator",
                name: name.to_string(),
                known: "ac1, ar2 (= ar2_modulus), ar2d (= ar2_damping)".to_string(),
            }),
        }
    }
}

/// AR(2) parameters for [`ConfigOverrides`]; `None` keeps the default
/// ([`DEFAULT_AR2_WINDOW_S`], [`DEFAULT_AR2_LAG_S`], intercept, no amplitude floor). Times are
/// in seconds so a profile means the same at any rate.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Ar2Overrides {
    /// Trailing window, s.
    pub window_s: Option<f64>,
    /// Lag between the regressors, s.
    pub lag_s: Option<f64>,
    /// Intercept or none.
    pub trend: Option<Ar2Trend>,
    /// Amplitude floor (fraction of the mean absolute rotor speed, 0 disables).
    pub min_rms_fraction: Option<f64>,
}

impl Ar2Overrides {
    fn is_empty(&self) -> bool {
        *self == Self::default()
    }

    fn config(&self, rate_hz: f64) -> Result<Ar2Config> {
        Ar2Config::from_seconds(
            rate_hz,
            self.window_s.unwrap_or(DEFAULT_AR2_WINDOW_S),
            self.lag_s.unwrap_or(DEFAULT_AR2_LAG_S),
            self.trend.unwrap_or_default(),
            self.min_rms_fraction.unwrap_or(0.0),
        )
    }
}

/// One reference: a distribution, or samples of `E_k` for an empirical one.
#[derive(Debug, Clone, PartialEq)]
pub enum ReferenceInput {
    /// A distribution as it is.
    Distribution(Reference),
    /// Samples of `E_k`, compressed to the builder's `max_atoms` atoms. Every sample must be
    /// finite (as for [`Reference::empirical`]): leaving values out is the caller's decision.
    Samples(Vec<f64>),
}

/// The references of every signal: one for all, or one per signal.
#[derive(Debug, Clone, PartialEq)]
pub enum ReferenceSet {
    /// The same reference for every signal.
    All(ReferenceInput),
    /// Per signal, keyed by the signal's axis name (`u_p`) or full label (`u_p/ma25/ac50`;
    /// the label wins when both are given). Every key must name a configured signal.
    PerSignal(Vec<(String, ReferenceInput)>),
}

impl ReferenceSet {
    /// The same distribution for every signal.
    pub fn all(reference: Reference) -> Self {
        ReferenceSet::All(ReferenceInput::Distribution(reference))
    }
}

/// Changes to a preset's configuration; `None` keeps the preset's value.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ConfigOverrides {
    /// Rescales every window to this telemetry rate keeping its duration
    /// ([`MonitorConfig::at_rate`]); applied before the window overrides below.
    pub rate_hz: Option<f64>,
    /// Detection threshold lambda.
    pub threshold: Option<f64>,
    /// Detector windows, samples at the final rate.
    pub detector_windows: Option<Vec<usize>>,
    /// Detrend window of every signal, samples.
    pub detrend_window: Option<usize>,
    /// AC1 window of every signal, samples (AC1 indicator only).
    pub ac1_window: Option<usize>,
    /// Indicator of every signal (default: the preset's, AC1).
    pub indicator: Option<IndicatorKind>,
    /// AR(2) parameters (AR(2) indicator only).
    pub ar2: Ar2Overrides,
    /// Forecast horizon per detector window, s ([`MonitorConfig::forecast_horizons_s`]).
    pub forecast_horizons_s: Option<Vec<f64>>,
    /// The rotor-speed differences to stack (each gets the preset's indicator settings).
    pub signals: Option<Vec<Axis>>,
    /// Activity gate: idle speed.
    pub idle_speed: Option<f64>,
    /// Activity gate: settle time, s.
    pub settle_time_s: Option<f64>,
    /// Activity gate: honour the armed flag.
    pub use_armed_flag: Option<bool>,
    /// Least fraction of finite values in a detector window.
    pub min_valid_fraction: Option<f64>,
}

impl ConfigOverrides {
    /// The preset's configuration with these overrides, validated.
    pub fn apply(&self, preset: &str) -> Result<MonitorConfig> {
        let mut config = MonitorConfig::preset(preset)?;
        if let Some(r) = self.rate_hz {
            config = config.at_rate(r)?;
        }
        if let Some(t) = self.threshold {
            config.threshold = t;
        }
        if let Some(w) = &self.detector_windows {
            config.detector_windows = w.clone();
        }
        if let Some(axes) = &self.signals {
            let template = config.signals[0];
            config.signals = axes.iter().map(|&a| signal_spec(a, &template)).collect();
        }
        let kind = self.indicator.unwrap_or(IndicatorKind::Ac1);
        if kind != IndicatorKind::Ac1 {
            if let Some(w) = self.ac1_window {
                return Err(invalid("ac1_window", w, "only with the ac1 indicator"));
            }
        } else if !self.ar2.is_empty() {
            return Err(invalid(
                "ar2",
                alloc::format!("{:?}", self.ar2),
                "only with the ar2 indicator",
            ));
        }
        let ar2 = match kind {
            IndicatorKind::Ar2Modulus => Some(Indicator::Ar2Modulus(
                self.ar2.config(config.sample_rate_hz)?,
            )),
            IndicatorKind::Ar2Damping => Some(Indicator::Ar2Damping(
                self.ar2.config(config.sample_rate_hz)?,
            )),
            IndicatorKind::Ac1 => None,
        };
        for s in config.signals.iter_mut() {
            if let Some(w) = self.detrend_window {
                s.detrend_window = w;
            }
            if let Some(ind) = ar2 {
                s.indicator = ind;
            }
            if let (Some(w), Indicator::Ac1 { window }) = (self.ac1_window, &mut s.indicator) {
                *window = w;
            }
        }
        if let Some(h) = &self.forecast_horizons_s {
            config.forecast_horizons_s = Some(h.clone());
        }
        let g = &mut config.gate;
        g.idle_speed = self.idle_speed.unwrap_or(g.idle_speed);
        g.settle_time_s = self.settle_time_s.unwrap_or(g.settle_time_s);
        g.use_armed_flag = self.use_armed_flag.unwrap_or(g.use_armed_flag);
        if let Some(v) = self.min_valid_fraction {
            config.min_valid_fraction = v;
        }
        config.validate()?;
        Ok(config)
    }
}

/// The settings of one stacked signal, from the preset's first signal as template (the
/// indicator is then set for all by [`ConfigOverrides::apply`]).
fn signal_spec(signal: Axis, template: &EwsSpec) -> EwsSpec {
    EwsSpec {
        signal,
        ..*template
    }
}

/// Builds a [`Profile`] from a preset; see the module doc.
#[derive(Debug, Clone, PartialEq)]
pub struct ProfileBuilder {
    preset: String,
    layout: MotorLayout,
    overrides: ConfigOverrides,
    nominal: Option<ReferenceSet>,
    loc: Option<ReferenceSet>,
    max_atoms: Option<usize>,
    name: Option<String>,
    provenance: String,
}

impl ProfileBuilder {
    /// A builder for `preset` (see [`crate::PRESETS`]) on `layout`. There is no default
    /// layout: ESC numbering differs between autopilots.
    pub fn new(preset: &str, layout: MotorLayout) -> Self {
        Self {
            preset: preset.to_string(),
            layout,
            overrides: ConfigOverrides::default(),
            nominal: None,
            loc: None,
            max_atoms: Some(DEFAULT_MAX_ATOMS),
            name: None,
            provenance: String::new(),
        }
    }

    /// Configuration overrides.
    pub fn overrides(mut self, overrides: ConfigOverrides) -> Self {
        self.overrides = overrides;
        self
    }

    /// The nominal references (required).
    pub fn nominal(mut self, set: ReferenceSet) -> Self {
        self.nominal = Some(set);
        self
    }

    /// The LOC references; signals without one get [`assumed_loc_reference_for`] their
    /// indicator.
    pub fn loc(mut self, set: ReferenceSet) -> Self {
        self.loc = Some(set);
        self
    }

    /// Atoms that sample references are compressed to; `None` keeps every sample. Default
    /// [`DEFAULT_MAX_ATOMS`].
    pub fn max_atoms(mut self, max_atoms: Option<usize>) -> Self {
        self.max_atoms = max_atoms;
        self
    }

    /// Profile name (default: the preset's name).
    pub fn name(mut self, name: &str) -> Self {
        self.name = Some(name.to_string());
        self
    }

    /// Provenance text (how the references were made).
    pub fn provenance(mut self, provenance: &str) -> Self {
        self.provenance = provenance.to_string();
        self
    }

    /// The configuration the profile will have, validated (without building references).
    pub fn config(&self) -> Result<MonitorConfig> {
        self.overrides.apply(&self.preset)
    }

    /// Validates everything and builds the profile.
    pub fn build(self) -> Result<Profile> {
        let config = self.config()?;
        if self.max_atoms == Some(0) {
            return Err(crate::error::invalid("max_atoms", 0, ">= 1, or none"));
        }
        let assumed: Vec<Reference> = config
            .signals
            .iter()
            .map(|s| assumed_loc_reference_for(s, config.sample_rate_hz))
            .collect();
        let nominal = resolve(
            self.nominal.as_ref(),
            &config.signals,
            "nominal",
            self.max_atoms,
            None,
        )?;
        let loc = resolve(
            self.loc.as_ref(),
            &config.signals,
            "loc",
            self.max_atoms,
            Some(&assumed),
        )?;
        let refs = loc
            .into_iter()
            .zip(nominal)
            .map(|(loc, nominal)| SignalReferences { loc, nominal })
            .collect();
        let name = self.name.unwrap_or_else(|| self.preset.clone());
        let mut p = Profile::new(&name, config, self.layout, refs)?;
        p.provenance = self.provenance;
        Ok(p)
    }
}

/// How much of one signal's nominal reference lies where its LOC reference is (the measure
/// of [`Profile::check_separation`]).
#[derive(Debug, Clone, PartialEq)]
pub struct Separation {
    /// Signal label.
    pub signal: String,
    /// The LOC reference's [`LOC_OVERLAP_QUANTILE`] quantile.
    pub loc_quantile: f64,
    /// Fraction of the nominal reference's mass at or above `loc_quantile`, [0, 1].
    pub nominal_in_loc: f64,
    /// Median of the nominal reference.
    pub nominal_median: f64,
}

impl Separation {
    /// Measures `nominal` against `loc` for `signal`.
    pub fn measure(signal: &str, loc: &Reference, nominal: &Reference) -> Self {
        let x = loc.quantile(LOC_OVERLAP_QUANTILE);
        Self {
            signal: signal.to_string(),
            loc_quantile: x,
            nominal_in_loc: mass_at_or_above(nominal, x),
            nominal_median: nominal.quantile(0.5),
        }
    }

    /// At most [`MAX_NOMINAL_IN_LOC`] of the nominal mass is in the LOC reference's range.
    pub fn is_separated(&self) -> bool {
        self.nominal_in_loc <= MAX_NOMINAL_IN_LOC
    }

    /// The [`Error::Indistinct`] of this measurement.
    pub fn error(&self) -> Error {
        Error::Indistinct {
            signal: self.signal.clone(),
            nominal_in_loc: self.nominal_in_loc,
            loc_quantile: self.loc_quantile,
            nominal_median: self.nominal_median,
            limit: MAX_NOMINAL_IN_LOC,
        }
    }
}

/// `P(X >= x)` of a reference.
fn mass_at_or_above(r: &Reference, x: f64) -> f64 {
    match *r {
        Reference::Empirical(ref e) => {
            let atoms = e.atoms();
            let below = atoms.partition_point(|&a| a < x);
            (atoms.len() - below) as f64 / atoms.len() as f64
        }
        Reference::Uniform { lo, hi } => ((hi - x) / (hi - lo)).clamp(0.0, 1.0),
        Reference::Normal { mu, sigma } => {
            0.5 * libm::erfc((x - mu) / (sigma * core::f64::consts::SQRT_2))
        }
    }
}

fn reference_error(name: String, reason: impl Into<String>) -> Error {
    Error::Reference {
        name,
        reason: reason.into(),
    }
}

fn to_reference(input: &ReferenceInput, name: &str, max_atoms: Option<usize>) -> Result<Reference> {
    match input {
        ReferenceInput::Distribution(r) => {
            r.validate()?;
            Ok(r.clone())
        }
        ReferenceInput::Samples(v) => Reference::empirical(v, max_atoms).map_err(|e| match e {
            Error::Reference { reason, .. } => reference_error(name.to_string(), reason),
            other => other,
        }),
    }
}

fn resolve(
    set: Option<&ReferenceSet>,
    specs: &[EwsSpec],
    what: &str,
    max_atoms: Option<usize>,
    default: Option<&[Reference]>,
) -> Result<Vec<Reference>> {
    let named = |s: &EwsSpec| format!("{what}[{}]", s.label());
    match set {
        None => match default {
            Some(d) => Ok(d.to_vec()),
            None => Err(reference_error(what.to_string(), "is required")),
        },
        Some(ReferenceSet::All(one)) => {
            let r = to_reference(one, what, max_atoms)?;
            Ok(specs.iter().map(|_| r.clone()).collect())
        }
        Some(ReferenceSet::PerSignal(entries)) => {
            if let Some((key, _)) = entries.iter().find(|(key, _)| {
                !specs
                    .iter()
                    .any(|s| s.label() == *key || s.signal.name() == key)
            }) {
                return Err(reference_error(
                    format!("{what}[{key}]"),
                    "no configured signal has this name",
                ));
            }
            let find = |key: &str| entries.iter().find(|(k, _)| k == key).map(|(_, v)| v);
            specs
                .iter()
                .enumerate()
                .map(
                    |(k, s)| match (find(&s.label()).or_else(|| find(s.signal.name())), default) {
                        (Some(one), _) => to_reference(one, &named(s), max_atoms),
                        (None, Some(d)) => Ok(d[k].clone()),
                        (None, None) => Err(reference_error(named(s), "has no entry")),
                    },
                )
                .collect()
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn layout() -> MotorLayout {
        MotorLayout::builtin("betaflight-quadx").unwrap()
    }

    fn nominal() -> ReferenceSet {
        ReferenceSet::all(Reference::normal(0.3, 0.2).unwrap())
    }

    #[test]
    fn preset_defaults_and_the_assumed_loc_reference() {
        let p = ProfileBuilder::new("datacan75", layout())
            .nominal(nominal())
            .build()
            .unwrap();
        assert_eq!(p.name, "datacan75");
        assert_eq!(p.config, MonitorConfig::preset("datacan75").unwrap());
        for r in &p.references {
            assert_eq!(r.loc, Reference::uniform(0.9, 1.0).unwrap());
        }
    }

    #[test]
    fn overrides_apply_after_the_rate_and_signals_take_the_template() {
        let o = ConfigOverrides {
            rate_hz: Some(200.0),
            detrend_window: Some(7),
            signals: Some(alloc::vec![Axis::Pitch, Axis::Roll]),
            threshold: Some(0.7),
            settle_time_s: Some(0.0),
            ..ConfigOverrides::default()
        };
        let p = ProfileBuilder::new("cinego", layout())
            .overrides(o)
            .nominal(nominal())
            .name("x")
            .provenance("made by hand")
            .build()
            .unwrap();
        let labels: Vec<String> = p.config.signals.iter().map(|s| s.label()).collect();
        assert_eq!(labels, ["u_q/ma7/ac20", "u_p/ma7/ac20"]);
        assert_eq!(p.config.detector_windows, [60, 200, 300]);
        assert_eq!(
            (p.config.threshold, p.config.gate.settle_time_s),
            (0.7, 0.0)
        );
        assert_eq!(
            (p.name.as_str(), p.provenance.as_str()),
            ("x", "made by hand")
        );
    }

    #[test]
    fn per_signal_references_label_wins_and_unknown_keys_are_refused() {
        let samples: Vec<f64> = (0..5000).map(|i| (i % 100) as f64 / 100.0).collect();
        let set = ReferenceSet::PerSignal(alloc::vec![
            ("u_p".to_string(), ReferenceInput::Samples(samples.clone())),
            (
                "u_p/ma25/ac50".to_string(),
                ReferenceInput::Distribution(Reference::normal(0.5, 0.1).unwrap())
            ),
            ("u_q".to_string(), ReferenceInput::Samples(samples.clone())),
            ("u_r".to_string(), ReferenceInput::Samples(samples)),
        ]);
        let p = ProfileBuilder::new("cinego", layout())
            .nominal(set)
            .max_atoms(Some(10))
            .build()
            .unwrap();
        assert_eq!(p.references[0].nominal.kind(), "normal");
        match &p.references[1].nominal {
            Reference::Empirical(e) => assert_eq!((e.atoms().len(), e.source_count()), (10, 5000)),
            r => panic!("{r:?}"),
        }
        let bad = ReferenceSet::PerSignal(alloc::vec![(
            "u_x".to_string(),
            ReferenceInput::Samples(alloc::vec![0.1])
        )]);
        let e = ProfileBuilder::new("cinego", layout()).nominal(bad).build();
        assert!(format!("{}", e.unwrap_err()).contains("nominal[u_x]"));
        let partial = ReferenceSet::PerSignal(alloc::vec![(
            "u_p".to_string(),
            ReferenceInput::Samples(alloc::vec![0.1])
        )]);
        let e = ProfileBuilder::new("cinego", layout())
            .nominal(partial)
            .build()
            .unwrap_err();
        assert!(format!("{e}").contains("nominal[u_q/ma25/ac50]"), "{e}");
    }

    #[test]
    fn non_finite_samples_are_an_error_as_for_reference_empirical() {
        let set = ReferenceSet::All(ReferenceInput::Samples(alloc::vec![0.2, f64::NAN, 0.4]));
        let e = ProfileBuilder::new("cinego", layout())
            .nominal(set)
            .build()
            .unwrap_err();
        assert!(
            matches!(&e, Error::Reference { name, .. } if name == "nominal"),
            "{e}"
        );
        assert!(Reference::empirical(&[0.2, f64::NAN], None).is_err());
    }

    #[test]
    fn indicator_overrides_and_the_assumed_ar2_loc_reference() {
        let o = ConfigOverrides {
            rate_hz: Some(200.0),
            indicator: Some(IndicatorKind::from_name("ar2").unwrap()),
            ar2: Ar2Overrides {
                window_s: Some(1.0),
                ..Ar2Overrides::default()
            },
            detrend_window: Some(9),
            signals: Some(alloc::vec![Axis::Roll, Axis::Collective]),
            forecast_horizons_s: Some(alloc::vec![1.0, 0.4, 0.0]),
            ..ConfigOverrides::default()
        };
        let p = ProfileBuilder::new("cinego", layout())
            .overrides(o)
            .nominal(nominal())
            .build()
            .unwrap();
        let labels: Vec<String> = p.config.signals.iter().map(|s| s.label()).collect();
        assert_eq!(labels, ["u_p/ma9/ar200l2", "u_t/ma9/ar200l2"]);
        assert_eq!(
            p.config.forecast_horizons_s,
            Some(alloc::vec![1.0, 0.4, 0.0])
        );
        // 2 samples at 200 Hz = 10 ms: exp(-2 pi 0.1 10 0.01).
        let lo = libm::exp(-0.02 * core::f64::consts::PI);
        for r in &p.references {
            assert_eq!(r.loc, Reference::uniform(lo, 1.0).unwrap());
        }
        // Parameters of the other indicator are refused, naming the field.
        let bad = ConfigOverrides {
            indicator: Some(IndicatorKind::Ar2Modulus),
            ac1_window: Some(30),
            ..ConfigOverrides::default()
        };
        assert!(format!("{}", bad.apply("cinego").unwrap_err()).contains("ac1_window"));
        let bad = ConfigOverrides {
            ar2: Ar2Overrides {
                lag_s: Some(0.02),
                ..Ar2Overrides::default()
            },
            ..ConfigOverrides::default()
        };
        assert!(format!("{}", bad.apply("cinego").unwrap_err()).contains("`ar2`"));
        assert!(IndicatorKind::from_name("ac2").is_err());
    }

    #[test]
    fn separation_is_the_nominal_mass_in_the_loc_range() {
        let loc = assumed_loc_reference();
        // LOC lower quartile 0.925. Normal(0.97, 0.02): P(X >= 0.925) = Phi(2.25) = 0.98778.
        let s = Separation::measure("u_p", &loc, &Reference::normal(0.97, 0.02).unwrap());
        assert!((s.loc_quantile - 0.925).abs() < 1e-12);
        assert!((s.nominal_in_loc - 0.987_775).abs() < 1e-5, "{s:?}");
        assert!(!s.is_separated());
        assert!(format!("{}", s.error()).contains("u_p"));
        // Atoms 0.0, 0.1, ..., 0.9, 0.93, 0.96: 2 of 12 at or above 0.925.
        let mut xs: Vec<f64> = (0..10).map(|i| i as f64 / 10.0).collect();
        xs.extend([0.93, 0.96]);
        let e = Reference::empirical(&xs, None).unwrap();
        let s = Separation::measure("u_q", &loc, &e);
        assert_eq!(s.nominal_in_loc, 2.0 / 12.0);
        assert!(s.is_separated());
        let u = Separation::measure("u_r", &loc, &Reference::uniform(0.9, 1.0).unwrap());
        assert!((u.nominal_in_loc - 0.75).abs() < 1e-12);
    }

    #[test]
    fn invalid_configuration_is_named_once() {
        let o = ConfigOverrides {
            detector_windows: Some(alloc::vec![500, 150]),
            ..ConfigOverrides::default()
        };
        let b = ProfileBuilder::new("cinego", layout())
            .overrides(o)
            .nominal(nominal());
        assert!(format!("{}", b.config().unwrap_err()).contains("detector_windows"));
        assert!(ProfileBuilder::new("nope", layout())
            .nominal(nominal())
            .build()
            .is_err());
        assert!(
            ProfileBuilder::new("cinego", layout()).build().is_err(),
            "nominal required"
        );
        assert!(ProfileBuilder::new("cinego", layout())
            .nominal(nominal())
            .max_atoms(Some(0))
            .build()
            .is_err());
    }
}
