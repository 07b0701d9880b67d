//! Bayesian LOC detector `P(L | E_k,D)` (paper eqs. 3-6) over a sorted window of the last `D`
//! values of one early-warning signal.
//!
//! * Window: the `D` most recent values (the paper's set notation lists D+1; we use D). NaNs
//!   are kept out of the sorted window and counted; the detector has an output once D values
//!   were seen and at least `min_valid` of them are finite.
//! * Prior `P(L)`: median of the window's values `>= 0`, 0 when there are none.
//! * `W^L`, `W^N`: exact 1-Wasserstein distances to the LOC and nominal references.
//! * `Phi_L = W^N / (W^L + W^N)` (eq. 4), `Phi_N = 1 - Phi_L`; both 0.5 when both distances
//!   are 0.
//! * Posterior (eq. 3) `P Phi_L / (P Phi_L + (1 - P) Phi_N)`, 0 when the denominator is 0.

use alloc::vec::Vec;
use serde::{Deserialize, Serialize};

use crate::reference::{Reference, W1Table};
use crate::ring::Ring;

/// Which sorted positions a [`SortedWindow::push`] changed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum WindowChange {
    /// The sorted values are unchanged (a non-finite value replaced a non-finite one).
    Unchanged,
    /// Same length: the value `evicted`, at rank `from` before, left; the new value is at rank
    /// `to`; the values between moved by one rank (ranks outside kept theirs).
    Shifted {
        /// The value that left the window.
        evicted: f64,
        /// Its rank before the push.
        from: usize,
        /// The new value's rank.
        to: usize,
    },
    /// The number of finite values changed: every rank may have moved.
    Resized,
}

/// A window of the last `D` values kept sorted (finite values only) for medians and W1.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SortedWindow {
    ring: Ring,
    sorted: Vec<f64>,
}

impl SortedWindow {
    /// Window of `d >= 1` values; allocates its storage once.
    pub fn new(d: usize) -> Self {
        Self {
            ring: Ring::new(d),
            sorted: Vec::with_capacity(d.max(1)),
        }
    }

    /// Window length `D`.
    pub fn capacity(&self) -> usize {
        self.ring.capacity()
    }

    /// True once `D` values (finite or not) were pushed since the last reset.
    pub fn is_full(&self) -> bool {
        self.ring.is_full()
    }

    /// Finite values in the window, ascending.
    pub fn sorted(&self) -> &[f64] {
        &self.sorted
    }

    /// Non-finite values in the window (excluded from `sorted`).
    pub fn non_finite(&self) -> usize {
        self.ring.len() - self.sorted.len()
    }

    /// Pushes `v`, evicting the oldest value when full. O(log D) searches plus one shift of
    /// the values between the evicted and the inserted positions; no allocation.
    pub fn push(&mut self, v: f64) -> WindowChange {
        let stored = if v.is_finite() { v } else { f64::NAN };
        let evicted = self.ring.push(stored);
        let old_idx = match evicted {
            Some(old) if old.is_finite() => self
                .sorted
                .binary_search_by(|p| p.total_cmp(&old))
                .ok()
                .map(|i| (i, old)),
            _ => None,
        };
        match (old_idx, stored.is_finite()) {
            (Some((i, old)), true) => {
                // Replace in place: shift only the values between the two positions.
                let pos = self
                    .sorted
                    .partition_point(|p| p.total_cmp(&stored).is_lt());
                let to = if pos > i {
                    self.sorted.copy_within(i + 1..pos, i);
                    pos - 1
                } else {
                    self.sorted.copy_within(pos..i, pos + 1);
                    pos
                };
                self.sorted[to] = stored;
                WindowChange::Shifted {
                    evicted: old,
                    from: i,
                    to,
                }
            }
            (Some((i, _)), false) => {
                self.sorted.remove(i);
                WindowChange::Resized
            }
            (None, true) => {
                let pos = self
                    .sorted
                    .partition_point(|p| p.total_cmp(&stored).is_lt());
                self.sorted.insert(pos, stored);
                WindowChange::Resized
            }
            (None, false) => WindowChange::Unchanged,
        }
    }

