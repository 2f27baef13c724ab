//! The generic chart layer: line, step and point series with horizontal
//! reference lines, shaded bands and labelled vertical markers, bar panels,
//! and grids of either as one SVG document, drawn with `plotters`' SVG
//! backend into a `String`. Nothing here knows about the demo;
//! [`super::plots`] builds its figures from these.

use std::ops::Range;

use plotters::coord::ranged1d::{DefaultFormatting, KeyPointHint};
use plotters::coord::types::RangedCoordf64;
use plotters::coord::Shift;
use plotters::element::DashedPathElement;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use super::format_value;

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
    fn plotters(self) -> SeriesLabelPosition {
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

const PANEL_W: u32 = 640;
const PANEL_H: u32 = 360;
const BAR_W: u32 = 300;
const BAR_H: u32 = 250;
const GRID: RGBColor = RGBColor(0xe0, 0xe0, 0xe0);
const LEGEND_BORDER: RGBColor = RGBColor(0x99, 0x99, 0x99);
/// Length of a line's sample in the legend, px.
const LEGEND_SAMPLE: i32 = 22;

// Font sizes are plotters' (the SVG backend writes `size / 1.24`): these
// come out near 15 px titles, 12 px axis labels and 11 px ticks and legend.
const FONT: &str = "Helvetica, Arial, sans-serif";
const TITLE_SIZE: f64 = 19.0;
const AXIS_SIZE: f64 = 15.0;
const TICK_SIZE: f64 = 13.5;
const BAR_TITLE_SIZE: f64 = 16.5;

type Area<'a> = DrawingArea<SVGBackend<'a>, Shift>;
type Context<'a, 'b> = ChartContext<'a, SVGBackend<'b>, Cartesian2d<Axis, Axis>>;
type DrawResult = Result<(), DrawingAreaErrorKind<std::io::Error>>;

/// `#rrggbb` as a colour, grey when it is not one (a typo should show as
/// a grey line, not lose the chart).
fn rgb(hex: &str) -> RGBColor {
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

fn pixels(width: f64) -> u32 {
    width.round().max(1.0) as u32
}

/// The 1-2-5 step that puts about six ticks on `[lo, hi]` (none for an
/// empty or non-finite span).
fn tick_step(lo: f64, hi: f64) -> Option<f64> {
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
fn ticks(lo: f64, hi: f64) -> Vec<f64> {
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
fn tick_label(x: f64, step: Option<f64>) -> String {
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
fn y_label_area(labels: impl Iterator<Item = String>) -> u32 {
    let longest = labels.map(|l| l.chars().count()).max().unwrap_or(0);
    (longest as u32 * 7 + 30).max(58)
}

/// `[lo, hi]` widened by `pad` of its span on each side; a usable range
/// when it is empty or not finite (plotters asserts on a NaN range).
fn padded(lo: f64, hi: f64, pad: f64) -> (f64, f64) {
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

/// The runs of finite points, as plotters coordinates: a non-finite point
/// (a localisation dropout, an undefined figure) ends one line and the next
/// finite point starts another, rather than being joined across the gap.
fn finite_runs(points: &[[f64; 2]]) -> Vec<Vec<(f64, f64)>> {
    points
        .split(|p| !(p[0].is_finite() && p[1].is_finite()))
        .filter(|run| !run.is_empty())
        .map(|run| run.iter().map(|p| (p[0], p[1])).collect())
        .collect()
}

/// A run of points as a staircase: each value held until the next `x`.
fn staircase(run: &[(f64, f64)]) -> Vec<(f64, f64)> {
    let mut out = Vec::with_capacity(2 * run.len());
    for (i, &p) in run.iter().enumerate() {
        if let Some(&(_, y_prev)) = i.checked_sub(1).and_then(|j| run.get(j)) {
            out.push((p.0, y_prev));
        }
        out.push(p);
    }
    out
}

/// A linear axis over `range` with ticks (and grid lines) at `ticks` only:
/// plotters picks its own otherwise, which cannot give a categorical axis,
/// and its `WithKeyPoints` wrapper loses the `f64` axis' label formatter.
#[derive(Debug, Clone)]
struct Axis {
    range: Range<f64>,
    ticks: Vec<f64>,
}

impl Axis {
    fn new(lo: f64, hi: f64, ticks: Vec<f64>) -> Self {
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

impl Chart {
    fn data_range(&self) -> ((f64, f64), (f64, f64)) {
        let (mut x0, mut x1, mut y0, mut y1) = (
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
        );
        for p in self.series.iter().flat_map(|s| &s.points) {
            if p[0].is_finite() && p[1].is_finite() {
                x0 = x0.min(p[0]);
                x1 = x1.max(p[0]);
                y0 = y0.min(p[1]);
                y1 = y1.max(p[1]);
            }
        }
        for v in self.vlines.iter().filter(|v| v.x.is_finite()) {
            x0 = x0.min(v.x);
            x1 = x1.max(v.x);
        }
        for h in self.hlines.iter().filter(|h| h.y.is_finite()) {
            y0 = y0.min(h.y);
            y1 = y1.max(h.y);
        }
        let x = padded(x0, x1, 0.02);
        let y = match self.y_range {
            Some((lo, hi)) => padded(lo, hi, 0.0),
            None if !self.y_names.is_empty() => (-0.5, self.y_names.len() as f64 - 0.5),
            None => {
                let (lo, hi) = padded(y0, y1, 0.05);
                (lo, hi + self.y_headroom.max(0.0) * (hi - lo))
            }
        };
        (x, y)
    }

    /// The y axis' ticks on `[y0, y1]` and the step their labels are
    /// written to.
    fn y_axis(&self, y0: f64, y1: f64) -> (Vec<f64>, Option<f64>) {
        if !self.y_names.is_empty() {
            (
                (0..self.y_names.len()).map(|i| i as f64).collect(),
                Some(1.0),
            )
        } else if !self.y_ticks.is_empty() {
            let step = self
                .y_ticks
                .windows(2)
                .map(|w| (w[1] - w[0]).abs())
                .filter(|d| *d > 0.0)
                .reduce(f64::min);
            (self.y_ticks.clone(), step)
        } else {
            (ticks(y0, y1), tick_step(y0, y1))
        }
    }

    fn y_tick_label(&self, y: f64, step: Option<f64>) -> String {
        if self.y_names.is_empty() {
            tick_label(y, step)
        } else {
            let i = y.round().max(0.0) as usize;
            self.y_names.get(i).cloned().unwrap_or_default()
        }
    }

    /// The width the y axis' labels need, px.
    fn y_label_width(&self) -> u32 {
        let (_, (y0, y1)) = self.data_range();
        let (ticks, step) = self.y_axis(y0, y1);
        y_label_area(ticks.into_iter().map(|y| self.y_tick_label(y, step)))
    }

    /// Draws the chart on `panel` with `y_label_width` px for the y axis'
    /// labels (the widest of a grid's column, so that the plots of a column
    /// line up).
    fn draw(&self, panel: &Area<'_>, y_label_width: u32) -> DrawResult {
        let body = panel
            .margin(4, 0, 0, 0)
            .titled(&self.title, (FONT, TITLE_SIZE, FontStyle::Bold).into_font())?;
        let ((mut x0, mut x1), (mut y0, mut y1)) = self.data_range();
        let mut builder = ChartBuilder::on(&body);
        builder
            .margin_left(8)
            .margin_right(16)
            .margin_bottom(6)
            .x_label_area_size(40)
            .y_label_area_size(y_label_width);
        if self.equal_aspect {
            // Building draws nothing; this one only measures the plot.
            let probe = builder.build_cartesian_2d(x0..x1, y0..y1)?;
            let (pw, ph) = probe.plotting_area().dim_in_pixel();
            let (pw, ph) = (f64::from(pw.max(1)), f64::from(ph.max(1)));
            let sx = pw / (x1 - x0);
            let sy = ph / (y1 - y0);
            if sx > sy {
                let (c, half) = (0.5 * (x0 + x1), 0.5 * pw / sy);
                (x0, x1) = (c - half, c + half);
            } else {
                let (c, half) = (0.5 * (y0 + y1), 0.5 * ph / sx);
                (y0, y1) = (c - half, c + half);
            }
        }
        let (y_ticks, y_step) = self.y_axis(y0, y1);
        let mut ctx = builder
            .build_cartesian_2d(Axis::new(x0, x1, ticks(x0, x1)), Axis::new(y0, y1, y_ticks))?;
        let x_step = tick_step(x0, x1);
        let x_format = |x: &f64| tick_label(*x, x_step);
        let y_format = |y: &f64| self.y_tick_label(*y, y_step);
        ctx.configure_mesh()
            .x_desc(self.x_label.as_str())
            .y_desc(self.y_label.as_str())
            .x_label_formatter(&x_format)
            .y_label_formatter(&y_format)
            .bold_line_style(GRID)
            .light_line_style(TRANSPARENT)
            .axis_style(BLACK)
            .label_style((FONT, TICK_SIZE))
            .axis_desc_style((FONT, AXIS_SIZE))
            .draw()?;

        for b in &self.bands {
            let (lo, hi) = (b.lo.max(y0), b.hi.min(y1));
            if hi > lo {
                ctx.draw_series(std::iter::once(Rectangle::new(
                    [(x0, lo), (x1, hi)],
                    rgb(&b.colour).mix(0.5).filled(),
                )))?;
            }
        }
        for h in self.hlines.iter().filter(|h| h.y.is_finite()) {
            ctx.draw_series(std::iter::once(DashedPathElement::new(
                vec![(x0, h.y), (x1, h.y)],
                6,
                4,
                rgb(&h.colour),
            )))?;
        }
        for v in self.vlines.iter().filter(|v| v.x.is_finite()) {
            let colour = rgb(&v.colour);
            ctx.draw_series(std::iter::once(DashedPathElement::new(
                vec![(v.x, y0), (v.x, y1)],
                5,
                4,
                colour,
            )))?;
            if !v.label.is_empty() {
                // Down the line, so marks close together do not overlap.
                let style = TextStyle::from((FONT, TICK_SIZE).into_font())
                    .color(&colour)
                    .transform(FontTransform::Rotate90)
                    .pos(Pos::new(HPos::Left, VPos::Bottom));
                ctx.draw_series(std::iter::once(
                    EmptyElement::at((v.x, y1)) + Text::new(v.label.clone(), (2, 6), style),
                ))?;
            }
        }
        for s in &self.series {
            draw_series(&mut ctx, s)?;
        }
        ctx.plotting_area()
            .draw(&Rectangle::new([(x0, y0), (x1, y1)], BLACK))?;

        let mut labelled = false;
        for s in self.series.iter().filter(|s| !s.label.is_empty()) {
            legend_entry(&mut ctx, s)?;
            labelled = true;
        }
        for h in self.hlines.iter().filter(|h| !h.label.is_empty()) {
            let style: ShapeStyle = rgb(&h.colour).into();
            ctx.draw_series(std::iter::empty::<PathElement<(f64, f64)>>())?
                .label(h.label.as_str())
                .legend(move |(x, y)| {
                    DashedPathElement::new(vec![(x, y), (x + LEGEND_SAMPLE, y)], 6, 4, style)
                });
            labelled = true;
        }
        for b in self.bands.iter().filter(|b| !b.label.is_empty()) {
            let style = rgb(&b.colour).mix(0.5).filled();
            ctx.draw_series(std::iter::empty::<PathElement<(f64, f64)>>())?
                .label(b.label.as_str())
                .legend(move |(x, y)| {
                    Rectangle::new([(x, y - 4), (x + LEGEND_SAMPLE, y + 4)], style)
                });
            labelled = true;
        }
        if labelled {
            ctx.configure_series_labels()
                .position(self.legend.plotters())
                .margin(8)
                .legend_area_size(LEGEND_SAMPLE + 6)
                .background_style(WHITE.mix(0.85))
                .border_style(LEGEND_BORDER)
                .label_font((FONT, TICK_SIZE))
                .draw()?;
        }
        Ok(())
    }
}

/// Draws a series' lines or points (without a legend entry, which
/// [`legend_entry`] adds later so the legend lists series first whatever
/// the drawing order).
fn draw_series(ctx: &mut Context<'_, '_>, s: &Series) -> DrawResult {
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
fn legend_entry(ctx: &mut Context<'_, '_>, s: &Series) -> DrawResult {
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

impl BarPanel {
    /// Draws the panel on `panel`.
    fn draw(&self, panel: &Area<'_>) -> DrawResult {
        let body = panel.margin(4, 0, 0, 0).titled(
            &self.title,
            (FONT, BAR_TITLE_SIZE, FontStyle::Bold).into_font(),
        )?;
        let top = self
            .bars
            .iter()
            .map(|b| b.value)
            .filter(|v| v.is_finite())
            .fold(0.0f64, f64::max);
        // Headroom for the value written above the tallest bar.
        let top = if top > 0.0 { top * 1.15 } else { 1.0 };
        let n = self.bars.len().max(1) as f64;
        let centres: Vec<f64> = (0..self.bars.len()).map(|i| i as f64 + 0.5).collect();
        let mut ctx = ChartBuilder::on(&body)
            .margin_left(4)
            .margin_right(10)
            .margin_bottom(4)
            .x_label_area_size(24)
            .y_label_area_size(50)
            .build_cartesian_2d(
                Axis::new(0.0, n, centres),
                Axis::new(0.0, top, ticks(0.0, top)),
            )?;
        let x_format = |x: &f64| {
            let i = x.floor().max(0.0) as usize;
            self.bars
                .get(i)
                .map(|b| b.label.clone())
                .unwrap_or_default()
        };
        let y_step = tick_step(0.0, top);
        let y_format = |y: &f64| tick_label(*y, y_step);
        ctx.configure_mesh()
            .disable_x_mesh()
            .x_label_formatter(&x_format)
            .y_label_formatter(&y_format)
            .bold_line_style(GRID)
            .light_line_style(TRANSPARENT)
            .axis_style(BLACK)
            .label_style((FONT, TICK_SIZE))
            .draw()?;
        let value_style = TextStyle::from((FONT, TICK_SIZE - 1.0).into_font())
            .pos(Pos::new(HPos::Center, VPos::Bottom));
        for (i, b) in self.bars.iter().enumerate() {
            let x = i as f64;
            let (height, text) = if b.value.is_finite() {
                (b.value.max(0.0), format_value(b.value))
            } else {
                (0.0, "n/a".to_owned())
            };
            if height > 0.0 {
                ctx.draw_series(std::iter::once(Rectangle::new(
                    [(x + 0.2, 0.0), (x + 0.8, height)],
                    rgb(&b.colour).filled(),
                )))?;
            }
            ctx.draw_series(std::iter::once(
                EmptyElement::at((x + 0.5, height)) + Text::new(text, (0, -3), value_style.clone()),
            ))?;
        }
        ctx.plotting_area()
            .draw(&Rectangle::new([(0.0, 0.0), (n, top)], BLACK))?;
        Ok(())
    }
}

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

    #[test]
    fn colours_parse_and_fall_back_to_grey() {
        assert_eq!(rgb("#1f77b4"), RGBColor(0x1f, 0x77, 0xb4));
        assert_eq!(rgb("red"), RGBColor(0x7f, 0x7f, 0x7f));
    }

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
