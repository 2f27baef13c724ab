//! The node against `docs/PROTOCOL.md`'s own tables: the message list,
//! every message's fields (offsets, types, ranges, defaults) and the nack
//! codes are read out of the document ([`super::doc_tables`]), frames are
//! built from them alone, and the node's answers are read back through
//! them. A layout, a range, a default, a code or an answer that changes in
//! the code and not in the document (or the other way round) fails here.

use infeat::protocol::auth;
use infeat::protocol::message::{HostMessage, NackCode, NodeMessage, UploadKind};
use infeat::protocol::serial::{crc32, encode_frame, FrameDecoder};
use infeat::protocol::{encode_path, path_upload_len, MAX_ENCODED, MAX_PAYLOAD, PROTOCOL_VERSION};
use infeat_sim::wire::hil::{preset_node, HostNode, FIRMWARE_MODELS};

use super::doc_tables::{protocol_doc, Count, Field, Message, Range, Scalar, Spec};

/// A field's values, one per scalar (bytes as their values).
type Values = Vec<f64>;

fn spec() -> Spec {
    Spec::read(&protocol_doc())
}

/// The payload of `m` with `values` (one entry per field, as many scalars
/// as the field has).
fn encode(m: &Message, values: &[Values]) -> Vec<u8> {
    assert_eq!(values.len(), m.fields.len(), "{}", m.name);
    let mut out = Vec::new();
    for (f, vs) in m.fields.iter().zip(values) {
        for &v in vs {
            match f.scalar {
                Scalar::U8 | Scalar::Byte => out.push(v as u8),
                Scalar::U16 => out.extend((v as u16).to_le_bytes()),
                Scalar::U32 => out.extend((v as u32).to_le_bytes()),
                Scalar::U64 => out.extend((v as u64).to_le_bytes()),
                Scalar::F32 => out.extend((v as f32).to_le_bytes()),
            }
        }
    }
    out
}

/// `payload` read through `m`'s table, each field at its documented
/// offset (for `k` listed models); `None` past the end of an optional
/// field.
fn decode(m: &Message, payload: &[u8], k: usize) -> Vec<Option<Values>> {
    let rest_of = |f: &Field| payload.len().saturating_sub(f.offset_at(k));
    m.fields
        .iter()
        .map(|f| {
            let at = f.offset_at(k);
            let n = f.len_at(k, rest_of(f));
            let size = f.scalar.size();
            let bytes = payload.get(at..at + n * size)?;
            Some(
                bytes
                    .chunks(size)
                    .map(|b| match f.scalar {
                        Scalar::U8 | Scalar::Byte => f64::from(b[0]),
                        Scalar::U16 => f64::from(u16::from_le_bytes([b[0], b[1]])),
                        Scalar::U32 => f64::from(u32::from_le_bytes([b[0], b[1], b[2], b[3]])),
                        Scalar::U64 => u64::from_le_bytes(b.try_into().expect("8")) as f64,
                        Scalar::F32 => f64::from(f32::from_le_bytes([b[0], b[1], b[2], b[3]])),
                    })
                    .collect(),
            )
        })
        .collect()
}

/// The documented length of a payload of `m` (for `k` listed models), or
/// its lengths for `29 or 49`, or the least for `4 + 0…236`.
fn documented_lengths(m: &Message, k: usize) -> Vec<usize> {
    let b = m.bytes.replace('·', "");
    if let Some((a, c)) = b.split_once(" or ") {
        return vec![a.trim().parse().expect("n"), c.trim().parse().expect("n")];
    }
    if let Some((a, _)) = b.split_once("+ 0…") {
        return vec![a.trim().parse().expect("n")];
    }
    let field = Field {
        offset: b.clone(),
        scalar: Scalar::U8,
        count: Count::Fixed(1),
        name: String::new(),
        range: Range::Any,
        default: None,
    };
    vec![field.offset_at(k)]
}

/// Sizes of the fields, at `k`, for a payload of `rest` remaining bytes.
fn field_bytes(f: &Field, k: usize) -> usize {
    f.len_at(k, 0) * f.scalar.size()
}

/// Every table adds up: each field starts where the one before ends, and
/// the fields fill the payload length of the message list, for every
/// number of listed models.
#[test]
fn the_tables_add_up() {
    let spec = spec();
    for m in spec.messages.values() {
        if m.fields.is_empty() {
            assert_eq!(m.bytes, "0", "{} has no table, so no payload", m.name);
            continue;
        }
        for k in 0..=4 {
            let mut at = 0;
            let mut lengths = Vec::new();
            for f in &m.fields {
                if f.name.starts_with("(only if") {
                    lengths.push(at);
                }
                assert_eq!(f.offset_at(k), at, "{}: {} at k = {k}", m.name, f.name);
                at += field_bytes(f, k);
            }
            lengths.push(at);
            assert_eq!(
                lengths,
                documented_lengths(m, k),
                "{}: the table against the list (k = {k})",
                m.name
            );
        }
    }
}

