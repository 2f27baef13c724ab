//! The seed corpus of the targets, made from real encodings.

use std::sync::OnceLock;

use infeat::model_file::{file_len, ModelFile, ScalarKind};
use infeat::protocol::can::{self, CanFrame};
use infeat::protocol::can_transfer::encode_transfer;
use infeat::protocol::encode_path;
use infeat::protocol::message::{
    HostHeartbeat, HostMessage, Mode, StateEstimate, UploadBegin, UploadChunk, UploadCommit,
    UploadKind,
};
use infeat::protocol::serial::crc32;
use infeat::protocol::slcan::{self, MAX_LINE};
use infeat::protocol::{MAX_ENCODED, MAX_PAYLOAD};
use infeat_sim::wire::hil::{HostNode, FIRMWARE_MODELS};

use crate::harness::{fresh_node, preset_config};
use crate::host_side::host_frame;
use crate::node_messages::node_messages_stats;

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
/// structured inputs; the node's messages are the three of 300 random
/// inputs drawn from `next_u64` that step the controller most. `cargo run
/// -p infeat-tests --example fuzz_tool -- write-seeds` writes them to
/// `fuzz/corpus/<target>/seed-<name>`, drawing from the suite's generator
/// at its gate seed.
pub fn seeds(mut next_u64: impl FnMut() -> u64) -> Vec<(&'static str, String, Vec<u8>)> {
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
    let mut best: Vec<(u32, Vec<u8>)> = (0..300)
        .map(|_| {
            let len = 64 + (next_u64() % 512) as usize;
            let bytes: Vec<u8> = (0..len).map(|_| next_u64() as u8).collect();
            let steps = std::panic::catch_unwind(|| node_messages_stats(&bytes).steps)
                .unwrap_or_else(|_| {
                    // A failure of the body: keep the input for a look.
                    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/../artifacts/node_messages");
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
        let path = format!("{}/../../scenarios/{name}.toml", env!("CARGO_MANIFEST_DIR"));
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
