//! `Ar2Window` (running sums, closed-form normal equations) against a plain batch fit of every
//! window: the regressors `v[t-L]`, `v[t-2L]` stacked from the window (centred on their two-pass
//! means when there is an intercept, which gives the same least-squares solution) and solved by
//! twice-orthogonalised Gram-Schmidt QR, with the module's status rules written out directly on
//! the window. Inputs include large offsets (20 000 +- noise, -1e6) where raw running sums of
//! squares would cancel catastrophically. Tolerance: 1e-9 x (1 + |a1| + |a2|).
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)] // a harness

use cbefore_core::{Ar2Config, Ar2Output, Ar2Status, Ar2Trend, Ar2Window};
use proptest::prelude::*;

const MAX_ABS_INPUT: f64 = 1e150;
const SINGULAR_REL: f64 = 1e-12;

/// Least squares `min |y - X b|` by MGS2 QR; returns `b` and `R`.
fn qr_solve(cols: &[Vec<f64>], y: &[f64]) -> (Vec<f64>, Vec<Vec<f64>>) {
    let p = cols.len();
    let mut q: Vec<Vec<f64>> = Vec::new();
    let mut r = vec![vec![0.0; p]; p];
    for (k, col) in cols.iter().enumerate() {
        let mut a = col.clone();
        for _ in 0..2 {
            for j in 0..k {
                let d: f64 = q[j].iter().zip(&a).map(|(u, v)| u * v).sum();
                r[j][k] += d;
                for (ai, qi) in a.iter_mut().zip(&q[j]) {
                    *ai -= d * qi;
                }
            }
        }
        let norm = a.iter().map(|v| v * v).sum::<f64>().sqrt();
        r[k][k] = norm;
        q.push(a.iter().map(|v| v / norm).collect());
    }
    let qty: Vec<f64> = q
        .iter()
        .map(|qj| qj.iter().zip(y).map(|(u, v)| u * v).sum())
        .collect();
    let mut b = vec![0.0; p];
    for k in (0..p).rev() {
        let s: f64 = (k + 1..p).map(|j| r[k][j] * b[j]).sum();
        b[k] = (qty[k] - s) / r[k][k];
    }
    (b, r)
}

/// The reference: the module's definition applied to one full window.
struct Batch {
    out: Ar2Output,
    /// Within a rounding of a status boundary (roots real/complex, singularity, amplitude).
    near_boundary: bool,
}

fn batch(c: &Ar2Config, v: &[f64], level: &[f64]) -> Batch {
    let n = c.window;
    let lag = c.lag;
    let uses_level = c.min_rms_fraction > 0.0;
    let undefined = |status, rms| Ar2Output {
        a1: f64::NAN,
        a2: f64::NAN,
        intercept: f64::NAN,
        modulus: f64::NAN,
        frequency: f64::NAN,
        rms,
        status,
    };
    let ok = |x: f64| x.is_finite() && x.abs() <= MAX_ABS_INPUT;
    if v.len() < n {
        let out = undefined(Ar2Status::WarmingUp, f64::NAN);
        return Batch {
            out,
            near_boundary: false,
        };
    }
    let (v, level) = (&v[v.len() - n..], &level[level.len() - n..]);
    if v.iter().any(|&x| !ok(x)) || (uses_level && level.iter().any(|&x| !ok(x))) {
        let out = undefined(Ar2Status::NotFinite, f64::NAN);
        return Batch {
            out,
            near_boundary: false,
        };
    }
    let nf = n as f64;
    let mean = v.iter().sum::<f64>() / nf;
    let rms = if v.iter().all(|&x| x == v[0]) {
        0.0 // documented: exactly 0 (a two-pass mean of identical values can round)
    } else {
        (v.iter().map(|x| (x - mean) * (x - mean)).sum::<f64>() / nf).sqrt()
    };
    let y: Vec<f64> = v[2 * lag..].to_vec();
    let p: Vec<f64> = v[lag..n - lag].to_vec();
    let q: Vec<f64> = v[..n - 2 * lag].to_vec();
    let constant = |c: &[f64]| c.iter().all(|&x| x == c[0]);
    if constant(&y) || constant(&p) || constant(&q) {
        return Batch {
            out: undefined(Ar2Status::Flat, rms),
            near_boundary: false,
        };
    }
    // With an intercept, OLS equals OLS of the columns centred on their (two-pass) means;
    // centring first keeps the reference accurate under a large offset.
    let centred = |c: &[f64]| {
        let m = c.iter().sum::<f64>() / c.len() as f64;
        (c.iter().map(|x| x - m).collect::<Vec<f64>>(), m)
    };
    let ((y, my), (p, mp), (q, mq)) = match c.trend {
        Ar2Trend::Constant => (centred(&y), centred(&p), centred(&q)),
        Ar2Trend::None => ((y, 0.0), (p, 0.0), (q, 0.0)),
    };
    let (b, r) = qr_solve(&[p, q], &y);
    // Hadamard ratio det G / (G11 G22) of the (centred) regressors: R_qq^2 / |q|^2.
    let ratio = r[1][1] * r[1][1] / (r[0][1] * r[0][1] + r[1][1] * r[1][1]);
    let near_singular = (ratio - SINGULAR_REL).abs() < SINGULAR_REL;
    if ratio <= SINGULAR_REL {
        return Batch {
            out: undefined(Ar2Status::Flat, rms),
            near_boundary: near_singular,
        };
    }
    let (a1, a2) = (b[0], b[1]);
    let intercept = match c.trend {
        Ar2Trend::Constant => my - a1 * mp - a2 * mq,
        Ar2Trend::None => 0.0,
    };
    let disc = a1 * a1 + 4.0 * a2;
    let (modulus, frequency) = if disc < 0.0 {
        let r = (-a2).sqrt();
        let theta = (a1 / (2.0 * r)).clamp(-1.0, 1.0).acos();
        (r, theta / (2.0 * std::f64::consts::PI * lag as f64))
    } else {
        (0.0, f64::NAN)
    };
    let floor = c.min_rms_fraction * level.iter().map(|x| x.abs()).sum::<f64>() / nf;
    let status = if rms < floor {
        Ar2Status::LowAmplitude
    } else if disc < 0.0 {
        Ar2Status::Oscillatory
    } else {
        Ar2Status::RealRoots
    };
    let scale = 1.0 + a1.abs() + a2.abs();
    Batch {
        out: Ar2Output {
            a1,
            a2,
            intercept,
            modulus,
            frequency,
            rms,
            status,
        },
        near_boundary: near_singular
            || disc.abs() < 1e-7 * scale * scale
            || (rms - floor).abs() < 1e-9 * floor,
    }
}

