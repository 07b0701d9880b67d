//! Rolling lag-1 autocorrelation, the critical-slowing-down indicator `E_k` (paper III.A.2).
//!
//! Over the last `W_AC` values `v`, the Pearson correlation of `v[1:]` with `v[:-1]`
//! (`W_AC - 1` pairs, each side centred on its own mean): `pandas.Series(v).autocorr(1)`.
//!
//! O(1) per sample from five running pair sums, recomputed exactly from the ring each time it
//! wraps (every `W_AC` samples). NaN policy: the output is NaN (never 0) while fewer than `W_AC`
//! values were seen, while a non-finite value (or one beyond `MAX_ABS_INPUT`) is in the window,
//! or when either side of the pairs has zero variance (a stuck signal). Zero variance is found
//! exactly, from the length of the run of identical values at the end of the window (running
//! sums keep a rounding residue after a varying segment, so they cannot see an exact 0), and
//! approximately for near-constant windows: a centred sum of squares below `1e-12` of the raw
//! sum of squares (a detrended signal has a near-zero mean, so genuine signals are far from it).

use serde::{Deserialize, Serialize};

use crate::detrend::MAX_ABS_INPUT;
use crate::error::{invalid, Result};
use crate::ring::Ring;

const ZERO_VARIANCE_REL: f64 = 1e-12;

#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
struct PairSums {
    x: f64,
    y: f64,
    xx: f64,
    yy: f64,
    xy: f64,
}

impl PairSums {
    fn add(&mut self, a: f64, b: f64) {
        self.x += a;
        self.y += b;
        self.xx += a * a;
        self.yy += b * b;
        self.xy += a * b;
    }
    fn sub(&mut self, a: f64, b: f64) {
        self.x -= a;
        self.y -= b;
        self.xx -= a * a;
        self.yy -= b * b;
        self.xy -= a * b;
    }
}

fn finite_or_zero(v: f64) -> f64 {
    if v.is_finite() {
        v
    } else {
        0.0
    }
}

/// Rolling lag-1 autocorrelation over a window of `W_AC` samples.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Ac1Window {
    ring: Ring,
    sums: PairSums,
    non_finite: usize,
    // Length of the run of identical values ending at the newest value, and at the one before.
    run: usize,
    prev_run: usize,
}

impl Ac1Window {
    /// AC1 over `window` samples (>= 3: two pairs are the least that has a correlation).
    pub fn new(window: usize) -> Result<Self> {
        if window < 3 {
            return Err(invalid("ac1_window", window, "integer >= 3"));
        }
        Ok(Self {
            ring: Ring::new(window),
            sums: PairSums::default(),
            non_finite: 0,
            run: 0,
            prev_run: 0,
        })
    }

    /// Window length `W_AC`.
    pub fn window(&self) -> usize {
        self.ring.capacity()
    }

    /// Feeds one (detrended) value; returns the AC1 of the window ending here, in [-1, 1],
    /// or NaN (see the module's NaN policy).
    pub fn step(&mut self, v: f64) -> f64 {
        let valid = v.is_finite() && v.abs() <= MAX_ABS_INPUT;
        let stored = if valid { v } else { f64::NAN };
        let prev_newest = self.ring.newest(0);
        self.prev_run = self.run;
        self.run = match prev_newest {
            Some(p) if valid && p == stored => self.run + 1,
            _ => usize::from(valid),
        };
        if let Some(old) = self.ring.push(stored) {
            // The pair (old, new oldest) leaves the window.
            if let Some(next) = self.ring.newest(self.ring.len() - 1) {
                self.sums.sub(finite_or_zero(old), finite_or_zero(next));
            }
            if !old.is_finite() {
                self.non_finite -= 1;
            }
        }
        if let Some(p) = prev_newest {
            self.sums.add(finite_or_zero(p), finite_or_zero(stored));
        }
        if !stored.is_finite() {
            self.non_finite += 1;
        }
        if self.ring.is_full() && self.ring.head() == 0 {
            self.recompute();
        }
        if !self.ring.is_full() || self.non_finite > 0 {
            return f64::NAN;
        }
        let Some((vx, vy)) = self.variances() else {
            return f64::NAN;
        };
        let n = (self.window() - 1) as f64;
        let s = &self.sums;
        let r = (n * s.xy - s.x * s.y) / libm::sqrt(vx * vy);
        r.clamp(-1.0, 1.0)
    }

