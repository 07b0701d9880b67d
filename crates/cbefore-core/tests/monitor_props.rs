//! Monitor-level properties: bounded outputs on arbitrary input (NaN, inf, subnormal, huge,
//! negative), determinism, snapshot fork (both copies continue identically), restored state
//! rejected when corrupt, legal state transitions.
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)] // a harness: failing loudly is the point

use cbefore_core::{
    Ar2Config, Ar2Trend, Ar2Window, Axis, Indicator, Monitor, MonitorConfig, MonitorState,
    MotorLayout, MovingAverageDetrend, Profile, Reason, Reference, SignalReferences,
};
use proptest::prelude::*;

fn small_monitor() -> Monitor {
    small_monitor_with(false)
}

/// AC1 on every signal (the paper's), or a mix: the AR(2) modulus (intercept, amplitude floor)
/// on u_p, the AR(2) damping (no intercept) on u_t and AC1 on u_q, with calibrated forecast
/// horizons.
fn small_monitor_with(ar2: bool) -> Monitor {
    let mut config = MonitorConfig::preset("cinego").unwrap();
    config.signals.iter_mut().for_each(|s| {
        s.detrend_window = 3;
        s.indicator = Indicator::Ac1 { window: 5 };
    });
    if ar2 {
        config.signals[0].indicator = Indicator::Ar2Modulus(Ar2Config {
            window: 9,
            lag: 2,
            trend: Ar2Trend::Constant,
            min_rms_fraction: 1e-4,
        });
        config.signals[2].signal = Axis::Collective;
        config.signals[2].indicator = Indicator::Ar2Damping(Ar2Config {
            window: 7,
            lag: 1,
            trend: Ar2Trend::None,
            min_rms_fraction: 0.0,
        });
        config.forecast_horizons_s = Some(vec![0.01, 0.002, 0.0]);
    }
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
    fn outputs_bounded_and_deterministic(rows in proptest::collection::vec(proptest::array::uniform4(any_speed()), 1..200), ar2 in any::<bool>()) {
        let mut a = small_monitor_with(ar2);
        let mut b = small_monitor_with(ar2);
        let max_dt = if ar2 { 0.01 } else { (12 - 4) as f64 / 500.0 };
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
                prop_assert!(dt <= max_dt + 1e-12);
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
    fn snapshot_fork_continues_identically(rows in proptest::collection::vec(proptest::array::uniform4(1000.0f64..30_000.0), 2..150), cut in 0usize..150, ar2 in any::<bool>()) {
        let cut = cut.min(rows.len() - 1);
        let mut a = small_monitor_with(ar2);
        for r in &rows[..cut] {
            a.step(r, None).unwrap();
        }
        let bytes = a.to_state_bytes().unwrap();
        // A state of the other indicator mix is refused.
        prop_assert!(small_monitor_with(!ar2).restore_state(&bytes).is_err());
        let mut b = small_monitor_with(ar2);
        b.restore_state(&bytes).unwrap();
        for r in &rows[cut..] {
            let oa = a.step(r, None).unwrap().clone();
            let ob = b.step(r, None).unwrap().clone();
            prop_assert_eq!(format!("{oa:?}"), format!("{ob:?}"));
        }
    }

    #[test]
    fn corrupt_state_is_an_error_not_a_panic(flip in 0usize..4096, byte in any::<u8>(), truncate in 0usize..4096, ar2 in any::<bool>()) {
        let mut a = small_monitor_with(ar2);
        for i in 0..40 {
            a.step(&[10_000.0 + i as f64, 11_000.0, 9_000.0 + (i % 7) as f64, 10_500.0], None).unwrap();
        }
        let mut bytes = a.to_state_bytes().unwrap();
        let k = flip % bytes.len();
        bytes[k] = byte;
        bytes.truncate(truncate.max(1).min(bytes.len()));
        let mut b = small_monitor_with(ar2);
        if b.restore_state(&bytes).is_ok() {
            // Whatever was accepted is internally consistent: stepping must not panic.
            for i in 0..40 {
                let _ = b.step(&[10_000.0, 11_000.0 + i as f64, 9_000.0, 10_500.0], None).unwrap();
            }
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]
    /// Each signal's `E_k` in the monitor is bit for bit the standalone chain (layout ->
    /// moving-average detrend -> the indicator's own window), so the monitor adds nothing to
    /// the indicator; activation restarts both.
    #[test]
    fn monitor_ews_is_the_standalone_indicator_chain(rows in proptest::collection::vec(proptest::array::uniform4(any_speed()), 1..300)) {
        let mut m = small_monitor_with(true);
        let config = m.config().clone();
        let layout = m.layout().clone();
        let mut detrend: Vec<MovingAverageDetrend> = config.signals.iter().map(|s| MovingAverageDetrend::new(s.detrend_window).unwrap()).collect();
        #[allow(clippy::large_enum_variant)]
        enum Chain { Ac1(cbefore_core::Ac1Window), Ar2(Ar2Window), Ar2Damping(Ar2Window) }
        let fresh = |ind: &Indicator| match ind {
            Indicator::Ac1 { window } => Chain::Ac1(cbefore_core::Ac1Window::new(*window).unwrap()),
            Indicator::Ar2Modulus(c) => Chain::Ar2(Ar2Window::new(*c).unwrap()),
            Indicator::Ar2Damping(c) => Chain::Ar2Damping(Ar2Window::new(*c).unwrap()),
        };
        let mut chains: Vec<Chain> = config.signals.iter().map(|s| fresh(&s.indicator)).collect();
        let mut was_active = false;
        for r in &rows {
            let out = m.step(r, Some(true)).unwrap().clone();
            let active = out.state != MonitorState::Inactive;
            if !active {
                was_active = false;
                continue;
            }
            if !was_active {
                for (k, s) in config.signals.iter().enumerate() {
                    detrend[k] = MovingAverageDetrend::new(s.detrend_window).unwrap();
                    chains[k] = fresh(&s.indicator);
                }
                was_active = true;
            }
            let sig = layout.signals(r).unwrap();
            let finite = r.iter().all(|v| v.is_finite());
            let level = if finite { r.iter().map(|v| v.abs()).sum::<f64>() / 4.0 } else { f64::NAN };
            for (k, s) in config.signals.iter().enumerate() {
                let v = detrend[k].step(s.signal.pick(&sig));
                let e = match &mut chains[k] {
                    Chain::Ac1(a) => a.step(v),
                    Chain::Ar2(a) => a.step(v, level).indicator(),
                    Chain::Ar2Damping(a) => a.step(v, level).damping_indicator(),
                };
                prop_assert_eq!(out.detrended[k].to_bits(), v.to_bits(), "detrended k={}", k);
                prop_assert_eq!(out.ews[k].to_bits(), e.to_bits(), "E k={}", k);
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
        "{\"format\": \"cbefore-profile\", \"version\": 3}",
        "{\"format\": \"other\", \"version\": 1}",
    ] {
        assert!(Profile::from_json(bad).is_err(), "{bad}");
    }
    let unknown = text.replacen("\"name\"", "\"surprise\": 1, \"name\"", 1);
    assert!(Profile::from_json(&unknown).is_err());
}

/// Version 2 carries each signal's indicator and the forecast horizons; a version-1 document
/// (`ac1_window` per signal) reads as AC1 everywhere, is written back as version 2, and
/// unknown fields are rejected in both.
#[test]
fn profile_versions_1_and_2() {
    let m = small_monitor_with(true);
    let p = Profile::new(
        "mix",
        m.config().clone(),
        m.layout().clone(),
        m.references().to_vec(),
    )
    .unwrap();
    let text = p.to_json().unwrap();
    assert!(text.contains("\"version\": 2"));
    assert!(text.contains("\"kind\": \"ar2_modulus\"") && text.contains("forecast_horizons_s"));
    assert!(text.contains("\"kind\": \"ar2_damping\""));
    assert!(text.contains("u_t/ma3/ad7l1n"), "{text}");
    let back = Profile::from_json(&text).unwrap();
    assert_eq!(back, p);
    for (old, new) in [
        ("\"lag\": 2", "\"lag\": 2, \"extra\": 0"),
        (
            "\"detrend_window\": 3",
            "\"detrend_window\": 3, \"ac1_window\": 5",
        ),
        (
            "\"forecast_horizons_s\"",
            "\"surprise\": 1, \"forecast_horizons_s\"",
        ),
    ] {
        let bad = text.replacen(old, new, 1);
        assert_ne!(bad, text);
        assert!(Profile::from_json(&bad).is_err(), "{new}");
    }

    // A version-1 document as this project wrote it before indicators existed.
    let ac1 = small_monitor();
    let v2 = Profile::new(
        "old",
        ac1.config().clone(),
        ac1.layout().clone(),
        ac1.references().to_vec(),
    )
    .unwrap();
    let v1 = v2
        .to_json()
        .unwrap()
        .replace("\"version\": 2", "\"version\": 1")
        .replace(
            "\"indicator\": {\n          \"kind\": \"ac1\",\n          \"window\": 5\n        }",
            "\"ac1_window\": 5",
        );
    assert!(
        v1.contains("\"ac1_window\": 5") && !v1.contains("indicator"),
        "{v1}"
    );
    let read = Profile::from_json(&v1).unwrap();
    assert_eq!(read, v2);
    assert_eq!(read.version, 2);
    assert!(read
        .config
        .signals
        .iter()
        .all(|s| s.indicator == Indicator::Ac1 { window: 5 }));
    assert_eq!(read.config.signals[0].label(), "u_p/ma3/ac5");
    for (old, new) in [
        ("\"ac1_window\": 5", "\"ac1_window\": 5, \"extra\": 1"),
        (
            "\"ac1_window\": 5",
            "\"indicator\": {\"kind\": \"ac1\", \"window\": 5}",
        ),
        ("\"ac1_window\": 5", "\"window\": 5"),
        (
            "\"threshold\"",
            "\"forecast_horizons_s\": [0.01, 0.0, 0.0], \"threshold\"",
        ),
        ("\"name\"", "\"surprise\": 1, \"name\""),
    ] {
        let bad = v1.replacen(old, new, 1);
        assert_ne!(bad, v1);
        assert!(Profile::from_json(&bad).is_err(), "{new}");
    }
}
