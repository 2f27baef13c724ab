//! The node end to end over bytes: it steers the plant exactly as the
//! controller does when linked in, its watchdog ramps the command down when
//! state estimates stop, uploads and configurations are applied whole or
//! not at all, and garbage on the link changes nothing but the counters.

use infeat::controller::StepReport;
use infeat::node::NodeSettings;
use infeat::path::Path;
use infeat::protocol::message::{
    command_flags, id, CommandMsg, HostMessage, Mode, NackCode, NodeConfig, NodeMessage,
    StateEstimate, UploadKind, Variant,
};
use infeat::{Pose, State, Twist};
use infeat_sim::wire::link::{HostLink, Received};

use super::bench::Bench;
use infeat_tests::fixtures::{
    can_acks, config, constant_model_file, controller, identity_candidate, line, node, path_bytes,
    plant, upload_line, Ctrl, TestNode, DT, STOP_RATE,
};
use infeat_tests::Rng;

const DT_US: u64 = 100_000;

impl Bench {
    fn poll(&mut self) -> Vec<Received> {
        let mut out = Vec::new();
        let now = self.now;
        self.node
            .poll(&mut || now, &mut |b: &[u8]| out.extend_from_slice(b));
        self.link.receive(&out)
    }

    fn state(&mut self, s: &State<f64>) -> Vec<Received> {
        self.send(&HostMessage::State(estimate(s, self.now)))
    }
}

fn estimate(s: &State<f64>, now: u64) -> StateEstimate {
    StateEstimate {
        stamp_us: now,
        pose: [s.pose.x as f32, s.pose.y as f32, s.pose.theta as f32],
        twist: [s.twist.v as f32, s.twist.omega as f32],
        std: None,
    }
}

/// The state as the wire carries it.
fn as_f32(s: &State<f64>) -> State<f64> {
    let r = |v: f64| f64::from(v as f32);
    State {
        pose: Pose {
            x: r(s.pose.x),
            y: r(s.pose.y),
            theta: r(s.pose.theta),
        },
        twist: Twist {
            v: r(s.twist.v),
            omega: r(s.twist.omega),
        },
    }
}

fn commands(rx: &[Received]) -> Vec<CommandMsg> {
    rx.iter()
        .filter_map(|r| match r.msg {
            NodeMessage::Command(c) => Some(c),
            _ => None,
        })
        .collect()
}

fn is_ack(rx: &[Received], of: u8) -> bool {
    rx.iter()
        .any(|r| matches!(r.msg, NodeMessage::Ack(a) if a.id == of))
}

fn nack(rx: &[Received]) -> Option<NackCode> {
    rx.iter().find_map(|r| match r.msg {
        NodeMessage::Nack(n) => Some(n.code),
        _ => None,
    })
}

/// Drives the plant for `samples` samples through the node; returns the
/// true states after each command and the commands.
fn drive(
    bench: &mut Bench,
    start: State<f64>,
    samples: usize,
    garbage: Option<&mut Rng>,
) -> (State<f64>, Vec<CommandMsg>) {
    let m = plant();
    let mut s = start;
    let mut out = Vec::new();
    let mut garbage = garbage;
    for _ in 0..samples {
        if let Some(rng) = garbage.as_deref_mut() {
            // Up to 2 000 bytes of line noise, then a delimiter, before
            // every estimate.
            let n = (rng.uniform() * 2000.0) as usize;
            let mut noise: Vec<u8> = (0..n).map(|_| (rng.next_u64() & 0xff) as u8).collect();
            noise.push(0);
            let rx = bench.send_bytes(&noise);
            assert!(commands(&rx).is_empty(), "garbage made a command: {rx:?}");
        }
        let rx = bench.state(&s);
        let c = commands(&rx);
        assert_eq!(c.len(), 1, "one command per estimate: {rx:?}");
        s = m.step(&s, [f64::from(c[0].v), f64::from(c[0].omega)]);
        bench.now += DT_US;
        out.push(c[0]);
    }
    (s, out)
}

