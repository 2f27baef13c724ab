//! The rules `docs/PROTOCOL.md` states beside its tables, one test each:
//! which refusal gets which code, what the time stamp and the standard
//! deviations are for, what counts as a frozen sensor, when an upload in
//! progress ends, what an authenticated commit gets at a node without a
//! key, the latency in the configuration, and what an old host's
//! configuration or a model file of another version gets.

use infeat::protocol::message::{
    command_flags, id, AuthenticatedCommit, CommandMsg, HostMessage, Mode, NackCode, NodeConfig,
    NodeMessage, StateEstimate, UploadBegin, UploadChunk, UploadCommit, UploadKind,
};
use infeat::protocol::serial::{crc32, encode_frame};
use infeat::protocol::{path_upload_len, MAX_ENCODED};
use infeat_sim::wire::link::Received;

use super::bench::Bench;
use infeat_tests::fixtures::{constant_model_file, path_bytes};

const DT_US: u64 = 100_000;

impl Bench {
    fn raw(&mut self, id: u8, payload: &[u8]) -> Vec<Received> {
        let mut out = [0u8; MAX_ENCODED];
        let seq = self.link.next_seq();
        let n = encode_frame(id, seq, payload, &mut out).expect("fits");
        // Keep the link's numbering in step.
        let _ = self.link.frame(&HostMessage::Describe);
        self.send_bytes(&out[..n])
    }

    fn start(&mut self) {
        let rx = self.send(&HostMessage::Mode(Mode::Start));
        assert!(matches!(rx[0].msg, NodeMessage::Ack(_)), "{rx:?}");
    }

    /// The command answering `e`, one sample after the last.
    fn step(&mut self, e: StateEstimate) -> CommandMsg {
        let rx = self.send(&HostMessage::State(e));
        self.now += DT_US;
        command(&rx).expect("a command")
    }
}

fn command(rx: &[Received]) -> Option<CommandMsg> {
    rx.iter().find_map(|r| match r.msg {
        NodeMessage::Command(c) => Some(c),
        _ => None,
    })
}

fn code(rx: &[Received]) -> Option<NackCode> {
    rx.iter().find_map(|r| match r.msg {
        NodeMessage::Nack(n) => Some(n.code),
        _ => None,
    })
}

fn acked(rx: &[Received]) -> bool {
    rx.iter().any(|r| matches!(r.msg, NodeMessage::Ack(_)))
}

/// An estimate of a robot at `x` on the line moving at `v`, stamped `us`.
fn at(x: f32, v: f32, us: u64) -> StateEstimate {
    StateEstimate {
        stamp_us: us,
        pose: [x, 0.01, 0.0],
        twist: [v, 0.0],
        std: None,
    }
}

fn used(c: &CommandMsg) -> bool {
    c.flags & command_flags::MEASUREMENT_USED != 0
}

/// A standard deviation that is NaN or infinite makes the estimate
/// missing, as a NaN pose does: the same command, not used.
#[test]
fn a_non_finite_standard_deviation_makes_the_estimate_missing() {
    let (mut a, mut b) = (Bench::new(), Bench::new());
    a.start();
    b.start();
    for k in 0..10 {
        let e = at(0.05 * k as f32, 0.5, 0);
        assert_eq!(a.step(e), b.step(e));
    }
    for bad in [f32::NAN, f32::INFINITY] {
        let with_std = StateEstimate {
            std: Some([0.01, bad, 0.01, 0.01, 0.01]),
            ..at(0.5, 0.5, 0)
        };
        let nan_pose = StateEstimate {
            pose: [f32::NAN, 0.0, 0.0],
            ..at(0.5, 0.5, 0)
        };
        let (ca, cb) = (a.step(with_std), b.step(nan_pose));
        assert!(!used(&ca), "{ca:?}");
        assert_eq!(ca, cb, "as a NaN pose");
    }
}

