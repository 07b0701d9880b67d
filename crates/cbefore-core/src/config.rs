//! Monitor configuration with the paper's presets (Table 3), validated once at construction.
//!
//! All window sizes are in samples at [`MonitorConfig::sample_rate_hz`]; [`MonitorConfig::at_rate`]
//! rescales a preset to another telemetry rate keeping the windows' durations (ArduPilot streams
//! ESC telemetry at <= 200 Hz over MAVLink, not the paper's 500 Hz).

use alloc::string::ToString;
use alloc::vec;
use alloc::vec::Vec;
use serde::{Deserialize, Serialize};

use crate::error::{invalid, Error, Result};
use crate::layout::Axis;

/// Largest window of any kind, samples (200 s at 500 Hz).
pub const MAX_WINDOW: usize = 100_000;
/// Largest total detector storage, `K * sum(D)` samples (bounds memory at ~100 MB).
pub const MAX_DETECTOR_SAMPLES: usize = 2_000_000;
/// Most early-warning signals a configuration may stack.
pub const MAX_SIGNALS: usize = 32;
/// Most detector windows (cascade levels).
pub const MAX_DETECTOR_WINDOWS: usize = 16;
/// Default least fraction of finite `E_k` values in a detector window for an output.
pub const DEFAULT_MIN_VALID_FRACTION: f64 = 0.5;

/// Names accepted by [`MonitorConfig::preset`].
pub const PRESETS: &[&str] = &["cinego", "datacan75", "damselfly"];

/// One early-warning signal `E_k`: AC1 of one detrended rotor-speed difference.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct EwsSpec {
    /// Which rotor-speed difference.
    pub signal: Axis,
    /// Moving-average detrend window `W`, samples (>= 1).
    pub detrend_window: usize,
    /// AC1 window `W_AC`, samples (>= 3).
    pub ac1_window: usize,
}

impl EwsSpec {
    /// Name such as `u_q/ma25/ac50`.
    pub fn label(&self) -> alloc::string::String {
        alloc::format!(
            "{}/ma{}/ac{}",
            self.signal.name(),
            self.detrend_window,
            self.ac1_window
        )
    }
}

/// When the monitor is active: flying, not idle/disarmed/spinning up (PX4 FailureDetector
/// style: a level, a time, "0 disables").
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ActivityGateConfig {
    /// Mean absolute rotor speed (input units) at or above which the vehicle counts as flying.
    /// Min 0, default 0 (disables the speed rule: always flying unless disarmed).
    pub idle_speed: f64,
    /// Time the flying condition must hold before the monitor (re)starts its windows, seconds.
    /// Min 0, max 60, default 1.0 (skips spin-up and take-off transients).
    pub settle_time_s: f64,
    /// Honour the caller's armed flag: `armed = false` makes the monitor inactive; `None`
    /// (unknown) falls back to the speed rule. Default true.
    pub use_armed_flag: bool,
}

impl Default for ActivityGateConfig {
    fn default() -> Self {
        Self {
            idle_speed: 0.0,
            settle_time_s: 1.0,
            use_armed_flag: true,
        }
    }
}

/// Full configuration of a [`crate::Monitor`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MonitorConfig {
    /// Uniform sample rate of the rotor speeds, Hz (1..=100000; paper: 500).
    pub sample_rate_hz: f64,
    /// The early-warning signals (K of them; paper: u_p, u_q, u_r).
    pub signals: Vec<EwsSpec>,
    /// Detector windows `D_1 < ... < D_d`, samples (d >= 2).
    pub detector_windows: Vec<usize>,
    /// Detection threshold `lambda` in [0, 1].
    pub threshold: f64,
    /// Least fraction of finite `E_k` values in a detector window for it to have an output,
    /// (0, 1], default 0.5.
    pub min_valid_fraction: f64,
    /// Activity gate.
    pub gate: ActivityGateConfig,
}

fn paper_signals(ma: usize, ac: usize) -> Vec<EwsSpec> {
    [Axis::Roll, Axis::Pitch, Axis::Yaw]
        .iter()
        .map(|&signal| EwsSpec {
            signal,
            detrend_window: ma,
            ac1_window: ac,
        })
        .collect()
}