fn close(got: f64, want: f64, tol: f64) -> bool {
    (got.is_nan() && want.is_nan()) || (got - want).abs() <= tol
}

/// Streams `v` through an estimator and checks every output against the batch fit.
fn check_stream(c: Ar2Config, v: &[f64], level: &[f64], restart_at: Option<usize>) {
    let mut w = Ar2Window::new(c).unwrap();
    let mut start = 0;
    for i in 0..v.len() {
        if restart_at == Some(i) {
            w.restart();
            start = i;
        }
        let got = w.step(v[i], level[i]);
        let Batch {
            out: want,
            near_boundary,
        } = batch(&c, &v[start..=i], &level[start..=i]);
        let ctx = || format!("i={i} got={got:?} want={want:?} config={c:?}");
        if near_boundary {
            continue;
        }
        assert_eq!(got.status, want.status, "{}", ctx());
        let scale = if want.a1.is_nan() {
            1.0
        } else {
            1.0 + want.a1.abs() + want.a2.abs()
        };
        let tol = 1e-9 * scale;
        assert!(close(got.a1, want.a1, tol), "a1 {}", ctx());
        assert!(close(got.a2, want.a2, tol), "a2 {}", ctx());
        let c_scale = scale * (1.0 + v[start..=i].iter().fold(0.0f64, |m, x| m.max(x.abs())));
        assert!(
            close(got.intercept, want.intercept, 1e-9 * c_scale),
            "c {}",
            ctx()
        );
        // r = sqrt(-a2): the tolerance on a2 propagated (dr = da2 / 2r).
        let tol_r = tol / (2.0 * want.modulus).max(1e-3);
        assert!(close(got.modulus, want.modulus, tol_r), "r {}", ctx());
        assert!(close(got.frequency, want.frequency, 1e-7), "f {}", ctx());
        assert!(
            close(got.rms, want.rms, 1e-9 * want.rms.max(1e-300)),
            "rms {}",
            ctx()
        );
        let (e_got, e_want) = (got.indicator(), want.indicator());
        assert!(close(e_got, e_want, tol), "E {}", ctx());
        assert!(e_got.is_nan() || (0.0..=1.0).contains(&e_got));
    }
}

/// xorshift64*: deterministic long inputs without a dependency.
struct Rng(u64);
impl Rng {
    fn uniform(&mut self) -> f64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        (self.0.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 11) as f64 / (1u64 << 53) as f64
    }
}

fn trend_strategy() -> impl Strategy<Value = Ar2Trend> {
    prop_oneof![Just(Ar2Trend::None), Just(Ar2Trend::Constant)]
}

