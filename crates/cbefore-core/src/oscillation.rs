//! The bounded-oscillation advisory: a sustained, motor-saturated limit cycle whose attitude
//! stays bounded, told apart from a loss of control (docs/algorithm.md section 14).
//!
//! A rate controller with too much gain (ArduCopter rate P or D raised, P 1.0 with a 5 Hz gyro
//! filter) can settle into a violent but bounded limit cycle: the motors bang between their
//! limits for tens of seconds while roll and pitch stay within ~20-40 deg. The cascade sees
//! critical slowing down and stays in `loc`, yet by eq. 1 (|roll| or |pitch| > 90 deg) it is
//! not a loss of control. The pilot still wants to know, separately from the LOC forecast.
//!
//! The rule, PX4 FailureDetector style (a level, a time, hysteresis in both):
//!
//! * **Amplitude** `A`: over the last `window_s` of samples,
//!   `sqrt(var(u_p) + var(u_q)) / mean(u_t)`: the rotor-speed differences' amplitude relative
//!   to the collective (dimensionless). Measured on the SITL set: <= 0.01 in nominal flight,
//!   ~2.0 in a motor-saturated oscillation of a plus quad (opposite motors in antiphase between
//!   0 and full), touch-downs up to ~0.7 s above 0.5.
//! * **Bounded attitude**: the caller's tilt `max(|roll|, |pitch|)` is known and at most
//!   `max_tilt_deg` (PX4's `FD_FAIL_R`/`FD_FAIL_P` default, 60 deg).
//! * **Enter** once `A >= amplitude_on` *and* the attitude is bounded held for `trigger_s`
//!   without a break. **Leave** at once when the tilt exceeds `max_tilt_deg` or is unknown (the
//!   rule cannot vouch for a bounded cycle it cannot see), or once `A < amplitude_off` (or
//!   undefined) held for `release_s`.
//!
//! Why persistence decides: on the SITL set the rotor signature of a crash is the same as that
//! of a bounded oscillation at onset (A ~2, motors saturated); what differs is that the crashes
//! exceed 60 deg within 0.6-1.2 s of `A` first reaching 0.5, while the bounded cycles last
//! 30 s and more. `trigger_s` (default 1.5 s) sits between.
//!
//! O(1) per sample from running sums over three rings, recomputed exactly from the rings each
//! time they wrap (so the rounding residue of a long flight cannot accumulate); nothing is
//! allocated after construction; the output depends only on the inputs (deterministic).

use serde::{Deserialize, Serialize};

use crate::error::{invalid, Result};
use crate::layout::AxisSignals;
use crate::ring::Ring;

/// Parameters of the advisory (module doc). Times in seconds, the tilt in degrees, the
/// amplitude levels dimensionless (relative to the collective).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OscillationConfig {
    /// The rule runs at all. Default true (it needs the caller's tilt to ever fire).
    pub enabled: bool,
    /// Window of the amplitude, s. [0.05, 10], default 1.0.
    pub window_s: f64,
    /// Amplitude at or above which the oscillation counts as present. (0, 100], default 0.5.
    pub amplitude_on: f64,
    /// Amplitude below which it counts as gone. [0, amplitude_on], default 0.3.
    pub amplitude_off: f64,
    /// Time the amplitude and the bounded attitude must hold to enter, s. [0.1, 60],
    /// default 1.5.
    pub trigger_s: f64,
    /// Time the amplitude must stay below `amplitude_off` to leave, s. [0, 60], default 0.5.
    pub release_s: f64,
    /// Largest tilt `max(|roll|, |pitch|)` of a bounded oscillation, deg. (0, 90], default 60.
    pub max_tilt_deg: f64,
}

impl Default for OscillationConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            window_s: 1.0,
            amplitude_on: 0.5,
            amplitude_off: 0.3,
            trigger_s: 1.5,
            release_s: 0.5,
            max_tilt_deg: 60.0,
        }
    }
}

impl OscillationConfig {
    /// True when every field has its default (a profile then leaves the section out).
    pub fn is_default(&self) -> bool {
        *self == Self::default()
    }

