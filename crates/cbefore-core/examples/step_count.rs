//! Runs the CineGo monitor over seeded synthetic rotor speeds; used with
//! `valgrind --tool=callgrind` to count instructions per step (repeatable on a loaded machine).
//!
//! `step_count N` uses an empirical nominal reference of 1000 atoms, every window full of
//! finite values. `step_count N nan-runs` uses the preset's assumed references (the paper's
//! U[0.9, 1] LOC distribution, the normal nominal ones of `cbefore.profiles.ASSUMED_NOMINAL`)
//! and holds the rotor speeds flat for 300 of every 1200 samples (the ground idle of the SITL
//! log in docs/performance.md): AC1 of a flat window is NaN, so the detector windows after
//! each stretch hold fewer than D finite values, the table-free W1 path.
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)] // a harness: failing loudly is the point

use cbefore_core::{Monitor, MonitorConfig, MotorLayout, Reference, SignalReferences};

fn main() {
    let n: usize = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(20_000);
    let nan_runs = std::env::args().nth(2).as_deref() == Some("nan-runs");
    let mut config = MonitorConfig::preset("cinego").expect("preset");
    config.gate.settle_time_s = 0.0;
    let mut state = 0x9E37_79B9_7F4A_7C15u64;
    let mut uni = move || {
        state ^= state >> 12;
        state ^= state << 25;
        state ^= state >> 27;
        (state.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 11) as f64 / (1u64 << 53) as f64
    };
    let nominal: Vec<f64> = (0..20_000).map(|_| uni() * 1.2 - 0.3).collect();
    let assumed = [(0.45, 0.286), (0.42, 0.298), (0.27, 0.359)];
    let refs = assumed
        .iter()
        .map(|&(mu, sigma)| SignalReferences {
            loc: Reference::uniform(0.9, 1.0).expect("uniform"),
            nominal: if nan_runs {
                Reference::normal(mu, sigma).expect("normal")
            } else {
                Reference::empirical(&nominal, Some(1000)).expect("empirical")
            },
        })
        .collect();
    let mut m = Monitor::new(
        config,
        MotorLayout::builtin("betaflight-quadx").expect("layout"),
        refs,
    )
    .expect("monitor");
    let mut ar = [0.0f64; 4];
    let mut warnings = 0u64;
    let (mut nan_ews, mut all_ews) = (0usize, 0usize);
    for i in 0..n {
        let mut s = [0.0; 4];
        for j in 0..4 {
            ar[j] = 0.7 * ar[j] + 100.0 * (uni() - 0.5);
            s[j] = 16_600.0 + ar[j] + 300.0 * (uni() - 0.5);
        }
        if nan_runs && i % 1200 >= 900 {
            s = [9_000.0; 4];
        }
        let out = m.step(&s, Some(true)).expect("step");
        warnings += u64::from(out.dt_loc_s.is_some());
        nan_ews += out.ews.iter().filter(|e| e.is_nan()).count();
        all_ews += out.ews.len();
    }
    let nan_share = nan_ews as f64 / all_ews.max(1) as f64;
    println!("{n} steps, {warnings} warnings, {nan_share:.3} of indicator values NaN");
}
