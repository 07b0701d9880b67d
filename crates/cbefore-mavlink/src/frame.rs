//! One MAVLink 1 or 2 frame: header fields, payload, checksum and signature, and its decoding
//! into a generated message (CRC checked with the message's CRC_EXTRA, trimmed zeros restored).

use crate::crc::x25_with_extra;
use crate::error::{DecodeError, FrameError};
use crate::messages::{Message, MessageKind};

/// Start byte of a MAVLink 1 frame.
pub const STX_V1: u8 = 0xFE;
/// Start byte of a MAVLink 2 frame.
pub const STX_V2: u8 = 0xFD;
/// MAVLink 2 incompat flag: the frame is signed (13-byte signature after the checksum).
pub const IFLAG_SIGNED: u8 = 0x01;
/// Length of a MAVLink 2 signature block.
pub const SIGNATURE_LEN: usize = 13;
/// Header length (start byte included) of MAVLink 1 frames.
pub const HEADER_LEN_V1: usize = 6;
/// Header length (start byte included) of MAVLink 2 frames.
pub const HEADER_LEN_V2: usize = 10;

/// The total length of a frame from its start byte, payload length and incompat flags.
pub fn frame_len(magic: u8, payload_len: usize, incompat: u8) -> usize {
    if magic == STX_V2 {
        let sig = if incompat & IFLAG_SIGNED != 0 {
            SIGNATURE_LEN
        } else {
            0
        };
        HEADER_LEN_V2 + payload_len + 2 + sig
    } else {
        HEADER_LEN_V1 + payload_len + 2
    }
}

/// A borrowed, length-checked MAVLink frame (not yet CRC-checked).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Frame<'a> {
    bytes: &'a [u8],
    v2: bool,
}

impl<'a> Frame<'a> {
    /// Checks the start byte and that `bytes` is exactly the frame its header announces.
    pub fn new(bytes: &'a [u8]) -> Result<Self, FrameError> {
        let magic = *bytes.first().ok_or(FrameError::TooShort(0))?;
        let v2 = match magic {
            STX_V2 => true,
            STX_V1 => false,
            m => return Err(FrameError::BadMagic(m)),
        };
        let hl = if v2 { HEADER_LEN_V2 } else { HEADER_LEN_V1 };
        if bytes.len() < hl + 2 {
            return Err(FrameError::TooShort(bytes.len()));
        }
        let incompat = if v2 { bytes[2] } else { 0 };
        let expected = frame_len(magic, usize::from(bytes[1]), incompat);
        if bytes.len() != expected {
            return Err(FrameError::Length {
                expected,
                got: bytes.len(),
            });
        }
        Ok(Self { bytes, v2 })
    }

    /// A frame whose length the caller took from its own header.
    pub(crate) fn from_checked(bytes: &'a [u8], v2: bool) -> Self {
        debug_assert_eq!(Frame::new(bytes), Ok(Self { bytes, v2 }));
        Self { bytes, v2 }
    }

