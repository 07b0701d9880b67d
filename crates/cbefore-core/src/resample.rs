//! Streaming resampler: irregular timestamped rotor-speed vectors -> a uniform grid at the
//! monitor's rate, in the core so that the live daemon and offline replay agree.
//!
//! Rules:
//! * The grid is anchored at the first sample after (re)start: `t_k = t0 + k / rate`, computed
//!   from `k` (no accumulated drift). A grid time within [`GRID_TOLERANCE_S`] after a sample's
//!   time counts as reached by it (so input already on the grid is passed through one to one,
//!   whatever the rounding of its timestamps).
//! * `Linear` interpolates between the two samples around each grid point; `ZeroOrderHold`
//!   takes the latest sample at or before it.
//! * A sample whose time equals the previous one is a duplicate, an earlier one is out of order:
//!   both are dropped and counted.
//! * A jump longer than `max_gap_s` is a gap: nothing is bridged, the grid restarts at the new
//!   sample and the caller restarts the monitor's windows.
//! * The input rate is measured over the last `rate_window_s`; below
//!   `min_rate_fraction * rate_hz` the input is *too slow* and nothing is emitted: interpolating
//!   slow telemetry up to the monitor's rate makes AC1 approach 1 by construction.

use alloc::vec;
use alloc::vec::Vec;
use serde::{Deserialize, Serialize};

use crate::error::{invalid, Error, Result};

/// Interpolation rule.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ResampleMethod {
    /// Linear interpolation between neighbouring samples (default; how the paper's logs and
    /// the real-log statistics were resampled).
    Linear,
    /// Latest sample at or before the grid time.
    ZeroOrderHold,
}

/// Resampler settings.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ResamplerConfig {
    /// Output rate, Hz (the monitor's `sample_rate_hz`).
    pub rate_hz: f64,
    /// Interpolation rule. Default linear.
    pub method: ResampleMethod,
    /// Longest interval bridged, seconds. Min 1/rate, max 10, default 0.05.
    pub max_gap_s: f64,
    /// Least measured input rate, as a fraction of `rate_hz`. (0, 10], default 0.9.
    pub min_rate_fraction: f64,
    /// Trailing window over which the input rate is measured, seconds. [0.1, 10], default 1.
    pub rate_window_s: f64,
}

impl ResamplerConfig {
    /// Defaults at `rate_hz`.
    pub fn new(rate_hz: f64) -> Self {
        Self {
            rate_hz,
            method: ResampleMethod::Linear,
            max_gap_s: 0.05,
            min_rate_fraction: 0.9,
            rate_window_s: 1.0,
        }
    }

    /// Checks every field.
    pub fn validate(&self) -> Result<()> {
        if !(self.rate_hz.is_finite() && (1.0..=100_000.0).contains(&self.rate_hz)) {
            return Err(invalid("resampler.rate_hz", self.rate_hz, "[1, 100000] Hz"));
        }
        let min_gap = 1.0 / self.rate_hz;
        if !(self.max_gap_s.is_finite() && self.max_gap_s >= min_gap && self.max_gap_s <= 10.0) {
            return Err(invalid(
                "resampler.max_gap_s",
                self.max_gap_s,
                "[1/rate_hz, 10] s",
            ));
        }
        if !(self.min_rate_fraction > 0.0 && self.min_rate_fraction <= 10.0) {
            return Err(invalid(
                "resampler.min_rate_fraction",
                self.min_rate_fraction,
                "(0, 10]",
            ));
        }
        if !(self.rate_window_s.is_finite() && (0.1..=10.0).contains(&self.rate_window_s)) {
            return Err(invalid(
                "resampler.rate_window_s",
                self.rate_window_s,
                "[0.1, 10] s",
            ));
        }
        Ok(())
    }
}

/// What happened to one input sample.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PushOutcome {
    /// Used; grid samples may have been emitted.
    Accepted,
    /// Same timestamp as the previous sample: dropped.
    Duplicate,
    /// Earlier than the previous sample: dropped.
    OutOfOrder,
    /// Came after a gap longer than `max_gap_s`: the grid restarted at this sample.
    Gap,
    /// Used, but the measured input rate is too low: nothing emitted.
    TooSlow,
}

/// Counters since construction.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct ResamplerStats {
    /// Samples accepted.
    pub accepted: u64,
    /// Duplicates dropped.
    pub duplicates: u64,
    /// Out-of-order samples dropped.
    pub out_of_order: u64,
    /// Gaps seen.
    pub gaps: u64,
    /// Samples that arrived while the input was too slow.
    pub too_slow: u64,
    /// Grid samples emitted.
    pub emitted: u64,
}

const RATE_RING: usize = 8192;

/// Grid times this close after a sample (1 ns) are emitted at that sample.
pub const GRID_TOLERANCE_S: f64 = 1e-9;

