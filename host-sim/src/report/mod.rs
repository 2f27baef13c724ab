//! How results look: per-step CSV logs, SVG charts and plots, the Markdown of `report.md`.
//!
//! # Layout
//!
//! This module scores runs and writes the per-run files; the rest is split
//! by what it produces: [`charts`] is the generic chart layer, [`plots`]
//! the demo's figures built on it, [`tables`] the Markdown of `report.md`,
//! [`mcap`] a run as an MCAP file of ROS 2 messages.
//! Their public items are re-exported here, so callers name them
//! `crate::report::X` whichever file they live in.

use std::fmt::Write as _;
use std::path::Path as FsPath;

use anyhow::Context;

use crate::running::closed_loop::StepRecord;
use crate::running::metrics::{mode_name, RunAnalysis};

pub mod charts;
pub mod compare;
pub mod demo;
pub mod hil;
pub mod laps;
pub mod mcap;
pub mod plots;
pub mod run;
pub mod tables;

pub use charts::{
    bar_grid, chart_grid, Band, Bar, BarPanel, Chart, HLine, LegendPosition, Series, SeriesKind,
    VLine,
};
pub use plots::{
    lateral_svg, metrics_svg, multi_step_svg, posterior_svg, speed_svg, switches_svg, training_svg,
    trajectories_svg, variant_colour, PlotRun, TerrainMark,
};
pub use tables::{
    accuracy_table, comparison_table, findings, labelled_table, report_markdown, seeds_section,
    ReportInput, PAPER_ACCURACY,
};

/// Writes one run's per-step log: `candidates` names the variant's
/// candidate models (the `active` index's names and the posterior columns).
pub fn write_run_csv(
    path: &FsPath,
    records: &[StepRecord],
    analysis: &RunAnalysis,
    candidates: &[&str],
) -> anyhow::Result<()> {
    let mut out = String::new();
    out.push_str(
        "t,x,y,theta,v,omega,x_meas,y_meas,theta_meas,v_meas,omega_meas,v_cmd,omega_cmd,\
         feature_v,feature_omega,lateral_error,lateral_error_meas,heading_error,progress,\
         speed_ref,step_cost,active,active_model,mode,step_us,learned_us",
    );
    for name in candidates {
        let _ = write!(out, ",posterior_{name}");
    }
    out.push('\n');
    for (r, s) in records.iter().zip(&analysis.samples) {
        let (st, m, rep) = (&r.state, &r.measured, &r.report);
        let _ = write!(
            out,
            "{:.3},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},\
             {:.6},{:.6},{:.6},{:.6},{:.6},{:.4},{:.4},{:.6},{},{},{},{:.1},{:.2}",
            r.t,
            st.pose.x,
            st.pose.y,
            st.pose.theta,
            st.twist.v,
            st.twist.omega,
            m.pose.x,
            m.pose.y,
            m.pose.theta,
            m.twist.v,
            m.twist.omega,
            rep.command.v,
            rep.command.omega,
            rep.features[0],
            rep.features[1],
            s.lateral,
            rep.lateral_error,
            s.heading,
            s.progress,
            s.speed_ref,
            s.cost,
            rep.active,
            candidates.get(rep.active).copied().unwrap_or("?"),
            mode_name(rep.mode),
            r.step_us,
            r.learned_us,
        );
        for j in 0..candidates.len() {
            let _ = write!(
                out,
                ",{:.6}",
                r.posterior.get(j).copied().unwrap_or(f64::NAN)
            );
        }
        out.push('\n');
    }
    std::fs::write(path, out).with_context(|| format!("writing {}", path.display()))
}

/// A figure rounded for reading: fewer decimals the larger it is.
pub(crate) fn format_value(v: f64) -> String {
    let a = v.abs();
    if a >= 100.0 {
        format!("{v:.0}")
    } else if a >= 10.0 {
        format!("{v:.1}")
    } else if a >= 0.1 {
        format!("{v:.2}")
    } else {
        format!("{v:.3}")
    }
}
