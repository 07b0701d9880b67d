//! Criterion benchmarks of `Monitor::step` for each preset, on seeded synthetic rotor speeds
//! (hover noise plus a slowly drifting AR(1) component, so windows hold realistic AC1 spreads),
//! with an empirical nominal reference of 1000 atoms (the calibrated-profile shape) and the
//! paper's assumed LOC distribution. The monitor is warmed up before timing, so every timed
//! step runs the full chain (9 detectors x 2 W1 distances for the paper's presets).
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)] // a harness: failing loudly is the point

use cbefore_core::{
    Ac1Window, Ar2Config, Ar2Trend, Ar2Window, Monitor, MonitorConfig, MotorLayout, Reference,
    SignalReferences,
};
use criterion::{criterion_group, criterion_main, BatchSize, Criterion, Throughput};

/// xorshift64*: deterministic inputs without a dependency.
struct Rng(u64);
impl Rng {
    fn next_f64(&mut self) -> f64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        (self.0.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 11) as f64 / (1u64 << 53) as f64
    }
    fn normal(&mut self) -> f64 {
        let u = self.next_f64().max(1e-300);
        let v = self.next_f64();
        (-2.0 * u.ln()).sqrt() * (2.0 * std::f64::consts::PI * v).cos()
    }
}

fn rotor_speeds(n: usize, seed: u64) -> Vec<[f64; 4]> {
    let mut rng = Rng(seed);
    let mut ar = [0.0f64; 4];
    (0..n)
        .map(|_| {
            let mut s = [0.0; 4];
            for j in 0..4 {
                ar[j] = 0.7 * ar[j] + 60.0 * rng.normal();
                s[j] = 16_600.0 + ar[j] + 150.0 * rng.normal();
            }
            s
        })
        .collect()
}

fn monitor(preset: &str) -> Monitor {
    let config = MonitorConfig::preset(preset).expect("preset");
    let mut rng = Rng(7);
    let nominal: Vec<f64> = (0..20_000)
        .map(|_| (0.35 + 0.25 * rng.normal()).clamp(-1.0, 1.0))
        .collect();
    let refs = (0..3)
        .map(|_| SignalReferences {
            loc: Reference::uniform(0.9, 1.0).expect("uniform"),
            nominal: Reference::empirical(&nominal, Some(1000)).expect("empirical"),
        })
        .collect();
    let mut config = config;
    config.gate.settle_time_s = 0.0;
    Monitor::new(
        config,
        MotorLayout::builtin("betaflight-quadx").expect("layout"),
        refs,
    )
    .expect("monitor")
}

fn bench_step(c: &mut Criterion) {
    let data = rotor_speeds(20_000, 42);
    for preset in cbefore_core::PRESETS {
        let mut m = monitor(preset);
        for s in &data[..2_000] {
            m.step(s, Some(true)).expect("step");
        }
        let mut i = 2_000;
        c.bench_function(&format!("monitor_step/{preset}"), |b| {
            b.iter(|| {
                let s = &data[i];
                i = if i + 1 == data.len() { 2_000 } else { i + 1 };
                std::hint::black_box(
                    m.step(std::hint::black_box(s), Some(true))
                        .expect("step")
                        .dt_loc_s,
                )
            })
        });
    }
}

/// The CineGo preset with its assumed references (the paper's U[0.9, 1] LOC distribution and
/// the normal nominal ones of `cbefore.profiles.ASSUMED_NOMINAL`) on rotor speeds with a flat
/// stretch in every 1200 samples (300 samples at a constant 9000, the ground idle of the SITL
/// log in docs/performance.md). AC1 of a flat window is NaN, so after each stretch the
/// detector windows hold fewer than D finite values: the table-free W1 path.
fn bench_step_nan_runs(c: &mut Criterion) {
    let mut data = rotor_speeds(24_000, 42);
    for (i, s) in data.iter_mut().enumerate() {
        if i % 1200 >= 900 {
            *s = [9_000.0; 4];
        }
    }
    let assumed = [(0.45, 0.286), (0.42, 0.298), (0.27, 0.359)];
    let refs = assumed
        .iter()
        .map(|&(mu, sigma)| SignalReferences {
            loc: Reference::uniform(0.9, 1.0).expect("uniform"),
            nominal: Reference::normal(mu, sigma).expect("normal"),
        })
        .collect();
    let mut config = MonitorConfig::preset("cinego").expect("preset");
    config.gate.settle_time_s = 0.0;
    let layout = MotorLayout::builtin("betaflight-quadx").expect("layout");
    let mut m = Monitor::new(config, layout, refs).expect("monitor");
    let (mut nan, mut all) = (0usize, 0usize);
    for s in &data {
        let out = m.step(s, Some(true)).expect("step");
        nan += out.ews.iter().filter(|e| e.is_nan()).count();
        all += out.ews.len();
    }
    let fraction = nan as f64 / all as f64;
    assert!((0.15..0.35).contains(&fraction), "NaN fraction {fraction}");
    let mut i = 0;
    c.bench_function("monitor_step_nan_runs/cinego/assumed", |b| {
        b.iter(|| {
            let s = &data[i];
            i = if i + 1 == data.len() { 0 } else { i + 1 };
            std::hint::black_box(
                m.step(std::hint::black_box(s), Some(true))
                    .expect("step")
                    .dt_loc_s,
            )
        })
    });
}