    /// The frame's bytes, start byte to the end of the signature.
    pub fn bytes(&self) -> &'a [u8] {
        self.bytes
    }
    /// Protocol version: 1 or 2.
    pub fn protocol(&self) -> u8 {
        if self.v2 {
            2
        } else {
            1
        }
    }
    fn header_len(&self) -> usize {
        if self.v2 {
            HEADER_LEN_V2
        } else {
            HEADER_LEN_V1
        }
    }
    /// Payload length as sent (MAVLink 2 may have trimmed trailing zeros).
    pub fn payload_len(&self) -> usize {
        usize::from(self.bytes[1])
    }
    /// MAVLink 2 incompat flags (0 for MAVLink 1).
    pub fn incompat_flags(&self) -> u8 {
        if self.v2 {
            self.bytes[2]
        } else {
            0
        }
    }
    /// MAVLink 2 compat flags (0 for MAVLink 1).
    pub fn compat_flags(&self) -> u8 {
        if self.v2 {
            self.bytes[3]
        } else {
            0
        }
    }
    /// Sequence number.
    pub fn seq(&self) -> u8 {
        self.bytes[if self.v2 { 4 } else { 2 }]
    }
    /// Sender system id.
    pub fn sysid(&self) -> u8 {
        self.bytes[if self.v2 { 5 } else { 3 }]
    }
    /// Sender component id.
    pub fn compid(&self) -> u8 {
        self.bytes[if self.v2 { 6 } else { 4 }]
    }
    /// Message id (24 bits in MAVLink 2, 8 in MAVLink 1).
    pub fn msgid(&self) -> u32 {
        if self.v2 {
            u32::from(self.bytes[7])
                | u32::from(self.bytes[8]) << 8
                | u32::from(self.bytes[9]) << 16
        } else {
            u32::from(self.bytes[5])
        }
    }
    /// The frame is signed.
    pub fn is_signed(&self) -> bool {
        self.incompat_flags() & IFLAG_SIGNED != 0
    }
    /// The payload as sent.
    pub fn payload(&self) -> &'a [u8] {
        let hl = self.header_len();
        &self.bytes[hl..hl + self.payload_len()]
    }
    /// The checksum carried by the frame.
    pub fn checksum(&self) -> u16 {
        let at = self.header_len() + self.payload_len();
        u16::from_le_bytes([self.bytes[at], self.bytes[at + 1]])
    }
    /// The 13-byte signature (link id, timestamp, signature) of a signed frame.
    pub fn signature(&self) -> Option<&'a [u8]> {
        let at = self.header_len() + self.payload_len() + 2;
        self.is_signed()
            .then(|| &self.bytes[at..at + SIGNATURE_LEN])
    }
    /// The checksum computed over header and payload with `crc_extra`.
    pub fn computed_checksum(&self, crc_extra: u8) -> u16 {
        x25_with_extra(
            &self.bytes[1..self.header_len() + self.payload_len()],
            crc_extra,
        )
    }

    /// Decodes the frame into its generated message: the id must be generated and the
    /// checksum must match with its CRC_EXTRA; a trimmed payload is zero-extended, extra
    /// bytes beyond the known fields are ignored (as pymavlink does). Signatures are not
    /// verified (no key; the tlog reader trusts the log as pymavlink does without one).
    pub fn decode(&self) -> Result<Message, DecodeError> {
        let msgid = self.msgid();
        let kind = MessageKind::from_id(msgid).ok_or(DecodeError::UnknownMessage(msgid))?;
        self.decode_as(kind)
    }

    /// [`Frame::decode`] for a kind already looked up from [`Frame::msgid`].
    pub(crate) fn decode_as(&self, kind: MessageKind) -> Result<Message, DecodeError> {
        let computed = self.computed_checksum(kind.info().crc_extra);
        let got = self.checksum();
        if computed != got {
            return Err(DecodeError::BadCrc {
                msgid: self.msgid(),
                got,
                computed,
            });
        }
        Ok(kind.decode(self.payload()))
    }
}

/// Encodes `msg` as one frame (the inverse of [`Frame::decode`]), as mavgen's senders do:
/// MAVLink 2 payloads lose their trailing zero bytes (at least one byte stays); `signature`
/// (13 bytes: link id, timestamp, signature) sets the signed flag. MAVLink 1 (`protocol` 1)
/// has no signature and ids up to 255 only; `None` when the message cannot be sent so.
pub fn encode_frame(
    msg: &Message,
    protocol: u8,
    seq: u8,
    sysid: u8,
    compid: u8,
    signature: Option<&[u8; SIGNATURE_LEN]>,
) -> Option<Vec<u8>> {
    let kind = msg.kind();
    let info = kind.info();
    let mut payload = msg.to_payload();
    let mut out = Vec::with_capacity(payload.len() + HEADER_LEN_V2 + 2 + SIGNATURE_LEN);
    if protocol == 1 {
        if signature.is_some() {
            return None;
        }
        let id = u8::try_from(info.id).ok()?;
        out.extend_from_slice(&[STX_V1, payload.len() as u8, seq, sysid, compid, id]);
    } else {
        while payload.len() > 1 && payload.last() == Some(&0) {
            payload.pop();
        }
        let flags = if signature.is_some() { IFLAG_SIGNED } else { 0 };
        let id = info.id.to_le_bytes();
        out.extend_from_slice(&[STX_V2, payload.len() as u8, flags, 0, seq, sysid, compid]);
        out.extend_from_slice(&id[..3]);
    }
    out.extend_from_slice(&payload);
    let crc = x25_with_extra(&out[1..], info.crc_extra);
    out.extend_from_slice(&crc.to_le_bytes());
    if let Some(sig) = signature {
        out.extend_from_slice(sig);
    }
    Some(out)
}
