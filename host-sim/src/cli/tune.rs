//! `infeat-sim tune`: the SMPC's cost weights tuned on a scenario.

use std::path::PathBuf;

use infeat_sim::experiments::tune::{tune_job, TuneConfig};

#[derive(Debug, clap::Args)]
pub struct Args {
    /// The scenario file (tune on a course that is not your test course).
    #[arg(long)]
    scenario: PathBuf,
    /// Output directory.
    #[arg(long, default_value = "out/tune")]
    out: PathBuf,
    /// Generations of the search.
    #[arg(long, default_value_t = 8)]
    generations: usize,
    /// Candidates per generation (0: CMA-ES's default, 9).
    #[arg(long, default_value_t = 0)]
    population: usize,
    /// Metres of lateral RMS one second of lap time is worth.
    #[arg(long, default_value_t = 0.0005)]
    time_weight: f64,
    /// Seed of the search.
    #[arg(long, default_value_t = 1)]
    seed: u64,
}

/// Tunes and writes the weights, the evaluations and the report.
pub fn run(args: Args) -> anyhow::Result<()> {
    tune_job(
        &args.scenario,
        &args.out,
        &TuneConfig {
            generations: args.generations,
            population: args.population,
            time_weight: args.time_weight,
            seed: args.seed,
            ..TuneConfig::default()
        },
    )
}
