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
use crate::indicator::Indicator;
use crate::layout::Axis;
use crate::oscillation::OscillationConfig;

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

/// One early-warning signal `E_k`: an indicator ([`Indicator`]: AC1, the paper's, or the AR(2)
/// root modulus) of one detrended rotor-speed difference.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EwsSpec {
    /// Which rotor-speed difference (or the collective `u_t`).
    pub signal: Axis,
    /// Moving-average detrend window `W`, samples (>= 1).
    pub detrend_window: usize,
    /// The indicator computed from the detrended signal.
    pub indicator: Indicator,
}

impl EwsSpec {
    /// The paper's kind of signal: AC1 over `ac1_window` samples of the signal detrended over
    /// `detrend_window` samples.
    pub fn ac1(signal: Axis, detrend_window: usize, ac1_window: usize) -> Self {
        Self {
            signal,
            detrend_window,
            indicator: Indicator::Ac1 { window: ac1_window },
        }
    }

    /// Name such as `u_q/ma25/ac50` (AC1, as in version-1 profiles) or `u_q/ma25/ar625l5`.
    pub fn label(&self) -> alloc::string::String {
        alloc::format!(
            "{}/ma{}/{}",
            self.signal.name(),
            self.detrend_window,
            self.indicator.label()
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
    /// Forecast horizon of each detector window, seconds: how long before LOC window `w`
    /// is expected to detect it (the time its forecast stays active). One per detector
    /// window, each in [0, 200] s, the largest window's exactly 0 (its detection is LOC now).
    /// Absent (the default, and the paper's): `(D_d - D_w) / sample_rate_hz`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub forecast_horizons_s: Option<Vec<f64>>,
    /// The bounded-oscillation advisory ([`crate::oscillation`]). Absent: the defaults (a
    /// profile with the defaults leaves it out, so older profiles read and write unchanged).
    #[serde(default, skip_serializing_if = "OscillationConfig::is_default")]
    pub oscillation: OscillationConfig,
}

fn paper_signals(ma: usize, ac: usize) -> Vec<EwsSpec> {
    [Axis::Roll, Axis::Pitch, Axis::Yaw]
        .iter()
        .map(|&signal| EwsSpec::ac1(signal, ma, ac))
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
            forecast_horizons_s: None,
            oscillation: OscillationConfig::default(),
        })
    }

    /// The same configuration at another sample rate: every window keeps its duration
    /// (rounded to whole samples, kept >= its minimum and strictly increasing); forecast
    /// horizons are in seconds and stay as they are.
    pub fn at_rate(&self, rate_hz: f64) -> Result<Self> {
        let mut c = self.clone();
        let scale = rate_hz / self.sample_rate_hz;
        let sc = |v: usize, min: usize| ((libm::round(v as f64 * scale)) as usize).max(min);
        c.sample_rate_hz = rate_hz;
        for s in c.signals.iter_mut() {
            s.detrend_window = sc(s.detrend_window, 1);
            s.indicator = s.indicator.scaled(scale);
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
            s.indicator
                .validate(&alloc::format!("signals[{k}].indicator"))?;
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
        self.oscillation.validate()?;
        if let Some(h) = &self.forecast_horizons_s {
            let ok = h.len() == w.len()
                && h.iter().all(|&v| {
                    v.is_finite()
                        && (0.0..=200.0).contains(&v)
                        && libm::round(v * r) <= MAX_WINDOW as f64
                })
                && h[h.len() - 1] == 0.0;
            if !ok {
                return Err(invalid(
                    "forecast_horizons_s",
                    alloc::format!("{h:?}"),
                    &alloc::format!(
                        "{} values (one per detector window) in [0, 200] s and <= 100000 \
                         samples, the last exactly 0",
                        w.len()
                    ),
                ));
            }
        }
        Ok(())
    }

    /// Forecast horizon of each small detector window (all but the largest), samples: the
    /// configured [`MonitorConfig::forecast_horizons_s`] rounded to whole samples, or the
    /// paper's `D_d - D_w`.
    pub fn horizon_samples(&self) -> Vec<u64> {
        let w = &self.detector_windows;
        let big = w[w.len() - 1];
        match &self.forecast_horizons_s {
            Some(h) => h[..w.len() - 1]
                .iter()
                .map(|&s| libm::round(s * self.sample_rate_hz) as u64)
                .collect(),
            None => w[..w.len() - 1].iter().map(|&d| (big - d) as u64).collect(),
        }
    }

    /// Warming-up samples after (re)activation: the index (from 0 at activation) of the first
    /// sample at which every detector can have an output. A detector reports once its window
    /// saw D values and at least `ceil(min_valid_fraction * D)` of them are finite; the first
    /// `W + W_E - 2` values of `E_k` are NaN (detrend and indicator window `W_E` filling).
    pub fn warmup_samples(&self) -> usize {
        let nan_lead = self
            .signals
            .iter()
            .map(|s| s.detrend_window + s.indicator.window() - 2)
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
        assert_eq!(s.signals[2], EwsSpec::ac1(Axis::Yaw, 8, 25));
        // Every preset is the paper's: AC1 on u_p, u_q, u_r, the paper's forecast horizons.
        for p in PRESETS {
            let c = MonitorConfig::preset(p).unwrap();
            let axes: Vec<Axis> = c.signals.iter().map(|s| s.signal).collect();
            assert_eq!(axes, [Axis::Roll, Axis::Pitch, Axis::Yaw]);
            assert!(c
                .signals
                .iter()
                .all(|s| matches!(s.indicator, Indicator::Ac1 { .. })));
            assert_eq!(c.forecast_horizons_s, None);
        }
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
        assert_eq!(c.signals[0], EwsSpec::ac1(Axis::Roll, 10, 20));
    }

    #[test]
    fn forecast_horizons_default_to_the_paper_and_are_validated() {
        let mut c = MonitorConfig::preset("cinego").unwrap();
        assert_eq!(c.horizon_samples(), [600, 250]);
        c.forecast_horizons_s = Some(vec![0.8, 0.3, 0.0]);
        c.validate().unwrap();
        assert_eq!(c.horizon_samples(), [400, 150]);
        assert_eq!(c.at_rate(200.0).unwrap().horizon_samples(), [160, 60]);
        for bad in [
            vec![0.8, 0.3],
            vec![0.8, 0.3, 0.1],
            vec![-0.1, 0.3, 0.0],
            vec![f64::NAN, 0.3, 0.0],
            vec![201.0, 0.3, 0.0],
        ] {
            c.forecast_horizons_s = Some(bad.clone());
            let e = alloc::format!("{}", c.validate().unwrap_err());
            assert!(e.contains("forecast_horizons_s"), "{bad:?}: {e}");
        }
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
        c.signals[1].indicator = Indicator::Ac1 { window: 2 };
        assert!(
            alloc::format!("{}", c.validate().unwrap_err()).contains("signals[1].indicator.window")
        );
        let mut c = MonitorConfig::preset("cinego").unwrap();
        c.detector_windows = vec![500, 150, 750];
        assert!(c.validate().is_err());
        let mut c = MonitorConfig::preset("cinego").unwrap();
        c.sample_rate_hz = f64::NAN;
        assert!(c.validate().is_err());
    }
}
