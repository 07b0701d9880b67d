//! Profiles: configuration + motor layout + reference distributions, as a versioned,
//! human-readable JSON document that round-trips bit-exactly (shortest round-trip floats).
//!
//! ```json
//! {"format": "cbefore-profile", "version": 2, "name": "...", "config": {...},
//!  "layout": {...}, "references": [{"signal": "u_p/ma25/ac50", "loc": {...}, "nominal": {...}}]}
//! ```
//! Version 2 gives every signal its indicator (`"indicator": {"kind": "ac1", "window": 50}` or
//! `{"kind": "ar2_modulus", "window": 625, "lag": 5, ...}`) and may carry
//! `config.forecast_horizons_s`. Version 1 files (`"ac1_window": 50` per signal, AC1
//! everywhere) are read as AC1 and written back as version 2. Unknown versions, unknown
//! fields, oversize documents and inconsistent contents are rejected.

use alloc::string::{String, ToString};
use alloc::vec::Vec;
use serde::{Deserialize, Serialize};

use crate::builder::Separation;
use crate::config::MonitorConfig;
use crate::error::{Error, Result};
use crate::layout::MotorLayout;
use crate::monitor::{Monitor, SignalReferences};

/// Value of the `format` field.
pub const PROFILE_FORMAT: &str = "cbefore-profile";
/// The profile version this build writes (it also reads [`PROFILE_VERSION_V1`]).
pub const PROFILE_VERSION: u32 = 2;
/// The first version: AC1 on every signal, `ac1_window` per signal.
pub const PROFILE_VERSION_V1: u32 = 1;
/// Largest profile document accepted, bytes.
pub const MAX_PROFILE_BYTES: usize = 32 * 1024 * 1024;

/// References of one signal, labelled.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ProfileReferences {
    /// Label of the signal (`EwsSpec::label`), checked against the config on load.
    pub signal: String,
    /// LOC reference.
    pub loc: crate::reference::Reference,
    /// Nominal reference.
    pub nominal: crate::reference::Reference,
}

/// Everything a monitor needs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Profile {
    /// Always [`PROFILE_FORMAT`].
    pub format: String,
    /// Always [`PROFILE_VERSION`].
    pub version: u32,
    /// Free-form name (vehicle, date).
    pub name: String,
    /// Free-form provenance (how the references were made).
    #[serde(default)]
    pub provenance: String,
    /// Monitor configuration.
    pub config: MonitorConfig,
    /// Motor layout.
    pub layout: MotorLayout,
    /// One entry per configured signal, in the same order.
    pub references: Vec<ProfileReferences>,
}

#[derive(Deserialize)]
struct Header {
    format: Option<String>,
    version: Option<u32>,
}

impl Profile {
    /// A profile from parts; validates consistency.
    pub fn new(
        name: &str,
        config: MonitorConfig,
        layout: MotorLayout,
        references: Vec<SignalReferences>,
    ) -> Result<Self> {
        let references = config
            .signals
            .iter()
            .zip(references)
            .map(|(s, r)| ProfileReferences {
                signal: s.label(),
                loc: r.loc,
                nominal: r.nominal,
            })
            .collect();
        let p = Profile {
            format: PROFILE_FORMAT.to_string(),
            version: PROFILE_VERSION,
            name: name.to_string(),
            provenance: String::new(),
            config,
            layout,
            references,
        };
        p.validate()?;
        Ok(p)
    }

    /// Checks format, version, config and that references match the signals.
    pub fn validate(&self) -> Result<()> {
        if self.format != PROFILE_FORMAT {
            return Err(Error::Profile(alloc::format!(
                "format is `{}`, expected `{PROFILE_FORMAT}`",
                self.format
            )));
        }
        if self.version != PROFILE_VERSION {
            return Err(Error::Profile(alloc::format!(
                "version {} is not supported (this build writes version {PROFILE_VERSION})",
                self.version
            )));
        }
        self.config.validate()?;
        if self.references.len() != self.config.signals.len() {
            return Err(Error::Profile(alloc::format!(
                "{} reference entries for {} signals",
                self.references.len(),
                self.config.signals.len()
            )));
        }
        for (s, r) in self.config.signals.iter().zip(&self.references) {
            if r.signal != s.label() {
                return Err(Error::Profile(alloc::format!(
                    "reference entry `{}` does not match signal `{}`",
                    r.signal,
                    s.label()
                )));
            }
            r.loc.validate()?;
            r.nominal.validate()?;
        }
        Ok(())
    }

