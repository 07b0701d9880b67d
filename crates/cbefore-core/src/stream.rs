//! Timestamped input: input cleaning and a [`Resampler`] in front of a [`Monitor`], the one
//! path that the live daemon and offline replay, calibration and evaluation use. Time is always
//! passed in, never read from a clock.
//!
//! Per row, [`StreamMonitor::push`]:
//! 1. A wrong number of speeds or a non-finite time is an error; nothing changes.
//! 2. The row's time goes to an *arrival* meter (the resampler's rate rule over every row).
//! 3. **Cleaning**: a row with a non-finite or negative rotor speed is dropped
//!    ([`PushOutcome::Invalid`]) and counted ([`StreamStats`]). The resampler bridges it like a
//!    lost sample (within `max_gap_s`), and it counts against the rate rule, because
//!    interpolated samples raise AC1 whatever the reason they are missing.
//! 4. The resampler emits uniform-rate samples into the monitor (too-slow input is refused).
//! 5. The input health ([`InputHealth`]) is updated and its changes reported as
//!    [`InputEvent`]s ([`StreamMonitor::events`]); a gap, or entering a too-slow or
//!    invalid-input spell, restarts the monitor's windows.
//!
//! [`StreamMonitor::status`] is the state a user sees (the monitor's, or `degraded` with the
//! input's reason), and [`StreamMonitor::verdict`] the offline rule for a whole log.

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::monitor::{Monitor, StepOutput};
use crate::resample::{PushOutcome, RateMeter, Resampler, ResamplerConfig, ResamplerStats};
use crate::status::{MonitorState, Reason, Status};

/// Health of the input stream.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum InputHealth {
    /// Nothing received yet.
    NoData,
    /// Samples arrive at a usable rate.
    Ok,
    /// No sample for longer than `max_gap_s` (the windows restart when data resumes).
    Gap,
    /// Measured input rate below the profile's needs: the monitor is not fed.
    TooSlow,
    /// Rows arrive at a usable rate, but so many have unusable rotor speeds (dropped) that the
    /// usable ones are too slow or leave a gap: the monitor is not fed.
    InvalidInput,
}

impl InputHealth {
    /// `no_data`, `ok`, `gap`, `too_slow`, `invalid_input`.
    pub fn name(self) -> &'static str {
        match self {
            InputHealth::NoData => "no_data",
            InputHealth::Ok => "ok",
            InputHealth::Gap => "gap",
            InputHealth::TooSlow => "too_slow",
            InputHealth::InvalidInput => "invalid_input",
        }
    }

    /// True while the monitor is not fed (too slow or invalid input).
    fn refused(self) -> bool {
        matches!(self, InputHealth::TooSlow | InputHealth::InvalidInput)
    }
}

/// A change of the input's health, reported by the push or tick that caused it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum InputEvent {
    /// A gap: nothing bridged, the windows restart.
    Gap,
    /// Entered the too-slow state.
    TooSlow,
    /// Left the too-slow state (the rate resume rule held).
    RateOk,
    /// Entered the invalid-input state.
    InvalidInput,
    /// Left the invalid-input state.
    InputOk,
}

impl InputEvent {
    /// `gap`, `too_slow`, `rate_ok`, `invalid_input`, `input_ok`.
    pub fn name(self) -> &'static str {
        match self {
            InputEvent::Gap => "gap",
            InputEvent::TooSlow => "too_slow",
            InputEvent::RateOk => "rate_ok",
            InputEvent::InvalidInput => "invalid_input",
            InputEvent::InputOk => "input_ok",
        }
    }
}

/// Counters since construction: the resampler's, and the rows dropped by cleaning.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct StreamStats {
    /// The resampler's counters (of the rows that passed cleaning).
    pub resampler: ResamplerStats,
    /// Rows dropped because a rotor speed is NaN or infinite.
    pub non_finite_rows: u64,
    /// Rows dropped because a rotor speed is negative (and none is non-finite).
    pub negative_rows: u64,
}

