//! Drawing a [`BarPanel`]: one bar per run with its value written above
//! it ("n/a" for an undefined one).

use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use super::axes::{tick_label, tick_step, ticks, Axis};
use super::spec::BarPanel;
use super::style::{rgb, Area, DrawResult, BAR_TITLE_SIZE, FONT, GRID, TICK_SIZE};
use crate::report::format_value;

impl BarPanel {
    /// Draws the panel on `panel`.
    pub(super) fn draw(&self, panel: &Area<'_>) -> DrawResult {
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
