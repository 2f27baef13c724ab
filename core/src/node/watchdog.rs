//! The node's own clockwork, run by polling: the command watchdog, which
//! ramps a silent host's robot to a stop, and the heartbeat with its
//! health flags.

use super::link::{Can, Clock, Serial, Transmit};
use super::setup::Node;
use crate::protocol::can::CanFrame;
use crate::protocol::message::{health, Mode, NodeHeartbeat, NodeMessage};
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
    /// Runs the watchdog and the heartbeat, answering on the serial link;
    /// call it often.
    pub fn poll(&mut self, clock: &mut impl Clock, tx: &mut impl FnMut(&[u8])) {
        self.poll_on(clock, &mut Serial(tx));
    }

    /// [`Node::poll`], answering on the CAN link.
    pub fn poll_can(&mut self, clock: &mut impl Clock, tx: &mut impl FnMut(&CanFrame)) {
        self.poll_on(clock, &mut Can(tx));
    }

    fn poll_on(&mut self, clock: &mut impl Clock, tx: &mut impl Transmit) {
        let now = clock.now_us();
        let dt_us = self.sample_us();
        if self.mode == Mode::Start && !self.watchdog_tripped {
            if let Some((_, at)) = self.last_state {
                let limit = dt_us.saturating_mul(u64::from(self.settings.watchdog_samples));
                if now.saturating_sub(at) > limit {
                    self.watchdog_tripped = true;
                    // The host may come back restarted, numbering afresh.
                    self.newest_state = None;
                    self.stats.watchdog_trips = self.stats.watchdog_trips.saturating_add(1);
                    self.watchdog_stop(now, tx);
                }
            }
        } else if self.watchdog_tripped
            && self.mode == Mode::Start
            && now.saturating_sub(self.last_stop_us) >= dt_us
        {
            // Keep ramping down, one command per sample, until stopped.
            self.watchdog_stop(now, tx);
        }
        // A period of 0 (an unconfigured node's) sends none.
        let period = self.settings.heartbeat_period_us;
        let due = period > 0
            && self
                .last_heartbeat_us
                .is_none_or(|t| now.saturating_sub(t) >= period);
        if due {
            self.last_heartbeat_us = Some(now);
            let hb = NodeHeartbeat {
                uptime_ms: u32::try_from(now / 1000).unwrap_or(u32::MAX),
                health: self.health(now),
                mode: self.mode.code(),
                version: PROTOCOL_VERSION,
            };
            self.link_errors_seen = self.decoder.stats().rejected();
            self.send(&NodeMessage::Heartbeat(hb), tx);
        }
    }

    pub(super) fn sample_us(&self) -> u64 {
        let dt = self.controller.config().smpc.dt.to_f64();
        // A validated dt is finite and positive; at least 1 µs.
        ((dt * 1e6) as u64).max(1)
    }

    fn health(&self, now: u64) -> u8 {
        let mut h = 0;
        if self.watchdog_tripped {
            h |= health::WATCHDOG;
        }
        // Counted from boot before the first host heartbeat: a host that
        // has had no time to send one is not silent.
        let silent = 3 * self.settings.heartbeat_period_us;
        if now.saturating_sub(self.last_host_heartbeat_us.unwrap_or(0)) > silent {
            h |= health::HOST_SILENT;
        }
        if self.decoder.stats().rejected() != self.link_errors_seen {
            h |= health::LINK_ERRORS;
        }
        if self.solver_failed {
            h |= health::SOLVER_FAILED;
        }
        h
    }

    fn watchdog_stop(&mut self, now: u64, tx: &mut impl Transmit) {
        self.last_stop_us = now;
        let last = self.controller.stop_step(None);
        let answers = self.last_state.map_or(0, |(s, _)| s);
        let stopped = last.command.v == T::ZERO && last.command.omega == T::ZERO;
        self.send_command(&last, answers, tx);
        if stopped {
            // Stopped: no more commands until the next start.
            self.last_stop_us = u64::MAX;
        }
    }
}
