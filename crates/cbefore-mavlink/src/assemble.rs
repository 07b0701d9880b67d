//! Turns a stream of ESC messages into full rotor-speed vectors on the sender's clock: the
//! rules of cbefore's tlog reader and live daemon (docs/readers.md, "Time source"), used by
//! both through the bindings (`cbefore.sources.mavlink.EscAssembler`).
//!
//! * [`SenderClock`]: one sender clock anchored to the receive time of its first message and
//!   re-anchored when it resets (jumps back more than `reset_s`, or forward more than
//!   `10 * reset_s` beyond the receive clock's advance).
//! * [`EscAssembler`]: ESC_STATUS parts (four ESCs each, `index` 0/4/8...) joined by
//!   `time_usec`, ESC_TELEMETRY_* groups by arrival; ESC_TELEMETRY (no timestamp) takes the
//!   `time_boot_ms` of the ATTITUDE sent in the same scheduler pass; without a known motor
//!   count the first cycle teaches it the groups (its first vector is skipped).
//!
//! Every arithmetic step is written in the order of the original Python implementation, so
//! the times are bit-identical to it (tested against a copy of it, `tests/tlog_reference.py`).

use std::collections::VecDeque;

use crate::error::AssemblerError;

/// Jump of a sender clock that counts as a reset, seconds.
pub const CLOCK_RESET_S: f64 = 1.0;
/// ATTITUDE messages more than this older than the newest belong to an earlier burst, seconds.
pub const BURST_S: f64 = 0.002;
/// Largest receive delay of an ESC_TELEMETRY after its ATTITUDE taken as sender time, seconds.
pub const PAIR_S: f64 = 0.0005;
/// Default age limit of an ATTITUDE used as the clock of an ESC_TELEMETRY, seconds.
pub const DEFAULT_MAX_CLOCK_AGE_S: f64 = 0.05;
/// ATTITUDE times remembered for pairing.
const BOOT_QUEUE: usize = 8;
/// Most motors.
pub const MAX_MOTORS: usize = 64;

/// Maps one sender clock onto a continuous clock anchored to receive time.
#[derive(Debug, Clone, PartialEq)]
pub struct SenderClock {
    reset_s: f64,
    offset: Option<f64>,
    last_sender: f64,
    last_recv: f64,
    last_out: f64,
    resets: u64,
}

impl SenderClock {
    /// A clock that re-anchors on jumps of `reset_s` (see the module doc).
    pub fn new(reset_s: f64) -> Self {
        Self {
            reset_s,
            offset: None,
            last_sender: 0.0,
            last_recv: 0.0,
            last_out: 0.0,
            resets: 0,
        }
    }

    /// Re-anchorings so far.
    pub fn resets(&self) -> u64 {
        self.resets
    }

    /// The continuous time of a message stamped `sender_s` and received at `recv_s`.
    pub fn map(&mut self, sender_s: f64, recv_s: f64) -> f64 {
        let offset = match self.offset {
            None => recv_s - sender_s,
            Some(offset) => {
                let d_sender = sender_s - self.last_sender;
                let d_recv = recv_s - self.last_recv;
                let advance = py_max0(d_recv);
                if d_sender < -self.reset_s || d_sender > advance + self.reset_s * 10.0 {
                    self.resets += 1;
                    self.last_out + advance - sender_s
                } else {
                    offset
                }
            }
        };
        self.offset = Some(offset);
        self.last_sender = sender_s;
        self.last_recv = recv_s;
        let out = sender_s + offset;
        self.last_out = out;
        out
    }
}

/// Python's `max(x, 0.0)` (returns `x` unless `0.0 > x`; NaN stays NaN).
fn py_max0(x: f64) -> f64 {
    if 0.0 > x {
        0.0
    } else {
        x
    }
}

/// The key that tells ESC_STATUS parts of one vector apart (`time_usec`, else receive time).
#[derive(Debug, Clone, Copy, PartialEq)]
enum Key {
    None,
    Usec(u64),
    Recv(f64),
}

impl Key {
    /// Python's `!=` between the keys (an int and a float compare by value).
    fn differs(self, other: Key) -> bool {
        match (self, other) {
            (Key::None, Key::None) => false,
            (Key::Usec(a), Key::Usec(b)) => a != b,
            (Key::Recv(a), Key::Recv(b)) => a != b,
            (Key::Usec(u), Key::Recv(f)) | (Key::Recv(f), Key::Usec(u)) => {
                !(f.fract() == 0.0
                    && (0.0..18_446_744_073_709_551_616.0).contains(&f)
                    && f as u64 == u)
            }
            _ => true,
        }
    }
}

/// The kind of ESC stream a vector came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EscSource {
    /// PX4's ESC_STATUS (#291).
    EscStatus,
    /// ArduPilot's ESC_TELEMETRY_1_TO_4 / 5_TO_8 / 9_TO_12.
    EscTelemetry,
}

