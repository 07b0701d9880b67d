//! The fuzz checks, shared by the libFuzzer targets (`fuzz/fuzz_targets/*.rs`) and the stable
//! regression replay (`crates/cbefore-core/tests/fuzz_regressions.rs`, which `#[path]`-includes
//! this file), so a crash input found by the fuzzer is replayed through exactly the same code.
//!
//! Every check panics on a violated invariant (that is what the fuzzer reports as a crash).
//! Inputs are decoded from the fuzzer's bytes with [`Bytes`]; an exhausted input reads zeros.
//!
//! Targets:
//! * [`stream_push`]: arbitrary timestamps, rotor speeds (NaN, inf, subnormal, huge, negative),
//!   motor-count mismatches and ticks through `StreamMonitor::{push, tick}` on a monitor whose
//!   configuration also comes from the input; every output is checked ([`OutputChecker`]), an
//!   `Ok` push or tick must not allocate, an `Err` push must leave the stream unchanged.
//! * [`profile_json`]: `Profile::from_json` on arbitrary text, or on a structured mutation of a
//!   valid profile; an accepted profile round-trips exactly and builds a monitor that steps.
//! * [`restore_state`]: `Monitor::restore_state` on a valid snapshot mutated by the input (or
//!   on raw bytes); a rejected state leaves the monitor unchanged, an accepted one steps with
//!   every output check.
//!
//! Open findings (reported, not fixed in the core yet) are checked only when [`Strict`] asks
//! for them, so that a routine fuzz run keeps looking for new problems; see docs/reliability.md.
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::panic,
    missing_docs,
    dead_code
)] // a harness: failing loudly is the point

use cbefore_core::{
    ActivityGateConfig, Axis, EwsSpec, InputEvent, Monitor, MonitorConfig, MonitorState,
    MotorLayout, Profile, PushOutcome, Reason, Reference, ResampleMethod, ResamplerConfig,
    SignalReferences, StepOutput, StreamMonitor,
};

/// Counts allocations made so far (the caller's counting global allocator).
pub type AllocCount = fn() -> usize;

/// Which checks of open (reported, unfixed) findings to enforce.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Strict {
    /// F1: a restored monitor must not allocate while stepping (restored `SortedWindow`s get a
    /// `Vec` capacity equal to their length, so inserting grows them).
    pub restore_alloc: bool,
    /// F2: an accepted state must respect the profile: detections only at `p >= threshold`,
    /// forecasts no longer than `(D_d - D_1) / rate` (`restore_state` does not check the
    /// cascade's threshold or deadlines, nor the gate's counters, against the profile).
    pub restore_semantics: bool,
}

impl Strict {
    /// Everything, including open findings (what a fix must pass).
    pub const ALL: Strict = Strict {
        restore_alloc: true,
        restore_semantics: true,
    };
    /// Only what the core is expected to pass today.
    pub const KNOWN_OPEN_RELAXED: Strict = Strict {
        restore_alloc: false,
        restore_semantics: false,
    };

    /// `CBEFORE_FUZZ_STRICT`: `1`/`all` -> [`Strict::ALL`]; a comma list of `alloc`,
    /// `semantics` -> those; unset -> [`Strict::KNOWN_OPEN_RELAXED`].
    pub fn from_env() -> Strict {
        let v = std::env::var("CBEFORE_FUZZ_STRICT").unwrap_or_default();
        if v == "1" || v == "all" {
            return Strict::ALL;
        }
        Strict {
            restore_alloc: v.split(',').any(|x| x == "alloc"),
            restore_semantics: v.split(',').any(|x| x == "semantics"),
        }
    }
}

/// Reads the fuzzer's bytes; zeros once exhausted.
pub struct Bytes<'a> {
    data: &'a [u8],
    pos: usize,
}

impl<'a> Bytes<'a> {
    pub fn new(data: &'a [u8]) -> Self {
        Self { data, pos: 0 }
    }
    pub fn is_empty(&self) -> bool {
        self.pos >= self.data.len()
    }
    pub fn rest(&self) -> &'a [u8] {
        &self.data[self.pos.min(self.data.len())..]
    }
    pub fn u8(&mut self) -> u8 {
        let v = self.data.get(self.pos).copied().unwrap_or(0);
        self.pos += 1;
        v
    }
    pub fn u16(&mut self) -> u16 {
        u16::from(self.u8()) | (u16::from(self.u8()) << 8)
    }
    pub fn f64_raw(&mut self) -> f64 {
        let mut b = [0u8; 8];
        for x in b.iter_mut() {
            *x = self.u8();
        }
        f64::from_le_bytes(b)
    }
    pub fn pick<T: Copy>(&mut self, table: &[T]) -> T {
        table[usize::from(self.u8()) % table.len()]
    }
}