    /// Median of the values `>= 0` (0 when none): the paper's prior `P(L)`.
    pub fn median_non_negative(&self) -> f64 {
        let start = self.sorted.partition_point(|&p| p < 0.0);
        let pos = &self.sorted[start..];
        let n = pos.len();
        if n == 0 {
            0.0
        } else if n % 2 == 1 {
            pos[n / 2]
        } else {
            0.5 * (pos[n / 2 - 1] + pos[n / 2])
        }
    }

    /// Internal invariants hold (for restored snapshots): the sorted values are exactly the
    /// finite values of the ring, in order.
    pub fn is_consistent(&self) -> bool {
        if !self.ring.is_consistent() || self.sorted.len() > self.ring.len() {
            return false;
        }
        let mut want: Vec<f64> = self.ring.iter().filter(|v| v.is_finite()).collect();
        want.sort_by(f64::total_cmp);
        want == self.sorted
    }

    /// Forgets all values.
    pub fn reset(&mut self) {
        self.ring.clear();
        self.sorted.clear();
    }
}

/// One detector evaluation.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct DetectorOutput {
    /// Prior `P(L)`.
    pub prior: f64,
    /// `W^L`: distance to the LOC reference.
    pub w_loc: f64,
    /// `W^N`: distance to the nominal reference.
    pub w_nominal: f64,
    /// `Phi_L`.
    pub phi_loc: f64,
    /// Posterior `P(L | E_k,D)`.
    pub posterior: f64,
}

/// Posterior of eqs. 3-6 from a prior and the two distances.
pub fn posterior(prior: f64, w_loc: f64, w_nominal: f64) -> DetectorOutput {
    let total = w_loc + w_nominal;
    let phi_loc = if total > 0.0 { w_nominal / total } else { 0.5 };
    let phi_nom = 1.0 - phi_loc;
    let num = prior * phi_loc;
    let den = num + (1.0 - prior) * phi_nom;
    let post = if den > 0.0 {
        (num / den).clamp(0.0, 1.0)
    } else {
        0.0
    };
    DetectorOutput {
        prior,
        w_loc,
        w_nominal,
        phi_loc,
        posterior: post,
    }
}

/// Bayesian detector for one (signal, window size) pair.
///
/// When the window is full of finite values inside the fixed-point range it keeps both W1
/// sums as fixed-point integers ([`W1Table`]); a new sample then changes them by
/// [`W1Table::shift_delta`]: the two end ranks plus one telescoping difference per block of
/// moved ranks that stay on one side of their bands. Integer sums are exact, so the result
/// has the bits of a full evaluation ([`W1Table::w1`]) of the same window.
#[derive(Debug, Clone, PartialEq)]
pub struct BayesianDetector {
    window: SortedWindow,
    min_valid: usize,
    loc_table: W1Table,
    nominal_table: W1Table,
    /// `n W^L`, `n W^N` in fixed point, when `totals_valid`.
    loc_total: i128,
    nominal_total: i128,
    totals_valid: bool,
}

impl BayesianDetector {
    /// Detector over `d` samples needing `min_valid` finite values, with W1 tables for the
    /// given references.
    pub fn new(d: usize, min_valid: usize, loc: &Reference, nominal: &Reference) -> Self {
        Self {
            window: SortedWindow::new(d),
            min_valid: min_valid.clamp(1, d.max(1)),
            loc_table: W1Table::new(loc, d),
            nominal_table: W1Table::new(nominal, d),
            loc_total: 0,
            nominal_total: 0,
            totals_valid: false,
        }
    }

    /// Window size `D`.
    pub fn window_len(&self) -> usize {
        self.window.capacity()
    }

    /// The sorted window (for inspection).
    pub fn window(&self) -> &SortedWindow {
        &self.window
    }

    /// Pushes one value of `E_k` and evaluates; `None` while the window has no output.
    pub fn step(&mut self, e: f64, loc: &Reference, nominal: &Reference) -> Option<DetectorOutput> {
        let change = self.window.push(e);
        let sorted = self.window.sorted();
        let fixed = self.loc_table.takes_fixed(sorted) && self.nominal_table.takes_fixed(sorted);
        if !fixed {
            self.totals_valid = false;
        } else {
            match change {
                WindowChange::Shifted { evicted, from, to } if self.totals_valid => {
                    self.loc_total += self.loc_table.shift_delta(loc, sorted, evicted, from, to);
                    self.nominal_total += self
                        .nominal_table
                        .shift_delta(nominal, sorted, evicted, from, to);
                }
                WindowChange::Unchanged if self.totals_valid => {}
                _ => {
                    self.loc_total = self.loc_table.fixed_total(loc, sorted);
                    self.nominal_total = self.nominal_table.fixed_total(nominal, sorted);
                    self.totals_valid = true;
                }
            }
        }
        self.evaluate(loc, nominal)
    }

