//! `infeat-sim node`: the device-side node on the host, behind TCP or on a
//! serial device.

use std::path::PathBuf;

use anyhow::Context;
use infeat_sim::running::scenario::WeightsFile;
use infeat_sim::wire::node_server::serve_weighted;
use infeat_sim::wire::serial_device::{serve_serial, SerialDevice};

use crate::upload_key::read_upload_key;

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Address to listen on, e.g. 127.0.0.1:7000.
    #[arg(long, required_unless_present = "serial", conflicts_with = "serial")]
    listen: Option<String>,
    /// Serve on this serial device instead, `PATH[@BAUD]` (e.g.
    /// /dev/ttyUSB0@115200; default 115200 baud), as a board serves its
    /// UART: one node for as long as the device is open.
    #[arg(long)]
    serial: Option<SerialDevice>,
    /// The model file to start with (f32, version 2; default: the one
    /// the firmware bakes in, core/presets/models.ifm). The host
    /// can replace it by upload.
    #[arg(long)]
    models: Option<PathBuf>,
    /// SMPC weights file (TOML, as `tune` writes it).
    #[arg(long)]
    weights: Option<PathBuf>,
    /// An upload key: a file of 64 hexadecimal digits (32 bytes). Path,
    /// model and configuration uploads are then applied only when
    /// authenticated under it (docs/PROTOCOL.md), and the plain
    /// configuration message is refused. The counter of the last upload
    /// carries over between connections, not across restarts.
    #[arg(long)]
    upload_key: Option<PathBuf>,
}

/// Serves the node until the process ends.
pub fn run(args: Args) -> anyhow::Result<()> {
    let Args {
        listen,
        serial,
        models,
        weights,
        upload_key,
    } = args;
    let key = upload_key.as_deref().map(read_upload_key).transpose()?;
    let bytes = models
        .map(|m| {
            std::fs::read(&m).with_context(|| format!("reading the model file {}", m.display()))
        })
        .transpose()?;
    let weights = weights.map(|w| WeightsFile::load(&w)).transpose()?;
    match (listen, serial) {
        (_, Some(device)) => serve_serial(&device, bytes.as_deref(), weights, key),
        (Some(listen), None) => serve_weighted(&listen, bytes.as_deref(), weights, key, None),
        (None, None) => anyhow::bail!("give --listen ADDR or --serial PATH[@BAUD]"),
    }
}