/// Awkward speeds: NaN, infinities, subnormals, huge, negative, zero, and ordinary values.
pub fn special_speed(b: &mut Bytes<'_>) -> f64 {
    match b.u8() % 12 {
        0 => f64::NAN,
        1 => f64::INFINITY,
        2 => f64::NEG_INFINITY,
        3 => f64::MIN_POSITIVE / 4.0, // subnormal
        4 => 5e-324,
        5 => 1e300,
        6 => -1e300,
        7 => f64::MAX,
        8 => -(f64::from(b.u16())),
        9 => 0.0,
        10 => b.f64_raw(),
        _ => 8_000.0 + f64::from(b.u16()) * 0.5,
    }
}

/// The signal and indicator of stacked signal `k` from its axis byte `a` and its window byte
/// `w` (the bytes older inputs used for the axis and the AC1 window, so that they keep their
/// alignment): `a >= 240` the collective `u_t`; odd `a` in 128..240 an AR(2) fit (lag, window,
/// trend and amplitude floor from `w`; its modulus, or its damping when `a & 16` is set);
/// otherwise the paper's axes and AC1 as before.
fn signal_from(k: usize, a: u8, w: u8) -> (Axis, cbefore_core::Indicator) {
    let paper = [Axis::Roll, Axis::Pitch, Axis::Yaw];
    let axis = if a >= 240 {
        Axis::Collective
    } else {
        paper[(k + usize::from(a)) % 3]
    };
    if !(128..240).contains(&a) || a % 2 == 0 {
        let window = 3 + usize::from(w % 8);
        return (axis, cbefore_core::Indicator::Ac1 { window });
    }
    let lag = 1 + usize::from(w % 3);
    let trend = if w & 64 != 0 {
        cbefore_core::Ar2Trend::None
    } else {
        cbefore_core::Ar2Trend::Constant
    };
    let c = cbefore_core::Ar2Config {
        window: 2 * lag + 5 + usize::from((w / 3) % 12),
        lag,
        trend,
        min_rms_fraction: if w & 128 != 0 { 1e-3 } else { 0.0 },
    };
    if a & 16 != 0 {
        return (axis, cbefore_core::Indicator::Ar2Damping(c));
    }
    (axis, cbefore_core::Indicator::Ar2Modulus(c))
}

/// A monitor configuration, layout and references chosen by the input (small windows so that
/// short inputs get through warm-up into detections and forecasts).
pub fn monitor_from(b: &mut Bytes<'_>) -> Option<(Monitor, ResamplerConfig)> {
    let rate = b.pick(&[500.0, 200.0, 100.0, 1000.0, 37.5, 1.0]);
    let n_signals = 1 + usize::from(b.u8() % 3);
    let signals = (0..n_signals)
        .map(|k| {
            let a = b.u8();
            let detrend_window = 1 + usize::from(b.u8() % 6);
            let (signal, indicator) = signal_from(k, a, b.u8());
            EwsSpec {
                signal,
                detrend_window,
                indicator,
            }
        })
        .collect();
    let d = 2 + usize::from(b.u8() % 3);
    let mut windows = Vec::with_capacity(d);
    let first = b.u8();
    let mut w = 1 + usize::from(first % 8);
    for _ in 0..d {
        windows.push(w);
        w += 1 + usize::from(b.u8() % 16);
    }
    // Calibrated forecast horizons (a fraction of the paper's, the last 0) from the high bits
    // of the first window's byte, so that older inputs keep their alignment.
    let big = windows[d - 1];
    let scale = [
        f64::NAN,
        f64::NAN,
        0.5,
        0.0,
        1.7,
        f64::NAN,
        f64::NAN,
        f64::NAN,
    ][usize::from(first >> 5)];
    let forecast_horizons_s = (!scale.is_nan()).then(|| {
        windows
            .iter()
            .map(|&w| (big - w) as f64 * scale / rate)
            .collect::<Vec<f64>>()
    });
    let config = MonitorConfig {
        sample_rate_hz: rate,
        signals,
        detector_windows: windows,
        threshold: b.pick(&[0.5, 0.88, 0.0, 1.0, 0.3, 0.95]),
        min_valid_fraction: b.pick(&[0.5, 1.0, 0.01, 0.75]),
        gate: ActivityGateConfig {
            idle_speed: b.pick(&[0.0, 1000.0, 5000.0]),
            settle_time_s: b.pick(&[0.0, 0.01, 0.1, 0.002]),
            use_armed_flag: b.u8() & 1 == 1,
        },
        forecast_horizons_s,
        oscillation: cbefore_core::OscillationConfig::default(),
    };
    let layout = MotorLayout::builtin(b.pick(&["betaflight-quadx", "px4-hexax", "px4-quadx"]))
        .expect("builtin layout");
    let refs = (0..n_signals)
        .map(|_| SignalReferences {
            loc: match b.u8() % 4 {
                0 => Reference::normal(0.95, 0.03).unwrap(),
                1 => Reference::uniform(-1e308, 1e308).unwrap(),
                _ => Reference::uniform(0.9, 1.0).unwrap(),
            },
            nominal: match b.u8() % 5 {
                0 => Reference::normal(0.4, 0.2).unwrap(),
                1 => Reference::normal(1e300, 1e300).unwrap(),
                2 => Reference::empirical(&[0.5], None).unwrap(),
                3 => Reference::empirical(&[-0.2, 0.1, 0.3, 0.5, 5e-324, -0.0], Some(3)).unwrap(),
                _ => Reference::empirical(&[-0.2, 0.1, 0.3, 0.5], None).unwrap(),
            },
        })
        .collect();
    let monitor = Monitor::new(config, layout, refs).expect("valid config");
    let mut rc = ResamplerConfig::new(rate);
    rc.method = if b.u8() & 1 == 0 {
        ResampleMethod::Linear
    } else {
        ResampleMethod::ZeroOrderHold
    };
    rc.max_gap_s = b.pick(&[0.05, 1.0 / rate, 0.2, 0.011, 2.0]);
    rc.min_rate_fraction = b.pick(&[0.9, 0.01, 10.0, 0.5]);
    rc.rate_window_s = b.pick(&[1.0, 0.1, 10.0]);
    // The rate check's drop window and hysteresis are derived from the picks above rather
    // than read from the input, so that older corpus and regression inputs decode as before.
    rc.drop_window_s = if rc.rate_window_s == 0.1 { 0.02 } else { 0.1 };
    let m = rc.min_rate_fraction;
    (
        rc.drop_rate_fraction,
        rc.resume_rate_fraction,
        rc.resume_hold_s,
    ) = if m == 0.01 {
        (0.01, 0.01, 0.0)
    } else if m == 10.0 {
        (0.75, 10.0, 10.0) // once too slow, never clears
    } else if m == 0.5 {
        (0.5, 0.5, 0.0)
    } else {
        (0.75, 0.92, 0.5)
    };
    if rc.validate().is_err() {
        return None;
    }
    Some((monitor, rc))
}

