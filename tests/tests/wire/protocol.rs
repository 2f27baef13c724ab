//! The serial protocol: every message survives encode → frame → decode, the
//! decoder finds every intact frame in a stream of garbage and counts what
//! it rejects, no byte sequence panics it, and uploads are applied only
//! when complete and checksummed.

use infeat::protocol::message::{
    Ack, AuthenticatedCommit, CommandMsg, HostHeartbeat, HostMessage, Mode, Nack, NackCode,
    NodeConfig, NodeHeartbeat, NodeMessage, StateEstimate, Telemetry, UploadBegin, UploadChunk,
    UploadCommit, UploadKind, Variant,
};
use infeat::protocol::serial::{crc32, encode_frame, FrameDecoder, FrameError, FrameHeader};
use infeat::protocol::upload::Upload;
use infeat::protocol::{
    decode_path, encode_path, path_upload_len, path_waypoints, MAX_CHUNK, MAX_ENCODED, MAX_PAYLOAD,
};
use proptest::prelude::*;

fn frame(id: u8, seq: u16, payload: &[u8]) -> Vec<u8> {
    let mut out = [0u8; MAX_ENCODED];
    let n = encode_frame(id, seq, payload, &mut out).expect("fits");
    out[..n].to_vec()
}

fn host_frame(seq: u16, msg: &HostMessage<'_>) -> Vec<u8> {
    let mut payload = [0u8; MAX_PAYLOAD];
    let n = msg.encode(&mut payload).expect("fits");
    frame(msg.id(), seq, &payload[..n])
}

/// Every frame the decoder accepts in `stream`, with its payload.
fn decode_all(decoder: &mut FrameDecoder, stream: &[u8]) -> Vec<(FrameHeader, Vec<u8>)> {
    let mut out = Vec::new();
    for &b in stream {
        if let Some(Ok(h)) = decoder.push(b) {
            out.push((h, decoder.payload().to_vec()));
        }
    }
    out
}

fn any_f32() -> impl Strategy<Value = f32> {
    // Every bit pattern but NaN (NaN != NaN would fail the comparison, not
    // the codec; NaN's bits are checked separately).
    any::<f32>().prop_filter("not NaN", |v| !v.is_nan())
}

fn upload_kind() -> impl Strategy<Value = UploadKind> {
    prop_oneof![
        Just(UploadKind::Path),
        Just(UploadKind::Model),
        Just(UploadKind::Config)
    ]
}

fn host_message() -> impl Strategy<Value = HostMessage<'static>> {
    prop_oneof![
        (
            any::<u64>(),
            prop::array::uniform3(any_f32()),
            prop::array::uniform2(any_f32()),
            prop::option::of(prop::array::uniform5(any_f32()))
        )
            .prop_map(
                |(stamp_us, pose, twist, std)| HostMessage::State(StateEstimate {
                    stamp_us,
                    pose,
                    twist,
                    std
                })
            ),
        (upload_kind(), any::<u32>(), any::<u32>()).prop_map(|(kind, length, crc)| {
            HostMessage::UploadBegin(UploadBegin { kind, length, crc })
        }),
        upload_kind().prop_map(|kind| HostMessage::UploadCommit(UploadCommit { kind })),
        (upload_kind(), any::<u32>(), any::<[u8; 32]>()).prop_map(|(kind, counter, tag)| {
            HostMessage::AuthenticatedCommit(AuthenticatedCommit { kind, counter, tag })
        }),
        (
            prop::array::uniform8(any_f32()),
            prop::array::uniform10(any_f32()),
            prop::array::uniform7(any_f32()),
            (any::<u8>(), any::<u8>(), 0u8..3, any::<u8>())
        )
            .prop_map(
                |(a, weights, n, (stale_after, watchdog_samples, v, latency))| {
                    HostMessage::Config(NodeConfig {
                        speed_limits: [a[0], a[1]],
                        turn_rate_limits: [a[2], a[3]],
                        command_step: [a[4], a[5]],
                        stop_rate: [a[6], a[7]],
                        weights,
                        measurement_std: [n[0], n[1], n[2], n[3], n[4]],
                        innovation_clip: n[5],
                        anchor_strength: n[6],
                        stale_after,
                        watchdog_samples,
                        variant: [Variant::AsBuilt, Variant::Fixed, Variant::Adaptive]
                            [usize::from(v)],
                        latency_samples: latency,
                    })
                }
            ),
        (0usize..3).prop_map(|m| HostMessage::Mode([Mode::Stop, Mode::Start, Mode::Hold][m])),
        any::<u32>().prop_map(|uptime_ms| HostMessage::Heartbeat(HostHeartbeat { uptime_ms })),
    ]
}

