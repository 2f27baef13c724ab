//! The set written out for other solvers: `DIR/qp/NNN.json`, one QP each
//! with our solution and times, and DAQP (run by a Python script) on those
//! files against our objectives and times.

use std::fs;
use std::path::Path;

use anyhow::Context;

use super::data::{QpData, REPEATS};
use super::solve::Run;
use crate::experiments::bench::daqp::{self, Family};

/// Sets each QP's times from our `cold` and `warm` runs and writes it to
/// `out/qp/NNN.json`.
pub(super) fn export(out: &Path, set: &mut [QpData], cold: &Run, warm: &Run) -> anyhow::Result<()> {
    fs::create_dir_all(out.join("qp")).with_context(|| format!("creating {}", out.display()))?;
    for (i, d) in set.iter_mut().enumerate() {
        d.infeat_us = cold.us[i];
        d.infeat_warm_us = warm.us[i];
    }
    for (i, d) in set.iter().enumerate() {
        let path = out.join("qp").join(format!("{i:03}.json"));
        fs::write(&path, serde_json::to_string(d)?)
            .with_context(|| format!("writing {}", path.display()))?;
    }
    Ok(())
}

/// DAQP on the exported problems in `dir` (see [`daqp`]), against
/// our objectives and times in `set`; `None` with the reason printed where
/// DAQP is not installed (an error under `CI=true`).
pub(super) fn against_daqp(dir: &Path, set: &[QpData]) -> anyhow::Result<Option<Vec<Family>>> {
    if let Some(why) = daqp::missing() {
        if std::env::var("CI").is_ok_and(|v| v == "true") {
            anyhow::bail!("{why} (required in CI)");
        }
        eprintln!("  DAQP skipped: {why}");
        return Ok(None);
    }
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let entries = daqp::solve_exported(&root, dir, REPEATS)?;
    if entries.len() != set.len() {
        anyhow::bail!(
            "{} returned {} problems for {}",
            daqp::SCRIPT,
            entries.len(),
            set.len()
        );
    }
    let column = |f: fn(&QpData) -> f64| set.iter().map(f).collect::<Vec<_>>();
    Ok(Some(daqp::compare(
        &entries,
        &column(|d| d.objective),
        &column(|d| d.infeat_us),
        &column(|d| d.infeat_warm_us),
    )))
}
