//! The rules that live in the core once: input cleaning, input health and its events, the
//! offline verdict, and the reason attached to every state (docs/algorithm.md sections 7-8).
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)] // a harness: failing loudly is the point

use proptest::prelude::Rng;
use proptest::test_runner::{RngAlgorithm, TestRng};

use cbefore_core::{
    InputEvent, InputHealth, LogVerdict, Monitor, MonitorConfig, MonitorState, MotorLayout,
    PushOutcome, Reason, Reference, ResamplerConfig, SignalReferences, StepOutput, StreamMonitor,
};

fn config(rate: f64) -> MonitorConfig {
    let mut c = MonitorConfig::preset("cinego").unwrap();
    c.signals.iter_mut().for_each(|s| {
        s.detrend_window = 5;
        s.indicator = cbefore_core::Indicator::Ac1 { window: 10 };
    });
    c.detector_windows = vec![20, 40, 60];
    c.gate.settle_time_s = 0.0;
    c.sample_rate_hz = rate;
    c
}

fn monitor_with(c: MonitorConfig) -> Monitor {
    let refs = (0..c.signals.len())
        .map(|_| SignalReferences {
            loc: Reference::uniform(0.9, 1.0).unwrap(),
            nominal: Reference::normal(0.3, 0.2).unwrap(),
        })
        .collect();
    Monitor::new(c, MotorLayout::builtin("betaflight-quadx").unwrap(), refs).unwrap()
}

fn stream(rate: f64) -> StreamMonitor {
    StreamMonitor::new(monitor_with(config(rate)), ResamplerConfig::new(rate)).unwrap()
}

/// Uniform [0, 1) from proptest's seeded generator (a fixed sequence per seed).
fn rng(seed: u8) -> impl FnMut() -> f64 {
    let mut r = TestRng::from_seed(RngAlgorithm::ChaCha, &[seed; 32]);
    move || (r.next_u64() >> 11) as f64 / (1u64 << 53) as f64
}

/// Noisy hover speeds: every motor independent, so no difference signal is flat.
fn hover(u: &mut impl FnMut() -> f64) -> [f64; 4] {
    [0; 4].map(|_| 12_000.0 + 300.0 * (u() - 0.5))
}

/// Outputs with their grid times.
type Outputs = Vec<(f64, StepOutput)>;

/// Pushes `rows` and returns every output (grid time, output) and every event (row, event).
fn run(s: &mut StreamMonitor, rows: &[(f64, [f64; 4])]) -> (Outputs, Vec<(usize, InputEvent)>) {
    let mut out = Vec::new();
    let mut events = Vec::new();
    for (i, (t, v)) in rows.iter().enumerate() {
        s.push(*t, v, Some(true), |tg, o| out.push((tg, o.clone())))
            .unwrap();
        events.extend(s.events().iter().map(|&e| (i, e)));
    }
    (out, events)
}

fn bits(o: &[(f64, StepOutput)]) -> Vec<String> {
    o.iter().map(|(t, s)| format!("{t:?} {s:?}")).collect()
}

#[test]
fn unusable_rows_are_dropped_like_lost_samples_and_counted() {
    let mut u = rng(5);
    let clean: Vec<(f64, [f64; 4])> = (0..3000)
        .map(|i| (i as f64 / 500.0, hover(&mut u)))
        .collect();
    let mut dirty = clean.clone();
    let mut kept = Vec::new();
    for (i, row) in dirty.iter_mut().enumerate() {
        match i % 50 {
            7 => row.1[1] = f64::NAN,
            19 => row.1[3] = f64::NEG_INFINITY,
            31 => row.1[0] = -20.0,
            _ => kept.push(*row),
        }
    }
    let mut a = stream(500.0);
    let (out_dirty, _) = run(&mut a, &dirty);
    let mut b = stream(500.0);
    let (out_kept, _) = run(&mut b, &kept);
    // Bit for bit what the stream gives when those rows never arrived.
    assert_eq!(bits(&out_dirty), bits(&out_kept));
    let s = a.stats();
    assert_eq!((s.non_finite_rows, s.negative_rows), (120, 60));
    assert_eq!(s.resampler.accepted, 3000 - 180);
    assert!(out_dirty
        .iter()
        .all(|(_, o)| o.state != MonitorState::Degraded));
    assert_eq!(a.verdict(), LogVerdict::Usable);
}

