//! Runs the CineGo monitor over seeded synthetic rotor speeds; used with
//! `valgrind --tool=callgrind` to count instructions per step (repeatable on a loaded machine).
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)] // a harness: failing loudly is the point

use cbefore_core::{Monitor, MonitorConfig, MotorLayout, Reference, SignalReferences};

fn main() {
    let n: usize = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(20_000);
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
    let refs = (0..3)
        .map(|_| SignalReferences {
            loc: Reference::uniform(0.9, 1.0).expect("uniform"),
            nominal: Reference::empirical(&nominal, Some(1000)).expect("empirical"),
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
    for _ in 0..n {
        let mut s = [0.0; 4];
        for j in 0..4 {
            ar[j] = 0.7 * ar[j] + 100.0 * (uni() - 0.5);
            s[j] = 16_600.0 + ar[j] + 300.0 * (uni() - 0.5);
        }
        if m.step(&s, Some(true)).expect("step").dt_loc_s.is_some() {
            warnings += 1;
        }
    }
    println!("{n} steps, {warnings} warnings");
}
