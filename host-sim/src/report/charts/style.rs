//! The look every chart shares (grid and legend colours, the font and its
//! sizes, colour parsing) and the plotters types every drawing takes.

use plotters::coord::Shift;
use plotters::prelude::*;

use super::axes::Axis;

pub(super) const GRID: RGBColor = RGBColor(0xe0, 0xe0, 0xe0);
pub(super) const LEGEND_BORDER: RGBColor = RGBColor(0x99, 0x99, 0x99);
/// Length of a line's sample in the legend, px.
pub(super) const LEGEND_SAMPLE: i32 = 22;

// Font sizes are plotters' (the SVG backend writes `size / 1.24`): these
// come out near 15 px titles, 12 px axis labels and 11 px ticks and legend.
pub(super) const FONT: &str = "Helvetica, Arial, sans-serif";
pub(super) const TITLE_SIZE: f64 = 19.0;
pub(super) const AXIS_SIZE: f64 = 15.0;
pub(super) const TICK_SIZE: f64 = 13.5;
pub(super) const BAR_TITLE_SIZE: f64 = 16.5;

pub(super) type Area<'a> = DrawingArea<SVGBackend<'a>, Shift>;
pub(super) type Context<'a, 'b> = ChartContext<'a, SVGBackend<'b>, Cartesian2d<Axis, Axis>>;
pub(super) type DrawResult = Result<(), DrawingAreaErrorKind<std::io::Error>>;

/// `#rrggbb` as a colour, grey when it is not one (a typo should show as
/// a grey line, not lose the chart).
pub(super) fn rgb(hex: &str) -> RGBColor {
    let digits = hex.trim_start_matches('#');
    let byte = |i: usize| {
        digits
            .get(i..i + 2)
            .and_then(|s| u8::from_str_radix(s, 16).ok())
    };
    match (digits.len(), byte(0), byte(2), byte(4)) {
        (6, Some(r), Some(g), Some(b)) => RGBColor(r, g, b),
        _ => RGBColor(0x7f, 0x7f, 0x7f),
    }
}

pub(super) fn pixels(width: f64) -> u32 {
    width.round().max(1.0) as u32
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn colours_parse_and_fall_back_to_grey() {
        assert_eq!(rgb("#1f77b4"), RGBColor(0x1f, 0x77, 0xb4));
        assert_eq!(rgb("red"), RGBColor(0x7f, 0x7f, 0x7f));
    }
}