/// Output invariants and legal state transitions.
///
/// States: `Inactive` (gate closed: everything NaN/false/None); `WarmingUp` (no forecast, no
/// detection; only right after `Inactive` or a restart, or continuing a warm-up); `Nominal`
/// (no forecast, every posterior defined); `Forecast` (dt Some, not LOC now); `Loc` (LOC now,
/// dt = 0, the largest window's aggregate defined and >= threshold); `Degraded` (anything in
/// range, no warning: a warning takes precedence over the degraded label).
/// After `Inactive` or a restart (gap, too-slow, tick) the next state is `Inactive` or
/// `WarmingUp`: windows restart on activation, and a restarted window cannot report at once.
/// `loc_now` implies `Loc`. `dt_loc_s` may be 0 in `Forecast` (at the
/// deadline sample of the only active forecasts).
pub struct OutputChecker {
    k: usize,
    d: usize,
    threshold: f64,
    max_dt_s: f64,
    prev_state: Option<MonitorState>,
    prev_sample: Option<u64>,
    prev_t: f64,
    restarted: bool,
    fresh: bool,
    /// Enforce the profile's semantics (threshold, forecast horizon).
    pub semantic: bool,
    /// Outputs checked.
    pub checked: u64,
    /// Outputs per state code (coverage statistics).
    pub by_state: [u64; 6],
}

impl OutputChecker {
    pub fn new(config: &MonitorConfig) -> Self {
        let w = &config.detector_windows;
        Self {
            k: config.signals.len(),
            d: w.len(),
            threshold: config.threshold,
            max_dt_s: config.horizon_samples().into_iter().max().unwrap_or(0) as f64
                / config.sample_rate_hz,
            prev_state: None,
            prev_sample: None,
            prev_t: f64::NEG_INFINITY,
            restarted: false,
            fresh: true,
            semantic: true,
            checked: 0,
            by_state: [0; 6],
        }
    }

    /// The monitor's windows and gate restarted (gap, too slow, tick, `restart`).
    pub fn restarted(&mut self) {
        self.restarted = true;
    }

    /// Forget the history (e.g. after `restore_state`).
    pub fn forget(&mut self) {
        self.prev_state = None;
        self.prev_sample = None;
        self.prev_t = f64::NEG_INFINITY;
        self.restarted = false;
        self.fresh = false;
    }

