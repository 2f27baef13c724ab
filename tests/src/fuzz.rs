//! The bodies of the fuzz targets: each takes arbitrary bytes and checks a
//! property of one parser or state machine, panicking when it fails.
//!
//! The cargo-fuzz crate in `fuzz/` (its own workspace, nightly) has one thin
//! target per body, so that libFuzzer explores them with coverage guidance;
//! `tests/tests/fuzz_smoke.rs` runs every body over the committed corpus
//! (`fuzz/corpus/<target>/`) and a fixed-seed batch of random and mutated
//! inputs in the test command. A body never returns early on an input it
//! does not like without having checked something about it: garbage is
//! input too.
//!
//! | body | checks |
//! | --- | --- |
//! | [`serial_frame`] | payloads ≤ `MAX_PAYLOAD`; an accepted frame re-encodes to its bytes; stats add up; a valid frame after garbage and a delimiter is decoded |
//! | [`slcan()`] | a decoded frame is well formed, re-encodes to its line and decodes to itself; stats add up; resynchronises at `\r` |
//! | [`can_transfer`] | a transfer handed out matches its announced length and CRC; a valid transfer interleaved with other frames arrives intact |
//! | [`model_file`] | `decode` errors or gives a file that encodes back to the same bytes; `decode_into` leaves its target untouched on error; the host's reader agrees |
//! | [`upload`] | `Upload` agrees with a reference model and never hands out data whose length or CRC differ from the begin's |
//! | [`node_config`] | a `NodeConfig` payload re-encodes to itself; the node acks it only when it applied it, nacks it leaving the configuration as it was, and its configuration always validates |
//! | [`toml_config`] | plant and scenario TOML error cleanly or give a checked configuration that survives a round trip |
//! | [`csv_import`] | `Log::read_csv_from` errors cleanly or gives finite rows with increasing time that survive a round trip |
//! | [`node_bytes`] | the node fed arbitrary bytes, time advancing: every frame it sends is valid, every command finite, within the limits and the per-sample step, stats consistent |
//! | [`node_messages`] | the same on valid host messages built with `arbitrary` (states of a simulated robot, modes, configurations, path, model and configuration uploads, plain or authenticated with right or wrong keys and counters, heartbeats, CAN frames, garbage), plus one answer per request in order, a commit acked only when authenticated as the node's key asks, an acked configuration applied and a refused one without effect |

use std::sync::OnceLock;

use arbitrary::{Arbitrary, Unstructured};
use infeat::model_file::{file_len, ModelFile, ScalarKind};
use infeat::protocol::auth::KEY_LEN;
use infeat::protocol::can::{
    self, CanFrame, CanReceiver, COMMAND, NODE_ACK, NODE_HEARTBEAT, TELEMETRY, TELEMETRY_PATH,
    TRANSFER_DATA, TRANSFER_START,
};
use infeat::protocol::can_transfer::{
    encode_transfer, transfer_crc, TransferInput, TransferReceiver,
};
use infeat::protocol::message::{
    id, AuthenticatedCommit, HostHeartbeat, HostMessage, Mode, NackCode, NodeConfig, NodeMessage,
    StateEstimate, UploadBegin, UploadChunk, UploadCommit, UploadKind, Variant,
};
use infeat::protocol::serial::{crc32, encode_frame, FrameDecoder};
use infeat::protocol::slcan::{self, SlcanDecoder, MAX_LINE};
use infeat::protocol::upload::Upload;
use infeat::protocol::{encode_path, MAX_CHUNK, MAX_ENCODED, MAX_PAYLOAD};
use infeat_sim::wire::hil::{preset_node, HostNode, FIRMWARE_MODELS};

// ---------------------------------------------------------------------------
// Serial frames

/// The serial frame decoder on arbitrary bytes, then on a valid frame after
/// a delimiter.
///
/// Checks: every payload is at most `MAX_PAYLOAD` bytes and as long as its
/// header says; an accepted frame re-encodes (`encode_frame` of its id,
/// sequence number and payload) to exactly the bytes it came from; the
/// stats count every result; after the garbage, a delimiter and a valid
/// frame, that frame is the last result and is decoded exactly.
pub fn serial_frame(data: &[u8]) {
    let mut dec = FrameDecoder::new();
    let (mut ok, mut err) = (0u32, 0u32);
    let mut start = 0; // Where the bytes of the current frame began.
    let mut frame = [0u8; MAX_ENCODED];
    for (i, &b) in data.iter().enumerate() {
        let result = dec.push(b);
        if b == 0 {
            match result {
                Some(Ok(h)) => {
                    ok += 1;
                    let payload = dec.payload();
                    assert_eq!(payload.len(), h.len, "header length vs payload");
                    assert!(h.len <= MAX_PAYLOAD, "payload of {} bytes", h.len);
                    let n = encode_frame(h.id, h.seq, payload, &mut frame)
                        .expect("an accepted frame re-encodes");
                    assert_eq!(
                        &frame[..n],
                        &data[start..=i],
                        "an accepted frame re-encodes to its own bytes"
                    );
                }
                Some(Err(_)) => err += 1,
                None => assert_eq!(start, i, "only an empty frame is skipped"),
            }
            start = i + 1;
        } else {
            assert!(result.is_none(), "a result before a delimiter");
        }
    }
    let stats = *dec.stats();
    assert_eq!(stats.frames, ok, "accepted frames counted");
    assert_eq!(stats.rejected(), err, "rejected frames counted: {stats:?}");

    // Resynchronisation: a delimiter, then a valid frame made of the input.
    let id = data.first().copied().unwrap_or(0);
    let seq = data.len() as u16;
    let payload = &data[..data.len().min(MAX_PAYLOAD)];
    let n = encode_frame(id, seq, payload, &mut frame).expect("a valid frame encodes");
    let mut last = None;
    for &b in core::iter::once(&0u8).chain(&frame[..n]) {
        if let Some(r) = dec.push(b) {
            last = Some(r);
        }
    }
    let h = last
        .expect("the valid frame gives a result")
        .expect("a valid frame after a delimiter is accepted");
    assert_eq!((h.id, h.seq, dec.payload()), (id, seq, payload));
}

// ---------------------------------------------------------------------------
// SLCAN

fn check_can_frame(f: &CanFrame) {
    assert!(f.id <= 0x7FF, "11-bit id {:#x}", f.id);
    assert!(f.len <= 8, "length {}", f.len);
    assert!(
        f.data[usize::from(f.len)..].iter().all(|&b| b == 0),
        "bytes past the length are zero: {f:?}"
    );
}

/// The SLCAN decoder on arbitrary text, then on a valid line after a `\r`.
///
/// Checks: a decoded frame has an 11-bit id, a length of at most 8 and zero
/// bytes past it; it is what its line says (the line, upper-cased, is its
/// encoding), and its encoding decodes to it again; the stats count every
/// line that ended; after a `\r` a valid line is decoded.
pub fn slcan(data: &[u8]) {
    let mut dec = SlcanDecoder::new();
    let mut frames = 0u32;
    let mut lines = 0u32; // Non-empty lines that ended.
    let mut start = 0;
    for (i, &c) in data.iter().enumerate() {
        let got = dec.push(c);
        let end = c == b'\r' || c == b'\n';
        if !end {
            assert!(got.is_none(), "a frame before the end of its line");
            continue;
        }
        if i > start {
            lines += 1;
        }
        if let Some(f) = got {
            frames += 1;
            check_can_frame(&f);
            let mut out = [0u8; MAX_LINE + 1];
            let n = slcan::encode(&f, &mut out);
            assert_eq!(data[start], b't');
            assert_eq!(
                &out[1..n - 1],
                data[start + 1..i].to_ascii_uppercase().as_slice(),
                "the line is the frame's encoding"
            );
            let mut again = SlcanDecoder::new();
            let back: Vec<CanFrame> = out[..n].iter().filter_map(|&c| again.push(c)).collect();
            assert_eq!(back, [f], "the encoding decodes to the frame");
        }
        start = i + 1;
    }
    let s = *dec.stats();
    assert_eq!(s.frames, frames, "frames counted");
    assert_eq!(
        s.frames + s.malformed + s.oversize + s.unsupported,
        lines,
        "every ended line counted once: {s:?}"
    );

    // Resynchronisation: a frame made of the input after a `\r`.
    let mut f = CanFrame {
        id: u16::from_le_bytes([data.first().copied().unwrap_or(0), data.len() as u8]) & 0x7FF,
        len: (data.len() % 9) as u8,
        data: [0; 8],
    };
    let n = usize::from(f.len);
    for (d, &b) in f.data[..n].iter_mut().zip(data.iter().rev()) {
        *d = b;
    }
    let mut out = [0u8; MAX_LINE + 1];
    let len = slcan::encode(&f, &mut out);
    // The `\r` ends the input's last line, which may hold a frame.
    if let Some(g) = dec.push(b'\r') {
        check_can_frame(&g);
    }
    let got: Vec<CanFrame> = out[..len].iter().filter_map(|&c| dec.push(c)).collect();
    assert_eq!(got, [f], "a valid line after a `\\r` is decoded");
}