/// The resampler's state. Values per sample: `channels`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Resampler {
    config: ResamplerConfig,
    channels: usize,
    last_t: Option<f64>,
    last_v: Vec<f64>,
    origin_t: f64,
    next_k: u64,
    times: Vec<f64>,
    times_head: usize,
    times_len: usize,
    scratch: Vec<f64>,
    stats: ResamplerStats,
}

impl Resampler {
    /// Resampler for `channels` values per sample.
    pub fn new(config: ResamplerConfig, channels: usize) -> Result<Self> {
        config.validate()?;
        if channels == 0 {
            return Err(invalid("resampler.channels", channels, ">= 1"));
        }
        Ok(Self {
            config,
            channels,
            last_t: None,
            last_v: vec![0.0; channels],
            origin_t: 0.0,
            next_k: 0,
            times: vec![0.0; RATE_RING],
            times_head: 0,
            times_len: 0,
            scratch: vec![0.0; channels],
            stats: ResamplerStats::default(),
        })
    }

    /// The configuration.
    pub fn config(&self) -> &ResamplerConfig {
        &self.config
    }

    /// Counters.
    pub fn stats(&self) -> ResamplerStats {
        self.stats
    }

    /// Time of the last accepted sample.
    pub fn last_time(&self) -> Option<f64> {
        self.last_t
    }

    /// Input rate measured over the trailing window, Hz; `None` until the window has at least
    /// `rate_window_s / 2` of data (too little to judge).
    pub fn measured_rate_hz(&self) -> Option<f64> {
        if self.times_len < 2 {
            return None;
        }
        let first = self.times[self.times_head];
        let last = self.times[(self.times_head + self.times_len - 1) % RATE_RING];
        let span = last - first;
        if span < 0.5 * self.config.rate_window_s {
            return None;
        }
        Some((self.times_len - 1) as f64 / span)
    }

    /// True when the measured rate is known and below the configured minimum.
    pub fn is_too_slow(&self) -> bool {
        matches!(self.measured_rate_hz(), Some(r) if r < self.config.min_rate_fraction * self.config.rate_hz)
    }

    /// True when no sample arrived for longer than `max_gap_s` before `now_s`.
    pub fn gap_pending(&self, now_s: f64) -> bool {
        matches!(self.last_t, Some(t) if now_s - t > self.config.max_gap_s)
    }

    fn record_time(&mut self, t: f64) {
        if self.times_len == RATE_RING {
            self.times_head = (self.times_head + 1) % RATE_RING;
            self.times_len -= 1;
        }
        self.times[(self.times_head + self.times_len) % RATE_RING] = t;
        self.times_len += 1;
        while self.times_len > 1 && t - self.times[self.times_head] > self.config.rate_window_s {
            self.times_head = (self.times_head + 1) % RATE_RING;
            self.times_len -= 1;
        }
    }

    fn restart_at(&mut self, t: f64, v: &[f64]) {
        self.origin_t = t;
        self.next_k = 0;
        self.last_t = Some(t);
        self.last_v.copy_from_slice(v);
    }

    /// Forgets everything but the counters.
    pub fn reset(&mut self) {
        self.last_t = None;
        self.next_k = 0;
        self.times_len = 0;
        self.times_head = 0;
    }

    /// Feeds one sample; `emit(t_grid, values)` is called for each grid sample it completes.
    /// Non-finite values are passed through (the monitor degrades on them); a non-finite
    /// time or a wrong value count is an error and changes nothing.
    pub fn push(
        &mut self,
        t: f64,
        values: &[f64],
        mut emit: impl FnMut(f64, &[f64]),
    ) -> Result<PushOutcome> {
        if !t.is_finite() {
            return Err(Error::Time(alloc::format!("timestamp {t} is not finite")));
        }
        if values.len() != self.channels {
            return Err(invalid(
                "resampler.values",
                values.len(),
                &alloc::format!("{} values per sample", self.channels),
            ));
        }
        let dt_grid = 1.0 / self.config.rate_hz;
        let Some(t0) = self.last_t else {
            self.stats.accepted += 1;
            self.record_time(t);
            self.restart_at(t, values);
            return Ok(self.emit_first(values, &mut emit));
        };
        if t == t0 {
            self.stats.duplicates += 1;
            return Ok(PushOutcome::Duplicate);
        }
        if t < t0 {
            self.stats.out_of_order += 1;
            return Ok(PushOutcome::OutOfOrder);
        }
        self.stats.accepted += 1;
        if t - t0 > self.config.max_gap_s {
            self.stats.gaps += 1;
            self.times_len = 0;
            self.times_head = 0;
            self.record_time(t);
            self.restart_at(t, values);
            self.emit_first(values, &mut emit);
            return Ok(PushOutcome::Gap);
        }
        self.record_time(t);
        let too_slow = self.is_too_slow();
        loop {
            let tg = self.origin_t + self.next_k as f64 * dt_grid;
            if tg > t + GRID_TOLERANCE_S {
                break;
            }
            if !too_slow {
                match self.config.method {
                    ResampleMethod::Linear => {
                        let a = ((tg - t0) / (t - t0)).min(1.0);
                        for (s, (&v0, &v1)) in
                            self.scratch.iter_mut().zip(self.last_v.iter().zip(values))
                        {
                            *s = v0 + a * (v1 - v0);
                        }
                    }
                    ResampleMethod::ZeroOrderHold => {
                        let src = if tg >= t { values } else { &self.last_v };
                        self.scratch.copy_from_slice(src);
                    }
                }
                self.stats.emitted += 1;
                emit(tg, &self.scratch);
            }
            self.next_k += 1;
        }
        self.last_t = Some(t);
        self.last_v.copy_from_slice(values);
        if too_slow {
            self.stats.too_slow += 1;
            Ok(PushOutcome::TooSlow)
        } else {
            Ok(PushOutcome::Accepted)
        }
    }

