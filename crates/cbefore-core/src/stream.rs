//! Timestamped input: a [`Resampler`] in front of a [`Monitor`], the one path that both the
//! live daemon and offline replay use. Time is always passed in, never read from a clock.

use alloc::vec::Vec;
use serde::{Deserialize, Serialize};

use crate::error::Result;
use crate::monitor::{Monitor, StepOutput};
use crate::resample::{PushOutcome, Resampler, ResamplerConfig, ResamplerStats};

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
}

/// Resampler + monitor.
#[derive(Debug, Clone, PartialEq)]
pub struct StreamMonitor {
    resampler: Resampler,
    monitor: Monitor,
    health: InputHealth,
    pending: Vec<f64>,
}

impl StreamMonitor {
    /// Wraps `monitor`; the resampler's rate must equal the monitor's sample rate.
    pub fn new(monitor: Monitor, mut resampler: ResamplerConfig) -> Result<Self> {
        resampler.rate_hz = monitor.config().sample_rate_hz;
        let n = monitor.layout().motor_count();
        Ok(Self {
            resampler: Resampler::new(resampler, n)?,
            monitor,
            health: InputHealth::NoData,
            pending: alloc::vec![0.0; n],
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

    /// Resampler counters.
    pub fn stats(&self) -> ResamplerStats {
        self.resampler.stats()
    }

    /// Current input health.
    pub fn health(&self) -> InputHealth {
        self.health
    }

    /// Feeds one telemetry sample at time `t_s`; `on_output(t_grid, output)` is called for
    /// every uniform-rate sample the monitor processes. A gap or a too-slow stream restarts
    /// the monitor's windows.
    pub fn push(
        &mut self,
        t_s: f64,
        speeds: &[f64],
        armed: Option<bool>,
        mut on_output: impl FnMut(f64, &StepOutput),
    ) -> Result<PushOutcome> {
        // Validate the length against the layout before touching any state.
        if speeds.len() != self.monitor.layout().motor_count() {
            self.monitor.step(speeds, armed)?;
        }
        let monitor = &mut self.monitor;
        let pending = &mut self.pending;
        let was_slow = self.health == InputHealth::TooSlow;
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
        match outcome {
            PushOutcome::Gap => {
                // The first sample after the gap was already fed; restart so windows never
                // span the gap. Health stays `Gap` until a normal interval follows.
                self.monitor.restart();
                self.health = InputHealth::Gap;
            }
            PushOutcome::TooSlow => {
                if !was_slow {
                    self.monitor.restart();
                }
                self.health = InputHealth::TooSlow;
            }
            PushOutcome::Accepted => self.health = InputHealth::Ok,
            PushOutcome::Duplicate | PushOutcome::OutOfOrder => {}
        }
        Ok(outcome)
    }

    /// Tells the stream the time is `now_s` with no new sample: reports a gap (and restarts the
    /// windows) once nothing arrived for longer than `max_gap_s`. Returns true on entering Gap.
    pub fn tick(&mut self, now_s: f64) -> bool {
        if self.health != InputHealth::Gap && self.resampler.gap_pending(now_s) {
            self.health = InputHealth::Gap;
            self.monitor.restart();
            return true;
        }
        false
    }

    /// Back to the state right after construction (counters kept).
    pub fn reset(&mut self) {
        self.resampler.reset();
        self.monitor.reset();
        self.health = InputHealth::NoData;
    }
}
