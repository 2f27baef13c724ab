//! The CAN frames: the Rust table is the DBC file, signal by signal; the
//! encoder's frames decode with `cantools` to the values the Rust decoder
//! reads; signals round-trip to their resolution and saturate outside
//! their range; SLCAN lines round-trip and garbage costs one line.
//!
//! The `cantools` check needs `python3` with `cantools` (the test command
//! installs it with pip): with `CI=true` its absence fails the test;
//! elsewhere it is skipped with the reason printed.

use std::io::Write;
use std::process::{Command, Stdio};

use infeat::protocol::can::{
    encode_command, encode_heartbeat, encode_mode, encode_state, encode_telemetry, CanFrame,
    MessageSpec, MESSAGES,
};
use infeat::protocol::can_transfer::{
    encode_node_transfer, encode_transfer, TransferInput, TransferReceiver, MAX_SEGMENTS,
    SEGMENT_BYTES,
};
use infeat::protocol::message::{
    CommandMsg, ConfigReport, ConfigWhich, HostMessage, Mode, NackCode, NodeConfig, NodeHeartbeat,
    NodeMessage, StateEstimate, Telemetry, UploadBegin, UploadChunk, UploadCommit, UploadKind,
};
use infeat::protocol::slcan::{self, SlcanDecoder, MAX_LINE};
use infeat::protocol::MAX_CHUNK;
use infeat_tests::Rng;
use proptest::prelude::*;

const DBC: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../docs/infeat.dbc");

/// `(id, name, len, [(signal, start, bits, signed, scale, offset)])` of
/// every `BO_` in the file, in order.
type DbcMessage = (u16, String, u8, Vec<(String, u8, u8, bool, f64, f64)>);

fn parse_dbc(text: &str) -> Vec<DbcMessage> {
    let mut out: Vec<DbcMessage> = Vec::new();
    for line in text.lines() {
        let t = line.trim();
        if let Some(rest) = t.strip_prefix("BO_ ") {
            let mut parts = rest.split_whitespace();
            let id: u16 = parts.next().expect("id").parse().expect("numeric id");
            let name = parts.next().expect("name").trim_end_matches(':').to_owned();
            let len: u8 = parts.next().expect("len").parse().expect("numeric len");
            out.push((id, name, len, Vec::new()));
        } else if let Some(rest) = t.strip_prefix("SG_ ") {
            // name : start|bits@1± (scale,offset) [lo|hi] "unit" receivers
            let (name, spec) = rest.split_once(':').expect("SG_ name : spec");
            let spec = spec.trim();
            let (layout, rest) = spec.split_once(' ').expect("layout");
            let (start, rest2) = layout.split_once('|').expect("start|bits");
            let (bits, order) = rest2.split_once('@').expect("bits@order");
            assert!(order.starts_with('1'), "little-endian only: {line}");
            let signed = order.ends_with('-');
            let factor = rest.trim_start().strip_prefix('(').expect("(scale,offset)");
            let (factor, _) = factor.split_once(')').expect(")");
            let (scale, offset) = factor.split_once(',').expect("scale,offset");
            let msg = out.last_mut().expect("SG_ after BO_");
            msg.3.push((
                name.trim().to_owned(),
                start.parse().expect("start"),
                bits.parse().expect("bits"),
                signed,
                scale.parse().expect("scale"),
                offset.parse().expect("offset"),
            ));
        }
    }
    out
}

#[test]
fn the_rust_table_is_the_dbc_file() {
    let text = std::fs::read_to_string(DBC).expect("docs/infeat.dbc");
    let dbc = parse_dbc(&text);
    assert_eq!(dbc.len(), MESSAGES.len(), "message count");
    for (m, (id, name, len, signals)) in MESSAGES.iter().zip(&dbc) {
        assert_eq!((m.id, m.name, m.len), (*id, name.as_str(), *len));
        assert_eq!(m.signals.len(), signals.len(), "{name}: signal count");
        for (s, (sn, start, bits, signed, scale, offset)) in m.signals.iter().zip(signals) {
            assert_eq!(
                (s.name, s.start, s.bits, s.signed, s.scale, s.offset),
                (sn.as_str(), *start, *bits, *signed, *scale, *offset),
                "{name}.{sn}"
            );
            assert!(
                u32::from(s.start) + u32::from(s.bits) <= 8 * u32::from(m.len),
                "{name}.{sn} fits"
            );
        }
        assert!(m.id <= 0x7FF && m.len <= 8, "classic CAN: {name}");
    }
}

