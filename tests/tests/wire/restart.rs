//! Starts, stops and restarts: no start before a path is uploaded; the
//! TCP node keeps its state across connections, and a host that comes
//! back (a reconnection, a restart numbering from 0) is heard after its
//! start, in every mode.

use std::io::{Read, Write};
use std::net::{TcpListener, TcpStream};
use std::time::{Duration, Instant};

use infeat::protocol::message::{
    command_flags, id, identity_flags, HostMessage, Mode, NackCode, NodeConfig, NodeMessage,
    StateEstimate, UploadKind,
};
use infeat_sim::wire::link::{describe_over, HostLink, Received};
use infeat_tests::fixtures::{node_without_path, path_bytes, upload_line};

fn estimate(x: f32, v: f32) -> StateEstimate {
    StateEstimate {
        stamp_us: 0,
        pose: [x, 0.0, 0.0],
        twist: [v, 0.0],
        std: None,
    }
}

fn nack_of(rx: &[Received]) -> Option<NackCode> {
    rx.iter().find_map(|r| match r.msg {
        NodeMessage::Nack(n) => Some(n.code),
        _ => None,
    })
}

fn acked(rx: &[Received], of: u8) -> bool {
    rx.iter()
        .any(|r| matches!(r.msg, NodeMessage::Ack(a) if a.id == of))
}

/// A node with no path uploaded refuses a start (code 13) and says so in
/// its description; once a path is uploaded it starts.
#[test]
fn no_start_before_a_path_is_uploaded() {
    let mut node = node_without_path();
    let mut link = HostLink::new();
    let send = |node: &mut infeat_tests::fixtures::TestNode, f: &[u8]| {
        let mut out = Vec::new();
        node.receive(f, &mut || 0, &mut |b: &[u8]| out.extend_from_slice(b));
        out
    };
    let start = link.frame(&HostMessage::Mode(Mode::Start));
    let rx = link.receive(&send(&mut node, &start));
    assert_eq!(nack_of(&rx), Some(NackCode::NoPath), "{rx:?}");
    assert_eq!(node.mode(), Mode::Stop);
    assert_eq!(node.identity().flags & identity_flags::PATH, 0);
    // Estimates get the stop, never a plan.
    let state = link.frame(&HostMessage::State(estimate(0.0, 0.0)));
    let rx = link.receive(&send(&mut node, &state));
    assert!(rx.iter().any(|r| matches!(r.msg,
        NodeMessage::Command(c) if c.v == 0.0 && c.flags & command_flags::STEP_MODE_MASK == 2)));
    assert_eq!(node.stats().steps, 0);
    upload_line(&mut node);
    assert_ne!(node.identity().flags & identity_flags::PATH, 0);
    let start = link.frame(&HostMessage::Mode(Mode::Start));
    assert!(acked(&link.receive(&send(&mut node, &start)), id::MODE));
}

/// The host's end of one TCP connection.
struct Host {
    stream: TcpStream,
    link: HostLink,
}

impl Host {
    fn connect(addr: &str) -> Self {
        let stream = TcpStream::connect(addr).expect("connect");
        stream.set_nodelay(true).expect("nodelay");
        Host {
            stream,
            link: HostLink::new(),
        }
    }

    /// Sends `msg` and collects what comes back within `wait`.
    fn send(&mut self, msg: &HostMessage<'_>, wait: Duration) -> Vec<Received> {
        let f = self.link.frame(msg);
        self.stream.write_all(&f).expect("write");
        self.collect(wait)
    }

    fn collect(&mut self, wait: Duration) -> Vec<Received> {
        let deadline = Instant::now() + wait;
        let mut out = Vec::new();
        let mut buf = [0u8; 4096];
        while Instant::now() < deadline {
            self.stream
                .set_read_timeout(Some(Duration::from_millis(20)))
                .expect("timeout");
            if let Ok(n) = self.stream.read(&mut buf) {
                out.extend(self.link.receive(&buf[..n]));
            }
        }
        out
    }

    /// Sends `msg` until the node answers it with an ack or a nack.
    fn request(&mut self, msg: &HostMessage<'_>) -> Vec<Received> {
        let f = self.link.frame(msg);
        self.stream.write_all(&f).expect("write");
        let deadline = Instant::now() + Duration::from_secs(10);
        let mut out = Vec::new();
        let mut buf = [0u8; 4096];
        while Instant::now() < deadline {
            self.stream
                .set_read_timeout(Some(Duration::from_millis(20)))
                .expect("timeout");
            if let Ok(n) = self.stream.read(&mut buf) {
                out.extend(self.link.receive(&buf[..n]));
            }
            if out
                .iter()
                .any(|r| matches!(r.msg, NodeMessage::Ack(_) | NodeMessage::Nack(_)))
            {
                break;
            }
        }
        out
    }
}

