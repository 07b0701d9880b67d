//! The early-warning indicator `E_k` of one signal, chosen per signal in the profile: the
//! paper's lag-1 autocorrelation ([`crate::ac1`]), the modulus of an AR(2) fit's complex root
//! pair ([`crate::ar2`]) or that pair's damping `1 - zeta`. Each maps a detrended rotor-speed
//! difference to a number in [-1, 1] (AC1) or [0, 1] (AR(2)) per sample, O(1) and
//! allocation-free, so the Bayesian
//! detectors and the cascade run on either unchanged; only the assumed LOC reference differs
//! ([`Indicator::assumed_loc_range`], derivation in docs/algorithm.md section 13).

use serde::{Deserialize, Serialize};

use crate::ac1::Ac1Window;
use crate::ar2::{Ar2Config, Ar2Status, Ar2Trend, Ar2Window};
use crate::config::MAX_WINDOW;
use crate::error::{invalid, Error, Result};

/// Names of the indicator kinds, as in profiles (`"kind"`) and on the command line.
pub const INDICATOR_KINDS: [&str; 3] = ["ac1", "ar2_modulus", "ar2_damping"];

/// Damping ratio below which an oscillatory mode counts as at LOC for the assumed AR(2)
/// LOC reference (docs/algorithm.md section 13).
pub const AR2_LOC_DAMPING_RATIO: f64 = 0.1;
/// Highest frequency of the controller-induced oscillation the assumed AR(2) LOC reference
/// covers, Hz (5-10 Hz on small quadrotors; a faster mode is tighter to the unit circle).
pub const AR2_LOC_MODE_HZ: f64 = 10.0;

/// Which indicator an early-warning signal computes from its detrended signal.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum Indicator {
    /// Lag-1 autocorrelation over `window` samples (`W_AC`, >= 3): the paper's `E_k`.
    Ac1 {
        /// `W_AC`, samples (3..=100000).
        window: usize,
    },
    /// Modulus of the complex root pair of an AR(2) fit at lags `(L, 2L)` ([`Ar2Config`]).
    Ar2Modulus(Ar2Config),
    /// `1 - zeta`, the damping ratio of the same fit's complex root pair
    /// ([`crate::Ar2Output::damping_indicator`]): the modulus made independent of the mode's
    /// frequency and of the lag (issue 12: big tilt steps ring at 1-3 Hz, whose well-damped
    /// root sits as near the unit circle at a 10 ms lag as the 5-6 Hz LOC oscillation's).
    Ar2Damping(Ar2Config),
}

