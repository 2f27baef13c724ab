//! `bench qp` as named stages: record the set, run every solver on it,
//! summarise, export the problems, compare with DAQP, write `bench.json`.

use std::path::Path;
use std::time::Instant;

use super::data::NV;
use super::export::{against_daqp, export};
#[cfg(feature = "peers")]
use super::peers::{self, PeerForm};
use super::problems::problem_set;
use super::solve::{active_counts, run_ours, PeerRuns};
use super::summary::Summary;
#[cfg(not(feature = "peers"))]
use super::summary::PEERS_NOT_BUILT;

/// Runs the QP benchmark and writes `out/bench.json` (its `qp` section) and
/// `out/qp/NNN.json`.
///
/// `INFEAT_QP_BENCH_STEPS` (default 100) sets the samples per closed loop.
pub fn run(out: &Path) -> anyhow::Result<()> {
    let steps = std::env::var("INFEAT_QP_BENCH_STEPS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(100);
    run_with(out, steps)
}

/// [`run`] with `steps` samples of each closed loop.
pub fn run_with(out: &Path, steps: usize) -> anyhow::Result<()> {
    let t = Instant::now();
    let mut set = problem_set(steps)?;
    eprintln!("  QP set recorded in {:.1} s", t.elapsed().as_secs_f64());
    #[cfg(feature = "peers")]
    let forms: Vec<PeerForm> = set.iter().map(PeerForm::new).collect();
    eprintln!(
        "{} QPs: {} variables, {}–{} rows",
        set.len(),
        NV,
        set.iter().map(|d| d.m).min().unwrap_or(0),
        set.iter().map(|d| d.m).max().unwrap_or(0)
    );

    let clock = Instant::now();
    let lap = |what: &str| eprintln!("  {what} done at {:.1} s", clock.elapsed().as_secs_f64());
    #[cfg(feature = "peers")]
    let reference = peers::reference(&forms, &set);
    #[cfg(feature = "peers")]
    lap("Clarabel reference (1e-10)");
    let ours_cold = run_ours(&set, false)?;
    let ours_warm = run_ours(&set, true)?;
    lap("infeat");
    #[cfg(feature = "peers")]
    let peers: Option<PeerRuns> = Some(peers::timed(&forms, &set, reference, &lap)?);
    #[cfg(not(feature = "peers"))]
    let peers: Option<PeerRuns> = {
        eprintln!("  peers {PEERS_NOT_BUILT}");
        None
    };

    let active = active_counts(&set)?;
    let mut summary = Summary::new(set.len(), &ours_cold, &ours_warm, peers.as_ref(), &active);
    summary.print(&ours_cold, &ours_warm, peers.as_ref());
    export(out, &mut set, &ours_cold, &ours_warm)?;
    summary.daqp = against_daqp(&out.join("qp"), &set)?;
    summary.print_daqp();
    summary.write(out)?;
    println!(
        "wrote {} and {}/qp/000..{:03}.json",
        out.join("bench.json").display(),
        out.display(),
        set.len().saturating_sub(1)
    );
    Ok(())
}