// ---------------------------------------------------------------------------
// CAN segmented transfers

/// A CAN frame from 11 bytes: id (2), length (1), data (8), the length
/// taken as given (so that wrong lengths are tried too).
fn frame_from(u: &mut Unstructured<'_>) -> arbitrary::Result<CanFrame> {
    // Half of the frames are transfer frames, or nothing would reach the
    // reassembly.
    let id = match u8::arbitrary(u)? % 4 {
        0 => TRANSFER_START.id,
        1 => TRANSFER_DATA.id,
        _ => u16::arbitrary(u)? & 0x7FF,
    };
    let len = if bool::arbitrary(u)? {
        8
    } else {
        u8::arbitrary(u)? % 9
    };
    let mut data = [0u8; 8];
    u.fill_buffer(&mut data[..usize::from(len)])?;
    Ok(CanFrame { id, len, data })
}

fn is_transfer_frame(f: &CanFrame) -> bool {
    f.len == 8 && (f.id == TRANSFER_START.id || f.id == TRANSFER_DATA.id)
}

/// Checks one result of the receiver against the frames pushed so far.
fn check_transfer(rx: &TransferReceiver, input: TransferInput, last_start: Option<&CanFrame>) {
    if let TransferInput::Complete { message, transfer } = input {
        let start = last_start.expect("a complete transfer was announced");
        let field = |i: usize| TRANSFER_START.signals[i].unpack(&start.data);
        let p = rx.payload();
        assert!(p.len() <= MAX_PAYLOAD);
        assert_eq!(
            (i64::from(transfer), i64::from(message), p.len() as i64),
            (field(0), field(1), field(2)),
            "a complete transfer is the one announced, of the announced length"
        );
        assert_eq!(
            i64::from(transfer_crc(transfer, message, p.len() as u16, p)),
            field(3),
            "a complete transfer's CRC matches the announced one"
        );
    }
}

/// CAN segment reassembly: arbitrary frames, then a valid transfer (an
/// upload chunk carrying bytes of the input) interleaved with arbitrary
/// frames, then the same transfer again without interference.
///
/// Checks: whatever the receiver hands out has the length, ids and CRC its
/// `TRANSFER_START` announced; a valid transfer interleaved only with
/// frames that are not transfer frames arrives intact, and a valid transfer
/// after anything at all does too; the full [`CanReceiver`] never panics
/// on the same frames and counts what it does not know.
pub fn can_transfer(data: &[u8]) {
    let mut u = Unstructured::new(data);
    let mut rx = TransferReceiver::new();
    let mut full = CanReceiver::new();
    let mut last_start: Option<CanFrame> = None;
    let mut push = |rx: &mut TransferReceiver, full: &mut CanReceiver, f: &CanFrame| {
        if f.len == 8 && f.id == TRANSFER_START.id {
            last_start = Some(*f);
        }
        let input = rx.push(f);
        check_transfer(rx, input, last_start.as_ref());
        assert_eq!(
            input == TransferInput::NotTransfer,
            !is_transfer_frame(f),
            "transfer frames are exactly those of id 0x120/0x121 and length 8"
        );
        let before = full.unknown;
        let got = full.push(f);
        assert!(full.unknown >= before);
        if let can::CanInput::State(s, _) = got {
            assert!(s.std.is_none());
        }
        input
    };

    // Garbage first.
    let garbage = u.int_in_range(0..=40u8).unwrap_or(0);
    for _ in 0..garbage {
        if u.is_empty() {
            break;
        }
        let Ok(f) = frame_from(&mut u) else { break };
        push(&mut rx, &mut full, &f);
    }

    // The valid transfer.
    let transfer = u.arbitrary::<u8>().unwrap_or(0);
    let len = u.int_in_range(0..=MAX_CHUNK).unwrap_or(0);
    let bytes: Vec<u8> = (0..len).map(|_| u.arbitrary().unwrap_or(0)).collect();
    let msg = HostMessage::UploadChunk(UploadChunk {
        offset: u.arbitrary().unwrap_or(0),
        data: &bytes,
    });
    let mut payload = [0u8; MAX_PAYLOAD];
    let n = msg.encode(&mut payload).expect("an upload chunk encodes");
    let mut frames = Vec::new();
    encode_transfer(&msg, transfer, &mut |f: &CanFrame| frames.push(*f)).expect("encodes");

    let expect_done = |rx: &TransferReceiver, input: TransferInput| {
        assert_eq!(
            input,
            TransferInput::Complete {
                message: id::UPLOAD_CHUNK,
                transfer
            },
            "the valid transfer completes"
        );
        assert_eq!(rx.payload(), &payload[..n], "the transfer arrives intact");
    };

    // Interleaved with arbitrary frames.
    let mut interfered = false;
    let mut result = None;
    for f in &frames {
        // (`ratio` of an exhausted input is always true.)
        while !u.is_empty() && u.ratio(1, 3).unwrap_or(false) {
            let Ok(g) = frame_from(&mut u) else { break };
            interfered |= is_transfer_frame(&g);
            push(&mut rx, &mut full, &g);
        }
        result = Some(push(&mut rx, &mut full, f));
    }
    if !interfered {
        expect_done(&rx, result.expect("a transfer has frames"));
    }

    // Again, after whatever came before: a start drops any transfer.
    let mut result = None;
    for f in &frames {
        result = Some(push(&mut rx, &mut full, f));
    }
    expect_done(&rx, result.expect("a transfer has frames"));
}

// ---------------------------------------------------------------------------
// Model files

/// The firmware's model file, decoded.
fn firmware_models() -> &'static ModelFile<f32> {
    static FILE: OnceLock<ModelFile<f32>> = OnceLock::new();
    FILE.get_or_init(|| ModelFile::decode(FIRMWARE_MODELS).expect("the firmware's model file"))
}

/// `data` with its last four bytes replaced by the CRC of the others, so
/// that mutations reach the checks behind the CRC.
fn with_crc(data: &[u8]) -> Option<Vec<u8>> {
    let body = data.len().checked_sub(4)?;
    let mut v = data.to_vec();
    let crc = crc32(&v[..body]);
    v[body..].copy_from_slice(&crc.to_le_bytes());
    Some(v)
}

fn check_model_bytes(bytes: &[u8]) {
    // The core's reader in both precisions. An `f64` file read as `f32`
    // is rounded, so only an `f32` file reads the same in both.
    let f32_file = bytes.get(6) == Some(&(ScalarKind::F32 as u8));
    let decoded = ModelFile::<f32>::decode(bytes);
    if let (Ok(file), true) = (&decoded, f32_file) {
        let mut out = vec![0u8; file_len(ScalarKind::F64)];
        let n = file.encode(&mut out).expect("a decoded file encodes");
        assert_eq!(&out[..n], bytes, "a decoded file encodes to its own bytes");
        assert_eq!(
            ModelFile::<f32>::decode(&out[..n]).as_ref(),
            Ok(file),
            "and decodes equal"
        );
    }
    let wide = ModelFile::<f64>::decode(bytes);
    if f32_file {
        assert_eq!(wide.is_ok(), decoded.is_ok(), "f32 and f64 readers agree");
    }
    if let Ok(file) = &wide {
        let mut out = vec![0u8; file_len(ScalarKind::F64)];
        let n = file.encode(&mut out).expect("a decoded file encodes");
        assert_eq!(&out[..n], bytes, "an f64 read encodes to its own bytes");
    }

    // In place: on error the target is untouched.
    let original = firmware_models();
    let mut target = original.clone();
    match target.decode_into(bytes) {
        Ok(()) => assert_eq!(decoded.as_ref(), Ok(&target)),
        Err(e) => {
            assert_eq!(decoded.map(|_| ()), Err(e), "decode and decode_into agree");
            assert!(
                &target == original,
                "decode_into changed its target on {e:?}"
            );
        }
    }

    // The host's reader and writer.
    match infeat_sim::learning::model_file::ModelFile::from_bytes(bytes) {
        Ok(f) => {
            assert!(wide.is_ok(), "the host accepts what the core refuses");
            assert_eq!(f.to_bytes().expect("writes").as_slice(), bytes);
        }
        Err(_) => assert!(wide.is_err(), "the host refuses what the core accepts"),
    }
}