impl Indicator {
    /// The kind's name (`ac1`, `ar2_modulus`; [`INDICATOR_KINDS`]).
    pub fn kind(&self) -> &'static str {
        match self {
            Indicator::Ac1 { .. } => INDICATOR_KINDS[0],
            Indicator::Ar2Modulus(_) => INDICATOR_KINDS[1],
            Indicator::Ar2Damping(_) => INDICATOR_KINDS[2],
        }
    }

    /// Samples in the indicator's trailing window (`W_AC` or the AR(2) `N`).
    pub fn window(&self) -> usize {
        match self {
            Indicator::Ac1 { window } => *window,
            Indicator::Ar2Modulus(c) | Indicator::Ar2Damping(c) => c.window,
        }
    }

    /// The AR(2) configuration of either AR(2) kind.
    pub fn ar2(&self) -> Option<&Ar2Config> {
        match self {
            Indicator::Ac1 { .. } => None,
            Indicator::Ar2Modulus(c) | Indicator::Ar2Damping(c) => Some(c),
        }
    }

    /// Label part: `ac50` (the paper's form, as in version-1 profiles), `ar625l5` (modulus)
    /// or `ad625l5` (damping), with `n` appended for no intercept and `f<fraction>` for an
    /// amplitude floor.
    pub fn label(&self) -> alloc::string::String {
        match self {
            Indicator::Ac1 { window } => alloc::format!("ac{window}"),
            Indicator::Ar2Modulus(c) | Indicator::Ar2Damping(c) => {
                let tag = if self.kind() == INDICATOR_KINDS[2] {
                    "ad"
                } else {
                    "ar"
                };
                let mut s = alloc::format!("{tag}{}l{}", c.window, c.lag);
                if c.trend == Ar2Trend::None {
                    s.push('n');
                }
                if c.min_rms_fraction > 0.0 {
                    s.push_str(&alloc::format!("f{}", c.min_rms_fraction));
                }
                s
            }
        }
    }

    /// Checks the parameters; errors name `{field}.window`, `{field}.lag`, ...
    pub fn validate(&self, field: &str) -> Result<()> {
        match self {
            Indicator::Ac1 { window } => {
                if *window < 3 || *window > MAX_WINDOW {
                    return Err(invalid(
                        &alloc::format!("{field}.window"),
                        window,
                        "3..=100000 samples",
                    ));
                }
                Ok(())
            }
            Indicator::Ar2Modulus(c) | Indicator::Ar2Damping(c) => {
                c.validate().map_err(|e| match e {
                    Error::InvalidConfig {
                        field: f,
                        value,
                        allowed,
                    } => Error::InvalidConfig {
                        field: alloc::format!("{field}.{}", f.trim_start_matches("ar2.")),
                        value,
                        allowed,
                    },
                    other => other,
                })
            }
        }
    }

    /// The same indicator with its windows scaled by `scale` (a rate change), each rounded to
    /// whole samples and kept at its minimum (AC1 window >= 3, AR(2) lag >= 1 and window
    /// >= `2 L + parameters + 2`).
    pub fn scaled(&self, scale: f64) -> Self {
        let sc = |v: usize, min: usize| ((libm::round(v as f64 * scale)) as usize).max(min);
        match self {
            Indicator::Ac1 { window } => Indicator::Ac1 {
                window: sc(*window, 3),
            },
            Indicator::Ar2Modulus(c) | Indicator::Ar2Damping(c) => {
                let lag = sc(c.lag, 1);
                let window = sc(c.window, 2 * lag + c.trend.parameters() + 2);
                let c = Ar2Config { window, lag, ..*c };
                match self {
                    Indicator::Ar2Damping(_) => Indicator::Ar2Damping(c),
                    _ => Indicator::Ar2Modulus(c),
                }
            }
        }
    }

    /// The range of the assumed LOC reference `U[lo, 1]` of this indicator at `rate_hz`, used
    /// when no LOC flight exists.
    ///
    /// * AC1: the paper's [`crate::ASSUMED_LOC_RANGE`], [0.9, 1].
    /// * AR(2) modulus: a mode `s = -zeta w_n +- i w_n sqrt(1 - zeta^2)` sampled every
    ///   `tau = L / rate_hz` seconds has the discrete root modulus `exp(-zeta w_n tau)` at lag
    ///   `L`; LOC is `zeta -> 0`, modulus 1. The range covers damping ratios `0..=`
    ///   [`AR2_LOC_DAMPING_RATIO`] of modes up to [`AR2_LOC_MODE_HZ`]:
    ///   `lo = exp(-2 pi zeta_max f_max tau)` (0.939 at a 10 ms lag), so it means the same
    ///   physical margin at every telemetry rate.
    /// * AR(2) damping `1 - zeta`: damping ratios `0..=` [`AR2_LOC_DAMPING_RATIO`] directly,
    ///   `[1 - zeta_max, 1]` = [0.9, 1], at every rate, lag and mode frequency.
    pub fn assumed_loc_range(&self, rate_hz: f64) -> (f64, f64) {
        match self {
            Indicator::Ac1 { .. } => crate::builder::ASSUMED_LOC_RANGE,
            Indicator::Ar2Modulus(c) => {
                let tau = c.lag as f64 / rate_hz;
                let lo = libm::exp(
                    -2.0 * core::f64::consts::PI * AR2_LOC_DAMPING_RATIO * AR2_LOC_MODE_HZ * tau,
                );
                (lo, 1.0)
            }
            Indicator::Ar2Damping(_) => (1.0 - AR2_LOC_DAMPING_RATIO, 1.0),
        }
    }
}