/// A damped 2-mode oscillation plus noise around `offset`: realistic AR structure.
fn signal(seed: u64, len: usize, offset: f64, noise: f64) -> Vec<f64> {
    let mut rng = Rng(seed | 1);
    let (mut x1, mut x2) = (0.0, 0.0);
    (0..len)
        .map(|_| {
            let e = rng.uniform() - 0.5;
            let x = 1.6 * x1 - 0.8 * x2 + e;
            x2 = x1;
            x1 = x;
            offset + x + noise * (rng.uniform() - 0.5)
        })
        .collect()
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(96))]

    #[test]
    fn streaming_equals_batch_random(
        xs in proptest::collection::vec(-1e3f64..1e3, 1..400),
        window_extra in 0usize..60,
        lag in 1usize..6,
        trend in trend_strategy(),
        bad_at in proptest::option::of((0usize..400, 0usize..3)),
        restart_at in proptest::option::of(0usize..400),
    ) {
        let mut xs = xs;
        if let Some((k, kind)) = bad_at {
            if k < xs.len() {
                xs[k] = [f64::NAN, f64::INFINITY, -3e150][kind];
            }
        }
        let window = 2 * lag + trend.parameters() + 2 + window_extra;
        let c = Ar2Config { window, lag, trend, min_rms_fraction: 0.0 };
        let level = vec![0.0; xs.len()];
        check_stream(c, &xs, &level, restart_at);
    }

    #[test]
    fn streaming_equals_batch_offset_and_levels(
        seed in any::<u64>(),
        len in 50usize..1500,
        offset in prop_oneof![Just(0.0), Just(20_000.0), Just(-1e6), -5e4f64..5e4],
        noise in 0.0f64..5.0,
        window_extra in 0usize..120,
        lag in 1usize..8,
        trend in trend_strategy(),
        min_rms_fraction in prop_oneof![Just(0.0), 0.0f64..2e-4],
        stuck in proptest::option::of((0usize..1500, 1usize..200)),
    ) {
        let mut xs = signal(seed, len, offset, noise);
        if let Some((at, k)) = stuck {
            // A stuck stretch (frozen telemetry), long enough at times to make a column constant.
            for i in at..(at + k).min(len) {
                xs[i] = xs[at.min(len - 1)];
            }
        }
        let level: Vec<f64> = (0..len).map(|i| 16_000.0 + 100.0 * ((i as f64) * 0.01).sin()).collect();
        let window = 2 * lag + trend.parameters() + 2 + window_extra;
        let c = Ar2Config { window, lag, trend, min_rms_fraction };
        check_stream(c, &xs, &level, None);
    }
}

#[test]
fn long_stream_with_offset_stays_exact() {
    // 10 minutes at 500 Hz of 20 000 + an AR(2) mode, the default window: running sums are
    // updated 300 000 times between the exact recomputes every 625 samples.
    for trend in [Ar2Trend::Constant, Ar2Trend::None] {
        let c = Ar2Config {
            trend,
            ..Ar2Config::default()
        };
        let xs = signal(99, 300_000, 20_000.0, 0.5);
        let level = vec![1.0; xs.len()];
        let mut w = Ar2Window::new(c).unwrap();
        let mut checked = 0;
        for i in 0..xs.len() {
            let got = w.step(xs[i], level[i]);
            if i + 1 >= c.window && (i % 4999 == 0 || i + 1 == xs.len()) {
                let want = batch(&c, &xs[..=i], &level[..=i]).out;
                assert_eq!(got.status, want.status, "{i}");
                let tol = 1e-9 * (1.0 + want.a1.abs() + want.a2.abs());
                assert!(close(got.a1, want.a1, tol), "{i} {got:?} {want:?}");
                assert!(close(got.a2, want.a2, tol), "{i} {got:?} {want:?}");
                let tol_r = tol / (2.0 * want.modulus).max(1e-3);
                assert!(close(got.modulus, want.modulus, tol_r), "{i}");
                assert!(close(got.rms, want.rms, 1e-9 * want.rms), "{i}");
                checked += 1;
            }
        }
        assert!(checked > 50);
    }
}

fn bits(o: &Ar2Output) -> [u64; 7] {
    [
        o.a1.to_bits(),
        o.a2.to_bits(),
        o.intercept.to_bits(),
        o.modulus.to_bits(),
        o.frequency.to_bits(),
        o.rms.to_bits(),
        u64::from(o.status.code()),
    ]
}

#[test]
fn deterministic_bit_for_bit() {
    // Same input twice, and once split around a snapshot (serialise, restore, continue).
    let c = Ar2Config {
        window: 200,
        lag: 3,
        trend: Ar2Trend::Constant,
        min_rms_fraction: 1e-4,
    };
    let mut xs = signal(5, 5000, 20_000.0, 1.0);
    xs[1234] = f64::NAN;
    let level: Vec<f64> = (0..xs.len()).map(|i| 15_000.0 + (i % 17) as f64).collect();
    let runs: Vec<Vec<[u64; 7]>> = (0..2)
        .map(|_| {
            let mut w = Ar2Window::new(c).unwrap();
            xs.iter()
                .zip(&level)
                .map(|(&x, &l)| bits(&w.step(x, l)))
                .collect()
        })
        .collect();
    assert_eq!(runs[0], runs[1]);
    let mut w = Ar2Window::new(c).unwrap();
    let mut split = Vec::new();
    for i in 0..2777 {
        split.push(bits(&w.step(xs[i], level[i])));
    }
    let bytes = postcard::to_allocvec(&w).unwrap();
    let mut back: Ar2Window = postcard::from_bytes(&bytes).unwrap();
    assert!(back.is_consistent());
    for i in 2777..xs.len() {
        split.push(bits(&back.step(xs[i], level[i])));
    }
    assert_eq!(runs[0], split);
}