/// The offline decision about a whole log ([`StreamMonitor::verdict`]).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum LogVerdict {
    /// The log can be used; too-slow or invalid spells, if any, are reported, not refused.
    Usable,
    /// More than [`MAX_TOO_SLOW_FRACTION`] of the samples used arrived while too slow.
    TooSlow {
        /// Mean input rate over the too-slow samples (intervals across gaps left out, unless
        /// every interval is one), Hz.
        rate_hz: f64,
        /// The rate the profile needs (`min_rate_fraction * rate_hz`), Hz.
        required_hz: f64,
    },
    /// No row had usable rotor speeds (or there was no row).
    NoValidRows,
}

/// A log whose too-slow samples are more than this fraction of its samples is refused
/// ([`StreamMonitor::verdict`]): it would be mostly unmonitored, so the user needs a profile
/// for its rate rather than a report of a short usable stretch.
pub const MAX_TOO_SLOW_FRACTION: f64 = 0.5;

/// The events of one push or tick (at most one leave, one gap and one enter).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Events {
    buf: [InputEvent; 3],
    len: usize,
}

impl Events {
    const EMPTY: Events = Events {
        buf: [InputEvent::Gap; 3],
        len: 0,
    };

    fn push(&mut self, e: InputEvent) {
        if let Some(slot) = self.buf.get_mut(self.len) {
            *slot = e;
            self.len += 1;
        }
    }
}

/// Cleaning + resampler + monitor.
#[derive(Debug, Clone, PartialEq)]
pub struct StreamMonitor {
    resampler: Resampler,
    arrivals: RateMeter,
    monitor: Monitor,
    health: InputHealth,
    pending: alloc::vec::Vec<f64>,
    stats: StreamStats,
    events: Events,
    /// Time of the last valid row, or of the first row while none was valid.
    valid_t: Option<f64>,
    /// A gap was reported by `tick` and no valid row came since.
    gap_reported: bool,
    /// Too-slow samples and the time since their predecessors: `[normal, after a gap]`.
    slow_intervals: [u64; 2],
    slow_span_s: [f64; 2],
}

impl StreamMonitor {
    /// Wraps `monitor`; the resampler's rate must equal the monitor's sample rate.
    pub fn new(monitor: Monitor, mut resampler: ResamplerConfig) -> Result<Self> {
        resampler.rate_hz = monitor.config().sample_rate_hz;
        let n = monitor.layout().motor_count();
        Ok(Self {
            resampler: Resampler::new(resampler, n)?,
            arrivals: RateMeter::new(resampler)?,
            monitor,
            health: InputHealth::NoData,
            pending: alloc::vec![0.0; n],
            stats: StreamStats::default(),
            events: Events::EMPTY,
            valid_t: None,
            gap_reported: false,
            slow_intervals: [0; 2],
            slow_span_s: [0.0; 2],
        })
    }

    /// The monitor.
    pub fn monitor(&self) -> &Monitor {
        &self.monitor
    }

    /// The resampler.
    pub fn resampler(&self) -> &Resampler {
        &self.resampler
    }

    /// The meter of every row's arrival (valid or not).
    pub fn arrivals(&self) -> &RateMeter {
        &self.arrivals
    }

    /// Counters.
    pub fn stats(&self) -> StreamStats {
        StreamStats {
            resampler: self.resampler.stats(),
            ..self.stats
        }
    }

    /// Current input health.
    pub fn health(&self) -> InputHealth {
        self.health
    }

    /// The input events of the last [`StreamMonitor::push`] or [`StreamMonitor::tick`].
    pub fn events(&self) -> &[InputEvent] {
        &self.events.buf[..self.events.len]
    }

    /// The rate the profile needs over the sustained window, Hz.
    pub fn required_rate_hz(&self) -> f64 {
        let c = self.resampler.config();
        c.rate_hz * c.min_rate_fraction
    }