#[test]
fn a_gap_inside_a_too_slow_spell_announces_too_slow_once() {
    // 200 Hz into a 500 Hz profile, a 0.2 s hole at 3 s: one too_slow, never a second one.
    let mut u = rng(9);
    let rows: Vec<(f64, [f64; 4])> = (0..1200u32)
        .map(|k| (f64::from(k) / 200.0, hover(&mut u)))
        .filter(|(t, _)| !(3.0..3.2).contains(t))
        .collect();
    let mut s = stream(500.0);
    let (_, events) = run(&mut s, &rows);
    let kinds: Vec<InputEvent> = events.iter().map(|&(_, e)| e).collect();
    assert_eq!(kinds, [InputEvent::TooSlow], "{events:?}");
    assert_eq!(s.health(), InputHealth::TooSlow);
    assert_eq!(s.stats().resampler.gaps, 1);
    let st = s.status();
    assert_eq!(
        (st.state, st.reason),
        (MonitorState::Degraded, Reason::TooSlow)
    );
}

#[test]
fn telemetry_slower_than_the_gap_limit_is_too_slow_not_a_gap_per_sample() {
    // 4 Hz: every interval (0.25 s) is longer than max_gap_s (0.05 s).
    let mut u = rng(2);
    let rows: Vec<(f64, [f64; 4])> = (0..40).map(|k| (k as f64 * 0.25, hover(&mut u))).collect();
    let mut s = stream(500.0);
    let (out, events) = run(&mut s, &rows);
    // the first sample and the first gap's sample are fed; from the second gap on: too slow
    assert_eq!(out.len(), 2);
    assert_eq!(
        events,
        [(1, InputEvent::Gap), (2, InputEvent::TooSlow)],
        "{events:?}"
    );
    assert_eq!(s.stats().resampler.gaps, 39);
    match s.verdict() {
        LogVerdict::TooSlow {
            rate_hz,
            required_hz,
        } => {
            assert!((rate_hz - 4.0).abs() < 1e-9, "{rate_hz}");
            assert!((required_hz - 450.0).abs() < 1e-9);
        }
        v => panic!("{v:?}"),
    }
}

#[test]
fn verdict_on_slow_clean_and_unusable_logs() {
    let mut u = rng(4);
    let at = |hz: f64, n: u32, u: &mut dyn FnMut() -> f64| -> Vec<(f64, [f64; 4])> {
        (0..n)
            .map(|k| (f64::from(k) / hz, [0; 4].map(|_| 12_000.0 + 300.0 * u())))
            .collect()
    };
    let mut s = stream(500.0);
    run(&mut s, &at(50.0, 200, &mut u));
    assert!(
        matches!(s.verdict(), LogVerdict::TooSlow { rate_hz, .. } if (rate_hz - 50.0).abs() < 1e-6),
        "{:?}",
        s.verdict()
    );
    let mut s = stream(500.0);
    run(&mut s, &at(500.0, 2000, &mut u));
    assert_eq!(s.verdict(), LogVerdict::Usable);
    let mut s = stream(500.0);
    let nan: Vec<(f64, [f64; 4])> = (0..100)
        .map(|k| (f64::from(k) / 500.0, [f64::NAN; 4]))
        .collect();
    run(&mut s, &nan);
    assert_eq!(s.verdict(), LogVerdict::NoValidRows);
    assert_eq!(stream(500.0).verdict(), LogVerdict::NoValidRows);
    // A rate drop over a third of the log is reported, not refused.
    let mut s = stream(500.0);
    let mut rows = at(500.0, 1500, &mut u);
    rows.extend(
        at(200.0, 400, &mut u)
            .into_iter()
            .map(|(t, v)| (t + 3.0, v)),
    );
    rows.extend(
        at(500.0, 1500, &mut u)
            .into_iter()
            .map(|(t, v)| (t + 5.0, v)),
    );
    run(&mut s, &rows);
    assert!(s.stats().resampler.too_slow > 0);
    assert_eq!(s.verdict(), LogVerdict::Usable);
}