/// The standard deviations are not used for anything but that check: the
/// controller plans with the configuration's `measurement_std`. Finite
/// ones, of any size, give the same commands as none.
#[test]
fn finite_standard_deviations_change_nothing() {
    let (mut a, mut b) = (Bench::new(), Bench::new());
    a.start();
    b.start();
    for k in 0..30 {
        let e = at(0.05 * k as f32, 0.5, k * DT_US);
        let with_std = StateEstimate {
            std: Some([1.0, 2.0, 0.5, 3.0, 1e6]),
            ..e
        };
        assert_eq!(a.step(e), b.step(with_std), "sample {k}");
    }
}

/// The node does not read the time stamp: it orders estimates by their
/// frame's sequence number and times them by their arrival. Stamps that
/// repeat, go back or jump give the commands increasing ones give.
#[test]
fn the_time_stamp_is_not_read() {
    let (mut a, mut b) = (Bench::new(), Bench::new());
    a.start();
    b.start();
    for k in 0..30u64 {
        let e = at(0.05 * k as f32, 0.5, k * DT_US);
        let odd = StateEstimate {
            stamp_us: [0, u64::MAX, 7][(k % 3) as usize],
            ..e
        };
        assert_eq!(a.step(e), b.step(odd), "sample {k}");
    }
}

/// A frozen sensor: the same five values (x, y, θ, v, ω) for more than
/// `stale_after` (default 3) samples in a row, whatever their time
/// stamps, count as missing from the fourth repeat on.
#[test]
fn a_frozen_sensor_is_the_same_values_whatever_the_stamps() {
    let mut b = Bench::new();
    assert_eq!(b.node.config_message().stale_after, 3);
    b.start();
    for k in 0..5 {
        assert!(used(&b.step(at(0.05 * k as f32, 0.5, k * DT_US))));
    }
    let frozen = at(0.3, 0.5, 0);
    let flags: Vec<bool> = (0..6u64)
        .map(|k| {
            used(&b.step(StateEstimate {
                stamp_us: 1_000_000 + k * DT_US,
                ..frozen
            }))
        })
        .collect();
    assert_eq!(flags, [true, true, true, false, false, false]);
    assert!(used(&b.step(at(0.35, 0.5, 0))), "fresh again");
}

/// Codes: a payload of another length, or a code byte (mode, kind,
/// variant, the standard deviations' flag) out of its range, is code 1; a
/// number out of its range in a configuration is code 7.
#[test]
fn unreadable_payloads_are_code_1_and_values_out_of_range_code_7() {
    let mut b = Bench::new();
    let good = b.node.config_message();
    let mut payload = [0u8; NodeConfig::LEN];
    good.encode(&mut payload).expect("fits");
    for (field, offset, byte) in [("variant", 102, 3u8), ("variant", 102, 255)] {
        let mut p = payload;
        p[offset] = byte;
        assert_eq!(
            code(&b.raw(id::CONFIG, &p)),
            Some(NackCode::BadPayload),
            "{field}"
        );
    }
    assert_eq!(code(&b.raw(id::MODE, &[3])), Some(NackCode::BadPayload));
    assert_eq!(
        code(&b.raw(id::UPLOAD_BEGIN, &[4, 1, 0, 0, 0, 0, 0, 0, 0])),
        Some(NackCode::BadPayload)
    );
    let mut state = vec![0u8; 29];
    state[28] = 2;
    assert_eq!(code(&b.raw(id::STATE, &state)), Some(NackCode::BadPayload));
    assert_eq!(
        code(&b.raw(id::STATE, &state[..28])),
        Some(NackCode::BadPayload)
    );
    assert_eq!(
        code(&b.raw(id::CONFIG, &payload[..75])),
        Some(NackCode::BadPayload)
    );
    for bad in [
        NodeConfig {
            latency_samples: 9,
            ..good
        },
        NodeConfig {
            anchor_strength: 1.5,
            ..good
        },
        NodeConfig {
            measurement_std: [0.01, -0.01, 0.0, 0.0, 0.0],
            ..good
        },
        NodeConfig {
            innovation_clip: f32::NAN,
            ..good
        },
    ] {
        assert_eq!(
            code(&b.send(&HostMessage::Config(bad))),
            Some(NackCode::BadConfig)
        );
    }
    assert!(acked(&b.send(&HostMessage::Config(good))));
}

