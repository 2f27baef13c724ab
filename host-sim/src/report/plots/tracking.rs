//! The figures of the runs on the course: trajectories, lateral error and
//! speed against time.

use super::runs::{time_series, variant_colour, PlotRun};
use crate::report::charts::{chart_grid, Chart, HLine, LegendPosition, Series};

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

#[cfg(test)]
mod tests {
    use super::super::fixtures::{check, run, CANDIDATES};
    use super::*;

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
}
