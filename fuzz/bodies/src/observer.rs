//! What the node bodies see of the node: every frame it sends, decoded
//! and checked (numbering, finite values, commands within the limits and
//! the per-sample step, telemetry after its command).

use infeat::protocol::can::{
    CanFrame, COMMAND, NODE_ACK, NODE_HEARTBEAT, NODE_TRANSFER_DATA, NODE_TRANSFER_START,
    TELEMETRY, TELEMETRY_PATH,
};
use infeat::protocol::message::{id, Identity, NodeMessage};
use infeat::protocol::serial::{FrameDecoder, FrameError};
use infeat_sim::wire::hil::HostNode;
use infeat_sim::wire::link::NodeTransfers;

use crate::slcan::check_can_frame;

/// What the node sent, as the host reads it.
#[derive(Debug, Default)]
pub(crate) struct Observer {
    decoder: FrameDecoder,
    /// Node messages seen (serial frames and CAN messages).
    pub(crate) messages: u32,
    pub(crate) commands: u32,
    pub(crate) nacks: u32,
    /// The last command `[v, ω]`, when one was sent.
    pub(crate) last_command: Option<[f32; 2]>,
    /// Its quantisation (1e-3 on CAN).
    last_q: f32,
    /// Replies in the order seen: `(id, seq, Some(code))` for a nack.
    pub(crate) replies: Vec<(u8, u16, Option<u8>)>,
    /// Commands and telemetry answering state `seq`: `(commands, telemetry)`.
    answers: Vec<(u16, bool)>,
    /// Watchdog and other commands outside a state's answer.
    heartbeats: u32,
    /// The node's transfers on CAN (its description).
    transfers: NodeTransfers,
}

/// What the node's limits were when it sent a batch of messages.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Limits {
    lo: [f32; 2],
    hi: [f32; 2],
    step: [f32; 2],
}

impl Limits {
    pub(crate) fn of(node: &HostNode) -> Self {
        let c = node.controller().config();
        Limits {
            lo: [c.command_limits[0].lo, c.command_limits[1].lo],
            hi: [c.command_limits[0].hi, c.command_limits[1].hi],
            step: c.command_step,
        }
    }
}

impl Observer {
    /// An observer of a node that has sent `messages` messages already.
    pub(crate) fn after(messages: u32) -> Self {
        Observer {
            messages,
            ..Self::default()
        }
    }

    /// A command `[v, ω]` (quantised by `q` on CAN), checked against the
    /// limits and the step from the last command: the controller's promise
    /// (`core/src/controller.rs`) that every command is within the limits
    /// and within `command_step` of the last one. (Both can hold only if a
    /// change of the limits keeps the last command inside them, which the
    /// controller requires.)
    fn command(&mut self, cmd: [f32; 2], limits: &Limits, q: f32) {
        self.commands += 1;
        for c in 0..2 {
            let x = cmd[c];
            assert!(x.is_finite(), "command {cmd:?} not finite");
            let tol = q + 1e-6 * limits.hi[c].abs().max(limits.lo[c].abs()).max(1.0);
            assert!(
                x >= limits.lo[c] - tol && x <= limits.hi[c] + tol,
                "command {cmd:?} outside the limits {limits:?}"
            );
            if let Some(last) = self.last_command {
                let step = (x - last[c]).abs();
                let slack = q + self.last_q + 1e-5 * last[c].abs().max(1.0);
                assert!(
                    step <= limits.step[c] + slack,
                    "command {cmd:?} after {last:?}: a step of {step} beyond {}",
                    limits.step[c]
                );
            }
        }
        self.last_command = Some(cmd);
        self.last_q = q;
    }

