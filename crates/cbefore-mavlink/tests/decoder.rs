//! Decoder tests on hand-built frames and tlogs: CRC_EXTRA against MAVLink's published
//! values, frame fields, trimmed zeros, signatures, MAVLink 1, resynchronisation and byte
//! accounting, and the assembler's rules.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)]

use cbefore_mavlink::messages::{Attitude, EscStatus, EscTelemetry5To8, Heartbeat};
use cbefore_mavlink::{
    decode_tlog, encode_frame, rotor_speeds, EscAssembler, Frame, KindSet, Message, MessageKind,
    TlogRecords,
};
use proptest::prelude::*;

fn record(t_us: u64, frame: &[u8]) -> Vec<u8> {
    let mut v = t_us.to_be_bytes().to_vec();
    v.extend_from_slice(frame);
    v
}

fn esc(index: u8, time_usec: u64, rpm: [i32; 4]) -> Message {
    Message::EscStatus(EscStatus {
        index,
        time_usec,
        rpm,
        voltage: [15.5, 0.0, 1.0, 2.0],
        current: [0.0; 4],
    })
}

#[test]
fn crc_extra_matches_the_published_values() {
    // MAVLink's generated C headers (MAVLINK_MSG_ID_*_CRC)
    let want = [
        (MessageKind::Heartbeat, 50),
        (MessageKind::Attitude, 39),
        (MessageKind::EscStatus, 10),
        (MessageKind::EscTelemetry1To4, 144),
        (MessageKind::EscTelemetry5To8, 133),
        (MessageKind::EscTelemetry9To12, 85),
    ];
    for (k, crc) in want {
        assert_eq!(k.info().crc_extra, crc, "{}", k.info().name);
    }
    // wire lengths (MAVLINK_MSG_ID_*_LEN)
    assert_eq!(MessageKind::Heartbeat.info().len, 9);
    assert_eq!(MessageKind::Attitude.info().len, 28);
    assert_eq!(MessageKind::EscStatus.info().len, 57);
    assert_eq!(MessageKind::EscTelemetry1To4.info().len, 44);
    // ESC_STATUS wire order: time_usec (8), rpm (int32[4]), voltage, current, index (1)
    let names: Vec<_> = MessageKind::EscStatus
        .info()
        .fields
        .iter()
        .map(|f| (f.name, f.offset))
        .collect();
    assert_eq!(
        names,
        [
            ("time_usec", 0),
            ("rpm", 8),
            ("voltage", 24),
            ("current", 40),
            ("index", 56)
        ]
    );
}

#[test]
fn known_heartbeat_frame_decodes() {
    // a MAVLink 2 HEARTBEAT of ArduCopter (quad, armed, stabilize) as sent on the wire
    let m = Message::Heartbeat(Heartbeat {
        custom_mode: 0,
        r#type: 2,
        autopilot: 3,
        base_mode: 209,
        system_status: 4,
        mavlink_version: 3,
    });
    let f = encode_frame(&m, 2, 7, 1, 1, None).unwrap();
    // custom_mode 0 is sent; the trailing bytes are not zero so nothing is trimmed
    assert_eq!(f.len(), 10 + 9 + 2);
    let fr = Frame::new(&f).unwrap();
    assert_eq!(
        (fr.seq(), fr.sysid(), fr.compid(), fr.msgid()),
        (7, 1, 1, 0)
    );
    assert_eq!(fr.decode().unwrap(), m);
}

#[test]
fn trimmed_zeros_are_restored_and_v1_and_signed_frames_decode() {
    let m = esc(4, 1_000_000, [0, 0, 0, 0]);
    let mut m0 = m;
    if let Message::EscStatus(e) = &mut m0 {
        e.voltage = [0.0; 4];
        e.index = 0;
    }
    let f = encode_frame(&m0, 2, 0, 1, 1, None).unwrap();
    // time_usec's 3 low bytes are non-zero: the rest of the 57 bytes is trimmed
    assert_eq!(f[1], 3);
    assert_eq!(Frame::new(&f).unwrap().decode().unwrap(), m0);
    let sig = [9u8; 13];
    let s = encode_frame(&m, 2, 1, 1, 1, Some(&sig)).unwrap();
    let fs = Frame::new(&s).unwrap();
    assert!(fs.is_signed());
    assert_eq!(fs.signature().unwrap(), &sig);
    assert_eq!(fs.decode().unwrap(), m);
    // MAVLink 1 sends the full payload; ESC_STATUS (#291) cannot be sent so
    assert!(encode_frame(&m, 1, 2, 1, 1, None).is_none());
    let a = Message::Attitude(Attitude::default());
    let v1 = encode_frame(&a, 1, 2, 1, 1, None).unwrap();
    assert_eq!(v1.len(), 6 + 28 + 2);
    assert_eq!(Frame::new(&v1).unwrap().protocol(), 1);
    assert_eq!(Frame::new(&v1).unwrap().decode().unwrap(), a);
    assert!(encode_frame(&a, 1, 2, 1, 1, Some(&sig)).is_none());
    // MAVLink 1 cannot carry ids above 255
    let t = Message::EscTelemetry5To8(EscTelemetry5To8::default());
    assert!(encode_frame(&t, 1, 0, 1, 1, None).is_none());
}