fn spec_of(id: u16) -> &'static MessageSpec {
    MESSAGES.iter().find(|m| m.id == id).expect("known id")
}

fn decode_any(f: &CanFrame) -> Vec<f64> {
    let spec = spec_of(f.id);
    spec.signals
        .iter()
        .map(|s| s.value_of(s.unpack(&f.data)))
        .collect()
}

/// Frames of every message with random values inside their ranges.
fn sample_frames(seed: u64, n: usize) -> Vec<CanFrame> {
    let mut r = Rng::new(seed);
    let mut out = Vec::new();
    for k in 0..n {
        let state = StateEstimate {
            stamp_us: 0,
            pose: [
                r.range(-500.0, 500.0) as f32,
                r.range(-500.0, 500.0) as f32,
                r.range(-std::f64::consts::PI, std::f64::consts::PI) as f32,
            ],
            twist: [r.range(-2.0, 2.0) as f32, r.range(-1.5, 1.5) as f32],
            std: None,
        };
        out.extend(encode_state(&state, k as u16));
        out.push(encode_command(&CommandMsg {
            v: r.range(-1.0, 2.0) as f32,
            omega: r.range(-1.0, 1.0) as f32,
            answers: k as u16,
            flags: (r.next_u64() & 0x3f) as u8,
        }));
        out.extend(encode_telemetry(&Telemetry {
            answers: k as u16,
            active: (k % 2) as u8,
            models: 2,
            probabilities: [0.5; 4],
            weights: [[1.0, -1.0]; 2],
            noise_variance: [0.01; 2],
            solver_status: 0,
            qp_iterations: (r.next_u64() % 400) as u16,
            step_us: (r.next_u64() % 20_000) as u32,
            progress: r.range(0.0, 100.0) as f32,
            lateral_error: r.range(-0.5, 0.5) as f32,
        }));
        out.push(encode_heartbeat(&NodeHeartbeat {
            uptime_ms: (r.next_u64() % 1_000_000) as u32,
            health: (r.next_u64() & 0xf) as u8,
            mode: (k % 3) as u8,
            version: 1,
        }));
        out.push(encode_mode([Mode::Stop, Mode::Start, Mode::Hold][k % 3]));
        let bytes: Vec<u8> = (0..(r.next_u64() % 60) as usize)
            .map(|_| r.next_u64() as u8)
            .collect();
        let chunk = HostMessage::UploadChunk(UploadChunk {
            offset: (r.next_u64() % 10_000) as u32,
            data: &bytes,
        });
        encode_transfer(&chunk, k as u8, &mut |f: &CanFrame| out.push(*f)).expect("fits");
        let report = NodeMessage::Config(ConfigReport {
            which: ConfigWhich::Boot,
            config: NodeConfig {
                weights: [r.range(0.0, 500.0) as f32; 10],
                ..NodeConfig::ZERO
            },
        });
        encode_node_transfer(&report, k as u8, &mut |f: &CanFrame| out.push(*f)).expect("fits");
    }
    out
}

/// A random host message that needs a transfer, and its payload bytes.
fn transfer_message(seed: u64, len: usize, bytes: &mut Vec<u8>) -> u8 {
    let mut r = Rng::new(seed);
    bytes.clear();
    bytes.extend((0..len).map(|_| r.next_u64() as u8));
    (r.next_u64() % 3) as u8
}

fn message_of(kind: u8, bytes: &[u8]) -> HostMessage<'_> {
    match kind {
        0 => HostMessage::UploadChunk(UploadChunk {
            offset: 4096,
            data: bytes,
        }),
        1 => HostMessage::UploadBegin(UploadBegin {
            kind: UploadKind::Model,
            length: bytes.len() as u32,
            crc: 0xDEAD_BEEF,
        }),
        _ => HostMessage::UploadCommit(UploadCommit {
            kind: UploadKind::Path,
        }),
    }
}