#[test]
fn rows_that_arrive_but_are_unusable_are_invalid_input_not_a_gap() {
    let mut u = rng(6);
    // 1 s good, 1 s with motor 2 reporting NaN on every row, 2 s good again.
    let rows: Vec<(f64, [f64; 4])> = (0..2000)
        .map(|k| {
            let t = f64::from(k) / 500.0;
            let mut v = hover(&mut u);
            if (1.0..2.0).contains(&t) {
                v[2] = f64::NAN;
            }
            (t, v)
        })
        .collect();
    let mut s = stream(500.0);
    let mut health = Vec::new();
    let mut events = Vec::new();
    for (i, (t, v)) in rows.iter().enumerate() {
        let o = s.push(*t, v, Some(true), |_, _| {}).unwrap();
        assert_eq!(o == PushOutcome::Invalid, v[2].is_nan());
        events.extend(s.events().iter().map(|&e| (i, e)));
        // the daemon ticks between rows; rows keep arriving, so no gap is announced
        assert!(!s.tick(t + 0.001));
        health.push(s.health());
    }
    let kinds: Vec<InputEvent> = events.iter().map(|&(_, e)| e).collect();
    assert_eq!(
        kinds,
        [
            InputEvent::InvalidInput,
            InputEvent::InputOk,
            InputEvent::Gap
        ],
        "{events:?}"
    );
    // invalid once max_gap_s (25 rows at 500 Hz) passed without of the last usable row, ok right after
    assert!((524..=526).contains(&events[0].0), "{events:?}");
    assert_eq!(events[1].0, 1000);
    assert!(health[..500].iter().all(|&h| h == InputHealth::Ok));
    assert_eq!(health[1000], InputHealth::Gap);
    assert_eq!(health[1001], InputHealth::Ok);
    assert_eq!(s.stats().non_finite_rows, 500);
}

#[test]
fn a_fraction_of_unusable_rows_is_invalid_input_a_slow_stream_is_too_slow() {
    // 500 Hz rows, 30 % of them with a negative speed: the usable ones are too slow, but the
    // rows themselves are not.
    let mut u = rng(8);
    let rows: Vec<(f64, [f64; 4])> = (0..3000)
        .map(|k| {
            let mut v = hover(&mut u);
            if u() < 0.3 {
                v[0] = -1.0;
            }
            (f64::from(k) / 500.0, v)
        })
        .collect();
    let mut s = stream(500.0);
    let (_, events) = run(&mut s, &rows);
    assert_eq!(s.health(), InputHealth::InvalidInput);
    assert_eq!(events.first().map(|e| e.1), Some(InputEvent::InvalidInput));
    assert!(
        !events.iter().any(|e| e.1 == InputEvent::TooSlow),
        "{events:?}"
    );
    let st = s.status();
    assert_eq!(
        (st.state, st.reason),
        (MonitorState::Degraded, Reason::InvalidInput)
    );
}

#[test]
fn a_tick_announces_one_gap_per_silence() {
    let mut u = rng(3);
    let mut s = stream(500.0);
    assert_eq!(s.status().reason, Reason::NoData);
    for k in 0..100 {
        s.push(f64::from(k) / 500.0, &hover(&mut u), Some(true), |_, _| {})
            .unwrap();
    }
    assert!(!s.tick(0.2));
    assert!(s.tick(0.3));
    assert_eq!(s.events(), [InputEvent::Gap]);
    assert!(!s.tick(0.4), "the same silence is announced once");
    let st = s.status();
    assert_eq!((st.state, st.reason), (MonitorState::Degraded, Reason::Gap));
    // data resumes: the resampler's gap is the same one, not announced again
    s.push(0.5, &hover(&mut u), Some(true), |_, _| {}).unwrap();
    assert!(s.events().is_empty(), "{:?}", s.events());
    s.push(0.502, &hover(&mut u), Some(true), |_, _| {})
        .unwrap();
    assert_eq!(s.health(), InputHealth::Ok);
}

/// Steps a bare monitor and returns (state, reason) per sample.
fn states(m: &mut Monitor, rows: &[[f64; 4]], armed: Option<bool>) -> Vec<(MonitorState, Reason)> {
    rows.iter()
        .map(|r| {
            let o = m.step(r, armed).unwrap();
            (o.state, o.reason)
        })
        .collect()
}

#[test]
fn inactive_states_say_why() {
    let mut c = config(500.0);
    c.gate.idle_speed = 1000.0;
    c.gate.settle_time_s = 0.01; // 5 samples
    let mut m = monitor_with(c);
    assert_eq!(m.output().reason, Reason::NoData);
    let mut u = rng(1);
    let flying: Vec<[f64; 4]> = (0..3).map(|_| hover(&mut u)).collect();
    assert_eq!(
        states(&mut m, &flying, Some(false)),
        [(MonitorState::Inactive, Reason::Disarmed); 3]
    );
    assert_eq!(
        states(&mut m, &[[500.0; 4]], Some(true)),
        [(MonitorState::Inactive, Reason::Idle)]
    );
    assert_eq!(
        states(&mut m, &flying, None),
        [(MonitorState::Inactive, Reason::Settling); 3]
    );
    m.restart();
    assert_eq!(m.output().reason, Reason::Settling);
    m.reset();
    assert_eq!(m.output().reason, Reason::NoData);
}