    /// Checks one output; `t` is the grid time (stream) or None (bare monitor).
    pub fn check(&mut self, t: Option<f64>, o: &StepOutput) {
        let (k, d) = (self.k, self.d);
        assert_eq!(o.detrended.len(), k, "detrended length");
        assert_eq!(o.ews.len(), k, "ews length");
        assert_eq!(o.posterior.len(), k * d, "posterior length");
        assert_eq!(o.prior.len(), k * d, "prior length");
        for (&pr, &po) in o.prior.iter().zip(&o.posterior) {
            assert_eq!(
                pr.is_nan(),
                po.is_nan(),
                "a prior exactly where a posterior is"
            );
            assert!(
                pr.is_nan() || (0.0..=1.0).contains(&pr),
                "prior {pr} out of [0, 1]"
            );
        }
        let allowed: &[Reason] = match o.state {
            MonitorState::Nominal
            | MonitorState::Forecast
            | MonitorState::Loc
            | MonitorState::Oscillation => &[Reason::None],
            MonitorState::Inactive => &[
                Reason::Disarmed,
                Reason::Idle,
                Reason::Settling,
                Reason::NoData,
                // armed with every speed 0 below an idle-speed gate (docs/algorithm.md)
                Reason::RotorsStopped,
            ],
            MonitorState::WarmingUp => &[
                Reason::Filling,
                Reason::FlatSignal,
                Reason::RotorsStopped,
                Reason::NonFiniteInput,
            ],
            MonitorState::Degraded => &[
                Reason::NonFiniteInput,
                Reason::FlatSignal,
                Reason::DetectorLost,
                Reason::RotorsStopped,
            ],
        };
        assert!(
            allowed.contains(&o.reason),
            "reason {:?} in state {:?}",
            o.reason,
            o.state
        );
        assert_eq!(o.window_probability.len(), d, "window_probability length");
        assert_eq!(o.new_detection.len(), d, "new_detection length");
        assert_eq!(o.active.len(), d, "active length");
        for &e in &o.ews {
            assert!(
                e.is_nan() || (-1.0..=1.0).contains(&e),
                "AC1 {e} out of [-1, 1]"
            );
        }
        for &p in o.posterior.iter().chain(&o.window_probability) {
            assert!(
                p.is_nan() || (0.0..=1.0).contains(&p),
                "probability {p} out of [0, 1]"
            );
        }
        if let Some(dt) = o.dt_loc_s {
            assert!(dt.is_finite() && dt >= 0.0, "dt_loc_s {dt} not finite >= 0");
            if self.semantic {
                assert!(
                    dt <= self.max_dt_s * (1.0 + 1e-12) + 1e-12,
                    "dt_loc_s {dt} beyond the cascade's horizon {}",
                    self.max_dt_s
                );
            }
        }
        assert!(
            !o.active[d - 1],
            "the largest window never has an active forecast"
        );
        for w in 0..d {
            if o.new_detection[w] {
                let p = o.window_probability[w];
                assert!(!p.is_nan(), "new detection without a window probability");
                if self.semantic {
                    assert!(p >= self.threshold, "new detection at p={p} < threshold");
                }
                if !o.loc_now && w + 1 < d {
                    assert!(
                        o.active[w],
                        "a new small-window detection starts a forecast"
                    );
                }
            }
        }
        let all_defined = o.posterior.iter().all(|p| !p.is_nan());
        match o.state {
            MonitorState::Inactive => {
                assert!(
                    o.detrended.iter().all(|v| v.is_nan()),
                    "inactive: detrended NaN"
                );
                assert!(o.ews.iter().all(|v| v.is_nan()), "inactive: ews NaN");
                assert!(!all_defined || k * d == 0, "inactive: posteriors NaN");
                assert!(
                    o.posterior.iter().all(|v| v.is_nan()),
                    "inactive: posteriors NaN"
                );
                assert!(o.window_probability.iter().all(|v| v.is_nan()));
                assert!(!o.new_detection.iter().any(|&v| v) && !o.active.iter().any(|&v| v));
                assert!(o.dt_loc_s.is_none() && !o.loc_now, "inactive: no warning");
            }
            MonitorState::WarmingUp => {
                assert!(o.dt_loc_s.is_none() && !o.loc_now, "warming up: no warning");
                assert!(!o.new_detection.iter().any(|&v| v) && !o.active.iter().any(|&v| v));
                if let Some(prev) = self.prev_state {
                    assert!(
                        self.restarted
                            || matches!(prev, MonitorState::Inactive | MonitorState::WarmingUp),
                        "warming_up after {prev:?} without a restart"
                    );
                }
            }
            MonitorState::Nominal => {
                assert!(o.dt_loc_s.is_none() && !o.loc_now, "nominal: no warning");
                assert!(all_defined, "nominal: every posterior defined");
            }
            MonitorState::Forecast => {
                assert!(
                    o.dt_loc_s.is_some() && !o.loc_now,
                    "forecast: dt, not LOC now"
                );
            }
            MonitorState::Loc => {
                assert!(o.loc_now && o.dt_loc_s == Some(0.0), "loc: LOC now, dt 0");
                let big = o.window_probability[self.d - 1];
                assert!(
                    big >= self.threshold,
                    "loc: largest window {big} below threshold"
                );
            }
            MonitorState::Degraded => {
                assert!(
                    o.dt_loc_s.is_none() && !o.loc_now,
                    "degraded: a warning takes precedence"
                );
            }
            MonitorState::Oscillation => {
                assert!(
                    o.dt_loc_s.is_none() && !o.loc_now,
                    "oscillation: an advisory, no LOC warning"
                );
                assert!(all_defined, "oscillation: every posterior defined");
            }
        }
        if o.loc_now {
            assert!(
                matches!(o.state, MonitorState::Loc),
                "loc_now in state {:?}",
                o.state
            );
            assert_eq!(o.dt_loc_s, Some(0.0), "loc_now: dt 0");
        }
        let after_quiet = self.restarted || self.prev_state == Some(MonitorState::Inactive);
        if after_quiet || self.fresh {
            assert!(
                matches!(o.state, MonitorState::Inactive | MonitorState::WarmingUp),
                "{:?} right after inactive/restart",
                o.state
            );
        }
        if let Some(s) = self.prev_sample {
            assert_eq!(o.sample, s.wrapping_add(1), "sample counter");
        }
        if let Some(t) = t {
            assert!(t.is_finite(), "grid time {t}");
            assert!(
                t >= self.prev_t,
                "grid time went back: {} -> {t}",
                self.prev_t
            );
            self.prev_t = t;
        }
        self.prev_sample = Some(o.sample);
        self.prev_state = Some(o.state);
        self.restarted = false;
        self.fresh = false;
        self.checked += 1;
        self.by_state[o.state as usize] += 1;
    }
}