fn receive_all(frames: &[CanFrame]) -> (Vec<TransferInput>, TransferReceiver) {
    let mut rx = TransferReceiver::new();
    let inputs = frames.iter().map(|f| rx.push(f)).collect();
    (inputs, rx)
}

fn cantools_missing() -> Option<String> {
    match Command::new("python3")
        .args(["-c", "import cantools"])
        .output()
    {
        Ok(o) if o.status.success() => None,
        Ok(_) => Some("the Python package cantools is not installed (pip install cantools)".into()),
        Err(_) => Some("python3 not found".into()),
    }
}

/// `cantools` decodes the Rust encoder's frames against the DBC file to the
/// values the Rust decoder reads (both apply the file's scale to the same
/// raw integers, so they agree to the last bit of an `f64` product).
#[test]
fn cantools_decodes_the_rust_frames() {
    if !infeat_tests::tool_present(cantools_missing()) {
        return;
    }
    let frames = sample_frames(3, 40);
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/../scripts/can_check.py");
    let mut child = Command::new("python3")
        .args([script, DBC])
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .spawn()
        .expect("python3");
    {
        let mut stdin = child.stdin.take().expect("stdin");
        for f in &frames {
            let hex: String = f.bytes().iter().map(|b| format!("{b:02x}")).collect();
            writeln!(stdin, "{{\"id\": {}, \"data\": \"{hex}\"}}", f.id).expect("write");
        }
    }
    let out = child.wait_with_output().expect("cantools ran");
    assert!(out.status.success(), "can_check.py failed");
    let text = String::from_utf8(out.stdout).expect("utf-8");
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(lines.len(), frames.len());
    for (f, line) in frames.iter().zip(lines) {
        let v: serde_json::Value = serde_json::from_str(line).expect("json");
        let spec = spec_of(f.id);
        assert_eq!(v["name"], spec.name);
        assert_eq!(v["length"], u64::from(spec.len));
        for (s, ours) in spec.signals.iter().zip(decode_any(f)) {
            let theirs = v["signals"][s.name].as_f64().expect("signal value");
            assert!(
                (theirs - ours).abs() <= 1e-9 * ours.abs().max(1.0),
                "{}.{}: cantools {theirs}, Rust {ours}",
                spec.name,
                s.name
            );
        }
    }
}

proptest! {
    #![proptest_config(infeat_tests::proptest_config(256))]

    /// Every signal of every message: a value inside the range comes back
    /// to within half a step; outside, it saturates at the range's end.
    #[test]
    fn signals_round_trip_to_their_resolution(m in 0usize..MESSAGES.len(), u in prop::collection::vec(-1.2f64..1.2, 8)) {
        let spec = &MESSAGES[m];
        let values: Vec<f64> = spec.signals.iter().zip(&u).map(|(s, &x)| {
            let (lo, hi) = if s.signed {
                (-(2f64.powi(i32::from(s.bits) - 1)), 2f64.powi(i32::from(s.bits) - 1) - 1.0)
            } else {
                (0.0, 2f64.powi(i32::from(s.bits)) - 1.0)
            };
            // Mostly inside, sometimes outside the range.
            let mid = 0.5 * (lo + hi) * s.scale;
            mid + x * 0.5 * (hi - lo) * s.scale
        }).collect();
        let f = spec.encode(&values);
        prop_assert_eq!(f.len, spec.len);
        for ((s, &x), got) in spec.signals.iter().zip(&values).zip(decode_any(&f)) {
            let (lo, hi) = if s.signed {
                (-(2f64.powi(i32::from(s.bits) - 1)), 2f64.powi(i32::from(s.bits) - 1) - 1.0)
            } else {
                (0.0, 2f64.powi(i32::from(s.bits)) - 1.0)
            };
            let (plo, phi) = (lo * s.scale, hi * s.scale);
            if s.signed && s.scale != 1.0 && x <= plo + s.scale {
                // The most negative raw value is the NaN marker: finite
                // values saturate one step above it.
                prop_assert!((got - (plo + s.scale)).abs() <= 0.5 * s.scale + 1e-9, "{}: {} -> {}", s.name, x, got);
            } else if x <= plo {
                prop_assert!((got - plo).abs() <= 0.5 * s.scale + 1e-12, "{}: {} -> {}", s.name, x, got);
            } else if x >= phi {
                prop_assert!((got - phi).abs() <= 0.5 * s.scale + 1e-12, "{}: {} -> {}", s.name, x, got);
            } else {
                prop_assert!((got - x).abs() <= 0.5 * s.scale * (1.0 + 1e-9), "{}: {} -> {}", s.name, x, got);
            }
        }
    }

    /// Any frame survives SLCAN; any text never panics the decoder.
    #[test]
    fn slcan_round_trips_and_survives_garbage(
        id in 0u16..=0x7FF, data in prop::collection::vec(any::<u8>(), 0..=8),
        garbage in prop::collection::vec(any::<u8>(), 0..200),
    ) {
        let mut f = CanFrame { id, len: data.len() as u8, data: [0; 8] };
        f.data[..data.len()].copy_from_slice(&data);
        let mut line = [0u8; MAX_LINE + 1];
        let n = slcan::encode(&f, &mut line);
        let mut stream = garbage.clone();
        stream.push(b'\r');
        stream.extend_from_slice(&line[..n]);
        let mut d = SlcanDecoder::new();
        let got: Vec<CanFrame> = stream.iter().filter_map(|&c| d.push(c)).collect();
        prop_assert_eq!(got.last(), Some(&f));
    }
}