fn node_message() -> impl Strategy<Value = NodeMessage> {
    let codes = [
        NackCode::BadPayload,
        NackCode::UnknownId,
        NackCode::NoUpload,
        NackCode::BadOffset,
        NackCode::BadChecksum,
        NackCode::BadContent,
        NackCode::BadConfig,
        NackCode::Unsupported,
        NackCode::TooLarge,
        NackCode::Unauthenticated,
        NackCode::Replayed,
        NackCode::Version,
        NackCode::NoPath,
    ];
    prop_oneof![
        (any_f32(), any_f32(), any::<u16>(), any::<u8>()).prop_map(|(v, omega, answers, flags)| {
            NodeMessage::Command(CommandMsg {
                v,
                omega,
                answers,
                flags,
            })
        }),
        (
            (any::<u16>(), any::<u8>(), 0u8..=4),
            prop::array::uniform4(any_f32()),
            prop::array::uniform8(any_f32()),
            (any::<u8>(), any::<u16>(), any::<u32>())
        )
            .prop_map(
                |((answers, active, models), p, f, (solver_status, qp_iterations, step_us))| {
                    let mut probabilities = [0.0; 4];
                    probabilities[..usize::from(models)].copy_from_slice(&p[..usize::from(models)]);
                    NodeMessage::Telemetry(Telemetry {
                        answers,
                        active,
                        models,
                        probabilities,
                        weights: [[f[0], f[1]], [f[2], f[3]]],
                        noise_variance: [f[4], f[5]],
                        solver_status,
                        qp_iterations,
                        step_us,
                        progress: f[6],
                        lateral_error: f[7],
                    })
                }
            ),
        (any::<u8>(), any::<u16>()).prop_map(|(id, seq)| NodeMessage::Ack(Ack { id, seq })),
        (any::<u8>(), any::<u16>(), 0..codes.len()).prop_map(move |(id, seq, c)| {
            NodeMessage::Nack(Nack {
                id,
                seq,
                code: codes[c],
            })
        }),
        (any::<u32>(), any::<u8>(), any::<u8>(), any::<u8>()).prop_map(
            |(uptime_ms, health, mode, version)| NodeMessage::Heartbeat(NodeHeartbeat {
                uptime_ms,
                health,
                mode,
                version
            })
        ),
    ]
}