    /// The scaled variances `(n Sxx - Sx^2, n Syy - Sy^2)` of the two sides of the pairs of a
    /// full window, or `None` when either side has zero variance.
    fn variances(&self) -> Option<(f64, f64)> {
        // Exact zero variance: the newest W_AC-1 values (the `y` side) are identical, or the
        // oldest W_AC-1 (the `x` side) are, i.e. a run of that length ended just before now.
        let side = self.window() - 1;
        if self.run >= side || (self.run == 1 && self.prev_run >= side) {
            return None;
        }
        let n = side as f64;
        let s = &self.sums;
        let vx = n * s.xx - s.x * s.x;
        let vy = n * s.yy - s.y * s.y;
        if vx <= ZERO_VARIANCE_REL * n * s.xx || vy <= ZERO_VARIANCE_REL * n * s.yy {
            return None;
        }
        Some((vx, vy))
    }

    /// True when the window is full of finite values and the AC1 is undefined because the
    /// signal has zero variance (flat, or quantised to one level, e.g. identical motor
    /// commands): the "flat signal" reason of a degraded state, not a data fault.
    pub fn is_flat(&self) -> bool {
        self.ring.is_full() && self.non_finite == 0 && self.variances().is_none()
    }

    fn recompute(&mut self) {
        let mut sums = PairSums::default();
        let mut prev: Option<f64> = None;
        for v in self.ring.iter() {
            if let Some(p) = prev {
                sums.add(finite_or_zero(p), finite_or_zero(v));
            }
            prev = Some(v);
        }
        self.sums = sums;
    }

    /// Internal invariants hold (for restored snapshots).
    pub fn is_consistent(&self) -> bool {
        self.ring.is_consistent()
            && self.run <= self.ring.len()
            && self.prev_run <= self.ring.len()
            && self.non_finite == self.ring.iter().filter(|v| !v.is_finite()).count()
    }

    /// Forgets all samples.
    pub fn reset(&mut self) {
        self.ring.clear();
        self.sums = PairSums::default();
        self.non_finite = 0;
        self.run = 0;
        self.prev_run = 0;
    }
}