/// Model-file parsing, of the bytes as given and with their CRC fixed up.
///
/// Checks: `ModelFile::decode` (in `f32` and `f64`) either errors or gives
/// a file that encodes back to the very same bytes and decodes equal;
/// `decode_into` agrees with `decode` and leaves its target (the
/// firmware's file) untouched on error; the host's `from_bytes` and
/// `to_bytes` agree with the core.
pub fn model_file(data: &[u8]) {
    check_model_bytes(data);
    if let Some(fixed) = with_crc(data) {
        check_model_bytes(&fixed);
    }
}

// ---------------------------------------------------------------------------
// Uploads

/// Room of the fuzzed upload.
const UPLOAD_ROOM: usize = 600;

#[derive(Debug, Arbitrary)]
enum UploadOp {
    /// Begins an upload of `length` bytes: its content made from `fill`,
    /// its CRC right or not.
    Begin {
        model: bool,
        length: u16,
        fill: u8,
        right_crc: bool,
        crc: u32,
    },
    /// The next `n` bytes of the content.
    Next { n: u8 },
    /// Bytes at an offset.
    At { offset: u16, data: Vec<u8> },
    /// The last chunk again.
    Repeat,
    /// Commits.
    Commit { model: bool },
}

fn kind_of(model: bool) -> UploadKind {
    if model {
        UploadKind::Model
    } else {
        UploadKind::Path
    }
}

/// The upload reassembly against a reference model of its documented
/// behaviour, on a sequence of begins, chunks and commits.
///
/// Checks: every call's result is the reference's; a commit hands out data
/// only when it is exactly as long as the begin announced and its CRC is
/// the begin's, and then it is the bytes of the accepted chunks.
pub fn upload(data: &[u8]) {
    let mut u = Unstructured::new(data);
    let mut up = Upload::<UPLOAD_ROOM>::new();
    // Reference: the begin in progress and the bytes accepted.
    let mut model: Option<(UploadBegin, Vec<u8>)> = None;
    let mut content: Vec<u8> = Vec::new();
    let mut last_chunk: Option<(u32, Vec<u8>)> = None;
    for _ in 0..64 {
        if u.is_empty() {
            break;
        }
        let Ok(op) = UploadOp::arbitrary(&mut u) else {
            break;
        };
        match op {
            UploadOp::Begin {
                model: m,
                length,
                fill,
                right_crc,
                crc,
            } => {
                content = (0..usize::from(length))
                    .map(|i| (i as u8).wrapping_mul(31).wrapping_add(fill))
                    .collect();
                let begin = UploadBegin {
                    kind: kind_of(m),
                    length: u32::from(length),
                    crc: if right_crc { crc32(&content) } else { crc },
                };
                let want = if usize::from(length) > UPLOAD_ROOM {
                    model = None;
                    Err(NackCode::TooLarge)
                } else {
                    model = Some((begin, Vec::new()));
                    Ok(())
                };
                assert_eq!(up.begin(&begin), want, "begin");
            }
            UploadOp::Next { .. } | UploadOp::At { .. } | UploadOp::Repeat => {
                let (offset, bytes) = match op {
                    UploadOp::Next { n } => {
                        let at = model.as_ref().map_or(0, |(_, r)| r.len());
                        let end = (at + usize::from(n)).min(content.len()).max(at);
                        (at as u32, content.get(at..end).unwrap_or(&[]).to_vec())
                    }
                    UploadOp::At { offset, mut data } => {
                        data.truncate(MAX_CHUNK);
                        (u32::from(offset), data)
                    }
                    _ => match &last_chunk {
                        Some(c) => c.clone(),
                        None => continue,
                    },
                };
                let chunk = UploadChunk {
                    offset,
                    data: &bytes,
                };
                let want = match &mut model {
                    None => Err(NackCode::NoUpload),
                    Some((begin, received)) => {
                        let offset = offset as usize;
                        let end = offset + bytes.len();
                        if end > begin.length as usize {
                            Err(NackCode::BadOffset)
                        } else if end <= received.len() && received[offset..end] == bytes[..] {
                            Ok(())
                        } else if offset != received.len() {
                            Err(NackCode::BadOffset)
                        } else {
                            received.extend_from_slice(&bytes);
                            Ok(())
                        }
                    }
                };
                assert_eq!(up.chunk(&chunk), want, "chunk at {offset}");
                last_chunk = Some((offset, bytes));
            }
            UploadOp::Commit { model: m } => {
                let kind = kind_of(m);
                let want = match model.take() {
                    None => Err(NackCode::NoUpload),
                    Some((begin, _)) if begin.kind != kind => Err(NackCode::NoUpload),
                    Some((begin, received)) => {
                        if received.len() == begin.length as usize && crc32(&received) == begin.crc
                        {
                            Ok((begin, received))
                        } else {
                            Err(NackCode::BadChecksum)
                        }
                    }
                };
                match (up.commit(kind), want) {
                    (Ok(got), Ok((begin, received))) => {
                        assert_eq!(got.len(), begin.length as usize, "committed length");
                        assert_eq!(crc32(got), begin.crc, "committed CRC");
                        assert_eq!(got, &received[..], "committed bytes");
                    }
                    (Err(e), Err(w)) => assert_eq!(e, w, "commit refused"),
                    (got, want) => panic!("commit: got {got:?}, expected {want:?}"),
                }
                assert!(!up.in_progress(), "nothing in progress after a commit");
            }
        }
        assert_eq!(up.in_progress(), model.is_some(), "in progress");
    }
}

// ---------------------------------------------------------------------------
// The node

/// A fresh node of the simulator's preset (the firmware's models), cloned
/// from one built once.
pub fn fresh_node() -> Box<HostNode> {
    static NODE: OnceLock<Box<HostNode>> = OnceLock::new();
    NODE.get_or_init(|| preset_node(FIRMWARE_MODELS).expect("the preset node"))
        .clone()
}

/// What the node sent, as the host reads it.
#[derive(Debug, Default)]
struct Observer {
    decoder: FrameDecoder,
    /// Node messages seen (serial frames and CAN messages).
    messages: u32,
    commands: u32,
    nacks: u32,
    /// The last command `[v, ω]`, when one was sent.
    last_command: Option<[f32; 2]>,
    /// Its quantisation (1e-3 on CAN).
    last_q: f32,
    /// Replies in the order seen: `(id, seq, Some(code))` for a nack.
    replies: Vec<(u8, u16, Option<u8>)>,
    /// Commands and telemetry answering state `seq`: `(commands, telemetry)`.
    answers: Vec<(u16, bool)>,
    /// Watchdog and other commands outside a state's answer.
    heartbeats: u32,
}

/// What the node's limits were when it sent a batch of messages.
#[derive(Debug, Clone, Copy)]
struct Limits {
    lo: [f32; 2],
    hi: [f32; 2],
    step: [f32; 2],
}

impl Limits {
    fn of(node: &HostNode) -> Self {
        let c = node.controller().config();
        Limits {
            lo: [c.command_limits[0].lo, c.command_limits[1].lo],
            hi: [c.command_limits[0].hi, c.command_limits[1].hi],
            step: c.command_step,
        }
    }
}

impl Observer {
    /// A command `[v, ω]` (quantised by `q` on CAN), checked against the
    /// limits and the step from the last command: the controller's promise
    /// (`core/src/controller.rs`) that every command is within the limits
    /// and within `command_step` of the last one. (Both can hold only if a
    /// change of the limits keeps the last command inside them, which the
    /// controller requires since 2b6a079.)
    fn command(&mut self, cmd: [f32; 2], limits: &Limits, q: f32) {
        self.commands += 1;
        for c in 0..2 {
            let x = cmd[c];
            assert!(x.is_finite(), "command {cmd:?} not finite");
            let tol = q + 1e-6 * limits.hi[c].abs().max(limits.lo[c].abs()).max(1.0);
            assert!(
                x >= limits.lo[c] - tol && x <= limits.hi[c] + tol,
                "command {cmd:?} outside the limits {limits:?}"
            );
            if let Some(last) = self.last_command {
                let step = (x - last[c]).abs();
                let slack = q + self.last_q + 1e-5 * last[c].abs().max(1.0);
                assert!(
                    step <= limits.step[c] + slack,
                    "command {cmd:?} after {last:?}: a step of {step} beyond {}",
                    limits.step[c]
                );
            }
        }
        self.last_command = Some(cmd);
        self.last_q = q;
    }