/// Through the node and over the wire, the commands are the linked-in
/// controller's commands for the same (f32-rounded) estimates, to the
/// f32 rounding of the command itself, and each answers its estimate.
#[test]
fn the_node_steers_as_the_linked_in_controller() {
    let mut bench = Bench::new();
    assert!(is_ack(
        &bench.send(&HostMessage::Mode(Mode::Start)),
        id::MODE
    ));
    let mut direct = controller();
    let m = plant();
    let mut s = State::default();
    for k in 0..80 {
        let seq = bench.link.next_seq();
        let rx = bench.state(&s);
        let c = commands(&rx);
        assert_eq!(c.len(), 1);
        assert_eq!(c[0].answers, seq);
        let r: StepReport<f64> = direct.step(&as_f32(&s));
        assert_eq!(c[0].v, r.command.v as f32, "sample {k}");
        assert_eq!(c[0].omega, r.command.omega as f32, "sample {k}");
        assert_eq!(c[0].flags & command_flags::STEP_MODE_MASK, 0, "optimal");
        let tele = rx.iter().find_map(|r| match r.msg {
            NodeMessage::Telemetry(t) => Some(t),
            _ => None,
        });
        let t = tele.expect("telemetry follows the command");
        assert_eq!((t.answers, t.models, t.solver_status), (seq, 1, 0));
        s = m.step(&s, [f64::from(c[0].v), f64::from(c[0].omega)]);
        bench.now += DT_US;
    }
    assert!(s.pose.x > 5.0, "it drove: {s:?}");
    assert_eq!(bench.node.stats().steps, 80);
}

/// The watchdog: estimates stop while cruising; after three sample times
/// the node ramps the command to zero at the stop rate, one command per
/// sample, flagged; estimates that come back do not restart it, a start
/// does.
#[test]
fn the_watchdog_ramps_down_when_estimates_stop() {
    let mut bench = Bench::new();
    bench.send(&HostMessage::Mode(Mode::Start));
    let (s, cmds) = drive(&mut bench, State::default(), 60, None);
    let cruise = cmds.last().expect("commands").v;
    assert!(cruise > 0.8, "cruising: {cruise}");
    // Estimates stop. Poll every 10 ms for 3 s.
    let mut ramp = Vec::new();
    let silent_from = bench.now - DT_US;
    for _ in 0..300 {
        bench.now += 10_000;
        for r in bench.poll() {
            if let NodeMessage::Command(c) = r.msg {
                ramp.push((bench.now, c));
            }
        }
    }
    let (first_at, _) = ramp[0];
    assert!(
        first_at - silent_from > 3 * DT_US && first_at - silent_from <= 3 * DT_US + 20_000,
        "the watchdog trips just after three samples: {} µs",
        first_at - silent_from
    );
    let mut last = cruise;
    for (k, (at, c)) in ramp.iter().enumerate() {
        assert!(c.flags & command_flags::WATCHDOG != 0);
        assert_eq!(c.flags & command_flags::STEP_MODE_MASK, 2, "stopping");
        assert!(
            (last - c.v).abs() <= (STOP_RATE[0] * DT) as f32 + 1e-6,
            "ramp step {k}: {last} -> {}",
            c.v
        );
        if k > 0 {
            assert!(at - ramp[k - 1].0 >= DT_US, "one command per sample");
        }
        last = c.v;
    }
    assert_eq!(last, 0.0, "ramped to zero");
    let first_zero = ramp
        .iter()
        .position(|(_, c)| c.v == 0.0 && c.omega == 0.0)
        .expect("a zero command");
    assert_eq!(first_zero, ramp.len() - 1, "no commands once stopped");
    assert!(
        ramp.len() as f32 <= cruise / (STOP_RATE[0] * DT) as f32 + 2.0,
        "{}",
        ramp.len()
    );
    assert_eq!(bench.node.stats().watchdog_trips, 1);
    // Estimates come back: still stopped.
    let c = commands(&bench.state(&s));
    assert_eq!(c[0].v, 0.0);
    assert!(c[0].flags & command_flags::WATCHDOG != 0);
    // A start resumes where the robot is.
    bench.send(&HostMessage::Mode(Mode::Start));
    let (_, again) = drive(&mut bench, s, 20, None);
    assert!(again.iter().all(|c| c.flags & command_flags::WATCHDOG == 0));
    assert!(again.last().expect("commands").v > 0.5, "moving again");
}

/// Stop ramps down and restarts the path on the next start; hold ramps
/// down and resumes.
#[test]
fn stop_restarts_the_path_and_hold_resumes() {
    let mut bench = Bench::new();
    bench.send(&HostMessage::Mode(Mode::Start));
    let (s, _) = drive(&mut bench, State::default(), 50, None);
    let progress = bench.node.controller().progress();
    assert!(progress > 2.0);
    bench.send(&HostMessage::Mode(Mode::Hold));
    let (s, held) = drive(&mut bench, s, 20, None);
    assert_eq!(held.last().expect("commands").v, 0.0, "held: stopped");
    assert!(held
        .iter()
        .all(|c| (c.flags & command_flags::STEP_MODE_MASK) == 2));
    bench.send(&HostMessage::Mode(Mode::Start));
    drive(&mut bench, s, 1, None);
    assert!(
        bench.node.controller().progress() >= progress,
        "hold resumes"
    );
    bench.send(&HostMessage::Mode(Mode::Stop));
    drive(&mut bench, s, 20, None);
    bench.send(&HostMessage::Mode(Mode::Start));
    drive(&mut bench, State::default(), 1, None);
    assert!(
        bench.node.controller().progress() < 1.0,
        "stop restarts the path"
    );
}