/// The code knows exactly the document's message ids, each in its
/// direction.
#[test]
fn the_code_knows_the_documents_ids() {
    let spec = spec();
    for id in 0..=255u8 {
        let host = !matches!(HostMessage::decode(id, &[]), Ok(None));
        let node = !matches!(NodeMessage::decode(id, &[]), Ok(None));
        match spec.messages.get(&id) {
            Some(m) => assert!(
                if m.host_to_node {
                    host && !node
                } else {
                    node && !host
                },
                "{id:#04x} ({}) in its direction",
                m.name
            ),
            None => assert!(!host && !node, "{id:#04x} is in the code, not the document"),
        }
    }
}

/// The nack codes are the code's: the same numbers, from 1 without a gap.
#[test]
fn the_nack_codes_are_the_codes() {
    let spec = spec();
    let codes: Vec<u8> = spec.codes.keys().copied().collect();
    let top = *codes.last().expect("codes");
    assert_eq!(codes, (1..=top).collect::<Vec<u8>>());
    for &c in &codes {
        assert_eq!(NackCode::from_code(c).map(NackCode::code), Ok(c));
    }
    assert!(
        NackCode::from_code(top + 1).is_err(),
        "a code the document lacks"
    );
    let nack = spec.message(0x84);
    let code = nack.fields.iter().find(|f| f.name == "code").expect("code");
    assert_eq!(code.range, Range::Between(1.0, f64::from(top)));
    assert_eq!(spec.frame_version, PROTOCOL_VERSION);
}

/// A node, its host side's numbering, and the frames it sends back.
struct Wire {
    node: Box<HostNode>,
    seq: u16,
    now: u64,
    decoder: FrameDecoder,
}

impl Wire {
    fn new() -> Self {
        Wire {
            node: preset_node(FIRMWARE_MODELS).expect("preset node"),
            seq: 0,
            now: 0,
            decoder: FrameDecoder::new(),
        }
    }

    /// Sends message `id` with `payload`; what the node answered, as
    /// `(id, payload)`.
    fn send(&mut self, id: u8, payload: &[u8]) -> Vec<(u8, Vec<u8>)> {
        let mut frame = [0u8; MAX_ENCODED];
        let n = encode_frame(id, self.seq, payload, &mut frame).expect("fits");
        self.seq = self.seq.wrapping_add(1);
        let mut out = Vec::new();
        let now = self.now;
        self.node
            .receive(&frame[..n], &mut || now, &mut |b: &[u8]| {
                out.extend_from_slice(b)
            });
        self.frames(&out)
    }

    fn frames(&mut self, bytes: &[u8]) -> Vec<(u8, Vec<u8>)> {
        let mut got = Vec::new();
        for &b in bytes {
            if let Some(Ok(h)) = self.decoder.push(b) {
                got.push((h.id, self.decoder.payload().to_vec()));
            }
        }
        got
    }

    fn poll(&mut self) -> Vec<(u8, Vec<u8>)> {
        let mut out = Vec::new();
        let now = self.now;
        self.node
            .poll(&mut || now, &mut |b: &[u8]| out.extend_from_slice(b));
        self.frames(&out)
    }
}

/// Checks every field of a node message against its documented range; the
/// fields as read.
fn check_ranges(spec: &Spec, id: u8, payload: &[u8]) -> Vec<Values> {
    let m = spec.message(id);
    let k = if id == 0x82 {
        usize::from(payload[3]).min(4)
    } else {
        0
    };
    let lengths = documented_lengths(m, k);
    assert!(
        lengths.contains(&payload.len()),
        "{}: {} bytes, documented {lengths:?}",
        m.name,
        payload.len()
    );
    let values: Vec<Values> = decode(m, payload, k)
        .into_iter()
        .map(|v| v.expect("the whole payload"))
        .collect();
    for (f, vs) in m.fields.iter().zip(&values) {
        if let Range::Rule(rule) = &f.range {
            if rule == "as `0x20`" {
                let bytes: Vec<u8> = vs.iter().map(|&b| b as u8).collect();
                check_config(spec, &bytes);
            }
            continue;
        }
        for &v in vs {
            assert!(
                f.range.holds(v),
                "{}: {} = {v} outside {:?}",
                m.name,
                f.name,
                f.range
            );
        }
    }
    values
}