    /// Evaluates the current window.
    pub fn evaluate(&self, loc: &Reference, nominal: &Reference) -> Option<DetectorOutput> {
        let sorted = self.window.sorted();
        if !self.window.is_full() || sorted.len() < self.min_valid {
            return None;
        }
        let prior = self.window.median_non_negative().clamp(0.0, 1.0);
        let (w_loc, w_nominal) = if self.totals_valid {
            (
                self.loc_table.w1_of_total(self.loc_total),
                self.nominal_table.w1_of_total(self.nominal_total),
            )
        } else {
            (
                self.loc_table.w1(loc, sorted),
                self.nominal_table.w1(nominal, sorted),
            )
        };
        Some(posterior(prior, w_loc, w_nominal))
    }

    /// Replaces the window (snapshot restore; the caller checked its capacity).
    pub(crate) fn set_window(&mut self, mut w: SortedWindow) {
        // A deserialised Vec has just its length as capacity: restore the full capacity now so
        // that stepping never allocates.
        let cap = w.capacity();
        if w.sorted.capacity() < cap {
            w.sorted.reserve_exact(cap - w.sorted.len());
        }
        self.window = w;
        self.totals_valid = false;
    }

    /// Forgets the window.
    pub fn reset(&mut self) {
        self.window.reset();
        self.totals_valid = false;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use alloc::vec;
    use proptest::prelude::*;

    #[test]
    fn posterior_hand_computed() {
        // P = 0.8, W^L = 0.1, W^N = 0.3 -> Phi_L = 0.75, Phi_N = 0.25
        // post = 0.6 / (0.6 + 0.2 * 0.25) = 0.6 / 0.65
        let o = posterior(0.8, 0.1, 0.3);
        assert!((o.phi_loc - 0.75).abs() < 1e-15);
        assert!((o.posterior - 0.6 / 0.65).abs() < 1e-15);
        // Both distances zero -> Phi 0.5 each -> posterior = prior.
        assert_eq!(posterior(0.3, 0.0, 0.0).posterior, 0.3);
        // Prior 0 and W^N = 0 (Phi_N = 1): posterior 0. Prior 1 with Phi_L = 0: 0/0 -> 0.
        assert_eq!(posterior(0.0, 0.5, 0.0).posterior, 0.0);
        assert_eq!(posterior(1.0, 0.5, 0.0).posterior, 0.0);
    }

    #[test]
    fn median_of_non_negative_values() {
        let mut w = SortedWindow::new(6);
        for v in [-0.5, 0.2, 0.9, -0.1, 0.4, f64::NAN] {
            w.push(v);
        }
        assert_eq!(w.median_non_negative(), 0.4);
        assert_eq!(w.non_finite(), 1);
        w.push(0.6); // evicts -0.5
        assert_eq!(w.sorted(), &[-0.1, 0.2, 0.4, 0.6, 0.9]);
        assert_eq!(w.median_non_negative(), 0.5);
        let mut w = SortedWindow::new(2);
        w.push(-1.0);
        w.push(-0.2);
        assert_eq!(w.median_non_negative(), 0.0);
    }

    proptest! {
        #[test]
        fn sorted_window_equals_batch_sort(xs in proptest::collection::vec(prop_oneof![
            4 => -1.0f64..1.0, 1 => Just(f64::NAN), 1 => Just(0.5)], 1..300), d in 1usize..50) {
            let mut w = SortedWindow::new(d);
            for i in 0..xs.len() {
                w.push(xs[i]);
                let lo = (i + 1).saturating_sub(d);
                let mut want: Vec<f64> = xs[lo..=i].iter().copied().filter(|v| v.is_finite()).collect();
                want.sort_by(f64::total_cmp);
                prop_assert_eq!(w.sorted(), &want[..]);
            }
        }
    }

    proptest! {
        #[test]
        fn incremental_costs_equal_full_evaluation(
            // Atoms of the empirical reference (ties with its quantiles) and a value beyond the
            // fixed-point range (the float path, then back) among them.
            xs in proptest::collection::vec(prop_oneof![
                8 => -1.0f64..1.0, 1 => Just(f64::NAN), 1 => Just(0.95), 1 => Just(0.2),
                1 => Just(0.45), 1 => Just(-0.3), 1 => Just(0.9), 1 => Just(1.0)], 1..400),
            d in 1usize..40,
            far in prop_oneof![3 => Just(0.5), 1 => Just(7.0e4)],
        ) {
            let loc = Reference::uniform(0.9, 1.0).unwrap();
            let nom = Reference::empirical(&[-0.3, 0.1, 0.2, 0.2, 0.4, 0.45, 0.8], None).unwrap();
            let xs: Vec<f64> = xs.iter().enumerate().map(|(i, &x)| if i % 97 == 5 { far } else { x }).collect();
            let mut det = BayesianDetector::new(d, 1, &loc, &nom);
            for &x in &xs {
                let got = det.step(x, &loc, &nom);
                // Full, table-based evaluation of the same window, from scratch.
                let fresh = det.window().sorted().to_vec();
                let want = if det.window().is_full() && !fresh.is_empty() {
                    let tl = W1Table::new(&loc, d);
                    let tn = W1Table::new(&nom, d);
                    Some((tl.w1(&loc, &fresh), tn.w1(&nom, &fresh)))
                } else { None };
                match (got, want) {
                    (Some(o), Some((wl, wn))) => {
                        prop_assert_eq!(o.w_loc.to_bits(), wl.to_bits());
                        prop_assert_eq!(o.w_nominal.to_bits(), wn.to_bits());
                    }
                    (None, None) => {}
                    (g, w) => prop_assert!(false, "{:?} vs {:?}", g, w),
                }
            }
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(48))]
        /// Windows of 120-260 finite values, so the incremental path runs over long shifts
        /// (the test above has NaNs and short windows): still the full evaluation's bits.
        #[test]
        fn incremental_costs_equal_full_evaluation_in_long_windows(
            xs in proptest::collection::vec(prop_oneof![8 => -1.0f64..1.0, 1 => Just(0.95), 1 => 0.85f64..1.0], 130..700),
            d in 120usize..260,
            drift in -0.002f64..0.002,
        ) {
            // A slow drift makes the window cross the references' quantiles at varying ranks.
            let xs: Vec<f64> = xs.iter().enumerate().map(|(i, &x)| 0.5 * x + 0.2 + drift * i as f64).collect();
            let loc = Reference::uniform(0.9, 1.0).unwrap();
            let nom = Reference::normal(0.35, 0.25).unwrap();
            let mut det = BayesianDetector::new(d, 1, &loc, &nom);
            let (tl, tn) = (W1Table::new(&loc, d), W1Table::new(&nom, d));
            let mut compared = 0;
            for &x in &xs {
                if let Some(o) = det.step(x, &loc, &nom) {
                    let fresh = det.window().sorted().to_vec();
                    prop_assert_eq!(o.w_loc.to_bits(), tl.w1(&loc, &fresh).to_bits());
                    prop_assert_eq!(o.w_nominal.to_bits(), tn.w1(&nom, &fresh).to_bits());
                    compared += 1;
                }
            }
            prop_assert_eq!(compared, xs.len().saturating_sub(d - 1));
        }
    }

