//! The CAN frames of `docs/infeat.dbc` (classic CAN 2.0, 11-bit ids, at
//! most 8 bytes): scaled integer signals, little-endian (Intel).
//!
//! [`MESSAGES`] restates the database as data, and every frame is packed
//! and unpacked from it alone; the test suite checks the table against the
//! `.dbc` file, signal by signal, and decodes the encoder's frames with the
//! Python `cantools` library, so the file stays the single definition.
//!
//! A value outside a signal's range saturates; a NaN is sent as the most
//! negative raw value of a signed, scaled signal, which means *not
//! available* (the node then treats the estimate as missing) and which no
//! finite value is given (it saturates one step above).

pub use super::can_frame::{
    CanFrame, MessageSpec, Signal, COMMAND, HOST_HEARTBEAT, MESSAGES, MODE, NODE_ACK,
    NODE_HEARTBEAT, NODE_TRANSFER_DATA, NODE_TRANSFER_START, STATE_POSE, STATE_TWIST, TELEMETRY,
    TELEMETRY_PATH, TRANSFER_DATA, TRANSFER_START,
};
use super::can_transfer::{encode_node_transfer, TransferInput, TransferReceiver};
use super::message::{
    CommandMsg, HostHeartbeat, Mode, NackCode, NodeHeartbeat, NodeMessage, StateEstimate, Telemetry,
};

/// The two frames of a state estimate (the time stamp and the standard
/// deviations do not travel on CAN). The heading is wrapped to `(−π, π]`
/// first: an estimator that counts turns would saturate the signal after
/// half of one (the signal's range is ±3.2767 rad), and the robot would
/// never finish a course with a full turn in it.
pub fn encode_state(s: &StateEstimate, seq: u16) -> [CanFrame; 2] {
    let f = f64::from;
    let theta = crate::scalar::wrap_angle(f(s.pose[2]));
    [
        STATE_POSE.encode(&[f(s.pose[0]), f(s.pose[1])]),
        STATE_TWIST.encode(&[theta, f(s.twist[0]), f(s.twist[1]), f64::from(seq)]),
    ]
}

/// The `MODE` frame of a mode request.
pub fn encode_mode(mode: Mode) -> CanFrame {
    MODE.encode(&[f64::from(mode.code())])
}

/// The command frame. Speed and turn rate are rounded toward zero to the
/// signal's 1 mm/s and 1 mrad/s, not to the nearest: a command at a limit
/// (1.599 986 m/s, say) must not arrive beyond it (1.600). Limits that
/// hold zero (as the controlled stop's zero command needs) hold every
/// command so rounded.
pub fn encode_command(c: &CommandMsg) -> CanFrame {
    let toward_zero = |x: f32, s: &Signal| libm::trunc(f64::from(x) / s.scale) * s.scale;
    COMMAND.encode(&[
        toward_zero(c.v, &COMMAND.signals[0]),
        toward_zero(c.omega, &COMMAND.signals[1]),
        f64::from(c.answers),
        f64::from(c.flags),
    ])
}

/// The two telemetry frames (the model probabilities and online weights
/// do not travel on CAN).
pub fn encode_telemetry(t: &Telemetry) -> [CanFrame; 2] {
    [
        TELEMETRY.encode(&[
            f64::from(t.active),
            f64::from(t.solver_status),
            f64::from(t.qp_iterations),
            f64::from(t.step_us),
        ]),
        TELEMETRY_PATH.encode(&[
            f64::from(t.progress),
            f64::from(t.lateral_error),
            f64::from(t.answers),
        ]),
    ]
}

/// The node's heartbeat frame.
pub fn encode_heartbeat(h: &NodeHeartbeat) -> CanFrame {
    NODE_HEARTBEAT.encode(&[
        f64::from(h.uptime_ms),
        f64::from(h.health),
        f64::from(h.mode),
        f64::from(h.version),
    ])
}

