//! The SVG writer: charts and bar panels laid out on a grid and drawn with
//! `plotters`' SVG backend into one document, a drawing error written into
//! the document rather than lost.

use plotters::prelude::*;

use super::spec::{BarPanel, Chart};
use super::style::{Area, DrawResult, AXIS_SIZE, FONT};

const PANEL_W: u32 = 640;
const PANEL_H: u32 = 360;
const BAR_W: u32 = 300;
const BAR_H: u32 = 250;

/// Draws with `draw` on a `size` SVG canvas and returns the document. A
/// chart is a side output of a run that has already produced its results,
/// so a drawing error becomes a document that says what failed instead of
/// an error or a panic that would lose them. Writing into a `String`
/// cannot fail for I/O reasons; what is left (a layout plotters rejects)
/// is a bug to see in the file, not to hide.
fn render(size: (u32, u32), draw: impl FnOnce(&Area<'_>) -> DrawResult) -> String {
    let mut svg = String::new();
    let outcome = {
        let root = SVGBackend::with_string(&mut svg, size).into_drawing_area();
        draw(&root).and_then(|()| root.present())
    };
    match outcome {
        Ok(()) => svg,
        Err(e) => {
            let mut failed = String::new();
            {
                let root = SVGBackend::with_string(&mut failed, size).into_drawing_area();
                // Text on an empty canvas has nothing left to fail on; if it
                // did, the document would still be valid, only blank.
                let _ = root.draw_text(
                    &format!("chart could not be drawn: {e}"),
                    &(FONT, AXIS_SIZE).into_text_style(&root),
                    (10, 20),
                );
                let _ = root.present();
            }
            failed
        }
    }
}

/// Charts on a grid of `columns`, as an SVG document.
pub fn chart_grid(charts: &[Chart], columns: usize) -> String {
    let columns = columns.max(1);
    let row_heights: Vec<u32> = charts
        .chunks(columns)
        .map(|row| {
            row.iter()
                .map(|c| c.height.unwrap_or(PANEL_H))
                .max()
                .unwrap_or(PANEL_H)
        })
        .collect();
    let label_widths: Vec<u32> = (0..columns)
        .map(|col| {
            charts
                .iter()
                .skip(col)
                .step_by(columns)
                .map(Chart::y_label_width)
                .max()
                .unwrap_or(0)
        })
        .collect();
    let height = row_heights.iter().sum::<u32>().max(PANEL_H);
    render((columns as u32 * PANEL_W, height), |root| {
        root.fill(&WHITE)?;
        let mut rest = root.clone();
        for (row, &h) in charts.chunks(columns).zip(&row_heights) {
            let (cells, below) = rest.split_vertically(h);
            for ((chart, cell), &w) in row
                .iter()
                .zip(cells.split_evenly((1, columns)))
                .zip(&label_widths)
            {
                chart.draw(&cell, w)?;
            }
            rest = below;
        }
        Ok(())
    })
}

/// Bar panels on a grid of `columns`, as an SVG document.
pub fn bar_grid(panels: &[BarPanel], columns: usize) -> String {
    let columns = columns.max(1);
    let rows = panels.len().div_ceil(columns).max(1);
    let size = (columns as u32 * BAR_W, rows as u32 * BAR_H);
    render(size, |root| {
        root.fill(&WHITE)?;
        for (bars, panel) in panels.iter().zip(root.split_evenly((rows, columns))) {
            bars.draw(&panel)?;
        }
        Ok(())
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::report::charts::spec::Series;

    #[test]
    fn a_nan_gap_draws_two_lines() {
        let chart = Chart {
            title: "gap".into(),
            // Unlabelled, so no legend sample adds a line of its colour.
            series: vec![Series::new(
                "",
                "#123456",
                vec![
                    [0.0, 0.0],
                    [1.0, 1.0],
                    [2.0, f64::NAN],
                    [3.0, 0.0],
                    [4.0, 1.0],
                ],
            )],
            ..Chart::default()
        };
        let svg = chart_grid(&[chart], 1);
        let lines = svg
            .lines()
            .filter(|l| l.starts_with("<polyline") && l.contains("stroke=\"#123456\""))
            .count();
        assert_eq!(lines, 2, "{svg}");
    }
}
