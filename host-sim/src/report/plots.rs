//! The demo's figures: trajectories, lateral error, speed, MM's posterior,
//! multi-step prediction errors, headline metrics and training losses, each
//! an SVG document drawn with [`super::charts`].

use crate::closed_loop::StepRecord;
use crate::training::{EpochReport, NetworkRole};

use super::charts::{bar_grid, chart_grid, BarPanel, Chart, LegendPosition, Series};
use super::{RunAnalysis, RunSummary, SampleMetrics};

/// Colour of a variant in every plot.
pub fn variant_colour(variant: &str) -> &'static str {
    match variant {
        "BLR" => "#d62728",
        "DNN" => "#9467bd",
        "BLR-DNN" => "#1f77b4",
        "MM" => "#2ca02c",
        _ => "#7f7f7f",
    }
}

/// One run's records with its analysis, for plotting.
#[derive(Debug, Clone, Copy)]
pub struct PlotRun<'a> {
    /// Variant name.
    pub variant: &'a str,
    /// The run's records.
    pub records: &'a [StepRecord],
    /// Its analysis (samples aligned with `records`).
    pub analysis: &'a RunAnalysis,
    /// Names of its candidates.
    pub candidates: &'a [&'a str],
}

/// The four trajectories over the course (true positions).
pub fn trajectories_svg(runs: &[PlotRun<'_>], course: &[[f64; 2]]) -> String {
    let mut series = vec![Series {
        dashed: true,
        width: 3.0,
        ..Series::new("course", "#bbbbbb", course.to_vec())
    }];
    for r in runs {
        series.push(Series::new(
            r.variant,
            variant_colour(r.variant),
            r.records
                .iter()
                .take(r.analysis.samples.len())
                .map(|x| [x.state.pose.x, x.state.pose.y])
                .collect(),
        ));
    }
    let chart = Chart {
        title: "Trajectories on the test course (test terrain)".into(),
        x_label: "x (m)".into(),
        y_label: "y (m)".into(),
        series,
        equal_aspect: true,
        legend: LegendPosition::Centre,
        ..Chart::default()
    };
    chart_grid(&[chart], 1)
}

fn time_series(
    runs: &[PlotRun<'_>],
    f: impl Fn(&StepRecord, &SampleMetrics) -> f64,
) -> Vec<Series> {
    runs.iter()
        .map(|r| {
            Series::new(
                r.variant,
                variant_colour(r.variant),
                r.records
                    .iter()
                    .zip(&r.analysis.samples)
                    .map(|(x, s)| [x.t, f(x, s)])
                    .collect(),
            )
        })
        .collect()
}

/// Lateral error against time per variant, with the SMPC's limit.
pub fn lateral_svg(runs: &[PlotRun<'_>], limit: f64) -> String {
    let chart = Chart {
        title: "Lateral error (true position)".into(),
        x_label: "time (s)".into(),
        y_label: "lateral error (m)".into(),
        series: time_series(runs, |_, s| s.lateral),
        hlines: vec![
            (limit, "#555555".into(), format!("limit ±{limit} m")),
            (-limit, "#555555".into(), String::new()),
        ],
        legend: LegendPosition::BottomCentre,
        ..Chart::default()
    };
    chart_grid(&[chart], 1)
}

/// Speed against time per variant, with the course's speed reference of
/// the first run.
pub fn speed_svg(runs: &[PlotRun<'_>]) -> String {
    let mut series = time_series(runs, |x, _| x.state.twist.v);
    if let Some(r) = runs.first() {
        series.push(Series {
            dashed: true,
            ..Series::new(
                format!("v_ref ({})", r.variant),
                "#444444",
                r.records
                    .iter()
                    .zip(&r.analysis.samples)
                    .map(|(x, s)| [x.t, s.speed_ref])
                    .collect(),
            )
        });
    }
    let turn = Chart {
        title: "Turn rate".into(),
        x_label: "time (s)".into(),
        y_label: "ω (rad/s)".into(),
        series: time_series(runs, |x, _| x.state.twist.omega),
        legend: LegendPosition::Centre,
        ..Chart::default()
    };
    let speed = Chart {
        title: "Speed".into(),
        x_label: "time (s)".into(),
        y_label: "v (m/s)".into(),
        series,
        legend: LegendPosition::BottomCentre,
        ..Chart::default()
    };
    chart_grid(&[speed, turn], 1)
}

/// MM's posterior of each candidate against time (like the paper's Fig. 7),
/// the dead band of the switching rule shaded for two candidates.
pub fn posterior_svg(run: &PlotRun<'_>, threshold: f64) -> String {
    let colours = ["#d62728", "#1f77b4", "#2ca02c", "#ff7f0e"];
    let mut series = Vec::new();
    for (j, name) in run.candidates.iter().enumerate() {
        series.push(Series::new(
            format!("p({name})"),
            colours[j % colours.len()],
            run.records
                .iter()
                .map(|x| [x.t, x.posterior.get(j).copied().unwrap_or(f64::NAN)])
                .collect(),
        ));
    }
    let active_label = format!("active model (0 = {})", run.candidates.join(", 1 = "));
    series.push(Series {
        dashed: true,
        width: 1.0,
        ..Series::new(
            active_label,
            "#000000",
            run.records
                .iter()
                .map(|x| [x.t, x.report.active as f64])
                .collect(),
        )
    });
    let bands = if run.candidates.len() == 2 {
        // No switch while p_best < (1 + threshold)·p_active: p within
        // [1/(2 + threshold), (1 + threshold)/(2 + threshold)].
        let lo = 1.0 / (2.0 + threshold);
        vec![(lo, 1.0 - lo, "#c8c8c8".to_owned(), "dead band".to_owned())]
    } else {
        Vec::new()
    };
    let chart = Chart {
        title: format!("{}: model posterior (eq. 17)", run.variant),
        x_label: "time (s)".into(),
        y_label: "probability".into(),
        series,
        bands,
        // Headroom above 1 for the legend.
        y_range: Some((-0.05, 1.45)),
        ..Chart::default()
    };
    chart_grid(&[chart], 1)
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
            hlines: vec![(1.0, "#555555".into(), "calibrated (1)".into())],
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
            hlines: vec![(1.0, "#555555".into(), "calibrated (1)".into())],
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
        bars: runs.iter().map(|r| (r.variant.clone(), f(r))).collect(),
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

/// Training and validation loss per epoch of the four networks.
pub fn training_svg(history: &[EpochReport]) -> String {
    let mut charts = Vec::new();
    for role in [NetworkRole::Forward, NetworkRole::Inverse] {
        for ch in infeat::Channel::ALL {
            let of = |f: fn(&EpochReport) -> f64| -> Vec<[f64; 2]> {
                history
                    .iter()
                    .filter(|r| r.role == role && r.channel == ch)
                    .map(|r| [r.epoch as f64, f(r)])
                    .collect()
            };
            let unit = match (role, ch) {
                (NetworkRole::Forward, infeat::Channel::Speed) => "m/s²",
                (NetworkRole::Forward, infeat::Channel::TurnRate) => "rad/s²",
                (NetworkRole::Inverse, infeat::Channel::Speed) => "m/s",
                (NetworkRole::Inverse, infeat::Channel::TurnRate) => "rad/s",
            };
            let channel = match ch {
                infeat::Channel::Speed => "speed",
                infeat::Channel::TurnRate => "turn rate",
            };
            charts.push(Chart {
                title: format!("{role} model, {channel} channel"),
                x_label: "epoch".into(),
                y_label: format!("mean |error| ({unit})"),
                series: vec![
                    Series::new("training split", "#1f77b4", of(|r| r.train_loss)),
                    Series::new("validation split", "#ff7f0e", of(|r| r.validation_loss)),
                ],
                ..Chart::default()
            });
        }
    }
    chart_grid(&charts, 2)
}