    /// Checks every field; the error names the field and its allowed range.
    pub fn validate(&self) -> Result<()> {
        let within = |v: f64, lo: f64, hi: f64| v.is_finite() && (lo..=hi).contains(&v);
        if !within(self.window_s, 0.05, 10.0) {
            return Err(invalid(
                "oscillation.window_s",
                self.window_s,
                "[0.05, 10] s",
            ));
        }
        if !(within(self.amplitude_on, 0.0, 100.0) && self.amplitude_on > 0.0) {
            return Err(invalid(
                "oscillation.amplitude_on",
                self.amplitude_on,
                "(0, 100]",
            ));
        }
        if !within(self.amplitude_off, 0.0, self.amplitude_on) {
            return Err(invalid(
                "oscillation.amplitude_off",
                self.amplitude_off,
                "[0, amplitude_on]",
            ));
        }
        if !within(self.trigger_s, 0.1, 60.0) {
            return Err(invalid(
                "oscillation.trigger_s",
                self.trigger_s,
                "[0.1, 60] s",
            ));
        }
        if !within(self.release_s, 0.0, 60.0) {
            return Err(invalid(
                "oscillation.release_s",
                self.release_s,
                "[0, 60] s",
            ));
        }
        if !(within(self.max_tilt_deg, 0.0, 90.0) && self.max_tilt_deg > 0.0) {
            return Err(invalid(
                "oscillation.max_tilt_deg",
                self.max_tilt_deg,
                "(0, 90] deg",
            ));
        }
        Ok(())
    }
}

/// Running sums of `u_p`, `u_p^2`, `u_q`, `u_q^2` and `u_t` over the window.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
struct Sums {
    p: f64,
    pp: f64,
    q: f64,
    qq: f64,
    t: f64,
}

impl Sums {
    fn add(&mut self, p: f64, q: f64, t: f64, sign: f64) {
        self.p += sign * p;
        self.pp += sign * p * p;
        self.q += sign * q;
        self.qq += sign * q * q;
        self.t += sign * t;
    }
}

fn finite_or_zero(v: f64) -> f64 {
    if v.is_finite() {
        v
    } else {
        0.0
    }
}

/// The advisory's state machine over one vehicle's samples (module doc).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct OscillationRule {
    config: OscillationConfig,
    trigger: u64,
    release: u64,
    p: Ring,
    q: Ring,
    t: Ring,
    sums: Sums,
    /// Samples since the last non-finite input (`u64::MAX`: none since the reset).
    since_bad: u64,
    on_count: u64,
    off_count: u64,
    active: bool,
    amplitude: f64,
}

/// `ceil(s * rate)` samples, at least 1.
fn samples(s: f64, rate_hz: f64) -> u64 {
    (libm::ceil(s * rate_hz - 1e-9) as u64).max(1)
}

impl OscillationRule {
    /// The rule at `rate_hz` samples per second; validates `config`.
    pub fn new(config: OscillationConfig, rate_hz: f64) -> Result<Self> {
        config.validate()?;
        let n = (libm::round(config.window_s * rate_hz) as usize).max(2);
        Ok(Self {
            config,
            trigger: samples(config.trigger_s, rate_hz),
            release: if config.release_s > 0.0 {
                samples(config.release_s, rate_hz)
            } else {
                0
            },
            p: Ring::new(n),
            q: Ring::new(n),
            t: Ring::new(n),
            sums: Sums::default(),
            since_bad: u64::MAX,
            on_count: 0,
            off_count: 0,
            active: false,
            amplitude: f64::NAN,
        })
    }

    /// The parameters.
    pub fn config(&self) -> &OscillationConfig {
        &self.config
    }

    /// Window length, samples.
    pub fn window(&self) -> usize {
        self.p.capacity()
    }

    /// True while the advisory is on.
    pub fn is_active(&self) -> bool {
        self.active
    }

    /// The last amplitude `A` (NaN while the window fills, with a non-finite speed in it, or
    /// with a collective <= 0).
    pub fn amplitude(&self) -> f64 {
        self.amplitude
    }