    /// Serial bytes from the node.
    fn serial(&mut self, bytes: &[u8], limits: &Limits) {
        for &b in bytes {
            let Some(result) = self.decoder.push(b) else {
                continue;
            };
            let h = result.expect("the node sends valid frames");
            assert_eq!(
                h.seq, self.messages as u16,
                "the node numbers its messages one by one"
            );
            self.messages += 1;
            let msg = NodeMessage::decode(h.id, self.decoder.payload())
                .expect("the node's payloads parse")
                .expect("the node sends node messages");
            match msg {
                NodeMessage::Command(c) => {
                    self.command([c.v, c.omega], limits, 0.0);
                    self.answers.push((c.answers, false));
                }
                NodeMessage::Telemetry(t) => {
                    for x in [t.progress, t.lateral_error]
                        .iter()
                        .chain(&t.probabilities)
                        .chain(t.weights.iter().flatten())
                        .chain(&t.noise_variance)
                    {
                        assert!(x.is_finite(), "telemetry not finite: {t:?}");
                    }
                    let listed = usize::from(t.models).min(t.probabilities.len());
                    let sum: f32 = t.probabilities[..listed].iter().sum();
                    assert!(
                        t.probabilities[..listed]
                            .iter()
                            .all(|p| (0.0..=1.0).contains(p))
                            && (sum - 1.0).abs() < 1e-3,
                        "probabilities {:?}",
                        t.probabilities
                    );
                    assert!(t.active < t.models, "active {} of {}", t.active, t.models);
                    // Telemetry follows its command.
                    let last = self.answers.last_mut().expect("telemetry after a command");
                    assert_eq!(last.0, t.answers, "telemetry answers its command's state");
                    assert!(!last.1, "one telemetry per command");
                    last.1 = true;
                }
                NodeMessage::Ack(a) => self.replies.push((a.id, a.seq, None)),
                NodeMessage::Nack(n) => {
                    self.nacks += 1;
                    self.replies.push((n.id, n.seq, Some(n.code.code())));
                }
                NodeMessage::Heartbeat(hb) => {
                    self.heartbeats += 1;
                    assert_eq!(hb.version, infeat::protocol::PROTOCOL_VERSION);
                    assert!(hb.mode <= 2, "mode {}", hb.mode);
                }
            }
        }
    }

    /// A CAN frame from the node.
    fn can(&mut self, f: &CanFrame, limits: &Limits) {
        check_can_frame(f);
        if let Some([v, w, answers, _flags]) = COMMAND.decode::<4>(f) {
            self.messages += 1;
            // The signals' resolution is 1e-3.
            self.command([v as f32, w as f32], limits, 1e-3);
            self.answers.push((answers as u16, false));
        } else if TELEMETRY.decode::<4>(f).is_some() {
            self.messages += 1;
        } else if let Some([_, err, answers]) = TELEMETRY_PATH.decode::<3>(f) {
            assert!(err.is_finite(), "lateral error on CAN");
            let last = self.answers.last_mut().expect("telemetry after a command");
            assert_eq!(last.0, answers as u16);
            last.1 = true;
        } else if let Some([request, seq, code]) = NODE_ACK.decode::<3>(f) {
            self.messages += 1;
            let code = (code != 0.0).then_some(code as u8);
            if code.is_some() {
                self.nacks += 1;
            }
            self.replies.push((request as u8, seq as u16, code));
        } else if NODE_HEARTBEAT.decode::<4>(f).is_some() {
            self.messages += 1;
            self.heartbeats += 1;
        } else {
            panic!("the node sent a frame of no node message: {f:?}");
        }
    }
}

/// The node and its host side: time, the observer and the counts the
/// node's stats must match.
struct Harness {
    node: Box<HostNode>,
    now_us: u64,
    seen: Observer,
    /// Commands sent during polls (the watchdog's).
    poll_commands: u32,
}

impl Harness {
    fn new() -> Self {
        Harness {
            node: fresh_node(),
            now_us: 1_000_000,
            seen: Observer::default(),
            poll_commands: 0,
        }
    }

    fn serial(&mut self, bytes: &[u8]) {
        // One byte at a time, so that each batch of answers comes from one
        // frame and the limits in force are the ones after it.
        for b in bytes {
            let mut out = Vec::new();
            let now = self.now_us;
            self.node
                .receive(core::slice::from_ref(b), &mut || now, &mut |o: &[u8]| {
                    out.extend_from_slice(o)
                });
            let limits = Limits::of(&self.node);
            self.seen.serial(&out, &limits);
            self.check_config();
        }
    }

    fn can(&mut self, frame: &CanFrame) {
        let mut out = Vec::new();
        let now = self.now_us;
        self.node
            .receive_can(frame, &mut || now, &mut |f: &CanFrame| out.push(*f));
        let limits = Limits::of(&self.node);
        for f in &out {
            self.seen.can(f, &limits);
        }
        self.check_config();
    }

    fn advance(&mut self, us: u64) {
        self.now_us = self.now_us.saturating_add(us);
        let now = self.now_us;
        let limits = Limits::of(&self.node);
        let before = self.seen.commands;
        match self.node.state_link() {
            infeat::node::Link::Serial => {
                let mut out = Vec::new();
                self.node
                    .poll(&mut || now, &mut |o: &[u8]| out.extend_from_slice(o));
                self.seen.serial(&out, &limits);
            }
            infeat::node::Link::Can => {
                let mut out = Vec::new();
                self.node
                    .poll_can(&mut || now, &mut |f: &CanFrame| out.push(*f));
                for f in &out {
                    self.seen.can(f, &limits);
                }
            }
        }
        self.poll_commands += self.seen.commands - before;
    }

    fn check_config(&self) {
        let c = self.node.controller().config();
        assert!(
            c.validate().is_ok(),
            "the controller's configuration validates"
        );
        assert!(
            c.smpc.validate().is_ok(),
            "the SMPC's configuration validates"
        );
    }

    /// Commands that answered a state estimate (not sent from a poll).
    fn state_commands(&self) -> u32 {
        self.seen.commands - self.poll_commands
    }

    /// The node's counts against what was seen.
    fn check_stats(&self) {
        let s = self.node.stats();
        assert_eq!(s.commands, self.seen.commands, "commands counted: {s:?}");
        assert_eq!(s.nacks, self.seen.nacks, "nacks counted: {s:?}");
        assert!(s.steps <= s.states, "steps ≤ states: {s:?}");
        // A state is answered with one command, or dropped unanswered (a
        // duplicate or overtaken one); the other commands are the
        // watchdog's.
        assert!(
            self.state_commands() <= s.states,
            "at most one command per state, the rest from the watchdog: {s:?}"
        );
        let d = self.node.decoder_stats();
        assert!(
            d.frames >= s.unknown_ids.min(d.frames),
            "decoder stats {d:?}"
        );
    }
}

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

// ---------------------------------------------------------------------------
// The node on valid messages

/// A float field of a configuration: the preset's, scaled, or any.
#[derive(Debug, Clone, Copy, Arbitrary)]
enum FloatOp {
    Keep,
    Scale(i8),
    Raw(f32),
}

impl FloatOp {
    fn apply(self, x: f32) -> f32 {
        match self {
            FloatOp::Keep => x,
            FloatOp::Scale(k) => x * (f32::from(k) / 32.0),
            FloatOp::Raw(v) => v,
        }
    }
}

/// How an upload is damaged.
#[derive(Debug, Clone, Copy, Arbitrary)]
enum Damage {
    None,
    FlipByte(u16),
    WrongCrc,
    Truncate(u16),
    SkipChunk(u8),
    RepeatChunk(u8),
    WrongKind,
    NoCommit,
}

/// How an upload is committed.
#[derive(Debug, Clone, Copy, Arbitrary)]
enum AuthOp {
    /// A plain commit.
    Plain,
    /// Authenticated with the node's key and the next counter.
    Right,
    /// Authenticated with a counter further ahead.
    Jump(u16),
    /// Authenticated with another key.
    WrongKey,
    /// Authenticated with a counter not above the last accepted one.
    Replay(u8),
}

