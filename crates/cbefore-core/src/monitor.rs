//! The monitor: rotor speeds in, LOC warning out, one uniform-rate sample per [`Monitor::step`].
//!
//! Per sample: layout -> rotor-speed differences -> per signal `E_k` (detrend, then the signal's
//! indicator: AC1 or the AR(2) root modulus, [`crate::indicator`]) -> per
//! (signal, window) Bayesian detector -> per window the mean posterior over the K signals
//! (eq. 7; only when all K have an output) -> cascade -> state, and beside it the
//! bounded-oscillation advisory ([`crate::oscillation`]) on the rotor-speed differences and the
//! caller's tilt ([`Monitor::set_tilt`]), which replaces `nominal`, `forecast` and `loc` by
//! `oscillation` while it is on. Nothing is allocated per sample:
//! every buffer, including the returned [`StepOutput`], is sized at construction.

use alloc::vec;
use alloc::vec::Vec;
use serde::{Deserialize, Serialize};

use crate::cascade::Cascade;
use crate::config::MonitorConfig;
use crate::detector::{BayesianDetector, SortedWindow};
use crate::detrend::MovingAverageDetrend;
use crate::error::{Error, Result};
use crate::gate::{ActivityGate, GateEvent};
use crate::indicator::IndicatorWindow;
use crate::layout::MotorLayout;
use crate::oscillation::OscillationRule;
use crate::reference::Reference;
pub use crate::status::{MonitorState, Reason};

/// The LOC and nominal reference distributions of one early-warning signal.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SignalReferences {
    /// `L_Ek`: LOC reference (data-driven, or assumed, e.g. uniform [0.9, 1]).
    pub loc: Reference,
    /// `N_Ek`: nominal reference.
    pub nominal: Reference,
}

/// Output of one [`Monitor::step`]. Undefined numbers are NaN (never a made-up 0).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StepOutput {
    /// Index of this sample since construction.
    pub sample: u64,
    /// State.
    pub state: MonitorState,
    /// Why (see [`Reason`]; `None` exactly for nominal, forecast and loc).
    pub reason: Reason,
    /// Detrended rotor-speed difference of each signal.
    pub detrended: Vec<f64>,
    /// `E_k` (the signal's indicator: AC1 or AR(2) modulus) of each signal.
    pub ews: Vec<f64>,
    /// Prior `P(L)` of each detector (median of the window's non-negative `E_k`, eq. 5),
    /// signal-major like `posterior`; NaN where the detector has no output.
    pub prior: Vec<f64>,
    /// Posterior `P(L | E_k,D)`, signal-major: index `k * d + w`.
    pub posterior: Vec<f64>,
    /// Aggregate `P(L | E)` per window (eq. 7).
    pub window_probability: Vec<f64>,
    /// New detection per window at this sample.
    pub new_detection: Vec<bool>,
    /// Active forecast per window.
    pub active: Vec<bool>,
    /// Time to LOC, seconds (`Some(0.0)` when LOC is detected now).
    pub dt_loc_s: Option<f64>,
    /// The largest window detects LOC at this sample (false while the `oscillation`
    /// advisory replaces the state: no LOC warning is issued then; `window_probability` and
    /// `active` stay the cascade's own).
    pub loc_now: bool,
    /// The oscillation advisory's amplitude: rotor-speed differences relative to the
    /// collective over its window ([`crate::oscillation`]); NaN while undefined or inactive.
    pub oscillation_amplitude: f64,
}

/// The mutable part of a monitor, for snapshots (pickle, fork-the-stream); everything else is
/// rebuilt from the profile.
#[derive(Serialize, Deserialize)]
struct Snapshot {
    detrend: Vec<MovingAverageDetrend>,
    indicators: Vec<IndicatorWindow>,
    windows: Vec<SortedWindow>,
    cascade: Cascade,
    gate: ActivityGate,
    aggregates: Vec<Option<f64>>,
    next_sample: u64,
    ready: bool,
    last_flat: Vec<Option<u64>>,
    last_non_finite: Option<u64>,
    oscillation: OscillationRule,
    tilt_deg: f64,
    out: StepOutput,
}

