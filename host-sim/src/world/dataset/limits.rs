//! The commands the robot accepts.

use infeat::{Channel, Interval};
use serde::{Deserialize, Serialize};

/// The commands the robot accepts, per channel.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CommandLimits {
    /// Lowest speed command, m/s.
    pub v_min: f64,
    /// Highest speed command, m/s.
    pub v_max: f64,
    /// Lowest turn-rate command, rad/s.
    pub omega_min: f64,
    /// Highest turn-rate command, rad/s.
    pub omega_max: f64,
}

impl Default for CommandLimits {
    /// `v_cmd ∈ [−0.5, 1.6]` m/s, `ω_cmd ∈ [−1, 1]` rad/s.
    fn default() -> Self {
        Self {
            v_min: -0.5,
            v_max: 1.6,
            omega_min: -1.0,
            omega_max: 1.0,
        }
    }
}

impl CommandLimits {
    /// The channel's limits as an interval; `None` unless finite and
    /// ordered.
    pub fn interval(&self, channel: Channel) -> Option<Interval<f64>> {
        match channel {
            Channel::Speed => Interval::new(self.v_min, self.v_max),
            Channel::TurnRate => Interval::new(self.omega_min, self.omega_max),
        }
    }
}
