//! The `node_bytes` target: the node fed arbitrary serial bytes, time
//! advancing, polled.

use infeat::protocol::message::{HostMessage, Mode};

use crate::harness::Harness;
use crate::host_side::HostSide;

/// The node fed arbitrary bytes on its serial link, time advancing.
///
/// The input is a sequence of chunks: a control byte (the time to advance,
/// in 10 ms, before the chunk; its top bit: a poll after it) and a length
/// byte, then that many bytes for the node. The start request and a few
/// state estimates are sent first, so that the controller is running when
/// the garbage arrives.
///
/// Checks: every frame the node sends is valid and numbered in order, every
/// payload parses, every command is finite, within the command limits and
/// within `command_step` of the last one, telemetry is finite and follows
/// its command, the configuration always validates, and the node's counts
/// match what it sent.
pub fn node_bytes(data: &[u8]) {
    node_bytes_stats(data);
}

/// [`node_bytes`], returning the node's stats (so that a test can see
/// that an input drove the controller).
pub fn node_bytes_stats(data: &[u8]) -> infeat::node::NodeStats {
    let mut h = Harness::new();
    let mut host = HostSide::default();
    host.send_serial(&mut h, &HostMessage::Mode(Mode::Start));
    for _ in 0..2 {
        h.advance(100_000);
        host.send_state_serial(&mut h, None);
    }
    let mut rest = data;
    while let [control, len, tail @ ..] = rest {
        let n = usize::from(*len).min(tail.len());
        let (chunk, after) = tail.split_at(n);
        h.advance(u64::from(control & 0x7F) * 10_000);
        h.serial(chunk);
        if control & 0x80 != 0 {
            h.advance(0);
        }
        rest = after;
    }
    h.serial(rest);
    h.advance(1_000_000);
    h.check_stats();
    *h.node.stats()
}
