//! `infeat-sim`: the command-line front of the host simulator.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;
use clap::{Parser, Subcommand, ValueEnum};
use infeat_sim::experiments::demo::DemoConfig;
use infeat_sim::learning::jobs::{generate_job, train_job, TrainJob};
use infeat_sim::learning::model_file::ScalarKind;
use infeat_sim::report::demo::run_demo;
use infeat_sim::running::scenario::WeightsFile;
use infeat_sim::world::plant::PlantConfig;

#[derive(Debug, Parser)]
#[command(name = "infeat-sim", version, about = "Host simulator for infeat")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// The main job: generate training data, train the four networks, report
    /// their accuracy, run BLR, DNN, BLR-DNN and MM on the test course, the
    /// three-terrain and saturation stages, and write report.md, SVG plots,
    /// per-run CSV logs and the JSON figures.
    Demo {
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
        #[arg(long, default_value_t = 5)]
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
    },
    /// Print the plant's default parameters as TOML: the file `--plant`
    /// takes, every key documented in the `plant` module.
    Config,
    /// Drive a scenario (TOML: course, terrain, plant, variant, seeds,
    /// models) and write DIR/summary.json, a CSV log per seed and the
    /// trajectory, lateral-error and speed plots.
    Run {
        /// The scenario file.
        #[arg(long)]
        scenario: PathBuf,
        /// SMPC weights file (TOML, as `tune` writes it).
        #[arg(long)]
        weights: Option<PathBuf>,
        /// Output directory.
        #[arg(long, default_value = "out/run")]
        out: PathBuf,
    },
    /// Tune the SMPC's cost weights on a scenario (CMA-ES) and write
    /// DIR/weights.toml, DIR/tune.json and DIR/report.md.
    Tune {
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
    },
    /// Train the four networks on a log (CSV with the header
    /// t,x,y,theta,v,omega,v_cmd,omega_cmd; extra columns are ignored),
    /// print their accuracy and write the versioned model file.
    Train {
        /// The log.
        #[arg(long)]
        data: PathBuf,
        /// The model file to write.
        #[arg(long, default_value = "models.ifm")]
        out: PathBuf,
        /// Precision of the model file (f32 is what a microcontroller runs).
        #[arg(long, value_enum, default_value_t = Scalar::F64)]
        scalar: Scalar,
        /// Forward-model epochs (the inverse models get 10/3 as many);
        /// default 60.
        #[arg(long)]
        epochs: Option<usize>,
        /// Seed of the split, initialisation and batch order.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// The robot's command latency in samples: each transition is
        /// learned from the command logged this many samples before it.
        #[arg(long, default_value_t = 0)]
        latency_samples: usize,
    },
    /// Generate a log on the simulated robot and write it as CSV (the format
    /// `train` reads).
    Generate {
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
    },
    /// Hardware in the loop: drive the test course with a node over the
    /// serial protocol in lockstep (the firmware in QEMU, or any node behind
    /// TCP) and write DIR/summary.json with the firmware's instruction,
    /// stack, flash and RAM figures.
    Hil {
        /// `qemu` (builds and runs firmware-example/) or `tcp:ADDR`.
        #[arg(long, default_value = "qemu")]
        target: infeat_sim::wire::hil::Target,
        /// The link: `serial` (UART0) or `can` (CAN frames of
        /// docs/infeat.dbc as SLCAN on UART1, the course upload as segmented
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
    },
    /// Run the device-side node on the host behind TCP, speaking exactly the
    /// firmware's serial protocol.
    Node {
        /// Address to listen on, e.g. 127.0.0.1:7000.
        #[arg(long)]
        listen: String,
        /// The model file to start with (f32, version 2; default: the one
        /// the firmware bakes in, firmware-example/models.ifm). The host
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
    },
    /// Tabulate the runs of several output directories (demo or HIL) from
    /// their summary.json, as a Markdown table on standard output.
    Compare {
        /// The directories, each with a summary.json.
        #[arg(required = true)]
        dirs: Vec<PathBuf>,
    },
    /// Fault injection: the firmware's node driven around a course over the
    /// serial protocol and the CAN link while frames are lost or corrupted,
    /// garbage floods the line, estimates are duplicated, late, reordered,
    /// wrong or frozen, the host goes silent, the plant changes, and uploads
    /// and configurations are bad. Writes DIR/faults.json and DIR/faults.md;
    /// exits with 1 when a scenario breaks a rule.
    Faults {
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
    },
    /// Run a benchmark and write its figures to `DIR/bench.json`.
    Bench {
        /// Which benchmark to run.
        which: BenchKind,
        /// Output directory.
        #[arg(long, default_value = "out/bench")]
        out: PathBuf,
    },
}

#[derive(Debug, Clone, Copy, ValueEnum)]
enum BenchKind {
    /// The dense QP solver against Clarabel and OSQP on the same problems.
    Qp,
    /// The whole controller per sample, closed loop, MM with two models.
    Controller,
}