/// The running state of one signal's indicator (what [`crate::Monitor`] steps per sample).
// One per signal, held in place in a Vec built once: the size difference costs a few hundred
// bytes per monitor, a Box would cost a pointer chase per sample.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum IndicatorWindow {
    /// Rolling AC1.
    Ac1(Ac1Window),
    /// Rolling AR(2) fit, with whether its last output was `Flat`.
    Ar2 {
        /// The estimator.
        window: Ar2Window,
        /// The last output's status was [`Ar2Status::Flat`].
        flat: bool,
        /// The indicator is the damping `1 - zeta` ([`Indicator::Ar2Damping`]), else the
        /// modulus.
        #[serde(default)]
        damping: bool,
    },
}

impl IndicatorWindow {
    /// The state of `indicator`, allocated once (validates it).
    pub fn new(indicator: &Indicator) -> Result<Self> {
        Ok(match indicator {
            Indicator::Ac1 { window } => IndicatorWindow::Ac1(Ac1Window::new(*window)?),
            Indicator::Ar2Modulus(c) | Indicator::Ar2Damping(c) => IndicatorWindow::Ar2 {
                window: Ar2Window::new(*c)?,
                flat: false,
                damping: matches!(indicator, Indicator::Ar2Damping(_)),
            },
        })
    }

    /// Feeds one detrended value and the sample's mean absolute rotor speed (read by the
    /// AR(2) amplitude floor only); returns `E_k` (NaN when undefined, as each indicator's
    /// NaN policy says).
    pub fn step(&mut self, v: f64, level: f64) -> f64 {
        match self {
            IndicatorWindow::Ac1(a) => a.step(v),
            IndicatorWindow::Ar2 {
                window,
                flat,
                damping,
            } => {
                let out = window.step(v, level);
                *flat = out.status == Ar2Status::Flat;
                if *damping {
                    out.damping_indicator()
                } else {
                    out.indicator()
                }
            }
        }
    }

    /// The indicator is undefined or degenerate because the signal is flat (AC1: NaN for zero
    /// variance; AR(2): singular normal equations, indicator 0).
    pub fn is_flat(&self) -> bool {
        match self {
            IndicatorWindow::Ac1(a) => a.is_flat(),
            IndicatorWindow::Ar2 { flat, .. } => *flat,
        }
    }

    /// Forgets all samples.
    pub fn reset(&mut self) {
        match self {
            IndicatorWindow::Ac1(a) => a.reset(),
            IndicatorWindow::Ar2 { window, flat, .. } => {
                window.restart();
                *flat = false;
            }
        }
    }

