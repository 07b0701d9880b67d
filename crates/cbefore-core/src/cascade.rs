//! Cascade forecaster (paper Algorithms 1-2, eqs. 8-9): turns a sequence of early detections by
//! detectors of increasing window size `D_1 < ... < D_d` into a time-to-LOC forecast.
//!
//! Readings (docs/algorithm.md, section 5):
//! * A window whose aggregate is `>= lambda` makes a *new detection* when it has no active
//!   forecast. A forecast expires when `i > G[w]`; expired forecasts are dropped at the start
//!   of the sample (Alg. 1's "inactive or expired" test), so they never yield negative times.
//! * A new detection of the largest window is "LOC now": `dt_LOC = 0`.
//! * Otherwise a new detection of window `w < d` starts the forecast `G[w] = i + h_w`, with the
//!   paper's horizon `h_w = D_d - D_w` or a calibrated one ([`Cascade::with_horizons`],
//!   `MonitorConfig::forecast_horizons_s`).
//! * `alpha[n]` (eq. 8) uses the pair `(D_n, D_n+1)` with `D_n+1 < D_d`, from the detections
//!   behind their *active* forecasts; it is 1 when either has none, and for the last small window.
//! * The majority test is `sum(A) > L/2` (the comment "majority has a forecast").
//! * eq. 9 weights window `n` (1-based) by `n`; the output is in samples and seconds.

use alloc::vec;
use alloc::vec::Vec;
use serde::{Deserialize, Serialize};

use crate::error::{invalid, Result};

/// What the cascade says at one sample.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CascadeOutput {
    /// `H[i, w]`: window `w` made a new detection at this sample.
    pub new_detection: Vec<bool>,
    /// `A[w]`: window `w` has an active forecast (always false for the largest window).
    pub active: Vec<bool>,
    /// `alpha[w]` for the small windows (`d - 1` values).
    pub alpha: Vec<f64>,
    /// Time to LOC in samples, when the majority of small windows forecast or LOC is now.
    pub dt_loc_samples: Option<f64>,
    /// The largest window detected LOC at this sample.
    pub loc_now: bool,
}

/// The cascade's state.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Cascade {
    windows: Vec<usize>,
    threshold: f64,
    // Forecast horizon of each small window, samples.
    horizons: Vec<u64>,
    deadline: Vec<u64>,
    detected_at: Vec<u64>,
    out: CascadeOutput,
}

impl Cascade {
    /// Cascade over strictly increasing `windows` (at least 2) with threshold in [0, 1] and
    /// the paper's forecast horizons `D_d - D_w`.
    pub fn new(windows: &[usize], threshold: f64) -> Result<Self> {
        let big = windows.last().copied().unwrap_or(0);
        let horizons: Vec<u64> = windows
            .iter()
            .take(windows.len().saturating_sub(1))
            .map(|&w| big.saturating_sub(w) as u64)
            .collect();
        Self::with_horizons(windows, threshold, &horizons)
    }

    /// A cascade whose small window `w` forecasts LOC `horizons[w]` samples after its
    /// detection (`d - 1` values, one per window but the largest).
    pub fn with_horizons(windows: &[usize], threshold: f64, horizons: &[u64]) -> Result<Self> {
        if windows.len() < 2 {
            return Err(invalid(
                "detector_windows",
                alloc::format!("{windows:?}"),
                "at least 2 window sizes",
            ));
        }
        if windows.windows(2).any(|p| p[0] >= p[1]) || windows[0] == 0 {
            return Err(invalid(
                "detector_windows",
                alloc::format!("{windows:?}"),
                "strictly increasing sizes >= 1",
            ));
        }
        if !(0.0..=1.0).contains(&threshold) {
            return Err(invalid("threshold", threshold, "[0, 1]"));
        }
        let d = windows.len();
        if horizons.len() != d - 1 {
            return Err(invalid(
                "forecast_horizons",
                alloc::format!("{horizons:?}"),
                "one per detector window but the largest",
            ));
        }
        Ok(Self {
            windows: windows.to_vec(),
            threshold,
            horizons: horizons.to_vec(),
            deadline: vec![0; d - 1],
            detected_at: vec![0; d - 1],
            out: CascadeOutput {
                new_detection: vec![false; d],
                active: vec![false; d],
                alpha: vec![1.0; d - 1],
                dt_loc_samples: None,
                loc_now: false,
            },
        })
    }