/// Regular telemetry: per-motor oscillation whose period and amplitude come from the input
/// (slow, large oscillations drive AC1 towards 1: detections and forecasts).
pub struct Wave {
    pub base: f64,
    pub amp: f64,
    pub period: f64,
    pub i: u64,
}

impl Wave {
    pub fn next(&mut self, out: &mut [f64]) {
        let x = self.i as f64;
        for (j, v) in out.iter_mut().enumerate() {
            let ph = 2.0 * core::f64::consts::PI * x / self.period + j as f64 * 1.7;
            *v = self.base + self.amp * libm::sin(ph) + 13.0 * libm::cos(x * (0.9 + j as f64));
        }
        self.i += 1;
    }
}

/// Bit-exact image of a stream's observable state (NaN payloads included): the monitor's
/// snapshot, the resampler's last time, measured rate and counters, the health. (Serialising
/// the resampler's 8192-entry rate ring per error push made the target 100x slower.)
fn stream_image(s: &StreamMonitor) -> Vec<u8> {
    let mut v = s.monitor().to_state_bytes().expect("monitor state");
    let r = s.resampler();
    v.extend(r.last_time().map_or(1u64, f64::to_bits).to_le_bytes());
    for rate in [r.measured_rate_hz(), r.recent_rate_hz()] {
        v.extend(rate.map_or(1u64, f64::to_bits).to_le_bytes());
    }
    v.push(u8::from(r.is_too_slow()));
    v.extend(postcard::to_allocvec(&(r.stats(), s.health())).expect("serialises"));
    v
}

