//! One channel's training tuples: inputs `(v, ω, u)` and target `ξ'`, one
//! per transition of a log.

use infeat::Channel;

use super::log::{Log, Transition};

/// One training tuple of one channel: inputs `(v, ω, u)`, target `ξ'`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ChannelSample {
    /// Forward speed, m/s.
    pub v: f64,
    /// Turn rate, rad/s.
    pub omega: f64,
    /// The channel's command.
    pub command: f64,
    /// The channel's measured rate `ξ'`.
    pub rate: f64,
}

impl ChannelSample {
    /// The forward model's inputs `[v, ω, u]` (paper eq. 20–21).
    pub fn inputs(&self) -> [f64; 3] {
        [self.v, self.omega, self.command]
    }

    /// The channel's own state component `ξ` (the regressor next to the
    /// input feature in eq. 19).
    pub fn own(&self, channel: Channel) -> f64 {
        match channel {
            Channel::Speed => self.v,
            Channel::TurnRate => self.omega,
        }
    }

    /// The channel's tuple of a transition.
    pub fn of(transition: &Transition, channel: Channel) -> Self {
        Self {
            v: transition.twist.v,
            omega: transition.twist.omega,
            command: transition.command.get(channel),
            rate: transition.rate.get(channel),
        }
    }
}

/// All training tuples of one channel.
#[derive(Debug, Clone, PartialEq)]
pub struct ChannelData {
    /// Which channel.
    pub channel: Channel,
    /// The tuples, in time order.
    pub samples: Vec<ChannelSample>,
}

impl ChannelData {
    /// The channel's tuples of the given transitions.
    pub fn from_transitions(transitions: &[Transition], channel: Channel) -> Self {
        Self {
            channel,
            samples: transitions
                .iter()
                .map(|t| ChannelSample::of(t, channel))
                .collect(),
        }
    }

    /// The channel's tuples of every transition of `log`.
    pub fn from_log(log: &Log, channel: Channel) -> Self {
        Self::from_transitions(&log.transitions(), channel)
    }
}