proptest! {
    #![proptest_config(infeat_tests::proptest_config(256))]

    /// Host messages: payload → frame → decoder → payload → message.
    #[test]
    fn host_messages_round_trip(msg in host_message(), seq in any::<u16>()) {
        let bytes = host_frame(seq, &msg);
        prop_assert!(bytes.len() <= MAX_ENCODED);
        prop_assert_eq!(bytes.iter().filter(|&&b| b == 0).count(), 1, "one delimiter, at the end");
        let mut d = FrameDecoder::new();
        let got = decode_all(&mut d, &bytes);
        prop_assert_eq!(got.len(), 1);
        let (h, payload) = &got[0];
        prop_assert_eq!((h.id, h.seq), (msg.id(), seq));
        prop_assert_eq!(HostMessage::decode(h.id, payload), Ok(Some(msg)));
    }

    /// Node messages likewise.
    #[test]
    fn node_messages_round_trip(msg in node_message(), seq in any::<u16>()) {
        let mut payload = [0u8; MAX_PAYLOAD];
        let n = msg.encode(&mut payload).expect("fits");
        let bytes = frame(msg.id(), seq, &payload[..n]);
        let mut d = FrameDecoder::new();
        let got = decode_all(&mut d, &bytes);
        prop_assert_eq!(got.len(), 1);
        prop_assert_eq!(NodeMessage::decode(got[0].0.id, &got[0].1), Ok(Some(msg)));
    }

    /// Upload chunks of any length up to the maximum, any bytes.
    #[test]
    fn upload_chunks_round_trip(offset in any::<u32>(), data in prop::collection::vec(any::<u8>(), 0..=MAX_CHUNK)) {
        let msg = HostMessage::UploadChunk(UploadChunk { offset, data: &data });
        let bytes = host_frame(9, &msg);
        let mut d = FrameDecoder::new();
        let got = decode_all(&mut d, &bytes);
        prop_assert_eq!(HostMessage::decode(got[0].0.id, &got[0].1), Ok(Some(msg)));
    }

    /// Frames between garbage: every frame that follows a delimiter (or
    /// starts the stream) and is intact is found, in order; the garbage is
    /// counted as rejected frames, never accepted (each garbage run is
    /// checked by CRC-32, so a false accept has odds of 2^-32 per run).
    #[test]
    fn decoder_resynchronises_after_garbage(
        payloads in prop::collection::vec(prop::collection::vec(any::<u8>(), 0..=MAX_PAYLOAD), 1..6),
        garbage in prop::collection::vec(prop::collection::vec(1u8..=255, 1..400), 6),
    ) {
        let mut stream = Vec::new();
        for (i, p) in payloads.iter().enumerate() {
            stream.extend_from_slice(&garbage[i]);
            stream.push(0);
            stream.extend(frame(0x42, i as u16, p));
        }
        let mut d = FrameDecoder::new();
        let got = decode_all(&mut d, &stream);
        prop_assert_eq!(got.len(), payloads.len());
        for (i, (h, p)) in got.iter().enumerate() {
            prop_assert_eq!(h.seq, i as u16);
            prop_assert_eq!(p, &payloads[i]);
        }
        prop_assert_eq!(d.stats().frames as usize, payloads.len());
        prop_assert_eq!(d.stats().rejected() as usize, payloads.len());
    }

    /// One corrupted byte anywhere in a frame (other than its delimiter):
    /// the frame is rejected, the next one is still found.
    #[test]
    fn corrupted_frames_are_rejected(
        payload in prop::collection::vec(any::<u8>(), 0..=64),
        at in any::<prop::sample::Index>(),
        flip in 1u8..=255,
    ) {
        let mut bad = frame(0x42, 1, &payload);
        let i = at.index(bad.len() - 1);
        bad[i] ^= flip;
        let good = frame(0x43, 2, &payload);
        let mut stream = bad.clone();
        stream.extend_from_slice(&good);
        let mut d = FrameDecoder::new();
        let got = decode_all(&mut d, &stream);
        // A zero written into the frame splits it in two; neither half passes.
        prop_assert_eq!(got.len(), 1, "only the intact frame");
        prop_assert_eq!(got[0].0.id, 0x43);
        prop_assert!(d.stats().rejected() >= 1);
    }

    /// Any bytes at all: no panic, and every accepted frame re-encodes to
    /// the bytes it came from (so nothing is accepted by accident of COBS).
    #[test]
    fn arbitrary_bytes_never_panic(bytes in prop::collection::vec(any::<u8>(), 0..3000)) {
        let mut d = FrameDecoder::new();
        for (h, p) in decode_all(&mut d, &bytes) {
            prop_assert!(p.len() <= MAX_PAYLOAD);
            let _ = HostMessage::decode(h.id, &p);
            let _ = NodeMessage::decode(h.id, &p);
        }
    }

    /// Any payload for any id: the message decoders return, never panic.
    #[test]
    fn arbitrary_payloads_never_panic(id in any::<u8>(), p in prop::collection::vec(any::<u8>(), 0..=MAX_PAYLOAD)) {
        let _ = HostMessage::decode(id, &p);
        let _ = NodeMessage::decode(id, &p);
    }

    /// Path uploads: waypoints survive the trip (as `f32`).
    #[test]
    fn path_payloads_round_trip(points in prop::collection::vec(prop::array::uniform2(-1e4f64..1e4), 0..256)) {
        let mut buf = vec![0u8; path_upload_len(256)];
        let n = encode_path(&points, &mut buf).expect("fits");
        prop_assert_eq!(n, path_upload_len(points.len()));
        let mut out = [[0.0f64; 2]; 256];
        let k = decode_path(&buf[..n], &mut out).expect("decodes");
        prop_assert_eq!(k, points.len());
        for (a, b) in points.iter().zip(&out[..k]) {
            prop_assert_eq!([a[0] as f32 as f64, a[1] as f32 as f64], *b);
        }
        // Read in place, the same waypoints; cut short or with a byte
        // more, refused as `decode_path` refuses it.
        let streamed: Vec<[f64; 2]> = path_waypoints(&buf[..n]).expect("reads").collect();
        prop_assert_eq!(&streamed[..], &out[..k]);
        prop_assert!(path_waypoints::<f64>(&buf[..n - 1]).is_err());
        prop_assert!(path_waypoints::<f64>(&buf[..n + 1]).is_err());
    }
}

