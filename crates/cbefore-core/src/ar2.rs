//! Rolling AR(2) fit at lags `(L, 2L)`: the modulus of its complex root pair is an
//! early-warning indicator of an oscillatory (Hopf-type) loss of stability.
//!
//! A delay-driven controller instability is a dominant oscillatory mode whose damping goes to
//! zero: the modulus of its complex root pair goes to 1 while its frequency stays finite
//! (5-10 Hz on small quadrotors). Lag-1 AC1 at 500 Hz rises with any slow content, manoeuvres
//! included; the root modulus of an oscillatory fit does not (docs/algorithm.md, "AR(2)
//! root modulus").
//!
//! # Definition
//! Over the trailing window of the last `N` values `v[i-N+1..=i]`, one regression equation for
//! every `t` in the window with `t - 2L` also in it (`M = N - 2L` equations):
//! `v[t] = c + a1 v[t-L] + a2 v[t-2L] + e[t]` (`c = 0` for [`Ar2Trend::None`]), fitted by
//! ordinary least squares. This is
//! `statsmodels.tsa.ar_model.AutoReg(window, lags=[L, 2L], trend="c" | "n").fit().params`.
//! The roots of `z^2 - a1 z - a2` are complex iff `a1^2 + 4 a2 < 0`; then the modulus is
//! `r = sqrt(-a2)` (the decay factor of the mode per `L` samples) and the frequency
//! `f = acos(a1 / (2 r)) / (2 pi L)` cycles per sample, in `(0, 1/(2L))` (`f * rate_hz` is Hz;
//! faster modes alias, so `L` must be short against the mode's period).
//! `rms` is the standard deviation (ddof 0) of all `N` values of the window: the same samples
//! as the level's mean, so the amplitude floor compares like with like, independent of `L`,
//! and `numpy.std(window)` reproduces it.
//!
//! # Streaming
//! O(1) per sample: eight Neumaier-compensated running sums over the equation set (the sums
//! of `v[t]`, `v[t-L]`, `v[t-2L]` and of their cross products except `v[t]^2`) and three over
//! the window (`v`, `v^2`, level), all of values shifted by a constant. Every `N` samples (each
//! time the ring wraps) the sums are recomputed exactly from the ring and the shift is reset to
//! the window's mean, so the centred moments are formed without cancellation even for a large
//! offset (20 000 +- noise) and rounding never accumulates. The normal equations are solved in
//! closed form from the centred moments; for `Trend::None` the rank-1 mean terms are expanded
//! analytically (their `M^2` parts cancel exactly), never formed as raw sums of squares.
//!
//! # States ([`Ar2Status`], first match wins)
//! * `WarmingUp`: fewer than `N` values since construction or [`Ar2Window::restart`].
//! * `NotFinite`: a non-finite value, or one beyond [`MAX_ABS_INPUT`], is in the window (or a
//!   non-finite level, when the level is used: `min_rms_fraction > 0`).
//! * `Flat`: the normal equations are singular. Exactly: one of the columns `v[t]`, `v[t-L]`,
//!   `v[t-2L]` is constant over the equation set, found from the run of identical values
//!   ending at `i`, `i-L` and `i-2L` (running sums keep a rounding residue after a varying
//!   segment, so they cannot see an exact 0). Relative to the data's scale: the normal matrix
//!   `G` of the regressors (centred for `Trend::Constant`) has
//!   `det G <= SINGULAR_REL * G11 * G22` (Hadamard's bound; for centred regressors this is
//!   `1 - corr(v[t-L], v[t-2L])^2 <= 1e-12`), e.g. an exact exponential decay.
//! * `LowAmplitude`: `rms < min_rms_fraction * mean(|level|)` over the window.
//! * `RealRoots`, `Oscillatory`: the fit's roots are real, or a complex pair.

use core::f64::consts::PI;

use serde::{Deserialize, Serialize};

use crate::config::MAX_WINDOW;
use crate::detrend::{CompensatedSum, MAX_ABS_INPUT};
use crate::error::{invalid, Error, Result};
use crate::ring::Ring;

/// Relative singularity bound of the 2x2 normal matrix: `det <= SINGULAR_REL * G11 * G22`.
pub const SINGULAR_REL: f64 = 1e-12;

/// Deterministic part of the regression.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Ar2Trend {
    /// No intercept: `v[t] = a1 v[t-L] + a2 v[t-2L] + e` (statsmodels `trend="n"`).
    None,
    /// An intercept: `v[t] = c + a1 v[t-L] + a2 v[t-2L] + e` (statsmodels `trend="c"`).
    #[default]
    Constant,
}

impl Ar2Trend {
    /// Names accepted by [`Ar2Trend::from_name`].
    pub const NAMES: [&'static str; 2] = ["none", "constant"];

    /// `"none"` or `"constant"`.
    pub fn name(self) -> &'static str {
        match self {
            Self::None => "none",
            Self::Constant => "constant",
        }
    }

    /// Parses [`Ar2Trend::name`].
    pub fn from_name(name: &str) -> Result<Self> {
        match name {
            "none" => Ok(Self::None),
            "constant" => Ok(Self::Constant),
            _ => Err(Error::UnknownName {
                kind: "AR(2) trend",
                name: name.into(),
                known: Self::NAMES.join(", "),
            }),
        }
    }

    /// Number of fitted parameters (2 or 3).
    pub fn parameters(self) -> usize {
        match self {
            Self::None => 2,
            Self::Constant => 3,
        }
    }
}

