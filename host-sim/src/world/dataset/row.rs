//! One logged sample ([`LogRow`]) and the CSV columns it is written in.

use infeat::{Pose, State, Twist};
use serde::{Deserialize, Serialize};

/// The CSV columns, in the order
/// [`Log::write_csv_to`](super::Log::write_csv_to) writes them.
pub const CSV_COLUMNS: [&str; 8] = ["t", "x", "y", "theta", "v", "omega", "v_cmd", "omega_cmd"];

/// One logged sample: the measured state at `t` and the command sent at `t`.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct LogRow {
    /// Time, s.
    pub t: f64,
    /// East, m.
    pub x: f64,
    /// North, m.
    pub y: f64,
    /// Heading, rad.
    pub theta: f64,
    /// Forward speed, m/s.
    pub v: f64,
    /// Turn rate, rad/s.
    pub omega: f64,
    /// Speed command, m/s.
    pub v_cmd: f64,
    /// Turn-rate command, rad/s.
    pub omega_cmd: f64,
}

impl LogRow {
    /// A row from a time, a state and a command.
    pub fn new(t: f64, state: &State<f64>, command: &Twist<f64>) -> Self {
        Self {
            t,
            x: state.pose.x,
            y: state.pose.y,
            theta: state.pose.theta,
            v: state.twist.v,
            omega: state.twist.omega,
            v_cmd: command.v,
            omega_cmd: command.omega,
        }
    }

    /// The measured state.
    pub fn state(&self) -> State<f64> {
        State {
            pose: Pose {
                x: self.x,
                y: self.y,
                theta: self.theta,
            },
            twist: self.twist(),
        }
    }

    /// The measured body velocity `ξ = [v, ω]`.
    pub fn twist(&self) -> Twist<f64> {
        Twist {
            v: self.v,
            omega: self.omega,
        }
    }

    /// The command (`v_cmd`, `ω_cmd`).
    pub fn command(&self) -> Twist<f64> {
        Twist {
            v: self.v_cmd,
            omega: self.omega_cmd,
        }
    }

    /// The values in [`CSV_COLUMNS`] order.
    pub fn values(&self) -> [f64; 8] {
        [
            self.t,
            self.x,
            self.y,
            self.theta,
            self.v,
            self.omega,
            self.v_cmd,
            self.omega_cmd,
        ]
    }

    pub(super) fn from_values(v: [f64; 8]) -> Self {
        let [t, x, y, theta, v, omega, v_cmd, omega_cmd] = v;
        Self {
            t,
            x,
            y,
            theta,
            v,
            omega,
            v_cmd,
            omega_cmd,
        }
    }
}