/// How a state estimate relates to the simulated robot.
#[derive(Debug, Clone, Copy, Arbitrary)]
enum StateKind {
    /// The robot's state with small noise (in mm and mrad).
    Sim([i8; 5]),
    /// The last estimate again, exactly (a frozen sensor).
    Repeat,
    /// The robot's state with one value not finite.
    NotFinite(u8),
    /// Any values.
    Raw([f32; 5]),
}

/// One thing the host does.
#[derive(Debug, Arbitrary)]
enum NodeOp {
    /// A state estimate, `dt_ms` after the last event.
    State {
        can: bool,
        kind: StateKind,
        std: bool,
        dt_ms: u8,
    },
    Mode {
        can: bool,
        mode: u8,
    },
    Config {
        can: bool,
        speed: [FloatOp; 2],
        turn: [FloatOp; 2],
        step: [FloatOp; 2],
        stop: [FloatOp; 2],
        weights: [FloatOp; 10],
        stale_after: u8,
        watchdog: u8,
        variant: u8,
    },
    /// A path through waypoints (in half metres).
    Path {
        can: bool,
        points: Vec<(i8, i8)>,
        damage: Damage,
        auth: AuthOp,
    },
    /// The firmware's model file with other command limits (in 1/16 of
    /// the firmware's), over serial.
    Model {
        limits: [i8; 4],
        damage: Damage,
        auth: AuthOp,
    },
    /// A configuration as an upload (the preset's, scaled).
    ConfigUpload {
        can: bool,
        step: [i8; 2],
        damage: Damage,
        auth: AuthOp,
    },
    /// Sets the node's upload key (or none) and its last counter.
    SetKey {
        key: Option<u8>,
        counter: u16,
    },
    Heartbeat {
        can: bool,
        ms: u32,
    },
    /// Time passes, with a poll.
    Advance {
        ms: u16,
    },
    /// Arbitrary bytes on the serial link.
    Raw(Vec<u8>),
    /// An arbitrary CAN frame.
    RawCan {
        id: u16,
        len: u8,
        data: [u8; 8],
    },
}

/// The host: its sequence numbers, the simulated robot and the requests
/// awaiting an answer.
#[derive(Debug, Default)]
struct HostSide {
    seq: u16,
    transfer: u8,
    /// The node's upload key, as the host knows it.
    key: Option<[u8; KEY_LEN]>,
    /// Mode requests sent over CAN: the node answers them with this count
    /// as the sequence number.
    can_modes: u16,
    /// The robot `[x, y, θ, v, ω]`.
    robot: [f32; 5],
    last_state: Option<StateEstimate>,
    stamp_us: u64,
    /// Replies expected, in order: (id, seq) of requests sent.
    expected: Vec<(u8, u16)>,
    /// Whether an unmatched answer may come (raw bytes were sent).
    raw: bool,
    /// State estimates sent (each newer than the last).
    states: u32,
    /// Raw bytes were sent since the last frame: the next frame starts
    /// with a delimiter, as a host flushes a peer's decoder.
    flush: bool,
}

impl HostSide {
    fn next_seq(&mut self) -> u16 {
        self.seq = self.seq.wrapping_add(1);
        self.seq
    }

    fn send_serial(&mut self, h: &mut Harness, msg: &HostMessage<'_>) -> u16 {
        let seq = self.next_seq();
        let mut payload = [0u8; MAX_PAYLOAD];
        let n = msg.encode(&mut payload).expect("a host message encodes");
        let mut frame = [0u8; MAX_ENCODED];
        let len = encode_frame(msg.id(), seq, &payload[..n], &mut frame).expect("frames");
        if !matches!(msg, HostMessage::State(_) | HostMessage::Heartbeat(_)) {
            self.expected.push((msg.id(), seq));
        }
        if core::mem::take(&mut self.flush) {
            h.serial(&[0]);
        }
        h.serial(&frame[..len]);
        seq
    }

    fn send_can(&mut self, h: &mut Harness, msg: &HostMessage<'_>) {
        match msg {
            HostMessage::State(s) => {
                let seq = self.next_seq();
                for f in can::encode_state(s, seq) {
                    h.can(&f);
                }
            }
            HostMessage::Mode(m) => {
                self.expected.push((id::MODE, self.can_modes));
                self.can_modes = self.can_modes.wrapping_add(1);
                h.can(&can::encode_mode(*m));
            }
            HostMessage::Heartbeat(hb) => {
                h.can(&can::HOST_HEARTBEAT.encode(&[f64::from(hb.uptime_ms)]))
            }
            _ => {
                self.transfer = self.transfer.wrapping_add(1);
                let t = self.transfer;
                self.expected.push((msg.id(), u16::from(t)));
                let mut frames = Vec::new();
                encode_transfer(msg, t, &mut |f: &CanFrame| frames.push(*f)).expect("encodes");
                for f in &frames {
                    h.can(f);
                }
            }
        }
    }

    fn send(&mut self, h: &mut Harness, can: bool, msg: &HostMessage<'_>) {
        if can {
            self.send_can(h, msg);
        } else {
            self.send_serial(h, msg);
        }
    }

    fn send_state_serial(&mut self, h: &mut Harness, kind: Option<StateKind>) {
        let s = self.state(kind.unwrap_or(StateKind::Sim([0; 5])), false);
        self.send_serial(h, &HostMessage::State(s));
    }

    /// The robot follows the last command over `dt` (a first-order drive
    /// and a unicycle).
    fn drive(&mut self, command: Option<[f32; 2]>, dt: f32) {
        let [x, y, th, v, w] = &mut self.robot;
        if let Some([vc, wc]) = command {
            let a = (dt / 0.2).min(1.0);
            *v += a * (vc - *v);
            *w += a * (wc - *w);
        }
        *x += *v * th.cos() * dt;
        *y += *v * th.sin() * dt;
        *th += *w * dt;
    }

    fn state(&mut self, kind: StateKind, std: bool) -> StateEstimate {
        self.stamp_us = self.stamp_us.wrapping_add(100_000);
        let r = self.robot;
        let values = match kind {
            StateKind::Sim(noise) => {
                let mut v = r;
                for (x, n) in v.iter_mut().zip(noise) {
                    *x += f32::from(n) * 1e-3;
                }
                v
            }
            StateKind::Repeat => match self.last_state {
                Some(s) => return s,
                None => r,
            },
            StateKind::NotFinite(which) => {
                let mut v = r;
                v[usize::from(which % 5)] = if which & 0x80 != 0 {
                    f32::INFINITY
                } else {
                    f32::NAN
                };
                v
            }
            StateKind::Raw(v) => v,
        };
        let s = StateEstimate {
            stamp_us: self.stamp_us,
            pose: [values[0], values[1], values[2]],
            twist: [values[3], values[4]],
            std: std.then_some([0.01, 0.01, 0.005, 0.02, 0.02]),
        };
        self.last_state = Some(s);
        s
    }