/// Target (a). Returns the number of outputs checked.
pub fn stream_push(data: &[u8], allocs: AllocCount) -> u64 {
    let mut b = Bytes::new(data);
    let Some((monitor, rc)) = monitor_from(&mut b) else {
        return 0;
    };
    let mut chk = OutputChecker::new(monitor.config());
    let n = monitor.layout().motor_count();
    let rate = monitor.config().sample_rate_hz;
    let dt_grid = 1.0 / rate;
    // Upper bound on grid samples one push may emit (max_gap_s / dt + the first sample).
    let max_per_push = (rc.max_gap_s * rate) as u64 + 2;
    let mut s = StreamMonitor::new(monitor, rc).expect("stream");
    let mut t = b.pick(&[0.0, 1.7e9, -3.0, 1e6, 5e-324]);
    let mut speeds = [0.0f64; 8];
    let mut wave = Wave {
        base: 12_000.0,
        amp: 200.0,
        period: 20.0,
        i: 0,
    };
    let mut ops = 0;
    let mut err_pushes = 0u32;
    while !b.is_empty() && ops < 2000 {
        ops += 1;
        let op = b.u8() % 10;
        let mut count = n;
        let mut burst = 1u32;
        let armed = b.pick(&[Some(true), Some(true), None, Some(false)]);
        match op {
            0..=3 => {
                t += dt_grid * b.pick(&[1.0, 0.5, 2.03, 0.9999, 1.0001, 3.0, 0.1, 1.3]);
                wave.next(&mut speeds[..n]);
            }
            4 => {
                t += dt_grid * b.pick(&[1.0, 0.37, 2.0]);
                for v in speeds[..n].iter_mut() {
                    *v = special_speed(&mut b);
                }
            }
            5 => {
                t = match b.u8() % 8 {
                    0 => b.f64_raw(),
                    1 => t - dt_grid * f64::from(b.u8()),
                    2 => t, // duplicate
                    3 => f64::NAN,
                    4 => f64::INFINITY,
                    5 => t + f64::from(b.u8()) * 0.01, // gaps
                    6 => -t,
                    _ => t + 1e-12,
                };
                wave.next(&mut speeds[..n]);
            }
            6 => {
                count = usize::from(b.u8() % 9);
                if count == n {
                    count = n + 1;
                }
                t += dt_grid;
            }
            7 => {
                let now = match b.u8() % 4 {
                    0 => b.f64_raw(),
                    1 => t + dt_grid * f64::from(b.u8()),
                    2 => f64::NAN,
                    _ => t - 1.0,
                };
                let before = allocs();
                let entered = s.tick(now);
                assert_eq!(allocs(), before, "tick allocated");
                if entered {
                    chk.restarted();
                }
                continue;
            }
            _ => {
                burst = 1 + u32::from(b.u8() % 128);
                wave.amp = b.pick(&[0.0, 50.0, 400.0, 2000.0, 1e5]);
                wave.period = f64::from(4 + b.u8() % 64);
                wave.base = b.pick(&[12_000.0, 500.0, 0.0, 30_000.0]);
            }
        }
        for _ in 0..burst {
            if burst > 1 {
                t += dt_grid * if wave.i % 7 == 3 { 0.93 } else { 1.0 };
                wave.next(&mut speeds[..n]);
            }
            let expect_err = count != n || !t.is_finite();
            if expect_err {
                err_pushes += 1;
            }
            // The unchanged-on-error image costs ~100 steps: first 16 errors, then 1 in 32.
            let snapshot = if expect_err && (err_pushes <= 16 || err_pushes % 32 == 0) {
                Some(stream_image(&s))
            } else {
                None
            };
            let row = &speeds[..count.min(8)];
            let unusable = row.iter().any(|v| !v.is_finite() || *v < 0.0);
            let mut emitted = 0u64;
            let before = allocs();
            let res = s.push(t, row, armed, |tg, o| {
                emitted += 1;
                // A grid time within GRID_TOLERANCE_S after the sample counts as reached by it.
                assert!(
                    tg <= t + cbefore_core::resample::GRID_TOLERANCE_S,
                    "grid time {tg} after the sample time {t}"
                );
                chk.check(Some(tg), o);
            });
            let after = allocs();
            match res {
                Ok(outcome) => {
                    assert!(!expect_err, "push accepted a bad row (len {count}, t {t})");
                    assert_eq!(after, before, "push allocated {} times", after - before);
                    assert!(emitted <= max_per_push, "{emitted} outputs from one push");
                    assert_eq!(
                        outcome == PushOutcome::Invalid,
                        unusable,
                        "a row is dropped exactly when a speed is non-finite or negative"
                    );
                    // The stream restarts the windows on a gap and on entering a refused state.
                    if s.events().iter().any(|e| {
                        matches!(
                            e,
                            InputEvent::Gap | InputEvent::TooSlow | InputEvent::InvalidInput
                        )
                    }) {
                        chk.restarted();
                    }
                    match outcome {
                        PushOutcome::Gap | PushOutcome::Accepted => {}
                        PushOutcome::TooSlow => assert_eq!(emitted, 0, "too slow, yet emitted"),
                        PushOutcome::Duplicate | PushOutcome::OutOfOrder | PushOutcome::Invalid => {
                            assert_eq!(emitted, 0, "dropped sample emitted");
                        }
                    }
                    let st = s.status();
                    let refused = matches!(
                        s.health(),
                        cbefore_core::InputHealth::TooSlow
                            | cbefore_core::InputHealth::InvalidInput
                    );
                    if refused {
                        assert_eq!(
                            st.state,
                            MonitorState::Degraded,
                            "refused input is degraded"
                        );
                    }
                }
                Err(_) => {
                    assert!(expect_err, "push failed on a valid row (t {t})");
                    assert_eq!(emitted, 0);
                    if let Some(img) = snapshot {
                        assert!(
                            img == stream_image(&s),
                            "an error changed the stream's state"
                        );
                    }
                }
            }
        }
    }
    chk.checked
}

/// A small valid profile (the base of the structured mutations).
pub fn base_profile(which: u8) -> Profile {
    let mut c = MonitorConfig::preset(["cinego", "datacan75", "damselfly"][usize::from(which % 3)])
        .unwrap();
    if which & 4 != 0 {
        c = c.at_rate(200.0).unwrap();
    }
    c.signals.iter_mut().for_each(|s| {
        s.detrend_window = 1 + s.detrend_window % 7;
        if let cbefore_core::Indicator::Ac1 { window } = &mut s.indicator {
            *window = 3 + *window % 9;
        }
    });
    c.detector_windows = vec![4, 8, 12];
    let layout = MotorLayout::builtin(if which & 8 != 0 {
        "px4-hexax"
    } else {
        "betaflight-quadx"
    })
    .unwrap();
    let refs = (0..c.signals.len())
        .map(|k| SignalReferences {
            loc: Reference::uniform(0.9, 1.0).unwrap(),
            nominal: if k == 0 {
                Reference::normal(0.4, 0.2).unwrap()
            } else {
                Reference::empirical(&[-0.2, 0.1, 1.0 / 3.0, 0.5, 0.7], Some(4)).unwrap()
            },
        })
        .collect();
    Profile::new("fuzz", c, layout, refs).unwrap()
}

