//! Monitor-level properties: bounded outputs on arbitrary input (NaN, inf, subnormal, huge,
//! negative), determinism, snapshot fork (both copies continue identically), restored state
//! rejected when corrupt, legal state transitions.
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)] // a harness: failing loudly is the point

use cbefore_core::{
    Monitor, MonitorConfig, MonitorState, MotorLayout, Profile, Reason, Reference, SignalReferences,
};
use proptest::prelude::*;

fn small_monitor() -> Monitor {
    let mut config = MonitorConfig::preset("cinego").unwrap();
    config.signals.iter_mut().for_each(|s| {
        s.detrend_window = 3;
        s.ac1_window = 5;
    });
    config.detector_windows = vec![4, 8, 12];
    config.gate.settle_time_s = 0.0;
    config.threshold = 0.5;
    let refs = (0..3)
        .map(|_| SignalReferences {
            loc: Reference::uniform(0.9, 1.0).unwrap(),
            nominal: Reference::empirical(&[-0.2, 0.1, 0.3, 0.5], None).unwrap(),
        })
        .collect();
    Monitor::new(config, MotorLayout::builtin("px4-quadx").unwrap(), refs).unwrap()
}

fn any_speed() -> impl Strategy<Value = f64> {
    prop_oneof![
        6 => 1000.0f64..30_000.0,
        1 => Just(f64::NAN),
        1 => Just(f64::INFINITY),
        1 => Just(f64::NEG_INFINITY),
        1 => Just(f64::MIN_POSITIVE / 4.0),
        1 => Just(1e300),
        1 => -30_000.0f64..0.0,
        1 => Just(0.0),
    ]
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]
    #[test]
    fn outputs_bounded_and_deterministic(rows in proptest::collection::vec(proptest::array::uniform4(any_speed()), 1..200)) {
        let mut a = small_monitor();
        let mut b = small_monitor();
        for r in &rows {
            let oa = a.step(r, Some(true)).unwrap().clone();
            let ob = b.step(r, Some(true)).unwrap().clone();
            // Bit-identical (NaN == NaN through to_bits).
            prop_assert_eq!(format!("{oa:?}"), format!("{ob:?}"));
            for &e in &oa.ews {
                prop_assert!(e.is_nan() || (-1.0..=1.0).contains(&e));
            }
            for &p in oa.posterior.iter().chain(&oa.window_probability) {
                prop_assert!(p.is_nan() || (0.0..=1.0).contains(&p));
            }
            if let Some(dt) = oa.dt_loc_s {
                prop_assert!(dt.is_finite() && dt >= 0.0);
                prop_assert!(dt <= (12 - 4) as f64 / 500.0 + 1e-12);
            }
            prop_assert_eq!(oa.loc_now, oa.state == MonitorState::Loc);
            // a reason exactly when the state needs one
            let warns_or_nominal = matches!(
                oa.state,
                MonitorState::Nominal | MonitorState::Forecast | MonitorState::Loc
            );
            prop_assert_eq!(oa.reason == Reason::None, warns_or_nominal);
            for (pr, po) in oa.prior.iter().zip(&oa.posterior) {
                prop_assert_eq!(pr.is_nan(), po.is_nan());
            }
        }
    }

    #[test]
    fn snapshot_fork_continues_identically(rows in proptest::collection::vec(proptest::array::uniform4(1000.0f64..30_000.0), 2..150), cut in 0usize..150) {
        let cut = cut.min(rows.len() - 1);
        let mut a = small_monitor();
        for r in &rows[..cut] {
            a.step(r, None).unwrap();
        }
        let bytes = a.to_state_bytes().unwrap();
        let mut b = small_monitor();
        b.restore_state(&bytes).unwrap();
        for r in &rows[cut..] {
            let oa = a.step(r, None).unwrap().clone();
            let ob = b.step(r, None).unwrap().clone();
            prop_assert_eq!(format!("{oa:?}"), format!("{ob:?}"));
        }
    }

    #[test]
    fn corrupt_state_is_an_error_not_a_panic(flip in 0usize..4096, byte in any::<u8>(), truncate in 0usize..4096) {
        let mut a = small_monitor();
        for i in 0..40 {
            a.step(&[10_000.0 + i as f64, 11_000.0, 9_000.0 + (i % 7) as f64, 10_500.0], None).unwrap();
        }
        let mut bytes = a.to_state_bytes().unwrap();
        let k = flip % bytes.len();
        bytes[k] = byte;
        bytes.truncate(truncate.max(1).min(bytes.len()));
        let mut b = small_monitor();
        if b.restore_state(&bytes).is_ok() {
            // Whatever was accepted is internally consistent: stepping must not panic.
            for i in 0..40 {
                let _ = b.step(&[10_000.0, 11_000.0 + i as f64, 9_000.0, 10_500.0], None).unwrap();
            }
        }
    }
}

#[test]
fn profile_json_round_trip_is_bit_exact() {
    let m = small_monitor();
    let refs = m.references().to_vec();
    let p = Profile::new("t", m.config().clone(), m.layout().clone(), refs).unwrap();
    let text = p.to_json().unwrap();
    let q = Profile::from_json(&text).unwrap();
    assert_eq!(p, q);
    assert_eq!(text, q.to_json().unwrap());
    // A reference made of awkward floats survives exactly.
    let xs = [0.1 + 0.2, 1.0 / 3.0, -0.0, 5e-324, 0.999_999_999_999_999_9];
    let r = Reference::empirical(&xs, None).unwrap();
    let mut p2 = p.clone();
    p2.references[0].nominal = r.clone();
    let back = Profile::from_json(&p2.to_json().unwrap()).unwrap();
    assert_eq!(back.references[0].nominal, r);
    for bad in [
        "",
        "{}",
        "[]",
        "{\"format\": \"cbefore-profile\"}",
        "{\"format\": \"cbefore-profile\", \"version\": 2}",
        "{\"format\": \"other\", \"version\": 1}",
    ] {
        assert!(Profile::from_json(bad).is_err(), "{bad}");
    }
    let unknown = text.replacen("\"name\"", "\"surprise\": 1, \"name\"", 1);
    assert!(Profile::from_json(&unknown).is_err());
}
