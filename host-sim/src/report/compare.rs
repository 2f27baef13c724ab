//! `infeat-sim compare DIR...`: the runs of several output directories side
//! by side, from their `summary.json` alone.
//!
//! A demo's summary holds one run per variant (`runs`); a HIL summary holds
//! the run through the node (`run`) and the same course in-process
//! (`in_process`). Each becomes one row of the demo report's table
//! ([`crate::report::labelled_table`]), labelled with its directory and
//! which run it is.
//!
//! ```
//! # fn main() -> anyhow::Result<()> {
//! let dir = std::env::temp_dir().join(format!("infeat-compare-doc-{}", std::process::id()));
//! std::fs::create_dir_all(&dir)?;
//! std::fs::write(
//!     dir.join("summary.json"),
//!     r#"{"run": {"variant": "MM", "completed": true, "time_s": 70.4,
//!         "lateral_rms_m": 0.0126, "lateral_p95_m": 0.028, "lateral_max_m": 0.048,
//!         "step_cost_mean": 0.03, "cumulative_cost": 20.9, "constraint_violations": 0,
//!         "m_rmse_v": null, "m_rmsz_v": null, "m_rmse_omega": null, "m_rmsz_omega": null,
//!         "step_time_p50_us": 4800, "step_time_p95_us": 5200, "step_time_max_us": 6000,
//!         "max_command_step_v": 0.2, "max_command_step_omega": 0.09}}"#,
//! )?;
//! let rows = infeat_sim::report::compare::rows(std::slice::from_ref(&dir))?;
//! assert_eq!(rows.len(), 1);
//! assert_eq!(rows[0].run.lateral_rms_m, 0.0126);
//! assert!(infeat_sim::report::compare::markdown(&rows).contains(" · MM (run) | yes | 70.4 | 0.013 |"));
//! # std::fs::remove_dir_all(&dir)?;
//! # Ok(())
//! # }
//! ```

use std::path::{Path, PathBuf};

use anyhow::{bail, Context};
use serde_json::Value;

use crate::running::metrics::RunSummary;

/// One run of one directory.
#[derive(Debug, Clone, PartialEq)]
pub struct Row {
    /// The directory.
    pub dir: PathBuf,
    /// Which run of it: the variant, and for a HIL summary `run` or
    /// `in_process`.
    pub label: String,
    /// Its summary.
    pub run: RunSummary,
}

/// The rows of `dirs`, in order: each directory's runs in its file's order.
/// A directory without a readable `summary.json`, or one that holds no run,
/// is an error naming the file.
pub fn rows(dirs: &[PathBuf]) -> anyhow::Result<Vec<Row>> {
    let mut out = Vec::new();
    for dir in dirs {
        out.extend(rows_of(dir)?);
    }
    Ok(out)
}

fn rows_of(dir: &Path) -> anyhow::Result<Vec<Row>> {
    let file = dir.join("summary.json");
    let text =
        std::fs::read_to_string(&file).with_context(|| format!("reading {}", file.display()))?;
    let value: Value =
        serde_json::from_str(&text).with_context(|| format!("{} is not JSON", file.display()))?;
    let parse = |v: &Value, what: &str| -> anyhow::Result<RunSummary> {
        serde_json::from_value(v.clone())
            .with_context(|| format!("{}: `{what}` is not a run summary", file.display()))
    };
    let row = |label: String, run: RunSummary| Row {
        dir: dir.to_path_buf(),
        label,
        run,
    };
    let mut out = Vec::new();
    if let Some(runs) = value.get("runs") {
        let runs = runs
            .as_array()
            .with_context(|| format!("{}: `runs` is not a list", file.display()))?;
        for (i, v) in runs.iter().enumerate() {
            let run = parse(v, &format!("runs[{i}]"))?;
            out.push(row(run.variant.clone(), run));
        }
    }
    for key in ["run", "in_process"] {
        if let Some(v) = value.get(key) {
            let run = parse(v, key)?;
            out.push(row(format!("{} ({key})", run.variant), run));
        }
    }
    if out.is_empty() {
        bail!("{} holds no run (neither `runs` nor `run`)", file.display());
    }
    Ok(out)
}

/// The rows as a Markdown table of every summary field (the demo's
/// report table), each row labelled with its directory and run.
pub fn markdown(rows: &[Row]) -> String {
    let labelled: Vec<(String, &RunSummary)> = rows
        .iter()
        .map(|r| (format!("{} · {}", r.dir.display(), r.label), &r.run))
        .collect();
    crate::report::labelled_table("run", &labelled)
}