    /// Window sizes.
    pub fn windows(&self) -> &[usize] {
        &self.windows
    }

    /// Detection threshold `lambda`.
    pub fn threshold(&self) -> f64 {
        self.threshold
    }

    /// The last output.
    pub fn output(&self) -> &CascadeOutput {
        &self.out
    }

    /// Steps at sample index `i` with each window's aggregate probability (`None` counts as
    /// below threshold). `probs.len()` must equal the number of windows; extra values are
    /// ignored and missing ones count as `None`.
    pub fn step(&mut self, i: u64, probs: &[Option<f64>]) -> &CascadeOutput {
        let d = self.windows.len();
        let small = d - 1;
        let out = &mut self.out;
        // Expire forecasts whose deadline passed (Alg. 1 "or i > G").
        for w in 0..small {
            if out.active[w] && i > self.deadline[w] {
                out.active[w] = false;
            }
        }
        // Alg. 1: new detections.
        for w in 0..d {
            let p = probs.get(w).copied().flatten();
            let fired = matches!(p, Some(p) if p >= self.threshold);
            out.new_detection[w] = fired && !out.active[w];
        }
        out.loc_now = out.new_detection[d - 1];
        out.dt_loc_samples = None;
        if out.loc_now {
            out.dt_loc_samples = Some(0.0);
            return out;
        }
        // Alg. 2: start forecasts.
        for w in 0..small {
            if out.new_detection[w] {
                self.deadline[w] = i.saturating_add(self.horizons[w]);
                self.detected_at[w] = i;
                out.active[w] = true;
            }
        }
        // eq. 8 for consecutive small pairs.
        for n in 0..small {
            out.alpha[n] = 1.0;
            if n + 1 < small && out.active[n] && out.active[n + 1] {
                let gap = self.detected_at[n + 1] as f64 - self.detected_at[n] as f64;
                let span = (self.windows[n + 1] - self.windows[n]) as f64;
                out.alpha[n] = (gap.max(0.0) / span).min(1.0);
            }
        }
        let n_active = out.active[..small].iter().filter(|&&a| a).count();
        if 2 * n_active > small {
            let (mut num, mut den) = (0.0, 0.0);
            for n in 0..small {
                if out.active[n] {
                    let weight = (n + 1) as f64;
                    let raw = self.deadline[n].saturating_sub(i) as f64;
                    num += weight * out.alpha[n] * raw;
                    den += weight;
                }
            }
            out.dt_loc_samples = Some(num / den);
        }
        out
    }

    /// True when the state is one a cascade over `windows` with `threshold` and `horizons`
    /// can reach before sample `next_sample` (for restored snapshots): sizes, threshold,
    /// horizons, and every active forecast's deadline `= detection + horizon` with the
    /// detection in the past.
    pub fn is_consistent_with(
        &self,
        windows: &[usize],
        threshold: f64,
        horizons: &[u64],
        next_sample: u64,
    ) -> bool {
        let d = windows.len();
        if !(self.windows == windows
            && self.threshold.to_bits() == threshold.to_bits()
            && self.horizons == horizons
            && self.deadline.len() == d - 1
            && self.detected_at.len() == d - 1
            && self.out.new_detection.len() == d
            && self.out.active.len() == d
            && self.out.alpha.len() == d - 1)
        {
            return false;
        }
        let longest = horizons.iter().copied().max().unwrap_or(0);
        (0..d - 1).all(|w| {
            !self.out.active[w]
                || (self.detected_at[w] < next_sample
                    && Some(self.deadline[w]) == self.detected_at[w].checked_add(horizons[w]))
        }) && !self.out.active[d - 1]
            && self.out.alpha.iter().all(|a| (0.0..=1.0).contains(a))
            && self
                .out
                .dt_loc_samples
                .is_none_or(|v| v.is_finite() && v >= 0.0 && v <= longest as f64)
    }