    /// This state belongs to `indicator` and its invariants hold (for restored snapshots).
    pub fn is_consistent_with(&self, indicator: &Indicator) -> bool {
        match (self, indicator) {
            (IndicatorWindow::Ac1(a), Indicator::Ac1 { window }) => {
                a.window() == *window && a.is_consistent()
            }
            (
                IndicatorWindow::Ar2 {
                    window, damping, ..
                },
                Indicator::Ar2Modulus(c),
            ) => !*damping && window.config() == c && window.is_consistent(),
            (
                IndicatorWindow::Ar2 {
                    window, damping, ..
                },
                Indicator::Ar2Damping(c),
            ) => *damping && window.config() == c && window.is_consistent(),
            _ => false,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn serde_is_tagged_and_strict() {
        let a = Indicator::Ac1 { window: 50 };
        assert_eq!(
            serde_json::to_string(&a).unwrap(),
            r#"{"kind":"ac1","window":50}"#
        );
        let r = Indicator::Ar2Modulus(Ar2Config::default());
        let text = serde_json::to_string(&r).unwrap();
        assert_eq!(
            text,
            r#"{"kind":"ar2_modulus","window":625,"lag":5,"trend":"constant","min_rms_fraction":0.0}"#
        );
        assert_eq!(serde_json::from_str::<Indicator>(&text).unwrap(), r);
        for bad in [
            r#"{"kind":"ac1","window":50,"lag":3}"#,
            r#"{"kind":"ar2_modulus","window":625,"lag":5,"trend":"constant","min_rms_fraction":0.0,"x":1}"#,
            r#"{"kind":"ac2","window":50}"#,
            r#"{"window":50}"#,
        ] {
            assert!(serde_json::from_str::<Indicator>(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn labels_and_validation_name_the_field() {
        assert_eq!(Indicator::Ac1 { window: 50 }.label(), "ac50");
        let c = Ar2Config {
            trend: Ar2Trend::None,
            min_rms_fraction: 0.001,
            ..Ar2Config::default()
        };
        assert_eq!(Indicator::Ar2Modulus(c).label(), "ar625l5nf0.001");
        let e = Indicator::Ac1 { window: 2 }.validate("signals[1].indicator");
        assert!(alloc::format!("{}", e.unwrap_err()).contains("signals[1].indicator.window"));
        let bad = Indicator::Ar2Modulus(Ar2Config {
            lag: 0,
            ..Ar2Config::default()
        });
        match bad.validate("signals[0].indicator") {
            Err(Error::InvalidConfig { field, .. }) => {
                assert_eq!(field, "signals[0].indicator.lag")
            }
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn scaling_keeps_minimums() {
        let r = Indicator::Ar2Modulus(Ar2Config::default()).scaled(0.4);
        assert_eq!((r.window(), r.label().as_str()), (250, "ar250l2"));
        let tiny = Indicator::Ar2Modulus(Ar2Config::default()).scaled(0.001);
        tiny.validate("x").unwrap();
        assert_eq!(Indicator::Ac1 { window: 25 }.scaled(0.01).window(), 3);
    }

    #[test]
    fn assumed_ar2_loc_range_is_the_damping_margin_at_the_lag() {
        // exp(-2 pi 0.1 10 Hz 0.01 s) = exp(-0.2 pi / 10) = 0.93911...
        let r = Indicator::Ar2Modulus(Ar2Config::default());
        let (lo, hi) = r.assumed_loc_range(500.0);
        assert!((lo - libm::exp(-0.02 * core::f64::consts::PI)).abs() < 1e-15);
        assert!((lo - 0.939_11).abs() < 1e-5 && hi == 1.0);
        // Same lag in seconds at another rate: the same range.
        let r200 = Indicator::Ar2Modulus(Ar2Config {
            lag: 2,
            ..Ar2Config::default()
        });
        assert_eq!(r200.assumed_loc_range(200.0), (lo, 1.0));
        assert_eq!(
            Indicator::Ac1 { window: 50 }.assumed_loc_range(500.0),
            (0.9, 1.0)
        );
    }

    #[test]
    fn ar2_damping_is_its_own_kind_with_a_rate_free_loc_range() {
        let d = Indicator::Ar2Damping(Ar2Config::default());
        let text = serde_json::to_string(&d).unwrap();
        assert_eq!(
            text,
            r#"{"kind":"ar2_damping","window":625,"lag":5,"trend":"constant","min_rms_fraction":0.0}"#
        );
        assert_eq!(serde_json::from_str::<Indicator>(&text).unwrap(), d);
        assert_eq!((d.kind(), d.label().as_str()), ("ar2_damping", "ad625l5"));
        for rate in [200.0, 500.0, 2000.0] {
            assert_eq!(d.assumed_loc_range(rate), (0.9, 1.0));
        }
        let half = d.scaled(0.4);
        assert!(matches!(half, Indicator::Ar2Damping(c) if c.window == 250 && c.lag == 2));
        // A window of one kind is not consistent with the other kind's profile.
        let w = IndicatorWindow::new(&d).unwrap();
        assert!(w.is_consistent_with(&d));
        assert!(!w.is_consistent_with(&Indicator::Ar2Modulus(Ar2Config::default())));
        // Same fit, the indicator is the damping: a lightly damped 6 Hz mode.
        let (zeta, wn) = (0.05, 2.0 * core::f64::consts::PI * 6.0);
        let wd = wn * libm::sqrt(1.0 - zeta * zeta);
        let (mut a, mut b) = (
            IndicatorWindow::new(&d).unwrap(),
            Ar2Window::new(Ar2Config::default()).unwrap(),
        );
        let mut last = (f64::NAN, f64::NAN);
        for t in 0..700 {
            let s = t as f64 / 500.0;
            let x = libm::exp(-zeta * wn * s) * libm::cos(wd * s);
            last = (a.step(x, 0.0), b.step(x, 0.0).damping_indicator());
        }
        assert_eq!(last.0.to_bits(), last.1.to_bits());
        assert!((last.0 - 0.95).abs() < 1e-6);
    }
}
