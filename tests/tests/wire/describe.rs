//! The node's description: asked over serial, CAN or TCP it gives the
//! same identity (versions, the model file and its limits, capacities,
//! flags) and the configuration in use beside the one it booted with.

use std::net::TcpListener;
use std::time::Duration;

use infeat::model_file::{file_len, ScalarKind};
use infeat::node::{model_file_crc, PAPER_UPLOAD_BYTES};
use infeat::protocol::can::CanFrame;
use infeat::protocol::message::{
    id, identity_flags, HostMessage, Mode, NodeConfig, NodeMessage, UploadKind,
};
use infeat::protocol::PROTOCOL_VERSION;
use infeat_sim::wire::hil::{preset_node, HostNode, FIRMWARE_MODELS};
use infeat_sim::wire::link::{describe_over, Description, HostLink, NodeTransfers};
use infeat_tests::fixtures::{constant_model_file, node, path_bytes, TestNode};

/// Asks `node` to describe itself over serial.
fn describe_serial<N>(node: &mut N, link: &mut HostLink) -> (Description, Vec<NodeMessage>)
where
    N: FnMut(&[u8]) -> Vec<u8>,
{
    let out = node(&link.frame(&HostMessage::Describe));
    let msgs: Vec<NodeMessage> = link.receive(&out).into_iter().map(|r| r.msg).collect();
    let d = Description::from_messages(&msgs).expect("a whole description");
    (d, msgs)
}

fn serial_of(node: &mut TestNode) -> impl FnMut(&[u8]) -> Vec<u8> + '_ {
    move |bytes: &[u8]| {
        let mut out = Vec::new();
        node.receive(bytes, &mut || 0, &mut |b: &[u8]| out.extend_from_slice(b));
        out
    }
}

/// Over serial: the identity, then the configuration in use, then the one
/// the node booted with, no ack; the identity holds what the node is.
#[test]
fn the_description_tells_what_the_node_is_and_how_it_is_set() {
    let mut n = node();
    let booted = n.config_message();
    let mut link = HostLink::new();
    let (d, msgs) = describe_serial(&mut serial_of(&mut n), &mut link);
    let ids: Vec<u8> = msgs.iter().map(NodeMessage::id).collect();
    assert_eq!(
        ids,
        [id::IDENTITY, id::CONFIG_REPORT, id::CONFIG_REPORT],
        "three answers, not acked"
    );
    let i = d.identity;
    assert_eq!(i.protocol_version, PROTOCOL_VERSION);
    let version = env!("CARGO_PKG_VERSION");
    assert_eq!(
        i.firmware_version.map(|p| p.to_string()).join("."),
        version,
        "the crate's version by default"
    );
    assert_eq!(i.model_format, infeat::model_file::VERSION);
    assert_eq!(
        (i.max_waypoints, i.max_upload, i.candidates, i.horizon),
        (256, PAPER_UPLOAD_BYTES as u32, 1, 30)
    );
    assert_eq!((i.sample_time, i.max_latency), (0.1, 8));
    assert_eq!(i.mode, Mode::Stop.code());
    let limits = n.controller().config().command_limits;
    assert_eq!(
        i.speed_limits,
        [limits[0].lo as f32, limits[0].hi as f32],
        "the model file's limits"
    );
    assert_eq!(
        i.flags & identity_flags::CONFIGURED,
        identity_flags::CONFIGURED
    );
    assert_eq!(i.flags & identity_flags::KEYED, 0);
    assert_eq!((d.current, d.boot), (booted, booted));

    // A configuration changes the one in use, not the defaults; a path
    // sets the path flag.
    let changed = NodeConfig {
        command_step: [0.1, 0.2],
        latency_samples: 2,
        ..booted
    };
    let acked = serial_of(&mut n)(&link.frame(&HostMessage::Config(changed)));
    assert!(link
        .receive(&acked)
        .iter()
        .any(|r| matches!(r.msg, NodeMessage::Ack(a) if a.id == id::CONFIG)));
    for f in link.upload(UploadKind::Path, &path_bytes(&[[0.0, 0.0], [5.0, 0.0]])) {
        serial_of(&mut n)(&f);
    }
    let (d, _) = describe_serial(&mut serial_of(&mut n), &mut link);
    assert_eq!(d.current, changed);
    assert_eq!(d.boot, booted);
    assert_eq!(
        d.identity.flags & identity_flags::PATH,
        identity_flags::PATH
    );
}