#[test]
fn a_flipped_bit_fails_the_crc() {
    let m = Message::Attitude(Attitude {
        time_boot_ms: 1234,
        roll: 0.1,
        pitch: -0.2,
        yaw: 3.0,
        rollspeed: 0.0,
        pitchspeed: 0.0,
        yawspeed: 0.5,
    });
    let mut f = encode_frame(&m, 2, 0, 1, 1, None).unwrap();
    f[12] ^= 0x10;
    assert!(matches!(
        Frame::new(&f).unwrap().decode(),
        Err(cbefore_mavlink::DecodeError::BadCrc { msgid: 30, .. })
    ));
}

#[test]
fn frame_new_refuses_wrong_lengths() {
    let f = encode_frame(&esc(0, 1, [1, 2, 3, 4]), 2, 0, 1, 1, None).unwrap();
    assert!(Frame::new(&f[..f.len() - 1]).is_err());
    assert!(Frame::new(&[0x55, 1, 2]).is_err());
    assert!(Frame::new(&[]).is_err());
}

#[test]
fn walk_resynchronises_counts_and_stops_at_a_truncated_frame() {
    let a = encode_frame(&esc(0, 10, [1, 2, 3, 4]), 2, 0, 1, 1, None).unwrap();
    let b = encode_frame(&esc(0, 20, [5, 6, 7, 8]), 2, 1, 1, 1, None).unwrap();
    let mut data = record(1_000, &a);
    data.extend_from_slice(&[0x11; 37]); // garbage without a start byte
    data.extend_from_slice(&record(2_000, &b));
    let tail = record(3_000, &b);
    data.extend_from_slice(&tail[..tail.len() - 5]);
    let mut w = TlogRecords::new(&data);
    let recs: Vec<_> = w.by_ref().collect();
    assert_eq!(recs.len(), 2);
    assert_eq!(recs[1].time_us, 2_000);
    let c = w.counts();
    assert_eq!(c.skipped_bytes, 37);
    assert_eq!(c.truncated_frames, 1);
    assert_eq!(c.truncated_bytes, (tail.len() - 5) as u64);
    assert_eq!(c.accounted_bytes(), data.len() as u64);
}

#[test]
fn decode_counts_bad_crc_and_other_ids() {
    let a = encode_frame(&esc(0, 10, [1, 2, 3, 4]), 2, 0, 1, 1, None).unwrap();
    let mut bad = a.clone();
    bad[15] ^= 1;
    let hb = encode_frame(&Message::Heartbeat(Heartbeat::default()), 2, 0, 1, 1, None).unwrap();
    let mut data = record(1, &a);
    data.extend(record(2, &bad));
    data.extend(record(3, &hb));
    let d = decode_tlog(&data, KindSet::of(&[MessageKind::EscStatus]));
    assert_eq!(
        (d.counts.decoded, d.counts.bad_crc, d.counts.undecoded),
        (1, 1, 1)
    );
    assert_eq!(d.counts.walk.frames, 3);
    assert_eq!(d.counts.first_time_us, Some(1));
    assert_eq!(d.tables.esc_status.fields.rpm, [1, 2, 3, 4]);
    assert_eq!(d.tables.esc_status.header.frame, [0]);
}

#[test]
fn assembler_joins_hexa_parts_by_time_usec_and_drops_incomplete() {
    let mut a = EscAssembler::new(Some(6), 0.05).unwrap();
    assert!(a.esc_status(0, 1000, [1.0; 4], 0.001).is_none());
    let v = a.esc_status(4, 1000, [2.0; 4], 0.0011).unwrap();
    assert_eq!(v.rpm, [1.0, 1.0, 1.0, 1.0, 2.0, 2.0]);
    // part 0 of t=2000 then part 0 of t=3000: the first vector is incomplete
    assert!(a.esc_status(0, 2000, [1.0; 4], 0.002).is_none());
    assert!(a.esc_status(0, 3000, [1.0; 4], 0.003).is_none());
    assert_eq!(a.incomplete(), 1);
    assert!(EscAssembler::new(Some(65), 0.05).is_err());
    assert!(EscAssembler::new(None, f64::NAN).is_err());
}

