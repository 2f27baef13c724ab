//! Drawing a [`Chart`] on one panel: its data range (or the fixed one),
//! the y axis' ticks or category names, an equal aspect when asked, then
//! bands, reference lines, markers, series and the legend.

use plotters::element::DashedPathElement;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use super::axes::{padded, tick_label, tick_step, ticks, y_label_area, Axis};
use super::series::{draw_series, legend_entry};
use super::spec::Chart;
use super::style::{
    rgb, Area, DrawResult, AXIS_SIZE, FONT, GRID, LEGEND_BORDER, LEGEND_SAMPLE, TICK_SIZE,
    TITLE_SIZE,
};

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
    pub(super) fn y_label_width(&self) -> u32 {
        let (_, (y0, y1)) = self.data_range();
        let (ticks, step) = self.y_axis(y0, y1);
        y_label_area(ticks.into_iter().map(|y| self.y_tick_label(y, step)))
    }

    /// Draws the chart on `panel` with `y_label_width` px for the y axis'
    /// labels (the widest of a grid's column, so that the plots of a column
    /// line up).
    pub(super) fn draw(&self, panel: &Area<'_>, y_label_width: u32) -> DrawResult {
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