/// The reference node names its model file by the file's own CRC; a model
/// upload names the new one and its limits become the identity's and the
/// defaults'.
#[test]
fn the_description_names_the_model_file_in_use() {
    let mut n: Box<HostNode> = preset_node(FIRMWARE_MODELS).expect("preset node");
    let mut link = HostLink::new();
    let talk = |node: &mut HostNode, bytes: &[u8]| {
        let mut out = Vec::new();
        node.receive(bytes, &mut || 0, &mut |b: &[u8]| out.extend_from_slice(b));
        out
    };
    let out = talk(&mut n, &link.frame(&HostMessage::Describe));
    let msgs: Vec<NodeMessage> = link.receive(&out).into_iter().map(|r| r.msg).collect();
    let d = Description::from_messages(&msgs).expect("description");
    assert_eq!(d.identity.model_crc, model_file_crc(FIRMWARE_MODELS));
    assert_ne!(d.identity.model_crc, 0);
    assert_eq!(d.identity.candidates, 2);
    assert_eq!(
        d.boot.latency_samples,
        infeat::preset::COMMAND_LATENCY,
        "the reference robot's latency"
    );

    let file = constant_model_file(0.25);
    assert_eq!(file.len(), file_len(ScalarKind::F32));
    for f in link.upload(UploadKind::Model, &file) {
        talk(&mut n, &f);
    }
    let out = talk(&mut n, &link.frame(&HostMessage::Describe));
    let msgs: Vec<NodeMessage> = link.receive(&out).into_iter().map(|r| r.msg).collect();
    let d = Description::from_messages(&msgs).expect("description");
    assert_eq!(d.identity.model_crc, model_file_crc(&file));
    assert_eq!(d.identity.speed_limits, [-0.4, 1.4]);
    assert_eq!(d.identity.turn_rate_limits, [-0.9, 0.9]);
    assert_eq!(
        (d.boot.speed_limits, d.current.speed_limits),
        ([-0.4, 1.4], [-0.4, 1.4])
    );
}

/// Over CAN the request is a transfer of no payload; the answer comes as
/// the node's transfers (`NODE_TRANSFER_START`, `NODE_TRANSFER_DATA`), the
/// same description as over serial.
#[test]
fn the_description_travels_over_can() {
    let mut n = node();
    let mut link = HostLink::new();
    let (serial, _) = describe_serial(&mut serial_of(&mut n), &mut link);
    let mut out: Vec<CanFrame> = Vec::new();
    for f in link.transfer(&HostMessage::Describe) {
        n.receive_can(&f, &mut || 0, &mut |g: &CanFrame| out.push(*g));
    }
    assert!(
        out.iter()
            .all(|f| f.id == infeat::protocol::can::NODE_TRANSFER_START.id
                || f.id == infeat::protocol::can::NODE_TRANSFER_DATA.id),
        "only the node's transfers: {out:?}"
    );
    // 42 bytes in 7 segments, 105 in 18, twice; each with its start.
    assert_eq!(out.len(), 3 + 7 + 2 * 18);
    let mut transfers = NodeTransfers::default();
    let msgs: Vec<NodeMessage> = out.iter().filter_map(|f| transfers.push(f)).collect();
    let can = Description::from_messages(&msgs).expect("a whole description");
    assert_eq!(can, serial);
}

/// Behind TCP (`infeat-sim node`), as `infeat-sim node-info` asks.
#[test]
fn the_description_travels_over_tcp() {
    let listener = TcpListener::bind("127.0.0.1:0").expect("bind");
    let addr = listener.local_addr().expect("address");
    let server = std::thread::spawn(move || {
        infeat_sim::wire::node_server::serve_on(listener, None, Some(1))
    });
    let mut stream = std::net::TcpStream::connect(addr).expect("connect");
    let d = describe_over(&mut stream, Duration::from_secs(10)).expect("description");
    drop(stream);
    server.join().expect("server thread").expect("server");
    let reference = preset_node(FIRMWARE_MODELS).expect("preset node");
    assert_eq!(d.identity, reference.identity());
    assert_eq!(d.current, reference.config_message());
    assert_eq!(d.boot, reference.config_message());
}