fn json_nodes(v: &serde_json::Value, path: &mut Vec<usize>, out: &mut Vec<Vec<usize>>) {
    out.push(path.clone());
    match v {
        serde_json::Value::Array(a) => {
            for (i, x) in a.iter().enumerate() {
                path.push(i);
                json_nodes(x, path, out);
                path.pop();
            }
        }
        serde_json::Value::Object(m) => {
            for (i, (_, x)) in m.iter().enumerate() {
                path.push(i);
                json_nodes(x, path, out);
                path.pop();
            }
        }
        _ => {}
    }
}

fn json_at<'v>(v: &'v mut serde_json::Value, path: &[usize]) -> &'v mut serde_json::Value {
    let mut cur = v;
    for &i in path {
        cur = match cur {
            serde_json::Value::Array(a) => &mut a[i],
            serde_json::Value::Object(m) => m.iter_mut().nth(i).unwrap().1,
            _ => unreachable!(),
        };
    }
    cur
}

fn mutant(b: &mut Bytes<'_>, current: &serde_json::Value) -> serde_json::Value {
    use serde_json::{json, Value};
    match b.u8() % 24 {
        0 => json!(0),
        1 => json!(-1),
        2 => json!(1),
        3 => json!(0.5),
        4 => json!(1e308),
        5 => json!(-1e308),
        6 => json!(5e-324),
        7 => json!(9_007_199_254_740_993u64),
        8 => json!(1_000_000),
        9 => json!(1_000_001),
        10 => json!(u64::MAX),
        11 => json!(-0.0),
        12 => json!(""),
        13 => json!("u_p/ma1/ac3"),
        14 => json!(null),
        15 => json!(true),
        16 => json!([]),
        17 => json!({}),
        18 => json!(2),
        19 => json!(3),
        20 => json!(f64::from(b.u16()) / 1000.0),
        21 => json!(i64::from(b.u16()) - 100),
        22 => {
            // Duplicate or drop an element / key.
            let mut c = current.clone();
            match &mut c {
                Value::Array(a) if !a.is_empty() => {
                    let i = usize::from(b.u8()) % a.len();
                    if b.u8() & 1 == 0 {
                        let x = a[i].clone();
                        a.insert(i, x);
                    } else {
                        a.remove(i);
                    }
                }
                Value::Object(m) if !m.is_empty() => {
                    let key = m.keys().nth(usize::from(b.u8()) % m.len()).unwrap().clone();
                    if b.u8() & 1 == 0 {
                        m.remove(&key);
                    } else {
                        m.insert("unexpected".to_string(), json!(1));
                    }
                }
                _ => {}
            }
            c
        }
        _ => json!(
            [
                "betaflight-quadx",
                "uniform",
                "empirical",
                "normal",
                "cw",
                "ccw",
                "u_q",
                "u_t",
                "ac1",
                "ar2_modulus",
                "none",
                "constant"
            ][usize::from(b.u8()) % 12]
        ),
    }
}

/// Rough number of f64 values a monitor for `p` holds (rings, sorted windows, W1 tables).
pub fn monitor_footprint(p: &Profile) -> usize {
    let c = &p.config;
    let k = c.signals.len();
    let sig: usize = c
        .signals
        .iter()
        .map(|s| s.detrend_window + s.indicator.window())
        .sum();
    let det: usize = c.detector_windows.iter().sum();
    sig + k * det * 8
}

/// Largest monitor the profile target builds (f64 values); bigger accepted profiles are
/// counted and skipped (finding F3: a 1 kB profile may ask for gigabytes).
pub const MAX_FOOTPRINT: usize = 4_000_000;