/// Configuration of [`Ar2Window`], validated once by [`Ar2Config::validate`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Ar2Config {
    /// Trailing window `N`, samples. Range `2 * lag + trend.parameters() + 2 ..= 100000`
    /// (at least two equations more than parameters). Default 625 (1.25 s at 500 Hz).
    pub window: usize,
    /// Lag `L` between the regressors, samples. Min 1, default 5 (10 ms at 500 Hz). Keep it
    /// fixed in seconds ([`Ar2Config::from_seconds`]) so a profile means the same at any rate.
    pub lag: usize,
    /// Intercept or none. Default [`Ar2Trend::Constant`].
    pub trend: Ar2Trend,
    /// Amplitude floor: the window is `LowAmplitude` when its rms is below this fraction of
    /// its mean absolute level (the mean absolute rotor speed). Unit-free, range [0, 1],
    /// 0 disables (the level is then not read). Default 0.
    pub min_rms_fraction: f64,
}

impl Default for Ar2Config {
    fn default() -> Self {
        Self {
            window: 625,
            lag: 5,
            trend: Ar2Trend::Constant,
            min_rms_fraction: 0.0,
        }
    }
}

impl Ar2Config {
    /// The configuration with the window and lag given in seconds at `rate_hz`, each rounded
    /// to whole samples (the lag kept >= 1), then validated.
    pub fn from_seconds(
        rate_hz: f64,
        window_s: f64,
        lag_s: f64,
        trend: Ar2Trend,
        min_rms_fraction: f64,
    ) -> Result<Self> {
        if !(rate_hz.is_finite() && (1.0..=100_000.0).contains(&rate_hz)) {
            return Err(invalid("sample_rate_hz", rate_hz, "[1, 100000] Hz"));
        }
        let samples = |s: f64, field: &str| -> Result<usize> {
            let n = libm::round(s * rate_hz);
            if !(s.is_finite() && s > 0.0 && n <= MAX_WINDOW as f64) {
                return Err(invalid(field, s, "> 0 s and <= 100000 samples"));
            }
            Ok(n as usize)
        };
        let c = Self {
            window: samples(window_s, "ar2.window_s")?,
            lag: samples(lag_s, "ar2.lag_s")?.max(1),
            trend,
            min_rms_fraction,
        };
        c.validate()?;
        Ok(c)
    }

    /// Number of regression equations `N - 2L`.
    pub fn equations(&self) -> usize {
        self.window.saturating_sub(2 * self.lag)
    }

    /// Checks every field; the error names the field and its allowed range.
    pub fn validate(&self) -> Result<()> {
        if self.lag == 0 || self.lag > MAX_WINDOW {
            return Err(invalid("ar2.lag", self.lag, "1..=100000 samples"));
        }
        let min = 2 * self.lag + self.trend.parameters() + 2;
        if self.window < min || self.window > MAX_WINDOW {
            let allowed = alloc::format!(
                "{min}..=100000 samples (2 * lag + {} for trend `{}`)",
                self.trend.parameters() + 2,
                self.trend.name()
            );
            return Err(invalid("ar2.window", self.window, &allowed));
        }
        let f = self.min_rms_fraction;
        if !(0.0..=1.0).contains(&f) {
            return Err(invalid("ar2.min_rms_fraction", f, "[0, 1] (0 disables)"));
        }
        Ok(())
    }
}

/// Why an [`Ar2Output`] has (or has no) indicator value; `code()` is stable (Python columns).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[repr(u8)]
pub enum Ar2Status {
    /// Fewer than `N` values since (re)start. Indicator NaN.
    WarmingUp = 0,
    /// A non-finite or out-of-range value is in the window. Indicator NaN.
    NotFinite = 1,
    /// Singular normal equations (a constant column or collinear regressors). Indicator 0.
    Flat = 2,
    /// The window's rms is below `min_rms_fraction` of its mean level. Indicator 0.
    LowAmplitude = 3,
    /// The fitted roots are real: no oscillatory mode. Indicator 0.
    RealRoots = 4,
    /// A complex root pair: indicator = its modulus clamped to [0, 1].
    Oscillatory = 5,
}

impl Ar2Status {
    /// Every status, indexed by its code.
    pub const ALL: [Ar2Status; 6] = [
        Self::WarmingUp,
        Self::NotFinite,
        Self::Flat,
        Self::LowAmplitude,
        Self::RealRoots,
        Self::Oscillatory,
    ];

    /// Stable numeric code (the index in [`Ar2Status::ALL`]).
    pub fn code(self) -> u8 {
        self as u8
    }

    /// Snake-case name, e.g. `"low_amplitude"`.
    pub fn name(self) -> &'static str {
        match self {
            Self::WarmingUp => "warming_up",
            Self::NotFinite => "not_finite",
            Self::Flat => "flat",
            Self::LowAmplitude => "low_amplitude",
            Self::RealRoots => "real_roots",
            Self::Oscillatory => "oscillatory",
        }
    }

    /// The status with this code.
    pub fn from_code(code: u8) -> Option<Self> {
        Self::ALL.get(usize::from(code)).copied()
    }
}

/// The fit of one window.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Ar2Output {
    /// Coefficient of `v[t-L]`; NaN when `WarmingUp`, `NotFinite` or `Flat`.
    pub a1: f64,
    /// Coefficient of `v[t-2L]`; NaN when `WarmingUp`, `NotFinite` or `Flat`.
    pub a2: f64,
    /// Intercept `c` (0 for [`Ar2Trend::None`]); NaN when `a1` is.
    pub intercept: f64,
    /// Modulus `sqrt(-a2)` of the complex root pair, 0 for real roots; NaN when `a1` is.
    /// Reported unclamped (and also when `LowAmplitude`, for diagnosis).
    pub modulus: f64,
    /// Frequency of the complex pair, cycles per sample (Hz = `frequency * rate_hz`);
    /// NaN for real roots and when `a1` is NaN.
    pub frequency: f64,
    /// Standard deviation (ddof 0) of the window's `N` values; NaN when `WarmingUp` or
    /// `NotFinite`; exactly 0 for a window of identical values.
    pub rms: f64,
    /// Why the indicator has its value.
    pub status: Ar2Status,
}