/// A path upload with a wrong CRC, or cut off, changes nothing; a valid one
/// replaces the path; a model upload is refused as unsupported.
#[test]
fn path_uploads_are_applied_whole_or_not_at_all() {
    let mut bench = Bench::new();
    let before = bench.node.controller().path().length();
    let points: Vec<[f64; 2]> = (0..=100)
        .map(|i| [i as f64, 0.1 * (i as f64 / 10.0).sin()])
        .collect();
    let data = path_bytes(&points);

    let mut frames = bench.link.upload(UploadKind::Path, &data);
    // Corrupt one byte of one chunk's payload and fix nothing else: the
    // frame's CRC fails, the chunk is missing, the commit is refused.
    let chunk = &mut frames[2];
    chunk[5] ^= 0x10;
    let mut last = Vec::new();
    for f in &frames {
        last = bench.send_bytes(f);
    }
    assert_eq!(nack(&last), Some(NackCode::BadChecksum), "{last:?}");
    assert_eq!(bench.node.controller().path().length(), before);
    assert!(bench.node.decoder_stats().crc + bench.node.decoder_stats().cobs >= 1);

    // Cut off before the commit, then a new upload starts: the old one is dropped.
    let frames = bench.link.upload(UploadKind::Path, &data);
    for f in &frames[..3] {
        bench.send_bytes(f);
    }
    assert_eq!(bench.node.controller().path().length(), before);

    let frames = bench.link.upload(UploadKind::Path, &data);
    for f in &frames {
        last = bench.send_bytes(f);
    }
    assert!(is_ack(&last, id::UPLOAD_COMMIT), "{last:?}");
    let expected = uploaded_length(&points);
    assert_eq!(bench.node.controller().path().length(), expected);

    // A path of one point is refused whole.
    let one = path_bytes(&[[1.0, 1.0]]);
    for f in &bench.link.upload(UploadKind::Path, &one) {
        last = bench.send_bytes(f);
    }
    assert_eq!(nack(&last), Some(NackCode::BadContent));
    assert_eq!(bench.node.controller().path().length(), expected);
}

/// The length of the path through `points` as an upload carries them
/// (`f32` coordinates).
fn uploaded_length(points: &[[f64; 2]]) -> f64 {
    let sent: Vec<[f64; 2]> = points
        .iter()
        .map(|p| [f64::from(p[0] as f32), f64::from(p[1] as f32)])
        .collect();
    Path::<f64, 256>::new(&sent).expect("path").length()
}

/// A model upload replaces the models and the command limits when it is
/// whole and valid; a corrupt or cut-off one changes nothing.
#[test]
fn model_uploads_are_applied_whole_or_not_at_all() {
    use infeat::controller::FeatureRef;
    let mut bench = Bench::new();
    let data = constant_model_file(0.25);
    let identity = |b: &Bench| {
        matches!(
            b.node.controller().candidates()[0].features[0],
            FeatureRef::Identity(_)
        )
    };
    assert!(identity(&bench));

    // A valid frame sequence whose file has a wrong byte: the upload's CRC
    // (over the file) fails at the commit.
    let mut bad = data.clone();
    bad[100] ^= 1;
    let mut frames = bench.link.upload(UploadKind::Model, &data);
    let forged = bench.link.upload(UploadKind::Model, &bad);
    frames[1] = forged[1].clone();
    let mut last = Vec::new();
    for f in &frames {
        last = bench.send_bytes(f);
    }
    assert_eq!(nack(&last), Some(NackCode::BadChecksum), "{last:?}");
    assert!(identity(&bench));

    // A file with the right CRC but not a model file: refused at the commit.
    for f in &bench.link.upload(UploadKind::Model, &bad[..1000]) {
        last = bench.send_bytes(f);
    }
    assert_eq!(nack(&last), Some(NackCode::BadContent));
    assert!(identity(&bench));

    for f in &bench.link.upload(UploadKind::Model, &data) {
        last = bench.send_bytes(f);
    }
    assert!(is_ack(&last, id::UPLOAD_COMMIT), "{last:?}");
    assert!(!identity(&bench), "the learned pair now");
    let limits = bench.node.controller().config().command_limits;
    assert_eq!(
        (limits[0].lo, limits[0].hi),
        (f64::from(-0.4f32), f64::from(1.4f32))
    );
}

