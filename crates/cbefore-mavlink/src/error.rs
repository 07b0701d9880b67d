//! Errors of the decoder and the rotor-speed assembler.

use thiserror::Error;

/// A byte string that is not one MAVLink frame.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub enum FrameError {
    /// The first byte is neither 0xFE (MAVLink 1) nor 0xFD (MAVLink 2).
    #[error("not a MAVLink frame: start byte 0x{0:02x}")]
    BadMagic(u8),
    /// Fewer bytes than the header (and checksum) need.
    #[error("MAVLink frame too short for its header: {0} bytes")]
    TooShort(usize),
    /// The length the header announces is not the length given.
    #[error("MAVLink frame of {got} bytes, its header announces {expected}")]
    Length {
        /// Length from the header (payload, checksum, signature).
        expected: usize,
        /// Bytes given.
        got: usize,
    },
}

/// A frame that does not decode into a generated message.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub enum DecodeError {
    /// The message id is not one of the generated types.
    #[error("message id {0} is not decoded by cbefore-mavlink")]
    UnknownMessage(u32),
    /// The checksum (with the message's CRC_EXTRA) does not match.
    #[error("bad CRC in message id {msgid}: frame says 0x{got:04x}, computed 0x{computed:04x}")]
    BadCrc {
        /// Message id.
        msgid: u32,
        /// Checksum carried by the frame.
        got: u16,
        /// Checksum computed over the frame with CRC_EXTRA.
        computed: u16,
    },
}

/// An invalid assembler configuration.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum AssemblerError {
    /// The motor count is outside 1..=64.
    #[error("n_motors must be 1..64, got {0}")]
    MotorCount(i64),
    /// The clock age limit is not a finite non-negative number of seconds.
    #[error("max_clock_age_s must be finite and >= 0, got {0}")]
    ClockAge(f64),
}
