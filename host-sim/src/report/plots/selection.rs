//! The model-selection figures: MM's posterior of each candidate, the
//! switching rule's dead band, and the active model over terrain changes.

use super::runs::PlotRun;
use crate::report::charts::{chart_grid, Band, Chart, LegendPosition, Series, SeriesKind, VLine};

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

#[cfg(test)]
mod tests {
    use super::super::fixtures::{check, run, CANDIDATES};
    use super::*;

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
}