/// C-BeFore monitor for one vehicle.
#[derive(Debug, Clone, PartialEq)]
pub struct Monitor {
    config: MonitorConfig,
    layout: MotorLayout,
    references: Vec<SignalReferences>,
    detrend: Vec<MovingAverageDetrend>,
    indicators: Vec<IndicatorWindow>,
    detectors: Vec<BayesianDetector>,
    cascade: Cascade,
    gate: ActivityGate,
    aggregates: Vec<Option<f64>>,
    next_sample: u64,
    ready: bool,
    /// Per signal: the last sample at which its indicator was undefined because flat.
    last_flat: Vec<Option<u64>>,
    /// The last sample with a non-finite rotor speed (since the windows restarted).
    last_non_finite: Option<u64>,
    /// The bounded-oscillation advisory.
    oscillation: OscillationRule,
    /// The caller's latest tilt `max(|roll|, |pitch|)`, deg; NaN unknown.
    tilt_deg: f64,
    out: StepOutput,
}

impl Monitor {
    /// Builds a monitor; validates the configuration and that there is one
    /// [`SignalReferences`] per configured signal.
    pub fn new(
        config: MonitorConfig,
        layout: MotorLayout,
        references: Vec<SignalReferences>,
    ) -> Result<Self> {
        config.validate()?;
        if references.len() != config.signals.len() {
            return Err(crate::error::invalid(
                "references",
                references.len(),
                &alloc::format!("one per signal ({})", config.signals.len()),
            ));
        }
        for r in &references {
            r.loc.validate()?;
            r.nominal.validate()?;
        }
        let k = config.signals.len();
        let d = config.detector_windows.len();
        let detrend = config
            .signals
            .iter()
            .map(|s| MovingAverageDetrend::new(s.detrend_window))
            .collect::<Result<Vec<_>>>()?;
        let indicators = config
            .signals
            .iter()
            .map(|s| IndicatorWindow::new(&s.indicator))
            .collect::<Result<Vec<_>>>()?;
        let mut detectors = Vec::with_capacity(k * d);
        for r in &references {
            for &win in &config.detector_windows {
                let min_valid = libm::ceil(config.min_valid_fraction * win as f64) as usize;
                detectors.push(BayesianDetector::new(win, min_valid, &r.loc, &r.nominal));
            }
        }
        let cascade = Cascade::with_horizons(
            &config.detector_windows,
            config.threshold,
            &config.horizon_samples(),
        )?;
        let gate = ActivityGate::new(config.gate, config.sample_rate_hz);
        let oscillation = OscillationRule::new(config.oscillation, config.sample_rate_hz)?;
        let out = StepOutput {
            sample: 0,
            state: MonitorState::Inactive,
            reason: Reason::NoData,
            detrended: vec![f64::NAN; k],
            ews: vec![f64::NAN; k],
            prior: vec![f64::NAN; k * d],
            posterior: vec![f64::NAN; k * d],
            window_probability: vec![f64::NAN; d],
            new_detection: vec![false; d],
            active: vec![false; d],
            dt_loc_s: None,
            loc_now: false,
            oscillation_amplitude: f64::NAN,
        };
        Ok(Self {
            config,
            layout,
            references,
            detrend,
            indicators,
            detectors,
            cascade,
            gate,
            aggregates: vec![None; d],
            next_sample: 0,
            ready: false,
            last_flat: vec![None; k],
            last_non_finite: None,
            oscillation,
            tilt_deg: f64::NAN,
            out,
        })
    }

    /// The configuration.
    pub fn config(&self) -> &MonitorConfig {
        &self.config
    }

    /// The motor layout.
    pub fn layout(&self) -> &MotorLayout {
        &self.layout
    }

    /// The references, one per signal.
    pub fn references(&self) -> &[SignalReferences] {
        &self.references
    }

    /// The last output.
    pub fn output(&self) -> &StepOutput {
        &self.out
    }

    /// Samples fed since construction or [`Monitor::reset`].
    pub fn samples_seen(&self) -> u64 {
        self.next_sample
    }

    /// Number of signals K.
    pub fn signal_count(&self) -> usize {
        self.config.signals.len()
    }

    /// Number of detector windows d.
    pub fn window_count(&self) -> usize {
        self.config.detector_windows.len()
    }

