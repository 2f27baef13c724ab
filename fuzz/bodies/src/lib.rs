//! The bodies of the fuzz targets: each takes arbitrary bytes and checks a
//! property of one parser or state machine, panicking when it fails.
//!
//! The cargo-fuzz crate in `fuzz/` (its own workspace, nightly) has one thin
//! target per body, so that libFuzzer explores them with coverage guidance;
//! `tests/tests/wire/fuzz_smoke.rs` runs every body over the committed
//! corpus (`fuzz/corpus/<target>/`) and a fixed-seed batch of random and
//! mutated inputs in the test command. A body never returns early on an
//! input it does not like without having checked something about it:
//! garbage is input too.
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
//!
//! One module per target, named for it; the three node targets share the
//! node under test (`harness`), what it sends as the host reads it
//! (`observer`) and the host's side of the link (`host_side`). [`seeds`]
//! makes the committed seed corpus.
#![deny(missing_docs)]

mod can_transfer;
mod csv_import;
mod harness;
mod host_side;
mod model_file;
mod node_bytes;
mod node_config;
mod node_messages;
mod observer;
mod seeds;
mod serial_frame;
mod slcan;
mod toml_config;
mod upload;

pub use can_transfer::can_transfer;
pub use csv_import::csv_import;
pub use harness::fresh_node;
pub use model_file::model_file;
pub use node_bytes::{node_bytes, node_bytes_stats};
pub use node_config::node_config;
pub use node_messages::{node_messages, node_messages_stats};
pub use seeds::seeds;
pub use serial_frame::serial_frame;
pub use slcan::slcan;
pub use toml_config::toml_config;
pub use upload::upload;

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
