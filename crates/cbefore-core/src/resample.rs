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
//!   sample and the caller restarts the monitor's windows. Two gaps in a row (no normal
//!   interval between them) at an interval rate below `min_rate_fraction * rate_hz` are a
//!   stream slower than `1 / max_gap_s` (e.g. 4 Hz telemetry), not an interruption: too slow.
//! * *Too slow* input is refused, never upsampled: interpolated samples are averages of their
//!   neighbours and raise AC1, the quantity the detectors watch (at 500 Hz, i.i.d. loss of
//!   15 % already causes false alarms on the simulator: `benches/loss_tolerance.py`). Two
//!   estimates of the input rate, PX4-FailureDetector style (trip fast, clear slowly):
//!   - *sustained*: over the last `rate_window_s` (1 s), below `min_rate_fraction` (0.9);
//!   - *drop*: over the last `drop_window_s` (0.1 s), below `drop_rate_fraction` (0.75), so
//!     that a rate drop to <= 375 Hz of 500 Hz is refused within 100 ms, while random loss of
//!     5 % (47.5 +- 1.5 samples per 50) or a burst of 10 lost samples never trips it.
//!
//!   Either trips the state at once; it clears only after both estimates have stayed at or
//!   above `resume_rate_fraction` (0.92) and `drop_rate_fraction` for `resume_hold_s` (0.5 s),
//!   so a stream at the threshold does not flap (each entry restarts the monitor's windows).
//!   While too slow nothing is emitted, and a gap does not end it (the estimates restart and
//!   the resume rule must hold again on fresh data).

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
    /// Short trailing window that catches a rate drop quickly, seconds.
    /// [0.02, `rate_window_s`], default 0.1.
    #[serde(default = "default_drop_window_s")]
    pub drop_window_s: f64,
    /// Least rate over `drop_window_s`, as a fraction of `rate_hz`.
    /// (0, `min_rate_fraction`], default 0.75.
    #[serde(default = "default_drop_rate_fraction")]
    pub drop_rate_fraction: f64,
    /// Rate over `rate_window_s` needed to leave the too-slow state, as a fraction of
    /// `rate_hz`. [`min_rate_fraction`, 10], default 0.92.
    #[serde(default = "default_resume_rate_fraction")]
    pub resume_rate_fraction: f64,
    /// How long both rates must stay acceptable before the too-slow state clears, seconds.
    /// [0, 10], default 0.5.
    #[serde(default = "default_resume_hold_s")]
    pub resume_hold_s: f64,
}