#[test]
fn stopped_rotors_while_armed_are_not_monitored() {
    // idle_speed 0 (the default) disables the speed rule: armed with 0 rpm opens the gate.
    let mut m = monitor_with(config(500.0));
    let got = states(&mut m, &[[0.0; 4]; 200], Some(true));
    assert!(got
        .iter()
        .all(|&s| s == (MonitorState::WarmingUp, Reason::RotorsStopped)));
}

#[test]
fn stopped_rotors_below_an_idle_gate_say_so_only_when_armed() {
    // With an idle-speed gate the gate stays closed at 0 rpm; armed, that is still "not
    // monitored" (SITL with SIM_VIB_MOT_MAX 0), not "idle"; unknown or disarmed it is not.
    let mut c = config(500.0);
    c.gate.idle_speed = 1000.0;
    let mut m = monitor_with(c);
    let zeros = [[0.0; 4]; 3];
    let inactive = |r| [(MonitorState::Inactive, r); 3];
    assert_eq!(
        states(&mut m, &zeros, Some(true)),
        inactive(Reason::RotorsStopped)
    );
    assert_eq!(states(&mut m, &zeros, None), inactive(Reason::Idle));
    assert_eq!(
        states(&mut m, &zeros, Some(false)),
        inactive(Reason::Disarmed)
    );
    // one motor above 0 is idle again, armed or not
    let one = [[0.0, 0.0, 0.0, 18.0]; 3];
    assert_eq!(states(&mut m, &one, Some(true)), inactive(Reason::Idle));
}

#[test]
fn a_flat_difference_signal_is_named_not_taken_for_a_lost_detector() {
    // Identical speeds on all motors (SITL in a still hover): u_p = u_q = u_r = 0 exactly.
    let mut m = monitor_with(config(500.0));
    let mut u = rng(12);
    let same = |u: &mut dyn FnMut() -> f64| [12_000.0 + 18.0 * (u() * 4.0).floor(); 4];
    let warm: Vec<[f64; 4]> = (0..300).map(|_| same(&mut u)).collect();
    let got = states(&mut m, &warm, Some(true));
    // filling first (the AC1 window is not full yet), then flat
    assert_eq!(got[0], (MonitorState::WarmingUp, Reason::Filling));
    assert!(got[20..]
        .iter()
        .all(|&s| s == (MonitorState::WarmingUp, Reason::FlatSignal)));
    // after the windows filled on noisy data, a flat stretch degrades with the flat reason
    let mut m = monitor_with(config(500.0));
    let noisy: Vec<[f64; 4]> = (0..300).map(|_| hover(&mut u)).collect();
    assert_eq!(
        states(&mut m, &noisy, Some(true))[299].0,
        MonitorState::Nominal
    );
    let flat: Vec<[f64; 4]> = (0..200).map(|_| same(&mut u)).collect();
    let got = states(&mut m, &flat, Some(true));
    let degraded: Vec<Reason> = got
        .iter()
        .filter(|s| s.0 == MonitorState::Degraded)
        .map(|s| s.1)
        .collect();
    assert!(!degraded.is_empty());
    assert!(
        degraded.iter().all(|&r| r == Reason::FlatSignal),
        "{degraded:?}"
    );
}

#[test]
fn non_finite_input_and_a_lost_detector_are_told_apart() {
    let mut u = rng(13);
    let noisy: Vec<[f64; 4]> = (0..300).map(|_| hover(&mut u)).collect();
    let mut m = monitor_with(config(500.0));
    states(&mut m, &noisy, Some(true));
    let mut bad = hover(&mut u);
    bad[1] = f64::NAN;
    assert_eq!(
        states(&mut m, &[bad], Some(true)),
        [(MonitorState::Degraded, Reason::NonFiniteInput)]
    );
    // Speeds beyond the detrend's range are finite but unusable: the detector window runs
    // dry without a flat signal or a non-finite speed.
    let mut m = monitor_with(config(500.0));
    states(&mut m, &noisy, Some(true));
    let huge: Vec<[f64; 4]> = (0..100)
        .map(|_| [0; 4].map(|_| 1e300 * (1.0 + u())))
        .collect();
    let got = states(&mut m, &huge, Some(true));
    let lost: Vec<Reason> = got
        .iter()
        .filter(|s| s.0 == MonitorState::Degraded)
        .map(|s| s.1)
        .collect();
    assert!(!lost.is_empty());
    assert!(lost.iter().all(|&r| r == Reason::DetectorLost), "{lost:?}");
}

