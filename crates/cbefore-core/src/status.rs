//! The monitor's states and the reasons attached to them: stable names and `u8` codes, the one
//! definition that the bindings, the CLI, the event log and the daemon's HEARTBEAT
//! `custom_mode` use (docs/algorithm.md section 7 has the tables).
//!
//! Codes are a wire contract: a new state or reason gets the next free code, existing codes
//! never change meaning.

use serde::{Deserialize, Serialize};

/// What the monitor says about the current sample.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[repr(u8)]
pub enum MonitorState {
    /// The activity gate says the vehicle is not flying (idle, disarmed, settling).
    Inactive = 0,
    /// Active, but the windows are still filling after (re)activation or a restart.
    WarmingUp = 1,
    /// All detectors report; no forecast.
    Nominal = 2,
    /// A time-to-LOC forecast is issued.
    Forecast = 3,
    /// The LOC-sensitive (largest) window detects LOC now.
    Loc = 4,
    /// Input unusable at this sample, or a detector lost its output; [`Reason`] says which.
    Degraded = 5,
    /// Advisory, not a LOC warning: a sustained motor-saturated oscillation with the attitude
    /// bounded ([`crate::oscillation`]). It replaces `nominal`, `forecast` and `loc` while it
    /// lasts; no time to LOC is issued.
    Oscillation = 6,
}

/// Every state, indexed by its code.
pub const STATES: [MonitorState; 7] = [
    MonitorState::Inactive,
    MonitorState::WarmingUp,
    MonitorState::Nominal,
    MonitorState::Forecast,
    MonitorState::Loc,
    MonitorState::Degraded,
    MonitorState::Oscillation,
];

impl MonitorState {
    /// Lower-case name (`inactive`, `warming_up`, `nominal`, `forecast`, `loc`, `degraded`,
    /// `oscillation`).
    pub fn name(self) -> &'static str {
        match self {
            MonitorState::Inactive => "inactive",
            MonitorState::WarmingUp => "warming_up",
            MonitorState::Nominal => "nominal",
            MonitorState::Forecast => "forecast",
            MonitorState::Loc => "loc",
            MonitorState::Degraded => "degraded",
            MonitorState::Oscillation => "oscillation",
        }
    }

    /// The stable `u8` code.
    pub fn code(self) -> u8 {
        self as u8
    }

    /// From the `u8` code.
    pub fn from_code(c: u8) -> Option<Self> {
        STATES.get(usize::from(c)).copied()
    }

    /// True for the states that carry a LOC warning (`forecast`, `loc`); the `oscillation`
    /// advisory is not one.
    pub fn is_warning(self) -> bool {
        matches!(self, MonitorState::Forecast | MonitorState::Loc)
    }
}

/// Why the monitor is in its state. [`Reason::None`] exactly for `nominal`, `forecast`, `loc`
/// and `oscillation`; every other state has one of the others, so a degraded state always says why.
///
/// The first group comes from [`crate::Monitor::step`] (one uniform-rate sample), the second
/// from the input stream ([`crate::StreamMonitor::status`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[repr(u8)]
pub enum Reason {
    /// The state needs no explanation (`nominal`, `forecast`, `loc`, `oscillation`).
    None = 0,
    /// `inactive`: the caller's armed flag says disarmed (and the gate honours it).
    Disarmed = 1,
    /// `inactive`: mean |rotor speed| is below the gate's `idle_speed`.
    Idle = 2,
    /// `inactive`: flying, waiting `settle_time_s` before the windows (re)start.
    Settling = 3,
    /// `warming_up`: the windows are filling after (re)activation.
    Filling = 4,
    /// `degraded`: a rotor speed of this sample is non-finite, or was within a detector window
    /// that lost its output (bare [`crate::Monitor`]; the stream drops such rows).
    NonFiniteInput = 5,
    /// `degraded` / `warming_up`: an indicator is undefined because its rotor-speed difference
    /// has zero variance over the indicator's window (flat or quantised rotor speeds, e.g.
    /// identical motor commands in a still hover), now or within the detector window that
    /// lost its output.
    FlatSignal = 6,
    /// `degraded`: a detector window holds too few finite indicator values for an output.
    DetectorLost = 7,
    /// `degraded` / `warming_up`: every rotor speed is exactly 0 while the gate is open
    /// (armed or armed unknown), or `inactive`: the caller's flag says armed and every rotor
    /// speed is exactly 0 (the idle-speed gate alone would say `idle`). Either way the vehicle
    /// is not monitored.
    RotorsStopped = 8,
    /// `degraded` (stream): no sample for longer than `max_gap_s`; the windows restart.
    Gap = 9,
    /// `degraded` (stream): telemetry arrives slower than the profile needs; nothing is fed
    /// to the monitor (never upsampled).
    TooSlow = 10,
    /// `degraded` (stream): rows arrive, but too many have unusable rotor speeds (non-finite
    /// or negative; they are dropped) for the monitor to be fed.
    InvalidInput = 11,
    /// `inactive` (stream or fresh monitor): nothing received yet.
    NoData = 12,
}

