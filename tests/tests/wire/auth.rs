//! Authenticated uploads (`infeat::protocol::auth`): HMAC-SHA256 and the
//! upload tag against pinned vectors (RFC 4231 and `docs/PROTOCOL.md`,
//! both computed with Python's `hmac`), authenticated path, model and
//! configuration uploads accepted over serial and CAN, and every forgery —
//! no tag, a flipped bit, a wrong key, a replayed or lower counter, a tag
//! for another kind — refused with its code, counted, and changing nothing
//! in the controller.

use infeat::node::NodeStats;
use infeat::protocol::auth::{self, hmac_sha256, KEY_LEN};
use infeat::protocol::can::CanFrame;
use infeat::protocol::message::{
    id, AuthenticatedCommit, HostMessage, NackCode, NodeConfig, NodeMessage, UploadBegin,
    UploadChunk, UploadKind, Variant,
};
use infeat::protocol::serial::{crc32, encode_frame};
use infeat::protocol::{MAX_CHUNK, MAX_ENCODED};
use infeat_sim::wire::link::{config_content, parse_upload_key, HostLink, Received};
use infeat_tests::fixtures::{self, can_acks, config, constant_model_file, path_bytes, TestNode};
use proptest::prelude::*;

/// The key of the document's example: bytes 0x00 … 0x1f.
const KEY: [u8; KEY_LEN] = {
    let mut k = [0u8; KEY_LEN];
    let mut i = 0;
    while i < KEY_LEN {
        k[i] = i as u8;
        i += 1;
    }
    k
};

fn hex(s: &str) -> Vec<u8> {
    (0..s.len())
        .step_by(2)
        .map(|i| u8::from_str_radix(&s[i..i + 2], 16).expect("hex"))
        .collect()
}

/// The fixture's node with upload key `key`.
fn node(key: Option<[u8; KEY_LEN]>) -> Box<TestNode> {
    let mut node = fixtures::node();
    node.set_upload_key(key, 0);
    node
}

/// Everything the controller holds (its path, configuration, models,
/// state), to show that a refused upload changed none of it.
fn snapshot(node: &TestNode) -> String {
    format!("{:?}", node.controller())
}

/// Sends frames to the node; what it answered to the last one.
fn send(node: &mut TestNode, link: &mut HostLink, frames: &[Vec<u8>]) -> Vec<Received> {
    let mut last = Vec::new();
    for f in frames {
        let mut out = Vec::new();
        node.receive(f, &mut || 0, &mut |b: &[u8]| out.extend_from_slice(b));
        last = link.receive(&out);
    }
    last
}

/// The answer to a request with message id `of`: `Ok(())` for an ack, the
/// code of a nack.
fn answer(rx: &[Received], of: u8) -> Result<(), NackCode> {
    let found = rx.iter().find_map(|r| match r.msg {
        NodeMessage::Ack(a) if a.id == of => Some(Ok(())),
        NodeMessage::Nack(n) if n.id == of => Some(Err(n.code)),
        _ => None,
    });
    found.unwrap_or_else(|| panic!("no answer to {of:#x}: {rx:?}"))
}

/// Sends CAN transfers; the `NODE_ACK` code of each.
fn send_can(node: &mut TestNode, frames: &[CanFrame]) -> Vec<u8> {
    can_acks(node, frames).iter().map(|a| a[2] as u8).collect()
}

/// A path unlike the fixture's line.
fn path_data() -> Vec<u8> {
    let points: Vec<[f64; 2]> = (0..=40).map(|i| [i as f64, 0.05 * i as f64]).collect();
    path_bytes(&points)
}