/// The example line of the SLCAN docs, a NaN state value, and what the
/// decoder counts.
#[test]
fn slcan_reads_the_documented_line_and_counts_garbage() {
    let mut d = SlcanDecoder::new();
    let text = b"t1238DEADBEEF00112233\rxyz\rO\rt12\rt7FF0\r";
    let got: Vec<CanFrame> = text.iter().filter_map(|&c| d.push(c)).collect();
    assert_eq!(got.len(), 2);
    assert_eq!((got[0].id, got[0].len), (0x123, 8));
    assert_eq!(
        got[0].bytes(),
        &[0xDE, 0xAD, 0xBE, 0xEF, 0x00, 0x11, 0x22, 0x33]
    );
    assert_eq!((got[1].id, got[1].len), (0x7FF, 0));
    let s = d.stats();
    assert_eq!((s.frames, s.malformed, s.unsupported), (2, 2, 1));

    let nan = StateEstimate {
        stamp_us: 0,
        pose: [f32::NAN, 1.0, 0.0],
        twist: [0.0; 2],
        std: None,
    };
    let [pose, _] = encode_state(&nan, 0);
    let v = decode_any(&pose);
    assert!(v[0].is_nan() && (v[1] - 1.0).abs() < 1e-9, "{v:?}");
}

/// A finite value at the bottom of a signed, scaled signal's range never
/// decodes as *not available*: it saturates one step above the marker. (A
/// heading of −3.27675 rad rounded to the marker's raw value −32768 and
/// came back as NaN, which the node would take for a missing estimate.)
#[test]
fn finite_values_never_decode_as_not_available() {
    let est = StateEstimate {
        stamp_us: 0,
        pose: [-214_748.36, 0.0, -3.276_75],
        twist: [-40.0, -32.7681],
        std: None,
    };
    // The heading is wrapped first; pack it directly to test the signal.
    let twist = infeat::protocol::can::STATE_TWIST.encode(&[-3.276_75, -40.0, -32.7681, 0.0]);
    for v in decode_any(&twist).iter().take(3) {
        assert!(v.is_finite(), "{v}");
    }
    let [pose, _] = encode_state(&est, 0);
    assert!(decode_any(&pose)[0].is_finite());
}