/// Every reason, indexed by its code.
pub const REASONS: [Reason; 13] = [
    Reason::None,
    Reason::Disarmed,
    Reason::Idle,
    Reason::Settling,
    Reason::Filling,
    Reason::NonFiniteInput,
    Reason::FlatSignal,
    Reason::DetectorLost,
    Reason::RotorsStopped,
    Reason::Gap,
    Reason::TooSlow,
    Reason::InvalidInput,
    Reason::NoData,
];

impl Reason {
    /// Stable lower-case name (`none`, `disarmed`, ..., `no_data`).
    pub fn name(self) -> &'static str {
        match self {
            Reason::None => "none",
            Reason::Disarmed => "disarmed",
            Reason::Idle => "idle",
            Reason::Settling => "settling",
            Reason::Filling => "filling",
            Reason::NonFiniteInput => "non_finite_input",
            Reason::FlatSignal => "flat_signal",
            Reason::DetectorLost => "detector_lost",
            Reason::RotorsStopped => "rotors_stopped",
            Reason::Gap => "gap",
            Reason::TooSlow => "too_slow",
            Reason::InvalidInput => "invalid_input",
            Reason::NoData => "no_data",
        }
    }

    /// One line for people (reports, logs; the daemon writes its own short texts).
    pub fn description(self) -> &'static str {
        match self {
            Reason::None => "no reason needed",
            Reason::Disarmed => "disarmed",
            Reason::Idle => "rotor speed below the idle speed",
            Reason::Settling => "flying, settling before the windows start",
            Reason::Filling => "windows filling",
            Reason::NonFiniteInput => "non-finite rotor speed",
            Reason::FlatSignal => {
                "rotor-speed difference flat or quantised: its indicator is undefined"
            }
            Reason::DetectorLost => "a detector window has too few valid values",
            Reason::RotorsStopped => "armed but every rotor speed is 0: not monitored",
            Reason::Gap => "telemetry gap: windows restart",
            Reason::TooSlow => "telemetry too slow for the profile: not monitored",
            Reason::InvalidInput => "rotor speeds unusable (non-finite or negative): not monitored",
            Reason::NoData => "no telemetry yet",
        }
    }

    /// The stable `u8` code.
    pub fn code(self) -> u8 {
        self as u8
    }

    /// From the `u8` code.
    pub fn from_code(c: u8) -> Option<Self> {
        REASONS.get(usize::from(c)).copied()
    }
}

/// A state with its reason.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Status {
    /// The state.
    pub state: MonitorState,
    /// Why (see [`Reason`]).
    pub reason: Reason,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn codes_are_indices_and_round_trip() {
        for (i, s) in STATES.iter().enumerate() {
            assert_eq!(usize::from(s.code()), i);
            assert_eq!(MonitorState::from_code(s.code()), Some(*s));
        }
        for (i, r) in REASONS.iter().enumerate() {
            assert_eq!(usize::from(r.code()), i);
            assert_eq!(Reason::from_code(r.code()), Some(*r));
        }
        assert_eq!(MonitorState::from_code(7), None);
        assert_eq!(Reason::from_code(13), None);
    }

    #[test]
    fn wire_codes_are_pinned() {
        // The daemon sends the state code as HEARTBEAT custom_mode: never renumber.
        let names: alloc::vec::Vec<&str> = STATES.iter().map(|s| s.name()).collect();
        assert_eq!(
            names,
            [
                "inactive",
                "warming_up",
                "nominal",
                "forecast",
                "loc",
                "degraded",
                "oscillation"
            ]
        );
        assert_eq!(Reason::FlatSignal.code(), 6);
        assert_eq!(Reason::RotorsStopped.code(), 8);
        assert_eq!(Reason::NoData.code(), 12);
    }
}
