//! `infeat-sim node`: the device-side node on the host behind TCP.

use std::path::PathBuf;

use anyhow::Context;
use infeat_sim::running::scenario::WeightsFile;
use infeat_sim::wire::node_server::serve_weighted;

use crate::upload_key::read_upload_key;

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Address to listen on, e.g. 127.0.0.1:7000.
    #[arg(long)]
    listen: String,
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
    serve_weighted(&listen, bytes.as_deref(), weights, key, None)
}
