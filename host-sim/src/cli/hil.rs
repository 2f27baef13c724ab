//! `infeat-sim hil`: hardware in the loop, the test course driven with a
//! node over the serial protocol or the CAN link; the summary, and the run
//! as CSV and MCAP.

use std::path::PathBuf;

use clap::ValueEnum;
use infeat_sim::report::hil::hil_job;
use infeat_sim::wire::hil::{HilConfig, Link, Target};
use infeat_sim::world::plant::PlantConfig;

use crate::upload_key::read_upload_key;

#[derive(Debug, clap::Args)]
pub struct Args {
    /// `qemu` (builds and runs firmware-example/), `tcp:ADDR` (a node
    /// behind TCP, e.g. `infeat-sim node`) or `serial:PATH[@BAUD]` (a
    /// board on a serial device, e.g. serial:/dev/ttyACM0@115200; the
    /// baud rate defaults to 115200; serial link only).
    #[arg(long, default_value = "qemu")]
    target: Target,
    /// The link: `serial` (USART1) or `can` (CAN frames of
    /// docs/infeat.dbc as SLCAN on USART2, the course upload as segmented
    /// transfers). CAN traffic goes to DIR/can.log.
    #[arg(long, value_enum, default_value_t = LinkKind::Serial)]
    link: LinkKind,
    /// Output directory.
    #[arg(long, default_value = "out/hil")]
    out: PathBuf,
    /// Step limit (10 Hz).
    #[arg(long, default_value_t = 3000)]
    max_steps: usize,
    /// Plant seed.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Plant file (TOML; `infeat-sim config` prints the defaults).
    #[arg(long)]
    plant: Option<PathBuf>,
    /// Random bytes sent ahead of each state estimate, in bursts ended
    /// by the link's delimiter (1152: a 115 200 baud line full; the
    /// summary counts the steps missed and late).
    #[arg(long, default_value_t = 0)]
    flood: usize,
    /// The node's upload key: a file of 64 hexadecimal digits (32
    /// bytes). The course goes up as an authenticated upload
    /// (docs/PROTOCOL.md), its counter the Unix time in seconds (so at
    /// most one run per 2 s against the same node). For `--target
    /// tcp:` (a node started with `--upload-key`): the firmware example
    /// holds no key and refuses authenticated uploads.
    #[arg(long)]
    upload_key: Option<PathBuf>,
}

#[derive(Debug, Clone, Copy, ValueEnum)]
enum LinkKind {
    Serial,
    Can,
}

/// Drives the course with the node, prints the summary and writes it.
pub fn run(args: Args) -> anyhow::Result<()> {
    let Args {
        target,
        link,
        out,
        max_steps,
        seed,
        plant,
        flood,
        upload_key,
    } = args;
    let mut cfg = HilConfig::new(target, out.clone());
    cfg.flood_bytes = flood;
    cfg.upload_key = upload_key.as_deref().map(read_upload_key).transpose()?;
    cfg.plant = PlantConfig::load_or_default(plant.as_deref())?;
    cfg.link = match link {
        LinkKind::Serial => Link::Serial,
        LinkKind::Can => Link::Can,
    };
    cfg.max_steps = max_steps;
    cfg.seed = seed;
    let outcome = hil_job(&cfg)?;
    println!("{}", serde_json::to_string_pretty(&outcome.summary)?);
    for file in [out.join("summary.json"), outcome.csv, outcome.mcap] {
        eprintln!("hil: wrote {}", file.display());
    }
    Ok(())
}
