//! The demo's figures: trajectories, lateral error, speed, MM's posterior
//! and its switches over terrain changes, multi-step prediction errors,
//! headline metrics and training losses, each an SVG document drawn with
//! [`super::charts`].

use crate::learning::training::{EpochReport, NetworkRole};
use crate::running::closed_loop::StepRecord;

use super::charts::{
    bar_grid, chart_grid, Band, Bar, BarPanel, Chart, HLine, LegendPosition, Series, SeriesKind,
    VLine,
};

use crate::running::metrics::{RunAnalysis, RunSummary, SampleMetrics};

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
            HLine {
                y: limit,
                colour: "#555555".into(),
                label: format!("limit ±{limit} m"),
            },
            HLine {
                y: -limit,
                colour: "#555555".into(),
                label: String::new(),
            },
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
        // The turn rate fills the plot; the legend gets its own room.
        y_headroom: 0.4,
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

/// Colours of the candidates of a model-selection run, in order.
const CANDIDATE_COLOURS: [&str; 4] = ["#d62728", "#1f77b4", "#2ca02c", "#ff7f0e"];

/// Where a probability axis is labelled.
const PROBABILITY_TICKS: [f64; 5] = [0.0, 0.25, 0.5, 0.75, 1.0];

/// Colour of the terrain-change markers.
const TERRAIN_COLOUR: &str = "#8c564b";

/// `p(name)` against time for each candidate of `run`.
fn posterior_series(run: &PlotRun<'_>) -> Vec<Series> {
    run.candidates
        .iter()
        .enumerate()
        .map(|(j, name)| {
            Series::new(
                format!("p({name})"),
                CANDIDATE_COLOURS[j % CANDIDATE_COLOURS.len()],
                run.records
                    .iter()
                    .map(|x| [x.t, x.posterior.get(j).copied().unwrap_or(f64::NAN)])
                    .collect(),
            )
        })
        .collect()
}

/// The active candidate's index against time, as a step line.
fn active_series(run: &PlotRun<'_>, label: String) -> Series {
    Series {
        dashed: true,
        width: 1.0,
        kind: SeriesKind::Step,
        ..Series::new(
            label,
            "#000000",
            run.records
                .iter()
                .map(|x| [x.t, x.report.active as f64])
                .collect(),
        )
    }
}

/// The posterior band in which the switching rule keeps the active model,
/// shaded; only two candidates have one (with more, whether a posterior
/// switches depends on the others).
fn dead_band(run: &PlotRun<'_>, threshold: f64) -> Vec<Band> {
    if run.candidates.len() != 2 {
        return Vec::new();
    }
    // No switch while p_best < (1 + threshold)·p_active: p within
    // [1/(2 + threshold), (1 + threshold)/(2 + threshold)].
    let lo = 1.0 / (2.0 + threshold);
    vec![Band {
        lo,
        hi: 1.0 - lo,
        colour: "#c8c8c8".into(),
        label: "dead band".into(),
    }]
}

/// MM's posterior of each candidate against time (like the paper's Fig. 7),
/// the dead band of the switching rule shaded for two candidates.
pub fn posterior_svg(run: &PlotRun<'_>, threshold: f64) -> String {
    let mut series = posterior_series(run);
    let numbered: Vec<String> = run
        .candidates
        .iter()
        .enumerate()
        .map(|(j, name)| format!("{j} = {name}"))
        .collect();
    series.push(active_series(
        run,
        format!("active model ({})", numbered.join(", ")),
    ));
    let chart = Chart {
        title: format!("{}: model posterior (eq. 17)", run.variant),
        x_label: "time (s)".into(),
        y_label: "probability".into(),
        series,
        bands: dead_band(run, threshold),
        // Headroom above 1 for the legend.
        y_range: Some((-0.05, 1.45)),
        y_ticks: PROBABILITY_TICKS.to_vec(),
        ..Chart::default()
    };
    chart_grid(&[chart], 1)
}

/// A terrain change along the course, for marking on a chart.
#[derive(Debug, Clone, PartialEq)]
pub struct TerrainMark {
    /// Time of the change (s).
    pub t: f64,
    /// Name of the terrain entered.
    pub terrain: String,
}

