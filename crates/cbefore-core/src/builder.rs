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

use crate::config::{EwsSpec, MonitorConfig};
use crate::error::{Error, Result};
use crate::layout::{Axis, MotorLayout};
use crate::monitor::SignalReferences;
use crate::profile::Profile;
use crate::reference::Reference;

/// Equal-mass atoms an empirical reference is compressed to by default (the compression's
/// exact W1 error is kept with the reference).
pub const DEFAULT_MAX_ATOMS: usize = 1000;

/// The paper's assumed LOC distribution of `E_k` when no LOC flight exists: U[0.9, 1.0].
pub const ASSUMED_LOC_RANGE: (f64, f64) = (0.9, 1.0);

/// The paper's assumed LOC reference, `Reference::uniform(0.9, 1.0)`.
pub fn assumed_loc_reference() -> Reference {
    Reference::Uniform {
        lo: ASSUMED_LOC_RANGE.0,
        hi: ASSUMED_LOC_RANGE.1,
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
    /// AC1 window of every signal, samples.
    pub ac1_window: Option<usize>,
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
        for s in config.signals.iter_mut() {
            if let Some(w) = self.detrend_window {
                s.detrend_window = w;
            }
            if let Some(w) = self.ac1_window {
                s.ac1_window = w;
            }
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

/// The indicator of one stacked signal, from the preset's first signal as template. (The one
/// place a per-signal indicator kind will be chosen when profiles get more than AC1.)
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

    /// The LOC references; signals without one get [`assumed_loc_reference`].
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
        let assumed = assumed_loc_reference();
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
    default: Option<&Reference>,
) -> Result<Vec<Reference>> {
    let named = |s: &EwsSpec| format!("{what}[{}]", s.label());
    match set {
        None => match default {
            Some(d) => Ok(specs.iter().map(|_| d.clone()).collect()),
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
                .map(
                    |s| match (find(&s.label()).or_else(|| find(s.signal.name())), default) {
                        (Some(one), _) => to_reference(one, &named(s), max_atoms),
                        (None, Some(d)) => Ok(d.clone()),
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
