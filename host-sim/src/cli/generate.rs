//! `infeat-sim generate`: a log generated on the simulated robot, as CSV.

use std::path::PathBuf;

use clap::ValueEnum;
use infeat_sim::learning::jobs::generate_job;
use infeat_sim::world::plant::PlantConfig;

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Terrain preset.
    #[arg(long, value_enum, default_value_t = TerrainName::Training)]
    terrain: TerrainName,
    /// Transitions to generate (the file has one row more).
    #[arg(long, default_value_t = 25_042)]
    samples: usize,
    /// Seed of the excitation and the plant's noise.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// The CSV file to write.
    #[arg(long)]
    out: PathBuf,
    /// Plant file (TOML; `infeat-sim config` prints the defaults).
    #[arg(long)]
    plant: Option<PathBuf>,
}

#[derive(Debug, Clone, Copy, ValueEnum)]
enum TerrainName {
    /// Sand and gravel (where the training data come from).
    Training,
    /// Paved parking lot (the closed-loop test).
    Test,
    /// Packed snow.
    Snow,
}

/// Generates the log and writes it.
pub fn run(args: Args) -> anyhow::Result<()> {
    let plant = PlantConfig::load_or_default(args.plant.as_deref())?;
    let name = match args.terrain {
        TerrainName::Training => "training",
        TerrainName::Test => "test",
        TerrainName::Snow => "snow",
    };
    generate_job(&plant, name, args.samples, args.seed, &args.out)?;
    Ok(())
}
