//! Motor layouts: which ESC index sits where on the frame and which way it spins, and the
//! rolling / pitching / yawing rotor-speed differences (paper eq. 2) they define.
//!
//! General form (covers hexa/octo frames): motor `j` at body position `(x_j` forward,
//! `y_j` right`)` with spin `s_j` (+1 clockwise, -1 counter-clockwise seen from above):
//! `u_p = sum_j -sign(y_j) w_j`, `u_q = sum_j sign(x_j) w_j`, `u_r = sum_j s_j w_j`.
//! For Betaflight Quad-X this is the paper's eq. 2 exactly. The collective `u_t` is the mean
//! rotor speed of all motors (a symmetric oscillation, e.g. a resonance flyaway, shows there
//! and cancels in the differences). There is deliberately no default
//! layout: PX4/ArduPilot and Betaflight number Quad-X motors differently, and feeding one
//! order into the other's formula turns the roll signal into a yaw signal.

use alloc::string::{String, ToString};
use alloc::vec::Vec;
use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};

/// Rotation direction of a propeller seen from above.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Spin {
    /// Clockwise (the paper's `S_r = +1`).
    Cw,
    /// Counter-clockwise (`S_r = -1`).
    Ccw,
}

impl Spin {
    fn sign(self) -> f64 {
        match self {
            Spin::Cw => 1.0,
            Spin::Ccw => -1.0,
        }
    }
}

/// One motor of a layout.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Motor {
    /// Forward position (any unit; only the sign is used).
    pub x: f64,
    /// Rightward position (any unit; only the sign is used).
    pub y: f64,
    /// Propeller spin.
    pub spin: Spin,
}

/// The three rotor-speed differences and the collective of one sample, in the input's unit.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct AxisSignals {
    /// Rolling difference `u_p`.
    pub roll: f64,
    /// Pitching difference `u_q`.
    pub pitch: f64,
    /// Yawing difference `u_r`.
    pub yaw: f64,
    /// Collective `u_t`: mean rotor speed of all motors.
    pub collective: f64,
}

/// Which rotor-speed difference an early-warning signal is built from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Axis {
    /// `u_p`.
    #[serde(rename = "u_p")]
    Roll,
    /// `u_q`.
    #[serde(rename = "u_q")]
    Pitch,
    /// `u_r`.
    #[serde(rename = "u_r")]
    Yaw,
    /// `u_t`: the collective (mean rotor speed), not a difference.
    #[serde(rename = "u_t")]
    Collective,
}

impl Axis {
    /// Every axis, in [`Axis::NAMES`] order.
    pub const ALL: [Axis; 4] = [Axis::Roll, Axis::Pitch, Axis::Yaw, Axis::Collective];
    /// The names of [`Axis::ALL`].
    pub const NAMES: [&'static str; 4] = ["u_p", "u_q", "u_r", "u_t"];

    /// The paper's name of the signal (`u_p`, `u_q`, `u_r`; `u_t` for the collective).
    pub fn name(self) -> &'static str {
        match self {
            Axis::Roll => "u_p",
            Axis::Pitch => "u_q",
            Axis::Yaw => "u_r",
            Axis::Collective => "u_t",
        }
    }

    /// Parses `u_p`/`roll`, `u_q`/`pitch`, `u_r`/`yaw`, `u_t`/`collective`.
    pub fn from_name(name: &str) -> Result<Self> {
        match name {
            "u_p" | "roll" => Ok(Axis::Roll),
            "u_q" | "pitch" => Ok(Axis::Pitch),
            "u_r" | "yaw" => Ok(Axis::Yaw),
            "u_t" | "collective" => Ok(Axis::Collective),
            _ => Err(Error::UnknownName {
                kind: "signal",
                name: name.to_string(),
                known: Self::NAMES.join(", "),
            }),
        }
    }

    /// Picks this axis out of a sample's signals.
    pub fn pick(self, s: &AxisSignals) -> f64 {
        match self {
            Axis::Roll => s.roll,
            Axis::Pitch => s.pitch,
            Axis::Yaw => s.yaw,
            Axis::Collective => s.collective,
        }
    }
}

/// Names of the built-in layouts, accepted by [`MotorLayout::builtin`].
pub const BUILTIN_LAYOUTS: &[&str] = &[
    "betaflight-quadx",
    "px4-quadx",
    "ardupilot-quadx",
    "ardupilot-quadplus",
    "px4-hexax",
    "ardupilot-hexax",
];