    /// The state to show now: `degraded` with the input's reason while the input is unusable
    /// (gap, too slow, invalid), `inactive`/`no_data` before any row, else the monitor's last
    /// output state and reason.
    pub fn status(&self) -> Status {
        let (state, reason) = match self.health {
            InputHealth::NoData => (MonitorState::Inactive, Reason::NoData),
            InputHealth::Gap => (MonitorState::Degraded, Reason::Gap),
            InputHealth::TooSlow => (MonitorState::Degraded, Reason::TooSlow),
            InputHealth::InvalidInput => (MonitorState::Degraded, Reason::InvalidInput),
            InputHealth::Ok => {
                let o = self.monitor.output();
                (o.state, o.reason)
            }
        };
        Status { state, reason }
    }

    /// The offline rule for a whole log pushed through this stream: refuse it as too slow when
    /// more than [`MAX_TOO_SLOW_FRACTION`] of the samples used arrived while too slow (the
    /// resampler's own rule decided each), or when no row was usable.
    pub fn verdict(&self) -> LogVerdict {
        let s = self.resampler.stats();
        if s.accepted == 0 {
            return LogVerdict::NoValidRows;
        }
        if s.too_slow as f64 > MAX_TOO_SLOW_FRACTION * s.accepted as f64 {
            // The intervals between too-slow samples; those across gaps only when there are
            // no others (a stream slower than 1 / max_gap_s), so a hole does not lower it.
            let k = usize::from(self.slow_intervals[0] == 0);
            let rate_hz = if self.slow_span_s[k] > 0.0 {
                self.slow_intervals[k] as f64 / self.slow_span_s[k]
            } else {
                self.resampler.limiting_rate_hz().unwrap_or(f64::NAN)
            };
            return LogVerdict::TooSlow {
                rate_hz,
                required_hz: self.required_rate_hz(),
            };
        }
        LogVerdict::Usable
    }

    /// Sets the vehicle's tilt `max(|roll|, |pitch|)`, deg (NaN unknown) for the rows pushed
    /// next ([`Monitor::set_tilt`]: the oscillation advisory needs it).
    pub fn set_tilt(&mut self, tilt_deg: f64) {
        self.monitor.set_tilt(tilt_deg);
    }

    /// Feeds one telemetry row at time `t_s`; `on_output(t_grid, output)` is called for every
    /// uniform-rate sample the monitor processes. See the module doc for the steps.
    pub fn push(
        &mut self,
        t_s: f64,
        speeds: &[f64],
        armed: Option<bool>,
        mut on_output: impl FnMut(f64, &StepOutput),
    ) -> Result<PushOutcome> {
        // Validate before touching any state.
        if speeds.len() != self.monitor.layout().motor_count() {
            self.monitor.step(speeds, armed)?;
        }
        if !t_s.is_finite() {
            return Err(Error::Time(alloc::format!("timestamp {t_s} is not finite")));
        }
        self.events = Events::EMPTY;
        let old = self.health;
        self.arrivals.arrive(t_s);
        if self.valid_t.is_none() {
            self.valid_t = Some(t_s);
        }
        let non_finite = speeds.iter().any(|v| !v.is_finite());
        if non_finite || speeds.iter().any(|&v| v < 0.0) {
            if non_finite {
                self.stats.non_finite_rows += 1;
            } else {
                self.stats.negative_rows += 1;
            }
            let starved =
                matches!(self.valid_t, Some(v) if t_s - v > self.resampler.config().max_gap_s);
            let new = if self.resampler.is_too_slow() {
                self.refused_health()
            } else if starved {
                InputHealth::InvalidInput
            } else {
                old
            };
            self.transition(old, new, false);
            return Ok(PushOutcome::Invalid);
        }
        let t_prev = self.resampler.last_time();
        let slow_before = self.resampler.stats().too_slow;
        let monitor = &mut self.monitor;
        let pending = &mut self.pending;
        let mut err = None;
        let outcome = self.resampler.push(t_s, speeds, |tg, v| {
            pending.copy_from_slice(v);
            match monitor.step(pending, armed) {
                Ok(out) => on_output(tg, out),
                Err(e) => err = Some(e),
            }
        });
        if let Some(e) = err {
            return Err(e);
        }
        let outcome = outcome?;
        if self.resampler.stats().too_slow > slow_before {
            if let Some(t0) = t_prev {
                let k = usize::from(outcome == PushOutcome::Gap);
                self.slow_intervals[k] += 1;
                self.slow_span_s[k] += t_s - t0;
            }
        }
        if matches!(outcome, PushOutcome::Duplicate | PushOutcome::OutOfOrder) {
            return Ok(outcome);
        }
        self.valid_t = Some(t_s);
        // The first sample after a gap was already fed; the restart in `transition` keeps
        // windows from spanning the gap. A gap `tick` already reported is not reported again.
        let gap = outcome == PushOutcome::Gap && !self.gap_reported;
        self.gap_reported = false;
        let new = if self.resampler.is_too_slow() {
            self.refused_health()
        } else if outcome == PushOutcome::Gap {
            InputHealth::Gap
        } else {
            InputHealth::Ok
        };
        self.transition(old, new, gap);
        Ok(outcome)
    }

