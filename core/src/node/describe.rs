//! The node's answer to a describe request: its identity (versions, the
//! model file in use, its limits and the node's capacities), then the
//! configuration in use and the one it booted with.

use super::link::Transmit;
use super::setup::Node;
use super::upload::limits_f32;
use crate::controller::MAX_COMMAND_LATENCY;
use crate::protocol::message::{identity_flags, ConfigReport, ConfigWhich, Identity, NodeMessage};
use crate::protocol::PROTOCOL_VERSION;
use crate::Scalar;

impl<
        T: Scalar,
        const M: usize,
        const W: usize,
        const H: usize,
        const Z: usize,
        const C: usize,
        const P: usize,
        const U: usize,
        const L: usize,
    > Node<T, M, W, H, Z, C, P, U, L>
{
    /// Who the node is and what it holds (the description's first
    /// message).
    pub fn identity(&self) -> Identity {
        let f = |x: T| x.to_f64() as f32;
        let [v, w] = self.trained_limits;
        let mut flags = 0;
        if self.has_path() {
            flags |= identity_flags::PATH;
        }
        if self.auth.is_keyed() {
            flags |= identity_flags::KEYED;
        }
        if self.controller.is_configured() {
            flags |= identity_flags::CONFIGURED;
        }
        Identity {
            protocol_version: PROTOCOL_VERSION,
            firmware_version: self.settings.firmware_version,
            model_format: crate::model_file::VERSION,
            model_crc: self.model_crc,
            speed_limits: limits_f32(&v),
            turn_rate_limits: limits_f32(&w),
            max_waypoints: u16::try_from(P).unwrap_or(u16::MAX),
            max_upload: u32::try_from(U).unwrap_or(u32::MAX),
            candidates: u8::try_from(M).unwrap_or(u8::MAX),
            horizon: u16::try_from(H).unwrap_or(u16::MAX),
            sample_time: f(self.controller.config().smpc.dt),
            max_latency: MAX_COMMAND_LATENCY as u8,
            flags,
            mode: self.mode.code(),
        }
    }

    /// Answers a describe request: the identity, then the configuration in
    /// use and the one the node booted with.
    pub(super) fn describe(&mut self, tx: &mut impl Transmit) {
        let identity = self.identity();
        self.send(&NodeMessage::Identity(identity), tx);
        let current = ConfigReport {
            which: ConfigWhich::Current,
            config: self.config_message(),
        };
        self.send(&NodeMessage::Config(current), tx);
        let boot = ConfigReport {
            which: ConfigWhich::Boot,
            config: self.boot_config,
        };
        self.send(&NodeMessage::Config(boot), tx);
    }
}
