//! Axes and their scales: round 1-2-5 tick steps, tick labels with as many
//! decimals as the step needs, padded data ranges, and the linear axis that
//! draws ticks (and grid lines) only where it is told.

use std::ops::Range;

use plotters::coord::ranged1d::{DefaultFormatting, KeyPointHint};
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::Ranged;

/// The 1-2-5 step that puts about six ticks on `[lo, hi]` (none for an
/// empty or non-finite span).
pub(super) fn tick_step(lo: f64, hi: f64) -> Option<f64> {
    let span = hi - lo;
    if !(span.is_finite() && span > 0.0) {
        return None;
    }
    let raw = span / 6.0;
    let mag = 10f64.powf(raw.log10().floor());
    Some(
        [1.0, 2.0, 5.0, 10.0]
            .into_iter()
            .map(|m| m * mag)
            .find(|s| *s >= raw)
            .unwrap_or(10.0 * mag),
    )
}

/// Tick positions covering `[lo, hi]` at a 1-2-5 step.
pub(super) fn ticks(lo: f64, hi: f64) -> Vec<f64> {
    let Some(step) = tick_step(lo, hi) else {
        return vec![lo];
    };
    // Tolerant of rounding, so an end that is a multiple of the step (1.2
    // at 0.05, which divides to 23.999…) keeps its tick.
    let first = (lo / step - 1e-9).ceil() as i64;
    let last = (hi / step + 1e-9).floor() as i64;
    (first..=last).map(|i| i as f64 * step).collect()
}

/// A tick's label with as many decimals as the step between ticks needs,
/// so neighbouring ticks never read the same.
pub(super) fn tick_label(x: f64, step: Option<f64>) -> String {
    let step = step.unwrap_or(1.0);
    if x.abs() < 1e-9 * step {
        return "0".into();
    }
    if x.abs() >= 1e5 || step < 1e-4 {
        return format!("{x:.1e}");
    }
    // The fewest decimals that write the step exactly (0.25 needs two).
    let digits = (0..6)
        .find(|&d| {
            let scaled = step * 10f64.powi(d);
            (scaled - scaled.round()).abs() < 1e-6 * scaled.max(1.0)
        })
        .unwrap_or(6) as usize;
    format!("{x:.digits$}")
}

/// Width of the y axis' label area: the longest tick label (the estimate
/// plotters' SVG layout uses, about 0.6 em a character) and the rotated
/// axis label beside it.
pub(super) fn y_label_area(labels: impl Iterator<Item = String>) -> u32 {
    let longest = labels.map(|l| l.chars().count()).max().unwrap_or(0);
    (longest as u32 * 7 + 30).max(58)
}

/// `[lo, hi]` widened by `pad` of its span on each side; a usable range
/// when it is empty or not finite (plotters asserts on a NaN range).
pub(super) fn padded(lo: f64, hi: f64, pad: f64) -> (f64, f64) {
    if !(lo.is_finite() && hi.is_finite()) {
        return (0.0, 1.0);
    }
    if hi - lo < 1e-12 {
        let d = lo.abs().max(1.0) * 0.1;
        return (lo - d, hi + d);
    }
    let d = (hi - lo) * pad;
    (lo - d, hi + d)
}

/// A linear axis over `range` with ticks (and grid lines) at `ticks` only:
/// plotters picks its own otherwise, which cannot give a categorical axis,
/// and its `WithKeyPoints` wrapper loses the `f64` axis' label formatter.
#[derive(Debug, Clone)]
pub(super) struct Axis {
    range: Range<f64>,
    ticks: Vec<f64>,
}

impl Axis {
    pub(super) fn new(lo: f64, hi: f64, ticks: Vec<f64>) -> Self {
        Self {
            range: lo..hi,
            ticks,
        }
    }
}

impl Ranged for Axis {
    type FormatOption = DefaultFormatting;
    type ValueType = f64;

    fn map(&self, value: &f64, limit: (i32, i32)) -> i32 {
        RangedCoordf64::from(self.range.clone()).map(value, limit)
    }

    fn key_points<Hint: KeyPointHint>(&self, hint: Hint) -> Vec<f64> {
        // Light (minor) grid lines are asked for with a weight that allows
        // them; there are none.
        if hint.weight().allow_light_points() {
            Vec::new()
        } else {
            self.ticks.clone()
        }
    }

    fn range(&self) -> Range<f64> {
        self.range.clone()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ticks_are_round_and_inside() {
        let t = ticks(-0.73, 2.4);
        assert!(t.len() >= 3);
        assert!(t.iter().all(|x| (-0.73..=2.4).contains(x)));
        assert_eq!(ticks(1.0, 1.0), vec![1.0]);
    }

    #[test]
    fn tick_labels_differ_at_a_fine_step() {
        let step = tick_step(1.0, 1.2);
        let labels: Vec<String> = ticks(1.0, 1.2)
            .into_iter()
            .map(|t| tick_label(t, step))
            .collect();
        assert_eq!(labels, ["1.00", "1.05", "1.10", "1.15", "1.20"]);
        assert_eq!(tick_label(0.75, Some(0.25)), "0.75");
        assert_eq!(tick_label(-20.0, Some(5.0)), "-20");
        assert_eq!(tick_label(1e-17, Some(0.1)), "0");
    }
}
