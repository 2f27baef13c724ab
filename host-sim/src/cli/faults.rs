//! `infeat-sim faults`: the fault bench, failing when a scenario breaks a
//! rule.

use std::path::PathBuf;

use infeat_sim::experiments::faults::{markdown, run_faults, FaultsConfig};
use infeat_sim::world::plant::PlantConfig;

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Output directory.
    #[arg(long, default_value = "out/faults")]
    out: PathBuf,
    /// Step limit of each scenario (10 Hz; a lap of the test course
    /// takes about 700, 1 800 with the motors cut to 40 %).
    #[arg(long, default_value_t = 3000)]
    max_steps: usize,
    /// Seed of the plant and of the faults.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Plant file (TOML; `infeat-sim config` prints the defaults).
    #[arg(long)]
    plant: Option<PathBuf>,
    /// Run only the scenarios whose names contain this (repeatable).
    #[arg(long)]
    only: Vec<String>,
}

/// Runs the scenarios, prints their table and writes the files; an error
/// when a scenario broke a rule.
pub fn run(args: Args) -> anyhow::Result<()> {
    let Args {
        out,
        max_steps,
        seed,
        plant,
        only,
    } = args;
    let mut cfg = FaultsConfig::new(out.clone());
    cfg.plant = PlantConfig::load_or_default(plant.as_deref())?;
    cfg.max_steps = max_steps;
    cfg.seed = seed;
    cfg.only = only;
    let report = run_faults(&cfg)?;
    print!("{}", markdown(&report));
    eprintln!("faults: wrote {}", out.join("faults.json").display());
    let broken = report
        .scenarios
        .iter()
        .filter(|e| !e.broken_rules.is_empty())
        .count();
    if broken > 0 {
        anyhow::bail!(
            "{broken} of {} scenarios broke a rule",
            report.scenarios.len()
        );
    }
    Ok(())
}