fn valid_config() -> NodeConfig {
    let c = config::<1>();
    let w = c.smpc.weights;
    NodeConfig {
        speed_limits: [-0.4, 1.5],
        turn_rate_limits: [-1.0, 1.0],
        command_step: [0.15, 0.3],
        stop_rate: [1.0, 2.0],
        weights: w.to_array().map(|v| v as f32),
        measurement_std: c.measurement_std.map(|v| v as f32),
        innovation_clip: c.innovation_clip as f32,
        anchor_strength: c.anchor_strength as f32,
        stale_after: 4,
        watchdog_samples: 5,
        variant: Variant::Fixed,
        latency_samples: c.command_latency,
    }
}

/// A configuration out of range is refused and changes nothing; a valid
/// one is applied whole.
#[test]
fn configurations_are_validated_and_applied_whole() {
    let mut bench = Bench::new();
    let before = *bench.node.controller().config();
    for bad in [
        NodeConfig {
            speed_limits: [1.0, -1.0],
            ..valid_config()
        },
        NodeConfig {
            command_step: [0.0, 0.3],
            ..valid_config()
        },
        NodeConfig {
            stop_rate: [f32::NAN, 1.0],
            ..valid_config()
        },
        NodeConfig {
            stop_rate: [5.0, 1.0],
            ..valid_config()
        },
        NodeConfig {
            stale_after: 0,
            ..valid_config()
        },
        NodeConfig {
            watchdog_samples: 0,
            ..valid_config()
        },
        NodeConfig {
            weights: [-1.0; 10],
            ..valid_config()
        },
    ] {
        let rx = bench.send(&HostMessage::Config(bad));
        assert_eq!(nack(&rx), Some(NackCode::BadConfig), "{bad:?}");
        assert_eq!(*bench.node.controller().config(), before);
    }
    let rx = bench.send(&HostMessage::Config(valid_config()));
    assert!(is_ack(&rx, id::CONFIG), "{rx:?}");
    let after = bench.node.controller().config();
    assert_eq!(after.command_limits[0].hi, f64::from(1.5f32));
    assert_eq!(after.command_step, [f64::from(0.15f32), f64::from(0.3f32)]);
    assert_eq!(after.stale_after, 4);
    assert!(
        !bench.node.controller().candidates()[0].adapt,
        "variant Fixed"
    );
}

/// A configuration may narrow the models' command limits, never widen
/// them (beyond the trained commands the networks extrapolate), and limits
/// must hold zero (the stop's command) and, while driving, the last
/// command.
#[test]
fn configurations_keep_the_limits_within_the_models_and_the_last_command() {
    let mut bench = Bench::new();
    let trained = bench.node.controller().config().command_limits;
    let (v, w) = (trained[0], trained[1]);
    let before = *bench.node.controller().config();
    for bad in [
        NodeConfig {
            speed_limits: [v.lo as f32, (v.hi + 0.1) as f32],
            ..valid_config()
        },
        NodeConfig {
            turn_rate_limits: [(w.lo - 0.1) as f32, w.hi as f32],
            ..valid_config()
        },
        NodeConfig {
            speed_limits: [0.2, 1.0],
            ..valid_config()
        },
    ] {
        let rx = bench.send(&HostMessage::Config(bad));
        assert_eq!(nack(&rx), Some(NackCode::BadConfig), "{bad:?}");
        assert_eq!(*bench.node.controller().config(), before);
    }
    // Driving at about 1 m/s, limits below the last command are refused,
    // limits that hold it are taken.
    assert!(is_ack(
        &bench.send(&HostMessage::Mode(Mode::Start)),
        id::MODE
    ));
    let (_, sent) = drive(&mut bench, State::default(), 30, None);
    let last = sent.last().expect("commands").v;
    assert!(last > 0.5, "driving: {last}");
    let rx = bench.send(&HostMessage::Config(NodeConfig {
        speed_limits: [-0.4, last - 0.1],
        ..valid_config()
    }));
    assert_eq!(nack(&rx), Some(NackCode::BadConfig));
    let rx = bench.send(&HostMessage::Config(NodeConfig {
        speed_limits: [-0.4, last + 0.01],
        ..valid_config()
    }));
    assert!(is_ack(&rx, id::CONFIG), "{rx:?}");
}

