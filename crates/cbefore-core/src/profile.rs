//! Profiles: configuration + motor layout + reference distributions, as a versioned,
//! human-readable JSON document that round-trips bit-exactly (shortest round-trip floats).
//!
//! ```json
//! {"format": "cbefore-profile", "version": 1, "name": "...", "config": {...},
//!  "layout": {...}, "references": [{"signal": "u_p/ma25/ac50", "loc": {...}, "nominal": {...}}]}
//! ```
//! Unknown versions, unknown fields, oversize documents and inconsistent contents are rejected.

use alloc::string::{String, ToString};
use alloc::vec::Vec;
use serde::{Deserialize, Serialize};

use crate::config::MonitorConfig;
use crate::error::{Error, Result};
use crate::layout::MotorLayout;
use crate::monitor::{Monitor, SignalReferences};

/// Value of the `format` field.
pub const PROFILE_FORMAT: &str = "cbefore-profile";
/// The profile version this build reads and writes.
pub const PROFILE_VERSION: u32 = 1;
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
                "version {} is not supported (this build reads version {PROFILE_VERSION})",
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
        match header.version {
            Some(PROFILE_VERSION) => {}
            Some(v) => {
                return Err(Error::Profile(alloc::format!(
                    "version {v} is not supported (this build reads version {PROFILE_VERSION})"
                )))
            }
            None => return Err(Error::Profile("missing `version`".to_string())),
        }
        let p: Profile =
            serde_json::from_str(text).map_err(|e| Error::Profile(alloc::format!("{e}")))?;
        p.validate()?;
        Ok(p)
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
