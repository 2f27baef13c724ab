//! The `node_config` target: a `NodeConfig` payload from arbitrary bytes
//! sent to a running node.

use infeat::protocol::message::{id, HostMessage, Mode, NackCode};
use infeat::protocol::serial::encode_frame;
use infeat::protocol::{MAX_ENCODED, MAX_PAYLOAD};

use crate::harness::{config_applied, preset_config, Harness};
use crate::host_side::HostSide;

/// A `NodeConfig` payload from arbitrary bytes, applied to the node.
///
/// The input is the payload (104 bytes; when the input is shorter the rest
/// comes from the preset configuration, so that mutations of a valid one
/// reach the node's checks).
///
/// Checks: a payload that parses re-encodes to itself; the node's reply is
/// a nack (`BadPayload`) exactly when it does not parse; an acked
/// configuration is the controller's afterwards, a nacked one changed
/// nothing, and the configuration always validates; the node then steps
/// within the limits in force.
pub fn node_config(data: &[u8]) {
    let mut h = Harness::new();
    let mut payload = [0u8; MAX_PAYLOAD];
    let base = preset_config(&h.node);
    let n = HostMessage::Config(base)
        .encode(&mut payload)
        .expect("the preset encodes");
    let bytes: Vec<u8> = if data.len() >= n {
        data.to_vec()
    } else {
        let mut v = payload[..n].to_vec();
        v[..data.len()].copy_from_slice(data);
        v
    };
    let bytes = &bytes[..bytes.len().min(MAX_PAYLOAD)];
    let parsed = HostMessage::decode(id::CONFIG, bytes);
    if let Ok(Some(msg)) = &parsed {
        let mut again = [0u8; MAX_PAYLOAD];
        let k = msg.encode(&mut again).expect("a parsed config encodes");
        assert_eq!(
            &again[..k],
            bytes,
            "a parsed config re-encodes to its bytes"
        );
    }
    let mut frame = [0u8; MAX_ENCODED];
    let mut host = HostSide::default();
    // Running, so that a config arrives while the controller drives.
    host.send_serial(&mut h, &HostMessage::Mode(Mode::Start));
    h.advance(100_000);
    host.send_state_serial(&mut h, None);
    let before = *h.node.controller().config();
    let replies = h.seen.replies.len();
    let len = encode_frame(id::CONFIG, 77, bytes, &mut frame).expect("frames");
    h.serial(&frame[..len]);
    let reply = h.seen.replies[replies..].to_vec();
    assert_eq!(reply.len(), 1, "one reply to a config: {reply:?}");
    let (rid, rseq, code) = reply[0];
    assert_eq!((rid, rseq), (id::CONFIG, 77));
    match (&parsed, code) {
        (Ok(Some(HostMessage::Config(c))), None) => {
            assert!(config_applied(&h.node, c), "an acked config is applied");
        }
        (Ok(Some(_)), Some(code)) => {
            assert_eq!(
                code,
                NackCode::BadConfig.code(),
                "a parsed config is refused as such"
            );
            assert!(
                format!("{:?}", h.node.controller().config()) == format!("{before:?}"),
                "a nacked config changes nothing"
            );
        }
        (Err(_), Some(code)) => assert_eq!(code, NackCode::BadPayload.code()),
        (parsed, code) => panic!("config {parsed:?} answered with {code:?}"),
    }
    h.check_config();
    // Steps under it: within the limits, within the step.
    for _ in 0..3 {
        host.drive(h.seen.last_command, 0.1);
        h.advance(100_000);
        host.send_state_serial(&mut h, None);
    }
    h.advance(2_000_000);
    h.check_stats();
}