/// A duplicated estimate, and one overtaken by a newer one, are dropped
/// unanswered and counted; they do not feed the watchdog; a start forgets
/// the numbering, for a host that restarted.
#[test]
fn stale_estimates_are_dropped_unanswered() {
    let mut bench = Bench::new();
    assert!(is_ack(
        &bench.send(&HostMessage::Mode(Mode::Start)),
        id::MODE
    ));
    let s = State::default();
    let old = bench
        .link
        .frame(&HostMessage::State(estimate(&s, bench.now)));
    let newer = bench
        .link
        .frame(&HostMessage::State(estimate(&s, bench.now)));
    assert_eq!(commands(&bench.send_bytes(&newer)).len(), 1);
    // The same frame again, then the older one it overtook.
    assert!(commands(&bench.send_bytes(&newer)).is_empty());
    assert!(commands(&bench.send_bytes(&old)).is_empty());
    assert_eq!(bench.node.stats().stale_states, 2);
    assert_eq!(bench.node.stats().steps, 1);
    // Replayed stale frames do not keep the watchdog quiet.
    for _ in 0..5 {
        bench.now += DT_US;
        let answered = commands(&bench.send_bytes(&newer));
        if bench.node.watchdog_tripped() {
            // The trip forgets the numbering: the replay is answered, by the
            // stop, with the watchdog's flag the host needs to see.
            assert!(answered
                .iter()
                .all(|c| c.flags & command_flags::WATCHDOG != 0 && c.v.abs() < 1e-6));
        } else {
            assert!(answered.is_empty());
        }
        bench.poll();
    }
    assert!(bench.node.watchdog_tripped());
    // A restarted host numbers from 0 again: after its start it is heard.
    let mut fresh = HostLink::new();
    let start = fresh.frame(&HostMessage::Mode(Mode::Start));
    assert!(is_ack(&bench.send_bytes(&start), id::MODE));
    let first = fresh.frame(&HostMessage::State(estimate(&s, bench.now)));
    assert_eq!(commands(&bench.send_bytes(&first)).len(), 1);
    // The duplicate, the overtaken one, and four replays before the trip
    // (the watchdog waits 3 samples and trips on the poll after the 4th).
    assert_eq!(bench.node.stats().stale_states, 6);
    // Sequence numbers compare modulo 2^16: 65 535 follows 65 534, and 0
    // follows 65 535, and 65 535 replayed after 0 is older.
    let mut near_wrap = HostLink::new();
    for _ in 0..u16::MAX - 3 {
        let _ = near_wrap.frame(&HostMessage::Mode(Mode::Start));
    }
    // Every start forgets the numbering (here one from hold).
    let hold = near_wrap.frame(&HostMessage::Mode(Mode::Hold));
    assert!(is_ack(&bench.send_bytes(&hold), id::MODE));
    let start = near_wrap.frame(&HostMessage::Mode(Mode::Start));
    assert!(is_ack(&bench.send_bytes(&start), id::MODE));
    let frames: Vec<Vec<u8>> = (0..3)
        .map(|_| near_wrap.frame(&HostMessage::State(estimate(&s, bench.now))))
        .collect();
    assert_eq!(near_wrap.next_seq(), 1, "the three are 65 534, 65 535, 0");
    for f in &frames {
        assert_eq!(commands(&bench.send_bytes(f)).len(), 1);
    }
    assert!(commands(&bench.send_bytes(&frames[1])).is_empty());
    assert_eq!(bench.node.stats().stale_states, 7);
}

/// A host restarted while the node holds is heard once it has been silent
/// for a watchdog's span, in any mode: its numbering from 0 is not locked
/// out as older.
#[test]
fn a_host_restarted_while_the_node_holds_is_heard() {
    let mut bench = Bench::new();
    let s = State::default();
    assert!(is_ack(
        &bench.send(&HostMessage::Mode(Mode::Start)),
        id::MODE
    ));
    for _ in 0..50 {
        bench.state(&s);
        bench.now += DT_US;
    }
    assert!(is_ack(
        &bench.send(&HostMessage::Mode(Mode::Hold)),
        id::MODE
    ));
    let mut fresh = HostLink::new();
    // At once, 0 is older than the old host's newest: dropped.
    let f = fresh.frame(&HostMessage::State(estimate(&s, bench.now)));
    assert!(commands(&bench.send_bytes(&f)).is_empty());
    // After a watchdog's span of silence, heard (the stop's command).
    bench.now += 4 * DT_US;
    let f = fresh.frame(&HostMessage::State(estimate(&s, bench.now)));
    assert_eq!(commands(&bench.send_bytes(&f)).len(), 1);
}