impl Ar2Output {
    fn undefined(status: Ar2Status, rms: f64) -> Self {
        Self {
            a1: f64::NAN,
            a2: f64::NAN,
            intercept: f64::NAN,
            modulus: f64::NAN,
            frequency: f64::NAN,
            rms,
            status,
        }
    }

    /// The early-warning indicator `E` for the detectors: the modulus clamped to [0, 1] when
    /// `Oscillatory`; 0 when `RealRoots`, `LowAmplitude` or `Flat` (no oscillatory mode to
    /// lose its damping: as far from LOC as it gets); NaN when `WarmingUp` or `NotFinite`
    /// (undefined, never a made-up 0). The clamp: a modulus > 1 is a growing oscillation, as
    /// LOC-like as 1, and the detectors' prior is a median of the values, which must be a
    /// probability.
    pub fn indicator(&self) -> f64 {
        match self.status {
            Ar2Status::Oscillatory => self.modulus.clamp(0.0, 1.0),
            Ar2Status::RealRoots | Ar2Status::LowAmplitude | Ar2Status::Flat => 0.0,
            Ar2Status::WarmingUp | Ar2Status::NotFinite => f64::NAN,
        }
    }

    /// Damping ratio `zeta` of the complex root pair read as a sampled continuous mode: the
    /// root `z = r e^(i theta)` per lag (`theta = acos(a1 / (2 r))`, the angle per `L`
    /// samples) is `exp(s tau)` with `s tau = ln r + i theta`, so
    /// `zeta = -ln r / sqrt(ln^2 r + theta^2)`, independent of the lag and of the mode's
    /// frequency (the modulus `r = exp(-zeta w_n tau)` is not: a slow, well-damped mode sits
    /// near the unit circle at a short lag). Negative for a growing mode (`r > 1`); NaN
    /// unless the roots are a complex pair (`Oscillatory`, or `LowAmplitude` with one).
    pub fn damping_ratio(&self) -> f64 {
        if !(self.modulus > 0.0 && self.frequency.is_finite()) {
            return f64::NAN;
        }
        let ln_r = libm::log(self.modulus);
        let theta = libm::acos((self.a1 / (2.0 * self.modulus)).clamp(-1.0, 1.0));
        -ln_r / libm::sqrt(ln_r * ln_r + theta * theta)
    }

    /// The damping indicator `E = 1 - zeta` ([`Ar2Output::damping_ratio`]) clamped to
    /// [0, 1] when `Oscillatory` (1: an undamped or growing mode, LOC; 0: critically damped
    /// or more); the same 0 and NaN cases as [`Ar2Output::indicator`].
    pub fn damping_indicator(&self) -> f64 {
        match self.status {
            Ar2Status::Oscillatory => (1.0 - self.damping_ratio()).clamp(0.0, 1.0),
            Ar2Status::RealRoots | Ar2Status::LowAmplitude | Ar2Status::Flat => 0.0,
            Ar2Status::WarmingUp | Ar2Status::NotFinite => f64::NAN,
        }
    }

    /// [`Ar2Output::frequency`] in Hz at `rate_hz` samples per second.
    pub fn frequency_hz(&self, rate_hz: f64) -> f64 {
        self.frequency * rate_hz
    }
}

/// Compensated running sums over the equation set (values shifted by the window's shift):
/// `y = v[t]`, `p = v[t-L]`, `q = v[t-2L]`.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
struct EquationSums {
    p: CompensatedSum,
    q: CompensatedSum,
    y: CompensatedSum,
    pp: CompensatedSum,
    pq: CompensatedSum,
    qq: CompensatedSum,
    py: CompensatedSum,
    qy: CompensatedSum,
}

impl EquationSums {
    /// Adds (`sign = 1`) or removes (`sign = -1`) one equation.
    fn update(&mut self, y: f64, p: f64, q: f64, sign: f64) {
        self.p.add(sign * p);
        self.q.add(sign * q);
        self.y.add(sign * y);
        self.pp.add(sign * (p * p));
        self.pq.add(sign * (p * q));
        self.qq.add(sign * (q * q));
        self.py.add(sign * (p * y));
        self.qy.add(sign * (q * y));
    }
}

/// Running sums over the whole window: shifted values, their squares, absolute levels.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
struct WindowSums {
    v: CompensatedSum,
    vv: CompensatedSum,
    level: CompensatedSum,
}

impl WindowSums {
    fn update(&mut self, v: f64, level: f64, sign: f64) {
        self.v.add(sign * v);
        self.vv.add(sign * (v * v));
        self.level.add(sign * level);
    }
}

/// Rolling AR(2) fit over a trailing window (see the module documentation).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Ar2Window {
    config: Ar2Config,
    values: Ring,
    levels: Ring,
    // Length of the run of identical values ending at each position (0 for an invalid
    // value), capped at `N`; f64 because that is what the ring holds (exact integers).
    runs: Ring,
    shift: f64,
    eq: EquationSums,
    win: WindowSums,
    non_finite: usize,
}

impl Ar2Window {
    /// An estimator for `config` (validated here); allocates its three rings once.
    pub fn new(config: Ar2Config) -> Result<Self> {
        config.validate()?;
        Ok(Self {
            config,
            values: Ring::new(config.window),
            levels: Ring::new(config.window),
            runs: Ring::new(config.window),
            shift: 0.0,
            eq: EquationSums::default(),
            win: WindowSums::default(),
            non_finite: 0,
        })
    }

    /// The configuration.
    pub fn config(&self) -> &Ar2Config {
        &self.config
    }

    fn shifted(&self, v: f64) -> f64 {
        if v.is_finite() {
            v - self.shift
        } else {
            0.0
        }
    }