    /// Serial bytes from the node.
    pub(crate) fn serial(&mut self, bytes: &[u8], limits: &Limits) {
        for &b in bytes {
            let Some(result) = self.decoder.push(b) else {
                continue;
            };
            let h = match result {
                Ok(h) => h,
                // The node answers a frame of another protocol version in
                // that version's framing: a nack, numbered as the rest.
                Err(FrameError::Version { id, seq, .. }) if id == id::NACK => {
                    assert_eq!(seq, self.messages as u16, "numbered one by one");
                    self.messages += 1;
                    self.nacks += 1;
                    continue;
                }
                Err(e) => panic!("the node sends valid frames: {e:?}"),
            };
            assert_eq!(
                h.seq, self.messages as u16,
                "the node numbers its messages one by one"
            );
            self.messages += 1;
            let msg = NodeMessage::decode(h.id, self.decoder.payload())
                .expect("the node's payloads parse")
                .expect("the node sends node messages");
            match msg {
                NodeMessage::Command(c) => {
                    self.command([c.v, c.omega], limits, 0.0);
                    self.answers.push((c.answers, false));
                }
                NodeMessage::Telemetry(t) => {
                    for x in [t.progress, t.lateral_error]
                        .iter()
                        .chain(&t.probabilities)
                        .chain(t.weights.iter().flatten())
                        .chain(&t.noise_variance)
                    {
                        assert!(x.is_finite(), "telemetry not finite: {t:?}");
                    }
                    let listed = usize::from(t.models).min(t.probabilities.len());
                    let sum: f32 = t.probabilities[..listed].iter().sum();
                    assert!(
                        t.probabilities[..listed]
                            .iter()
                            .all(|p| (0.0..=1.0).contains(p))
                            && (sum - 1.0).abs() < 1e-3,
                        "probabilities {:?}",
                        t.probabilities
                    );
                    assert!(t.active < t.models, "active {} of {}", t.active, t.models);
                    // Telemetry follows its command.
                    let last = self.answers.last_mut().expect("telemetry after a command");
                    assert_eq!(last.0, t.answers, "telemetry answers its command's state");
                    assert!(!last.1, "one telemetry per command");
                    last.1 = true;
                }
                NodeMessage::Ack(a) => self.replies.push((a.id, a.seq, None)),
                NodeMessage::Nack(n) => {
                    self.nacks += 1;
                    self.replies.push((n.id, n.seq, Some(n.code.code())));
                }
                NodeMessage::Heartbeat(hb) => {
                    self.heartbeats += 1;
                    assert_eq!(hb.version, infeat::protocol::PROTOCOL_VERSION);
                    assert!(hb.mode <= 2, "mode {}", hb.mode);
                }
                NodeMessage::Identity(i) => check_identity(&i),
                NodeMessage::Config(_) => {}
            }
        }
    }

    /// A CAN frame from the node.
    pub(crate) fn can(&mut self, f: &CanFrame, limits: &Limits) {
        check_can_frame(f);
        if let Some([v, w, answers, _flags]) = COMMAND.decode::<4>(f) {
            self.messages += 1;
            // The signals' resolution is 1e-3.
            self.command([v as f32, w as f32], limits, 1e-3);
            self.answers.push((answers as u16, false));
        } else if TELEMETRY.decode::<4>(f).is_some() {
            self.messages += 1;
        } else if let Some([_, err, answers]) = TELEMETRY_PATH.decode::<3>(f) {
            assert!(err.is_finite(), "lateral error on CAN");
            let last = self.answers.last_mut().expect("telemetry after a command");
            assert_eq!(last.0, answers as u16);
            last.1 = true;
        } else if let Some([request, seq, code]) = NODE_ACK.decode::<3>(f) {
            self.messages += 1;
            let code = (code != 0.0).then_some(code as u8);
            if code.is_some() {
                self.nacks += 1;
            }
            self.replies.push((request as u8, seq as u16, code));
        } else if NODE_HEARTBEAT.decode::<4>(f).is_some() {
            self.messages += 1;
            self.heartbeats += 1;
        } else if f.id == NODE_TRANSFER_START.id || f.id == NODE_TRANSFER_DATA.id {
            // A transfer is one message, counted when it is complete.
            match self.transfers.push(f) {
                Some(NodeMessage::Identity(i)) => {
                    self.messages += 1;
                    check_identity(&i);
                }
                Some(NodeMessage::Config(_)) => self.messages += 1,
                Some(other) => panic!("the node sent {other:?} as a transfer"),
                None => {}
            }
        } else {
            panic!("the node sent a frame of no node message: {f:?}");
        }
    }
}

/// A description's identity: this protocol's version, a node that can
/// hold what it says.
fn check_identity(i: &Identity) {
    assert_eq!(i.protocol_version, infeat::protocol::PROTOCOL_VERSION);
    assert!(i.max_waypoints >= 2 && i.max_upload > 0 && i.candidates >= 1);
    assert!(i.speed_limits[0] <= i.speed_limits[1], "{i:?}");
}
