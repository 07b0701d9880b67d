//! Activity gate: decides when the vehicle is flying, so that idle, disarmed, spin-up and
//! landing phases (whose high AC1 is no LOC precursor) never reach the detectors.
//!
//! Rule: the flying condition is "armed (or armed unknown)" and "mean |rotor speed| >=
//! idle_speed" (speed rule off when `idle_speed = 0`). The gate becomes active after the
//! condition held for `settle_time_s` and drops at once when it fails. A sample with a
//! non-finite speed leaves the condition as it was (one bad ESC frame must not restart the
//! windows; the detectors see it as NaN).

use serde::{Deserialize, Serialize};

use crate::config::ActivityGateConfig;

/// Gate decision for one sample.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum GateEvent {
    /// Not flying.
    Inactive,
    /// Flying condition holds but has not held for `settle_time_s` yet.
    Settling,
    /// Became active at this sample: restart the windows.
    Activated,
    /// Active.
    Active,
}

/// The gate's state.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ActivityGate {
    config: ActivityGateConfig,
    settle_samples: u64,
    held_for: u64,
    active: bool,
    last_condition: bool,
}

impl ActivityGate {
    /// Gate for a validated config at `rate_hz`.
    pub fn new(config: ActivityGateConfig, rate_hz: f64) -> Self {
        Self {
            config,
            settle_samples: libm::round(config.settle_time_s * rate_hz) as u64,
            held_for: 0,
            active: false,
            last_condition: false,
        }
    }

    /// The configuration.
    pub fn config(&self) -> &ActivityGateConfig {
        &self.config
    }

    /// True when the state is reachable with this config at `rate_hz` (restored snapshots).
    pub fn is_consistent_with(&self, rate_hz: f64) -> bool {
        self.settle_samples == libm::round(self.config.settle_time_s * rate_hz) as u64
            && (self.active || self.held_for <= self.settle_samples)
    }

    /// True while active.
    pub fn is_active(&self) -> bool {
        self.active
    }

    /// Steps with the sample's mean absolute rotor speed and the caller's armed flag.
    pub fn step(&mut self, mean_abs_speed: f64, armed: Option<bool>) -> GateEvent {
        let armed_ok = !(self.config.use_armed_flag && armed == Some(false));
        let speed_ok = if mean_abs_speed.is_finite() {
            self.config.idle_speed <= 0.0 || mean_abs_speed >= self.config.idle_speed
        } else {
            self.last_condition
        };
        let condition = armed_ok && speed_ok;
        self.last_condition = condition;
        if !condition {
            self.active = false;
            self.held_for = 0;
            return GateEvent::Inactive;
        }
        if self.active {
            return GateEvent::Active;
        }
        self.held_for += 1;
        if self.held_for > self.settle_samples {
            self.active = true;
            GateEvent::Activated
        } else {
            GateEvent::Settling
        }
    }

    /// Back to inactive.
    pub fn reset(&mut self) {
        self.held_for = 0;
        self.active = false;
        self.last_condition = false;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn settles_then_drops_at_once() {
        let cfg = ActivityGateConfig {
            idle_speed: 1000.0,
            settle_time_s: 0.01,
            use_armed_flag: true,
        };
        let mut g = ActivityGate::new(cfg, 500.0); // 5 samples to settle
        assert_eq!(g.step(500.0, Some(true)), GateEvent::Inactive);
        for _ in 0..5 {
            assert_eq!(g.step(2000.0, Some(true)), GateEvent::Settling);
        }
        assert_eq!(g.step(2000.0, None), GateEvent::Activated);
        assert_eq!(g.step(f64::NAN, Some(true)), GateEvent::Active); // bad frame holds
        assert_eq!(g.step(2000.0, Some(false)), GateEvent::Inactive); // disarmed
        assert_eq!(g.step(2000.0, Some(true)), GateEvent::Settling);
    }

    #[test]
    fn zero_disables_speed_rule() {
        let cfg = ActivityGateConfig {
            idle_speed: 0.0,
            settle_time_s: 0.0,
            use_armed_flag: false,
        };
        let mut g = ActivityGate::new(cfg, 500.0);
        assert_eq!(g.step(0.0, Some(false)), GateEvent::Activated);
        assert_eq!(g.step(0.0, Some(false)), GateEvent::Active);
    }
}