    /// Clears all forecasts.
    pub fn reset(&mut self) {
        for v in self.out.active.iter_mut() {
            *v = false;
        }
        for v in self.out.new_detection.iter_mut() {
            *v = false;
        }
        for v in self.out.alpha.iter_mut() {
            *v = 1.0;
        }
        self.out.dt_loc_samples = None;
        self.out.loc_now = false;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scripted_detection_sequence() {
        // Windows [2, 5, 8], lambda 0.5: one line per sample, expected dt_LOC in samples.
        let mut c = Cascade::new(&[2, 5, 8], 0.5).unwrap();
        let (lo, hi) = (Some(0.1), Some(0.9));
        type Line = (u64, [Option<f64>; 3], Option<f64>);
        let steps: &[Line] = &[
            (0, [hi, lo, lo], None), // D=2 detects: G0 = 0 + 6 = 6; 1 of 2 active
            (1, [hi, lo, lo], None), // still active, no new detection
            (2, [lo, hi, lo], Some(26.0 / 9.0)), // D=5 detects: G1 = 5; alpha0 = 2/3
            // dt = (1 * 2/3 * (6-2) + 2 * 1 * (5-2)) / 3 = 26/9
            (3, [lo, lo, lo], Some(2.0)), // (1 * 2/3 * 3 + 2 * 2) / 3
            (4, [lo, lo, None], Some((2.0 / 3.0 * 2.0 + 2.0) / 3.0)),
            (5, [lo, lo, lo], Some((2.0 / 3.0 + 0.0) / 3.0)), // G1 = 5 reached, not passed
            (6, [lo, lo, lo], None),                          // G1 expired; only D=2 active
            (7, [hi, lo, lo], None), // G0 expired at 7 -> D=2 re-detects, G0 = 13
            (8, [lo, lo, hi], Some(0.0)), // largest window: LOC now
        ];
        for (i, p, want) in steps {
            let out = c.step(*i, p).clone();
            match (out.dt_loc_samples, want) {
                (None, None) => {}
                (Some(g), Some(w)) => assert!((g - w).abs() < 1e-12, "i={i}: {g} vs {w}"),
                (g, w) => panic!("i={i}: {g:?} vs {w:?}"),
            }
        }
        assert!(c.output().loc_now);
        assert!(c.output().active[0]);
    }

    #[test]
    fn calibrated_horizons_set_the_deadlines() {
        // Windows [2, 5, 8] with horizons [3, 1] instead of the paper's [6, 3].
        let mut c = Cascade::with_horizons(&[2, 5, 8], 0.5, &[3, 1]).unwrap();
        let (lo, hi) = (Some(0.1), Some(0.9));
        c.step(0, &[hi, lo, lo]); // G0 = 3
        let out = c.step(1, &[lo, hi, lo]).clone(); // G1 = 2, alpha0 = 1/3
                                                    // dt = (1 * 1/3 * (3 - 1) + 2 * 1 * (2 - 1)) / 3 = 8/9
        assert!((out.dt_loc_samples.unwrap() - 8.0 / 9.0).abs() < 1e-12);
        assert!(c.is_consistent_with(&[2, 5, 8], 0.5, &[3, 1], 2));
        assert!(!c.is_consistent_with(&[2, 5, 8], 0.5, &[6, 3], 2));
        assert!(c.step(3, &[lo, lo, lo]).dt_loc_samples.is_none()); // G1 = 2 expired
        assert!(Cascade::with_horizons(&[2, 5, 8], 0.5, &[3]).is_err());
        assert_eq!(
            Cascade::new(&[2, 5, 8], 0.5).unwrap(),
            Cascade::with_horizons(&[2, 5, 8], 0.5, &[6, 3]).unwrap()
        );
    }

    #[test]
    fn invalid_configs() {
        assert!(Cascade::new(&[500], 0.9).is_err());
        assert!(Cascade::new(&[500, 500], 0.9).is_err());
        assert!(Cascade::new(&[150, 500], 1.5).is_err());
        assert!(Cascade::new(&[0, 500], 0.5).is_err());
    }
}