proptest! {
    #![proptest_config(infeat_tests::proptest_config(256))]

    /// A transfer of any host message comes back as the same payload, in
    /// `ceil(len / 6)` data frames after its start, complete at the last.
    #[test]
    fn transfers_round_trip(seed in any::<u64>(), len in 0usize..=MAX_CHUNK, id in any::<u8>()) {
        let mut bytes = Vec::new();
        let kind = transfer_message(seed, len, &mut bytes);
        let msg = message_of(kind, &bytes);
        let mut frames = Vec::new();
        encode_transfer(&msg, id, &mut |f: &CanFrame| frames.push(*f)).expect("fits");
        let mut payload = [0u8; infeat::protocol::MAX_PAYLOAD];
        let n = msg.encode(&mut payload).expect("fits");
        prop_assert_eq!(frames.len(), 1 + n.div_ceil(SEGMENT_BYTES));
        prop_assert!(frames.len() <= 1 + MAX_SEGMENTS);
        let (inputs, rx) = receive_all(&frames);
        let (last, partial) = inputs.split_last().expect("frames");
        prop_assert!(partial.iter().all(|i| *i == TransferInput::Partial), "{:?}", inputs);
        prop_assert_eq!(*last, TransferInput::Complete { message: msg.id(), transfer: id });
        prop_assert_eq!(rx.payload(), &payload[..n]);
        prop_assert_eq!(HostMessage::decode(msg.id(), rx.payload()).expect("parses"), Some(msg));
    }

    /// One flipped bit anywhere in a transfer's frames (header included),
    /// or one frame lost: the transfer fails, or (a bit of the last
    /// segment's padding) it completes with the very message sent. Never a
    /// wrong payload, and never the payload as another message.
    #[test]
    fn damaged_transfers_never_deliver_a_wrong_payload(
        seed in any::<u64>(), len in 1usize..=MAX_CHUNK, which in any::<u64>(), bit in 0u32..64,
        lose in any::<bool>(),
    ) {
        let mut bytes = Vec::new();
        let kind = transfer_message(seed, len, &mut bytes);
        let msg = message_of(kind, &bytes);
        let mut frames = Vec::new();
        encode_transfer(&msg, 3, &mut |f: &CanFrame| frames.push(*f)).expect("fits");
        let mut payload = [0u8; infeat::protocol::MAX_PAYLOAD];
        let n = msg.encode(&mut payload).expect("fits");
        let k = (which % frames.len() as u64) as usize;
        if lose {
            frames.remove(k);
        } else {
            let mut word = u64::from_le_bytes(frames[k].data);
            word ^= 1 << bit;
            frames[k].data = word.to_le_bytes();
        }
        let (inputs, rx) = receive_all(&frames);
        for (i, input) in inputs.iter().enumerate() {
            if let TransferInput::Complete { message, transfer } = input {
                prop_assert_eq!(rx.payload(), &payload[..n], "frame {} of {:?}", i, inputs);
                prop_assert_eq!((*message, *transfer), (msg.id(), 3), "frame {} of {:?}", i, inputs);
            }
        }
        if lose {
            prop_assert!(!inputs.iter().any(|i| matches!(i, TransferInput::Complete { .. })),
                "a lost frame never completes: {:?}", inputs);
        }
    }
}

/// The refusals a receiver gives: data before any start, a length beyond
/// the payload limit, a segment of another transfer.
#[test]
fn transfer_refusals_name_their_reason() {
    use infeat::protocol::can::{TRANSFER_DATA, TRANSFER_START};
    let mut rx = TransferReceiver::new();
    let data = TRANSFER_DATA.encode(&[1.0, 0.0, 0.0]);
    assert_eq!(
        rx.push(&data),
        TransferInput::Failed {
            message: 0,
            transfer: 1,
            code: NackCode::BadOffset
        }
    );
    let big = TRANSFER_START.encode(&[2.0, 0x41 as f64, 241.0, 0.0]);
    assert_eq!(
        rx.push(&big),
        TransferInput::Failed {
            message: 0x41,
            transfer: 2,
            code: NackCode::TooLarge
        }
    );
    let start = TRANSFER_START.encode(&[4.0, 0x41 as f64, 12.0, 0.0]);
    assert_eq!(rx.push(&start), TransferInput::Partial);
    let other = TRANSFER_DATA.encode(&[5.0, 0.0, 0.0]);
    // The transfer in progress failed, once: its own later frames are
    // dropped without another answer.
    assert_eq!(
        rx.push(&other),
        TransferInput::Failed {
            message: 0x41,
            transfer: 4,
            code: NackCode::BadOffset
        }
    );
    assert_eq!(
        rx.push(&TRANSFER_DATA.encode(&[4.0, 0.0, 0.0])),
        TransferInput::Partial
    );
    assert_eq!(rx.dropped, 1);
    // A new start drops the one in progress, and says so.
    rx.push(&start);
    rx.push(&start);
    assert_eq!(rx.abandoned, 1);
}
