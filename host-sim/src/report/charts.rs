//! The generic chart layer: line charts with reference lines and shaded
//! bands, bar panels, and grids of either as one SVG document. Nothing here
//! knows about the demo; [`super::plots`] builds its figures from these.

use std::fmt::Write as _;

use super::format_value;
use super::plots::variant_colour;

/// One line of a chart.
#[derive(Debug, Clone)]
pub struct Series {
    /// Legend text.
    pub label: String,
    /// Stroke colour.
    pub colour: String,
    /// Points `[x, y]`; a non-finite point breaks the line.
    pub points: Vec<[f64; 2]>,
    /// Dashed stroke.
    pub dashed: bool,
    /// Stroke width, px.
    pub width: f64,
}

impl Series {
    /// A solid 1.5 px line.
    pub fn new(label: impl Into<String>, colour: impl Into<String>, points: Vec<[f64; 2]>) -> Self {
        Self {
            label: label.into(),
            colour: colour.into(),
            points,
            dashed: false,
            width: 1.5,
        }
    }
}

/// A line chart: axes with ticks, lines, horizontal reference lines and
/// shaded horizontal bands, a legend.
#[derive(Debug, Clone, Default)]
pub struct Chart {
    /// Title above the plot.
    pub title: String,
    /// Label of the x axis.
    pub x_label: String,
    /// Label of the y axis.
    pub y_label: String,
    /// The lines.
    pub series: Vec<Series>,
    /// Horizontal lines `(y, colour, label)`.
    pub hlines: Vec<(f64, String, String)>,
    /// Shaded bands `(y_lo, y_hi, colour, label)`.
    pub bands: Vec<(f64, f64, String, String)>,
    /// Fixed y range (otherwise from the data).
    pub y_range: Option<(f64, f64)>,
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

const PANEL_W: f64 = 640.0;
const PANEL_H: f64 = 360.0;
const MARGIN_L: f64 = 64.0;
const MARGIN_R: f64 = 16.0;
const MARGIN_T: f64 = 32.0;
const MARGIN_B: f64 = 46.0;

fn esc(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

/// Tick positions covering `[lo, hi]` at a 1-2-5 step.
fn ticks(lo: f64, hi: f64) -> Vec<f64> {
    let span = hi - lo;
    if !(span.is_finite() && span > 0.0) {
        return vec![lo];
    }
    let raw = span / 6.0;
    let mag = 10f64.powf(raw.log10().floor());
    let step = [1.0, 2.0, 5.0, 10.0]
        .into_iter()
        .map(|m| m * mag)
        .find(|s| *s >= raw)
        .unwrap_or(10.0 * mag);
    let first = (lo / step).ceil() as i64;
    let last = (hi / step).floor() as i64;
    (first..=last).map(|i| i as f64 * step).collect()
}

fn tick_label(x: f64) -> String {
    let a = x.abs();
    if a == 0.0 {
        "0".into()
    } else if !(1e-3..1e5).contains(&a) {
        format!("{x:.0e}")
    } else if a >= 10.0 || (x - x.round()).abs() < 1e-9 {
        format!("{x:.0}")
    } else if a >= 1.0 {
        format!("{x:.1}")
    } else {
        let s = format!("{x:.3}");
        s.trim_end_matches('0').trim_end_matches('.').to_owned()
    }
}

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
        for (y, ..) in &self.hlines {
            y0 = y0.min(*y);
            y1 = y1.max(*y);
        }
        let x = padded(x0, x1, 0.02);
        let y = match self.y_range {
            Some(r) => r,
            None => padded(y0, y1, 0.05),
        };
        (x, y)
    }