/// The CAN frames of the node's `seq`-th message: a command is one,
/// telemetry two, an ack or nack one (`NODE_ACK`, code 0 for an ack), a
/// heartbeat one; the description's messages go as segmented transfers
/// from the node (`NODE_TRANSFER_START`, `NODE_TRANSFER_DATA`), numbered
/// with the low byte of `seq`.
pub fn encode_node_message(msg: &NodeMessage, seq: u16, out: &mut impl FnMut(&CanFrame)) {
    match msg {
        NodeMessage::Command(c) => out(&encode_command(c)),
        NodeMessage::Telemetry(t) => encode_telemetry(t).iter().for_each(out),
        NodeMessage::Ack(a) => out(&NODE_ACK.encode(&[f64::from(a.id), f64::from(a.seq), 0.0])),
        NodeMessage::Nack(n) => {
            out(&NODE_ACK.encode(&[f64::from(n.id), f64::from(n.seq), f64::from(n.code.code())]))
        }
        NodeMessage::Heartbeat(h) => out(&encode_heartbeat(h)),
        NodeMessage::Identity(_) | NodeMessage::Config(_) => {
            // Both fit a transfer's payload: encoding cannot fail.
            let _ = encode_node_transfer(msg, seq.to_le_bytes()[0], out);
        }
    }
}

/// Host messages from CAN frames: a state estimate needs its
/// `STATE_POSE` then its `STATE_TWIST`, which completes it; any other host
/// message comes as a segmented transfer.
#[derive(Debug, Clone)]
pub struct CanReceiver {
    pose: Option<[f64; 2]>,
    transfer: TransferReceiver,
    /// Frames of no host message (unknown id or wrong length).
    pub unknown: u32,
}

impl Default for CanReceiver {
    fn default() -> Self {
        Self::new()
    }
}

/// What a CAN frame gave.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum CanInput {
    /// A complete state estimate and its sequence number.
    State(StateEstimate, u16),
    /// A mode request.
    Mode(Mode),
    /// The host is alive.
    Heartbeat(HostHeartbeat),
    /// A complete segmented transfer: the payload of serial message
    /// `message` is in [`CanReceiver::transfer_payload`].
    Transfer {
        /// The serial message id.
        message: u8,
        /// The transfer id (the `seq` of the answering `NODE_ACK`).
        transfer: u8,
    },
    /// A segmented transfer failed (answered with a nack).
    TransferFailed {
        /// The serial message id, 0 if unknown.
        message: u8,
        /// The transfer id.
        transfer: u8,
        /// Why.
        code: NackCode,
    },
    /// Part of a message; nothing to do yet.
    Partial,
    /// Not a host message (counted).
    Unknown,
}

impl CanReceiver {
    /// Nothing received yet.
    pub const fn new() -> Self {
        CanReceiver {
            pose: None,
            transfer: TransferReceiver::new(),
            unknown: 0,
        }
    }

    /// The payload of the last [`CanInput::Transfer`].
    pub fn transfer_payload(&self) -> &[u8] {
        self.transfer.payload()
    }

    /// Takes one frame.
    pub fn push(&mut self, f: &CanFrame) -> CanInput {
        let narrow = |x: f64| x as f32;
        match self.transfer.push(f) {
            TransferInput::NotTransfer => {}
            TransferInput::Partial => return CanInput::Partial,
            TransferInput::Complete { message, transfer } => {
                return CanInput::Transfer { message, transfer }
            }
            TransferInput::Failed {
                message,
                transfer,
                code,
            } => {
                return CanInput::TransferFailed {
                    message,
                    transfer,
                    code,
                }
            }
        }
        if let Some([x, y]) = STATE_POSE.decode::<2>(f) {
            self.pose = Some([x, y]);
            return CanInput::Partial;
        }
        if let Some([theta, v, omega, seq]) = STATE_TWIST.decode::<4>(f) {
            let Some([x, y]) = self.pose.take() else {
                // A twist without its pose: the estimate is incomplete.
                self.unknown = self.unknown.saturating_add(1);
                return CanInput::Unknown;
            };
            let est = StateEstimate {
                stamp_us: 0,
                pose: [narrow(x), narrow(y), narrow(theta)],
                twist: [narrow(v), narrow(omega)],
                std: None,
            };
            return CanInput::State(est, seq as u16);
        }
        if let Some([m]) = MODE.decode::<1>(f) {
            return match m as u8 {
                0 => CanInput::Mode(Mode::Stop),
                1 => CanInput::Mode(Mode::Start),
                2 => CanInput::Mode(Mode::Hold),
                _ => {
                    self.unknown = self.unknown.saturating_add(1);
                    CanInput::Unknown
                }
            };
        }
        if let Some([ms]) = HOST_HEARTBEAT.decode::<1>(f) {
            return CanInput::Heartbeat(HostHeartbeat {
                uptime_ms: ms as u32,
            });
        }
        self.unknown = self.unknown.saturating_add(1);
        CanInput::Unknown
    }
}