/// Target (b). Returns true when the document was accepted.
pub fn profile_json(data: &[u8]) -> bool {
    let mut b = Bytes::new(data);
    let text = match b.u8() % 3 {
        0 => match std::str::from_utf8(b.rest()) {
            Ok(s) => s.to_string(),
            Err(_) => return false,
        },
        _ => {
            let base = base_profile(b.u8());
            let mut v: serde_json::Value = serde_json::from_str(&base.to_json().unwrap()).unwrap();
            let n_mut = 1 + b.u8() % 4;
            for _ in 0..n_mut {
                let mut nodes = Vec::new();
                json_nodes(&v, &mut Vec::new(), &mut nodes);
                let path = &nodes[usize::from(b.u16()) % nodes.len()];
                let node = json_at(&mut v, path);
                let new = mutant(&mut b, node);
                *node = new;
            }
            if b.u8() & 1 == 0 {
                serde_json::to_string(&v).unwrap()
            } else {
                serde_json::to_string_pretty(&v).unwrap()
            }
        }
    };
    let Ok(p) = Profile::from_json(&text) else {
        return false;
    };
    let json = p.to_json().expect("an accepted profile serialises");
    let q = Profile::from_json(&json).expect("a written profile reads back");
    assert!(p == q, "profile round trip changed it:\n{text}");
    assert_eq!(json, q.to_json().unwrap(), "profile text round trip");
    assert!(p.validate().is_ok());
    if monitor_footprint(&p) > MAX_FOOTPRINT {
        return true;
    }
    let mut m = p.monitor().expect("an accepted profile builds a monitor");
    let mut chk = OutputChecker::new(m.config());
    let n = m.layout().motor_count();
    let mut speeds = vec![0.0; n];
    let mut wave = Wave {
        base: 12_000.0,
        amp: 300.0,
        period: 16.0,
        i: 0,
    };
    for i in 0..64 {
        wave.next(&mut speeds);
        if i == 40 {
            speeds[0] = f64::NAN;
        }
        let o = m.step(&speeds, Some(true)).expect("right motor count");
        chk.check(None, o);
    }
    assert!(m.step(&speeds[..n - 1], None).is_err());
    true
}

/// Target (c). Returns true when the mutated state was accepted.
pub fn restore_state(data: &[u8], allocs: AllocCount, strict: Strict) -> bool {
    let mut b = Bytes::new(data);
    let Some((mut a, _)) = monitor_from(&mut b) else {
        return false;
    };
    let n = a.layout().motor_count();
    let mut speeds = vec![0.0; n];
    let mut wave = Wave {
        base: 12_000.0,
        amp: b.pick(&[50.0, 400.0, 2000.0]),
        period: f64::from(4 + b.u8() % 40),
        i: 0,
    };
    let prefix = usize::from(b.u8()) * 2;
    for i in 0..prefix {
        wave.next(&mut speeds);
        if i % 29 == 5 {
            speeds[i % n] = f64::NAN;
        }
        a.step(&speeds, Some(true)).unwrap();
    }
    let mut bytes = a.to_state_bytes().expect("state");
    if b.u8() % 8 == 0 {
        bytes = b.rest().to_vec(); // raw bytes
    } else {
        for _ in 0..(1 + b.u8() % 6) {
            let len = bytes.len().max(1);
            let pos = usize::from(b.u16()) % len;
            match b.u8() % 6 {
                0 => {
                    if let Some(x) = bytes.get_mut(pos) {
                        *x = b.u8();
                    }
                }
                1 => {
                    if let Some(x) = bytes.get_mut(pos) {
                        *x ^= 1 << (b.u8() % 8);
                    }
                }
                2 => bytes.truncate(pos),
                3 => {
                    let v = b.u8();
                    bytes.insert(pos.min(bytes.len()), v);
                }
                4 => {
                    // Overwrite 8 bytes (an f64 or a long varint) at pos.
                    let v = b.pick(&[0xFFu8, 0x80, 0x00, 0x7F]);
                    for x in bytes.iter_mut().skip(pos).take(8) {
                        *x = v;
                    }
                }
                _ => bytes.extend_from_slice(&b.rest()[..b.rest().len().min(4)]),
            }
        }
    }
    // The monitor that restores has its own history, so "unchanged on error" means something.
    let mut m = a.clone();
    m.reset();
    for _ in 0..(prefix / 3) {
        wave.next(&mut speeds);
        m.step(&speeds, None).unwrap();
    }
    let before = format!("{m:?}");
    if m.restore_state(&bytes).is_err() {
        assert!(
            before == format!("{m:?}"),
            "a rejected state changed the monitor"
        );
        return false;
    }
    let again = m.to_state_bytes().expect("re-serialise");
    let mut m2 = a.clone();
    m2.restore_state(&again)
        .expect("a re-serialised accepted state is accepted");
    let mut chk = OutputChecker::new(m.config());
    chk.forget();
    chk.semantic = strict.restore_semantics;
    for i in 0..48 {
        wave.next(&mut speeds);
        if i == 30 {
            speeds[n - 1] = f64::INFINITY;
        }
        let before = allocs();
        let o = m.step(&speeds, Some(true)).expect("right motor count");
        let after = allocs();
        if strict.restore_alloc {
            assert_eq!(after, before, "a restored monitor allocated while stepping");
        }
        chk.check(None, o);
        let o2 = m2.step(&speeds, Some(true)).unwrap();
        assert!(
            format!("{o:?}") == format!("{o2:?}"),
            "restored copies diverged"
        );
    }
    true
}