impl EscSource {
    /// The name used in reader metadata.
    pub fn name(self) -> &'static str {
        match self {
            EscSource::EscStatus => "ESC_STATUS",
            EscSource::EscTelemetry => "ESC_TELEMETRY",
        }
    }
}

#[derive(Debug, Clone, PartialEq)]
struct Pending {
    key: Key,
    /// (first ESC index, four speeds), in arrival order; at most one entry per index.
    groups: Vec<(u8, [f64; 4])>,
    t: f64,
}

impl Pending {
    fn new() -> Self {
        Self {
            key: Key::None,
            groups: Vec::new(),
            t: 0.0,
        }
    }
    fn get(&self, index: u8) -> Option<&[f64; 4]> {
        self.groups
            .iter()
            .find(|(i, _)| *i == index)
            .map(|(_, v)| v)
    }
    fn set(&mut self, index: u8, rpm: [f64; 4]) {
        match self.groups.iter_mut().find(|(i, _)| *i == index) {
            Some(slot) => slot.1 = rpm,
            None => self.groups.push((index, rpm)),
        }
    }
}

/// A completed rotor-speed vector.
#[derive(Debug, Clone, PartialEq)]
pub struct RotorVector {
    /// Sender time on the continuous clock, seconds.
    pub t_s: f64,
    /// Speeds in ESC order (`n_motors` of them, or four per learned group).
    pub rpm: Vec<f64>,
}

/// Assembles full rotor-speed vectors from ESC messages (see the module doc).
#[derive(Debug, Clone, PartialEq)]
pub struct EscAssembler {
    n_motors: Option<usize>,
    max_clock_age_s: f64,
    groups: Option<Vec<u8>>,
    pending: Pending,
    usec_clock: SenderClock,
    boot_clock: SenderClock,
    boot_last: Option<(f64, f64)>, // (mapped time, receive time)
    boot_queue: VecDeque<(f64, f64)>,
    source: Option<EscSource>,
    emitted: u64,
    incomplete: u64,
    receive_time_rows: u64,
    extrapolated_rows: u64,
}

impl EscAssembler {
    /// `n_motors`: when known (e.g. from the HEARTBEAT's MAV_TYPE) vectors have that length;
    /// when None the groups are learned from the first cycle. `max_clock_age_s`: how old an
    /// ATTITUDE may be to serve as the clock of an ESC_TELEMETRY.
    pub fn new(n_motors: Option<usize>, max_clock_age_s: f64) -> Result<Self, AssemblerError> {
        Self::with_count(
            n_motors.map(|n| i64::try_from(n).unwrap_or(i64::MAX)),
            max_clock_age_s,
        )
    }

    /// [`EscAssembler::new`] with a signed motor count (as it comes from Python).
    pub fn with_count(n_motors: Option<i64>, max_clock_age_s: f64) -> Result<Self, AssemblerError> {
        let n_motors = match n_motors {
            Some(n) => Some(usize::try_from(n).map_err(|_| AssemblerError::MotorCount(n))?),
            None => None,
        };
        if let Some(n) = n_motors {
            if !(1..=MAX_MOTORS).contains(&n) {
                return Err(AssemblerError::MotorCount(
                    i64::try_from(n).unwrap_or(i64::MAX),
                ));
            }
        }
        if !(max_clock_age_s.is_finite() && max_clock_age_s >= 0.0) {
            return Err(AssemblerError::ClockAge(max_clock_age_s));
        }
        Ok(Self {
            n_motors,
            max_clock_age_s,
            // at most 64 motors: group starts 0..=60 fit in u8
            groups: n_motors.map(|n| (0..n).step_by(4).map(|g| g as u8).collect()),
            pending: Pending::new(),
            usec_clock: SenderClock::new(CLOCK_RESET_S),
            boot_clock: SenderClock::new(CLOCK_RESET_S),
            boot_last: None,
            boot_queue: VecDeque::with_capacity(BOOT_QUEUE),
            source: None,
            emitted: 0,
            incomplete: 0,
            receive_time_rows: 0,
            extrapolated_rows: 0,
        })
    }

    /// The motor count given at construction.
    pub fn n_motors(&self) -> Option<usize> {
        self.n_motors
    }
    /// The ATTITUDE age limit.
    pub fn max_clock_age_s(&self) -> f64 {
        self.max_clock_age_s
    }
    /// First-ESC index of each group (known after the first cycle).
    pub fn groups(&self) -> Option<&[u8]> {
        self.groups.as_deref()
    }
    /// The ESC stream in use (the first one seen; another kind is ignored).
    pub fn source(&self) -> Option<EscSource> {
        self.source
    }
    /// Vectors completed.
    pub fn emitted(&self) -> u64 {
        self.emitted
    }
    /// Vectors dropped incomplete.
    pub fn incomplete(&self) -> u64 {
        self.incomplete
    }
    /// Messages timed by their receive time (no sender time available).
    pub fn receive_time_rows(&self) -> u64 {
        self.receive_time_rows
    }
    /// ESC_TELEMETRY timed by the last ATTITUDE extrapolated by receive time.
    pub fn extrapolated_rows(&self) -> u64 {
        self.extrapolated_rows
    }
    /// Re-anchorings of the `time_usec` clock.
    pub fn usec_clock_resets(&self) -> u64 {
        self.usec_clock.resets()
    }
    /// Re-anchorings of the `time_boot_ms` clock.
    pub fn boot_clock_resets(&self) -> u64 {
        self.boot_clock.resets()
    }