/// MM's posterior of each candidate and its active model against time, the
/// terrain changes as labelled vertical lines and each switch of the active
/// model marked.
///
/// Two panels on a shared time axis: the posteriors (with the dead band of
/// the switching rule at `threshold` shaded for two candidates, as in
/// [`posterior_svg`]), and the active model as a step line over the
/// candidates' names with a point at each switch.
pub fn switches_svg(run: &PlotRun<'_>, terrain_changes: &[TerrainMark], threshold: f64) -> String {
    let marks: Vec<VLine> = terrain_changes
        .iter()
        .map(|m| VLine {
            x: m.t,
            colour: TERRAIN_COLOUR.into(),
            label: m.terrain.clone(),
        })
        .collect();
    let switches: Vec<[f64; 2]> = run
        .records
        .windows(2)
        .filter(|w| w[0].report.active != w[1].report.active)
        .map(|w| [w[1].t, w[1].report.active as f64])
        .collect();
    let n_switches = switches.len();
    let posterior = Chart {
        title: format!("{}: model posterior over terrain changes", run.variant),
        x_label: "time (s)".into(),
        y_label: "probability".into(),
        series: posterior_series(run),
        bands: dead_band(run, threshold),
        vlines: marks.clone(),
        // The terrain names go in the headroom above 1 and the legend in the
        // room below 0, where neither hides the other; the panel is taller
        // to keep the posteriors readable between them.
        y_range: Some((-0.45, 1.3)),
        y_ticks: PROBABILITY_TICKS.to_vec(),
        height: Some(440),
        legend: LegendPosition::BottomCentre,
        ..Chart::default()
    };
    let n = run.candidates.len().max(1) as f64;
    let active = Chart {
        title: format!(
            "{}: active model, {n_switches} switch{}",
            run.variant,
            if n_switches == 1 { "" } else { "es" }
        ),
        x_label: "time (s)".into(),
        y_label: "active model".into(),
        series: vec![
            Series {
                dashed: false,
                width: 2.0,
                ..active_series(run, "active model".into())
            },
            Series {
                width: 4.0,
                kind: SeriesKind::Points,
                ..Series::new("switch", "#d62728", switches)
            },
        ],
        vlines: marks,
        // As above: room above the candidates for the terrain names and
        // below for the legend.
        y_range: Some((-0.5 - 0.3 * n, n - 0.5 + 0.35 * n)),
        legend: LegendPosition::BottomCentre,
        y_names: run.candidates.iter().map(|c| (*c).to_owned()).collect(),
        ..Chart::default()
    };
    chart_grid(&[posterior, active], 1)
}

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

#[cfg(test)]
mod tests {
    use infeat::controller::{Command, MeasurementStatus, StepMode, StepReport};
    use infeat::{Channel, Pose, State, Twist};

    use super::*;

    /// A record at `t` on a circle of radius 5 m, with MM's `active`
    /// candidate and `posterior`.
    fn record(t: f64, active: usize, posterior: Vec<f64>) -> StepRecord {
        let state = State {
            pose: Pose {
                x: 5.0 * (0.1 * t).cos(),
                y: 5.0 * (0.1 * t).sin(),
                theta: 0.1 * t,
            },
            twist: Twist {
                v: 0.5 + 0.01 * t,
                omega: 0.1,
            },
        };
        StepRecord {
            t,
            state,
            measured: state,
            report: StepReport {
                command: Command { v: 0.5, omega: 0.1 },
                mode: StepMode::Optimal,
                measurement: MeasurementStatus::Valid,
                active,
                switched: None,
                smpc: None,
                smpc_error: None,
                features: [0.0; 2],
                inversion_residual: [0.0; 2],
                progress: 0.5 * t,
                lateral_error: 0.0,
                log_likelihood: 0.0,
            },
            step_us: 100.0,
            learned_us: 10.0,
            plan_offset: 0,
            travelled: 0.5 * t,
            predicted_v: None,
            predicted_omega: None,
            posterior,
            online: [[0.0; 3]; 2],
        }
    }

