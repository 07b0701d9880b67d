//! The X.25 CRC (CRC-16/MCRF4XX) of MAVLink frames.

/// Initial value of the accumulator.
pub const X25_INIT: u16 = 0xffff;

/// Accumulates `bytes` into `crc` (MAVLink's `crc_accumulate`).
pub fn x25_accumulate(crc: u16, bytes: &[u8]) -> u16 {
    let mut crc = crc;
    for &b in bytes {
        let mut tmp = b ^ (crc & 0xff) as u8;
        tmp ^= tmp << 4;
        crc = (crc >> 8) ^ (u16::from(tmp) << 8) ^ (u16::from(tmp) << 3) ^ (u16::from(tmp) >> 4);
    }
    crc
}

/// The X.25 CRC of `bytes` followed by `extra` (a frame's checksum with its CRC_EXTRA).
pub fn x25_with_extra(bytes: &[u8], extra: u8) -> u16 {
    x25_accumulate(x25_accumulate(X25_INIT, bytes), &[extra])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn check_value_of_crc16_mcrf4xx() {
        // the catalogue's check value of CRC-16/MCRF4XX over "123456789"
        assert_eq!(x25_accumulate(X25_INIT, b"123456789"), 0x6f91);
    }
}
