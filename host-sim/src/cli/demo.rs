//! `infeat-sim demo`: the paper's pipeline and the stages beyond it, into
//! an output directory.

use std::path::PathBuf;

use infeat_sim::experiments::demo::DemoConfig;
use infeat_sim::report::demo::run_demo;
use infeat_sim::running::scenario::WeightsFile;
use infeat_sim::world::plant::PlantConfig;

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Output directory.
    #[arg(long, default_value = "out/demo")]
    out: PathBuf,
    /// Training samples (the paper's 25 042).
    #[arg(long, default_value_t = 25_042)]
    samples: usize,
    /// Seed of the data, the training and the closed-loop runs.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Forward-model epochs (the inverse models get 10/3 as many);
    /// default 60.
    #[arg(long)]
    epochs: Option<usize>,
    /// Use this model file (IFM1) instead of training.
    #[arg(long)]
    models: Option<PathBuf>,
    /// Step limit of each closed-loop run (10 Hz).
    #[arg(long, default_value_t = 3000)]
    max_steps: usize,
    /// Plant seeds per variant (the first is logged and plotted; the
    /// report sums up all).
    #[arg(long, default_value_t = 10)]
    repeats: usize,
    /// Skip the ablation runs from the untempered batch posterior.
    #[arg(long)]
    no_ablation: bool,
    /// Plant file (TOML; `infeat-sim config` prints the defaults).
    #[arg(long)]
    plant: Option<PathBuf>,
    /// SMPC weights file (TOML, as `tune` writes it).
    #[arg(long)]
    weights: Option<PathBuf>,
}

/// Runs the demo's stages and writes their results.
pub fn run(args: Args) -> anyhow::Result<()> {
    let Args {
        out,
        samples,
        seed,
        epochs,
        models,
        max_steps,
        repeats,
        no_ablation,
        plant,
        weights,
    } = args;
    run_demo(&DemoConfig {
        out,
        samples,
        seed,
        epochs,
        models,
        max_steps,
        repeats,
        ablation: !no_ablation,
        plant: PlantConfig::load_or_default(plant.as_deref())?,
        weights: WeightsFile::load_or_default(weights.as_deref())?,
    })?;
    Ok(())
}
