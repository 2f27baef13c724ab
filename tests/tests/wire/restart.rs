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

/// A fixture node on a virtual clock, talked to by host links.
struct Bench {
    node: Box<infeat_tests::fixtures::TestNode>,
    now: u64,
}

impl Bench {
    fn new() -> Self {
        Bench {
            node: infeat_tests::fixtures::node(),
            now: 0,
        }
    }

    fn send(&mut self, link: &mut HostLink, msg: &HostMessage<'_>) -> Vec<Received> {
        let f = link.frame(msg);
        let mut out = Vec::new();
        let now = self.now;
        self.node
            .receive(&f, &mut || now, &mut |b: &[u8]| out.extend_from_slice(b));
        link.receive(&out)
    }

    /// Polls every 10 ms for `us`.
    fn wait(&mut self, us: u64, link: &mut HostLink) -> Vec<Received> {
        let mut heard = Vec::new();
        let end = self.now + us;
        while self.now < end {
            self.now += 10_000;
            let now = self.now;
            let mut out = Vec::new();
            self.node
                .poll(&mut || now, &mut |b: &[u8]| out.extend_from_slice(b));
            heard.extend(link.receive(&out));
        }
        heard
    }

    /// `n` estimates at 10 Hz on the line at `v`, the last command of each.
    fn drive(
        &mut self,
        link: &mut HostLink,
        n: usize,
    ) -> Vec<infeat::protocol::message::CommandMsg> {
        let mut out = Vec::new();
        for k in 0..n {
            let rx = self.send(link, &HostMessage::State(estimate(0.05 * k as f32, 0.5)));
            out.extend(commands(&rx));
            self.now += 100_000;
        }
        out
    }
}

/// Where the node is when the host restarts.
#[derive(Debug, Clone, Copy)]
enum When {
    Stopped,
    Holding,
    Driving,
    AfterWatchdog,
}

/// A host that restarts numbers its frames from 0 again, far below the
/// newest the node took from it. Whatever the node was doing — stopped,
/// holding, driving, or stopped by its watchdog — the restarted host's
/// start is acked and its very next estimate is planned for.
#[test]
fn a_restarted_host_is_heard_after_its_start_in_every_mode() {
    for when in [
        When::Stopped,
        When::Holding,
        When::Driving,
        When::AfterWatchdog,
    ] {
        let mut b = Bench::new();
        let mut old = HostLink::new();
        for _ in 0..1000 {
            old.frame(&HostMessage::Heartbeat(
                infeat::protocol::message::HostHeartbeat { uptime_ms: 0 },
            ));
        }
        assert!(acked(
            &b.send(&mut old, &HostMessage::Mode(Mode::Start)),
            id::MODE
        ));
        assert_eq!(b.drive(&mut old, 10).len(), 10);
        match when {
            When::Stopped => {
                b.send(&mut old, &HostMessage::Mode(Mode::Stop));
            }
            When::Holding => {
                b.send(&mut old, &HostMessage::Mode(Mode::Hold));
            }
            When::Driving => {}
            When::AfterWatchdog => {
                b.wait(500_000, &mut old);
                assert!(b.node.watchdog_tripped());
            }
        }
        let mut fresh = HostLink::new();
        let rx = b.send(&mut fresh, &HostMessage::Mode(Mode::Start));
        assert!(acked(&rx, id::MODE), "{when:?}: {rx:?}");
        let seq = fresh.next_seq();
        let rx = b.send(&mut fresh, &HostMessage::State(estimate(0.5, 0.5)));
        let c = commands(&rx);
        assert_eq!(c.len(), 1, "{when:?}: heard at once: {rx:?}");
        assert_eq!(c[0].answers, seq);
        assert_eq!(c[0].flags & command_flags::WATCHDOG, 0, "{when:?}");
        assert_ne!(
            c[0].flags & command_flags::STEP_MODE_MASK,
            2,
            "{when:?}: planned, not the stop"
        );
    }
}

/// After a watchdog trip, one start recovers however long the host was
/// silent: the watchdog counts from the start, so the host has a whole
/// span for its first estimate; and it trips again if none comes.
#[test]
fn a_watchdog_trip_is_recovered_by_one_start() {
    let mut b = Bench::new();
    let mut host = HostLink::new();
    assert!(acked(
        &b.send(&mut host, &HostMessage::Mode(Mode::Start)),
        id::MODE
    ));
    b.drive(&mut host, 20);
    b.wait(2_000_000, &mut host);
    assert!(b.node.watchdog_tripped());
    assert_eq!(b.node.stats().watchdog_trips, 1);
    // Two seconds later, one start; the next estimate comes 200 ms after.
    assert!(acked(
        &b.send(&mut host, &HostMessage::Mode(Mode::Start)),
        id::MODE
    ));
    let heard = b.wait(200_000, &mut host);
    assert!(commands(&heard).is_empty(), "no watchdog ramp: {heard:?}");
    assert!(!b.node.watchdog_tripped());
    let c = b.drive(&mut host, 10);
    assert_eq!(c.len(), 10);
    assert!(c.iter().all(|c| c.flags & command_flags::WATCHDOG == 0));
    assert!(c.last().expect("commands").v > 0.0, "driving again");
    assert_eq!(b.node.stats().watchdog_trips, 1);
    // A start and no estimate: the watchdog trips a span after the start.
    b.wait(1_000_000, &mut host);
    assert!(b.node.watchdog_tripped());
    assert!(acked(
        &b.send(&mut host, &HostMessage::Mode(Mode::Start)),
        id::MODE
    ));
    b.wait(250_000, &mut host);
    assert!(!b.node.watchdog_tripped(), "a whole span from the start");
    b.wait(100_000, &mut host);
    assert!(b.node.watchdog_tripped(), "and no more");
}