    /// Feeds one sample's rotor-speed signals and the tilt `max(|roll|, |pitch|)` in degrees
    /// (NaN: unknown); true while the advisory is on.
    pub fn step(&mut self, s: &AxisSignals, tilt_deg: f64) -> bool {
        self.amplitude = self.push(s.roll, s.pitch, s.collective);
        if !self.config.enabled {
            return false;
        }
        let bounded = tilt_deg.is_finite() && tilt_deg.abs() <= self.config.max_tilt_deg;
        let high = self.amplitude >= self.config.amplitude_on;
        if self.active {
            if !bounded {
                self.active = false;
                self.on_count = 0;
            } else if self.amplitude >= self.config.amplitude_off {
                self.off_count = 0;
            } else {
                self.off_count += 1;
                if self.off_count >= self.release {
                    self.active = false;
                    self.on_count = 0;
                }
            }
        } else {
            self.on_count = if high && bounded {
                self.on_count + 1
            } else {
                0
            };
            if self.on_count >= self.trigger {
                self.active = true;
                self.off_count = 0;
            }
        }
        self.active
    }

    fn push(&mut self, p: f64, q: f64, t: f64) -> f64 {
        // A non-finite value is stored as 0 (the sums stay finite) and makes the amplitude
        // undefined while it is in the window.
        let bad = !(p.is_finite() && q.is_finite() && t.is_finite());
        self.since_bad = if bad {
            0
        } else {
            self.since_bad.saturating_add(1)
        };
        let (p, q, t) = (finite_or_zero(p), finite_or_zero(q), finite_or_zero(t));
        let old_p = self.p.push(p);
        let old_q = self.q.push(q);
        let old_t = self.t.push(t);
        if let (Some(op), Some(oq), Some(ot)) = (old_p, old_q, old_t) {
            self.sums.add(op, oq, ot, -1.0);
        }
        self.sums.add(p, q, t, 1.0);
        if self.p.head() == 0 && self.p.is_full() {
            self.recompute();
        }
        if !self.p.is_full() || self.since_bad < self.p.len() as u64 {
            return f64::NAN;
        }
        let n = self.p.len() as f64;
        let mean_t = self.sums.t / n;
        if mean_t.is_nan() || mean_t <= 0.0 {
            return f64::NAN;
        }
        let var = |s: f64, ss: f64| (ss / n - (s / n) * (s / n)).max(0.0);
        libm::sqrt(var(self.sums.p, self.sums.pp) + var(self.sums.q, self.sums.qq)) / mean_t
    }

    /// Exact sums from the rings (on every wrap).
    fn recompute(&mut self) {
        let mut s = Sums::default();
        for ((p, q), t) in self.p.iter().zip(self.q.iter()).zip(self.t.iter()) {
            s.add(p, q, t, 1.0);
        }
        self.sums = s;
    }

    /// Forgets the window and the timers (after a restart of the monitor's windows).
    pub fn reset(&mut self) {
        self.p.clear();
        self.q.clear();
        self.t.clear();
        self.sums = Sums::default();
        self.since_bad = u64::MAX;
        self.on_count = 0;
        self.off_count = 0;
        self.active = false;
        self.amplitude = f64::NAN;
    }