/// Within the limits of the fixture's controller and of
/// [`constant_model_file`]'s file (a configuration may narrow the models'
/// limits, not widen them).
fn valid_config() -> NodeConfig {
    let c = config::<1>();
    let w = c.smpc.weights;
    NodeConfig {
        speed_limits: [-0.4, 1.3],
        turn_rate_limits: [-0.9, 0.9],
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

fn learned(node: &TestNode) -> bool {
    matches!(
        node.controller().candidates()[0].features[0],
        infeat::controller::FeatureRef::Learned(_)
    )
}

/// The frames of an upload of `sent` committed with `commit` (a forger's
/// upload: its begin's CRC always matches what is sent, as anyone can
/// compute a CRC).
fn forged(
    link: &mut HostLink,
    kind: UploadKind,
    sent: &[u8],
    commit: AuthenticatedCommit,
) -> Vec<Vec<u8>> {
    let mut msgs = vec![HostMessage::UploadBegin(UploadBegin {
        kind,
        length: sent.len() as u32,
        crc: crc32(sent),
    })];
    for (i, c) in sent.chunks(MAX_CHUNK).enumerate() {
        msgs.push(HostMessage::UploadChunk(UploadChunk {
            offset: (i * MAX_CHUNK) as u32,
            data: c,
        }));
    }
    msgs.push(HostMessage::AuthenticatedCommit(commit));
    msgs.iter().map(|m| link.frame(m)).collect()
}

/// RFC 4231, test case 2: key "Jefe", "what do ya want for nothing?".
/// Also in Python: `hmac.new(b"Jefe", b"what do ya want for nothing?",
/// hashlib.sha256).hexdigest()`.
#[test]
fn hmac_sha256_matches_rfc_4231() {
    let expected = hex("5bdcc146bf60754e6a042426089575c75a003f089d2739839dec58b964ec3843");
    let got = hmac_sha256(b"Jefe", &[b"what do ya ", b"want for nothing?"]).expect("any key");
    assert_eq!(got.to_vec(), expected);
    // Test case 6: a key longer than the block (131 bytes of 0xaa).
    let got = hmac_sha256(
        &[0xaa; 131],
        &[b"Test Using Larger Than Block-Size Key - Hash Key First"],
    )
    .expect("any key");
    assert_eq!(
        got.to_vec(),
        hex("60e431591ee0b67f0d8a26aacbf5b77f8e0bc6213728c5140546040f0ee37f54")
    );
}

/// The worked example of `docs/PROTOCOL.md`, computed independently with
/// Python's `hmac` and `zlib`: the tag's input, the tag, the begin and the
/// whole authenticated commit frame.
#[test]
fn the_tag_matches_the_protocol_document() {
    let content = path_bytes(&[[0.0, 0.0], [1.0, 0.0]]);
    assert_eq!(content, hex("020000000000000000000000803f00000000"));
    let input = hex(
        "696e666561742d75706c6f61642d7631010100000012000000020000000000000000000000803f00000000",
    );
    let tag = hex("9d026d2c177abc0a8f8cd583e145ac4f91c6bda41fae58228a5f3680fc507924");
    assert_eq!(hmac_sha256(&KEY, &[&input]).expect("any key").to_vec(), tag);
    let got = auth::tag(&KEY, UploadKind::Path, 1, &content).expect("fits");
    assert_eq!(got.to_vec(), tag);
    assert!(auth::verify(&KEY, UploadKind::Path, 1, &content, &got));

    let begin = HostMessage::UploadBegin(UploadBegin {
        kind: UploadKind::Path,
        length: content.len() as u32,
        crc: crc32(&content),
    });
    let mut payload = [0u8; 64];
    let n = begin.encode(&mut payload).expect("fits");
    assert_eq!(payload[..n].to_vec(), hex("0112000000419f0e5f"));

    let commit = HostMessage::AuthenticatedCommit(AuthenticatedCommit {
        kind: UploadKind::Path,
        counter: 1,
        tag: got,
    });
    assert_eq!(commit.id(), 0x13);
    let n = commit.encode(&mut payload).expect("fits");
    assert_eq!(
        payload[..n].to_vec(),
        hex("01010000009d026d2c177abc0a8f8cd583e145ac4f91c6bda41fae58228a5f3680fc507924")
    );
    let mut wire = [0u8; MAX_ENCODED];
    let len = encode_frame(commit.id(), 5, &payload[..n], &mut wire).expect("fits");
    assert_eq!(
        wire[..len].to_vec(),
        hex(concat!(
            "040213050301010101259d026d2c177abc0a8f8cd583e145ac4f91c6bda41fae",
            "58228a5f3680fc50792436270ac100"
        ))
    );

    // And a node with that key applies it as the first upload.
    let mut node = node(Some(KEY));
    let mut link = HostLink::new();
    let frames: Vec<Vec<u8>> = [begin, chunk(&content), commit]
        .iter()
        .map(|m| link.frame(m))
        .collect();
    let rx = send(&mut node, &mut link, &frames);
    assert_eq!(answer(&rx, id::UPLOAD_COMMIT_AUTH), Ok(()));
    assert_eq!(node.upload_counter(), 1);
    assert_eq!(node.controller().path().length(), 1.0);
}

fn chunk(data: &[u8]) -> HostMessage<'_> {
    HostMessage::UploadChunk(UploadChunk { offset: 0, data })
}

/// With a key, authenticated path, model and configuration uploads over
/// the serial link are applied, each moving the counter to its own; the
/// counter may skip but not go back.
#[test]
fn authenticated_uploads_are_applied_over_serial() {
    let mut node = node(Some(KEY));
    let mut link = HostLink::new();
    let path = path_data();
    let frames = link.upload_authenticated(UploadKind::Path, &path, &KEY, 1);
    let before = snapshot(&node);
    let rx = send(&mut node, &mut link, &frames);
    assert_eq!(answer(&rx, id::UPLOAD_COMMIT_AUTH), Ok(()));
    assert!(node.controller().path().length() > 40.0);
    assert_eq!(node.upload_counter(), 1);
    // The snapshot the refusal tests compare does see an upload.
    assert_ne!(snapshot(&node), before);

    let frames = link.upload_authenticated(UploadKind::Model, &constant_model_file(0.25), &KEY, 2);
    assert_eq!(
        answer(&send(&mut node, &mut link, &frames), id::UPLOAD_COMMIT_AUTH),
        Ok(())
    );
    assert!(learned(&node), "the learned pair now");
    assert_eq!(node.upload_counter(), 2);

    // A configuration as an upload of its payload; a counter may skip.
    let frames = link.upload_authenticated(
        UploadKind::Config,
        &config_content(&valid_config()),
        &KEY,
        10,
    );
    assert_eq!(frames.len(), 3, "begin, one chunk, commit");
    assert_eq!(
        answer(&send(&mut node, &mut link, &frames), id::UPLOAD_COMMIT_AUTH),
        Ok(())
    );
    let c = node.controller().config();
    assert_eq!(c.command_limits[0].hi, f64::from(1.3f32));
    assert_eq!(c.stale_after, 4);
    assert!(!node.controller().candidates()[0].adapt, "variant Fixed");
    assert_eq!(node.upload_counter(), 10);
    let before = snapshot(&node);
    let faster = NodeConfig {
        speed_limits: [-0.4, 1.4],
        ..valid_config()
    };
    let frames = link.upload_authenticated(UploadKind::Config, &config_content(&faster), &KEY, 11);
    assert_eq!(
        answer(&send(&mut node, &mut link, &frames), id::UPLOAD_COMMIT_AUTH),
        Ok(())
    );
    assert_ne!(
        snapshot(&node),
        before,
        "the snapshot sees the configuration"
    );
    let s = node.stats();
    assert_eq!(
        (s.auth_missing, s.auth_bad_tag, s.auth_replayed, s.nacks),
        (0, 0, 0, 0)
    );
}

/// Over CAN alone the same: every transfer acknowledged with code 0, the
/// authenticated commit (37 bytes) one transfer of 7 data frames; a replay
/// and a plain commit are refused with their codes.
#[test]
fn authenticated_uploads_are_applied_over_can() {
    let mut node = node(Some(KEY));
    let mut link = HostLink::new();
    let path = path_data();
    let transfers = link.can_upload_authenticated(UploadKind::Path, &path, &KEY, 1);
    let commit = transfers.last().expect("commit");
    assert_eq!(commit.message, id::UPLOAD_COMMIT_AUTH);
    assert_eq!(commit.frames.len(), 1 + 7);
    for t in &transfers {
        assert_eq!(send_can(&mut node, &t.frames), [0], "{}", t.message);
    }
    let applied = node.controller().path().length();
    assert!(applied > 40.0);

    let content = config_content(&valid_config());
    for t in &link.can_upload_authenticated(UploadKind::Config, &content, &KEY, 2) {
        assert_eq!(send_can(&mut node, &t.frames), [0]);
    }
    assert_eq!(
        node.controller().config().command_limits[0].hi,
        f64::from(1.3f32)
    );

    let model = constant_model_file(0.25);
    let transfers = link.can_upload_authenticated(UploadKind::Model, &model, &KEY, 3);
    assert_eq!(transfers.len(), 2 + 66);
    for t in &transfers {
        assert_eq!(send_can(&mut node, &t.frames), [0]);
    }
    assert!(learned(&node));
    assert_eq!(node.upload_counter(), 3);

    // The path again with counter 1: a replay. Plain: unauthenticated.
    let before = snapshot(&node);
    let replay = link.can_upload_authenticated(
        UploadKind::Path,
        &path_bytes(&[[0.0, 0.0], [3.0, 0.0]]),
        &KEY,
        1,
    );
    let codes: Vec<u8> = replay
        .iter()
        .flat_map(|t| send_can(&mut node, &t.frames))
        .collect();
    assert_eq!(*codes.last().expect("commit"), NackCode::Replayed.code());
    let plain = link.can_upload(UploadKind::Path, &path);
    let codes: Vec<u8> = plain
        .iter()
        .flat_map(|t| send_can(&mut node, &t.frames))
        .collect();
    assert_eq!(
        *codes.last().expect("commit"),
        NackCode::Unauthenticated.code()
    );
    let plain_config = link.transfer(&HostMessage::Config(valid_config()));
    assert_eq!(
        send_can(&mut node, &plain_config),
        [NackCode::Unauthenticated.code()]
    );
    assert_eq!(snapshot(&node), before);
    let s = node.stats();
    assert_eq!((s.auth_missing, s.auth_bad_tag, s.auth_replayed), (2, 0, 1));
    assert_eq!(node.upload_counter(), 3);
}

/// One refusal: `frames` (ending in a commit or configuration with id
/// `of`) are answered with `code`, the stats counter `count` goes up by
/// one, and nothing in the controller or the replay counter changes.
fn assert_refused(
    node: &mut TestNode,
    link: &mut HostLink,
    frames: &[Vec<u8>],
    of: u8,
    code: NackCode,
    count: fn(&NodeStats) -> u32,
) {
    let before = snapshot(node);
    let counter = node.upload_counter();
    let stats = *node.stats();
    let rx = send(node, link, frames);
    assert_eq!(answer(&rx, of), Err(code));
    assert_eq!(count(node.stats()), count(&stats) + 1);
    assert_eq!(node.stats().nacks, stats.nacks + 1, "one nack: {rx:?}");
    assert_eq!(snapshot(node), before, "nothing changed");
    assert_eq!(node.upload_counter(), counter);
}

/// Every forgery is refused with its code and counted, and changes
/// nothing; the genuine upload after them is still applied.
#[test]
fn forged_uploads_are_refused_counted_and_change_nothing() {
    let mut node = node(Some(KEY));
    let mut link = HostLink::new();
    let missing = |s: &NodeStats| s.auth_missing;
    let bad_tag = |s: &NodeStats| s.auth_bad_tag;
    let replayed = |s: &NodeStats| s.auth_replayed;
    let path = path_data();
    let original = node.controller().path().length();

    // Accept counter 5 first, so that lower counters exist.
    let first = path_bytes(&[[0.0, 0.0], [2.0, 0.0]]);
    let frames = link.upload_authenticated(UploadKind::Path, &first, &KEY, 5);
    assert_eq!(
        answer(&send(&mut node, &mut link, &frames), id::UPLOAD_COMMIT_AUTH),
        Ok(())
    );
    assert_ne!(node.controller().path().length(), original);

    // No tag: a plain commit, and the plain configuration message.
    let frames = link.upload(UploadKind::Path, &path);
    assert_refused(
        &mut node,
        &mut link,
        &frames,
        id::UPLOAD_COMMIT,
        NackCode::Unauthenticated,
        missing,
    );
    let frames = [link.frame(&HostMessage::Config(valid_config()))];
    assert_refused(
        &mut node,
        &mut link,
        &frames,
        id::CONFIG,
        NackCode::Unauthenticated,
        missing,
    );
    let frames = link.upload(UploadKind::Config, &config_content(&valid_config()));
    assert_refused(
        &mut node,
        &mut link,
        &frames,
        id::UPLOAD_COMMIT,
        NackCode::Unauthenticated,
        missing,
    );

    // A wrong key.
    let mut other = KEY;
    other[31] ^= 0x80;
    let frames = link.upload_authenticated(UploadKind::Path, &path, &other, 6);
    assert_refused(
        &mut node,
        &mut link,
        &frames,
        id::UPLOAD_COMMIT_AUTH,
        NackCode::Unauthenticated,
        bad_tag,
    );

    // A tag for another kind (the path's bytes, tagged as a model), and
    // for another counter.
    let for_model = auth::tag(&KEY, UploadKind::Model, 6, &path).expect("fits");
    let commit = AuthenticatedCommit {
        kind: UploadKind::Path,
        counter: 6,
        tag: for_model,
    };
    let frames = forged(&mut link, UploadKind::Path, &path, commit);
    assert_refused(
        &mut node,
        &mut link,
        &frames,
        id::UPLOAD_COMMIT_AUTH,
        NackCode::Unauthenticated,
        bad_tag,
    );
    let for_7 = auth::tag(&KEY, UploadKind::Path, 7, &path).expect("fits");
    let commit = AuthenticatedCommit {
        kind: UploadKind::Path,
        counter: 8,
        tag: for_7,
    };
    let frames = forged(&mut link, UploadKind::Path, &path, commit);
    assert_refused(
        &mut node,
        &mut link,
        &frames,
        id::UPLOAD_COMMIT_AUTH,
        NackCode::Unauthenticated,
        bad_tag,
    );

    // The accepted upload replayed, and a genuine tag with a lower counter.
    let frames = link.upload_authenticated(UploadKind::Path, &first, &KEY, 5);
    assert_refused(
        &mut node,
        &mut link,
        &frames,
        id::UPLOAD_COMMIT_AUTH,
        NackCode::Replayed,
        replayed,
    );
    let frames = link.upload_authenticated(UploadKind::Path, &path, &KEY, 4);
    assert_refused(
        &mut node,
        &mut link,
        &frames,
        id::UPLOAD_COMMIT_AUTH,
        NackCode::Replayed,
        replayed,
    );
    let frames = link.upload_authenticated(UploadKind::Path, &path, &KEY, 0);
    assert_refused(
        &mut node,
        &mut link,
        &frames,
        id::UPLOAD_COMMIT_AUTH,
        NackCode::Replayed,
        replayed,
    );

    let s = node.stats();
    assert_eq!((s.auth_missing, s.auth_bad_tag, s.auth_replayed), (3, 3, 3));

    // The genuine next upload still goes in.
    let frames = link.upload_authenticated(UploadKind::Path, &path, &KEY, 6);
    assert_eq!(
        answer(&send(&mut node, &mut link, &frames), id::UPLOAD_COMMIT_AUTH),
        Ok(())
    );
    assert!(node.controller().path().length() > 40.0);
    assert_eq!(node.upload_counter(), 6);
}

/// An authentic upload uses up its counter whether it is applied or
/// refused for its content (a refused one must not stay replayable); a
/// forgery moves nothing. A node rebooted with the persisted counter
/// refuses what came before.
#[test]
fn an_authentic_upload_uses_up_its_counter_applied_or_not() {
    let mut node = node(Some(KEY));
    let mut link = HostLink::new();
    // Authentic, refused for its content: its counter is used up all the
    // same, so that nobody can replay it later.
    let one_point = path_bytes(&[[1.0, 1.0]]);
    let frames = link.upload_authenticated(UploadKind::Path, &one_point, &KEY, 1);
    let before = snapshot(&node);
    let rx = send(&mut node, &mut link, &frames);
    assert_eq!(
        answer(&rx, id::UPLOAD_COMMIT_AUTH),
        Err(NackCode::BadContent)
    );
    assert_eq!(snapshot(&node), before);
    assert_eq!(node.upload_counter(), 1);
    assert_eq!(
        answer(&send(&mut node, &mut link, &frames), id::UPLOAD_COMMIT_AUTH),
        Err(NackCode::Replayed),
        "the refused upload replayed"
    );

    let bad = NodeConfig {
        speed_limits: [1.0, -1.0],
        ..valid_config()
    };
    let frames = link.upload_authenticated(UploadKind::Config, &config_content(&bad), &KEY, 2);
    let rx = send(&mut node, &mut link, &frames);
    assert_eq!(
        answer(&rx, id::UPLOAD_COMMIT_AUTH),
        Err(NackCode::BadConfig)
    );
    let frames = link.upload_authenticated(UploadKind::Config, &[0u8; 10], &KEY, 3);
    let rx = send(&mut node, &mut link, &frames);
    assert_eq!(
        answer(&rx, id::UPLOAD_COMMIT_AUTH),
        Err(NackCode::BadContent),
        "not a configuration"
    );
    assert_eq!(snapshot(&node), before);
    assert_eq!(node.upload_counter(), 3);
    // A forgery moves nothing.
    let mut forged = link.upload_authenticated(UploadKind::Path, &path_data(), &[9u8; 32], 50);
    let rx = send(&mut node, &mut link, &std::mem::take(&mut forged));
    assert_eq!(
        answer(&rx, id::UPLOAD_COMMIT_AUTH),
        Err(NackCode::Unauthenticated)
    );
    assert_eq!(node.upload_counter(), 3);

    let path = path_data();
    let frames = link.upload_authenticated(UploadKind::Path, &path, &KEY, 4);
    assert_eq!(
        answer(&send(&mut node, &mut link, &frames), id::UPLOAD_COMMIT_AUTH),
        Ok(())
    );
    assert_eq!(node.upload_counter(), 4);

    // A reboot: the board hands the persisted counter back.
    let mut rebooted = self::node(None);
    rebooted.set_upload_key(Some(KEY), node.upload_counter());
    assert!(rebooted.upload_key_set());
    let rx = send(&mut rebooted, &mut link, &frames);
    assert_eq!(answer(&rx, id::UPLOAD_COMMIT_AUTH), Err(NackCode::Replayed));
    assert_eq!(rebooted.upload_counter(), 4);

    // At u32::MAX nothing is above: the key is used up.
    rebooted.set_upload_key(Some(KEY), u32::MAX - 1);
    let frames = link.upload_authenticated(UploadKind::Path, &path, &KEY, u32::MAX);
    assert_eq!(
        answer(
            &send(&mut rebooted, &mut link, &frames),
            id::UPLOAD_COMMIT_AUTH
        ),
        Ok(())
    );
    let rx = send(&mut rebooted, &mut link, &frames);
    assert_eq!(answer(&rx, id::UPLOAD_COMMIT_AUTH), Err(NackCode::Replayed));
}

/// Without a key, plain uploads and the configuration message work as
/// before, a configuration upload too; an authenticated commit is refused
/// as unsupported (the node cannot check it) and changes nothing.
#[test]
fn without_a_key_plain_uploads_work_and_tags_are_refused() {
    let mut node = node(None);
    assert!(!node.upload_key_set());
    let mut link = HostLink::new();
    let path = path_data();
    let frames = link.upload_authenticated(UploadKind::Path, &path, &KEY, 1);
    let before = snapshot(&node);
    let rx = send(&mut node, &mut link, &frames);
    assert_eq!(
        answer(&rx, id::UPLOAD_COMMIT_AUTH),
        Err(NackCode::Unsupported)
    );
    assert_eq!(snapshot(&node), before);

    let frames = link.upload(UploadKind::Path, &path);
    assert_eq!(
        answer(&send(&mut node, &mut link, &frames), id::UPLOAD_COMMIT),
        Ok(())
    );
    assert!(node.controller().path().length() > 40.0);
    let frames = link.upload(UploadKind::Config, &config_content(&valid_config()));
    assert_eq!(
        answer(&send(&mut node, &mut link, &frames), id::UPLOAD_COMMIT),
        Ok(())
    );
    assert_eq!(
        node.controller().config().command_limits[0].hi,
        f64::from(1.3f32)
    );
    let frames = [link.frame(&HostMessage::Config(valid_config()))];
    let rx = send(&mut node, &mut link, &frames);
    assert_eq!(answer(&rx, id::CONFIG), Ok(()));
    let s = node.stats();
    assert_eq!((s.auth_missing, s.auth_bad_tag, s.auth_replayed), (0, 0, 0));

    // Removing a key goes back to this.
    node.set_upload_key(Some(KEY), 0);
    let frames = [link.frame(&HostMessage::Config(valid_config()))];
    let rx = send(&mut node, &mut link, &frames);
    assert_eq!(answer(&rx, id::CONFIG), Err(NackCode::Unauthenticated));
    node.set_upload_key(None, 0);
    let frames = [link.frame(&HostMessage::Config(valid_config()))];
    let rx = send(&mut node, &mut link, &frames);
    assert_eq!(answer(&rx, id::CONFIG), Ok(()));
}

/// Key files: 64 hex digits.
#[test]
fn upload_keys_parse_from_hex() {
    let text = "000102030405060708090a0b0c0d0e0f101112131415161718191A1B1C1D1E1F\n";
    assert_eq!(parse_upload_key(text).expect("parses"), KEY);
    assert!(parse_upload_key(&text[..62]).is_err());
    assert!(parse_upload_key(&text.replace("0a", "0g")).is_err());
    assert!(parse_upload_key(&format!("{text}00")).is_err());
}

proptest! {
    #![proptest_config(infeat_tests::proptest_config(24))]

    /// One flipped bit anywhere in what the tag covers or in the tag
    /// itself — the content (the forger fixes its CRC), the counter, the
    /// tag — and the upload is refused as unauthenticated, counted, and
    /// changes nothing.
    #[test]
    fn one_flipped_bit_is_refused(bit in 0usize..(18 * 8 + 32 + 256)) {
        let content = path_bytes(&[[0.0, 0.0], [1.0, 0.0]]);
        let mut sent = content.clone();
        let mut counter = 1u32;
        let mut tag = auth::tag(&KEY, UploadKind::Path, counter, &content).expect("fits");
        let content_bits = 8 * content.len();
        if bit < content_bits {
            sent[bit / 8] ^= 1 << (bit % 8);
        } else if bit < content_bits + 32 {
            counter ^= 1 << (bit - content_bits);
        } else {
            let b = bit - content_bits - 32;
            tag[b / 8] ^= 1 << (b % 8);
        }
        prop_assert!(!auth::verify(&KEY, UploadKind::Path, counter, &sent, &tag));
        let mut node = node(Some(KEY));
        let mut link = HostLink::new();
        let frames = forged(&mut link, UploadKind::Path, &sent, AuthenticatedCommit {
            kind: UploadKind::Path,
            counter,
            tag,
        });
        let before = snapshot(&node);
        let rx = send(&mut node, &mut link, &frames);
        prop_assert_eq!(answer(&rx, id::UPLOAD_COMMIT_AUTH), Err(NackCode::Unauthenticated));
        prop_assert_eq!(node.stats().auth_bad_tag, 1);
        prop_assert_eq!(snapshot(&node), before);
        prop_assert_eq!(node.upload_counter(), 0);
    }

    /// Tags of different kinds, counters or contents never coincide, and
    /// each verifies only as made.
    #[test]
    fn tags_bind_kind_counter_and_content(
        content in prop::collection::vec(any::<u8>(), 0..300),
        counter in any::<u32>(),
        other in any::<u32>(),
    ) {
        let kinds = [UploadKind::Path, UploadKind::Model, UploadKind::Config];
        let tags: Vec<_> = kinds
            .iter()
            .map(|&k| auth::tag(&KEY, k, counter, &content).expect("fits"))
            .collect();
        for (i, &k) in kinds.iter().enumerate() {
            prop_assert!(auth::verify(&KEY, k, counter, &content, &tags[i]));
            for (j, t) in tags.iter().enumerate() {
                prop_assert_eq!(i == j, auth::verify(&KEY, k, counter, &content, t));
            }
            if other != counter {
                prop_assert!(!auth::verify(&KEY, k, other, &content, &tags[i]));
            }
        }
        let mut longer = content.clone();
        longer.push(0);
        prop_assert!(!auth::verify(&KEY, UploadKind::Path, counter, &longer, &tags[0]));
    }
}