    proptest! {
        /// Quantised values equal to the atoms of an empirical reference with repeated atoms:
        /// values tie with runs of equal quantiles, where a rank is "below" its band by the
        /// first comparison although it also equals the band's top.
        #[test]
        fn incremental_costs_equal_full_evaluation_on_ties(
            xs in proptest::collection::vec(0usize..6, 1..300),
            d in 6usize..40,
        ) {
            let atoms = [0.1, 0.2, 0.2, 0.2, 0.5];
            let values = [0.1, 0.2, 0.5, 0.3, 0.2, 0.2];
            let loc = Reference::empirical(&[0.5, 0.5, 0.9], None).unwrap();
            let nom = Reference::empirical(&atoms, None).unwrap();
            let mut det = BayesianDetector::new(d, 1, &loc, &nom);
            let (tl, tn) = (W1Table::new(&loc, d), W1Table::new(&nom, d));
            for &k in &xs {
                if let Some(o) = det.step(values[k], &loc, &nom) {
                    let fresh = det.window().sorted().to_vec();
                    prop_assert_eq!(o.w_loc.to_bits(), tl.w1(&loc, &fresh).to_bits());
                    prop_assert_eq!(o.w_nominal.to_bits(), tn.w1(&nom, &fresh).to_bits());
                }
            }
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(64))]
        /// Windows that hold NaN runs (fewer than `D` finite values: the table-free W1, in CDF
        /// form for the normal and uniform references) against the rank-by-rank quantile form
        /// of the same window, and step against a fresh detector fed the same values (run).
        #[test]
        fn partial_windows_equal_the_quantile_form(
            xs in proptest::collection::vec(prop_oneof![
                8 => -1.0f64..1.0, 1 => 0.9f64..1.0, 1 => Just(0.35)], 50..600),
            nan_runs in proptest::collection::vec((0usize..600, 1usize..80), 1..6),
            d in 20usize..200,
            drift in -0.002f64..0.002,
        ) {
            let mut xs: Vec<f64> = xs.iter().enumerate().map(|(i, &x)| 0.5 * x + 0.2 + drift * i as f64).collect();
            // One run that leaves windows of D/2..D-1 finite values after it (an output with
            // a partial window for sure), then the random ones.
            xs.resize(xs.len().max(3 * d), 0.3);
            let len = xs.len();
            for x in xs.iter_mut().skip(d).take(1 + d / 3) { *x = f64::NAN; }
            for &(start, run) in &nan_runs {
                for x in xs.iter_mut().skip(2 * d + start % len).take(run) { *x = f64::NAN; }
            }
            let loc = Reference::uniform(0.9, 1.0).unwrap();
            let nom = Reference::normal(0.35, 0.25).unwrap();
            let mut det = BayesianDetector::new(d, d / 2, &loc, &nom);
            let mut partial = 0;
            for (i, &x) in xs.iter().enumerate() {
                let Some(o) = det.step(x, &loc, &nom) else { continue };
                let w = det.window().sorted().to_vec();
                if w.len() < d {
                    partial += 1;
                    for (got, r) in [(o.w_loc, &loc), (o.w_nominal, &nom)] {
                        let want = r.w1_by_quantiles(&w);
                        prop_assert!((got - want).abs() <= 1e-12, "{} vs {} (n {})", got, want, w.len());
                    }
                }
                if i % 37 == 0 {
                    let mut fresh = BayesianDetector::new(d, d / 2, &loc, &nom);
                    let mut last = None;
                    for &y in &xs[(i + 1).saturating_sub(d)..=i] { last = fresh.step(y, &loc, &nom); }
                    prop_assert_eq!(last.map(|f| (f.w_loc.to_bits(), f.w_nominal.to_bits())),
                        Some((o.w_loc.to_bits(), o.w_nominal.to_bits())));
                }
            }
            prop_assert!(partial > 0);
        }
    }

    #[test]
    fn detector_needs_full_window_and_enough_finite_values() {
        let loc = Reference::uniform(0.9, 1.0).unwrap();
        let nom = Reference::empirical(&[0.1, 0.3, 0.5], None).unwrap();
        let mut d = BayesianDetector::new(4, 3, &loc, &nom);
        assert!(d.step(0.95, &loc, &nom).is_none());
        assert!(d.step(0.95, &loc, &nom).is_none());
        assert!(d.step(f64::NAN, &loc, &nom).is_none());
        let o = d.step(0.95, &loc, &nom).unwrap();
        // Window {0.95 x3}: prior 0.95, W^L = 0.025, W^N = mean |0.95 - {0.1,0.3,0.5}| = 0.65.
        assert!((o.w_loc - 0.025).abs() < 1e-12);
        assert!((o.w_nominal - 0.65).abs() < 1e-12);
        let want = posterior(0.95, 0.025, 0.65).posterior;
        assert_eq!(o.posterior, want);
        assert!(d.step(f64::NAN, &loc, &nom).is_none()); // only 2 finite of 4
        let _ = vec![0];
    }
}