impl MonitorConfig {
    /// A preset of the paper's Table 3 at 500 Hz: `cinego` (MA 25, AC1 50, [150, 500, 750],
    /// lambda 0.88), `datacan75` (MA 10, AC1 50, [200, 500, 750], 0.89), `damselfly`
    /// (MA 8, AC1 25, CineGo detectors).
    pub fn preset(name: &str) -> Result<Self> {
        let (ma, ac, windows, threshold) = match name {
            "cinego" => (25, 50, vec![150, 500, 750], 0.88),
            "datacan75" => (10, 50, vec![200, 500, 750], 0.89),
            "damselfly" => (8, 25, vec![150, 500, 750], 0.88),
            _ => {
                return Err(Error::UnknownName {
                    kind: "preset",
                    name: name.to_string(),
                    known: PRESETS.join(", "),
                })
            }
        };
        Ok(Self {
            sample_rate_hz: 500.0,
            signals: paper_signals(ma, ac),
            detector_windows: windows,
            threshold,
            min_valid_fraction: DEFAULT_MIN_VALID_FRACTION,
            gate: ActivityGateConfig::default(),
        })
    }

    /// The same configuration at another sample rate: every window keeps its duration
    /// (rounded to whole samples, kept >= its minimum and strictly increasing).
    pub fn at_rate(&self, rate_hz: f64) -> Result<Self> {
        let mut c = self.clone();
        let scale = rate_hz / self.sample_rate_hz;
        let sc = |v: usize, min: usize| ((libm::round(v as f64 * scale)) as usize).max(min);
        c.sample_rate_hz = rate_hz;
        for s in c.signals.iter_mut() {
            s.detrend_window = sc(s.detrend_window, 1);
            s.ac1_window = sc(s.ac1_window, 3);
        }
        let mut prev = 0usize;
        for w in c.detector_windows.iter_mut() {
            *w = sc(*w, prev + 1);
            prev = *w;
        }
        c.validate()?;
        Ok(c)
    }

    /// Checks every field; the error names the field and its allowed range.
    pub fn validate(&self) -> Result<()> {
        let r = self.sample_rate_hz;
        if !(r.is_finite() && (1.0..=100_000.0).contains(&r)) {
            return Err(invalid("sample_rate_hz", r, "[1, 100000] Hz"));
        }
        if self.signals.is_empty() || self.signals.len() > MAX_SIGNALS {
            return Err(invalid(
                "signals",
                self.signals.len(),
                &alloc::format!("1..={MAX_SIGNALS} signals"),
            ));
        }
        for (k, s) in self.signals.iter().enumerate() {
            if s.detrend_window == 0 || s.detrend_window > MAX_WINDOW {
                return Err(invalid(
                    &alloc::format!("signals[{k}].detrend_window"),
                    s.detrend_window,
                    "1..=100000 samples",
                ));
            }
            if s.ac1_window < 3 || s.ac1_window > MAX_WINDOW {
                return Err(invalid(
                    &alloc::format!("signals[{k}].ac1_window"),
                    s.ac1_window,
                    "3..=100000 samples",
                ));
            }
        }
        let w = &self.detector_windows;
        if w.len() < 2 || w.len() > MAX_DETECTOR_WINDOWS {
            return Err(invalid(
                "detector_windows",
                alloc::format!("{w:?}"),
                &alloc::format!("2..={MAX_DETECTOR_WINDOWS} window sizes"),
            ));
        }
        if w[0] == 0 || w.windows(2).any(|p| p[0] >= p[1]) || w[w.len() - 1] > MAX_WINDOW {
            return Err(invalid(
                "detector_windows",
                alloc::format!("{w:?}"),
                "strictly increasing sizes in 1..=100000 samples",
            ));
        }
        let storage = self.signals.len().saturating_mul(w.iter().sum::<usize>());
        if storage > MAX_DETECTOR_SAMPLES {
            return Err(invalid(
                "detector_windows",
                alloc::format!("{w:?} x {} signals = {storage} samples", self.signals.len()),
                "signals x sum(detector_windows) <= 2000000",
            ));
        }
        if !(0.0..=1.0).contains(&self.threshold) {
            return Err(invalid("threshold", self.threshold, "[0, 1]"));
        }
        let f = self.min_valid_fraction;
        if !(f > 0.0 && f <= 1.0) {
            return Err(invalid("min_valid_fraction", f, "(0, 1]"));
        }
        let g = &self.gate;
        if !(g.idle_speed.is_finite() && g.idle_speed >= 0.0) {
            return Err(invalid(
                "gate.idle_speed",
                g.idle_speed,
                "finite, >= 0 (0 disables)",
            ));
        }
        if !(g.settle_time_s.is_finite() && (0.0..=60.0).contains(&g.settle_time_s)) {
            return Err(invalid("gate.settle_time_s", g.settle_time_s, "[0, 60] s"));
        }
        Ok(())
    }

