//! The metrics figures: multi-step prediction errors against time (the
//! paper's Fig. 6) and bars of the headline figures per variant (Fig. 5).

use super::runs::{time_series, variant_colour, PlotRun};
use crate::report::charts::{bar_grid, chart_grid, Bar, BarPanel, Chart, HLine};
use crate::running::metrics::{RunSummary, SampleMetrics};

/// The M-RMSZ of a calibrated prediction.
fn calibrated() -> HLine {
    HLine {
        y: 1.0,
        colour: "#555555".into(),
        label: "calibrated (1)".into(),
    }
}

/// M-RMSE and M-RMSZ against time per variant for speed and turn rate
/// (like the paper's Fig. 6).
pub fn multi_step_svg(runs: &[PlotRun<'_>]) -> String {
    let pick = |f: fn(&SampleMetrics) -> Option<(f64, f64)>, z: bool| {
        time_series(runs, move |_, s| {
            f(s).map_or(f64::NAN, |m| if z { m.1 } else { m.0 })
        })
    };
    let charts = [
        Chart {
            title: "M-RMSE, speed".into(),
            x_label: "time (s)".into(),
            y_label: "M-RMSE v (m/s)".into(),
            series: pick(|s| s.multi_step_v, false),
            ..Chart::default()
        },
        Chart {
            title: "M-RMSZ, speed".into(),
            x_label: "time (s)".into(),
            y_label: "M-RMSZ v".into(),
            series: pick(|s| s.multi_step_v, true),
            hlines: vec![calibrated()],
            ..Chart::default()
        },
        Chart {
            title: "M-RMSE, turn rate".into(),
            x_label: "time (s)".into(),
            y_label: "M-RMSE ω (rad/s)".into(),
            series: pick(|s| s.multi_step_omega, false),
            ..Chart::default()
        },
        Chart {
            title: "M-RMSZ, turn rate".into(),
            x_label: "time (s)".into(),
            y_label: "M-RMSZ ω".into(),
            series: pick(|s| s.multi_step_omega, true),
            hlines: vec![calibrated()],
            ..Chart::default()
        },
    ];
    chart_grid(&charts, 2)
}

/// Bars of the headline figures per variant (like the paper's Fig. 5 and
/// the means of Fig. 6).
pub fn metrics_svg(runs: &[RunSummary]) -> String {
    let panel = |title: &str, f: fn(&RunSummary) -> f64| BarPanel {
        title: title.into(),
        bars: runs
            .iter()
            .map(|r| Bar {
                label: r.variant.clone(),
                value: f(r),
                colour: variant_colour(&r.variant).into(),
            })
            .collect(),
    };
    bar_grid(
        &[
            panel("lateral RMS (m)", |r| r.lateral_rms_m),
            panel("lateral p95 (m)", |r| r.lateral_p95_m),
            panel("mean step cost", |r| r.step_cost_mean),
            panel("cumulative cost", |r| r.cumulative_cost),
            panel("time (s)", |r| r.time_s),
            panel("M-RMSE v (m/s)", |r| r.m_rmse_v),
            panel("M-RMSZ v", |r| r.m_rmsz_v),
            panel("M-RMSE ω (rad/s)", |r| r.m_rmse_omega),
            panel("M-RMSZ ω", |r| r.m_rmsz_omega),
            panel("step time p50 (µs)", |r| r.step_time_p50_us),
        ],
        5,
    )
}

#[cfg(test)]
mod tests {
    use super::super::fixtures::{check, run, summary, CANDIDATES};
    use super::*;

    #[test]
    fn multi_step_shows_its_labels() {
        let (r1, a1) = run("BLR", 200, 1);
        let (r2, a2) = run("BLR-DNN", 180, 1);
        let runs = [
            PlotRun {
                variant: "BLR",
                records: &r1,
                analysis: &a1,
                candidates: &CANDIDATES[..1],
            },
            PlotRun {
                variant: "BLR-DNN",
                records: &r2,
                analysis: &a2,
                candidates: &CANDIDATES[1..2],
            },
        ];
        check(
            &multi_step_svg(&runs),
            &[
                "M-RMSE, speed",
                "M-RMSZ, speed",
                "M-RMSE, turn rate",
                "M-RMSZ, turn rate",
                "time (s)",
                "M-RMSE v (m/s)",
                "M-RMSZ v",
                "M-RMSE ω (rad/s)",
                "M-RMSZ ω",
                "BLR",
                "BLR-DNN",
                "calibrated (1)",
            ],
        );
    }

    #[test]
    fn metrics_show_their_labels() {
        let runs = [
            summary("BLR", 1.0),
            summary("DNN", 0.8),
            summary("BLR-DNN", 0.6),
            summary("MM", 0.7),
        ];
        let svg = metrics_svg(&runs);
        check(
            &svg,
            &[
                "lateral RMS (m)",
                "lateral p95 (m)",
                "mean step cost",
                "cumulative cost",
                "time (s)",
                "M-RMSE v (m/s)",
                "M-RMSZ v",
                "M-RMSE ω (rad/s)",
                "M-RMSZ ω",
                "step time p50 (µs)",
                "BLR",
                "DNN",
                "BLR-DNN",
                "MM",
                "n/a",
            ],
        );
        // Each variant's bars in its colour.
        for r in &runs {
            let fill = format!("fill=\"{}\"", variant_colour(&r.variant).to_uppercase());
            assert!(svg.contains(&fill), "{fill}");
        }
    }
}
