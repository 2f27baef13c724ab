//! `infeat-sim faults`: the fault bench, in-process or against the
//! firmware in QEMU, failing when a scenario breaks a rule.

use std::path::PathBuf;

use clap::ValueEnum;
use infeat_sim::experiments::faults::scenarios::LinkKind;
use infeat_sim::experiments::faults::{
    chip_markdown, markdown, run_faults, run_faults_on_chip, FaultsConfig,
};
use infeat_sim::world::plant::PlantConfig;

/// Where the node runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
enum Target {
    /// The firmware's node in-process, on a virtual clock.
    InProcess,
    /// The firmware in QEMU (builds firmware-example/).
    Qemu,
}

#[derive(Debug, Clone, Copy, ValueEnum)]
enum LinkArg {
    Serial,
    Can,
}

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
    /// `in-process` (the node on a virtual clock; writes DIR/faults.json
    /// and DIR/faults.md) or `qemu` (the firmware in QEMU, one boot per
    /// scenario: by default the scenarios that stress the step, each with
    /// its instructions per step, deadline misses and whether the firmware
    /// stayed up; writes DIR/faults-qemu.json, DIR/faults-qemu.md and
    /// DIR/NAME.steps.csv).
    #[arg(long, value_enum, default_value_t = Target::InProcess)]
    target: Target,
    /// Drive every scenario over this link (`serial` or `can`) instead of
    /// each over its own; the table's `can-` scenarios, twins of the
    /// others over CAN, are then left out.
    #[arg(long, value_enum)]
    link: Option<LinkArg>,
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
        target,
        link,
    } = args;
    let mut cfg = FaultsConfig::new(out.clone());
    cfg.plant = PlantConfig::load_or_default(plant.as_deref())?;
    cfg.max_steps = max_steps;
    cfg.seed = seed;
    cfg.only = only;
    cfg.link = link.map(|l| match l {
        LinkArg::Serial => LinkKind::Serial,
        LinkArg::Can => LinkKind::Can,
    });
    if target == Target::Qemu {
        let firmware = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../firmware-example");
        let report = run_faults_on_chip(&cfg, &firmware)?;
        print!("{}", chip_markdown(&report));
        eprintln!("faults: wrote {}", out.join("faults-qemu.json").display());
        if let Some(max) = report.instructions_per_step_max {
            eprintln!(
                "faults: the largest step took {:.2} M instructions ({} the {:.0} M limit)",
                max / 1e6,
                if max <= report.max_limit {
                    "within"
                } else {
                    "over"
                },
                report.max_limit / 1e6
            );
        }
        if !report.all_rules_met {
            anyhow::bail!("a scenario broke a rule on the firmware");
        }
        return Ok(());
    }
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