    /// Warming-up samples after (re)activation: the index (from 0 at activation) of the first
    /// sample at which every detector can have an output. A detector reports once its window
    /// saw D values and at least `ceil(min_valid_fraction * D)` of them are finite; the first
    /// `W + W_AC - 2` values of `E_k` are NaN (detrend and AC1 filling).
    pub fn warmup_samples(&self) -> usize {
        let nan_lead = self
            .signals
            .iter()
            .map(|s| s.detrend_window + s.ac1_window - 2)
            .max()
            .unwrap_or(0);
        self.detector_windows
            .iter()
            .map(|&d| {
                let min_valid =
                    (libm::ceil(self.min_valid_fraction * d as f64) as usize).clamp(1, d);
                d.max(nan_lead + min_valid) - 1
            })
            .max()
            .unwrap_or(0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn presets_match_table3() {
        let c = MonitorConfig::preset("cinego").unwrap();
        assert_eq!(c.detector_windows, vec![150, 500, 750]);
        assert_eq!(c.threshold, 0.88);
        assert_eq!(c.signals[0].detrend_window, 25);
        let d = MonitorConfig::preset("datacan75").unwrap();
        assert_eq!(
            (
                d.signals[1].detrend_window,
                d.detector_windows[0],
                d.threshold
            ),
            (10, 200, 0.89)
        );
        let s = MonitorConfig::preset("damselfly").unwrap();
        assert_eq!(
            (s.signals[2].detrend_window, s.signals[2].ac1_window),
            (8, 25)
        );
        for p in PRESETS {
            MonitorConfig::preset(p).unwrap().validate().unwrap();
        }
        assert!(MonitorConfig::preset("x").is_err());
    }

    #[test]
    fn at_rate_keeps_durations() {
        let c = MonitorConfig::preset("cinego")
            .unwrap()
            .at_rate(200.0)
            .unwrap();
        assert_eq!(c.detector_windows, vec![60, 200, 300]);
        assert_eq!(
            (c.signals[0].detrend_window, c.signals[0].ac1_window),
            (10, 20)
        );
    }

    #[test]
    fn warmup_accounts_for_min_valid_fraction() {
        let mut c = MonitorConfig::preset("cinego").unwrap();
        assert_eq!(c.warmup_samples(), 749); // window full after 750; 677 finite >= 375
        c.min_valid_fraction = 1.0;
        assert_eq!(c.warmup_samples(), 73 + 750 - 1);
    }

    #[test]
    fn validation_names_the_field() {
        let mut c = MonitorConfig::preset("cinego").unwrap();
        c.threshold = 1.2;
        let e = c.validate().unwrap_err();
        assert!(alloc::format!("{e}").contains("threshold"));
        let mut c = MonitorConfig::preset("cinego").unwrap();
        c.signals[1].ac1_window = 2;
        assert!(alloc::format!("{}", c.validate().unwrap_err()).contains("signals[1].ac1_window"));
        let mut c = MonitorConfig::preset("cinego").unwrap();
        c.detector_windows = vec![500, 150, 750];
        assert!(c.validate().is_err());
        let mut c = MonitorConfig::preset("cinego").unwrap();
        c.sample_rate_hz = f64::NAN;
        assert!(c.validate().is_err());
    }
}
