//! The generic chart layer: line, step and point series with horizontal
//! reference lines, shaded bands and labelled vertical markers, bar panels,
//! and grids of either as one SVG document, drawn with `plotters`' SVG
//! backend into a `String`. Nothing here knows about the demo;
//! [`super::plots`] builds its figures from these.
//!
//! # Layout
//!
//! `spec` holds what a chart shows (the public types), `axes` the scales
//! and ticks, `style` the shared look, `series` the drawing of one series,
//! `chart` and `bars` the drawing of one panel, `svg` the grids and the SVG
//! document. The public items are re-exported here.

mod axes;
mod bars;
mod chart;
mod series;
mod spec;
mod style;
mod svg;

pub use spec::{Band, Bar, BarPanel, Chart, HLine, LegendPosition, Series, SeriesKind, VLine};
pub use svg::{bar_grid, chart_grid};
