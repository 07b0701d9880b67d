//! Decodes a whole tlog into per-message column tables, in one pass, counting every frame.

use crate::error::DecodeError;
use crate::messages::{Header, MessageKind, Tables};
use crate::tlog::{TlogRecords, WalkCounts};

/// Which generated message types to decode (frames of the others are only counted).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct KindSet(u64);

impl KindSet {
    /// Every generated type.
    pub fn all() -> Self {
        Self::of(&MessageKind::ALL)
    }
    /// The given types.
    pub fn of(kinds: &[MessageKind]) -> Self {
        Self(kinds.iter().fold(0, |m, k| m | Self::bit(*k)))
    }
    fn bit(k: MessageKind) -> u64 {
        1 << (k as u32)
    }
    /// `kind` is in the set.
    pub fn contains(&self, kind: MessageKind) -> bool {
        self.0 & Self::bit(kind) != 0
    }
}

/// Counters of a decode: the walk's plus what became of its frames.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct TlogCounts {
    /// The walk's byte and frame counts.
    pub walk: WalkCounts,
    /// Frames decoded into a table.
    pub decoded: u64,
    /// Frames of a requested type whose CRC did not match (dropped).
    pub bad_crc: u64,
    /// Frames of other message ids (counted, not decoded).
    pub undecoded: u64,
    /// Receive time of the first frame, microseconds.
    pub first_time_us: Option<u64>,
}

/// A decoded tlog.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct DecodedTlog {
    /// Columns per message type.
    pub tables: Tables,
    /// Every decoded message in file order: its type and row in that type's table.
    pub order: Vec<(MessageKind, usize)>,
    /// Counters.
    pub counts: TlogCounts,
}

/// Decodes every frame of `data` whose type is in `kinds` (CRC checked with CRC_EXTRA).
pub fn decode_tlog(data: &[u8], kinds: KindSet) -> DecodedTlog {
    let mut out = DecodedTlog::default();
    let mut records = TlogRecords::new(data);
    for (index, rec) in (0u64..).zip(records.by_ref()) {
        let f = rec.frame;
        if out.counts.first_time_us.is_none() {
            out.counts.first_time_us = Some(rec.time_us);
        }
        let Some(kind) = MessageKind::from_id(f.msgid()).filter(|k| kinds.contains(*k)) else {
            out.counts.undecoded += 1;
            continue;
        };
        match f.decode_as(kind) {
            Ok(msg) => {
                let header = Header {
                    time_us: rec.time_us,
                    frame: index,
                    sysid: f.sysid(),
                    compid: f.compid(),
                    seq: f.seq(),
                    protocol: f.protocol(),
                    signed: f.is_signed(),
                };
                let row = out.tables.push(&header, &msg);
                out.order.push((kind, row));
                out.counts.decoded += 1;
            }
            Err(DecodeError::BadCrc { .. }) => out.counts.bad_crc += 1,
            Err(DecodeError::UnknownMessage(_)) => out.counts.undecoded += 1,
        }
    }
    out.counts.walk = records.counts();
    out
}
