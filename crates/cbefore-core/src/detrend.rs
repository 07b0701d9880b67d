//! Moving-average detrend (paper section III.A.2): `x'[i] = x[i] - mean(x[i-W+1..=i])`.
//!
//! The printed formula sums W+1 samples and divides by W; we read it as the W-sample trailing
//! mean including the current sample (`pandas.Series.rolling(W).mean()`), see docs/algorithm.md.
//!
//! O(1) per sample: a Neumaier-compensated running sum updated by add/subtract (so a huge
//! value entering and leaving the window does not wipe out the small ones), recomputed exactly
//! from the ring every time the ring wraps (every W samples), so rounding error never
//! accumulates however long the flight. Non-finite inputs, and values beyond
//! [`MAX_ABS_INPUT`] (whose squares would overflow downstream), are counted, kept out of the
//! sum, and make the output NaN until they leave the window. A window of identical values
//! (stuck telemetry) gives exactly 0, not a rounding residue.

use serde::{Deserialize, Serialize};

use crate::error::{invalid, Result};
use crate::ring::Ring;

/// Largest magnitude treated as data; beyond it a value counts as invalid, like NaN.
pub const MAX_ABS_INPUT: f64 = 1e150;

/// Neumaier-compensated sum: `value()` is exact to about one rounding of the true sum.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub(crate) struct CompensatedSum {
    sum: f64,
    comp: f64,
}

impl CompensatedSum {
    pub(crate) fn add(&mut self, x: f64) {
        let t = self.sum + x;
        if self.sum.abs() >= x.abs() {
            self.comp += (self.sum - t) + x;
        } else {
            self.comp += (x - t) + self.sum;
        }
        self.sum = t;
    }

    pub(crate) fn value(&self) -> f64 {
        self.sum + self.comp
    }
}

/// Trailing moving-average detrender over `W` samples.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MovingAverageDetrend {
    ring: Ring,
    sum: CompensatedSum,
    non_finite: usize,
    run: usize,
}

impl MovingAverageDetrend {
    /// Detrender with window `window` (>= 1; `1` makes every output 0).
    pub fn new(window: usize) -> Result<Self> {
        if window == 0 {
            return Err(invalid("detrend_window", window, "integer >= 1"));
        }
        Ok(Self {
            ring: Ring::new(window),
            sum: CompensatedSum::default(),
            non_finite: 0,
            run: 0,
        })
    }

    /// Window length W.
    pub fn window(&self) -> usize {
        self.ring.capacity()
    }

    /// Feeds `x`; returns `x - mean(last W)` or NaN while fewer than W samples were seen or
    /// a non-finite value is inside the window.
    pub fn step(&mut self, x: f64) -> f64 {
        let valid = x.is_finite() && x.abs() <= MAX_ABS_INPUT;
        let stored = if valid { x } else { f64::NAN };
        self.run = match self.ring.newest(0) {
            Some(prev) if valid && prev == stored => self.run + 1,
            _ => usize::from(valid),
        };
        if let Some(old) = self.ring.push(stored) {
            if old.is_finite() {
                self.sum.add(-old);
            } else {
                self.non_finite -= 1;
            }
        }
        if valid {
            self.sum.add(x);
        } else {
            self.non_finite += 1;
        }
        if self.ring.is_full() && self.ring.head() == 0 {
            self.recompute();
        }
        if !self.ring.is_full() || self.non_finite > 0 {
            return f64::NAN;
        }
        if self.run >= self.window() {
            return 0.0;
        }
        x - self.sum.value() / self.window() as f64
    }

    fn recompute(&mut self) {
        let mut s = CompensatedSum::default();
        for v in self.ring.iter().filter(|v| v.is_finite()) {
            s.add(v);
        }
        self.sum = s;
    }

    /// Internal invariants hold (for restored snapshots).
    pub fn is_consistent(&self) -> bool {
        self.ring.is_consistent()
            && self.run <= self.ring.len()
            && self.non_finite == self.ring.iter().filter(|v| !v.is_finite()).count()
    }

    /// Forgets all samples.
    pub fn reset(&mut self) {
        self.ring.clear();
        self.sum = CompensatedSum::default();
        self.non_finite = 0;
        self.run = 0;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hand_computed() {
        let mut d = MovingAverageDetrend::new(3).unwrap();
        assert!(d.step(1.0).is_nan());
        assert!(d.step(2.0).is_nan());
        assert_eq!(d.step(6.0), 6.0 - 3.0);
        assert_eq!(d.step(1.0), 1.0 - 3.0);
        assert!(d.step(f64::NAN).is_nan());
        assert!(d.step(1.0).is_nan());
        assert!(d.step(1.0).is_nan());
        assert_eq!(d.step(4.0), 4.0 - 2.0);
    }

    #[test]
    fn huge_spike_leaves_no_residue() {
        let mut d = MovingAverageDetrend::new(3).unwrap();
        let out: Vec<f64> = [1.0, 2.0, 1e17, 4.0, 5.0, 6.0, 7.0]
            .iter()
            .map(|&x| d.step(x))
            .collect();
        assert_eq!(&out[5..], &[1.0, 1.0]);
        let mut d = MovingAverageDetrend::new(3).unwrap();
        let out: Vec<f64> = [1.0, 2.0, 1e300, 4.0, 5.0, 6.0]
            .iter()
            .map(|&x| d.step(x))
            .collect();
        assert!(out[2..5].iter().all(|v| v.is_nan())); // 1e300 is beyond MAX_ABS_INPUT
        assert_eq!(out[5], 1.0);
    }

    #[test]
    fn stuck_window_is_exactly_zero() {
        let mut d = MovingAverageDetrend::new(4).unwrap();
        for x in [3.0, -7.0, 11.0] {
            d.step(x);
        }
        for _ in 0..10 {
            d.step(20_000.123);
        }
        assert_eq!(d.step(20_000.123), 0.0);
    }

    #[test]
    fn zero_window_rejected() {
        assert!(MovingAverageDetrend::new(0).is_err());
    }

    #[test]
    fn one_hour_at_500hz_matches_exact_mean() {
        // A large offset with small wiggles is the worst case for running sums.
        let w = 25;
        let mut d = MovingAverageDetrend::new(w).unwrap();
        let n = 500 * 3600;
        let x = |i: usize| 20_000.0 + 37.0 * libm::sin(i as f64 * 0.37) + (i % 7) as f64 * 0.013;
        let mut worst: f64 = 0.0;
        for i in 0..n {
            let got = d.step(x(i));
            if i + 1 >= w && (i % 997 == 0 || i + 1 == n) {
                let mean: f64 = (i + 1 - w..=i).map(x).sum::<f64>() / w as f64;
                worst = worst.max((got - (x(i) - mean)).abs());
            }
        }
        assert!(worst < 1e-9, "worst abs error {worst}");
    }
}