/// A configuration read back: every field in its documented range.
fn check_config(spec: &Spec, bytes: &[u8]) -> Vec<Values> {
    let m = spec.message(0x20);
    let values: Vec<Values> = decode(m, bytes, 0)
        .into_iter()
        .map(|v| v.expect("a whole configuration"))
        .collect();
    for (f, vs) in m.fields.iter().zip(&values) {
        for &v in vs {
            assert!(
                f.range.holds(v),
                "configuration {} = {v} outside {:?}",
                f.name,
                f.range
            );
        }
    }
    values
}

/// The values of `m`'s fields in range (the default where the table gives
/// one; `model` stands for the model file's limits).
fn valid(m: &Message, model: &[Values]) -> Vec<Values> {
    let mut limits = model.iter();
    m.fields
        .iter()
        .map(|f| {
            let n = f.len_at(0, 0);
            if let Some(d) = &f.default {
                if d == "the model file's" {
                    return limits.next().expect("the model file's limits").clone();
                }
                let v: Values = d
                    .split(',')
                    .map(|x| x.trim().parse().expect("a numeric default"))
                    .collect();
                assert_eq!(v.len(), n, "{}: one default per value", f.name);
                return v;
            }
            vec![f.range.inside().unwrap_or(0.0); n]
        })
        .collect()
}

fn field_index(m: &Message, words: &str) -> usize {
    m.fields
        .iter()
        .position(|f| f.name.contains(words))
        .unwrap_or_else(|| panic!("{}: no field {words:?}", m.name))
}

fn answer_ids(answers: &[(u8, Vec<u8>)]) -> Vec<u8> {
    answers.iter().map(|a| a.0).collect()
}

/// The node, driven from the tables alone: each request built from its
/// table is answered with the messages the list names, every answer has
/// its documented length and every field its documented range, the
/// defaults the node reports are the table's, and an acknowledgement
/// names its request.
#[test]
fn the_node_answers_as_the_tables_say() {
    let spec = spec();
    let mut w = Wire::new();
    let ack = spec.message(0x83);

    // Describe: identity, the configuration in use, the booted one.
    let answers = w.send(0x50, &[]);
    assert_eq!(answer_ids(&answers), spec.message(0x50).answers);
    let identity = check_ranges(&spec, answers[0].0, &answers[0].1);
    let id_msg = spec.message(0x86);
    let model = [
        identity[field_index(id_msg, "speed command limits")].clone(),
        identity[field_index(id_msg, "turn-rate command limits")].clone(),
    ];
    let most_waypoints = identity[field_index(id_msg, "most waypoints")][0] as usize;
    let report = spec.message(0x87);
    let which = field_index(report, "which");
    let mut boot = None;
    for (id, p) in &answers[1..] {
        let v = check_ranges(&spec, *id, p);
        if v[which][0] == 1.0 {
            boot = Some(p[1..].to_vec());
        }
    }
    let config = spec.message(0x20);
    let defaults = valid(config, &model);
    let booted = check_config(&spec, &boot.expect("the booted configuration"));
    for ((f, d), b) in config.fields.iter().zip(&defaults).zip(&booted) {
        for (x, y) in d.iter().zip(b) {
            assert!(
                (x - y).abs() <= 1e-6 * x.abs().max(1e-6),
                "default {} = {y}, documented {x}",
                f.name
            );
        }
    }

    // A path uploaded through the three upload tables.
    let points: Vec<[f32; 2]> = (0..=20).map(|i| [i as f32, 0.0]).collect();
    assert!(points.len() <= most_waypoints);
    let mut data = vec![0u8; path_upload_len(points.len())];
    encode_path(&points, &mut data).expect("a path");
    let begin = spec.message(0x10);
    let mut b = valid(begin, &[]);
    b[field_index(begin, "kind")] = vec![1.0];
    b[field_index(begin, "total length")] = vec![data.len() as f64];
    b[field_index(begin, "CRC")] = vec![f64::from(crc32(&data))];
    let chunk = spec.message(0x11);
    let commit = spec.message(0x12);
    let mut c = valid(commit, &[]);
    c[field_index(commit, "kind")] = vec![1.0];
    let parts: [(u8, Vec<u8>); 3] = [
        (0x10, encode(begin, &b)),
        (
            0x11,
            encode(
                chunk,
                &[vec![0.0], data.iter().map(|&x| f64::from(x)).collect()],
            ),
        ),
        (0x12, encode(commit, &c)),
    ];
    for (id, payload) in &parts {
        let seq = w.seq;
        let answers = w.send(*id, payload);
        assert_eq!(answer_ids(&answers), spec.message(*id).answers, "{id:#04x}");
        let a = check_ranges(&spec, answers[0].0, &answers[0].1);
        assert_eq!(
            (
                a[field_index(ack, "id")][0],
                a[field_index(ack, "sequence")][0]
            ),
            (f64::from(*id), f64::from(seq))
        );
    }
    assert!(w.node.has_path());

    // The documented defaults, sent back: taken.
    let answers = w.send(0x20, &encode(config, &defaults));
    assert_eq!(answer_ids(&answers), config.answers);

    // Start, then estimates with and without standard deviations.
    let mode = spec.message(0x30);
    let answers = w.send(0x30, &encode(mode, &[vec![1.0]]));
    assert_eq!(answer_ids(&answers), mode.answers);
    let state = spec.message(0x01);
    let flag = field_index(state, "standard deviations follow");
    for with_std in [false, true] {
        let mut v = valid(state, &[]);
        v[field_index(state, "x, m")] = vec![0.5];
        v[field_index(state, "v, m/s")] = vec![0.3];
        if with_std {
            v[flag] = vec![1.0];
        } else {
            v.pop();
        }
        let fields = Message {
            fields: state.fields[..v.len()].to_vec(),
            ..state.clone()
        };
        w.now += 100_000;
        let answers = w.send(0x01, &encode(&fields, &v));
        assert_eq!(answer_ids(&answers), state.answers, "with std: {with_std}");
        let command = check_ranges(&spec, answers[0].0, &answers[0].1);
        let cm = spec.message(0x81);
        let v_cmd = command[field_index(cm, "speed command")][0];
        let w_cmd = command[field_index(cm, "turn-rate command")][0];
        assert!(
            model[0][0] <= v_cmd && v_cmd <= model[0][1],
            "within the speed limits"
        );
        assert!(
            model[1][0] <= w_cmd && w_cmd <= model[1][1],
            "within the turn-rate limits"
        );
        check_ranges(&spec, answers[1].0, &answers[1].1);
    }

    // A heartbeat: no answer; the node's own, polled, in its ranges.
    let hb = spec.message(0x40);
    assert_eq!(
        answer_ids(&w.send(0x40, &encode(hb, &valid(hb, &[])))),
        hb.answers
    );
    let beats = w.poll();
    let beat = beats
        .iter()
        .find(|(id, _)| *id == 0x85)
        .expect("a heartbeat");
    check_ranges(&spec, beat.0, &beat.1);
}