/// The reference node (the firmware's models, both candidates learning)
/// with a 40 m line uploaded, on a virtual clock.
struct Lap {
    node: Box<infeat_sim::wire::hil::HostNode>,
    link: HostLink,
    now: u64,
}

impl Lap {
    fn new() -> Self {
        let mut node = infeat_sim::wire::hil::preset_node(infeat_sim::wire::hil::FIRMWARE_MODELS)
            .expect("preset node");
        let mut link = HostLink::new();
        for f in link.upload(UploadKind::Path, &path_bytes(&[[0.0, 0.0], [40.0, 0.0]])) {
            node.receive(&f, &mut || 0, &mut |_: &[u8]| {});
        }
        assert!(node.has_path());
        Lap { node, link, now: 0 }
    }

    fn send(&mut self, msg: &HostMessage<'_>) -> Vec<Received> {
        let f = self.link.frame(msg);
        let mut out = Vec::new();
        let now = self.now;
        self.node
            .receive(&f, &mut || now, &mut |b: &[u8]| out.extend_from_slice(b));
        self.link.receive(&out)
    }

    /// One sample: the estimate of `s`, the command and telemetry.
    fn sample(
        &mut self,
        s: &infeat::State<f64>,
    ) -> (
        infeat::protocol::message::CommandMsg,
        infeat::protocol::message::Telemetry,
    ) {
        let e = StateEstimate {
            stamp_us: self.now,
            pose: [s.pose.x as f32, s.pose.y as f32, s.pose.theta as f32],
            twist: [s.twist.v as f32, s.twist.omega as f32],
            std: None,
        };
        let rx = self.send(&HostMessage::State(e));
        self.now += 100_000;
        let c = commands(&rx)[0];
        let t = rx
            .iter()
            .find_map(|r| match r.msg {
                NodeMessage::Telemetry(t) => Some(t),
                _ => None,
            })
            .expect("telemetry");
        (c, t)
    }
}

/// Learning does not go on while stopped. After a lap and a stop, one node
/// is sent 10 s of estimates while stopped (a robot pushed about, noisy),
/// its twin is sent none; after a start, both plan the next lap alike, to
/// the bit, from the online models and the selection the first lap ended
/// with.
#[test]
fn estimates_while_stopped_leave_the_next_lap_unchanged() {
    let plant = infeat_tests::fixtures::plant();
    let mut a = Lap::new();
    assert!(acked(&a.send(&HostMessage::Mode(Mode::Start)), id::MODE));
    let mut s = infeat::State::default();
    let mut last = None;
    for _ in 0..60 {
        let (c, t) = a.sample(&s);
        s = plant.step(&s, [f64::from(c.v), f64::from(c.omega)]);
        last = Some(t);
    }
    let lap_end = last.expect("telemetry");
    assert!(a.send(&HostMessage::Mode(Mode::Stop)).len() == 1);
    // The stop ramp, down to rest.
    for _ in 0..20 {
        let (c, _) = a.sample(&s);
        s = plant.step(&s, [f64::from(c.v), f64::from(c.omega)]);
    }
    assert_eq!(a.sample(&s).0.v, 0.0, "stopped");
    let mut b = Lap {
        node: a.node.clone(),
        link: HostLink::new(),
        now: a.now,
    };
    // B's host numbers on from A's.
    while b.link.next_seq() != a.link.next_seq() {
        let _ = b.link.frame(&HostMessage::Describe);
    }
    // B: 10 s of estimates while stopped, the robot pushed about.
    let mut rng = infeat_tests::Rng::new(11);
    for k in 0..100 {
        let mut pushed = s;
        pushed.pose.x += 0.3 * rng.symmetric();
        pushed.pose.y += 0.2 * rng.symmetric();
        pushed.twist.v = 0.4 * rng.symmetric() + 0.01 * f64::from(k % 3);
        pushed.twist.omega = 0.3 * rng.symmetric();
        let (c, t) = b.sample(&pushed);
        assert_eq!(c.v, 0.0, "answered with the stop");
        assert_eq!(
            (t.weights, t.probabilities),
            (lap_end.weights, lap_end.probabilities),
            "nothing learned while stopped"
        );
    }
    // A: the same 10 s, silent.
    a.now = b.now;
    for n in [&mut *a.node, &mut *b.node] {
        let now = a.now;
        n.poll(&mut || now, &mut |_: &[u8]| {});
    }
    assert!(acked(&a.send(&HostMessage::Mode(Mode::Start)), id::MODE));
    assert!(acked(&b.send(&HostMessage::Mode(Mode::Start)), id::MODE));
    let mut first = true;
    for k in 0..40 {
        let (ca, ta) = a.sample(&s);
        let (cb, tb) = b.sample(&s);
        assert_eq!(
            (ca.v, ca.omega, ca.flags),
            (cb.v, cb.omega, cb.flags),
            "sample {k} of the next lap"
        );
        assert_eq!(
            (ta.weights, ta.noise_variance, ta.probabilities, ta.active),
            (tb.weights, tb.noise_variance, tb.probabilities, tb.active),
            "sample {k}"
        );
        if first {
            // The first plan is made from the models the lap ended with.
            assert_eq!(
                (ta.weights, ta.noise_variance, ta.probabilities),
                (
                    lap_end.weights,
                    lap_end.noise_variance,
                    lap_end.probabilities
                )
            );
            first = false;
        }
        s = plant.step(&s, [f64::from(ca.v), f64::from(ca.omega)]);
    }
    assert!(s.twist.v > 0.3, "the second lap drives: {s:?}");
}