fn default_drop_window_s() -> f64 {
    0.1
}
fn default_drop_rate_fraction() -> f64 {
    0.75
}
fn default_resume_rate_fraction() -> f64 {
    0.92
}
fn default_resume_hold_s() -> f64 {
    0.5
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
            drop_window_s: default_drop_window_s(),
            drop_rate_fraction: default_drop_rate_fraction(),
            resume_rate_fraction: default_resume_rate_fraction(),
            resume_hold_s: default_resume_hold_s(),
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
        let w = self.drop_window_s;
        if !(w.is_finite() && w >= 0.02 && w <= self.rate_window_s) {
            return Err(invalid(
                "resampler.drop_window_s",
                w,
                "[0.02, rate_window_s] s",
            ));
        }
        let f = self.drop_rate_fraction;
        if !(f > 0.0 && f <= self.min_rate_fraction) {
            return Err(invalid(
                "resampler.drop_rate_fraction",
                f,
                "(0, min_rate_fraction]",
            ));
        }
        let f = self.resume_rate_fraction;
        if !(f >= self.min_rate_fraction && f <= 10.0) {
            return Err(invalid(
                "resampler.resume_rate_fraction",
                f,
                "[min_rate_fraction, 10]",
            ));
        }
        if !(self.resume_hold_s.is_finite() && (0.0..=10.0).contains(&self.resume_hold_s)) {
            return Err(invalid(
                "resampler.resume_hold_s",
                self.resume_hold_s,
                "[0, 10] s",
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
    /// (Stream only) The row's rotor speeds are unusable (non-finite or negative): dropped
    /// before the resampler and counted ([`crate::StreamMonitor::push`]).
    Invalid,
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

/// How one arrival time relates to the previous one ([`RateMeter::arrive`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Arrival {
    /// The first time since construction or reset.
    First,
    /// Later than the previous time by at most `max_gap_s`.
    Next,
    /// Later by more than `max_gap_s`: the rate estimates restarted.
    Gap,
    /// Equal to the previous time: ignored.
    Duplicate,
    /// Earlier than the previous time: ignored.
    OutOfOrder,
}

/// The timing half of the resampler: arrival times, gaps, and the too-slow rule with its
/// hysteresis (module doc). The [`Resampler`] runs one over the samples it uses; the
/// [`crate::StreamMonitor`] runs a second over every row that arrives, to tell a slow stream
/// from a fast one whose rows are unusable.
#[derive(Debug, Clone, PartialEq)]
pub struct RateMeter {
    config: ResamplerConfig,
    last_t: Option<f64>,
    /// Arrival times since the last (re)start, a ring indexed by absolute sample number
    /// modulo its length: `[long_start, rec_end)` lies within `rate_window_s` of the newest,
    /// `[drop_start, rec_end)` within `drop_window_s`.
    times: Vec<f64>,
    rec_end: u64,
    long_start: u64,
    drop_start: u64,
    slow: bool,
    /// While too slow: time since which both rates have been acceptable.
    ok_since: Option<f64>,
    /// The limiting rate when the too-slow state was entered (reported while the estimates
    /// are unknown, e.g. right after a gap).
    tripped_hz: Option<f64>,
    /// The latest arrival came after a gap (no normal interval since).
    after_gap: bool,
}

impl RateMeter {
    /// A meter for a validated `config`; allocates its ring once.
    pub fn new(config: ResamplerConfig) -> Result<Self> {
        config.validate()?;
        Ok(Self {
            config,
            last_t: None,
            times: vec![0.0; RATE_RING],
            rec_end: 0,
            long_start: 0,
            drop_start: 0,
            slow: false,
            ok_since: None,
            tripped_hz: None,
            after_gap: false,
        })
    }

    /// The latest arrival time.
    pub fn last_time(&self) -> Option<f64> {
        self.last_t
    }

    fn time_at(&self, i: u64) -> f64 {
        // RATE_RING is a power of two far below u64::MAX: the index fits in usize.
        self.times[(i % RATE_RING as u64) as usize]
    }

    fn rate_over(&self, start: u64, window_s: f64) -> Option<f64> {
        let n = self.rec_end - start;
        if n < 2 {
            return None;
        }
        let span = self.time_at(self.rec_end - 1) - self.time_at(start);
        if span < 0.5 * window_s {
            return None;
        }
        Some((n - 1) as f64 / span)
    }

    /// Rate over the trailing `rate_window_s`, Hz; `None` until the window has at least
    /// `rate_window_s / 2` of data (too little to judge).
    pub fn measured_rate_hz(&self) -> Option<f64> {
        self.rate_over(self.long_start, self.config.rate_window_s)
    }

    /// Rate over the trailing `drop_window_s`, Hz; `None` until it has half of it.
    pub fn recent_rate_hz(&self) -> Option<f64> {
        self.rate_over(self.drop_start, self.config.drop_window_s)
    }

    /// The lower of the two rate estimates that are known, Hz: the one that explains a
    /// too-slow state. While too slow with neither known (after a gap), the rate it tripped at.
    pub fn limiting_rate_hz(&self) -> Option<f64> {
        match (self.measured_rate_hz(), self.recent_rate_hz()) {
            (Some(a), Some(b)) => Some(a.min(b)),
            (None, None) if self.slow => self.tripped_hz,
            (a, b) => a.or(b),
        }
    }

    /// True while too slow (see the module doc for the rule and its hysteresis).
    pub fn is_too_slow(&self) -> bool {
        self.slow
    }

    /// True when nothing arrived for longer than `max_gap_s` before `now_s`.
    pub fn gap_pending(&self, now_s: f64) -> bool {
        matches!(self.last_t, Some(t) if now_s - t > self.config.max_gap_s)
    }

    /// Records an arrival at finite time `t` and applies the rate rule.
    pub fn arrive(&mut self, t: f64) -> Arrival {
        let Some(t0) = self.last_t else {
            self.record_time(t);
            self.last_t = Some(t);
            return Arrival::First;
        };
        if t == t0 {
            return Arrival::Duplicate;
        }
        if t < t0 {
            return Arrival::OutOfOrder;
        }
        self.last_t = Some(t);
        if t - t0 > self.config.max_gap_s {
            // A gap inside a too-slow episode does not end it (a lossy stream has gaps): the
            // estimates start again and the resume rule must hold on fresh data.
            self.clear_rate_window();
            self.record_time(t);
            // Two gaps in a row with nothing between them: the stream itself is slower than
            // 1 / max_gap_s (e.g. 4 Hz telemetry), not interrupted; refuse it like any other
            // slow stream rather than restarting on every sample.
            let hz = 1.0 / (t - t0);
            if self.after_gap && hz < self.config.min_rate_fraction * self.config.rate_hz {
                if !self.slow {
                    self.tripped_hz = Some(hz);
                }
                self.slow = true;
                self.ok_since = None;
            }
            self.after_gap = true;
            return Arrival::Gap;
        }
        self.after_gap = false;
        self.record_time(t);
        Arrival::Next
    }

    /// Forgets the arrival times (the rate estimates start again); `slow` is kept.
    fn clear_rate_window(&mut self) {
        self.rec_end = 0;
        self.long_start = 0;
        self.drop_start = 0;
        self.ok_since = None;
    }

    fn record_time(&mut self, t: f64) {
        if self.rec_end - self.long_start == RATE_RING as u64 {
            self.long_start += 1;
        }
        let i = (self.rec_end % RATE_RING as u64) as usize;
        self.times[i] = t;
        self.rec_end += 1;
        while self.rec_end - self.long_start > 1
            && t - self.time_at(self.long_start) > self.config.rate_window_s
        {
            self.long_start += 1;
        }
        self.drop_start = self.drop_start.max(self.long_start);
        while self.rec_end - self.drop_start > 1
            && t - self.time_at(self.drop_start) > self.config.drop_window_s
        {
            self.drop_start += 1;
        }
        self.update_slow(t);
    }

    fn update_slow(&mut self, t: f64) {
        let rate = self.config.rate_hz;
        let long = self.measured_rate_hz();
        let recent = self.recent_rate_hz();
        let drop_min = self.config.drop_rate_fraction * rate;
        let trip = matches!(long, Some(r) if r < self.config.min_rate_fraction * rate)
            || matches!(recent, Some(r) if r < drop_min);
        if trip {
            if !self.slow {
                self.tripped_hz = self.limiting_rate_hz();
            }
            self.slow = true;
            self.ok_since = None;
        } else if self.slow {
            // An unknown estimate is not evidence of recovery.
            let good = matches!(long, Some(r) if r >= self.config.resume_rate_fraction * rate)
                && matches!(recent, Some(r) if r >= drop_min);
            if good {
                let since = *self.ok_since.get_or_insert(t);
                if t - since >= self.config.resume_hold_s {
                    self.slow = false;
                    self.ok_since = None;
                }
            } else {
                self.ok_since = None;
            }
        }
    }

    /// Forgets everything (including the too-slow state).
    pub fn reset(&mut self) {
        self.last_t = None;
        self.clear_rate_window();
        self.slow = false;
        self.after_gap = false;
    }
}

/// The resampler's state. Values per sample: `channels`. Not serialisable on purpose: its
/// fields are consistent by construction only (a deserialised one would skip validation).
#[derive(Debug, Clone, PartialEq)]
pub struct Resampler {
    config: ResamplerConfig,
    channels: usize,
    meter: RateMeter,
    last_v: Vec<f64>,
    origin_t: f64,
    next_k: u64,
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
            meter: RateMeter::new(config)?,
            last_v: vec![0.0; channels],
            origin_t: 0.0,
            next_k: 0,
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

    /// The rate meter of the samples used.
    pub fn meter(&self) -> &RateMeter {
        &self.meter
    }

    /// Time of the last accepted sample.
    pub fn last_time(&self) -> Option<f64> {
        self.meter.last_time()
    }

    /// Input rate measured over the trailing `rate_window_s`, Hz; `None` until the window has
    /// at least `rate_window_s / 2` of data (too little to judge).
    pub fn measured_rate_hz(&self) -> Option<f64> {
        self.meter.measured_rate_hz()
    }

    /// Input rate over the trailing `drop_window_s`, Hz; `None` until it has half of it.
    pub fn recent_rate_hz(&self) -> Option<f64> {
        self.meter.recent_rate_hz()
    }

    /// The lower of the two rate estimates that are known, Hz: the one that explains a
    /// too-slow state. While too slow with neither known (after a gap), the rate it tripped at.
    pub fn limiting_rate_hz(&self) -> Option<f64> {
        self.meter.limiting_rate_hz()
    }

    /// True while the input is too slow (see the module doc for the rule and its hysteresis).
    pub fn is_too_slow(&self) -> bool {
        self.meter.is_too_slow()
    }

    /// True when no sample arrived for longer than `max_gap_s` before `now_s`.
    pub fn gap_pending(&self, now_s: f64) -> bool {
        self.meter.gap_pending(now_s)
    }

    fn restart_at(&mut self, t: f64, v: &[f64]) {
        self.origin_t = t;
        self.next_k = 0;
        self.last_v.copy_from_slice(v);
    }

    /// Forgets everything but the counters.
    pub fn reset(&mut self) {
        self.meter.reset();
        self.next_k = 0;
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
        let t0 = self.meter.last_time().unwrap_or(t);
        match self.meter.arrive(t) {
            Arrival::First => {
                self.stats.accepted += 1;
                self.restart_at(t, values);
                return Ok(self.emit_first(values, &mut emit));
            }
            Arrival::Duplicate => {
                self.stats.duplicates += 1;
                return Ok(PushOutcome::Duplicate);
            }
            Arrival::OutOfOrder => {
                self.stats.out_of_order += 1;
                return Ok(PushOutcome::OutOfOrder);
            }
            Arrival::Gap => {
                self.stats.accepted += 1;
                self.stats.gaps += 1;
                self.restart_at(t, values);
                if self.meter.is_too_slow() {
                    self.next_k = 1;
                    self.stats.too_slow += 1;
                } else {
                    self.emit_first(values, &mut emit);
                }
                return Ok(PushOutcome::Gap);
            }
            Arrival::Next => self.stats.accepted += 1,
        }
        let too_slow = self.meter.is_too_slow();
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

    /// Feeds a 500 Hz stream from 0 to `t_end` s, keeping sample `k` when `keep(k, t)`;
    /// returns (time of each too-slow entry, time of each exit).
    fn run_500(t_end: f64, mut keep: impl FnMut(u64, f64) -> bool) -> (Vec<f64>, Vec<f64>) {
        let mut r = Resampler::new(ResamplerConfig::new(500.0), 1).unwrap();
        let (mut enter, mut exit) = (Vec::new(), Vec::new());
        let mut slow = false;
        let mut k = 0u64;
        loop {
            let t = k as f64 / 500.0;
            if t > t_end {
                break;
            }
            if keep(k, t) {
                let o = r.push(t, &[0.0], |_, _| {}).unwrap();
                assert_ne!(o, PushOutcome::Gap, "no gap at t {t}");
                let now_slow = o == PushOutcome::TooSlow;
                if now_slow && !slow {
                    enter.push(t);
                } else if !now_slow && slow {
                    exit.push(t);
                }
                slow = now_slow;
            }
            k += 1;
        }
        (enter, exit)
    }

    /// xorshift64*: a fixed pseudo-random sequence without a dependency.
    fn rng(seed: u64) -> impl FnMut() -> f64 {
        let mut x = seed.max(1);
        move || {
            x ^= x >> 12;
            x ^= x << 25;
            x ^= x >> 27;
            (x.wrapping_mul(0x2545_f491_4f6c_dd1d) >> 11) as f64 / (1u64 << 53) as f64
        }
    }

    #[test]
    fn rate_drop_is_refused_within_100ms_and_clears_after_the_hold() {
        // 500 Hz, then 200 Hz (2 of every 5 samples) from 3 s to 5 s, then 500 Hz again.
        let (enter, exit) = run_500(8.0, |k, t| !(3.0..5.0).contains(&t) || (k * 2) % 5 < 2);
        assert_eq!(enter.len(), 1, "{enter:?}");
        let latency = enter[0] - 3.0;
        // over the 0.1 s drop window: 50 samples fall below 37.5 after 0.25 * 50 / 300 s
        assert!(latency > 0.035 && latency < 0.05, "latency {latency}");
        assert_eq!(exit.len(), 1, "{exit:?}");
        // the 1 s window needs ~(460 - 200) / 300 s to come back, then the 0.5 s hold
        assert!(
            exit[0] > 5.0 + 0.85 + 0.5 && exit[0] < 5.0 + 0.9 + 0.55,
            "{exit:?}"
        );
    }

    #[test]
    fn random_loss_within_tolerance_never_trips() {
        let mut u = rng(7);
        let (enter, _) = run_500(120.0, |k, _| k == 0 || u() >= 0.05);
        assert!(enter.is_empty(), "{enter:?}");
    }

    #[test]
    fn loss_at_the_threshold_does_not_flap() {
        // 10 % loss puts the 1 s rate right at 0.9 x 500 Hz; without the hysteresis
        // (resume at 0.9, no hold) this sequence entered too-slow 302 times in 120 s.
        let mut u = rng(11);
        let (enter, exit) = run_500(120.0, |k, _| k == 0 || u() >= 0.10);
        assert!(!enter.is_empty());
        assert!(enter.len() <= 12, "{} entries in 120 s", enter.len());
        assert!(exit.len() <= enter.len());
    }

    #[test]
    fn sustained_mild_loss_is_refused_by_the_long_window() {
        // 20 % loss rarely trips the drop window (40 +- 3 of 50 samples) but is too slow.
        let mut u = rng(3);
        let (enter, exit) = run_500(10.0, |k, _| k == 0 || u() >= 0.2);
        assert_eq!(enter.len(), 1);
        assert!(enter[0] < 1.0, "{enter:?}");
        assert!(exit.is_empty(), "{exit:?}");
    }

    /// Too-slow entries of a 500 Hz stream that loses sample `k` when `lost(k)`.
    fn trips(cfg: ResamplerConfig, n: u64, mut lost: impl FnMut(u64) -> bool) -> usize {
        let mut r = Resampler::new(cfg, 1).unwrap();
        let (mut count, mut slow) = (0, false);
        for k in 0..n {
            if k > 0 && lost(k) {
                continue;
            }
            let s = r.push(k as f64 / 500.0, &[0.0], |_, _| {}).unwrap() == PushOutcome::TooSlow;
            count += usize::from(s && !slow);
            slow = s;
        }
        count
    }

    /// The measurement behind the default `drop_rate_fraction` (docs/reliability.md F4):
    /// `cargo test -p cbefore-core --release --lib resample -- --ignored --nocapture`.
    #[test]
    #[ignore = "a measurement (prints a table), ~10 s in release"]
    fn rate_check_tradeoff() {
        extern crate std;
        for f in [0.6, 0.75, 0.8] {
            let cfg = ResamplerConfig {
                drop_rate_fraction: f,
                ..ResamplerConfig::new(500.0)
            };
            let iid: Vec<usize> = [0.03, 0.04, 0.05]
                .iter()
                .map(|&p| {
                    let mut u = rng(11 + (p * 1000.0) as u64);
                    trips(cfg, 300_000, |_| u() < p)
                })
                .collect();
            let bursts: Vec<usize> = [10, 15]
                .iter()
                .map(|&b| trips(cfg, 30_000, |k| (250..250 + b).contains(&(k % 500))))
                .collect();
            let lat = |p: f64| {
                let mut v: Vec<f64> = (0..200u64)
                    .filter_map(|trial| {
                        let mut r = Resampler::new(cfg, 1).unwrap();
                        let mut u = rng(1000 + trial);
                        (0..5000u64).find_map(|k| {
                            let t = k as f64 / 500.0;
                            if t >= 3.0 && u() < p {
                                return None;
                            }
                            let o = r.push(t, &[0.0], |_, _| {}).unwrap();
                            (o == PushOutcome::TooSlow).then_some((t - 3.0) * 1e3)
                        })
                    })
                    .collect();
                v.sort_by(f64::total_cmp);
                (v[v.len() / 2], v[v.len() * 95 / 100], v[v.len() - 1])
            };
            let (a, b, c) = lat(0.3);
            let (d, _, e) = lat(0.5);
            std::println!(
                "| {f} | {} / {} / {} trips in 600 s | {} / {} trips in 60 s | {a:.0} / {b:.0} / {c:.0} ms | {d:.0} / {e:.0} ms |",
                iid[0], iid[1], iid[2], bursts[0], bursts[1]
            );
        }
    }

    #[test]
    fn a_gap_inside_a_too_slow_episode_does_not_end_it() {
        // 200 Hz input into a 500 Hz resampler, with a 0.2 s hole at 3 s: the hole is a gap,
        // but the stream is still too slow after it and nothing is emitted.
        let mut r = Resampler::new(ResamplerConfig::new(500.0), 1).unwrap();
        let mut emitted_after = 0;
        let mut outcomes = Vec::new();
        for k in 0..1200u64 {
            let t = k as f64 / 200.0;
            if (3.0..3.2).contains(&t) {
                continue;
            }
            let mut n = 0;
            let o = r.push(t, &[0.0], |_, _| n += 1).unwrap();
            if o == PushOutcome::Gap {
                // the estimates restart; the rate it tripped at (200 Hz) is what explains it
                assert_eq!(r.measured_rate_hz(), None);
                assert!(matches!(r.limiting_rate_hz(), Some(hz) if (150.0..375.0).contains(&hz)));
            }
            if t >= 3.2 {
                emitted_after += n;
                outcomes.push(o);
            }
        }
        assert_eq!(outcomes[0], PushOutcome::Gap);
        assert!(outcomes[1..].iter().all(|&o| o == PushOutcome::TooSlow));
        assert_eq!(emitted_after, 0);
        assert!(r.is_too_slow());
        // a reset does end it
        r.reset();
        assert!(!r.is_too_slow());
    }

    #[test]
    fn two_gaps_in_a_row_are_a_slow_stream() {
        // 10 Hz into 500 Hz (max_gap_s 0.05): a single gap restarts, a second one in a row
        // (no normal interval between) trips too slow at the interval's rate.
        let mut r = Resampler::new(ResamplerConfig::new(500.0), 1).unwrap();
        let outcomes: Vec<PushOutcome> = (0..5)
            .map(|k| collect(&mut r, k as f64 * 0.1, &[0.0]).0)
            .collect();
        assert_eq!(
            outcomes,
            [
                PushOutcome::Accepted,
                PushOutcome::Gap,
                PushOutcome::Gap,
                PushOutcome::Gap,
                PushOutcome::Gap
            ]
        );
        assert!(r.is_too_slow());
        assert!((r.limiting_rate_hz().unwrap() - 10.0).abs() < 1e-9);
        assert_eq!((r.stats().gaps, r.stats().too_slow), (4, 3));
        // a gap, then normal intervals, then another gap: two interruptions, not slow
        let mut r = Resampler::new(ResamplerConfig::new(500.0), 1).unwrap();
        let mut t = 0.0;
        for k in 0..40 {
            t += if k % 20 == 10 { 0.2 } else { 0.002 };
            collect(&mut r, t, &[0.0]);
        }
        assert!(!r.is_too_slow());
        assert_eq!(r.stats().gaps, 2);
    }

    #[test]
    fn new_fields_are_validated() {
        let base = ResamplerConfig::new(500.0);
        let bad = [
            ResamplerConfig {
                drop_window_s: 0.01,
                ..base
            },
            ResamplerConfig {
                drop_window_s: 2.0,
                ..base
            },
            ResamplerConfig {
                drop_rate_fraction: 0.95,
                ..base
            },
            ResamplerConfig {
                drop_rate_fraction: 0.0,
                ..base
            },
            ResamplerConfig {
                resume_rate_fraction: 0.5,
                ..base
            },
            ResamplerConfig {
                resume_hold_s: f64::NAN,
                ..base
            },
            ResamplerConfig {
                resume_hold_s: -1.0,
                ..base
            },
        ];
        for c in bad {
            assert!(c.validate().is_err(), "{c:?}");
        }
        assert!(base.validate().is_ok());
        // configs written before these fields existed still load, with the defaults
        let old = r#"{"rate_hz":500.0,"method":"linear","max_gap_s":0.05,"min_rate_fraction":0.9,"rate_window_s":1.0}"#;
        let c: ResamplerConfig = serde_json::from_str(old).unwrap();
        assert_eq!(c, base);
    }

    #[test]
    fn bad_time_is_an_error() {
        let mut r = Resampler::new(ResamplerConfig::new(500.0), 2).unwrap();
        assert!(r.push(f64::NAN, &[1.0, 2.0], |_, _| {}).is_err());
        assert!(r.push(0.0, &[1.0], |_, _| {}).is_err());
    }
}
