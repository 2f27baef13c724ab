//! The node's links: the clock it reads, the encoders its messages leave
//! through (one serial frame, or the CAN frames of `docs/infeat.dbc`), and
//! which link a message came on.

use crate::protocol::can::{encode_node_message, CanFrame};
use crate::protocol::message::NodeMessage;
use crate::protocol::serial::encode_frame;
use crate::protocol::{MAX_ENCODED, MAX_PAYLOAD};

/// Microseconds since boot.
pub trait Clock {
    /// Now, µs since boot (monotonic).
    fn now_us(&mut self) -> u64;
}

impl<F: FnMut() -> u64> Clock for F {
    fn now_us(&mut self) -> u64 {
        self()
    }
}

/// Where the node's messages go: a link's encoder.
pub trait Transmit {
    /// Sends `msg`, the node's `seq`-th message.
    fn send(&mut self, seq: u16, msg: &NodeMessage);
}

/// The serial link: each message as one frame (`docs/PROTOCOL.md`) to the
/// byte sink.
#[derive(Debug)]
pub struct Serial<F>(pub F);

impl<F: FnMut(&[u8])> Transmit for Serial<F> {
    fn send(&mut self, seq: u16, msg: &NodeMessage) {
        let mut payload = [0u8; MAX_PAYLOAD];
        let mut frame = [0u8; MAX_ENCODED];
        // Node messages are at most 105 bytes, and a MAX_ENCODED buffer
        // holds any frame: neither can fail.
        let Ok(n) = msg.encode(&mut payload) else {
            return;
        };
        let Some(body) = payload.get(..n) else {
            return;
        };
        let Ok(len) = encode_frame(msg.id(), seq, body, &mut frame) else {
            return;
        };
        if let Some(bytes) = frame.get(..len) {
            (self.0)(bytes);
        }
    }
}

/// The CAN link: each message as its frames of `docs/infeat.dbc`.
#[derive(Debug)]
pub struct Can<F>(pub F);

impl<F: FnMut(&CanFrame)> Transmit for Can<F> {
    fn send(&mut self, seq: u16, msg: &NodeMessage) {
        encode_node_message(msg, seq, &mut self.0);
    }
}

/// A link of the node.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Link {
    /// COBS frames (`docs/PROTOCOL.md`).
    Serial,
    /// CAN frames (`docs/infeat.dbc`).
    Can,
}
