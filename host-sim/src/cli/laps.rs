//! `infeat-sim laps`: MM and BLR-DNN driven lap after lap, with a stop and
//! a start between laps, into DIR/laps.json and DIR/laps.md.

use std::path::PathBuf;

use infeat_sim::experiments::laps::{run_laps, LapsConfig};
use infeat_sim::report::laps::{laps_markdown, write_laps};
use infeat_sim::running::closed_loop::Variant;
use infeat_sim::world::plant::PlantConfig;

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Output directory.
    #[arg(long, default_value = "out/laps")]
    out: PathBuf,
    /// Plant file (TOML; `infeat-sim config` prints the defaults).
    #[arg(long)]
    plant: Option<PathBuf>,
    /// Use this model file (IFM1) instead of training on the plant.
    #[arg(long)]
    models: Option<PathBuf>,
    /// Plant seeds per variant.
    #[arg(long, default_value_t = 3)]
    seeds: usize,
    /// Laps per run.
    #[arg(long, default_value_t = 5)]
    laps: usize,
    /// How long each stop between laps is held, s.
    #[arg(long, default_value_t = 10.0)]
    stop_s: f64,
    /// Seed of the data and the training (the plant seeds follow the demo's).
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Skip MM on the TCP node with the firmware's model file (driven only
    /// on the default plant, which that file was trained on).
    #[arg(long)]
    no_node: bool,
    /// The variants driven in process, by name (BLR, DNN, BLR-DNN, MM);
    /// DNN, which does not learn, shows the laps' spread without learning.
    #[arg(long, value_delimiter = ',', default_values_t = ["MM".to_owned(), "BLR-DNN".to_owned()])]
    variants: Vec<String>,
    /// A fresh controller for every lap (an experiment: what a lap
    /// inherits from those before it against what its own noise does).
    #[arg(long)]
    fresh_each_lap: bool,
}

/// Drives the laps, writes the files and prints the tables.
pub fn run(args: Args) -> anyhow::Result<()> {
    let Args {
        out,
        plant,
        models,
        seeds,
        laps,
        stop_s,
        seed,
        no_node,
        variants,
        fresh_each_lap,
    } = args;
    let variants = variants
        .iter()
        .map(|n| {
            Variant::ALL
                .into_iter()
                .find(|v| v.name() == n)
                .ok_or_else(|| anyhow::anyhow!("no variant {n:?}: BLR, DNN, BLR-DNN or MM"))
        })
        .collect::<anyhow::Result<Vec<_>>>()?;
    let node = plant.is_none() && models.is_none() && !no_node;
    if !node && !no_node {
        eprintln!(
            "laps: not driving the TCP node: its model file (the firmware's) was trained on the \
             default plant, and --plant or --models is given"
        );
    }
    let report = run_laps(&LapsConfig {
        plant: PlantConfig::load_or_default(plant.as_deref())?,
        models,
        seeds,
        laps,
        stop_s,
        seed,
        node,
        variants,
        fresh_each_lap,
        ..LapsConfig::default()
    })?;
    write_laps(&out, &report)?;
    print!("{}", laps_markdown(&report));
    eprintln!("laps: wrote {}", out.join("laps.json").display());
    Ok(())
}
