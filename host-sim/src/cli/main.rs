//! `infeat-sim`: the command-line front of the host simulator. Each
//! command is a module of its own, a thin `run` over the library; this
//! file is the top level and the dispatch.

use std::process::ExitCode;

use clap::{Parser, Subcommand};

mod bench;
mod compare;
mod config;
mod demo;
mod faults;
mod generate;
mod hil;
mod laps;
mod node;
mod run;
mod train;
mod tune;
mod upload_key;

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
    /// per-run CSV logs and MCAP files, and the JSON figures.
    Demo(demo::Args),
    /// Print the plant's default parameters as TOML: the file `--plant`
    /// takes, every key documented in the `plant` module.
    Config,
    /// Drive a scenario (TOML: course, terrain, plant, variant, seeds,
    /// models) and write DIR/summary.json, a CSV log and an MCAP file
    /// (ROS 2 messages) per seed and the trajectory, lateral-error and
    /// speed plots.
    Run(run::Args),
    /// Tune the SMPC's cost weights on a scenario (CMA-ES) and write
    /// DIR/weights.toml, DIR/tune.json and DIR/report.md.
    Tune(tune::Args),
    /// Train the four networks on a log (CSV with the header
    /// t,x,y,theta,v,omega,v_cmd,omega_cmd, extra columns ignored; or a
    /// rosbag2 in MCAP storage, odometry and commands aligned onto the
    /// sample time), print their accuracy and write the versioned model
    /// file.
    Train(train::Args),
    /// Generate a log on the simulated robot and write it as CSV (the format
    /// `train` reads).
    Generate(generate::Args),
    /// Hardware in the loop: drive the test course with a node over the
    /// serial protocol in lockstep (the firmware in QEMU, any node behind
    /// TCP, or a board on a serial device) and write DIR/summary.json with
    /// the firmware's instruction, stack, flash and RAM figures (QEMU
    /// only), and the run as DIR/run.csv and DIR/run.mcap.
    Hil(hil::Args),
    /// Run the device-side node on the host behind TCP or on a serial
    /// device, speaking exactly the firmware's serial protocol: one node for
    /// the process's life, its state kept from one connection to the next.
    Node(node::Args),
    /// Ask a node behind TCP (e.g. `infeat-sim node`) to describe itself,
    /// and print the answer: protocol and firmware versions, the model
    /// file and its command limits, capacities, the configuration in use
    /// and the defaults.
    NodeInfo(node::InfoArgs),
    /// Tabulate the runs of several output directories (demo or HIL) from
    /// their summary.json, as a Markdown table on standard output.
    Compare(compare::Args),
    /// Fault injection: the firmware's node driven around a course over the
    /// serial protocol and the CAN link while frames are lost or corrupted,
    /// garbage floods the line, estimates are duplicated, late, reordered,
    /// wrong or frozen, the host goes silent, the plant changes, and uploads
    /// and configurations are bad. Writes DIR/faults.json and DIR/faults.md;
    /// with `--target qemu` the scenarios that stress the step run against
    /// the firmware in QEMU, with its instructions per step
    /// (DIR/faults-qemu.json, DIR/faults-qemu.md). Exits with 1 when a
    /// scenario breaks a rule.
    Faults(faults::Args),
    /// Lap after lap: MM and BLR-DNN drive the test course several times
    /// with one controller each, a controlled stop (estimates streaming)
    /// and a start between laps; writes DIR/laps.json and DIR/laps.md.
    Laps(laps::Args),
    /// Run a benchmark and write its figures to `DIR/bench.json`.
    Bench(bench::Args),
}

fn main() -> ExitCode {
    match dispatch(Cli::parse().command) {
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

fn dispatch(command: Command) -> anyhow::Result<()> {
    match command {
        Command::Demo(args) => demo::run(args),
        Command::Config => config::run(),
        Command::Run(args) => run::run(args),
        Command::Tune(args) => tune::run(args),
        Command::Train(args) => train::run(args),
        Command::Generate(args) => generate::run(args),
        Command::Hil(args) => hil::run(args),
        Command::Node(args) => node::run(args),
        Command::NodeInfo(args) => node::run_info(args),
        Command::Compare(args) => compare::run(args),
        Command::Faults(args) => faults::run(args),
        Command::Laps(args) => laps::run(args),
        Command::Bench(args) => bench::run(args),
    }
}
