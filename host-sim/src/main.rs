//! `infeat-sim`: the command-line front of the host simulator.

use std::path::PathBuf;

use clap::{Parser, Subcommand, ValueEnum};

#[derive(Debug, Parser)]
#[command(name = "infeat-sim", version, about = "Host simulator for infeat")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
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

fn main() -> anyhow::Result<()> {
    let cli = Cli::parse();
    match cli.command {
        Command::Bench { which, out } => match which {
            BenchKind::Qp => infeat_sim::bench::qp::run(&out),
            BenchKind::Controller => infeat_sim::bench::controller::run_bench(&out),
        },
    }
}