fn bench_partial_w1(c: &mut Criterion) {
    // One table-free W1 of a 750-sample window holding 150 NaN (600 finite values, AC1-like
    // spread): the CDF form the detectors use (`w1_to_sorted`) against the rank-by-rank
    // quantile form (the path before), in the same run.
    let mut rng = Rng(5);
    let mut window: Vec<f64> = (0..600)
        .map(|_| (0.4 + 0.3 * rng.normal()).clamp(-1.0, 1.0))
        .collect();
    window.sort_by(f64::total_cmp);
    for (name, r) in [
        ("normal", Reference::normal(0.45, 0.286).expect("normal")),
        ("uniform", Reference::uniform(0.9, 1.0).expect("uniform")),
    ] {
        c.bench_function(&format!("w1_partial/600/{name}/cdf"), |b| {
            b.iter(|| std::hint::black_box(r.w1_to_sorted(std::hint::black_box(&window))))
        });
        c.bench_function(&format!("w1_partial/600/{name}/quantiles"), |b| {
            b.iter(|| std::hint::black_box(r.w1_by_quantiles(std::hint::black_box(&window))))
        });
    }
}

fn bench_w1(c: &mut Criterion) {
    // One W1 evaluation against a table, the detector's inner loop, for the largest window.
    let mut rng = Rng(3);
    let mut window: Vec<f64> = (0..750).map(|_| 0.4 + 0.3 * rng.normal()).collect();
    window.sort_by(f64::total_cmp);
    let nominal: Vec<f64> = (0..20_000).map(|_| 0.35 + 0.25 * rng.normal()).collect();
    for (name, r) in [
        ("uniform", Reference::uniform(0.9, 1.0).expect("uniform")),
        ("normal", Reference::normal(0.35, 0.25).expect("normal")),
        (
            "empirical1000",
            Reference::empirical(&nominal, Some(1000)).expect("empirical"),
        ),
    ] {
        let table = cbefore_core::W1Table::new(&r, window.len());
        c.bench_function(&format!("w1_table/750/{name}"), |b| {
            b.iter(|| std::hint::black_box(table.w1(&r, std::hint::black_box(&window))))
        });
    }
}

fn bench_setup(c: &mut Criterion) {
    // Construction cost (tables for every detector), paid once per monitor.
    c.bench_function("monitor_new/cinego", |b| {
        b.iter_batched(|| (), |_| monitor("cinego"), BatchSize::SmallInput)
    });
}

fn bench_indicators(c: &mut Criterion) {
    // Per-sample cost of one indicator on one signal: AC1 over the paper's 50 samples against
    // the AR(2) root modulus over its default window (625 samples, lag 5), both trends, on the
    // same roll difference of the synthetic rotor speeds. Blocks of 10 000 steps, so the
    // exact recomputes (every window) are included in the mean.
    let v: Vec<f64> = rotor_speeds(10_000, 11)
        .iter()
        .map(|s| (s[2] + s[3]) - (s[0] + s[1]))
        .collect();
    let mut g = c.benchmark_group("indicator_step");
    g.throughput(Throughput::Elements(v.len() as u64));
    let mut ac1 = Ac1Window::new(50).expect("ac1");
    g.bench_function("ac1/50", |b| {
        b.iter(|| {
            let mut acc = 0.0;
            for &x in &v {
                acc += ac1.step(std::hint::black_box(x));
            }
            acc
        })
    });
    for trend in [Ar2Trend::Constant, Ar2Trend::None] {
        let config = Ar2Config {
            trend,
            min_rms_fraction: 1e-3,
            ..Ar2Config::default()
        };
        let mut ar2 = Ar2Window::new(config).expect("ar2");
        g.bench_function(format!("ar2/625/lag5/{}", trend.name()), |b| {
            b.iter(|| {
                let mut acc = 0.0;
                for &x in &v {
                    acc += ar2.step(std::hint::black_box(x), 16_600.0).indicator();
                }
                acc
            })
        });
    }
    g.finish();
}

criterion_group!(
    benches,
    bench_step,
    bench_step_nan_runs,
    bench_partial_w1,
    bench_w1,
    bench_setup,
    bench_indicators
);
criterion_main!(benches);
