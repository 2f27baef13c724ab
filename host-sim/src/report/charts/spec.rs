//! What a chart or a bar panel shows: its series, reference lines, bands,
//! markers, axes' settings and legend, as plain data for the drawing code.

use plotters::prelude::SeriesLabelPosition;

/// How a series' points are joined.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum SeriesKind {
    /// Straight lines between consecutive points.
    #[default]
    Line,
    /// A value held until the next point's `x` (a discrete state such as
    /// the active model).
    Step,
    /// A filled circle at each point, no line.
    Points,
}

/// One series of a chart.
#[derive(Debug, Clone)]
pub struct Series {
    /// Legend text (no legend entry when empty).
    pub label: String,
    /// Stroke colour, `#rrggbb`.
    pub colour: String,
    /// Points `[x, y]`; a non-finite point breaks the line.
    pub points: Vec<[f64; 2]>,
    /// Dashed stroke.
    pub dashed: bool,
    /// Stroke width, or the radius of [`SeriesKind::Points`], px (the SVG
    /// backend draws whole pixels, so it is rounded).
    pub width: f64,
    /// How the points are joined.
    pub kind: SeriesKind,
}

impl Series {
    /// A solid 2 px line.
    pub fn new(label: impl Into<String>, colour: impl Into<String>, points: Vec<[f64; 2]>) -> Self {
        Self {
            label: label.into(),
            colour: colour.into(),
            points,
            dashed: false,
            width: 2.0,
            kind: SeriesKind::Line,
        }
    }
}

/// A dashed horizontal line across the plot at a fixed `y`.
#[derive(Debug, Clone, PartialEq)]
pub struct HLine {
    /// Where, in data units.
    pub y: f64,
    /// Colour, `#rrggbb`.
    pub colour: String,
    /// Legend text (no legend entry when empty).
    pub label: String,
}

/// A shaded horizontal band across the plot.
#[derive(Debug, Clone, PartialEq)]
pub struct Band {
    /// Lower edge, in data units.
    pub lo: f64,
    /// Upper edge, in data units.
    pub hi: f64,
    /// Fill colour, `#rrggbb` (drawn half transparent).
    pub colour: String,
    /// Legend text (no legend entry when empty).
    pub label: String,
}

/// A dashed vertical line at a fixed `x`, labelled beside its top rather
/// than in the legend (there may be many, each with its own name).
#[derive(Debug, Clone, PartialEq)]
pub struct VLine {
    /// Where, in data units.
    pub x: f64,
    /// Colour, `#rrggbb`.
    pub colour: String,
    /// Text written down the line's right side from the top (none when
    /// empty).
    pub label: String,
}

/// A chart: axes with ticks, series, horizontal reference lines, shaded
/// horizontal bands, vertical markers and a legend.
#[derive(Debug, Clone, Default)]
pub struct Chart {
    /// Title above the plot.
    pub title: String,
    /// Label of the x axis.
    pub x_label: String,
    /// Label of the y axis.
    pub y_label: String,
    /// The series, drawn in order (later on top).
    pub series: Vec<Series>,
    /// Horizontal reference lines.
    pub hlines: Vec<HLine>,
    /// Shaded bands, under everything else.
    pub bands: Vec<Band>,
    /// Labelled vertical markers.
    pub vlines: Vec<VLine>,
    /// Fixed y range (otherwise from the data).
    pub y_range: Option<(f64, f64)>,
    /// Room left empty above the data for the legend, as a share of the
    /// data's span (with the range from the data).
    pub y_headroom: f64,
    /// When not empty, the y axis' ticks (otherwise a round step over the
    /// range), such as a probability's 0 to 1 on a range with headroom.
    pub y_ticks: Vec<f64>,
    /// When not empty, the y axis is categorical: `y = i` is labelled
    /// `y_names[i]` and no other tick is drawn.
    pub y_names: Vec<String>,
    /// Panel height, px (360 when `None`); a grid's row is as tall as its
    /// tallest chart.
    pub height: Option<u32>,
    /// Same scale on both axes (trajectories).
    pub equal_aspect: bool,
    /// Where the legend sits inside the plot.
    pub legend: LegendPosition,
}

/// Where a chart's legend sits inside the plot area.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum LegendPosition {
    /// Top right corner.
    #[default]
    TopRight,
    /// Middle of the plot (the empty inside of a loop).
    Centre,
    /// Bottom middle.
    BottomCentre,
}

impl LegendPosition {
    pub(super) fn plotters(self) -> SeriesLabelPosition {
        match self {
            Self::TopRight => SeriesLabelPosition::UpperRight,
            Self::Centre => SeriesLabelPosition::MiddleMiddle,
            Self::BottomCentre => SeriesLabelPosition::LowerMiddle,
        }
    }
}

/// One bar of a [`BarPanel`].
#[derive(Debug, Clone, PartialEq)]
pub struct Bar {
    /// Name under the bar.
    pub label: String,
    /// Height; a non-finite value is shown as "n/a".
    pub value: f64,
    /// Fill colour, `#rrggbb`.
    pub colour: String,
}

/// Bars of one figure, one per run.
#[derive(Debug, Clone)]
pub struct BarPanel {
    /// Title (the figure and its unit).
    pub title: String,
    /// The bars, left to right.
    pub bars: Vec<Bar>,
}
