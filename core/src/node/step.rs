//! A state estimate in: dropped if it is not newer than the newest taken,
//! else one controller step (or the controlled stop), answered with the
//! command and telemetry.

use super::link::{Clock, Link, Transmit};
use super::setup::Node;
use crate::protocol::message::{Mode, NodeMessage, StateEstimate};
use crate::{Pose, Scalar, State, Twist};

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
    pub(super) fn on_state(
        &mut self,
        seq: u16,
        s: &StateEstimate,
        link: Link,
        clock: &mut impl Clock,
        tx: &mut impl Transmit,
    ) {
        let t0 = clock.now_us();
        self.stats.states = self.stats.states.saturating_add(1);
        // Stopped or holding, silence for a watchdog's span (a host that
        // restarted meanwhile) forgets the numbering, as the watchdog's trip
        // does while driving. Not while driving: a stuck host replaying its
        // last frame must not feed the watchdog.
        let span = self
            .sample_us()
            .saturating_mul(u64::from(self.settings.watchdog_samples));
        if self.mode != Mode::Start
            && self
                .last_state
                .is_some_and(|(_, at)| t0.saturating_sub(at) > span)
        {
            self.newest_state = None;
        }
        // Not newer than the newest: acting on it would move the robot on
        // an old position (and learn a transition backwards in time), and
        // it must not feed the watchdog either.
        if self
            .newest_state
            .is_some_and(|n| seq.wrapping_sub(n) == 0 || seq.wrapping_sub(n) >= 0x8000)
        {
            self.stats.stale_states = self.stats.stale_states.saturating_add(1);
            return;
        }
        self.newest_state = Some(seq);
        self.last_state = Some((seq, t0));
        // Where the watchdog's and the heartbeat's messages go: the link
        // of the last estimate taken, not of a dropped one.
        self.state_link = link;
        // A standard deviation that is not finite makes the estimate
        // missing, as any field that is not: the controller sees a NaN.
        let std_ok = s.std.is_none_or(|d| d.iter().all(|x| x.is_finite()));
        let of = |v: f32| {
            if std_ok {
                T::of(f64::from(v))
            } else {
                T::of(f64::NAN)
            }
        };
        let state = State {
            pose: Pose {
                x: of(s.pose[0]),
                y: of(s.pose[1]),
                theta: of(s.pose[2]),
            },
            twist: Twist {
                v: of(s.twist[0]),
                omega: of(s.twist[1]),
            },
        };
        let report = if self.mode == Mode::Start && !self.watchdog_tripped {
            self.stats.steps = self.stats.steps.saturating_add(1);
            self.controller.step(&state)
        } else {
            self.controller.stop_step(Some(&state))
        };
        let t1 = clock.now_us();
        self.solver_failed = report.smpc_error.is_some() && report.measurement.is_valid();
        self.send_command(&report, seq, tx);
        if self.settings.telemetry {
            let t = self.telemetry(&report, seq, t1.saturating_sub(t0));
            self.send(&NodeMessage::Telemetry(t), tx);
        }
    }
}