    /// Feeds one detrended value `v` and its level (the sample's mean absolute rotor speed;
    /// read only when `min_rms_fraction > 0`, any value otherwise); returns the fit of the
    /// window ending here.
    pub fn step(&mut self, v: f64, level: f64) -> Ar2Output {
        let (n, lag) = (self.config.window, self.config.lag);
        let uses_level = self.config.min_rms_fraction > 0.0;
        let valid = v.is_finite()
            && v.abs() <= MAX_ABS_INPUT
            && (!uses_level || (level.is_finite() && level.abs() <= MAX_ABS_INPUT));
        let stored = if valid { v } else { f64::NAN };
        let stored_level = if valid && uses_level {
            level.abs()
        } else {
            0.0
        };
        let run = match (self.values.newest(0), self.runs.newest(0)) {
            (Some(p), Some(r)) if valid && p == stored => (r + 1.0).min(n as f64),
            _ => f64::from(u8::from(valid)),
        };
        let old = self.values.push(stored);
        let old_level = self.levels.push(stored_level);
        self.runs.push(run);
        if let (Some(old), Some(old_level)) = (old, old_level) {
            // The oldest equation (v[i-N+2L], v[i-N+L], v[i-N]) leaves with v[i-N].
            if let (Some(y), Some(p)) =
                (self.values.newest(n - 2 * lag), self.values.newest(n - lag))
            {
                let (y, p, q) = (self.shifted(y), self.shifted(p), self.shifted(old));
                self.eq.update(y, p, q, -1.0);
            }
            self.win.update(self.shifted(old), old_level, -1.0);
            if !old.is_finite() {
                self.non_finite -= 1;
            }
        }
        if let (Some(p), Some(q)) = (self.values.newest(lag), self.values.newest(2 * lag)) {
            let (y, p, q) = (self.shifted(stored), self.shifted(p), self.shifted(q));
            self.eq.update(y, p, q, 1.0);
        }
        self.win.update(self.shifted(stored), stored_level, 1.0);
        if !valid {
            self.non_finite += 1;
        }
        if self.values.is_full() && self.values.head() == 0 {
            self.recompute();
        }
        self.output()
    }

    fn run_at(&self, k: usize) -> f64 {
        self.runs.newest(k).unwrap_or(0.0)
    }

    fn output(&self) -> Ar2Output {
        if !self.values.is_full() {
            return Ar2Output::undefined(Ar2Status::WarmingUp, f64::NAN);
        }
        if self.non_finite > 0 {
            return Ar2Output::undefined(Ar2Status::NotFinite, f64::NAN);
        }
        let (n, lag) = (self.config.window, self.config.lag);
        let nf = n as f64;
        let rms = if self.run_at(0) >= nf {
            0.0
        } else {
            let mean = self.win.v.value() / nf;
            libm::sqrt((self.win.vv.value() / nf - mean * mean).max(0.0))
        };
        // A constant column v[t], v[t-L] or v[t-2L]: its rows end at i, i-L, i-2L.
        let m = self.config.equations() as f64;
        if self.run_at(0) >= m || self.run_at(lag) >= m || self.run_at(2 * lag) >= m {
            return Ar2Output::undefined(Ar2Status::Flat, rms);
        }
        let Some((a1, a2, intercept)) = self.solve() else {
            return Ar2Output::undefined(Ar2Status::Flat, rms);
        };
        let (modulus, frequency) = if a1 * a1 + 4.0 * a2 < 0.0 {
            let r = libm::sqrt(-a2);
            let cos = (a1 / (2.0 * r)).clamp(-1.0, 1.0);
            (r, libm::acos(cos) / (2.0 * PI * lag as f64))
        } else {
            (0.0, f64::NAN)
        };
        let mean_level = self.win.level.value() / nf;
        let status = if rms < self.config.min_rms_fraction * mean_level {
            Ar2Status::LowAmplitude
        } else if modulus > 0.0 {
            Ar2Status::Oscillatory
        } else {
            Ar2Status::RealRoots
        };
        Ar2Output {
            a1,
            a2,
            intercept,
            modulus,
            frequency,
            rms,
            status,
        }
    }

    /// Least-squares `(a1, a2, c)` from the running sums, or None when singular.
    fn solve(&self) -> Option<(f64, f64, f64)> {
        let e = &self.eq;
        let m = self.config.equations() as f64;
        let (sp, sq, sy) = (e.p.value(), e.q.value(), e.y.value());
        // Means (shifted) and centred cross products of the regressors p, q and response y.
        let (up, uq, uy) = (sp / m, sq / m, sy / m);
        let cpp = (e.pp.value() - sp * up).max(0.0);
        let cqq = (e.qq.value() - sq * uq).max(0.0);
        let cpq = e.pq.value() - sp * uq;
        let cpy = e.py.value() - sp * uy;
        let cqy = e.qy.value() - sq * uy;
        // Without an intercept the normal matrix is G = C + m u u^T (u = unshifted means);
        // with one, G = C (u = 0).
        let (mp, mq, my) = match self.config.trend {
            Ar2Trend::None => (self.shift + up, self.shift + uq, self.shift + uy),
            Ar2Trend::Constant => (0.0, 0.0, 0.0),
        };
        // Scale G to a unit diagonal, D^-1 G D^-1 with D = diag(sqrt(G11), sqrt(G22)): every
        // product below is then bounded by the data's scale, never its square (no overflow up
        // to MAX_ABS_INPUT), and the scaled determinant is Hadamard's ratio det G / (G11 G22).
        let dp = libm::sqrt(cpp + m * mp * mp);
        let dq = libm::sqrt(cqq + m * mq * mq);
        if !(dp > 0.0 && dq > 0.0) {
            return None;
        }
        let (cpp, cqq, cpq) = (cpp / dp / dp, cqq / dq / dq, cpq / dp / dq);
        let (cpy, cqy, mp, mq) = (cpy / dp, cqy / dq, mp / dp, mq / dq);
        // Cramer's rule on G a = b, b = c + m u my, with the m^2 terms of the determinant and
        // the numerators cancelled analytically (they vanish identically).
        let det = cpp * cqq - cpq * cpq + m * (mp * mp * cqq + mq * mq * cpp - 2.0 * mp * mq * cpq);
        if det.is_nan() || det <= SINGULAR_REL {
            return None;
        }
        let num1 =
            cpy * cqq - cqy * cpq + m * (mq * (cpy * mq - cqy * mp) + my * (mp * cqq - mq * cpq));
        let num2 =
            cpp * cqy - cpq * cpy + m * (my * (mq * cpp - mp * cpq) + mp * (mp * cqy - mq * cpy));
        let (a1, a2) = (num1 / det / dp, num2 / det / dq);
        let c = match self.config.trend {
            // c = mean(y) - a1 mean(p) - a2 mean(q), in unshifted coordinates.
            Ar2Trend::Constant => self.shift * (1.0 - a1 - a2) + uy - a1 * up - a2 * uq,
            Ar2Trend::None => 0.0,
        };
        Some((a1, a2, c))
    }