    /// Maps a `time_boot_ms` message (ATTITUDE) onto the continuous clock and remembers it
    /// as a clock for the ESC_TELEMETRY of the same pass.
    pub fn attitude(&mut self, time_boot_ms: u32, recv_s: f64) -> f64 {
        let t = self.boot_clock.map(f64::from(time_boot_ms) * 1e-3, recv_s);
        if self.boot_queue.len() == BOOT_QUEUE {
            self.boot_queue.pop_front();
        }
        self.boot_queue.push_back((t, recv_s));
        t
    }

    /// Sender time of an ESC_TELEMETRY (which carries none): the oldest unused ATTITUDE of
    /// the latest burst plus at most [`PAIR_S`], else the last used one extrapolated by
    /// receive time, else the receive time itself.
    fn esc_telemetry_time(&mut self, recv_s: f64) -> f64 {
        let q = &mut self.boot_queue;
        if let Some(&(_, newest)) = q.back() {
            while q.front().is_some_and(|f| f.1 < newest - BURST_S) {
                q.pop_front();
            }
        }
        if let Some(&(t0, r0)) = q.front() {
            let age = recv_s - r0;
            if 0.0 <= age && age <= self.max_clock_age_s {
                q.pop_front();
                self.boot_last = Some((t0, r0));
                let delay = recv_s - r0;
                return t0 + if PAIR_S < delay { PAIR_S } else { delay };
            }
        }
        q.clear();
        if let Some((t0, r0)) = self.boot_last {
            let age = recv_s - r0;
            if 0.0 <= age && age <= self.max_clock_age_s {
                self.extrapolated_rows += 1;
                return t0 + (recv_s - r0);
            }
        }
        self.receive_time_rows += 1;
        recv_s
    }

    /// Feeds an ESC_STATUS part; returns a completed vector or None.
    pub fn esc_status(
        &mut self,
        index: u8,
        time_usec: u64,
        rpm: [f64; 4],
        recv_s: f64,
    ) -> Option<RotorVector> {
        let (t, key) = if time_usec > 0 {
            (
                self.usec_clock.map(time_usec as f64 * 1e-6, recv_s),
                Key::Usec(time_usec),
            )
        } else {
            self.receive_time_rows += 1;
            (recv_s, Key::Recv(recv_s))
        };
        self.add(EscSource::EscStatus, i64::from(index), rpm, t, key)
    }

    /// Feeds an ESC_TELEMETRY group whose first ESC is `first` (0, 4, 8).
    pub fn esc_telemetry(&mut self, first: u8, rpm: [f64; 4], recv_s: f64) -> Option<RotorVector> {
        let t = self.esc_telemetry_time(recv_s);
        self.add(EscSource::EscTelemetry, i64::from(first), rpm, t, Key::None)
    }

    fn add(
        &mut self,
        source: EscSource,
        index: i64,
        rpm: [f64; 4],
        t: f64,
        key: Key,
    ) -> Option<RotorVector> {
        match self.source {
            None => self.source = Some(source),
            Some(s) if s != source => return None, // a second ESC stream of another kind
            Some(_) => {}
        }
        if index % 4 != 0 || !(0..=60).contains(&index) {
            return None;
        }
        let index = index as u8; // 0..=60
        let p = &self.pending;
        let new_vector = !p.groups.is_empty()
            && (p.get(index).is_some() || (key != Key::None && key.differs(p.key)));
        if new_vector {
            match self.groups {
                // learning: the first cycle defines the groups
                None => {
                    let mut g: Vec<u8> = self.pending.groups.iter().map(|(i, _)| *i).collect();
                    g.sort_unstable();
                    self.groups = Some(g);
                }
                Some(_) => self.incomplete += 1,
            }
            self.pending = Pending::new();
        }
        let p = &mut self.pending;
        p.key = key;
        p.set(index, rpm);
        p.t = t;
        let groups = self.groups.as_ref()?;
        if !groups.iter().all(|g| p.get(*g).is_some()) {
            return None;
        }
        let mut vec = Vec::with_capacity(groups.len() * 4);
        for g in groups {
            if let Some(v) = p.get(*g) {
                vec.extend_from_slice(v);
            }
        }
        vec.truncate(self.n_motors.unwrap_or(vec.len()));
        let t_s = p.t;
        self.pending = Pending::new();
        self.emitted += 1;
        Some(RotorVector { t_s, rpm: vec })
    }
}