    /// Internal invariants hold and the sizes match `config` at `rate_hz` (restored snapshots).
    pub fn is_consistent_with(&self, config: &OscillationConfig, rate_hz: f64) -> bool {
        match Self::new(*config, rate_hz) {
            Ok(fresh) => {
                fresh.config == self.config
                    && fresh.trigger == self.trigger
                    && fresh.release == self.release
                    && [&self.p, &self.q, &self.t]
                        .iter()
                        .all(|r| r.is_consistent() && r.capacity() == fresh.window())
                    && self.p.len() == self.q.len()
                    && self.q.len() == self.t.len()
                    && self.p.head() == self.q.head()
                    && self.q.head() == self.t.head()
            }
            Err(_) => false,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use alloc::vec::Vec;
    use proptest::prelude::*;

    fn sig(p: f64, q: f64, t: f64) -> AxisSignals {
        AxisSignals {
            roll: p,
            pitch: q,
            yaw: 0.0,
            collective: t,
        }
    }

    /// The amplitude of the last `n` samples computed directly (two-pass, population variance).
    fn batch_amplitude(xs: &[(f64, f64, f64)]) -> f64 {
        let n = xs.len() as f64;
        let mean = |f: &dyn Fn(&(f64, f64, f64)) -> f64| xs.iter().map(f).sum::<f64>() / n;
        let (mp, mq, mt) = (mean(&|x| x.0), mean(&|x| x.1), mean(&|x| x.2));
        let vp = xs.iter().map(|x| (x.0 - mp) * (x.0 - mp)).sum::<f64>() / n;
        let vq = xs.iter().map(|x| (x.1 - mq) * (x.1 - mq)).sum::<f64>() / n;
        if mt > 0.0 {
            libm::sqrt(vp + vq) / mt
        } else {
            f64::NAN
        }
    }

    #[test]
    fn hand_computed_amplitude() {
        // window 4 at 4 Hz (1 s): u_p = [0, 2, 0, 2] (var 1), u_q = [1, 1, 1, 1] (var 0),
        // u_t = 2 -> A = sqrt(1) / 2 = 0.5.
        let mut r = OscillationRule::new(OscillationConfig::default(), 4.0).unwrap();
        assert_eq!(r.window(), 4);
        for p in [0.0, 2.0, 0.0] {
            r.step(&sig(p, 1.0, 2.0), 10.0);
            assert!(r.amplitude().is_nan());
        }
        r.step(&sig(2.0, 1.0, 2.0), 10.0);
        assert!((r.amplitude() - 0.5).abs() < 1e-15, "{}", r.amplitude());
    }

    /// A 5 Hz antiphase oscillation of amplitude `a` around a collective of 7000 at 200 Hz.
    fn cycle(i: usize, a: f64) -> AxisSignals {
        let ph = 2.0 * core::f64::consts::PI * 5.0 * i as f64 / 200.0;
        sig(a * libm::sin(ph), a * libm::cos(ph), 7000.0)
    }

    #[test]
    fn enters_after_the_trigger_time_and_leaves_on_tilt_at_once() {
        let cfg = OscillationConfig::default();
        let mut r = OscillationRule::new(cfg, 200.0).unwrap();
        // A = sqrt(a^2/2 + a^2/2) / 7000 = 2 for a = 14000.
        let mut first = None;
        for i in 0..1000 {
            if r.step(&cycle(i, 14_000.0), 20.0) && first.is_none() {
                first = Some(i);
            }
        }
        assert!((r.amplitude() - 2.0).abs() < 1e-9, "{}", r.amplitude());
        // window full at sample 199 (A defined), then 300 samples (1.5 s) of A >= 0.5.
        assert_eq!(first, Some(199 + 300 - 1));
        assert!(r.is_active());
        // one sample beyond 60 deg ends it at once, and a new trigger time is needed
        assert!(!r.step(&cycle(1000, 14_000.0), 61.0));
        for i in 1001..1300 {
            assert!(!r.step(&cycle(i, 14_000.0), 20.0), "{i}");
        }
        assert!(r.step(&cycle(1300, 14_000.0), 20.0));
        // unknown tilt: it cannot vouch for a bounded cycle
        assert!(!r.step(&cycle(1301, 14_000.0), f64::NAN));
    }

    #[test]
    fn tilt_unknown_or_large_never_enters_and_short_spells_do_not_count() {
        for tilt in [f64::NAN, 60.5, -75.0] {
            let mut r = OscillationRule::new(OscillationConfig::default(), 200.0).unwrap();
            assert!(
                (0..2000).all(|i| !r.step(&cycle(i, 14_000.0), tilt)),
                "{tilt}"
            );
        }
        // a short violent spell (0.3 s): the 1 s window keeps A >= 0.5 for ~1.2 s (until
        // fewer than 1/16 of the window hold it), still short of the 1.5 s trigger
        let mut r = OscillationRule::new(OscillationConfig::default(), 200.0).unwrap();
        for i in 0..3000 {
            let a = if (1000..1060).contains(&i) {
                14_000.0
            } else {
                10.0
            };
            assert!(!r.step(&cycle(i, a), 5.0), "{i}");
        }
    }

    #[test]
    fn release_needs_the_low_amplitude_for_release_s() {
        let cfg = OscillationConfig::default();
        let mut r = OscillationRule::new(cfg, 200.0).unwrap();
        for i in 0..600 {
            r.step(&cycle(i, 14_000.0), 20.0);
        }
        assert!(r.is_active());
        // calm: A decays as the window slides; off after A < 0.3 held 100 samples (0.5 s)
        let mut off = None;
        for i in 600..1200 {
            if !r.step(&cycle(i, 0.0), 20.0) {
                off = Some(i);
                break;
            }
        }
        let off = off.unwrap();
        // the amplitude falls below 0.3 once fewer than ~2.25 % of the window hold the cycle
        // (sqrt(f * 4) < 0.3): ~196 samples after the calm starts, then 100 more
        assert!((600 + 190..600 + 200 + 100).contains(&off), "{off}");
    }

    #[test]
    fn disabled_never_fires_but_reports_the_amplitude() {
        let cfg = OscillationConfig {
            enabled: false,
            ..OscillationConfig::default()
        };
        let mut r = OscillationRule::new(cfg, 200.0).unwrap();
        assert!((0..1000).all(|i| !r.step(&cycle(i, 14_000.0), 10.0)));
        assert!(r.amplitude() > 1.9);
    }

    #[test]
    fn validation_names_the_field() {
        let d = OscillationConfig::default();
        d.validate().unwrap();
        let cases: [(OscillationConfig, &str); 6] = [
            (OscillationConfig { window_s: 0.0, ..d }, "window_s"),
            (
                OscillationConfig {
                    amplitude_on: 0.0,
                    ..d
                },
                "amplitude_on",
            ),
            (
                OscillationConfig {
                    amplitude_off: 0.6,
                    ..d
                },
                "amplitude_off",
            ),
            (
                OscillationConfig {
                    trigger_s: f64::NAN,
                    ..d
                },
                "trigger_s",
            ),
            (
                OscillationConfig {
                    release_s: -1.0,
                    ..d
                },
                "release_s",
            ),
            (
                OscillationConfig {
                    max_tilt_deg: 91.0,
                    ..d
                },
                "max_tilt_deg",
            ),
        ];
        for (c, field) in cases {
            let e = alloc::format!("{}", c.validate().unwrap_err());
            assert!(e.contains(field), "{field}: {e}");
        }
    }

    proptest! {
        /// The running-sum amplitude equals a direct two-pass computation over the window, with
        /// NaN exactly while the window fills or holds a non-finite value.
        #[test]
        fn amplitude_matches_batch(
            xs in proptest::collection::vec(
                (-2e4f64..2e4, -2e4f64..2e4, 0.0f64..2e4), 1..700),
            window in 2usize..120,
            nan_at in proptest::option::of(0usize..700),
        ) {
            let rate = window as f64; // window_s = 1 s
            let mut r = OscillationRule::new(OscillationConfig::default(), rate).unwrap();
            prop_assert_eq!(r.window(), window);
            let mut seen: Vec<(f64, f64, f64)> = Vec::new();
            for (i, &(p, q, t)) in xs.iter().enumerate() {
                let p = if Some(i) == nan_at { f64::NAN } else { p };
                r.step(&sig(p, q, t), 0.0);
                seen.push((p, q, t));
                let a = r.amplitude();
                if seen.len() < window {
                    prop_assert!(a.is_nan());
                    continue;
                }
                let last = &seen[seen.len() - window..];
                if last.iter().any(|x| !x.0.is_finite()) {
                    prop_assert!(a.is_nan(), "{} {}", i, a);
                    continue;
                }
                let b = batch_amplitude(last);
                if b.is_nan() {
                    prop_assert!(a.is_nan());
                } else {
                    // running sums of values up to 2e4 over <= 120 samples: absolute error of the
                    // variance ~1e-16 * 4e8 * 120, relative to the collective
                    let tol = 1e-6 * (1.0 + b);
                    prop_assert!((a - b).abs() <= tol, "{} {} {}", i, a, b);
                }
            }
        }
    }
}