    fn recompute(&mut self) {
        let (n, lag) = (self.config.window, self.config.lag);
        let mut total = CompensatedSum::default();
        let mut finite = 0usize;
        for v in self.values.iter().filter(|v| v.is_finite()) {
            total.add(v);
            finite += 1;
        }
        self.shift = if finite > 0 {
            total.value() / finite as f64
        } else {
            0.0
        };
        let mut eq = EquationSums::default();
        let mut win = WindowSums::default();
        // Oldest first: position k from the oldest is newest(n - 1 - k).
        for k in 0..n {
            let at = |j: usize| self.values.newest(n - 1 - j).unwrap_or(f64::NAN);
            let level = self.levels.newest(n - 1 - k).unwrap_or(0.0);
            win.update(self.shifted(at(k)), level, 1.0);
            if k >= 2 * lag {
                let (y, p, q) = (at(k), at(k - lag), at(k - 2 * lag));
                eq.update(self.shifted(y), self.shifted(p), self.shifted(q), 1.0);
            }
        }
        self.eq = eq;
        self.win = win;
    }

    /// Internal invariants hold (for restored snapshots).
    pub fn is_consistent(&self) -> bool {
        let n = self.config.window;
        let rings = [&self.values, &self.levels, &self.runs];
        self.config.validate().is_ok()
            && rings
                .iter()
                .all(|r| r.is_consistent() && r.capacity() == n && r.head() == self.values.head())
            && self.levels.len() == self.values.len()
            && self.runs.len() == self.values.len()
            && self.shift.is_finite()
            && self
                .runs
                .iter()
                .all(|r| (0.0..=n as f64).contains(&r) && r == libm::trunc(r))
            && self.non_finite == self.values.iter().filter(|v| !v.is_finite()).count()
    }