/// The authenticated commit, built from its table, at a node with a key.
#[test]
fn an_authenticated_commit_from_its_table_is_taken() {
    let spec = spec();
    let mut w = Wire::new();
    let key = [7u8; auth::KEY_LEN];
    w.node.set_upload_key(Some(key), 0);
    let data = {
        let pts = [[0.0f32, 0.0], [9.0, 0.0]];
        let mut d = vec![0u8; path_upload_len(2)];
        encode_path(&pts, &mut d).expect("a path");
        d
    };
    let begin = spec.message(0x10);
    let mut b = valid(begin, &[]);
    b[field_index(begin, "kind")] = vec![1.0];
    b[field_index(begin, "total length")] = vec![data.len() as f64];
    b[field_index(begin, "CRC")] = vec![f64::from(crc32(&data))];
    w.send(0x10, &encode(begin, &b));
    let chunk = spec.message(0x11);
    w.send(
        0x11,
        &encode(
            chunk,
            &[vec![0.0], data.iter().map(|&x| f64::from(x)).collect()],
        ),
    );
    let commit = spec.message(0x13);
    let tag = auth::tag(&key, UploadKind::Path, 5, &data).expect("a tag");
    let mut c = valid(commit, &[]);
    c[field_index(commit, "kind")] = vec![1.0];
    c[field_index(commit, "counter")] = vec![5.0];
    c[field_index(commit, "tag")] = tag.iter().map(|&x| f64::from(x)).collect();
    let answers = w.send(0x13, &encode(commit, &c));
    assert_eq!(answer_ids(&answers), commit.answers);
    assert_eq!(w.node.upload_counter(), 5);
    assert!(w.node.has_path());
}

/// A nack's code, as the table reads it.
fn nack_code(spec: &Spec, answers: &[(u8, Vec<u8>)]) -> Option<u8> {
    let (id, p) = answers.iter().find(|(id, _)| *id == 0x84)?;
    let v = check_ranges(spec, *id, p);
    Some(v[field_index(spec.message(0x84), "code")][0] as u8)
}