/// A named motor geometry; ESC index `j` (0-based) is `motors[j]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "LayoutSerde", into = "LayoutSerde")]
pub struct MotorLayout {
    name: String,
    motors: Vec<Motor>,
    // Per-motor weights of (u_p, u_q, u_r), derived from the geometry once.
    weights: Vec<[f64; 3]>,
}

#[derive(Serialize, Deserialize)]
struct LayoutSerde {
    name: String,
    motors: Vec<Motor>,
}

impl TryFrom<LayoutSerde> for MotorLayout {
    type Error = Error;
    fn try_from(v: LayoutSerde) -> Result<Self> {
        MotorLayout::new(&v.name, v.motors)
    }
}

impl From<MotorLayout> for LayoutSerde {
    fn from(v: MotorLayout) -> Self {
        LayoutSerde {
            name: v.name,
            motors: v.motors,
        }
    }
}

fn sign(v: f64) -> f64 {
    if v > 0.0 {
        1.0
    } else if v < 0.0 {
        -1.0
    } else {
        0.0
    }
}

fn motor_at_angle(deg_from_front_clockwise: f64, spin: Spin) -> Motor {
    let a = deg_from_front_clockwise.to_radians();
    // Round so that motors on an axis (e.g. 90 deg) get an exact 0 coordinate.
    let round = |v: f64| libm::round(v * 1e9) / 1e9;
    Motor {
        x: round(libm::cos(a)),
        y: round(libm::sin(a)),
        spin,
    }
}

impl MotorLayout {
    /// A generic layout from motor positions and spins.
    ///
    /// Errors when there are fewer than 2 motors, a position is non-finite, or the geometry
    /// cannot sense an axis (u_p, u_q or u_r without motors of both signs).
    pub fn new(name: &str, motors: Vec<Motor>) -> Result<Self> {
        if motors.len() < 2 {
            return Err(crate::error::invalid(
                "layout.motors",
                motors.len(),
                "at least 2 motors",
            ));
        }
        if motors.iter().any(|m| !m.x.is_finite() || !m.y.is_finite()) {
            return Err(crate::error::invalid(
                "layout.motors",
                "non-finite position",
                "finite x, y",
            ));
        }
        let weights: Vec<[f64; 3]> = motors
            .iter()
            .map(|m| [-sign(m.y), sign(m.x), m.spin.sign()])
            .collect();
        for (axis, label) in ["u_p", "u_q", "u_r"].iter().enumerate() {
            let pos = weights.iter().any(|w| w[axis] > 0.0);
            let neg = weights.iter().any(|w| w[axis] < 0.0);
            if !(pos && neg) {
                return Err(crate::error::invalid(
                    "layout.motors",
                    alloc::format!("{label} has motors on one side only"),
                    "a geometry with motors on both sides of each axis",
                ));
            }
        }
        Ok(Self {
            name: name.to_string(),
            motors,
            weights,
        })
    }