/// What a node cannot hold is refused at the begin with code 9, before a
/// byte is sent: a path of more waypoints than it holds (its
/// description's count), a model larger than its upload room, a
/// configuration longer than 104 bytes. Nothing remains in progress.
#[test]
fn too_large_uploads_are_refused_at_the_begin() {
    let mut b = Bench::new();
    let most = b.node.identity().max_waypoints as usize;
    let begin = |kind, length: usize| {
        HostMessage::UploadBegin(UploadBegin {
            kind,
            length: length as u32,
            crc: 0,
        })
    };
    for (kind, length) in [
        (UploadKind::Path, path_upload_len(most + 1)),
        (UploadKind::Model, b.node.identity().max_upload as usize + 1),
        (UploadKind::Config, NodeConfig::LEN + 1),
    ] {
        assert_eq!(
            code(&b.send(&begin(kind, length))),
            Some(NackCode::TooLarge),
            "{kind:?}"
        );
        let rx = b.send(&HostMessage::UploadCommit(UploadCommit { kind }));
        assert_eq!(code(&rx), Some(NackCode::NoUpload), "nothing in progress");
    }
    // The most it holds is taken.
    let points: Vec<[f64; 2]> = (0..most).map(|i| [i as f64, 0.0]).collect();
    let data = path_bytes(&points);
    let mut last = Vec::new();
    for f in b.link.upload(UploadKind::Path, &data) {
        last = b.send_bytes(&f);
    }
    assert!(acked(&last), "{last:?}");
}

/// An upload in progress ends 5 s after its last begin or chunk: the rest
/// of one cut off long ago does not complete it (code 3), while one whose
/// parts come within 5 s of each other is applied, however long in all.
#[test]
fn an_upload_in_progress_expires() {
    let mut b = Bench::new();
    let before = b.node.controller().path().length();
    let points: Vec<[f64; 2]> = (0..200).map(|i| [i as f64, 0.0]).collect();
    let data = path_bytes(&points);
    let frames = b.link.upload(UploadKind::Path, &data);
    assert!(frames.len() >= 4, "begin, several chunks, commit");
    b.send_bytes(&frames[0]);
    b.send_bytes(&frames[1]);
    b.now += 5_100_000;
    assert_eq!(code(&b.send_bytes(&frames[2])), Some(NackCode::NoUpload));
    let last = b.send_bytes(&frames[frames.len() - 1]);
    assert_eq!(code(&last), Some(NackCode::NoUpload));
    assert_eq!(b.node.controller().path().length(), before);
    // Slow but steady: 4.9 s between parts, 30 s in all.
    let frames = b.link.upload(UploadKind::Path, &data);
    let mut last = Vec::new();
    for f in &frames {
        b.now += 4_900_000;
        last = b.send_bytes(f);
    }
    assert!(acked(&last), "{last:?}");
    assert_ne!(b.node.controller().path().length(), before);
}

/// An authenticated commit at a node without a key is refused with code
/// 8, with or without an upload in progress (which it ends).
#[test]
fn an_authenticated_commit_without_a_key_is_code_8() {
    let mut b = Bench::new();
    let commit = HostMessage::AuthenticatedCommit(AuthenticatedCommit {
        kind: UploadKind::Path,
        counter: 1,
        tag: [0; 32],
    });
    assert_eq!(code(&b.send(&commit)), Some(NackCode::Unsupported));
    let data = path_bytes(&[[0.0, 0.0], [3.0, 0.0]]);
    b.send(&HostMessage::UploadBegin(UploadBegin {
        kind: UploadKind::Path,
        length: data.len() as u32,
        crc: crc32(&data),
    }));
    b.send(&HostMessage::UploadChunk(UploadChunk {
        offset: 0,
        data: &data,
    }));
    assert_eq!(code(&b.send(&commit)), Some(NackCode::Unsupported));
    let plain = HostMessage::UploadCommit(UploadCommit {
        kind: UploadKind::Path,
    });
    assert_eq!(code(&b.send(&plain)), Some(NackCode::NoUpload), "ended");
}