#[test]
fn prior_is_the_median_of_the_windows_non_negative_indicator_values() {
    let mut u = rng(21);
    let c = config(500.0);
    let windows = c.detector_windows.clone();
    let mut m = monitor_with(c);
    let mut history: Vec<Vec<f64>> = vec![Vec::new(); 3];
    let mut checked = 0;
    for _ in 0..400 {
        let o = m.step(&hover(&mut u), Some(true)).unwrap();
        for (k, h) in history.iter_mut().enumerate() {
            h.push(o.ews[k]);
            for (w, &d) in windows.iter().enumerate() {
                let p = o.prior[k * windows.len() + w];
                if p.is_nan() {
                    assert!(o.posterior[k * windows.len() + w].is_nan());
                    continue;
                }
                let mut v: Vec<f64> = h[h.len() - d..]
                    .iter()
                    .copied()
                    .filter(|x| x.is_finite() && *x >= 0.0)
                    .collect();
                v.sort_by(f64::total_cmp);
                let want = match v.len() {
                    0 => 0.0,
                    n if n % 2 == 1 => v[n / 2],
                    n => 0.5 * (v[n / 2 - 1] + v[n / 2]),
                };
                assert_eq!(p, want);
                checked += 1;
            }
        }
    }
    assert!(checked > 1000, "{checked}");
}

/// A 5 Hz limit cycle at 200 Hz: motor pairs in antiphase between ~1000 and ~13000.
fn limit_cycle(i: usize, u: &mut impl FnMut() -> f64) -> [f64; 4] {
    let s = (2.0 * core::f64::consts::PI * 5.0 * i as f64 / 200.0).sin();
    let mut n = || 50.0 * (u() - 0.5); // each motor its own noise: no flat difference
    [
        7000.0 + 6000.0 * s + n(),
        7000.0 - 6000.0 * s + n(),
        7000.0 + 6000.0 * s + n(),
        7000.0 - 6000.0 * s + n(),
    ]
}

#[test]
fn a_bounded_limit_cycle_is_the_oscillation_advisory_and_a_large_tilt_ends_it_at_once() {
    let mut m = monitor_with(config(200.0));
    let mut u = rng(7);
    let rows: Vec<[f64; 4]> = (0..1400).map(|i| limit_cycle(i, &mut u)).collect();
    m.set_tilt(20.0);
    let mut got = Vec::new();
    for r in &rows[..1000] {
        let o = m.step(r, Some(true)).unwrap();
        got.push((o.state, o.dt_loc_s, o.loc_now, o.oscillation_amplitude));
    }
    // the amplitude window is full after 200 samples; then 300 samples (1.5 s) of A >= 0.5
    let first = got
        .iter()
        .position(|g| g.0 == MonitorState::Oscillation)
        .unwrap();
    assert_eq!(first, 199 + 300 - 1);
    let odd: Vec<_> = got[first..]
        .iter()
        .filter(|g| !(g.0 == MonitorState::Oscillation && g.1.is_none() && !g.2 && g.3 > 1.0))
        .collect();
    assert!(odd.is_empty(), "{:?}", &odd[..odd.len().min(3)]);
    // step == restore-and-continue, bit for bit (the advisory's state is in the snapshot)
    let bytes = m.to_state_bytes().unwrap();
    let mut twin = monitor_with(config(200.0));
    twin.restore_state(&bytes).unwrap();
    assert_eq!(twin.tilt(), 20.0);
    // beyond 60 deg: at once back to the forecaster's own state, a new trigger time needed
    m.set_tilt(75.0);
    twin.set_tilt(75.0);
    for r in &rows[1000..1010] {
        let a = m.step(r, Some(true)).unwrap().clone();
        let b = twin.step(r, Some(true)).unwrap().clone();
        assert_eq!(alloc_bits(&a), alloc_bits(&b));
        assert_ne!(a.state, MonitorState::Oscillation);
    }
    m.set_tilt(20.0);
    let back: Vec<MonitorState> = rows[1010..1400]
        .iter()
        .map(|r| m.step(r, Some(true)).unwrap().state)
        .collect();
    assert_eq!(
        back.iter().position(|&s| s == MonitorState::Oscillation),
        Some(299)
    );
    // no tilt known: never
    let mut blind = monitor_with(config(200.0));
    assert!(rows
        .iter()
        .all(|r| blind.step(r, Some(true)).unwrap().state != MonitorState::Oscillation));
}

fn alloc_bits(o: &StepOutput) -> String {
    format!("{o:?}")
}