    /// Sets the vehicle's tilt `max(|roll|, |pitch|)` in degrees (NaN: unknown, the value at
    /// construction) for the following samples, until set again. The oscillation advisory
    /// needs it: without a known, bounded tilt it never replaces a state.
    pub fn set_tilt(&mut self, tilt_deg: f64) {
        self.tilt_deg = tilt_deg;
    }

    /// The tilt last set ([`Monitor::set_tilt`]), deg; NaN unknown.
    pub fn tilt(&self) -> f64 {
        self.tilt_deg
    }

    /// Feeds one sample of rotor speeds (ESC order of the layout, any unit) with the caller's
    /// armed flag (`None` = unknown). Errors only on a wrong number of speeds, in which case
    /// the monitor's state is unchanged.
    pub fn step(&mut self, speeds: &[f64], armed: Option<bool>) -> Result<&StepOutput> {
        let signals = self.layout.signals(speeds)?;
        let i = self.next_sample;
        self.next_sample = self.next_sample.wrapping_add(1);
        self.out.sample = i;
        let finite = speeds.iter().all(|v| v.is_finite());
        let stopped = speeds.iter().all(|&v| v == 0.0);
        let mean_abs = if finite {
            speeds.iter().map(|v| v.abs()).sum::<f64>() / speeds.len() as f64
        } else {
            f64::NAN
        };
        match self.gate.step(mean_abs, armed) {
            GateEvent::Inactive => {
                let disarmed = self.config.gate.use_armed_flag && armed == Some(false);
                // Armed with every speed exactly 0 is not "idle": the vehicle flies (or is about
                // to) with no rotor-speed telemetry, so it is not monitored (e.g. ArduPilot
                // SITL with SIM_VIB_MOT_MAX 0 sends a 200 Hz stream of zeros).
                return Ok(self.inactive(if disarmed {
                    Reason::Disarmed
                } else if stopped && armed == Some(true) {
                    Reason::RotorsStopped
                } else {
                    Reason::Idle
                }));
            }
            GateEvent::Settling => return Ok(self.inactive(Reason::Settling)),
            GateEvent::Activated => self.restart_windows(),
            GateEvent::Active => {}
        }
        if !finite {
            self.last_non_finite = Some(i);
        }
        let oscillating = self.oscillation.step(&signals, self.tilt_deg);
        self.out.oscillation_amplitude = self.oscillation.amplitude();
        let d = self.config.detector_windows.len();
        for (k, spec) in self.config.signals.iter().enumerate() {
            let x = spec.signal.pick(&signals);
            let detrended = self.detrend[k].step(x);
            let e = self.indicators[k].step(detrended, mean_abs);
            if self.indicators[k].is_flat() {
                self.last_flat[k] = Some(i);
            }
            self.out.detrended[k] = detrended;
            self.out.ews[k] = e;
            let refs = &self.references[k];
            for w in 0..d {
                let idx = k * d + w;
                let o = self.detectors[idx].step(e, &refs.loc, &refs.nominal);
                self.out.prior[idx] = o.map_or(f64::NAN, |o| o.prior);
                self.out.posterior[idx] = o.map_or(f64::NAN, |o| o.posterior);
            }
        }
        let kf = self.config.signals.len() as f64;
        let mut all = true;
        let mut any = false;
        for w in 0..d {
            let mut sum = 0.0;
            let mut complete = true;
            for k in 0..self.config.signals.len() {
                let p = self.out.posterior[k * d + w];
                if p.is_nan() {
                    complete = false;
                } else {
                    sum += p;
                }
            }
            let agg = if complete { Some(sum / kf) } else { None };
            self.aggregates[w] = agg;
            self.out.window_probability[w] = agg.unwrap_or(f64::NAN);
            all &= complete;
            any |= complete;
        }
        if all {
            self.ready = true;
        }
        if !self.ready || !any {
            self.out.new_detection.iter_mut().for_each(|v| *v = false);
            self.out.active.iter_mut().for_each(|v| *v = false);
            self.out.dt_loc_s = None;
            self.out.loc_now = false;
            self.out.state = if self.ready {
                MonitorState::Degraded
            } else {
                MonitorState::WarmingUp
            };
            self.out.reason = self.unmonitored_reason(i, finite, stopped);
            return Ok(&self.out);
        }
        let c = self.cascade.step(i, &self.aggregates);
        self.out.new_detection.copy_from_slice(&c.new_detection);
        self.out.active.copy_from_slice(&c.active);
        self.out.loc_now = c.loc_now;
        self.out.dt_loc_s = c.dt_loc_samples.map(|s| s / self.config.sample_rate_hz);
        // A warning is never masked by a degraded label: LOC and forecast come first. The
        // advisory replaces the forecaster's states (only with the attitude known and bounded:
        // the rule's own condition), never a degraded one.
        if oscillating && finite && all {
            self.out.dt_loc_s = None;
            self.out.loc_now = false;
            (self.out.state, self.out.reason) = (MonitorState::Oscillation, Reason::None);
            return Ok(&self.out);
        }
        (self.out.state, self.out.reason) = if c.loc_now {
            (MonitorState::Loc, Reason::None)
        } else if c.dt_loc_samples.is_some() {
            (MonitorState::Forecast, Reason::None)
        } else if !finite || !all {
            let reason = self.unmonitored_reason(i, finite, stopped);
            (MonitorState::Degraded, reason)
        } else {
            (MonitorState::Nominal, Reason::None)
        };
        Ok(&self.out)
    }