fn commands(rx: &[Received]) -> Vec<infeat::protocol::message::CommandMsg> {
    rx.iter()
        .filter_map(|r| match r.msg {
            NodeMessage::Command(c) => Some(c),
            _ => None,
        })
        .collect()
}

/// `infeat-sim node` keeps its state across connections: the path, the
/// configuration and the uptime of the first connection are there in the
/// second. The first host vanished while driving, so the watchdog stopped
/// the robot meanwhile; the second host, numbering from 0 again, is heard
/// at once (its estimates get the watchdog's stop) and one start drives.
#[test]
fn the_tcp_node_keeps_its_state_and_hears_a_reconnected_host() {
    let listener = TcpListener::bind("127.0.0.1:0").expect("bind");
    let addr = listener.local_addr().expect("address").to_string();
    let server = std::thread::spawn(move || {
        infeat_sim::wire::node_server::serve_on(listener, None, Some(2))
    });

    let mut first = Host::connect(&addr);
    let points = [[0.0, 0.0], [30.0, 0.0]];
    let frames = first.link.upload(UploadKind::Path, &path_bytes(&points));
    for f in frames {
        first.stream.write_all(&f).expect("write");
    }
    let rx = first.collect(Duration::from_millis(300));
    assert!(acked(&rx, id::UPLOAD_COMMIT), "{rx:?}");
    let mut d = describe_over(&mut first.stream, Duration::from_secs(5)).expect("description");
    let changed = NodeConfig {
        latency_samples: 0,
        ..d.current
    };
    assert!(acked(
        &first.request(&HostMessage::Config(changed)),
        id::CONFIG
    ));
    assert!(acked(
        &first.request(&HostMessage::Mode(Mode::Start)),
        id::MODE
    ));
    for k in 0..5 {
        let rx = first.send(
            &HostMessage::State(estimate(0.1 * k as f32, 0.2)),
            Duration::from_millis(100),
        );
        assert_eq!(commands(&rx).len(), 1, "{rx:?}");
    }
    drop(first);
    // Gone for longer than the watchdog's 300 ms.
    std::thread::sleep(Duration::from_millis(600));

    let mut second = Host::connect(&addr);
    d = describe_over(&mut second.stream, Duration::from_secs(5)).expect("description");
    assert_eq!(d.current, changed, "the configuration is kept");
    assert_ne!(
        d.identity.flags & identity_flags::PATH,
        0,
        "the path is kept"
    );
    assert_eq!(d.identity.mode, Mode::Start.code(), "mode kept: start");
    // Heard at once: the stop, flagged as the watchdog's.
    let rx = second.send(
        &HostMessage::State(estimate(0.5, 0.0)),
        Duration::from_millis(150),
    );
    // (The watchdog may still be ramping down: its own commands come too.)
    let c = commands(&rx);
    assert!(!c.is_empty(), "{rx:?}");
    assert!(c.iter().all(|c| c.flags & command_flags::WATCHDOG != 0));
    // One start, and the next estimate is planned for.
    assert!(acked(
        &second.request(&HostMessage::Mode(Mode::Start)),
        id::MODE
    ));
    let rx = second.send(
        &HostMessage::State(estimate(0.5, 0.0)),
        Duration::from_millis(150),
    );
    let c = commands(&rx);
    assert_eq!(c.len(), 1, "{rx:?}");
    assert_eq!(c[0].flags & command_flags::WATCHDOG, 0);
    assert_ne!(
        c[0].flags & command_flags::STEP_MODE_MASK,
        2,
        "not the stop"
    );
    // The heartbeat's uptime runs on from the first connection.
    let beat = second
        .collect(Duration::from_millis(1100))
        .into_iter()
        .find_map(|r| match r.msg {
            NodeMessage::Heartbeat(h) => Some(h),
            _ => None,
        })
        .expect("a heartbeat within a second");
    assert!(beat.uptime_ms >= 1000, "uptime {} ms", beat.uptime_ms);
    drop(second);
    server.join().expect("server thread").expect("server");
}
