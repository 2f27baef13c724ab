//! Drawing one series: its finite runs (a non-finite point breaks the line)
//! as lines, dashed lines, staircases or points, and its legend entry.

use plotters::element::DashedPathElement;
use plotters::prelude::*;

use super::spec::{Series, SeriesKind};
use super::style::{pixels, rgb, Context, DrawResult, LEGEND_SAMPLE};

/// The runs of finite points, as plotters coordinates: a non-finite point
/// (a localisation dropout, an undefined figure) ends one line and the next
/// finite point starts another, rather than being joined across the gap.
pub(super) fn finite_runs(points: &[[f64; 2]]) -> Vec<Vec<(f64, f64)>> {
    points
        .split(|p| !(p[0].is_finite() && p[1].is_finite()))
        .filter(|run| !run.is_empty())
        .map(|run| run.iter().map(|p| (p[0], p[1])).collect())
        .collect()
}

/// A run of points as a staircase: each value held until the next `x`.
pub(super) fn staircase(run: &[(f64, f64)]) -> Vec<(f64, f64)> {
    let mut out = Vec::with_capacity(2 * run.len());
    for (i, &p) in run.iter().enumerate() {
        if let Some(&(_, y_prev)) = i.checked_sub(1).and_then(|j| run.get(j)) {
            out.push((p.0, y_prev));
        }
        out.push(p);
    }
    out
}

/// Draws a series' lines or points (without a legend entry, which
/// [`legend_entry`] adds later so the legend lists series first whatever
/// the drawing order).
pub(super) fn draw_series(ctx: &mut Context<'_, '_>, s: &Series) -> DrawResult {
    let style = rgb(&s.colour).stroke_width(pixels(s.width));
    let runs = finite_runs(&s.points);
    match s.kind {
        SeriesKind::Points => {
            let radius = pixels(s.width);
            ctx.draw_series(
                runs.into_iter()
                    .flatten()
                    .map(|p| Circle::new(p, radius, style.filled())),
            )?;
        }
        SeriesKind::Line | SeriesKind::Step => {
            let runs = runs.into_iter().map(|run| {
                if s.kind == SeriesKind::Step {
                    staircase(&run)
                } else {
                    run
                }
            });
            if s.dashed {
                ctx.draw_series(runs.map(|run| DashedPathElement::new(run, 5, 3, style)))?;
            } else {
                ctx.draw_series(runs.map(|run| PathElement::new(run, style)))?;
            }
        }
    }
    Ok(())
}

/// A legend entry for `s`: an empty series carrying its label and sample.
pub(super) fn legend_entry(ctx: &mut Context<'_, '_>, s: &Series) -> DrawResult {
    let style = rgb(&s.colour).stroke_width(pixels(s.width).min(3));
    let anno = ctx.draw_series(std::iter::empty::<PathElement<(f64, f64)>>())?;
    anno.label(s.label.as_str());
    match (s.kind, s.dashed) {
        (SeriesKind::Points, _) => {
            let radius = pixels(s.width);
            anno.legend(move |(x, y)| {
                Circle::new((x + LEGEND_SAMPLE / 2, y), radius, style.filled())
            });
        }
        (_, true) => {
            anno.legend(move |(x, y)| {
                DashedPathElement::new(vec![(x, y), (x + LEGEND_SAMPLE, y)], 5, 3, style)
            });
        }
        (_, false) => {
            anno.legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + LEGEND_SAMPLE, y)], style)
            });
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn non_finite_points_split_a_line() {
        let runs = finite_runs(&[
            [0.0, 1.0],
            [1.0, 2.0],
            [2.0, f64::NAN],
            [3.0, 4.0],
            [f64::INFINITY, 0.0],
        ]);
        assert_eq!(runs, vec![vec![(0.0, 1.0), (1.0, 2.0)], vec![(3.0, 4.0)]]);
    }

    #[test]
    fn a_staircase_holds_each_value() {
        assert_eq!(
            staircase(&[(0.0, 0.0), (1.0, 1.0), (2.0, 0.0)]),
            vec![(0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (2.0, 1.0), (2.0, 0.0)]
        );
    }
}