    /// Tells the stream the time is `now_s` with no new row: once no usable row arrived for
    /// longer than `max_gap_s`, reports a gap (or, when rows still arrive but are all
    /// unusable, invalid input) and restarts the windows. True when it did.
    pub fn tick(&mut self, now_s: f64) -> bool {
        self.events = Events::EMPTY;
        if self.gap_reported || self.health == InputHealth::InvalidInput {
            return false;
        }
        let starved = match self.resampler.last_time() {
            Some(_) => self.resampler.gap_pending(now_s),
            None => {
                matches!(self.valid_t, Some(v) if now_s - v > self.resampler.config().max_gap_s)
            }
        };
        if !starved {
            return false;
        }
        let old = self.health;
        let rows_arrive = !self.arrivals.gap_pending(now_s) && self.arrivals.last_time().is_some();
        let (new, gap) = if rows_arrive {
            (InputHealth::InvalidInput, false)
        } else if self.resampler.last_time().is_none() {
            return false; // nothing usable ever arrived and nothing arrives: still no data
        } else if old.refused() {
            // Nothing is fed while refused: the silence changes nothing observable.
            self.gap_reported = true;
            return false;
        } else {
            (InputHealth::Gap, true)
        };
        self.gap_reported = gap;
        self.transition(old, new, gap);
        true
    }

    /// Too slow or invalid input, whichever explains why the resampler refuses: the usable
    /// rows are too slow while all rows together are not (or vice versa).
    fn refused_health(&self) -> InputHealth {
        if self.arrivals.is_too_slow() {
            InputHealth::TooSlow
        } else {
            InputHealth::InvalidInput
        }
    }

    /// Sets the health, reports the events (leave, gap, enter) and restarts the monitor on a
    /// gap or on entering a refused state.
    fn transition(&mut self, old: InputHealth, new: InputHealth, gap: bool) {
        if old == InputHealth::TooSlow && !new.refused() {
            self.events.push(InputEvent::RateOk);
        }
        if old == InputHealth::InvalidInput && !new.refused() {
            self.events.push(InputEvent::InputOk);
        }
        // A gap after which nothing is fed (inside or entering a refused spell) changes nothing
        // observable beyond the refusal: counted in the stats, not announced.
        let gap = gap && !new.refused();
        if gap {
            self.events.push(InputEvent::Gap);
        }
        if new == InputHealth::TooSlow && old != InputHealth::TooSlow {
            self.events.push(InputEvent::TooSlow);
        }
        if new == InputHealth::InvalidInput && old != InputHealth::InvalidInput {
            self.events.push(InputEvent::InvalidInput);
        }
        if gap || (new.refused() && !old.refused()) {
            self.monitor.restart();
        }
        self.health = new;
    }

    /// Back to the state right after construction (counters kept).
    pub fn reset(&mut self) {
        self.resampler.reset();
        self.arrivals.reset();
        self.monitor.reset();
        self.health = InputHealth::NoData;
        self.events = Events::EMPTY;
        self.valid_t = None;
        self.gap_reported = false;
    }
}
