//! `infeat-sim compare`: the runs of several output directories as one
//! Markdown table.

use std::path::PathBuf;

#[derive(Debug, clap::Args)]
pub struct Args {
    /// The directories, each with a summary.json.
    #[arg(required = true)]
    dirs: Vec<PathBuf>,
}

/// Prints the table.
pub fn run(args: Args) -> anyhow::Result<()> {
    let rows = infeat_sim::report::compare::rows(&args.dirs)?;
    print!("{}", infeat_sim::report::compare::markdown(&rows));
    Ok(())
}
