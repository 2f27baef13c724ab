//! `infeat-sim bench`: a benchmark's figures into `DIR/bench.json`.

use std::path::PathBuf;

use clap::ValueEnum;

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Which benchmark to run.
    which: BenchKind,
    /// Output directory.
    #[arg(long, default_value = "out/bench")]
    out: PathBuf,
}

#[derive(Debug, Clone, Copy, ValueEnum)]
enum BenchKind {
    /// The dense QP solver against Clarabel and OSQP on the same problems.
    Qp,
    /// The whole controller per sample, closed loop, MM with two models.
    Controller,
}

/// Runs the benchmark.
pub fn run(args: Args) -> anyhow::Result<()> {
    match args.which {
        BenchKind::Qp => infeat_sim::experiments::bench::qp::run(&args.out),
        BenchKind::Controller => infeat_sim::experiments::bench::controller::run_bench(&args.out),
    }
}