/// The drive's latency is a configuration field: read back as the node
/// runs it, applied when in range (the controller then plans through it),
/// refused with code 7 above the largest.
#[test]
fn the_command_latency_travels_in_the_configuration() {
    let mut b = Bench::new();
    assert_eq!(b.node.config_message().latency_samples, 0, "as built");
    let rx = b.send(&HostMessage::Config(NodeConfig {
        latency_samples: 2,
        ..b.node.config_message()
    }));
    assert!(acked(&rx), "{rx:?}");
    assert_eq!(b.node.controller().config().command_latency, 2);
    assert_eq!(b.node.config_message().latency_samples, 2);
    let before = *b.node.controller().config();
    let too_late = infeat::controller::MAX_COMMAND_LATENCY as u8 + 1;
    let rx = b.send(&HostMessage::Config(NodeConfig {
        latency_samples: too_late,
        ..b.node.config_message()
    }));
    assert_eq!(code(&rx), Some(NackCode::BadConfig));
    assert_eq!(*b.node.controller().config(), before);
}

/// A version-1 frame, as an old host sends it.
fn version_1_frame(id: u8, seq: u16, payload: &[u8]) -> Vec<u8> {
    let mut out = [0u8; infeat::protocol::MAX_ENCODED];
    let n = infeat::protocol::serial::encode_frame_as(1, id, seq, payload, &mut out).expect("fits");
    out[..n].to_vec()
}

/// An old host's configuration (75 bytes, protocol version 1) is refused,
/// never misread: in its version-1 frame with code 12 in a version-1 frame
/// it can read, in a version-2 frame with code 1 (its length), as an
/// upload with code 6 at the commit. Nothing changes.
#[test]
fn an_old_hosts_configuration_is_refused_not_misread() {
    let mut b = Bench::new();
    let before = *b.node.controller().config();
    let old = [0x11u8; 75];
    let mut out = Vec::new();
    let now = b.now;
    b.node.receive(
        &version_1_frame(id::CONFIG, 9, &old),
        &mut || now,
        &mut |b: &[u8]| out.extend_from_slice(b),
    );
    assert_eq!(out.last(), Some(&0), "one frame: {out:?}");
    let mut raw = out[..out.len() - 1].to_vec();
    let n = cobs::decode_in_place(&mut raw).expect("COBS");
    let raw = &raw[..n];
    assert_eq!((raw[0], raw[1]), (1, id::NACK), "a version-1 nack: {raw:?}");
    let nack_payload = NodeMessage::decode(id::NACK, &raw[4..n - 4]).expect("a nack");
    assert_eq!(
        nack_payload,
        Some(NodeMessage::Nack(infeat::protocol::message::Nack {
            id: id::CONFIG,
            seq: 9,
            code: NackCode::Version
        }))
    );
    let mut out = [0u8; infeat::protocol::MAX_ENCODED];
    let n = infeat::protocol::serial::encode_frame(id::CONFIG, 10, &old, &mut out).expect("fits");
    assert_eq!(code(&b.send_bytes(&out[..n])), Some(NackCode::BadPayload));
    let mut last = Vec::new();
    for f in b.link.upload(UploadKind::Config, &old) {
        last = b.send_bytes(&f);
    }
    assert_eq!(code(&last), Some(NackCode::BadContent));
    assert_eq!(*b.node.controller().config(), before);
    assert_eq!(b.node.stats().nacks, 3);
}

/// A model file of another format version is refused with code 12 at the
/// commit, and nothing changes.
#[test]
fn a_model_file_of_another_version_is_refused() {
    let mut b = Bench::new();
    let mut file = constant_model_file(0.25);
    file[4..6].copy_from_slice(&1u16.to_le_bytes());
    let body = file.len() - 4;
    let crc = infeat::protocol::serial::crc32(&file[..body]);
    file[body..].copy_from_slice(&crc.to_le_bytes());
    let before = format!("{:?}", b.node.controller().candidates());
    let mut last = Vec::new();
    for f in b.link.upload(UploadKind::Model, &file) {
        last = b.send_bytes(&f);
    }
    assert_eq!(code(&last), Some(NackCode::Version), "{last:?}");
    assert_eq!(format!("{:?}", b.node.controller().candidates()), before);
}