    /// One of the [`BUILTIN_LAYOUTS`].
    ///
    /// * `betaflight-quadx`: 1 rear-right CW, 2 front-right CCW, 3 rear-left CCW, 4 front-left CW
    ///   (Betaflight "props in" default; the paper's eq. 2 with `S_r,1 = +1`).
    /// * `px4-quadx`, `ardupilot-quadx`: 1 front-right CCW, 2 rear-left CCW, 3 front-left CW,
    ///   4 rear-right CW.
    /// * `ardupilot-quadplus`: ArduPilot's Quad-Plus (`FRAME_CLASS` 1, `FRAME_TYPE` 0, the
    ///   frame of ArduCopter SITL's `--model quad`): 1 right CCW, 2 left CCW, 3 front CW,
    ///   4 rear CW. Each motor's weight on the axis it does not lie across is 0: the front and
    ///   rear motors do not roll, the right and left ones do not pitch.
    /// * `px4-hexax`, `ardupilot-hexax`: 1 right CW, 2 left CCW, 3 front-left CW, 4 rear-right CCW,
    ///   5 front-right CCW, 6 rear-left CW.
    pub fn builtin(name: &str) -> Result<Self> {
        use Spin::{Ccw, Cw};
        let m = |x: f64, y: f64, spin| Motor { x, y, spin };
        let motors = match name {
            "betaflight-quadx" => alloc::vec![
                m(-1.0, 1.0, Cw),
                m(1.0, 1.0, Ccw),
                m(-1.0, -1.0, Ccw),
                m(1.0, -1.0, Cw),
            ],
            "px4-quadx" | "ardupilot-quadx" => alloc::vec![
                m(1.0, 1.0, Ccw),
                m(-1.0, -1.0, Ccw),
                m(1.0, -1.0, Cw),
                m(-1.0, 1.0, Cw),
            ],
            // ArduPilot libraries/AP_Motors/AP_MotorsMatrix.cpp, setup_quad_matrix(),
            // case MOTOR_FRAME_TYPE_PLUS: motor angles in degrees clockwise from the nose and
            // yaw factors {90, CCW}, {-90, CCW}, {0, CW}, {180, CW} for motors 1..4
            // (AP_MOTORS_MATRIX_YAW_FACTOR_CCW/_CW name the propeller's spin, as in the X
            // table above: 1 front-right CCW, 2 rear-left CCW, 3 front-left CW, 4 rear-right CW).
            "ardupilot-quadplus" => alloc::vec![
                motor_at_angle(90.0, Ccw),
                motor_at_angle(270.0, Ccw),
                motor_at_angle(0.0, Cw),
                motor_at_angle(180.0, Cw),
            ],
            "px4-hexax" | "ardupilot-hexax" => alloc::vec![
                motor_at_angle(90.0, Cw),
                motor_at_angle(270.0, Ccw),
                motor_at_angle(330.0, Cw),
                motor_at_angle(150.0, Ccw),
                motor_at_angle(30.0, Ccw),
                motor_at_angle(210.0, Cw),
            ],
            _ => {
                return Err(Error::UnknownName {
                    kind: "layout",
                    name: name.to_string(),
                    known: BUILTIN_LAYOUTS.join(", "),
                })
            }
        };
        Self::new(name, motors)
    }

    /// Layout name.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// Motors in ESC order.
    pub fn motors(&self) -> &[Motor] {
        &self.motors
    }

    /// Number of motors.
    pub fn motor_count(&self) -> usize {
        self.motors.len()
    }

