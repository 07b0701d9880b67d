//! Walks a tlog: records of an 8-byte big-endian microsecond receive time followed by one
//! MAVLink 1 or 2 frame, resynchronising over garbage and counting every byte.
//!
//! The rules are those of cbefore's reader since its first version (and of its pymavlink
//! fallback, `cbefore.sources._tlog_pymavlink.iter_tlog_frames`), so both paths count alike:
//! * a record is accepted when the byte after its timestamp is 0xFD (with a full 10-byte
//!   header present) or 0xFE (6-byte header present) and its timestamp is within one day of the
//!   previous accepted record's (any timestamp for the first); its length comes from the
//!   header (payload length, signature flag); its CRC is not checked here;
//! * otherwise the walk resynchronises on the first later 0xFD/0xFE byte at least 9 bytes past
//!   the rejected position whose preceding 8 bytes are a timestamp within a day of the last
//!   accepted one; the bytes in between are skipped; without one the rest is skipped;
//! * a record whose frame runs past the end stops the walk (a truncated last frame);
//! * fewer than 9 bytes left stop it too (trailing bytes).
//!
//! Every input byte is counted exactly once: `frame_bytes + skipped_bytes + truncated_bytes
//! + trailing_bytes == input length` ([`WalkCounts::accounted_bytes`]).

use crate::frame::{frame_len, Frame, HEADER_LEN_V1, HEADER_LEN_V2, STX_V1, STX_V2};

/// Length of a record's timestamp.
pub const TIMESTAMP_LEN: usize = 8;
/// Largest accepted timestamp step between consecutive records: one day, microseconds.
pub const MAX_TIME_STEP_US: u64 = 86_400_000_000;

/// One record: receive time and frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Record<'a> {
    /// Receive time, microseconds (as written by the logger).
    pub time_us: u64,
    /// Offset of the record (its timestamp) in the input.
    pub offset: usize,
    /// The frame (length-checked, not CRC-checked).
    pub frame: Frame<'a>,
}

/// What the walk consumed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct WalkCounts {
    /// Records accepted.
    pub frames: u64,
    /// Bytes of accepted records (timestamps included).
    pub frame_bytes: u64,
    /// Bytes skipped while resynchronising.
    pub skipped_bytes: u64,
    /// Records whose frame ran past the end (0 or 1: the walk stops there).
    pub truncated_frames: u64,
    /// Bytes of that truncated record.
    pub truncated_bytes: u64,
    /// Bytes after the last record, too few for a record header.
    pub trailing_bytes: u64,
}

impl WalkCounts {
    /// Bytes accounted for; equals the input length once the walk has finished.
    pub fn accounted_bytes(&self) -> u64 {
        self.frame_bytes + self.skipped_bytes + self.truncated_bytes + self.trailing_bytes
    }
}

/// Iterator over a tlog's records; [`TlogRecords::counts`] tells what it consumed.
#[derive(Debug, Clone)]
pub struct TlogRecords<'a> {
    data: &'a [u8],
    pos: usize,
    last_ts: Option<u64>,
    counts: WalkCounts,
    done: bool,
}

fn timestamp(data: &[u8], at: usize) -> u64 {
    let mut b = [0u8; TIMESTAMP_LEN];
    b.copy_from_slice(&data[at..at + TIMESTAMP_LEN]);
    u64::from_be_bytes(b)
}

impl<'a> TlogRecords<'a> {
    /// Walks `data` from its start.
    pub fn new(data: &'a [u8]) -> Self {
        Self {
            data,
            pos: 0,
            last_ts: None,
            counts: WalkCounts::default(),
            done: false,
        }
    }

    /// What has been consumed so far (all of the input once the iterator returned None).
    pub fn counts(&self) -> WalkCounts {
        self.counts
    }

    fn near_last(&self, ts: u64) -> bool {
        self.last_ts
            .is_none_or(|last| ts.abs_diff(last) < MAX_TIME_STEP_US)
    }

    fn finish(&mut self, field: fn(&mut WalkCounts) -> &mut u64) {
        *field(&mut self.counts) += (self.data.len() - self.pos) as u64;
        self.pos = self.data.len();
        self.done = true;
    }

    /// Moves `pos` to the next plausible record; false when there is none (rest skipped).
    fn resync(&mut self) -> bool {
        let data = self.data;
        let from = self.pos + TIMESTAMP_LEN + 1;
        for c in from..data.len() {
            if (data[c] == STX_V2 || data[c] == STX_V1)
                && self.near_last(timestamp(data, c - TIMESTAMP_LEN))
            {
                let start = c - TIMESTAMP_LEN;
                self.counts.skipped_bytes += (start - self.pos) as u64;
                self.pos = start;
                return true;
            }
        }
        self.finish(|c| &mut c.skipped_bytes);
        false
    }
}

impl<'a> Iterator for TlogRecords<'a> {
    type Item = Record<'a>;

    fn next(&mut self) -> Option<Record<'a>> {
        let data = self.data;
        let n = data.len();
        while !self.done {
            let pos = self.pos;
            if pos + TIMESTAMP_LEN + 1 > n {
                self.finish(|c| &mut c.trailing_bytes);
                break;
            }
            let at = pos + TIMESTAMP_LEN;
            let magic = data[at];
            let ts = timestamp(data, pos);
            let header = match magic {
                STX_V2 => HEADER_LEN_V2,
                STX_V1 => HEADER_LEN_V1,
                _ => 0,
            };
            if header == 0 || at + header > n || !self.near_last(ts) {
                if !self.resync() {
                    break;
                }
                continue;
            }
            let incompat = if magic == STX_V2 { data[at + 2] } else { 0 };
            let end = at + frame_len(magic, usize::from(data[at + 1]), incompat);
            if end > n {
                self.counts.truncated_frames += 1;
                self.finish(|c| &mut c.truncated_bytes);
                break;
            }
            self.last_ts = Some(ts);
            self.counts.frames += 1;
            self.counts.frame_bytes += (end - pos) as u64;
            self.pos = end;
            return Some(Record {
                time_us: ts,
                offset: pos,
                // its length was taken from its own header
                frame: Frame::from_checked(&data[at..end], magic == STX_V2),
            });
        }
        None
    }
}