/// Up to 2 000 bytes of line noise before every estimate: every estimate is
/// still answered, the course is driven as without noise, and the noise is
/// counted, never acted on.
#[test]
fn garbage_on_the_link_changes_nothing_but_the_counters() {
    let mut clean = Bench::new();
    clean.send(&HostMessage::Mode(Mode::Start));
    let (_, a) = drive(&mut clean, State::default(), 60, None);
    let mut noisy = Bench::new();
    noisy.send(&HostMessage::Mode(Mode::Start));
    let mut rng = Rng::new(5);
    let (_, b) = drive(&mut noisy, State::default(), 60, Some(&mut rng));
    assert_eq!(a, b);
    let stats = noisy.node.decoder_stats();
    assert!(stats.rejected() >= 50, "{stats:?}");
    assert_eq!(
        stats.frames,
        3 + 61,
        "the fixture's path upload, a start, 60 estimates"
    );
}

/// One heartbeat per second, with the protocol version and the mode; the
/// host's silence shows in its health bits once it lasts more than three
/// heartbeat periods, counted from boot.
#[test]
fn heartbeats_once_per_second() {
    let mut bench = Bench::new();
    let mut beats = Vec::new();
    for _ in 0..450 {
        for r in bench.poll() {
            if let NodeMessage::Heartbeat(h) = r.msg {
                beats.push(h);
            }
        }
        bench.now += 10_000;
        if bench.now == 1_500_000 {
            bench.send(&HostMessage::Mode(Mode::Start));
        }
    }
    assert_eq!(beats.len(), 5, "at 0, 1, 2, 3 and 4 s: {beats:?}");
    assert!(beats
        .iter()
        .all(|h| h.version == infeat::protocol::PROTOCOL_VERSION));
    assert_eq!(beats[0].mode, Mode::Stop.code());
    assert_eq!(beats[3].mode, Mode::Start.code());
    let silent = |h: &infeat::protocol::message::NodeHeartbeat| {
        h.health & infeat::protocol::message::health::HOST_SILENT != 0
    };
    let flags: Vec<bool> = beats.iter().map(silent).collect();
    assert_eq!(
        flags,
        [false, false, false, false, true],
        "silent after more than 3 s without a host heartbeat"
    );
}

/// Unknown ids and bad payloads are refused with their code and counted.
#[test]
fn unknown_and_malformed_messages_are_refused() {
    let mut bench = Bench::new();
    let mut out = [0u8; infeat::protocol::MAX_ENCODED];
    let n = infeat::protocol::serial::encode_frame(0x7f, 1, &[1, 2, 3], &mut out).expect("fits");
    let rx = bench.send_bytes(&out[..n]);
    assert_eq!(nack(&rx), Some(NackCode::UnknownId));
    let n = infeat::protocol::serial::encode_frame(id::MODE, 2, &[9], &mut out).expect("fits");
    let rx = bench.send_bytes(&out[..n]);
    assert_eq!(nack(&rx), Some(NackCode::BadPayload));
    assert_eq!(bench.node.stats().unknown_ids, 1);
    assert_eq!(bench.node.stats().bad_payloads, 1);
    assert_eq!(bench.node.mode(), Mode::Stop);
}