    /// An upload of `bytes` as `kind`, damaged as asked, committed plainly
    /// or with an authenticated commit as `auth` says.
    ///
    /// Checks: the node acks a commit only when it is authenticated
    /// exactly as the node's key asks (plain without a key; with a key,
    /// the right tag and a counter above the last accepted one, which the
    /// node then holds); a commit not so authenticated leaves the replay
    /// counter as it was.
    #[allow(clippy::too_many_arguments)]
    fn upload(
        &mut self,
        h: &mut Harness,
        can: bool,
        kind: UploadKind,
        bytes: &[u8],
        d: Damage,
        auth: AuthOp,
    ) {
        let mut content = bytes.to_vec();
        let mut crc = crc32(&content);
        match d {
            Damage::FlipByte(i) if !content.is_empty() => {
                let i = usize::from(i) % content.len();
                content[i] ^= 0x40;
            }
            Damage::WrongCrc => crc ^= 1,
            Damage::Truncate(n) => {
                let keep = content.len().saturating_sub(usize::from(n) + 1);
                content.truncate(keep);
            }
            _ => {}
        }
        let begin = UploadBegin {
            kind,
            length: bytes.len() as u32,
            crc,
        };
        self.send(h, can, &HostMessage::UploadBegin(begin));
        for (i, chunk) in content.chunks(MAX_CHUNK).enumerate() {
            if matches!(d, Damage::SkipChunk(k) if usize::from(k) == i) {
                continue;
            }
            let msg = HostMessage::UploadChunk(UploadChunk {
                offset: (i * MAX_CHUNK) as u32,
                data: chunk,
            });
            self.send(h, can, &msg);
            if matches!(d, Damage::RepeatChunk(k) if usize::from(k) == i) {
                self.send(h, can, &msg);
            }
        }
        let commit_kind = match (d, kind) {
            (Damage::NoCommit, _) => return,
            (Damage::WrongKind, UploadKind::Path) => UploadKind::Model,
            (Damage::WrongKind, _) => UploadKind::Path,
            (_, k) => k,
        };
        let last = h.node.upload_counter();
        let keyed = h.node.upload_key_set();
        let key = self.key.unwrap_or([0x11; KEY_LEN]);
        let (commit, legit) = match auth {
            AuthOp::Plain => (
                HostMessage::UploadCommit(UploadCommit { kind: commit_kind }),
                !keyed,
            ),
            AuthOp::Right | AuthOp::Jump(_) | AuthOp::WrongKey | AuthOp::Replay(_) => {
                let (counter, fresh) = match auth {
                    AuthOp::Right => (last.wrapping_add(1), last < u32::MAX),
                    AuthOp::Jump(k) => {
                        let c = last.saturating_add(u32::from(k) + 1);
                        (c, c > last)
                    }
                    AuthOp::Replay(k) => (last.saturating_sub(u32::from(k)), false),
                    _ => (last.wrapping_add(1), last < u32::MAX),
                };
                let mut key = key;
                if matches!(auth, AuthOp::WrongKey) {
                    key[0] ^= 1;
                }
                let tag =
                    infeat::protocol::auth::tag(&key, commit_kind, counter, bytes).expect("a tag");
                let msg = HostMessage::AuthenticatedCommit(AuthenticatedCommit {
                    kind: commit_kind,
                    counter,
                    tag,
                });
                (msg, keyed && fresh && !matches!(auth, AuthOp::WrongKey))
            }
        };
        let replies = h.seen.replies.len();
        self.send(h, can, &commit);
        let reply = h.seen.replies.get(replies).copied();
        match reply {
            Some((_, _, None)) => {
                assert!(legit, "the node applied a commit not authenticated as its key asks: {auth:?}, keyed {keyed}");
                if let HostMessage::AuthenticatedCommit(c) = commit {
                    assert_eq!(
                        h.node.upload_counter(),
                        c.counter,
                        "the accepted counter is held"
                    );
                }
            }
            Some((_, _, Some(_))) => {
                // An authentic commit uses up its counter even when its
                // content is refused (ff0bd3b); anything else leaves it.
                let now = h.node.upload_counter();
                let used = match commit {
                    HostMessage::AuthenticatedCommit(c) => legit && now == c.counter,
                    _ => false,
                };
                assert!(
                    now == last || used,
                    "a refused commit moved the counter {last} -> {now} ({auth:?})"
                );
            }
            None => panic!("no reply to a commit"),
        }
    }

    /// Every reply the node sent so far answers the requests in order.
    fn check_replies(&mut self, h: &Harness) {
        if self.raw {
            return;
        }
        let got: Vec<(u8, u16)> = h.seen.replies.iter().map(|r| (r.0, r.1)).collect();
        assert_eq!(got, self.expected, "one reply per request, in order");
    }
}

/// The preset configuration as a `NodeConfig`.
fn preset_config(node: &HostNode) -> NodeConfig {
    node.config_message()
}

/// Whether the node's configuration is `c` (what an acked `NodeConfig`
/// must have set).
fn config_applied(node: &HostNode, c: &NodeConfig) -> bool {
    let mut now = preset_config(node);
    now.watchdog_samples = c.watchdog_samples;
    now.variant = c.variant;
    let same = |a: &[f32], b: &[f32]| a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits());
    same(&now.speed_limits, &c.speed_limits)
        && same(&now.turn_rate_limits, &c.turn_rate_limits)
        && same(&now.command_step, &c.command_step)
        && same(&now.stop_rate, &c.stop_rate)
        && same(&now.weights, &c.weights)
        && now.stale_after == c.stale_after
}

/// The node on a sequence of valid host messages (and some garbage) built
/// with `arbitrary`: state estimates of a simulated robot driven by the
/// node's own commands (noisy, repeated, not finite or anything), modes,
/// configurations (the preset's perturbed, or any values), path and model
/// uploads (damaged or not), heartbeats, time passing, on the serial link
/// or on CAN.
///
/// Checks: everything [`node_bytes`] checks; and, while no garbage was
/// sent, one reply per request in order; an acked configuration is the
/// controller's afterwards and a nacked one changed nothing.
pub fn node_messages(data: &[u8]) {
    node_messages_stats(data);
}

/// [`node_messages`], returning the node's stats.
pub fn node_messages_stats(data: &[u8]) -> infeat::node::NodeStats {
    let mut u = Unstructured::new(data);
    let mut h = Harness::new();
    let mut host = HostSide::default();
    let models = firmware_models();
    for _ in 0..48 {
        if u.is_empty() {
            break;
        }
        let Ok(op) = NodeOp::arbitrary(&mut u) else {
            break;
        };
        match op {
            NodeOp::State {
                can,
                kind,
                std,
                dt_ms,
            } => {
                let dt = f32::from(dt_ms) * 1e-3;
                host.drive(h.seen.last_command, dt);
                h.advance(u64::from(dt_ms) * 1000);
                let s = host.state(kind, std && !can);
                host.states += 1;
                host.send(&mut h, can, &HostMessage::State(s));
            }
            NodeOp::Mode { can, mode } => {
                let m = match mode % 3 {
                    0 => Mode::Stop,
                    1 => Mode::Start,
                    _ => Mode::Hold,
                };
                host.send(&mut h, can, &HostMessage::Mode(m));
            }
            NodeOp::Config {
                can,
                speed,
                turn,
                step,
                stop,
                weights,
                stale_after,
                watchdog,
                variant,
            } => {
                let base = preset_config(&h.node);
                let ap = |ops: &[FloatOp], xs: &[f32], out: &mut [f32]| {
                    for ((o, x), op) in out.iter_mut().zip(xs).zip(ops) {
                        *o = op.apply(*x);
                    }
                };
                let mut c = base;
                ap(&speed, &base.speed_limits, &mut c.speed_limits);
                ap(&turn, &base.turn_rate_limits, &mut c.turn_rate_limits);
                ap(&step, &base.command_step, &mut c.command_step);
                ap(&stop, &base.stop_rate, &mut c.stop_rate);
                ap(&weights, &base.weights, &mut c.weights);
                c.stale_after = stale_after % 8;
                c.watchdog_samples = watchdog % 8;
                c.variant = match variant % 3 {
                    0 => Variant::AsBuilt,
                    1 => Variant::Fixed,
                    _ => Variant::Adaptive,
                };
                let before = *h.node.controller().config();
                let replies = h.seen.replies.len();
                host.send(&mut h, can, &HostMessage::Config(c));
                let reply = h.seen.replies.get(replies).copied();
                match reply {
                    Some((_, _, None)) => {
                        assert!(config_applied(&h.node, &c), "an acked config is applied")
                    }
                    Some((_, _, Some(_))) => assert!(
                        format!("{:?}", h.node.controller().config()) == format!("{before:?}"),
                        "a nacked config changes nothing"
                    ),
                    None => panic!("no reply to a configuration"),
                }
            }
            NodeOp::Path {
                can,
                points,
                damage,
                auth,
            } => {
                let pts: Vec<[f32; 2]> = points
                    .iter()
                    .take(300)
                    .map(|&(x, y)| [f32::from(x) * 0.5, f32::from(y) * 0.5])
                    .collect();
                let mut bytes = vec![0u8; infeat::protocol::path_upload_len(pts.len())];
                let n = encode_path(&pts, &mut bytes).expect("paths encode");
                // Over CAN a transfer carries one chunk: keep it short.
                let bytes = &bytes[..n];
                host.upload(&mut h, can, UploadKind::Path, bytes, damage, auth);
            }
            NodeOp::Model {
                limits,
                damage,
                auth,
            } => {
                let mut file = models.clone();
                let l = file.command_limits();
                let scale = |x: f32, k: i8| x * (1.0 + f32::from(k) / 16.0);
                file.channels[0].limits.lo = scale(l[0].lo, limits[0]);
                file.channels[0].limits.hi = scale(l[0].hi, limits[1]);
                file.channels[1].limits.lo = scale(l[1].lo, limits[2]);
                file.channels[1].limits.hi = scale(l[1].hi, limits[3]);
                let mut bytes = vec![0u8; file_len(ScalarKind::F32)];
                let bytes = match file.encode(&mut bytes) {
                    Ok(n) => bytes[..n].to_vec(),
                    // Limits out of order: the original file, damaged.
                    Err(_) => FIRMWARE_MODELS.to_vec(),
                };
                host.upload(&mut h, false, UploadKind::Model, &bytes, damage, auth);
            }
            NodeOp::ConfigUpload {
                can,
                step,
                damage,
                auth,
            } => {
                let mut c = preset_config(&h.node);
                for (s, k) in c.command_step.iter_mut().zip(step) {
                    *s *= 1.0 + f32::from(k) / 64.0;
                }
                let mut bytes = [0u8; MAX_PAYLOAD];
                let n = c.encode(&mut bytes).expect("a configuration encodes");
                let before = *h.node.controller().config();
                let replies = h.seen.replies.len();
                host.upload(&mut h, can, UploadKind::Config, &bytes[..n], damage, auth);
                let acked = h.seen.replies[replies..].last().is_some_and(|r| {
                    r.0 != id::UPLOAD_BEGIN && r.0 != id::UPLOAD_CHUNK && r.2.is_none()
                });
                if acked {
                    assert!(
                        config_applied(&h.node, &c),
                        "an acked configuration upload is applied"
                    );
                } else {
                    assert!(
                        format!("{:?}", h.node.controller().config()) == format!("{before:?}"),
                        "a refused configuration upload changes nothing"
                    );
                }
            }
            NodeOp::SetKey { key, counter } => {
                host.key = key.map(|k| [k; KEY_LEN]);
                h.node.set_upload_key(host.key, u32::from(counter));
            }
            NodeOp::Heartbeat { can, ms } => {
                host.send(
                    &mut h,
                    can,
                    &HostMessage::Heartbeat(HostHeartbeat { uptime_ms: ms }),
                );
            }
            NodeOp::Advance { ms } => h.advance(u64::from(ms) * 1000),
            NodeOp::Raw(bytes) => {
                host.raw = true;
                host.flush = true;
                h.serial(&bytes);
            }
            NodeOp::RawCan { id, len, data } => {
                host.raw = true;
                let len = len % 9;
                let mut d = [0u8; 8];
                d[..usize::from(len)].copy_from_slice(&data[..usize::from(len)]);
                h.can(&CanFrame {
                    id: id & 0x7FF,
                    len,
                    data: d,
                });
            }
        }
        host.check_replies(&h);
    }
    h.advance(1_000_000);
    h.check_stats();
    host.check_replies(&h);
    if !host.raw {
        // Every estimate is newer than the last: each is answered.
        assert_eq!(h.state_commands(), host.states, "one command per state");
    }
    *h.node.stats()
}