#[derive(Debug, Clone, Copy, ValueEnum)]
enum LinkKind {
    Serial,
    Can,
}

#[derive(Debug, Clone, Copy, ValueEnum)]
enum Scalar {
    F32,
    F64,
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

fn main() -> ExitCode {
    match run(Cli::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {}", error_chain(&e));
            ExitCode::FAILURE
        }
    }
}

/// The error and its causes on one line, each cause once (an I/O error's
/// wrapper often repeats the message it wraps).
fn error_chain(e: &anyhow::Error) -> String {
    let mut message = e.to_string();
    for cause in e.chain().skip(1) {
        let text = cause.to_string();
        if !message.ends_with(&text) {
            message.push_str(": ");
            message.push_str(&text);
        }
    }
    message
}

fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Demo {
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
        } => {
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
        Command::Run {
            scenario,
            weights,
            out,
        } => infeat_sim::report::run::run_job(&scenario, weights.as_deref(), &out).map(|_| ()),
        Command::Tune {
            scenario,
            out,
            generations,
            population,
            time_weight,
            seed,
        } => infeat_sim::experiments::tune::tune_job(
            &scenario,
            &out,
            &infeat_sim::experiments::tune::TuneConfig {
                generations,
                population,
                time_weight,
                seed,
                ..infeat_sim::experiments::tune::TuneConfig::default()
            },
        ),
        Command::Config => {
            print!("{}", PlantConfig::default().to_toml()?);
            Ok(())
        }
        Command::Train {
            data,
            out,
            scalar,
            epochs,
            seed,
            latency_samples,
        } => {
            train_job(&TrainJob {
                data,
                out,
                scalar: match scalar {
                    Scalar::F32 => ScalarKind::F32,
                    Scalar::F64 => ScalarKind::F64,
                },
                epochs,
                seed,
                latency_samples,
            })?;
            Ok(())
        }
        Command::Generate {
            terrain,
            samples,
            seed,
            out,
            plant,
        } => {
            let plant = PlantConfig::load_or_default(plant.as_deref())?;
            let name = match terrain {
                TerrainName::Training => "training",
                TerrainName::Test => "test",
                TerrainName::Snow => "snow",
            };
            generate_job(&plant, name, samples, seed, &out)?;
            Ok(())
        }
        Command::Hil {
            target,
            link,
            out,
            max_steps,
            seed,
            plant,
            flood,
            upload_key,
        } => {
            let mut cfg = infeat_sim::wire::hil::HilConfig::new(target, out.clone());
            cfg.flood_bytes = flood;
            cfg.upload_key = upload_key.as_deref().map(read_upload_key).transpose()?;
            cfg.plant = PlantConfig::load_or_default(plant.as_deref())?;
            cfg.link = match link {
                LinkKind::Serial => infeat_sim::wire::hil::Link::Serial,
                LinkKind::Can => infeat_sim::wire::hil::Link::Can,
            };
            cfg.max_steps = max_steps;
            cfg.seed = seed;
            let s = infeat_sim::wire::hil::run_hil(&cfg)?;
            println!("{}", serde_json::to_string_pretty(&s)?);
            eprintln!("hil: wrote {}", out.join("summary.json").display());
            Ok(())
        }
        Command::Node {
            listen,
            models,
            weights,
            upload_key,
        } => {
            let key = upload_key.as_deref().map(read_upload_key).transpose()?;
            let bytes = models
                .map(|m| {
                    std::fs::read(&m)
                        .with_context(|| format!("reading the model file {}", m.display()))
                })
                .transpose()?;
            let weights = weights.map(|w| WeightsFile::load(&w)).transpose()?;
            infeat_sim::wire::node_server::serve_weighted(
                &listen,
                bytes.as_deref(),
                weights,
                key,
                None,
            )
        }
        Command::Compare { dirs } => {
            let rows = infeat_sim::report::compare::rows(&dirs)?;
            print!("{}", infeat_sim::report::compare::markdown(&rows));
            Ok(())
        }
        Command::Faults {
            out,
            max_steps,
            seed,
            plant,
            only,
        } => {
            let mut cfg = infeat_sim::experiments::faults::FaultsConfig::new(out.clone());
            cfg.plant = PlantConfig::load_or_default(plant.as_deref())?;
            cfg.max_steps = max_steps;
            cfg.seed = seed;
            cfg.only = only;
            let report = infeat_sim::experiments::faults::run_faults(&cfg)?;
            print!("{}", infeat_sim::experiments::faults::markdown(&report));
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
        Command::Bench { which, out } => match which {
            BenchKind::Qp => infeat_sim::experiments::bench::qp::run(&out),
            BenchKind::Controller => infeat_sim::experiments::bench::controller::run_bench(&out),
        },
    }
}

/// Reads an upload key file (64 hexadecimal digits).
fn read_upload_key(path: &std::path::Path) -> anyhow::Result<[u8; 32]> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("reading the upload key {}", path.display()))?;
    infeat_sim::wire::link::parse_upload_key(&text)
        .with_context(|| format!("the upload key {}", path.display()))
}