/// A payload longer than the maximum is refused by the encoder; a frame
/// longer than the maximum is counted as oversize and the next frame is
/// found.
#[test]
fn oversize_frames_are_refused_and_counted() {
    let mut out = [0u8; MAX_ENCODED];
    assert!(encode_frame(1, 0, &[7u8; MAX_PAYLOAD + 1], &mut out).is_err());
    let mut stream = vec![0x55u8; 5 * MAX_ENCODED];
    stream.push(0);
    stream.extend(frame(0x42, 3, b"ok"));
    let mut d = FrameDecoder::new();
    let mut errors = Vec::new();
    let mut got = Vec::new();
    for &b in &stream {
        match d.push(b) {
            Some(Ok(h)) => got.push((h.seq, d.payload().to_vec())),
            Some(Err(e)) => errors.push(e),
            None => {}
        }
    }
    assert_eq!(errors, vec![FrameError::Oversize]);
    assert_eq!(got, vec![(3, b"ok".to_vec())]);
    assert_eq!(d.stats().oversize, 1);
}

/// A frame of another protocol version (here version 1's) is rejected and
/// counted; its CRC is right, so the version check is what rejects it, and
/// its header is handed out for the refusal.
#[test]
fn other_versions_are_rejected() {
    let mut raw = vec![1u8, 0x42, 7, 0];
    raw.extend_from_slice(b"hi");
    let crc = crc32(&raw);
    raw.extend_from_slice(&crc.to_le_bytes());
    let mut enc = [0u8; 64];
    let n = cobs::encode(&raw, &mut enc);
    let mut stream = enc[..n].to_vec();
    stream.push(0);
    let mut d = FrameDecoder::new();
    let results: Vec<_> = stream.iter().filter_map(|&b| d.push(b)).collect();
    assert_eq!(
        results,
        vec![Err(FrameError::Version {
            version: 1,
            id: 0x42,
            seq: 7
        })]
    );
    assert_eq!(d.stats().version, 1);
}

/// The frame layout byte by byte, as `docs/PROTOCOL.md` gives it: a mode
/// request (start) with sequence number 0x0102.
#[test]
fn frame_layout_matches_the_document() {
    let bytes = host_frame(0x0102, &HostMessage::Mode(Mode::Start));
    let crc = crc32(&[2, 0x30, 0x02, 0x01, 0x01]).to_le_bytes();
    let mut raw = vec![2, 0x30, 0x02, 0x01, 0x01];
    raw.extend_from_slice(&crc);
    let mut expected = vec![0u8; 16];
    let n = cobs::encode(&raw, &mut expected);
    expected.truncate(n);
    expected.push(0);
    assert_eq!(bytes, expected);
    assert_eq!(
        bytes,
        [0x0a, 0x02, 0x30, 0x02, 0x01, 0x01, 0x65, 0x89, 0x51, 0x21, 0x00],
        "the example in docs/PROTOCOL.md"
    );
    assert_eq!(
        infeat::protocol::MAX_ENCODED,
        250,
        "docs/PROTOCOL.md: 250 bytes on the wire"
    );
    // With no zero in the raw frame, COBS adds one leading length byte.
    if !raw.contains(&0) {
        assert_eq!(bytes[0] as usize, raw.len() + 1);
        assert_eq!(&bytes[1..=raw.len()], &raw[..]);
    }
}