    /// Rotor-speed differences and collective of one sample. Non-finite speeds propagate as
    /// NaN.
    pub fn signals(&self, speeds: &[f64]) -> Result<AxisSignals> {
        if speeds.len() != self.motors.len() {
            return Err(Error::MotorCount {
                layout: self.name.clone(),
                expected: self.motors.len(),
                got: speeds.len(),
            });
        }
        let mut s = AxisSignals::default();
        for (w, &v) in self.weights.iter().zip(speeds) {
            // A weight of 0 must not turn an inf speed into NaN-free garbage: 0*inf is NaN,
            // which is the right answer (the sample is unusable).
            s.roll += w[0] * v;
            s.pitch += w[1] * v;
            s.yaw += w[2] * v;
            s.collective += v;
        }
        s.collective /= speeds.len() as f64;
        Ok(s)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn betaflight_matches_paper_eq2() {
        let l = MotorLayout::builtin("betaflight-quadx").unwrap();
        let w = [1.0, 10.0, 100.0, 1000.0];
        let s = l.signals(&w).unwrap();
        // u_p = (w3 + w4) - (w1 + w2); u_q = (w2 + w4) - (w1 + w3); u_r = +[(w1 + w4) - (w2 + w3)]
        assert_eq!(s.roll, (100.0 + 1000.0) - (1.0 + 10.0));
        assert_eq!(s.pitch, (10.0 + 1000.0) - (1.0 + 100.0));
        assert_eq!(s.yaw, (1.0 + 1000.0) - (10.0 + 100.0));
        assert_eq!(s.collective, 1111.0 / 4.0);
        for (a, n) in Axis::ALL.iter().zip(Axis::NAMES) {
            assert_eq!(Axis::from_name(n), Ok(*a));
            assert_eq!(a.name(), n);
        }
        assert_eq!(Axis::from_name("collective"), Ok(Axis::Collective));
        assert_eq!(Axis::Collective.pick(&s), s.collective);
    }

    #[test]
    fn px4_order_is_a_permutation_of_betaflight() {
        // PX4 1=FR, 2=RL, 3=FL, 4=RR; Betaflight 1=RR, 2=FR, 3=RL, 4=FL.
        let bf = MotorLayout::builtin("betaflight-quadx").unwrap();
        let px4 = MotorLayout::builtin("px4-quadx").unwrap();
        let (rr, fr, rl, fl) = (3.0, 5.0, 11.0, 17.0);
        let a = bf.signals(&[rr, fr, rl, fl]).unwrap();
        let b = px4.signals(&[fr, rl, fl, rr]).unwrap();
        assert_eq!(a, b);
    }

    #[test]
    fn hexa_senses_all_axes_and_right_motor_has_no_pitch() {
        let l = MotorLayout::builtin("px4-hexax").unwrap();
        let s = l.signals(&[1.0, 0.0, 0.0, 0.0, 0.0, 0.0]).unwrap();
        assert_eq!(s.pitch, 0.0);
        assert_eq!(s.roll, -1.0);
        assert_eq!(s.yaw, 1.0);
        let hover = l.signals(&[7.0; 6]).unwrap();
        assert_eq!((hover.roll, hover.pitch, hover.yaw), (0.0, 0.0, 0.0));
    }

    #[test]
    fn ardupilot_quadplus_matches_hand_table() {
        // Hand-computed from the Quad-Plus picture (1 right CCW, 2 left CCW, 3 front CW,
        // 4 rear CW): u_p = w2 - w1 (left minus right, as for Quad-X), u_q = w3 - w4
        // (front minus rear), u_r = (w3 + w4) - (w1 + w2) (CW minus CCW).
        let l = MotorLayout::builtin("ardupilot-quadplus").unwrap();
        let table: [([f64; 4], [f64; 3]); 6] = [
            ([1.0, 0.0, 0.0, 0.0], [-1.0, 0.0, -1.0]),
            ([0.0, 1.0, 0.0, 0.0], [1.0, 0.0, -1.0]),
            ([0.0, 0.0, 1.0, 0.0], [0.0, 1.0, 1.0]),
            ([0.0, 0.0, 0.0, 1.0], [0.0, -1.0, 1.0]),
            ([1.0, 10.0, 100.0, 1000.0], [9.0, -900.0, 1089.0]),
            ([5000.0; 4], [0.0, 0.0, 0.0]),
        ];
        for (w, [p, q, r]) in table {
            let s = l.signals(&w).unwrap();
            assert_eq!((s.roll, s.pitch, s.yaw), (p, q, r), "speeds {w:?}");
        }
        let pos: Vec<(f64, f64, Spin)> = l.motors().iter().map(|m| (m.x, m.y, m.spin)).collect();
        assert_eq!(
            pos,
            alloc::vec![
                (0.0, 1.0, Spin::Ccw),
                (0.0, -1.0, Spin::Ccw),
                (1.0, 0.0, Spin::Cw),
                (-1.0, 0.0, Spin::Cw)
            ]
        );
    }

    #[test]
    fn quadplus_is_not_quadx() {
        // The same speeds read with the X layout mix roll with pitch: motor 3 (front) counts
        // as front-left, so a pure pitch input shows up in u_p.
        let plus = MotorLayout::builtin("ardupilot-quadplus").unwrap();
        let x = MotorLayout::builtin("ardupilot-quadx").unwrap();
        let pitch_up = [0.0, 0.0, 1.0, -1.0];
        assert_eq!(plus.signals(&pitch_up).unwrap().roll, 0.0);
        assert_ne!(x.signals(&pitch_up).unwrap().roll, 0.0);
    }

    #[test]
    fn wrong_motor_count_is_an_error() {
        let l = MotorLayout::builtin("px4-quadx").unwrap();
        assert!(matches!(
            l.signals(&[1.0; 6]),
            Err(Error::MotorCount {
                expected: 4,
                got: 6,
                ..
            })
        ));
    }

    #[test]
    fn unknown_layout_lists_known_ones() {
        let e = MotorLayout::builtin("quad").unwrap_err();
        assert!(alloc::format!("{e}").contains("betaflight-quadx"));
    }

    #[test]
    fn degenerate_geometry_rejected() {
        let m = Motor {
            x: 1.0,
            y: 1.0,
            spin: Spin::Cw,
        };
        assert!(MotorLayout::new("bad", alloc::vec![m, m]).is_err());
    }
}