    /// Why sample `i` is warming up or degraded: rotors stopped, a non-finite speed now or in
    /// a window without output, a flat indicator in such a window, or (otherwise) windows
    /// still filling (before the first complete output) / a detector that lost its output.
    fn unmonitored_reason(&self, i: u64, finite: bool, stopped: bool) -> Reason {
        if stopped {
            return Reason::RotorsStopped;
        }
        if !finite {
            return Reason::NonFiniteInput;
        }
        let within =
            |last: Option<u64>, d: usize| matches!(last, Some(s) if i.wrapping_sub(s) < d as u64);
        let d = self.config.detector_windows.len();
        let mut reason = if self.ready {
            Reason::DetectorLost
        } else {
            Reason::Filling
        };
        for (idx, p) in self.out.posterior.iter().enumerate() {
            if !p.is_nan() {
                continue;
            }
            let win = self.config.detector_windows[idx % d];
            if within(self.last_non_finite, win) {
                return Reason::NonFiniteInput;
            }
            if within(self.last_flat[idx / d], win) {
                reason = Reason::FlatSignal;
            }
        }
        reason
    }

    fn inactive(&mut self, reason: Reason) -> &StepOutput {
        self.clear_outputs();
        self.out.state = MonitorState::Inactive;
        self.out.reason = reason;
        &self.out
    }

    fn clear_outputs(&mut self) {
        let o = &mut self.out;
        o.detrended.iter_mut().for_each(|v| *v = f64::NAN);
        o.ews.iter_mut().for_each(|v| *v = f64::NAN);
        o.prior.iter_mut().for_each(|v| *v = f64::NAN);
        o.posterior.iter_mut().for_each(|v| *v = f64::NAN);
        o.window_probability.iter_mut().for_each(|v| *v = f64::NAN);
        o.new_detection.iter_mut().for_each(|v| *v = false);
        o.active.iter_mut().for_each(|v| *v = false);
        o.dt_loc_s = None;
        o.loc_now = false;
        o.oscillation_amplitude = f64::NAN;
    }

    fn restart_windows(&mut self) {
        self.detrend.iter_mut().for_each(|d| d.reset());
        self.indicators.iter_mut().for_each(|a| a.reset());
        self.detectors.iter_mut().for_each(|d| d.reset());
        self.cascade.reset();
        self.aggregates.iter_mut().for_each(|a| *a = None);
        self.ready = false;
        self.last_flat.iter_mut().for_each(|f| *f = None);
        self.last_non_finite = None;
        self.oscillation.reset();
    }

    /// Restarts every window and the activity gate (e.g. after a telemetry gap): the next
    /// samples settle and warm up again. The sample counter keeps counting.
    pub fn restart(&mut self) {
        self.restart_windows();
        self.gate.reset();
        self.inactive(Reason::Settling);
    }