    fn emit_first(&mut self, values: &[f64], emit: &mut impl FnMut(f64, &[f64])) -> PushOutcome {
        self.stats.emitted += 1;
        self.next_k = 1;
        emit(self.origin_t, values);
        PushOutcome::Accepted
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use alloc::vec::Vec;

    fn collect(r: &mut Resampler, t: f64, v: &[f64]) -> (PushOutcome, Vec<(f64, f64)>) {
        let mut out = Vec::new();
        let o = r.push(t, v, |tg, x| out.push((tg, x[0]))).unwrap();
        (o, out)
    }

    #[test]
    fn linear_hand_computed() {
        let mut c = ResamplerConfig::new(10.0);
        c.rate_window_s = 10.0;
        c.max_gap_s = 0.2;
        let mut r = Resampler::new(c, 1).unwrap();
        assert_eq!(collect(&mut r, 0.0, &[0.0]).1, vec![(0.0, 0.0)]);
        // 0.1 and 0.2 are grid points before 0.25.
        let (_, out) = collect(&mut r, 0.025, &[1.0]);
        assert!(out.is_empty());
        let (_, out) = collect(&mut r, 0.125, &[2.0]);
        assert_eq!(out.len(), 1);
        assert!((out[0].0 - 0.1).abs() < 1e-15 && (out[0].1 - 1.75).abs() < 1e-12);
        assert_eq!(collect(&mut r, 0.125, &[9.0]).0, PushOutcome::Duplicate);
        assert_eq!(collect(&mut r, 0.1, &[9.0]).0, PushOutcome::OutOfOrder);
        assert_eq!(collect(&mut r, 0.5, &[9.0]).0, PushOutcome::Gap);
        let s = r.stats();
        assert_eq!((s.duplicates, s.out_of_order, s.gaps), (1, 1, 1));
    }

    #[test]
    fn slow_input_is_refused_not_upsampled() {
        // 50 Hz telemetry into a 500 Hz monitor.
        let mut c = ResamplerConfig::new(500.0);
        c.max_gap_s = 0.1;
        let mut r = Resampler::new(c, 1).unwrap();
        let mut emitted_late = 0;
        let mut last = PushOutcome::Accepted;
        for k in 0..200 {
            let t = k as f64 * 0.02;
            let (o, out) = collect(&mut r, t, &[k as f64]);
            if t > 0.6 {
                emitted_late += out.len();
            }
            last = o;
        }
        assert_eq!(last, PushOutcome::TooSlow);
        assert_eq!(emitted_late, 0);
        assert!((r.measured_rate_hz().unwrap() - 50.0).abs() < 1e-6);
    }

    #[test]
    fn fast_input_decimates_with_zoh() {
        let mut c = ResamplerConfig::new(500.0);
        c.method = ResampleMethod::ZeroOrderHold;
        let mut r = Resampler::new(c, 1).unwrap();
        let mut n = 0;
        for k in 0..1017 {
            let t = k as f64 / 1017.0;
            let (o, out) = collect(&mut r, t, &[k as f64]);
            assert_eq!(o, PushOutcome::Accepted);
            for (tg, v) in out {
                // the held value is the latest input at or before tg
                assert!(v / 1017.0 <= tg + 1e-12);
                n += 1;
            }
        }
        assert_eq!(n, 500);
    }

    #[test]
    fn bad_time_is_an_error() {
        let mut r = Resampler::new(ResamplerConfig::new(500.0), 2).unwrap();
        assert!(r.push(f64::NAN, &[1.0, 2.0], |_, _| {}).is_err());
        assert!(r.push(0.0, &[1.0], |_, _| {}).is_err());
    }
}