    fn summary(variant: &str, scale: f64) -> RunSummary {
        RunSummary {
            variant: variant.into(),
            completed: true,
            time_s: 60.0 * scale,
            lateral_rms_m: 0.02 * scale,
            lateral_p95_m: 0.04 * scale,
            lateral_max_m: 0.06 * scale,
            step_cost_mean: 0.3 * scale,
            cumulative_cost: 180.0 * scale,
            constraint_violations: 0,
            m_rmse_v: 0.01 * scale,
            // An undefined figure must show as "n/a", not break the panel.
            m_rmsz_v: f64::NAN,
            m_rmse_omega: 0.02 * scale,
            m_rmsz_omega: 1.1 * scale,
            step_time_p50_us: 900.0 * scale,
            step_time_p95_us: 1200.0 * scale,
            step_time_max_us: 2000.0 * scale,
            max_command_step_v: 0.05,
            max_command_step_omega: 0.1,
        }
    }

    /// A run of `n` records with `candidates` candidates, switching from the
    /// first to the last at a third of the way and back at two thirds, and
    /// per-sample figures with a gap (NaN) in the middle.
    fn run(variant: &str, n: usize, candidates: usize) -> (Vec<StepRecord>, RunAnalysis) {
        let records: Vec<StepRecord> = (0..n)
            .map(|k| {
                let t = 0.1 * k as f64;
                let active = if (n / 3..2 * n / 3).contains(&k) {
                    candidates - 1
                } else {
                    0
                };
                let mut posterior = vec![0.1 / candidates as f64; candidates];
                posterior[active] = 1.0 - 0.1 * (candidates - 1) as f64 / candidates as f64;
                record(t, active, posterior)
            })
            .collect();
        let samples = (0..n)
            .map(|k| {
                let gap = k == n / 2;
                let e = if gap {
                    f64::NAN
                } else {
                    0.01 * (k as f64).sin()
                };
                SampleMetrics {
                    progress: 0.05 * k as f64,
                    lateral: e,
                    heading: 0.0,
                    speed_ref: 0.6,
                    cost: 0.1,
                    violation: false,
                    multi_step_v: (!gap).then_some((0.01, 0.9)),
                    multi_step_omega: (!gap).then_some((0.02, 1.2)),
                }
            })
            .collect();
        let analysis = RunAnalysis {
            summary: summary(variant, 1.0),
            samples,
        };
        (records, analysis)
    }

    /// The text of every `<text>` element of an SVG document.
    fn texts(svg: &str) -> Vec<String> {
        svg.split("<text")
            .skip(1)
            .filter_map(|t| {
                let body = &t[t.find('>')? + 1..];
                Some(body[..body.find("</text>")?].trim().to_owned())
            })
            .collect()
    }

    /// `s` as the SVG backend writes text.
    fn escaped(s: &str) -> String {
        s.replace('&', "&amp;")
            .replace('<', "&lt;")
            .replace('>', "&gt;")
            .replace('"', "&quot;")
            .replace('\'', "&apos;")
    }

    /// Asserts `svg` is a whole SVG document whose text includes each of
    /// `expected` (titles, axis labels, legend labels).
    fn check(svg: &str, expected: &[&str]) {
        assert!(svg.starts_with("<svg"), "{}", &svg[..80.min(svg.len())]);
        assert!(svg.trim_end().ends_with("</svg>"));
        assert!(!svg.contains("could not be drawn"), "{svg}");
        let texts = texts(svg);
        for e in expected {
            let e = escaped(e);
            assert!(texts.contains(&e), "no text {e:?} in {texts:?}");
        }
    }

    const CANDIDATES: [&str; 4] = ["BLR", "BLR-DNN", "DNN", "BLR & DNN <tempered>"];

