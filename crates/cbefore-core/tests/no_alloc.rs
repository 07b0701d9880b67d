//! Proves that `Monitor::step` and `StreamMonitor::push` allocate nothing after construction,
#![allow(unsafe_code)] // only the counting allocator below; the library itself forbids unsafe code
//! with a counting global allocator (the whole chain: gate, detrend, AC1, sorted windows, W1,
//! cascade, including inputs that restart windows, NaNs, gaps and too-slow input), with AC1 and
//! with AR(2) indicators, and so does `Ar2Window::step`.
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)] // a harness: failing loudly is the point

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};

use cbefore_core::{
    Ar2Config, Ar2Trend, Ar2Window, Axis, Indicator, Monitor, MonitorConfig, MotorLayout,
    Reference, ResamplerConfig, SignalReferences, StreamMonitor,
};

struct Counting;
static ALLOCS: AtomicUsize = AtomicUsize::new(0);

// SAFETY: delegates every call to System unchanged; only counts them.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCS.fetch_add(1, Ordering::Relaxed);
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        ALLOCS.fetch_add(1, Ordering::Relaxed);
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

fn monitor() -> Monitor {
    monitor_with(false)
}

/// The paper's CineGo preset, or the AR(2) modulus on u_p and the AR(2) damping on the
/// collective u_t (amplitude floor on, calibrated forecast horizons) next to AC1 on u_q.
fn monitor_with(ar2: bool) -> Monitor {
    let mut config = MonitorConfig::preset("cinego").unwrap();
    config.gate.idle_speed = 1000.0;
    config.gate.settle_time_s = 0.1;
    if ar2 {
        let c = Ar2Config {
            min_rms_fraction: 1e-4,
            ..Ar2Config::default()
        };
        config.signals[0].indicator = Indicator::Ar2Modulus(c);
        config.signals[2].signal = Axis::Collective;
        config.signals[2].indicator = Indicator::Ar2Damping(Ar2Config {
            trend: Ar2Trend::None,
            ..c
        });
        config.forecast_horizons_s = Some(vec![0.9, 0.4, 0.0]);
    }
    // The AR(2) modulus of this scenario's nominal part is ~0.55-0.75: a nominal reference
    // below it, so that the growing oscillation fires the cascade.
    let shift = if ar2 { 0.3 } else { 0.0 };
    let nominal: Vec<f64> = (0..5000)
        .map(|i| ((i * 7919) % 1000) as f64 / 1000.0 - 0.2 - shift)
        .collect();
    let refs = (0..3)
        .map(|_| SignalReferences {
            loc: Reference::uniform(0.9, 1.0).unwrap(),
            nominal: Reference::empirical(&nominal, Some(500)).unwrap(),
        })
        .collect();
    Monitor::new(
        config,
        MotorLayout::builtin("betaflight-quadx").unwrap(),
        refs,
    )
    .unwrap()
}

fn speeds(i: usize) -> [f64; 4] {
    let x = i as f64;
    let mut s = [0.0; 4];
    for (j, v) in s.iter_mut().enumerate() {
        // Deterministic wiggles with a growing oscillation so the cascade fires.
        let growth = (x / 6000.0).min(1.0);
        *v = 16_000.0
            + 150.0 * ((x * (0.37 + j as f64)).sin() + (x * 1.3).cos())
            + growth * 900.0 * (x * 0.08 + j as f64).sin();
    }
    s
}

// One test function: the counter is global and the harness runs tests in parallel threads.
#[test]
fn no_allocation_after_construction() {
    step_allocates_nothing(false);
    step_allocates_nothing(true);
    stream_push_allocates_nothing();
    ar2_step_allocates_nothing();
}