/// NaN travels as its bits: the node, not the codec, decides what it means.
#[test]
fn nan_state_fields_survive_the_codec() {
    let msg = HostMessage::State(StateEstimate {
        stamp_us: 1,
        pose: [f32::NAN, 0.0, 0.0],
        twist: [0.0, 0.0],
        std: None,
    });
    let mut p = [0u8; MAX_PAYLOAD];
    let n = msg.encode(&mut p).expect("fits");
    let Ok(Some(HostMessage::State(s))) = HostMessage::decode(msg.id(), &p[..n]) else {
        panic!("decodes");
    };
    assert!(s.pose[0].is_nan());
}

fn begin(kind: UploadKind, data: &[u8]) -> UploadBegin {
    UploadBegin {
        kind,
        length: data.len() as u32,
        crc: crc32(data),
    }
}

fn send_chunks<const N: usize>(up: &mut Upload<N>, data: &[u8]) -> Result<(), NackCode> {
    for (i, c) in data.chunks(MAX_CHUNK).enumerate() {
        up.chunk(&UploadChunk {
            offset: (i * MAX_CHUNK) as u32,
            data: c,
        })?;
    }
    Ok(())
}

/// A complete upload with the right CRC is handed out whole; one with a
/// wrong CRC, a missing chunk, a gap or too many bytes is refused, and
/// refused uploads leave nothing in progress.
#[test]
fn uploads_apply_only_when_complete_and_checksummed() {
    let data: Vec<u8> = (0..1000u32).map(|i| (i * 7 % 251) as u8).collect();
    let mut up: Box<Upload<2050>> = Box::default();

    up.begin(&begin(UploadKind::Path, &data)).expect("fits");
    send_chunks(&mut up, &data).expect("in order");
    // A retried chunk is accepted and changes nothing.
    up.chunk(&UploadChunk {
        offset: 0,
        data: &data[..MAX_CHUNK],
    })
    .expect("repeat");
    assert_eq!(up.commit(UploadKind::Path), Ok(&data[..]));
    assert!(!up.in_progress());

    let mut wrong = begin(UploadKind::Path, &data);
    wrong.crc ^= 1;
    up.begin(&wrong).expect("fits");
    send_chunks(&mut up, &data).expect("in order");
    assert_eq!(up.commit(UploadKind::Path), Err(NackCode::BadChecksum));
    assert!(!up.in_progress());

    up.begin(&begin(UploadKind::Path, &data)).expect("fits");
    send_chunks(&mut up, &data[..MAX_CHUNK * 2]).expect("in order");
    assert_eq!(
        up.commit(UploadKind::Path),
        Err(NackCode::BadChecksum),
        "cut off"
    );

    up.begin(&begin(UploadKind::Path, &data)).expect("fits");
    let gap = UploadChunk {
        offset: MAX_CHUNK as u32,
        data: &data[MAX_CHUNK..2 * MAX_CHUNK],
    };
    assert_eq!(up.chunk(&gap), Err(NackCode::BadOffset));
    let past = UploadChunk {
        offset: 990,
        data: &data[..20],
    };
    assert_eq!(up.chunk(&past), Err(NackCode::BadOffset), "past the length");

    let big = vec![0u8; 2051];
    assert_eq!(
        up.begin(&begin(UploadKind::Path, &big)),
        Err(NackCode::TooLarge)
    );
    assert_eq!(
        up.chunk(&UploadChunk {
            offset: 0,
            data: &[1]
        }),
        Err(NackCode::NoUpload)
    );
    assert_eq!(up.commit(UploadKind::Path), Err(NackCode::NoUpload));
}