/// Every request one byte shorter or longer than its table, or with a
/// code byte (a `{…}` range) out of its range, is refused with the code the
/// document gives a bad payload; an id the document does not list, with
/// its code for an unknown id.
#[test]
fn bad_payloads_get_the_documents_codes() {
    let spec = spec();
    let bad = spec.code("bad payload");
    let model = [vec![-0.1, 0.1], vec![-0.1, 0.1]];
    for m in spec.messages.values().filter(|m| m.host_to_node) {
        let mut w = Wire::new();
        let values = valid(m, &model);
        let mut v = values.clone();
        if m.id == 0x01 {
            v.pop(); // without standard deviations
        }
        let fields = Message {
            fields: m.fields[..v.len()].to_vec(),
            ..m.clone()
        };
        let payload = encode(&fields, &v);
        let fixed = !m.fields.iter().any(|f| matches!(f.count, Count::Rest(_)));
        if !payload.is_empty() {
            let short = &payload[..payload.len() - 1];
            assert_eq!(
                nack_code(&spec, &w.send(m.id, short)),
                Some(bad),
                "{} short",
                m.name
            );
        }
        if fixed && payload.len() < MAX_PAYLOAD {
            let mut long = payload.clone();
            long.push(0);
            assert_eq!(
                nack_code(&spec, &w.send(m.id, &long)),
                Some(bad),
                "{} long",
                m.name
            );
        }
        for (i, f) in fields.fields.iter().enumerate() {
            if !matches!(f.range, Range::Set(_)) || m.id == 0x20 {
                continue;
            }
            for out in f.range.outside(f.scalar) {
                let mut v = v.clone();
                v[i] = vec![out; v[i].len()];
                let answers = w.send(m.id, &encode(&fields, &v));
                assert_eq!(
                    nack_code(&spec, &answers),
                    Some(bad),
                    "{}: {} = {out}",
                    m.name,
                    f.name
                );
            }
        }
    }
    let free = (0..0x80u8)
        .find(|id| !spec.messages.contains_key(id))
        .expect("a free id");
    let mut w = Wire::new();
    assert_eq!(
        nack_code(&spec, &w.send(free, &[1, 2, 3])),
        Some(spec.code("unknown id"))
    );
}

/// Every configuration field out of its documented range is refused: a
/// number with the code for a configuration out of range, a code byte with
/// the one for a bad payload; the ends of a closed range are taken; a
/// limit beyond the model file's is refused. A refusal changes nothing.
#[test]
fn configuration_ranges_are_the_nodes() {
    let spec = spec();
    let config = spec.message(0x20);
    let mut w = Wire::new();
    let answers = w.send(0x50, &[]);
    let id_msg = spec.message(0x86);
    let identity = check_ranges(&spec, answers[0].0, &answers[0].1);
    let model = [
        identity[field_index(id_msg, "speed command limits")].clone(),
        identity[field_index(id_msg, "turn-rate command limits")].clone(),
    ];
    let defaults = valid(config, &model);
    let out_of_range = spec.code("configuration out of range");
    let bad = spec.code("bad payload");
    let before = w.node.config_message();
    for (i, f) in config.fields.iter().enumerate() {
        let code = if matches!(f.range, Range::Set(_)) {
            bad
        } else {
            out_of_range
        };
        for out in f.range.outside(f.scalar) {
            for element in [0, defaults[i].len() - 1] {
                let mut v = defaults.clone();
                v[i][element] = out;
                let answers = w.send(0x20, &encode(config, &v));
                assert_eq!(
                    nack_code(&spec, &answers),
                    Some(code),
                    "{}[{element}] = {out}",
                    f.name
                );
                assert_eq!(w.node.config_message(), before, "refused, unchanged");
            }
        }
        let ends = match &f.range {
            Range::Set(s) => s.clone(),
            Range::Between(a, b) => vec![*a, *b],
            _ => Vec::new(),
        };
        if !ends.is_empty() {
            for end in ends {
                let mut v = defaults.clone();
                v[i] = vec![end; v[i].len()];
                let answers = w.send(0x20, &encode(config, &v));
                assert_eq!(answer_ids(&answers), config.answers, "{} = {end}", f.name);
            }
            assert_eq!(
                answer_ids(&w.send(0x20, &encode(config, &defaults))),
                config.answers
            );
        }
    }
    // The limits' rule: within the model file's.
    let speed = field_index(config, "speed command limits");
    let mut v = defaults.clone();
    v[speed][1] += 0.1;
    assert_eq!(
        nack_code(&spec, &w.send(0x20, &encode(config, &v))),
        Some(out_of_range)
    );
}