fn step_allocates_nothing(ar2: bool) {
    let mut m = monitor_with(ar2);
    let before = ALLOCS.load(Ordering::Relaxed);
    let mut warned = 0;
    for i in 0..8000 {
        let mut s = speeds(i);
        // A NaN keeps an AR(2) window (625 samples) undefined for 1.25 s: rarer for AR(2).
        if i % (if ar2 { 3989 } else { 997 }) == 0 {
            s[1] = f64::NAN;
        }
        if (3000..3100).contains(&i) {
            s = [0.0; 4]; // idle: gate drops, windows restart on re-activation
        }
        let out = m.step(&s, Some(true)).unwrap();
        warned += usize::from(out.dt_loc_s.is_some());
    }
    m.restart();
    for i in 0..1000 {
        m.step(&speeds(i), None).unwrap();
    }
    let after = ALLOCS.load(Ordering::Relaxed);
    assert_eq!(after - before, 0, "step allocated {} times", after - before);
    assert!(
        warned > 0,
        "the scenario should exercise the cascade (ar2 {ar2})"
    );
}

fn stream_push_allocates_nothing() {
    let mut s = StreamMonitor::new(monitor(), ResamplerConfig::new(500.0)).unwrap();
    let before = ALLOCS.load(Ordering::Relaxed);
    let mut n_out = 0usize;
    let (mut n_events, mut n_degraded) = (0usize, 0usize);
    let mut t = 0.0;
    for i in 0..12_000 {
        t += if i == 5000 {
            0.5
        } else if (8000..8500).contains(&i) {
            0.05
        } else {
            1.0 / 1017.0
        };
        let mut row = speeds(i);
        if i % 613 == 0 {
            row[2] = f64::NAN; // dropped by cleaning, bridged like a lost sample
        }
        if (9000..9200).contains(&i) {
            row[0] = -1.0; // an invalid-input spell (rows arrive, none usable)
        }
        s.push(t, &row, Some(true), |_, _| n_out += 1).unwrap();
        n_events += s.events().len();
        if i % 100 == 0 {
            s.tick(t + 0.001);
        }
        n_degraded += usize::from(s.status().state == cbefore_core::MonitorState::Degraded);
    }
    let verdict = s.verdict();
    let after = ALLOCS.load(Ordering::Relaxed);
    assert_eq!(after - before, 0, "push allocated {} times", after - before);
    // ~11.3 s at 1017 Hz, less the 20 Hz stretch's resume hold and the invalid spell
    assert!(n_out > 4500, "{n_out} outputs");
    assert!(
        n_events >= 3 && n_degraded > 100,
        "{n_events} events, {n_degraded} degraded"
    );
    assert_eq!(verdict, cbefore_core::LogVerdict::Usable);
    assert!(s.stats().negative_rows >= 199 && s.stats().non_finite_rows > 10);
}

fn ar2_step_allocates_nothing() {
    // Both trends, the amplitude floor on; NaN, out-of-range and stuck stretches, a restart,
    // and enough samples for many exact recomputes.
    let mut windows: Vec<Ar2Window> = [Ar2Trend::Constant, Ar2Trend::None]
        .into_iter()
        .map(|trend| {
            Ar2Window::new(Ar2Config {
                trend,
                min_rms_fraction: 1e-3,
                ..Ar2Config::default()
            })
            .unwrap()
        })
        .collect();
    let before = ALLOCS.load(Ordering::Relaxed);
    let mut oscillatory = 0usize;
    for w in windows.iter_mut() {
        for i in 0..10_000 {
            let s = speeds(i);
            let mut v = s[0] - s[1];
            if i % 1999 == 0 {
                v = f64::NAN;
            } else if i % 2999 == 0 {
                v = 1e200;
            } else if (6000..6700).contains(&i) {
                v = 3.0;
            }
            if i == 8000 {
                w.restart();
            }
            let out = w.step(v, 16_000.0);
            oscillatory += usize::from(out.indicator() > 0.0);
        }
    }
    let after = ALLOCS.load(Ordering::Relaxed);
    assert_eq!(
        after - before,
        0,
        "Ar2Window::step allocated {} times",
        after - before
    );
    assert!(oscillatory > 1000, "{oscillatory}");
}