    /// The chart as an `<svg>` element of `PANEL_W × PANEL_H` at `(ox, oy)`.
    fn render(&self, ox: f64, oy: f64) -> String {
        let ((mut x0, mut x1), (mut y0, mut y1)) = self.data_range();
        let pw = PANEL_W - MARGIN_L - MARGIN_R;
        let ph = PANEL_H - MARGIN_T - MARGIN_B;
        if self.equal_aspect {
            let sx = pw / (x1 - x0);
            let sy = ph / (y1 - y0);
            if sx > sy {
                let c = 0.5 * (x0 + x1);
                let half = 0.5 * pw / sy;
                (x0, x1) = (c - half, c + half);
            } else {
                let c = 0.5 * (y0 + y1);
                let half = 0.5 * ph / sx;
                (y0, y1) = (c - half, c + half);
            }
        }
        let px = |x: f64| MARGIN_L + (x - x0) / (x1 - x0) * pw;
        let py = |y: f64| MARGIN_T + (y1 - y) / (y1 - y0) * ph;
        let mut s = String::new();
        let _ = writeln!(
            s,
            r#"<svg x="{ox}" y="{oy}" width="{PANEL_W}" height="{PANEL_H}" viewBox="0 0 {PANEL_W} {PANEL_H}">"#
        );
        let _ = writeln!(
            s,
            r#"<rect x="0" y="0" width="{PANEL_W}" height="{PANEL_H}" fill="white"/>"#
        );
        let _ = writeln!(
            s,
            r#"<text x="{:.1}" y="20" font-size="15" text-anchor="middle" font-weight="bold">{}</text>"#,
            MARGIN_L + pw / 2.0,
            esc(&self.title)
        );
        let _ = writeln!(
            s,
            r#"<defs><clipPath id="clip{ox}_{oy}"><rect x="{MARGIN_L}" y="{MARGIN_T}" width="{pw}" height="{ph}"/></clipPath></defs>"#
        );
        for (lo, hi, colour, _) in &self.bands {
            let (a, b) = (py(hi.min(y1)), py(lo.max(y0)));
            if b > a {
                let _ = writeln!(
                    s,
                    r#"<rect x="{MARGIN_L}" y="{a:.2}" width="{pw}" height="{:.2}" fill="{colour}" opacity="0.5"/>"#,
                    b - a
                );
            }
        }
        // Grid and ticks.
        for t in ticks(x0, x1) {
            let x = px(t);
            let _ = writeln!(
                s,
                r##"<line x1="{x:.2}" y1="{MARGIN_T}" x2="{x:.2}" y2="{:.2}" stroke="#e0e0e0"/><text x="{x:.2}" y="{:.2}" font-size="11" text-anchor="middle">{}</text>"##,
                MARGIN_T + ph,
                MARGIN_T + ph + 15.0,
                tick_label(t)
            );
        }
        for t in ticks(y0, y1) {
            let y = py(t);
            let _ = writeln!(
                s,
                r##"<line x1="{MARGIN_L}" y1="{y:.2}" x2="{:.2}" y2="{y:.2}" stroke="#e0e0e0"/><text x="{:.2}" y="{:.2}" font-size="11" text-anchor="end">{}</text>"##,
                MARGIN_L + pw,
                MARGIN_L - 5.0,
                y + 4.0,
                tick_label(t)
            );
        }
        let _ = writeln!(
            s,
            r#"<rect x="{MARGIN_L}" y="{MARGIN_T}" width="{pw}" height="{ph}" fill="none" stroke="black"/>"#
        );
        let _ = writeln!(
            s,
            r#"<text x="{:.1}" y="{:.1}" font-size="12" text-anchor="middle">{}</text>"#,
            MARGIN_L + pw / 2.0,
            PANEL_H - 8.0,
            esc(&self.x_label)
        );
        let _ = writeln!(
            s,
            r#"<text x="14" y="{:.1}" font-size="12" text-anchor="middle" transform="rotate(-90 14 {:.1})">{}</text>"#,
            MARGIN_T + ph / 2.0,
            MARGIN_T + ph / 2.0,
            esc(&self.y_label)
        );
        let _ = writeln!(s, r#"<g clip-path="url(#clip{ox}_{oy})">"#);
        for (y, colour, _) in &self.hlines {
            let _ = writeln!(
                s,
                r#"<line x1="{MARGIN_L}" y1="{:.2}" x2="{:.2}" y2="{:.2}" stroke="{colour}" stroke-dasharray="6 4"/>"#,
                py(*y),
                MARGIN_L + pw,
                py(*y)
            );
        }
        for series in &self.series {
            let dash = if series.dashed {
                r#" stroke-dasharray="5 3""#
            } else {
                ""
            };
            let mut run: Vec<String> = Vec::new();
            let flush = |run: &mut Vec<String>, s: &mut String| {
                if run.len() > 1 {
                    let _ = writeln!(
                        s,
                        r#"<polyline fill="none" stroke="{}" stroke-width="{}"{dash} points="{}"/>"#,
                        series.colour,
                        series.width,
                        run.join(" ")
                    );
                }
                run.clear();
            };
            for p in &series.points {
                if p[0].is_finite() && p[1].is_finite() {
                    run.push(format!("{:.2},{:.2}", px(p[0]), py(p[1])));
                } else {
                    flush(&mut run, &mut s);
                }
            }
            flush(&mut run, &mut s);
        }
        s.push_str("</g>\n");
        // Legend.
        let mut entries: Vec<(String, String, bool)> = self
            .series
            .iter()
            .filter(|x| !x.label.is_empty())
            .map(|x| (x.label.clone(), x.colour.clone(), false))
            .collect();
        entries.extend(
            self.hlines
                .iter()
                .filter(|h| !h.2.is_empty())
                .map(|h| (h.2.clone(), h.1.clone(), false)),
        );
        entries.extend(
            self.bands
                .iter()
                .filter(|b| !b.3.is_empty())
                .map(|b| (b.3.clone(), b.2.clone(), true)),
        );
        if !entries.is_empty() {
            let lw = 12.0
                + 7.0
                    * entries
                        .iter()
                        .map(|e| e.0.chars().count())
                        .max()
                        .unwrap_or(0) as f64
                + 28.0;
            let lh = 8.0 + 16.0 * entries.len() as f64;
            let (lx, ly) = match self.legend {
                LegendPosition::TopRight => (MARGIN_L + pw - lw - 6.0, MARGIN_T + 6.0),
                LegendPosition::Centre => (MARGIN_L + (pw - lw) / 2.0, MARGIN_T + (ph - lh) / 2.0),
                LegendPosition::BottomCentre => {
                    (MARGIN_L + (pw - lw) / 2.0, MARGIN_T + ph - lh - 6.0)
                }
            };
            let _ = writeln!(
                s,
                r##"<rect x="{lx:.1}" y="{ly:.1}" width="{lw:.1}" height="{lh:.1}" fill="white" opacity="0.85" stroke="#999"/>"##
            );
            for (i, (label, colour, band)) in entries.iter().enumerate() {
                let y = ly + 14.0 + 16.0 * i as f64;
                if *band {
                    let _ = writeln!(
                        s,
                        r#"<rect x="{:.1}" y="{:.1}" width="20" height="8" fill="{colour}" opacity="0.5"/>"#,
                        lx + 6.0,
                        y - 7.0
                    );
                } else {
                    let _ = writeln!(
                        s,
                        r#"<line x1="{:.1}" y1="{:.1}" x2="{:.1}" y2="{:.1}" stroke="{colour}" stroke-width="2.5"/>"#,
                        lx + 6.0,
                        y - 3.0,
                        lx + 26.0,
                        y - 3.0
                    );
                }
                let _ = writeln!(
                    s,
                    r#"<text x="{:.1}" y="{y:.1}" font-size="11">{}</text>"#,
                    lx + 32.0,
                    esc(label)
                );
            }
        }
        s.push_str("</svg>\n");
        s
    }
}

/// Bars of one figure per variant.
#[derive(Debug, Clone)]
pub struct BarPanel {
    /// Title (the figure and its unit).
    pub title: String,
    /// `(variant, value)` bars.
    pub bars: Vec<(String, f64)>,
}

impl BarPanel {
    fn render(&self, ox: f64, oy: f64, w: f64, h: f64) -> String {
        let (ml, mr, mt, mb) = (56.0, 10.0, 30.0, 36.0);
        let pw = w - ml - mr;
        let ph = h - mt - mb;
        let top = self
            .bars
            .iter()
            .map(|b| b.1)
            .filter(|v| v.is_finite())
            .fold(0.0f64, f64::max);
        let top = if top > 0.0 { top * 1.15 } else { 1.0 };
        let py = |v: f64| mt + ph * (1.0 - v / top);
        let mut s = String::new();
        let _ = writeln!(
            s,
            r#"<svg x="{ox}" y="{oy}" width="{w}" height="{h}" viewBox="0 0 {w} {h}"><rect width="{w}" height="{h}" fill="white"/>"#
        );
        let _ = writeln!(
            s,
            r#"<text x="{:.1}" y="18" font-size="13" text-anchor="middle" font-weight="bold">{}</text>"#,
            ml + pw / 2.0,
            esc(&self.title)
        );
        for t in ticks(0.0, top) {
            let y = py(t);
            let _ = writeln!(
                s,
                r##"<line x1="{ml}" y1="{y:.2}" x2="{:.2}" y2="{y:.2}" stroke="#e0e0e0"/><text x="{:.1}" y="{:.1}" font-size="10" text-anchor="end">{}</text>"##,
                ml + pw,
                ml - 4.0,
                y + 3.5,
                tick_label(t)
            );
        }
        let n = self.bars.len().max(1) as f64;
        let slot = pw / n;
        for (i, (label, v)) in self.bars.iter().enumerate() {
            let x = ml + slot * (i as f64 + 0.2);
            let bw = slot * 0.6;
            if v.is_finite() {
                let y = py(v.max(0.0));
                let _ = writeln!(
                    s,
                    r#"<rect x="{x:.2}" y="{y:.2}" width="{bw:.2}" height="{:.2}" fill="{}"/><text x="{:.2}" y="{:.2}" font-size="10" text-anchor="middle">{}</text>"#,
                    mt + ph - y,
                    variant_colour(label),
                    x + bw / 2.0,
                    y - 3.0,
                    format_value(*v)
                );
            } else {
                let _ = writeln!(
                    s,
                    r#"<text x="{:.2}" y="{:.2}" font-size="10" text-anchor="middle">n/a</text>"#,
                    x + bw / 2.0,
                    mt + ph - 3.0
                );
            }
            let _ = writeln!(
                s,
                r#"<text x="{:.2}" y="{:.2}" font-size="11" text-anchor="middle">{}</text>"#,
                x + bw / 2.0,
                mt + ph + 15.0,
                esc(label)
            );
        }
        let _ = writeln!(
            s,
            r#"<rect x="{ml}" y="{mt}" width="{pw}" height="{ph}" fill="none" stroke="black"/></svg>"#
        );
        s
    }
}

fn document(width: f64, height: f64, body: &str) -> String {
    format!(
        "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{width}\" height=\"{height}\" viewBox=\"0 0 {width} {height}\" font-family=\"Helvetica, Arial, sans-serif\">\n{body}</svg>\n"
    )
}

/// Charts on a grid of `columns`, as an SVG document.
pub fn chart_grid(charts: &[Chart], columns: usize) -> String {
    let columns = columns.max(1);
    let rows = charts.len().div_ceil(columns).max(1);
    let mut body = String::new();
    for (i, c) in charts.iter().enumerate() {
        let (col, row) = (i % columns, i / columns);
        body.push_str(&c.render(col as f64 * PANEL_W, row as f64 * PANEL_H));
    }
    document(columns as f64 * PANEL_W, rows as f64 * PANEL_H, &body)
}

/// Bar panels on one row of `columns`, as an SVG document.
pub fn bar_grid(panels: &[BarPanel], columns: usize) -> String {
    let (w, h) = (300.0, 250.0);
    let columns = columns.max(1);
    let rows = panels.len().div_ceil(columns).max(1);
    let mut body = String::new();
    for (i, p) in panels.iter().enumerate() {
        let (col, row) = (i % columns, i / columns);
        body.push_str(&p.render(col as f64 * w, row as f64 * h, w, h));
    }
    document(columns as f64 * w, rows as f64 * h, &body)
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
}
