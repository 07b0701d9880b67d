//! Moving-average detrend (paper section III.A.2): `x'[i] = x[i] - mean(x[i-W+1..=i])`.
//!
//! The printed formula sums W+1 samples and divides by W; we read it as the W-sample trailing
//! mean including the current sample (`pandas.Series.rolling(W).mean()`), see docs/algorithm.md.
//!
//! O(1) per sample: a running sum updated by add/subtract, recomputed exactly from the ring
//! every time the ring wraps (every W samples), so rounding error never accumulates beyond one
//! window's worth of updates however long the flight. Non-finite inputs are counted, kept out
//! of the sum, and make the output NaN until they leave the window.

use serde::{Deserialize, Serialize};

use crate::error::{invalid, Result};
use crate::ring::Ring;

/// Trailing moving-average detrender over `W` samples.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MovingAverageDetrend {
    ring: Ring,
    sum: f64,
    non_finite: usize,
}

impl MovingAverageDetrend {
    /// Detrender with window `window` (>= 1; `1` makes every output 0).
    pub fn new(window: usize) -> Result<Self> {
        if window == 0 {
            return Err(invalid("detrend_window", window, "integer >= 1"));
        }
        Ok(Self {
            ring: Ring::new(window),
            sum: 0.0,
            non_finite: 0,
        })
    }

    /// Window length W.
    pub fn window(&self) -> usize {
        self.ring.capacity()
    }

    /// Feeds `x`; returns `x - mean(last W)` or NaN while fewer than W samples were seen or
    /// a non-finite value is inside the window.
    pub fn step(&mut self, x: f64) -> f64 {
        let finite = x.is_finite();
        if let Some(old) = self.ring.push(if finite { x } else { f64::NAN }) {
            if old.is_finite() {
                self.sum -= old;
            } else {
                self.non_finite -= 1;
            }
        }
        if finite {
            self.sum += x;
        } else {
            self.non_finite += 1;
        }
        if self.ring.is_full() && self.ring.head() == 0 {
            self.recompute();
        }
        if !self.ring.is_full() || self.non_finite > 0 {
            return f64::NAN;
        }
        x - self.sum / self.window() as f64
    }

    fn recompute(&mut self) {
        self.sum = self.ring.iter().filter(|v| v.is_finite()).sum();
    }

    /// Internal invariants hold (for restored snapshots).
    pub fn is_consistent(&self) -> bool {
        self.ring.is_consistent()
            && self.non_finite == self.ring.iter().filter(|v| !v.is_finite()).count()
    }

    /// Forgets all samples.
    pub fn reset(&mut self) {
        self.ring.clear();
        self.sum = 0.0;
        self.non_finite = 0;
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