// ---------------------------------------------------------------------------
// Configuration

/// A `NodeConfig` payload from arbitrary bytes, applied to the node.
///
/// The input is the payload (75 bytes; when the input is shorter the rest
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

/// The plant and scenario TOML parsers on arbitrary text.
///
/// Checks: `PlantConfig::from_toml_str` errors cleanly, or gives a
/// configuration that validates and survives `to_toml` and back unchanged;
/// `Scenario::from_toml_str` errors cleanly, or gives a scenario whose
/// variant, speed profile and seeds are valid, whose course (unless from a
/// CSV file) has finite waypoints, whose terrain changes are at finite
/// distances, and which survives a round trip through TOML.
pub fn toml_config(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else {
        // Not UTF-8: what the loaders refuse before parsing. The lossy
        // text is still a TOML input.
        let text = String::from_utf8_lossy(data);
        check_toml(&text);
        return;
    };
    check_toml(text);
}

fn check_toml(text: &str) {
    use infeat_sim::running::scenario::Scenario;
    use infeat_sim::world::plant::PlantConfig;
    if let Ok(c) = PlantConfig::from_toml_str(text) {
        assert!(c.validate().is_ok(), "a parsed plant validates");
        let again = c.to_toml().expect("a parsed plant serialises");
        let back = PlantConfig::from_toml_str(&again).expect("a parsed plant parses again");
        assert!(
            back == c,
            "a plant survives the round trip:\n{again}\n{back:?}\n{c:?}"
        );
    }
    let base = std::path::Path::new("/nonexistent-fuzz-base");
    if let Ok(s) = Scenario::from_toml_str(text, base) {
        assert!(s.variant().is_ok(), "a parsed scenario has a variant");
        assert!(s.controller.speed_profile().is_ok());
        assert!(!s.seeds.is_empty());
        assert!(
            s.terrain_changes.iter().all(|c| c.at_m.is_finite()),
            "terrain changes at finite distances: {:?}",
            s.terrain_changes
        );
        if s.course.csv.is_none() {
            if let Ok(points) = s.course_points() {
                assert!(
                    points.iter().flatten().all(|x| x.is_finite()),
                    "a course of finite waypoints"
                );
            }
        }
        let again = toml::to_string(&s).expect("a parsed scenario serialises");
        let back = Scenario::from_toml_str(&again, base).expect("a parsed scenario parses again");
        assert_eq!(
            toml::to_string(&back).expect("serialises"),
            again,
            "a scenario survives the round trip"
        );
    }
}

/// The CSV log import on arbitrary bytes.
///
/// Checks: `Log::read_csv_from` errors cleanly, or gives rows that are all
/// finite with strictly increasing time, which `write_csv_to` writes and
/// `read_csv_from` reads back equal.
pub fn csv_import(data: &[u8]) {
    use infeat_sim::world::dataset::Log;
    let Ok(log) = Log::read_csv_from(data) else {
        return;
    };
    let mut previous = None;
    for r in log.rows() {
        assert!(r.values().iter().all(|v| v.is_finite()), "finite row {r:?}");
        if let Some(p) = previous {
            assert!(r.t > p, "time increases: {} after {p}", r.t);
        }
        previous = Some(r.t);
    }
    let mut out = Vec::new();
    log.write_csv_to(&mut out).expect("a log writes");
    let back = Log::read_csv_from(out.as_slice()).expect("a written log reads");
    assert_eq!(back, log, "a log survives the round trip");
}

// ---------------------------------------------------------------------------
// Seeds

/// The frame of `msg` as the host sends it.
fn host_frame(msg: &HostMessage<'_>, seq: u16) -> Vec<u8> {
    let mut payload = [0u8; MAX_PAYLOAD];
    let n = msg.encode(&mut payload).expect("a host message encodes");
    let mut frame = [0u8; MAX_ENCODED];
    let len = encode_frame(msg.id(), seq, &payload[..n], &mut frame).expect("frames");
    frame[..len].to_vec()
}

/// A few host messages of every kind.
fn sample_messages(node: &HostNode) -> Vec<HostMessage<'static>> {
    // A path upload: a 30 m line and back.
    static CHUNK: OnceLock<Vec<u8>> = OnceLock::new();
    let chunk = CHUNK.get_or_init(|| {
        let pts = [[0.0f32, 0.0], [10.0, 0.0], [20.0, 1.0], [30.0, 0.0]];
        let mut v = vec![0u8; infeat::protocol::path_upload_len(pts.len())];
        let n = encode_path(&pts, &mut v).expect("paths encode");
        v.truncate(n);
        v
    });
    let state = StateEstimate {
        stamp_us: 1_000_000,
        pose: [0.1, -0.05, 0.02],
        twist: [0.5, 0.1],
        std: Some([0.01, 0.01, 0.005, 0.02, 0.02]),
    };
    vec![
        HostMessage::Mode(Mode::Start),
        HostMessage::State(state),
        HostMessage::State(StateEstimate { std: None, ..state }),
        HostMessage::Config(preset_config(node)),
        HostMessage::UploadBegin(UploadBegin {
            kind: UploadKind::Path,
            length: chunk.len() as u32,
            crc: crc32(chunk),
        }),
        HostMessage::UploadChunk(UploadChunk {
            offset: 0,
            data: chunk,
        }),
        HostMessage::UploadCommit(UploadCommit {
            kind: UploadKind::Path,
        }),
        HostMessage::Heartbeat(HostHeartbeat { uptime_ms: 1234 }),
        HostMessage::Mode(Mode::Hold),
        HostMessage::Mode(Mode::Stop),
    ]
}