    /// Back to the state right after construction.
    pub fn reset(&mut self) {
        self.restart();
        self.tilt_deg = f64::NAN;
        self.next_sample = 0;
        self.out.sample = 0;
        self.out.reason = Reason::NoData;
    }

    /// Serialises the mutable state (windows, cascade, gate, counters) bit-exactly, NaN
    /// payloads included. Restore it with [`Monitor::restore_state`] on a monitor built from
    /// the same profile.
    pub fn to_state_bytes(&self) -> Result<Vec<u8>> {
        let snap = Snapshot {
            detrend: self.detrend.clone(),
            indicators: self.indicators.clone(),
            windows: self.detectors.iter().map(|d| d.window().clone()).collect(),
            cascade: self.cascade.clone(),
            gate: self.gate.clone(),
            aggregates: self.aggregates.clone(),
            next_sample: self.next_sample,
            ready: self.ready,
            last_flat: self.last_flat.clone(),
            last_non_finite: self.last_non_finite,
            oscillation: self.oscillation.clone(),
            tilt_deg: self.tilt_deg,
            out: self.out.clone(),
        };
        postcard::to_allocvec(&snap).map_err(|e| Error::State(alloc::format!("{e}")))
    }

    /// Restores a state written by [`Monitor::to_state_bytes`] of a monitor with the same
    /// configuration. Every size and internal invariant is checked, so corrupt bytes give an
    /// error, never a panic later; on error the monitor is unchanged.
    pub fn restore_state(&mut self, bytes: &[u8]) -> Result<()> {
        let (snap, rest): (Snapshot, &[u8]) =
            postcard::take_from_bytes(bytes).map_err(|e| Error::State(alloc::format!("{e}")))?;
        if !rest.is_empty() {
            return Err(Error::State(alloc::format!(
                "{} unexpected trailing bytes",
                rest.len()
            )));
        }
        if snap.gate.config() != &self.config.gate {
            return Err(Error::State(
                "gate settings do not match the profile".into(),
            ));
        }
        let bad = |what: &str| {
            Err(Error::State(alloc::format!(
                "{what} does not match the profile"
            )))
        };
        let k = self.config.signals.len();
        let d = self.config.detector_windows.len();
        if snap.detrend.len() != k
            || snap.indicators.len() != k
            || snap.windows.len() != k * d
            || snap.aggregates.len() != d
            || snap.last_flat.len() != k
        {
            return bad("number of signals or windows");
        }
        for (spec, (det, ac)) in self
            .config
            .signals
            .iter()
            .zip(snap.detrend.iter().zip(&snap.indicators))
        {
            if det.window() != spec.detrend_window
                || !det.is_consistent()
                || !ac.is_consistent_with(&spec.indicator)
            {
                return bad("a signal window");
            }
        }
        for (i, w) in snap.windows.iter().enumerate() {
            if w.capacity() != self.config.detector_windows[i % d] || !w.is_consistent() {
                return bad("a detector window");
            }
        }
        if !snap
            .oscillation
            .is_consistent_with(&self.config.oscillation, self.config.sample_rate_hz)
        {
            return bad("the oscillation advisory");
        }
        if !snap.cascade.is_consistent_with(
            &self.config.detector_windows,
            self.config.threshold,
            &self.config.horizon_samples(),
            snap.next_sample,
        ) {
            return bad("the cascade");
        }
        let o = &snap.out;
        if o.detrended.len() != k
            || o.ews.len() != k
            || o.prior.len() != k * d
            || o.posterior.len() != k * d
            || o.window_probability.len() != d
            || o.new_detection.len() != d
            || o.active.len() != d
        {
            return bad("the output");
        }
        self.detrend = snap.detrend;
        self.indicators = snap.indicators;
        for (det, w) in self.detectors.iter_mut().zip(snap.windows) {
            det.set_window(w);
        }
        self.cascade = snap.cascade;
        self.gate = snap.gate;
        self.aggregates = snap.aggregates;
        self.next_sample = snap.next_sample;
        self.ready = snap.ready;
        self.last_flat = snap.last_flat;
        self.last_non_finite = snap.last_non_finite;
        self.oscillation = snap.oscillation;
        self.tilt_deg = snap.tilt_deg;
        self.out = snap.out;
        Ok(())
    }
}
