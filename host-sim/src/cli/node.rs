//! `infeat-sim node`: the device-side node on the host, behind TCP or on a
//! serial device; and `infeat-sim node-info`: what a node tells of itself.

use std::path::PathBuf;

use anyhow::Context;
use infeat_sim::running::scenario::WeightsFile;
use infeat_sim::wire::link::{describe_over, Description};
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
    /// configuration message is refused. The node keeps its state (the
    /// counter of the last upload among it) between connections, not
    /// across restarts.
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

#[derive(Debug, clap::Args)]
pub struct InfoArgs {
    /// The node's address, e.g. 127.0.0.1:7000 (a node that speaks the
    /// serial protocol behind TCP, such as `infeat-sim node`).
    addr: String,
}

/// Asks the node at `addr` to describe itself and prints the answer.
pub fn run_info(args: InfoArgs) -> anyhow::Result<()> {
    let mut stream = std::net::TcpStream::connect(&args.addr)
        .with_context(|| format!("connecting to {}", args.addr))?;
    let d = describe_over(&mut stream, std::time::Duration::from_secs(5))?;
    print!("{}", describe_text(&d));
    Ok(())
}

/// The description as text, one field a line.
fn describe_text(d: &Description) -> String {
    use infeat::protocol::message::identity_flags;
    use std::fmt::Write as _;
    let i = &d.identity;
    let yes = |bit: u8| if i.flags & bit != 0 { "yes" } else { "no" };
    let mode = ["stop", "start", "hold"]
        .get(usize::from(i.mode))
        .copied()
        .unwrap_or("unknown");
    let [a, b, c] = i.firmware_version;
    let mut out = String::new();
    let _ = writeln!(out, "protocol version    {}", i.protocol_version);
    let _ = writeln!(out, "firmware version    {a}.{b}.{c}");
    let _ = writeln!(
        out,
        "model file          format {}, CRC {:#010x}",
        i.model_format, i.model_crc
    );
    let _ = writeln!(
        out,
        "command limits      speed {} … {} m/s, turn rate {} … {} rad/s (the model file's)",
        i.speed_limits[0], i.speed_limits[1], i.turn_rate_limits[0], i.turn_rate_limits[1]
    );
    let _ = writeln!(
        out,
        "capacities          {} waypoints, uploads of {} bytes, {} candidates, horizon {}",
        i.max_waypoints, i.max_upload, i.candidates, i.horizon
    );
    let _ = writeln!(
        out,
        "sample time         {} s; latency at most {} samples",
        i.sample_time, i.max_latency
    );
    let _ = writeln!(
        out,
        "state               mode {mode}; path uploaded: {}; upload key: {}; configured: {}",
        yes(identity_flags::PATH),
        yes(identity_flags::KEYED),
        yes(identity_flags::CONFIGURED)
    );
    for (name, c) in [("configuration", &d.current), ("defaults (boot)", &d.boot)] {
        let _ = writeln!(out, "{name}:");
        let _ = writeln!(out, "  speed_limits      {:?}", c.speed_limits);
        let _ = writeln!(out, "  turn_rate_limits  {:?}", c.turn_rate_limits);
        let _ = writeln!(out, "  command_step      {:?}", c.command_step);
        let _ = writeln!(out, "  stop_rate         {:?}", c.stop_rate);
        let _ = writeln!(out, "  weights           {:?}", c.weights);
        let _ = writeln!(out, "  measurement_std   {:?}", c.measurement_std);
        let _ = writeln!(out, "  innovation_clip   {}", c.innovation_clip);
        let _ = writeln!(out, "  anchor_strength   {}", c.anchor_strength);
        let _ = writeln!(out, "  stale_after       {}", c.stale_after);
        let _ = writeln!(out, "  watchdog_samples  {}", c.watchdog_samples);
        let _ = writeln!(out, "  variant           {}", c.variant.code());
        let _ = writeln!(out, "  latency_samples   {}", c.latency_samples);
    }
    out
}