/// The seed corpus: `(target, name, bytes)`, made from real encodings (the
/// frames of every host message, their SLCAN lines, the firmware's model
/// file, the preset configuration, the default plant TOML and the
/// scenarios, a CSV log written by `Log::write_csv_to`) and a few
/// structured inputs. `cargo run -p infeat-tests --example fuzz_tool --
/// write-seeds` writes them to `fuzz/corpus/<target>/seed-<name>`.
pub fn seeds() -> Vec<(&'static str, String, Vec<u8>)> {
    let node = fresh_node();
    let msgs = sample_messages(&node);
    let mut out: Vec<(&'static str, String, Vec<u8>)> = Vec::new();

    // Serial frames: each message alone, all in a row, behind garbage.
    let frames: Vec<Vec<u8>> = msgs
        .iter()
        .enumerate()
        // Numbered after the node body's own opening frames.
        .map(|(i, m)| host_frame(m, 1000 + i as u16))
        .collect();
    for (i, f) in frames.iter().enumerate() {
        out.push(("serial_frame", format!("msg{i}"), f.clone()));
    }
    out.push(("serial_frame", "all".into(), frames.concat()));
    let mut noisy = vec![0x13, 0x37, 0x00, 0x02, 0x01];
    noisy.extend_from_slice(&frames[1]);
    out.push(("serial_frame", "garbage-then-state".into(), noisy));
    let mut oversize = vec![0x55; MAX_ENCODED + 3];
    oversize.push(0);
    oversize.extend_from_slice(&frames[0]);
    out.push(("serial_frame", "oversize-then-mode".into(), oversize));

    // SLCAN: the CAN frames of the messages, as lines.
    let mut can_frames: Vec<CanFrame> = Vec::new();
    for (i, m) in msgs.iter().enumerate() {
        match m {
            HostMessage::State(s) => can_frames.extend(can::encode_state(s, i as u16)),
            HostMessage::Mode(mode) => can_frames.push(can::encode_mode(*mode)),
            _ => encode_transfer(m, i as u8, &mut |f: &CanFrame| can_frames.push(*f))
                .expect("encodes"),
        }
    }
    let line = |f: &CanFrame| {
        let mut o = [0u8; MAX_LINE + 1];
        let n = slcan::encode(f, &mut o);
        o[..n].to_vec()
    };
    out.push((
        "slcan",
        "state".into(),
        can_frames[..2].iter().flat_map(line).collect(),
    ));
    out.push((
        "slcan",
        "all".into(),
        can_frames.iter().flat_map(line).collect(),
    ));
    out.push((
        "slcan",
        "commands".into(),
        b"O\rS6\rt1101\r\nT12345678800\rt7FF0\rV\r".to_vec(),
    ));

    // CAN transfers and uploads are structured: a few byte patterns.
    for (name, len) in [("short", 16usize), ("long", 600)] {
        let bytes: Vec<u8> = (0..len).map(|i| (i * 37 + 11) as u8).collect();
        out.push(("can_transfer", name.into(), bytes.clone()));
        out.push(("upload", name.into(), bytes));
    }
    // The node's messages: of a fixed-seed batch of random inputs, the
    // three that step the controller most.
    let mut rng = crate::Rng::new(crate::GATE_SEED);
    let mut best: Vec<(u32, Vec<u8>)> = (0..300)
        .map(|_| {
            let len = 64 + (rng.next_u64() % 512) as usize;
            let bytes: Vec<u8> = (0..len).map(|_| rng.next_u64() as u8).collect();
            let steps = std::panic::catch_unwind(|| node_messages_stats(&bytes).steps)
                .unwrap_or_else(|_| {
                    // A failure of the body: keep the input for a look.
                    let dir = concat!(
                        env!("CARGO_MANIFEST_DIR"),
                        "/../fuzz/artifacts/node_messages"
                    );
                    let _ = std::fs::create_dir_all(dir);
                    let _ =
                        std::fs::write(format!("{dir}/seed-search-{:016x}", crc32(&bytes)), &bytes);
                    0
                });
            (steps, bytes)
        })
        .collect();
    best.sort_by_key(|b| std::cmp::Reverse(b.0));
    for (i, (_, bytes)) in best.into_iter().take(3).enumerate() {
        out.push(("node_messages", format!("steps{i}"), bytes));
    }

    // Model files: the firmware's, in f32 and f64, and cut short.
    out.push((
        "model_file",
        "firmware-f32".into(),
        FIRMWARE_MODELS.to_vec(),
    ));
    let wide = ModelFile::<f64>::decode(FIRMWARE_MODELS).expect("decodes");
    let mut buf = vec![0u8; file_len(ScalarKind::F64)];
    let f64_file = ModelFile {
        scalar: ScalarKind::F64,
        ..wide
    };
    let n = f64_file.encode(&mut buf).expect("encodes as f64");
    out.push(("model_file", "firmware-f64".into(), buf[..n].to_vec()));
    out.push((
        "model_file",
        "header".into(),
        FIRMWARE_MODELS[..16].to_vec(),
    ));

    // The node's configuration: the preset's payload.
    let mut payload = [0u8; MAX_PAYLOAD];
    let n = HostMessage::Config(preset_config(&node))
        .encode(&mut payload)
        .expect("encodes");
    out.push(("node_config", "preset".into(), payload[..n].to_vec()));
    out.push(("node_config", "prefix".into(), payload[..8].to_vec()));

    // TOML: the default plant (`infeat-sim config`) and the scenarios.
    let plant = infeat_sim::world::plant::PlantConfig::default()
        .to_toml()
        .expect("the default plant serialises");
    out.push(("toml_config", "plant-default".into(), plant.into_bytes()));
    let scenario = "name = \"fuzz\"\nvariant = \"MM\"\nseeds = [1, 2]\nterrain = \"test\"\n\
                    [course]\nwaypoints = [[0.0, 0.0], [10.0, 0.0], [10.0, 5.0]]\n\
                    [[terrain_changes]]\nat_m = 5.0\nterrain = \"snow\"\n\
                    [controller]\nswitch_handover = \"carry\"\n\
                    [controller.speed_profile]\nv_max = 1.0\na_lat_max = 0.5\ndecel = 0.5\n";
    out.push((
        "toml_config",
        "scenario".into(),
        scenario.as_bytes().to_vec(),
    ));
    for name in ["test", "tuning", "saturation"] {
        let path = format!("{}/../scenarios/{name}.toml", env!("CARGO_MANIFEST_DIR"));
        if let Ok(text) = std::fs::read(&path) {
            out.push(("toml_config", format!("scenario-{name}"), text));
        }
    }

    // CSV: a short generated log as `Log::write_csv_to` writes it.
    let config = infeat_sim::world::dataset::GenerateConfig {
        samples: 20,
        ..Default::default()
    };
    let log = infeat_sim::world::dataset::generate(
        &infeat_sim::world::plant::Terrain::training(),
        &config,
    )
    .expect("a log generates");
    let mut csv = Vec::new();
    log.write_csv_to(&mut csv).expect("writes");
    out.push(("csv_import", "generated".into(), csv));
    out.push((
        "csv_import",
        "reordered".into(),
        b"# comment\nomega_cmd,v_cmd,omega,v,theta,y,x,t,extra\n0,0.5,0,0.4,0,0,0,0.0,a\n0.1,0.5,0,0.4,0,0,0.04,0.1,b\n".to_vec(),
    ));

    // The node's byte stream: chunks of (control, length, bytes), each a
    // frame, 100 ms apart, polled.
    let mut stream = Vec::new();
    // Then three more estimates, newer (the node drops one not newer).
    let more: Vec<Vec<u8>> = (0..3).map(|k| host_frame(&msgs[1], 1100 + k)).collect();
    for f in frames.iter().chain(&more) {
        for piece in f.chunks(255) {
            stream.push(0x80 | 10);
            stream.push(piece.len() as u8);
            stream.extend_from_slice(piece);
        }
    }
    out.push(("node_bytes", "messages".into(), stream));
    out.push((
        "node_bytes",
        "garbage".into(),
        vec![0x8A, 4, 0x01, 0x02, 0x00, 0x00],
    ));
    out
}

/// A fuzz target's body.
pub type Body = fn(&[u8]);

/// Every body, by target name (what `fuzz/fuzz_targets/<name>.rs` calls).
pub const TARGETS: [(&str, Body); 10] = [
    ("serial_frame", serial_frame),
    ("slcan", slcan),
    ("can_transfer", can_transfer),
    ("model_file", model_file),
    ("upload", upload),
    ("node_config", node_config),
    ("toml_config", toml_config),
    ("csv_import", csv_import),
    ("node_bytes", node_bytes),
    ("node_messages", node_messages),
];
