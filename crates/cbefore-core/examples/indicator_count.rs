//! Steps one indicator over seeded synthetic rotor-speed differences; used with
//! `valgrind --tool=callgrind` to count instructions per sample (repeatable on a loaded
//! machine): `indicator_count ac1|ar2-constant|ar2-none [samples]`. Run it with 0 samples too
//! and subtract, to remove the set-up.
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)] // a harness: failing loudly is the point

use cbefore_core::{Ac1Window, Ar2Config, Ar2Trend, Ar2Window};

fn main() {
    let which = std::env::args()
        .nth(1)
        .unwrap_or_else(|| "ar2-constant".into());
    let n: usize = std::env::args()
        .nth(2)
        .and_then(|s| s.parse().ok())
        .unwrap_or(100_000);
    let mut state = 0x9E37_79B9_7F4A_7C15u64;
    let mut uni = move || {
        state ^= state >> 12;
        state ^= state << 25;
        state ^= state >> 27;
        (state.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 11) as f64 / (1u64 << 53) as f64
    };
    // A lightly damped 8 Hz mode at 500 Hz plus noise, like a detrended roll difference.
    let (mut x1, mut x2) = (0.0, 0.0);
    let v: Vec<f64> = (0..n)
        .map(|_| {
            let x = 1.9 * x1 - 0.95 * x2 + 40.0 * (uni() - 0.5);
            x2 = x1;
            x1 = x;
            x
        })
        .collect();
    let mut acc = 0.0;
    match which.as_str() {
        "ac1" => {
            let mut w = Ac1Window::new(50).unwrap();
            for &x in &v {
                acc += w.step(x);
            }
        }
        _ => {
            let trend = if which == "ar2-none" {
                Ar2Trend::None
            } else {
                Ar2Trend::Constant
            };
            let config = Ar2Config {
                trend,
                min_rms_fraction: 1e-3,
                ..Ar2Config::default()
            };
            let mut w = Ar2Window::new(config).unwrap();
            for &x in &v {
                acc += w.step(x, 16_600.0).indicator();
            }
        }
    }
    println!("{which} {n} {acc}");
}