/// Straightforward O(W) AC1 of a slice (the definition, for tests and batch users):
/// Pearson correlation of `v[1:]` with `v[:-1]`; NaN when undefined.
pub fn lag1_autocorrelation(v: &[f64]) -> f64 {
    if v.len() < 3 || v.iter().any(|x| !x.is_finite() || x.abs() > MAX_ABS_INPUT) {
        return f64::NAN;
    }
    let a = &v[..v.len() - 1];
    let b = &v[1..];
    if a.iter().all(|&x| x == a[0]) || b.iter().all(|&x| x == b[0]) {
        return f64::NAN;
    }
    let n = a.len() as f64;
    let ma = a.iter().sum::<f64>() / n;
    let mb = b.iter().sum::<f64>() / n;
    let (mut sab, mut saa, mut sbb) = (0.0, 0.0, 0.0);
    for (x, y) in a.iter().zip(b) {
        sab += (x - ma) * (y - mb);
        saa += (x - ma) * (x - ma);
        sbb += (y - mb) * (y - mb);
    }
    let raw_a: f64 = a.iter().map(|x| x * x).sum();
    let raw_b: f64 = b.iter().map(|x| x * x).sum();
    if saa <= ZERO_VARIANCE_REL * raw_a || sbb <= ZERO_VARIANCE_REL * raw_b {
        return f64::NAN;
    }
    (sab / libm::sqrt(saa * sbb)).clamp(-1.0, 1.0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use alloc::vec::Vec;
    use proptest::prelude::*;

    #[test]
    fn hand_computed_small_window() {
        // v = [1, 2, 4, 3]: pairs (1,2), (2,4), (4,3); a=[1,2,4], b=[2,4,3]
        // ma = 7/3, mb = 3; cov = sum (a-ma)(b-mb) = (-4/3)(-1) + (-1/3)(1) + (5/3)(0) = 1
        // saa = 16/9 + 1/9 + 25/9 = 42/9, sbb = 1 + 1 + 0 = 2 -> r = 1 / sqrt(84/9)
        let mut w = Ac1Window::new(4).unwrap();
        for v in [1.0, 2.0, 4.0] {
            assert!(w.step(v).is_nan());
        }
        let r = w.step(3.0);
        assert!((r - 1.0 / libm::sqrt(84.0 / 9.0)).abs() < 1e-12, "{r}");
    }

    #[test]
    fn flat_means_full_finite_and_zero_variance() {
        let mut w = Ac1Window::new(5).unwrap();
        for i in 0..4 {
            w.step(0.1);
            assert!(!w.is_flat(), "not full yet at {i}");
        }
        w.step(0.1);
        assert!(w.is_flat());
        // one side of the pairs is still constant: [0.1 x4, 0.7] -> x side flat
        assert!(w.step(0.7).is_nan() && w.is_flat());
        assert!(!w.step(0.2).is_nan() && !w.is_flat());
        // a non-finite value makes the AC1 undefined, but not flat
        assert!(w.step(f64::NAN).is_nan() && !w.is_flat());
        // quantised: two levels alternating is not flat
        let mut q = Ac1Window::new(6).unwrap();
        for i in 0..12 {
            q.step(if i % 3 == 0 { 18.0 } else { 0.0 });
        }
        assert!(!q.is_flat());
    }

    #[test]
    fn constant_and_nan_windows_are_nan() {
        let mut w = Ac1Window::new(5).unwrap();
        for _ in 0..20 {
            assert!(w.step(0.1).is_nan());
        }
        let mut w = Ac1Window::new(3).unwrap();
        for v in [1.0, f64::INFINITY, 2.0, 3.0] {
            assert!(w.step(v).is_nan());
        }
        assert!(!w.step(1.0).is_nan());
    }

    proptest! {
        #[test]
        fn streaming_equals_batch(
            xs in proptest::collection::vec(-1e3f64..1e3, 1..400),
            win in 3usize..40,
            nan_at in proptest::option::of(0usize..400),
        ) {
            let mut xs = xs;
            if let Some(k) = nan_at { if k < xs.len() { xs[k] = f64::NAN; } }
            let mut w = Ac1Window::new(win).unwrap();
            for i in 0..xs.len() {
                let got = w.step(xs[i]);
                let want = if i + 1 >= win { lag1_autocorrelation(&xs[i + 1 - win..=i]) } else { f64::NAN };
                if want.is_nan() {
                    // Warm-up or a NaN inside the window (random inputs are never constant).
                    prop_assert!(got.is_nan(), "i={} got={}", i, got);
                } else {
                    prop_assert!((got - want).abs() < 1e-7, "i={} got={} want={}", i, got, want);
                }
                prop_assert!(got.is_nan() || (-1.0..=1.0).contains(&got));
            }
        }
    }

    #[test]
    fn stuck_after_motion_is_nan() {
        let mut w = Ac1Window::new(10).unwrap();
        for i in 0..30 {
            w.step(libm::sin(i as f64) * 3.0);
        }
        let outs: Vec<f64> = (0..30).map(|_| w.step(0.25)).collect();
        // Once the newest 9 values are identical the y side is constant.
        assert!(outs[8..].iter().all(|v| v.is_nan()), "{outs:?}");
        // A jump right after a long constant run: the x side is constant -> NaN (pandas).
        assert!(w.step(1.0).is_nan());
        assert!(!w.step(-1.0).is_nan());
    }

    #[test]
    fn recompute_keeps_long_streams_exact() {
        let mut w = Ac1Window::new(50).unwrap();
        let xs: Vec<f64> = (0..200_000)
            .map(|i| libm::sin(i as f64 * 0.1) * 100.0 + (i % 13) as f64)
            .collect();
        let mut last = 0.0;
        for &x in &xs {
            last = w.step(x);
        }
        let want = lag1_autocorrelation(&xs[xs.len() - 50..]);
        assert!((last - want).abs() < 1e-12);
    }
}