/// Over the CAN link (`docs/infeat.dbc`): a start is acknowledged with
/// `NODE_ACK`, every estimate (pose then twist) is answered with a command
/// and two telemetry frames, and the commands are the linked-in
/// controller's for the estimates as CAN quantises them; when the
/// estimates stop, the watchdog ramps down on CAN too.
#[test]
fn the_node_steers_over_can_as_the_linked_in_controller() {
    use infeat::protocol::can::{self, CanFrame, CanReceiver, MODE, NODE_ACK};
    let mut node = node();
    let mut direct = controller();
    let mut now = 0u64;
    let mut out: Vec<CanFrame> = Vec::new();
    let mode = MODE.encode(&[1.0]);
    node.receive_can(&mode, &mut || now, &mut |f: &CanFrame| out.push(*f));
    let ack = NODE_ACK.decode::<3>(&out[0]).expect("NODE_ACK");
    assert_eq!(ack, [f64::from(id::MODE), 0.0, 0.0], "acked, code 0");
    let m = plant();
    let mut s = State::default();
    let mut quantise = CanReceiver::default();
    for k in 0..60u16 {
        out.clear();
        let frames = can::encode_state(&estimate(&s, now), k);
        for f in &frames {
            node.receive_can(f, &mut || now, &mut |f: &CanFrame| out.push(*f));
        }
        assert_eq!(out.len(), 3, "command and two telemetry frames: {out:?}");
        let [v, omega, answers, _flags] = can::COMMAND.decode::<4>(&out[0]).expect("COMMAND");
        assert_eq!(answers, f64::from(k));
        quantise.push(&frames[0]);
        let can::CanInput::State(q, _) = quantise.push(&frames[1]) else {
            panic!("a state");
        };
        let as_state = State {
            pose: Pose {
                x: f64::from(q.pose[0]),
                y: f64::from(q.pose[1]),
                theta: f64::from(q.pose[2]),
            },
            twist: Twist {
                v: f64::from(q.twist[0]),
                omega: f64::from(q.twist[1]),
            },
        };
        let r = direct.step(&as_state);
        // The command travels in whole mm/s and mrad/s: within one unit
        // (rounded to the nearest or toward zero, `can::encode_command`).
        assert!(
            (v - r.command.v).abs() <= 1e-3 + 1e-9,
            "sample {k}: {v} vs {}",
            r.command.v
        );
        assert!((omega - r.command.omega).abs() <= 1e-3 + 1e-9);
        s = m.step(&s, [v, omega]);
        now += DT_US;
    }
    assert!(s.twist.v > 0.8, "cruising: {s:?}");
    // Silence: the watchdog's ramp goes out as COMMAND frames.
    let mut ramp = Vec::new();
    for _ in 0..200 {
        now += 10_000;
        out.clear();
        node.poll_can(&mut || now, &mut |f: &CanFrame| out.push(*f));
        ramp.extend(out.iter().filter_map(|f| can::COMMAND.decode::<4>(f)));
    }
    assert!(!ramp.is_empty());
    assert!(ramp
        .iter()
        .all(|c| (c[3] as u8) & command_flags::WATCHDOG != 0));
    assert_eq!(ramp.last().expect("ramp")[0], 0.0);
}

/// Over CAN alone, uploads and configurations travel as segmented
/// transfers of their serial payload: each is acknowledged with `NODE_ACK`
/// (its message id, its transfer id, code 0) and applied as over the serial
/// link; a transfer with a corrupted segment or a lost one is refused
/// (checksum, order) and nothing of the upload is applied.
#[test]
fn uploads_and_configurations_travel_over_can() {
    let mut node = node();
    let mut link = HostLink::new();
    let before = node.controller().path().length();
    let points: Vec<[f64; 2]> = (0..=60).map(|i| [i as f64, 0.05 * i as f64]).collect();
    let data = path_bytes(&points);

    // A flipped payload bit in one segment: that transfer fails its CRC,
    // so the chunk is missing and the commit is refused.
    let mut transfers = link.can_upload(UploadKind::Path, &data);
    assert!(transfers.len() >= 3, "begin, chunks, commit");
    transfers[1].frames[3].data[4] ^= 0x08;
    let answers: Vec<[f64; 3]> = transfers
        .iter()
        .flat_map(|t| can_acks(&mut node, &t.frames))
        .collect();
    let code = |c: NackCode| f64::from(c.code());
    assert_eq!(
        answers.len(),
        transfers.len(),
        "one NODE_ACK each: {answers:?}"
    );
    assert_eq!(
        answers[0],
        [
            f64::from(id::UPLOAD_BEGIN),
            f64::from(transfers[0].transfer),
            0.0
        ]
    );
    assert_eq!(answers[1][2], code(NackCode::BadChecksum));
    assert_eq!(
        answers.last().expect("commit")[2],
        code(NackCode::BadChecksum)
    );
    assert_eq!(node.controller().path().length(), before);

    // A lost segment: the transfer is refused as out of order.
    let mut transfers = link.can_upload(UploadKind::Path, &data);
    transfers[1].frames.remove(2);
    let answers = can_acks(&mut node, &transfers[1].frames);
    assert_eq!(
        answers,
        [[
            f64::from(id::UPLOAD_CHUNK),
            f64::from(transfers[1].transfer),
            code(NackCode::BadOffset)
        ]]
    );
    assert_eq!(node.controller().path().length(), before);

    // Whole: every transfer acked, the path applied.
    let transfers = link.can_upload(UploadKind::Path, &data);
    for t in &transfers {
        let answers = can_acks(&mut node, &t.frames);
        assert_eq!(
            answers,
            [[f64::from(t.message), f64::from(t.transfer), 0.0]]
        );
    }
    let expected = uploaded_length(&points);
    assert_eq!(node.controller().path().length(), expected);

    // A configuration: refused out of range, applied whole when valid.
    let bad = NodeConfig {
        speed_limits: [1.0, -1.0],
        ..valid_config()
    };
    let config_before = *node.controller().config();
    let answers = can_acks(&mut node, &link.transfer(&HostMessage::Config(bad)));
    assert_eq!(answers[0][2], code(NackCode::BadConfig));
    assert_eq!(*node.controller().config(), config_before);
    let answers = can_acks(
        &mut node,
        &link.transfer(&HostMessage::Config(valid_config())),
    );
    assert_eq!(answers[0][2], 0.0);
    assert_eq!(
        node.controller().config().command_limits[0].hi,
        f64::from(1.5f32)
    );

    // A whole model file: 66 chunks, every one acked, the learned pair in.
    use infeat::controller::FeatureRef;
    let transfers = link.can_upload(UploadKind::Model, &constant_model_file(0.25));
    assert_eq!(transfers.len(), 2 + 66);
    for t in &transfers {
        let answers = can_acks(&mut node, &t.frames);
        assert_eq!(
            answers,
            [[f64::from(t.message), f64::from(t.transfer), 0.0]]
        );
    }
    assert!(matches!(
        node.controller().candidates()[0].features[0],
        FeatureRef::Learned(_)
    ));
}