    /// Forgets all samples (keeps the configuration and the allocation): the next `N - 1`
    /// outputs are `WarmingUp`.
    pub fn restart(&mut self) {
        self.values.clear();
        self.levels.clear();
        self.runs.clear();
        self.shift = 0.0;
        self.eq = EquationSums::default();
        self.win = WindowSums::default();
        self.non_finite = 0;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn config(window: usize, lag: usize, trend: Ar2Trend) -> Ar2Config {
        Ar2Config {
            window,
            lag,
            trend,
            min_rms_fraction: 0.0,
        }
    }

    fn run(c: Ar2Config, xs: &[f64]) -> Ar2Output {
        let mut w = Ar2Window::new(c).unwrap();
        let mut last = None;
        for &x in xs {
            last = Some(w.step(x, 1.0));
        }
        last.unwrap()
    }

    #[test]
    fn hand_computed_lag1_no_trend() {
        // v = [1, 2, 0, 1, 3, 1], L = 1, N = 6, trend none: equations t = 2..5
        //   y = [0, 1, 3, 1], p = [2, 0, 1, 3], q = [1, 2, 0, 1]
        // G = [[pp, pq], [pq, qq]] = [[14, 5], [5, 6]], b = [py, qy] = [6, 3]
        // det = 84 - 25 = 59; a1 = (6*6 - 3*5)/59 = 21/59; a2 = (14*3 - 5*6)/59 = 12/59
        let out = run(
            config(6, 1, Ar2Trend::None),
            &[1.0, 2.0, 0.0, 1.0, 3.0, 1.0],
        );
        assert!((out.a1 - 21.0 / 59.0).abs() < 1e-14, "{out:?}");
        assert!((out.a2 - 12.0 / 59.0).abs() < 1e-14, "{out:?}");
        assert_eq!(out.intercept, 0.0);
        // a1^2 + 4 a2 > 0: real roots.
        assert_eq!(out.status, Ar2Status::RealRoots);
        assert_eq!((out.modulus, out.indicator()), (0.0, 0.0));
        assert!(out.frequency.is_nan());
        // rms: mean 4/3, sum of squares 16 -> var = 16/6 - 16/9 = 8/9.
        assert!((out.rms - libm::sqrt(8.0 / 9.0)).abs() < 1e-14);
    }

    #[test]
    fn hand_computed_lag1_constant() {
        // v = [1, 2, 0, 1, 3, 1, 2], L = 1, N = 7, intercept: equations t = 2..6
        //   y = [0, 1, 3, 1, 2], p = [2, 0, 1, 3, 1], q = [1, 2, 0, 1, 3], all of mean 7/5
        //   cpp = 15 - 49/5 = 26/5, cqq = 26/5, cpq = 8 - 49/5 = -9/5,
        //   cpy = 8 - 49/5 = -9/5, cqy = 9 - 49/5 = -4/5
        //   det = (676 - 81)/25 = 119/5; a1 = (-9/5 * 26/5 - (-4/5)(-9/5)) / det = -54/119
        //   a2 = (26/5 * (-4/5) - (-9/5)(-9/5)) / det = -37/119; c = 7/5 (1 - a1 - a2) = 42/17
        let out = run(
            config(7, 1, Ar2Trend::Constant),
            &[1.0, 2.0, 0.0, 1.0, 3.0, 1.0, 2.0],
        );
        assert!((out.a1 + 54.0 / 119.0).abs() < 1e-14, "{out:?}");
        assert!((out.a2 + 37.0 / 119.0).abs() < 1e-14, "{out:?}");
        assert!((out.intercept - 42.0 / 17.0).abs() < 1e-14, "{out:?}");
        // a1^2 + 4 a2 < 0: a complex pair of modulus sqrt(37/119).
        assert_eq!(out.status, Ar2Status::Oscillatory);
        let r = libm::sqrt(37.0 / 119.0);
        assert!((out.modulus - r).abs() < 1e-14);
        assert_eq!(out.indicator(), out.modulus);
        let f = libm::acos(-54.0 / 119.0 / (2.0 * r)) / (2.0 * PI);
        assert!((out.frequency - f).abs() < 1e-14);
    }

    #[test]
    fn damped_sinusoid_gives_its_modulus_and_frequency() {
        // x[t] = r^t cos(w t) satisfies x[t] = 2 r^L cos(w L) x[t-L] - r^2L x[t-2L] exactly:
        // modulus r^L, frequency w / (2 pi) cycles per sample (for w L < pi).
        for (r, w, lag, trend) in [
            (0.95, 0.3, 1, Ar2Trend::None),
            (0.95, 0.3, 1, Ar2Trend::Constant),
            (0.999, 2.0 * PI * 7.0 / 500.0, 5, Ar2Trend::Constant),
            (0.999, 2.0 * PI * 7.0 / 500.0, 5, Ar2Trend::None),
            (1.0, 0.05, 3, Ar2Trend::Constant),
            (1.002, 0.4, 2, Ar2Trend::None),
        ] {
            let xs: Vec<f64> = (0..700)
                .map(|t| libm::pow(r, t as f64) * libm::cos(w * t as f64))
                .collect();
            let out = run(config(300, lag, trend), &xs);
            let want = libm::pow(r, lag as f64);
            assert_eq!(out.status, Ar2Status::Oscillatory, "{r} {w} {lag}");
            assert!((out.modulus - want).abs() < 1e-9, "{out:?} want {want}");
            assert!((out.frequency - w / (2.0 * PI)).abs() < 1e-9, "{out:?}");
            assert!(out.intercept.abs() < 1e-9);
            assert!((out.indicator() - want.min(1.0)).abs() < 1e-9);
            assert!(out.indicator() <= 1.0);
        }
    }

    #[test]
    fn damping_ratio_is_the_continuous_modes_at_any_lag_and_frequency() {
        // x(t) = exp(-zeta w_n t) cos(w_d t), w_d = w_n sqrt(1 - zeta^2), sampled at 500 Hz:
        // the fit's damping ratio is zeta whatever the lag and the frequency, while the
        // modulus exp(-zeta w_n L / 500) moves with both (a slow mode sits near 1).
        let rate = 500.0;
        for (zeta, f_hz, lag) in [
            (0.05, 6.0, 5),
            (0.05, 6.0, 1),
            (0.05, 1.5, 5),
            (0.6, 2.0, 5),
            (0.3, 9.0, 3),
            (-0.02, 5.0, 5),
        ] {
            let wn = 2.0 * PI * f_hz;
            let wd = wn * libm::sqrt(1.0 - zeta * zeta);
            let xs: Vec<f64> = (0..900)
                .map(|t| {
                    let s = t as f64 / rate;
                    libm::exp(-zeta * wn * s) * libm::cos(wd * s)
                })
                .collect();
            let out = run(config(600, lag, Ar2Trend::Constant), &xs);
            assert_eq!(out.status, Ar2Status::Oscillatory, "{zeta} {f_hz} {lag}");
            assert!((out.damping_ratio() - zeta).abs() < 1e-6, "{zeta}: {out:?}");
            let want = (1.0 - zeta).clamp(0.0, 1.0);
            assert!((out.damping_indicator() - want).abs() < 1e-6);
        }
        // The slow, well-damped mode of a manoeuvre against the light damping of LOC: by the
        // modulus the slow mode is the more LOC-like, by the damping ratio it is not.
        let fit = |zeta: f64, f_hz: f64| {
            let wn = 2.0 * PI * f_hz;
            let wd = wn * libm::sqrt(1.0 - zeta * zeta);
            let xs: Vec<f64> = (0..900)
                .map(|t| libm::exp(-zeta * wn * t as f64 / rate) * libm::cos(wd * t as f64 / rate))
                .collect();
            run(config(600, 5, Ar2Trend::Constant), &xs)
        };
        let (slow, loc) = (fit(0.5, 1.0), fit(0.09, 6.5));
        assert!(slow.modulus > loc.modulus);
        assert!(slow.damping_indicator() < 0.6 && loc.damping_indicator() > 0.9);
        // No complex pair (a flat window): NaN ratio, the modulus indicator's 0.
        let flat = run(config(300, 1, Ar2Trend::Constant), &[1.0; 10].repeat(40));
        assert!(flat.damping_ratio().is_nan());
        assert_eq!(flat.damping_indicator(), flat.indicator());
    }

    #[test]
    fn white_noise_has_no_strong_mode() {
        let mut state = 12345u64;
        let mut noise = || {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (state >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        };
        let xs: Vec<f64> = (0..5000).map(|_| noise()).collect();
        let mut w = Ar2Window::new(config(625, 5, Ar2Trend::Constant)).unwrap();
        let mut worst: f64 = 0.0;
        for &x in &xs {
            let out = w.step(x, 1.0);
            if out.status != Ar2Status::WarmingUp {
                assert!(matches!(
                    out.status,
                    Ar2Status::RealRoots | Ar2Status::Oscillatory
                ));
                worst = worst.max(out.indicator());
            }
        }
        // a2 ~ N(0, 1/615) for white noise: the bound 0.4 is -a2 = 0.16, 4 sigma (measured
        // worst over the 4376 windows: 0.27). A lightly damped mode gives ~1 (test above).
        assert!(worst < 0.4, "{worst}");
    }

    #[test]
    fn constant_window_is_flat_with_zero_rms() {
        for trend in [Ar2Trend::None, Ar2Trend::Constant] {
            let mut w = Ar2Window::new(config(20, 2, trend)).unwrap();
            for i in 0..50 {
                let out = w.step(libm::sin(i as f64), 1.0);
                assert_ne!(out.status, Ar2Status::Flat);
            }
            let outs: Vec<Ar2Output> = (0..40).map(|_| w.step(20_000.125, 1.0)).collect();
            // y column (last N - 2L = 16 values) constant from the 16th stuck sample on.
            assert!(
                outs[..15].iter().all(|o| o.status != Ar2Status::Flat),
                "{outs:?}"
            );
            assert!(outs[15..].iter().all(|o| o.status == Ar2Status::Flat));
            assert!(outs[15..]
                .iter()
                .all(|o| o.indicator() == 0.0 && o.a1.is_nan()));
            assert_eq!(outs[39].rms, 0.0);
            // Motion right after the stuck stretch: the lagged columns are still constant.
            let after: Vec<Ar2Status> = (0..6).map(|i| w.step(i as f64, 1.0).status).collect();
            assert_eq!(&after[..4], &[Ar2Status::Flat; 4], "{after:?}");
            assert_ne!(after[4], Ar2Status::Flat);
        }
    }

    #[test]
    fn scale_invariant_up_to_the_input_limit() {
        // The fit of c * v equals the fit of v (intercept times c) from 1e-140 to 1e140: the
        // solve never squares a moment, so nothing overflows or underflows below 1e150.
        let xs: Vec<f64> = (0..400)
            .map(|t| libm::sin(t as f64 * 0.37) + 0.3 * libm::cos(t as f64 * 1.9 + 0.5) + 0.1)
            .collect();
        for trend in [Ar2Trend::None, Ar2Trend::Constant] {
            let base = run(config(200, 3, trend), &xs);
            assert!(matches!(
                base.status,
                Ar2Status::Oscillatory | Ar2Status::RealRoots
            ));
            for scale in [1e-140, 1e-20, 1e20, 1e140] {
                let scaled: Vec<f64> = xs.iter().map(|x| x * scale).collect();
                let out = run(config(200, 3, trend), &scaled);
                assert_eq!(out.status, base.status, "{scale:e}");
                assert!(
                    (out.a1 - base.a1).abs() < 1e-12,
                    "{scale:e} {out:?} {base:?}"
                );
                assert!((out.a2 - base.a2).abs() < 1e-12, "{scale:e}");
                assert!(
                    (out.intercept / scale - base.intercept).abs() < 1e-12,
                    "{scale:e}"
                );
                assert!(
                    (out.rms / scale - base.rms).abs() < 1e-12 * base.rms,
                    "{scale:e}"
                );
            }
        }
    }

    #[test]
    fn exact_exponential_decay_is_singular() {
        // v[t] = 0.9^t: v[t-L] and v[t-2L] are proportional, so the fit is not unique.
        let xs: Vec<f64> = (0..40).map(|t| libm::pow(0.9, t as f64)).collect();
        assert_eq!(
            run(config(30, 1, Ar2Trend::None), &xs).status,
            Ar2Status::Flat
        );
    }

    #[test]
    fn nan_in_and_out_of_the_window() {
        let c = config(8, 1, Ar2Trend::Constant);
        let mut w = Ar2Window::new(c).unwrap();
        let xs: Vec<f64> = (0..40)
            .map(|i| libm::sin(i as f64 * 0.7) + 0.1 * (i % 3) as f64)
            .collect();
        let mut statuses = Vec::new();
        for (i, &x) in xs.iter().enumerate() {
            let x = match i {
                12 => f64::NAN,
                25 => 2e150, // beyond MAX_ABS_INPUT
                _ => x,
            };
            statuses.push(w.step(x, 1.0).status);
        }
        let defined = |s: &Ar2Status| matches!(s, Ar2Status::RealRoots | Ar2Status::Oscillatory);
        assert!(statuses[..7].iter().all(|s| *s == Ar2Status::WarmingUp));
        assert!(defined(&statuses[7]) && defined(&statuses[11]));
        assert!(statuses[12..20].iter().all(|s| *s == Ar2Status::NotFinite));
        assert!(defined(&statuses[20]) && defined(&statuses[24]));
        assert!(statuses[25..33].iter().all(|s| *s == Ar2Status::NotFinite));
        assert!(statuses[33..].iter().all(defined));
        // After the NaN left, the output equals a fresh estimator's on the same window.
        let fresh = run(c, &xs[32..40]);
        let mut w2 = Ar2Window::new(c).unwrap();
        let mut last = None;
        for (i, &x) in xs.iter().enumerate() {
            last = Some(w2.step(if i == 12 { f64::INFINITY } else { x }, 1.0));
        }
        let last = last.unwrap();
        assert!((last.a1 - fresh.a1).abs() < 1e-12 && (last.a2 - fresh.a2).abs() < 1e-12);
        assert!(last.indicator().is_finite());
        assert!(w.step(0.5, 1.0).indicator().is_finite());
    }

    #[test]
    fn low_amplitude_and_level_validity() {
        let c = Ar2Config {
            min_rms_fraction: 0.01,
            ..config(50, 2, Ar2Trend::Constant)
        };
        let xs: Vec<f64> = (0..200).map(|i| libm::sin(i as f64 * 0.9) * 5.0).collect();
        // rms = 5 / sqrt(2) ~ 3.5: low against a level of 1000 (floor 10), fine against 100.
        let mut w = Ar2Window::new(c).unwrap();
        let outs: Vec<Ar2Output> = xs.iter().map(|&x| w.step(x, -1000.0)).collect();
        assert!(outs[49..]
            .iter()
            .all(|o| o.status == Ar2Status::LowAmplitude));
        assert!(outs[49..]
            .iter()
            .all(|o| o.indicator() == 0.0 && o.modulus > 0.9));
        let mut w = Ar2Window::new(c).unwrap();
        let outs: Vec<Ar2Output> = xs.iter().map(|&x| w.step(x, 100.0)).collect();
        assert!(outs[49..]
            .iter()
            .all(|o| o.status == Ar2Status::Oscillatory));
        // A NaN level is invalid when the level is used, ignored when it is not.
        let mut w = Ar2Window::new(c).unwrap();
        let out = xs.iter().map(|&x| w.step(x, f64::NAN)).last().unwrap();
        assert_eq!(out.status, Ar2Status::NotFinite);
        let out = run(config(50, 2, Ar2Trend::Constant), &xs);
        assert_eq!(out.status, Ar2Status::Oscillatory);
    }

    #[test]
    fn config_validation_names_the_field() {
        let err = |c: Ar2Config| match c.validate() {
            Err(Error::InvalidConfig { field, .. }) => field,
            other => panic!("{other:?}"),
        };
        assert_eq!(err(config(10, 0, Ar2Trend::None)), "ar2.lag");
        // N - 2L >= p + 2: 2*3 + 2 + 2 = 10 for none, 11 for constant.
        assert!(config(10, 3, Ar2Trend::None).validate().is_ok());
        assert_eq!(err(config(9, 3, Ar2Trend::None)), "ar2.window");
        assert_eq!(err(config(10, 3, Ar2Trend::Constant)), "ar2.window");
        assert!(config(11, 3, Ar2Trend::Constant).validate().is_ok());
        assert_eq!(err(config(MAX_WINDOW + 1, 3, Ar2Trend::None)), "ar2.window");
        assert_eq!(err(config(10, usize::MAX, Ar2Trend::None)), "ar2.lag");
        for f in [-0.1, 1.5, f64::NAN] {
            let c = Ar2Config {
                min_rms_fraction: f,
                ..config(100, 3, Ar2Trend::None)
            };
            assert_eq!(err(c), "ar2.min_rms_fraction");
        }
        assert!(Ar2Window::new(config(9, 3, Ar2Trend::None)).is_err());
        assert!(Ar2Config::default().validate().is_ok());
    }

    #[test]
    fn from_seconds_keeps_durations() {
        for (rate, window, lag) in [
            (500.0, 625, 5),
            (200.0, 250, 2),
            (2000.0, 2500, 20),
            (250.0, 313, 3),
        ] {
            let c = Ar2Config::from_seconds(rate, 1.25, 0.01, Ar2Trend::Constant, 0.0).unwrap();
            assert_eq!((c.window, c.lag), (window, lag), "{rate}");
        }
        // A lag shorter than a sample is one sample.
        let c = Ar2Config::from_seconds(50.0, 1.0, 0.001, Ar2Trend::None, 0.0).unwrap();
        assert_eq!(c.lag, 1);
        assert!(Ar2Config::from_seconds(0.0, 1.0, 0.01, Ar2Trend::None, 0.0).is_err());
        assert!(Ar2Config::from_seconds(500.0, f64::NAN, 0.01, Ar2Trend::None, 0.0).is_err());
        assert!(Ar2Config::from_seconds(500.0, 0.01, 0.01, Ar2Trend::None, 0.0).is_err());
    }

    #[test]
    fn names_and_codes_round_trip() {
        for (k, s) in Ar2Status::ALL.iter().enumerate() {
            assert_eq!(usize::from(s.code()), k);
            assert_eq!(Ar2Status::from_code(s.code()), Some(*s));
        }
        assert_eq!(Ar2Status::from_code(6), None);
        for t in [Ar2Trend::None, Ar2Trend::Constant] {
            assert_eq!(Ar2Trend::from_name(t.name()), Ok(t));
        }
        assert!(matches!(
            Ar2Trend::from_name("ct"),
            Err(Error::UnknownName { .. })
        ));
    }

    #[test]
    fn restart_forgets_and_snapshots_round_trip() {
        let c = config(30, 2, Ar2Trend::Constant);
        let mut w = Ar2Window::new(c).unwrap();
        for i in 0..100 {
            w.step(libm::sin(i as f64 * 0.4), 1.0);
        }
        let json = serde_json::to_string(&w).unwrap();
        let mut back: Ar2Window = serde_json::from_str(&json).unwrap();
        assert!(back.is_consistent());
        for i in 100..140 {
            let x = libm::sin(i as f64 * 0.4);
            assert_eq!(w.step(x, 1.0), back.step(x, 1.0));
        }
        w.restart();
        assert!(w.is_consistent());
        for i in 0..29 {
            assert_eq!(w.step(i as f64, 1.0).status, Ar2Status::WarmingUp);
        }
        let mut bad = back.clone();
        bad.non_finite = 3;
        assert!(!bad.is_consistent());
    }
}
