//! `cbefore-mavlink`: the MAVLink tlog decoder of cbefore's readers. Pure Rust, no I/O, no
//! clock: it takes bytes (the caller reads the file).
//!
//! * [`tlog`]: walks tlog records (8-byte big-endian microsecond receive time + one MAVLink
//!   1 or 2 frame), resynchronising over garbage and counting every byte.
//! * [`frame`]: one frame's header, payload, checksum and signature; [`Frame::decode`] checks
//!   the X.25 CRC with the message's CRC_EXTRA and restores MAVLink 2's trimmed zeros.
//! * [`messages`]: the message types cbefore reads (HEARTBEAT, ATTITUDE, ESC_STATUS,
//!   ESC_TELEMETRY_1_TO_4/5_TO_8/9_TO_12), generated at build time from the MAVLink XML
//!   (`xml/` and the project's dialect `python/cbefore/dialects/cbefore.xml`).
//! * [`decode`]: a whole file into per-message column tables ([`decode_tlog`]).
//! * [`assemble`] and [`rotor`]: the ESC rotor-speed assembler on the sender's clock, shared by
//!   the file reader and the live daemon.
#![forbid(unsafe_code)]

pub mod assemble;
pub mod crc;
pub mod decode;
pub mod enums;
pub mod error;
pub mod frame;
pub mod messages;
pub mod rotor;
pub mod tlog;

pub use assemble::{EscAssembler, EscSource, RotorVector, SenderClock};
pub use decode::{decode_tlog, DecodedTlog, KindSet, TlogCounts};
pub use error::{AssemblerError, DecodeError, FrameError};
pub use frame::{encode_frame, Frame};
pub use messages::{Message, MessageInfo, MessageKind, MESSAGE_INFO};
pub use rotor::{rotor_speeds, RotorSpeeds};
pub use tlog::{Record, TlogRecords, WalkCounts};