    #[test]
    fn trajectories_lateral_and_speed_show_their_labels() {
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
        let course: Vec<[f64; 2]> = (0..64)
            .map(|i| {
                let a = 0.1 * f64::from(i);
                [5.0 * a.cos(), 5.0 * a.sin()]
            })
            .collect();
        check(
            &trajectories_svg(&runs, &course),
            &[
                "Trajectories on the test course (test terrain)",
                "x (m)",
                "y (m)",
                "course",
                "BLR",
                "BLR-DNN",
            ],
        );
        check(
            &lateral_svg(&runs, 0.3),
            &[
                "Lateral error (true position)",
                "time (s)",
                "lateral error (m)",
                "BLR",
                "BLR-DNN",
                "limit ±0.3 m",
            ],
        );
        check(
            &speed_svg(&runs),
            &[
                "Speed",
                "Turn rate",
                "time (s)",
                "v (m/s)",
                "ω (rad/s)",
                "BLR",
                "BLR-DNN",
                "v_ref (BLR)",
            ],
        );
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
    fn the_equal_aspect_keeps_a_circle_round() {
        // A circle of radius 5 about the origin: its extreme points must be
        // as far apart in pixels across as up and down.
        let course: Vec<[f64; 2]> = (0..=360)
            .map(|i| {
                let a = f64::from(i).to_radians();
                [5.0 * a.cos(), 5.0 * a.sin()]
            })
            .collect();
        let svg = trajectories_svg(&[], &course);
        let (mut x0, mut x1, mut y0, mut y1) = (i32::MAX, i32::MIN, i32::MAX, i32::MIN);
        for line in svg.lines().filter(|l| l.contains("stroke=\"#BBBBBB\"")) {
            let Some(points) = line.split("points=\"").nth(1) else {
                continue;
            };
            for p in points.trim_end_matches("\"/>").split(' ') {
                let mut xy = p.split(',').filter_map(|v| v.parse::<i32>().ok());
                if let (Some(x), Some(y)) = (xy.next(), xy.next()) {
                    (x0, x1, y0, y1) = (x0.min(x), x1.max(x), y0.min(y), y1.max(y));
                }
            }
        }
        // The legend's sample of the course is inside the circle.
        let (w, h) = (x1 - x0, y1 - y0);
        assert!(w > 100 && (w - h).abs() <= 3, "{w} × {h} px");
    }

    #[test]
    fn posterior_and_switches_show_their_labels() {
        for n in 2..=4 {
            let candidates = &CANDIDATES[..n];
            let (records, analysis) = run("MM", 300, n);
            let mm = PlotRun {
                variant: "MM",
                records: &records,
                analysis: &analysis,
                candidates,
            };
            let numbered: Vec<String> = candidates
                .iter()
                .enumerate()
                .map(|(j, c)| format!("{j} = {c}"))
                .collect();
            let active = format!("active model ({})", numbered.join(", "));
            let mut expected = vec![
                "MM: model posterior (eq. 17)",
                "time (s)",
                "probability",
                active.as_str(),
            ];
            let labels: Vec<String> = candidates.iter().map(|c| format!("p({c})")).collect();
            expected.extend(labels.iter().map(String::as_str));
            if n == 2 {
                expected.push("dead band");
            }
            check(&posterior_svg(&mm, 0.1), &expected);

            let marks = [
                TerrainMark {
                    t: 8.0,
                    terrain: "sand".into(),
                },
                TerrainMark {
                    t: 21.5,
                    terrain: "wet grass".into(),
                },
            ];
            let svg = switches_svg(&mm, &marks, 0.1);
            let mut expected = vec![
                "MM: model posterior over terrain changes",
                "MM: active model, 2 switches",
                "time (s)",
                "probability",
                "active model",
                "switch",
                "sand",
                "wet grass",
            ];
            expected.extend(labels.iter().map(String::as_str));
            // The active model's axis names the candidates.
            expected.extend(candidates.iter().copied());
            if n == 2 {
                expected.push("dead band");
            }
            check(&svg, &expected);
            // The two switches as points (the legend's sample is a third).
            assert_eq!(svg.matches("<circle").count(), 3, "{n} candidates: {svg}");
        }
    }

    #[test]
    fn metrics_and_training_show_their_labels() {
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

        let mut history = Vec::new();
        for role in [NetworkRole::Forward, NetworkRole::Inverse] {
            for channel in Channel::ALL {
                for epoch in 1..=5 {
                    history.push(EpochReport {
                        channel,
                        role,
                        epoch,
                        epochs: 5,
                        train_loss: 1.0 / epoch as f64,
                        validation_loss: 1.2 / epoch as f64,
                    });
                }
            }
        }
        let titles: Vec<String> = [NetworkRole::Forward, NetworkRole::Inverse]
            .iter()
            .flat_map(|role| {
                ["speed", "turn rate"].map(|channel| format!("{role} model, {channel} channel"))
            })
            .collect();
        let mut expected = vec![
            "epoch",
            "mean |error| (m/s²)",
            "mean |error| (rad/s²)",
            "mean |error| (m/s)",
            "mean |error| (rad/s)",
            "training split",
            "validation split",
        ];
        expected.extend(titles.iter().map(String::as_str));
        check(&training_svg(&history), &expected);
    }
}