#[test]
fn sender_clock_reanchors_on_a_reset() {
    let mut c = cbefore_mavlink::SenderClock::new(1.0);
    assert_eq!(c.map(100.0, 5.0), 5.0);
    assert_eq!(c.map(100.5, 5.5), 5.5);
    // the sender restarts at 0: continue from the last output plus the receive advance
    assert_eq!(c.map(0.0, 6.0), 6.0);
    assert_eq!(c.resets(), 1);
}

#[test]
fn rotor_speeds_uses_one_system_and_attitude_clock_for_esc_telemetry() {
    let mut data = Vec::new();
    let att = |ms| {
        Message::Attitude(Attitude {
            time_boot_ms: ms,
            roll: 0.5,
            ..Attitude::default()
        })
    };
    let tel = Message::EscTelemetry5To8(EscTelemetry5To8 {
        rpm: [7, 8, 9, 10],
        ..EscTelemetry5To8::default()
    });
    let tel0 = Message::EscTelemetry1To4(cbefore_mavlink::messages::EscTelemetry1To4 {
        rpm: [1, 2, 3, 4],
        ..Default::default()
    });
    for i in 0..10u64 {
        let t = 1_000_000 + i * 5_000;
        data.extend(record(
            t,
            &encode_frame(&att(i as u32 * 5 + 100), 2, 0, 1, 1, None).unwrap(),
        ));
        data.extend(record(
            t + 100,
            &encode_frame(&tel0, 2, 0, 1, 1, None).unwrap(),
        ));
        data.extend(record(
            t + 150,
            &encode_frame(&tel, 2, 0, 1, 1, None).unwrap(),
        ));
        // another system's ESC messages are ignored
        data.extend(record(
            t + 200,
            &encode_frame(&tel, 2, 0, 2, 1, None).unwrap(),
        ));
    }
    let d = decode_tlog(&data, KindSet::all());
    let r = rotor_speeds(&d, 1, Some(8), 0.05).unwrap();
    assert_eq!(r.width, 8);
    assert_eq!(r.t_s.len(), 10);
    assert_eq!(&r.rpm[..8], &[1.0, 2.0, 3.0, 4.0, 7.0, 8.0, 9.0, 10.0]);
    assert_eq!(r.attitude_t_s.len(), 10);
    // second vector: 5 ms after the first on the sender's clock (+0.15 ms pairing delay,
    // capped at 0.5 ms; the 5-8 group's ATTITUDE is already used, so it extrapolates)
    assert!((r.t_s[1] - r.t_s[0] - 0.005).abs() < 1e-12, "{:?}", r.t_s);
    assert_eq!(r.extrapolated_rows, 10);
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]
    #[test]
    fn every_byte_is_accounted_for_and_records_decode_alone(
        pieces in prop::collection::vec((0u8..4, any::<u32>(), prop::collection::vec(any::<u8>(), 0..20)), 0..30),
        cut in 0usize..4000,
    ) {
        let mut data = Vec::new();
        let mut t = 1_000_000u64;
        for (k, v, junk) in &pieces {
            t += u64::from(*v % 10_000);
            let m = match k {
                0 => esc((*v % 3 * 4) as u8, u64::from(*v), [*v as i32, 0, -1, 7]),
                3 => Message::Attitude(Attitude { pitch: *v as f32, ..Attitude::default() }),
                1 => Message::Heartbeat(Heartbeat { custom_mode: *v, ..Heartbeat::default() }),
                _ => Message::Attitude(Attitude { time_boot_ms: *v, roll: *v as f32, ..Attitude::default() }),
            };
            let sig = [*k; 13];
            let f = encode_frame(&m, if *k == 3 { 1 } else { 2 }, 0, 1, 1, (*k == 2).then_some(&sig)).unwrap();
            data.extend(record(t, &f));
            data.extend_from_slice(junk);
        }
        data.truncate(cut.min(data.len()));
        let mut w = TlogRecords::new(&data);
        let recs: Vec<_> = w.by_ref().collect();
        prop_assert_eq!(w.counts().accounted_bytes(), data.len() as u64);
        let d = decode_tlog(&data, KindSet::all());
        prop_assert_eq!(d.counts.walk, w.counts());
        prop_assert_eq!(d.counts.decoded + d.counts.bad_crc + d.counts.undecoded, d.counts.walk.frames);
        for r in &recs {
            let again = Frame::new(r.frame.bytes()).unwrap();
            prop_assert_eq!(again.decode(), r.frame.decode());
        }
    }
}
