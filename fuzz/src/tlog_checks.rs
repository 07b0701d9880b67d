//! The tlog decoder's fuzz checks (`cbefore-mavlink`), shared by the libFuzzer target
//! `fuzz/fuzz_targets/tlog_decode.rs` and the stable regression replay
//! `crates/cbefore-mavlink/tests/fuzz_regressions.rs` (which `#[path]`-includes this file).
//!
//! The input is the tlog itself (arbitrary bytes). Invariants, each a panic when violated:
//! * no panic anywhere (walk, decode, assembly);
//! * every byte is counted once (`frame_bytes + skipped + truncated + trailing == len`) and
//!   every frame once (`decoded + bad_crc + undecoded == frames`); at most one truncated frame;
//! * a second decode of the same bytes is identical (determinism);
//! * each decoded message equals a re-decode of its frame on its own (`Frame::new` +
//!   `decode`), with the same header facts, and its payload re-encoded (`encode_frame`)
//!   decodes to the same payload bytes;
//! * the rotor-speed pass over each system (known and learned motor count) gives rows of one
//!   width, no more rows than ESC messages, and finite-or-not times only from the input.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)] // a harness

use cbefore_mavlink::{
    decode_tlog, encode_frame, rotor_speeds, Frame, KindSet, MessageKind, TlogRecords,
};

/// Runs every check on `data`; returns the number of decoded messages.
pub fn tlog_decode(data: &[u8]) -> u64 {
    let d = decode_tlog(data, KindSet::all());
    let c = d.counts;
    assert_eq!(
        c.walk.accounted_bytes(),
        data.len() as u64,
        "bytes not accounted for: {c:?}"
    );
    assert_eq!(c.decoded + c.bad_crc + c.undecoded, c.walk.frames, "{c:?}");
    assert!(c.walk.truncated_frames <= 1);
    assert_eq!(c.decoded as usize, d.order.len());
    let again = decode_tlog(data, KindSet::all());
    assert!(
        format!("{again:?}") == format!("{d:?}"),
        "two decodes of the same bytes differ"
    );

    // re-decode each record on its own and compare with the tables
    let mut decoded = d.order.iter();
    for (index, rec) in (0u64..).zip(TlogRecords::new(data)) {
        let f = Frame::new(rec.frame.bytes()).expect("a walked frame re-parses");
        assert_eq!(f, rec.frame);
        let Ok(msg) = f.decode() else { continue };
        let &(kind, row) = decoded.next().expect("a decodable frame is in the tables");
        assert_eq!(kind, msg.kind());
        let h = d.tables.header(kind, row).unwrap();
        assert_eq!(
            (h.time_us, h.frame, h.sysid, h.compid, h.seq, h.protocol, h.signed),
            (
                rec.time_us,
                index,
                f.sysid(),
                f.compid(),
                f.seq(),
                f.protocol(),
                f.is_signed()
            )
        );
        let stored = d.tables.message(kind, row).unwrap();
        assert_eq!(
            stored.to_payload(),
            msg.to_payload(),
            "table row != re-decode"
        );
        let sig: Option<[u8; 13]> = f.signature().map(|s| s.try_into().unwrap());
        if let Some(bytes) = encode_frame(
            &msg,
            f.protocol(),
            f.seq(),
            f.sysid(),
            f.compid(),
            sig.as_ref(),
        ) {
            let re = Frame::new(&bytes).expect("an encoded frame parses");
            let m2 = re.decode().expect("an encoded frame decodes");
            assert_eq!(
                m2.to_payload(),
                msg.to_payload(),
                "encode/decode round trip"
            );
        }
    }
    assert!(decoded.next().is_none(), "tables hold more than the frames");

    // the reader's pass over each system
    let mut systems: Vec<u8> = Vec::new();
    for &(kind, row) in &d.order {
        let s = d.tables.header(kind, row).unwrap().sysid;
        if !systems.contains(&s) && systems.len() < 3 {
            systems.push(s);
        }
    }
    let esc_msgs: usize = [
        MessageKind::EscStatus,
        MessageKind::EscTelemetry1To4,
        MessageKind::EscTelemetry5To8,
        MessageKind::EscTelemetry9To12,
    ]
    .iter()
    .map(|k| d.tables.len(*k))
    .sum();
    for s in systems {
        for n in [None, Some(4), Some(6), Some(12)] {
            let r = rotor_speeds(&d, s, n, 0.05).unwrap();
            assert_eq!(r.t_s.len(), r.recv_s.len());
            assert_eq!(r.rpm.len(), r.t_s.len() * r.width);
            assert!(r.t_s.len() <= esc_msgs);
            if let Some(n) = n {
                assert!(r.t_s.is_empty() || r.width == n as usize);
            }
            assert_eq!(r.attitude_t_s.len(), r.roll_rad.len());
        }
    }
    c.decoded
}
