//! The tlog reader's pass over a decoded file: one system's ESC and ATTITUDE messages, in
//! file order, through one [`EscAssembler`].

use crate::assemble::{EscAssembler, EscSource};
use crate::decode::DecodedTlog;
use crate::error::AssemblerError;
use crate::messages::MessageKind;

/// Rotor-speed rows and attitude of one system, with the assembler's counters.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct RotorSpeeds {
    /// Sender time of each row, seconds (continuous clock anchored to receive time).
    pub t_s: Vec<f64>,
    /// Receive time of the message that completed each row, seconds.
    pub recv_s: Vec<f64>,
    /// Speeds, `width` per row.
    pub rpm: Vec<f64>,
    /// Values per row (0 when there is no row).
    pub width: usize,
    /// ATTITUDE times on the same clock (receive time when `time_boot_ms` is 0), seconds.
    pub attitude_t_s: Vec<f64>,
    /// ATTITUDE roll, radians.
    pub roll_rad: Vec<f32>,
    /// ATTITUDE pitch, radians.
    pub pitch_rad: Vec<f32>,
    /// The ESC stream used.
    pub source: Option<EscSource>,
    /// Learned or given groups.
    pub groups: Vec<u8>,
    /// See [`EscAssembler::incomplete`].
    pub incomplete: u64,
    /// See [`EscAssembler::receive_time_rows`].
    pub receive_time_rows: u64,
    /// See [`EscAssembler::extrapolated_rows`].
    pub extrapolated_rows: u64,
    /// Re-anchorings of both sender clocks.
    pub clock_resets: u64,
}

/// Receive time in seconds, as the reader has always computed it (`us * 1e-6`).
pub fn recv_seconds(time_us: u64) -> f64 {
    time_us as f64 * 1e-6
}

/// Runs the messages of system `sysid` through an assembler (see the module doc).
pub fn rotor_speeds(
    decoded: &DecodedTlog,
    sysid: u8,
    n_motors: Option<i64>,
    max_clock_age_s: f64,
) -> Result<RotorSpeeds, AssemblerError> {
    let mut asm = EscAssembler::with_count(n_motors, max_clock_age_s)?;
    let mut out = RotorSpeeds::default();
    let t = &decoded.tables;
    for &(kind, row) in &decoded.order {
        let (header, first) = match kind {
            MessageKind::Attitude => (&t.attitude.header, None),
            MessageKind::EscStatus => (&t.esc_status.header, None),
            MessageKind::EscTelemetry1To4 => (&t.esc_telemetry_1_to_4.header, Some(0u8)),
            MessageKind::EscTelemetry5To8 => (&t.esc_telemetry_5_to_8.header, Some(4)),
            MessageKind::EscTelemetry9To12 => (&t.esc_telemetry_9_to_12.header, Some(8)),
            // not part of the rotor-speed pass (the reader uses their columns directly)
            MessageKind::Heartbeat
            | MessageKind::GlobalPositionInt
            | MessageKind::NavControllerOutput => continue,
        };
        if header.sysid[row] != sysid {
            continue;
        }
        let recv = recv_seconds(header.time_us[row]);
        let vector = match (kind, first) {
            (MessageKind::Attitude, _) => {
                let a = &t.attitude.fields;
                let ms = a.time_boot_ms[row];
                out.attitude_t_s.push(if ms != 0 {
                    asm.attitude(ms, recv)
                } else {
                    recv
                });
                out.roll_rad.push(a.roll[row]);
                out.pitch_rad.push(a.pitch[row]);
                None
            }
            (MessageKind::EscStatus, _) => {
                let e = &t.esc_status.fields;
                let rpm = core::array::from_fn(|k| f64::from(e.rpm[row * 4 + k]));
                asm.esc_status(e.index[row], e.time_usec[row], rpm, recv)
            }
            (_, Some(first)) => {
                let c = match kind {
                    MessageKind::EscTelemetry1To4 => &t.esc_telemetry_1_to_4.fields.rpm,
                    MessageKind::EscTelemetry5To8 => &t.esc_telemetry_5_to_8.fields.rpm,
                    _ => &t.esc_telemetry_9_to_12.fields.rpm,
                };
                let rpm = core::array::from_fn(|k| f64::from(c[row * 4 + k]));
                asm.esc_telemetry(first, rpm, recv)
            }
            _ => None,
        };
        if let Some(v) = vector {
            out.width = v.rpm.len();
            out.t_s.push(v.t_s);
            out.recv_s.push(recv);
            out.rpm.extend_from_slice(&v.rpm);
        }
    }
    out.source = asm.source();
    out.groups = asm.groups().map(<[u8]>::to_vec).unwrap_or_default();
    out.incomplete = asm.incomplete();
    out.receive_time_rows = asm.receive_time_rows();
    out.extrapolated_rows = asm.extrapolated_rows();
    out.clock_resets = asm.usec_clock_resets() + asm.boot_clock_resets();
    Ok(out)
}