    /// Parses and validates a JSON profile.
    pub fn from_json(text: &str) -> Result<Self> {
        if text.len() > MAX_PROFILE_BYTES {
            return Err(Error::Profile(alloc::format!(
                "document is {} bytes, more than the {MAX_PROFILE_BYTES} allowed",
                text.len()
            )));
        }
        // Read format/version first so a future version gets a clear message, not a
        // confusing field error.
        let header: Header = serde_json::from_str::<Header>(text)
            .map_err(|e| Error::Profile(alloc::format!("not a JSON profile: {e}")))?;
        if header.format.as_deref() != Some(PROFILE_FORMAT) {
            return Err(Error::Profile(alloc::format!(
                "missing or wrong `format` (expected `{PROFILE_FORMAT}`)"
            )));
        }
        let p: Profile = match header.version {
            Some(PROFILE_VERSION) => serde_json::from_str(text),
            Some(PROFILE_VERSION_V1) => {
                let mut doc: serde_json::Value = serde_json::from_str(text)
                    .map_err(|e| Error::Profile(alloc::format!("{e}")))?;
                upgrade_v1(&mut doc)?;
                serde_json::from_value(doc)
            }
            Some(v) => {
                return Err(Error::Profile(alloc::format!(
                    "version {v} is not supported (this build reads versions \
                     {PROFILE_VERSION_V1} and {PROFILE_VERSION})"
                )))
            }
            None => return Err(Error::Profile("missing `version`".to_string())),
        }
        .map_err(|e| Error::Profile(alloc::format!("{e}")))?;
        p.validate()?;
        Ok(p)
    }

    /// How far apart each signal's nominal and LOC references are ([`Separation`]).
    pub fn separation(&self) -> Vec<Separation> {
        self.references
            .iter()
            .map(|r| Separation::measure(&r.signal, &r.loc, &r.nominal))
            .collect()
    }

    /// The measurements, or [`Error::Indistinct`] for the first signal whose nominal
    /// reference has more than [`crate::MAX_NOMINAL_IN_LOC`] of its mass at or above the LOC
    /// reference's lower quartile: such a profile cannot tell nominal flight from LOC.
    pub fn check_separation(&self) -> Result<Vec<Separation>> {
        let all = self.separation();
        match all.iter().find(|s| !s.is_separated()) {
            Some(bad) => Err(bad.error()),
            None => Ok(all),
        }
    }

    /// Pretty JSON (floats in shortest round-trip form).
    pub fn to_json(&self) -> Result<String> {
        serde_json::to_string_pretty(self).map_err(|e| Error::Profile(alloc::format!("{e}")))
    }

    /// The references, unlabelled.
    pub fn signal_references(&self) -> Vec<SignalReferences> {
        self.references
            .iter()
            .map(|r| SignalReferences {
                loc: r.loc.clone(),
                nominal: r.nominal.clone(),
            })
            .collect()
    }

    /// A monitor for this profile.
    pub fn monitor(&self) -> Result<Monitor> {
        Monitor::new(
            self.config.clone(),
            self.layout.clone(),
            self.signal_references(),
        )
    }
}

/// Rewrites a version-1 document as version 2: each signal's `ac1_window` becomes
/// `"indicator": {"kind": "ac1", "window": ...}`. Anything else is left for the strict
/// version-2 parse to judge (so unknown fields are still rejected).
fn upgrade_v1(doc: &mut serde_json::Value) -> Result<()> {
    use serde_json::Value;
    let bad = |what: &str| Error::Profile(alloc::format!("version 1: {what}"));
    if let Some(v) = doc.get_mut("version") {
        *v = Value::from(PROFILE_VERSION);
    }
    let signals = doc
        .get_mut("config")
        .and_then(|c| c.get_mut("signals"))
        .and_then(Value::as_array_mut)
        .ok_or_else(|| bad("missing `config.signals`"))?;
    for (k, s) in signals.iter_mut().enumerate() {
        let obj = s
            .as_object_mut()
            .ok_or_else(|| bad(&alloc::format!("`config.signals[{k}]` is not an object")))?;
        if obj.contains_key("indicator") {
            return Err(bad(&alloc::format!(
                "unknown field `indicator` in `config.signals[{k}]` (indicators are version 2)"
            )));
        }
        let window = obj
            .remove("ac1_window")
            .ok_or_else(|| bad(&alloc::format!("missing `config.signals[{k}].ac1_window`")))?;
        let mut ind = serde_json::Map::new();
        ind.insert("kind".to_string(), Value::from("ac1"));
        ind.insert("window".to_string(), window);
        obj.insert("indicator".to_string(), Value::Object(ind));
    }
    if doc
        .get("config")
        .is_some_and(|c| c.get("forecast_horizons_s").is_some())
    {
        return Err(bad(
            "unknown field `forecast_horizons_s` in `config` (horizons are version 2)",
        ));
    }
    Ok(())
}
