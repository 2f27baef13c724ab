//! `infeat-sim run`: drive a scenario file and write its runs.

use std::path::PathBuf;

#[derive(Debug, clap::Args)]
pub struct Args {
    /// The scenario file.
    #[arg(long)]
    scenario: PathBuf,
    /// SMPC weights file (TOML, as `tune` writes it).
    #[arg(long)]
    weights: Option<PathBuf>,
    /// Output directory.
    #[arg(long, default_value = "out/run")]
    out: PathBuf,
}

/// Drives the scenario and writes its files.
pub fn run(args: Args) -> anyhow::Result<()> {
    infeat_sim::report::run::run_job(&args.scenario, args.weights.as_deref(), &args.out).map(|_| ())
}