/// A node built for a `static` refuses to start until it is configured in
/// place, then drives as one built around a ready controller.
#[test]
fn an_unconfigured_node_refuses_to_start_until_configured() {
    let mut bench = Bench::new();
    *bench.node = TestNode::unconfigured();
    let rx = bench.send(&HostMessage::Mode(Mode::Start));
    assert_eq!(nack(&rx), Some(NackCode::Unsupported), "{rx:?}");
    assert_eq!(bench.node.mode(), Mode::Stop);
    // No heartbeat storm either: it has no heartbeat period yet.
    for _ in 0..5 {
        bench.now += 10_000;
        assert!(bench.poll().is_empty());
    }
    bench
        .node
        .configure(
            NodeSettings::default(),
            config(),
            [identity_candidate()],
            line(),
        )
        .expect("configures");
    let rx = bench.send(&HostMessage::Mode(Mode::Start));
    assert_eq!(nack(&rx), Some(NackCode::NoPath), "no path uploaded yet");
    upload_line(&mut bench.node);
    let rx = bench.send(&HostMessage::Mode(Mode::Start));
    assert!(is_ack(&rx, id::MODE), "{rx:?}");

    let mut reference = Bench::new();
    reference.send(&HostMessage::Mode(Mode::Start));
    let s = State::default();
    for _ in 0..20 {
        let a = commands(&bench.state(&s));
        let b = commands(&reference.state(&s));
        assert_eq!(a.len(), 1);
        assert_eq!(
            (a[0].v, a[0].omega, a[0].flags),
            (b[0].v, b[0].omega, b[0].flags)
        );
    }
}

/// A model file written into a controller in place (the firmware's boot
/// and the node's model uploads) gives the controller that its candidates
/// by value give; a file whose online models are invalid is refused and
/// changes nothing.
#[test]
fn model_files_are_loaded_in_place_as_by_value() {
    use infeat::model_file::ModelFile;
    let bytes = constant_model_file(0.25);
    let file = ModelFile::<f64>::decode(&bytes).expect("decodes");
    // The reference is built the other way, by value: the learned pair
    // adapting (what one candidate gets).
    let candidates = [file
        .learned_candidate(true, infeat::input_feature::Refinement::default())
        .expect("valid")];
    let mut by_value = Box::new(Ctrl::new(config(), candidates, line()).expect("controller"));
    let mut in_place = Box::new(Ctrl::unconfigured());
    in_place
        .configure_from_file(config(), &file, line())
        .expect("configures");
    let m = plant();
    let (mut a, mut b) = (State::default(), State::default());
    for k in 0..40 {
        let (ra, rb) = (in_place.step(&a), by_value.step(&b));
        assert_eq!(
            [ra.command.v, ra.command.omega],
            [rb.command.v, rb.command.omega],
            "sample {k}"
        );
        a = m.step(&a, [ra.command.v, ra.command.omega]);
        b = m.step(&b, [rb.command.v, rb.command.omega]);
    }

    // The same file with a learned-pair record of shape a = 0.5 (the
    // predictive variance needs a > 1).
    let mut bad = file.clone();
    bad.learned[1].prior.a = 0.5;
    let mut fresh = Box::new(Ctrl::unconfigured());
    assert!(fresh.configure_from_file(config(), &bad, line()).is_err());
    assert!(!fresh.is_configured());
    let before = format!("{:?}", in_place.candidates());
    assert!(in_place.load_models(&bad).is_err());
    assert_eq!(format!("{:?}", in_place.candidates()), before);
    assert!(in_place.load_models(&file).is_ok());
}
