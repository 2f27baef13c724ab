//! The outputs of `infeat-sim hil`: the summary the HIL run writes
//! ([`crate::wire::hil`]), and the run itself as a CSV log and an MCAP file
//! of ROS 2 messages, as `run` and `demo` write theirs.

use std::path::PathBuf;

use infeat::smpc::SmpcConfig;

use crate::report::mcap::write_run_mcap;
use crate::report::{write_run_csv, PlotRun};
use crate::running::metrics::analyse;
use crate::wire::hil::{run_hil_logged, HilConfig, HilSummary};
use crate::world::course::test_course;

/// The candidates of the firmware's node, in its order.
pub const NODE_CANDIDATES: [&str; 2] = ["BLR", "BLR-DNN"];

/// What [`hil_job`] wrote.
#[derive(Debug, Clone)]
pub struct HilOutcome {
    /// The contents of `summary.json`.
    pub summary: HilSummary,
    /// `DIR/run.csv`: the run's per-step log.
    pub csv: PathBuf,
    /// `DIR/run.mcap`: the same as ROS 2 messages.
    pub mcap: PathBuf,
}

/// Drives the course with the node ([`run_hil_logged`]: `DIR/summary.json`)
/// and writes the run as `DIR/run.csv` and `DIR/run.mcap` (without plans:
/// the node's telemetry carries none).
pub fn hil_job(cfg: &HilConfig) -> anyhow::Result<HilOutcome> {
    let (summary, records) = run_hil_logged(cfg)?;
    let course = test_course();
    let analysis = analyse("MM", &records, &course, &SmpcConfig::<f64>::default())?;
    let run = PlotRun {
        variant: "MM",
        records: &records,
        analysis: &analysis,
        candidates: &NODE_CANDIDATES,
    };
    let csv = cfg.out.join("run.csv");
    write_run_csv(&csv, &records, &analysis, &NODE_CANDIDATES)?;
    let mcap = cfg.out.join("run.mcap");
    write_run_mcap(&mcap, &run, &course)?;
    Ok(HilOutcome { summary, csv, mcap })
}
