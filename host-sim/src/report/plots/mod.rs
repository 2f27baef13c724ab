//! The demo's figures: trajectories, lateral error, speed, MM's posterior
//! and its switches over terrain changes, multi-step prediction errors,
//! headline metrics and training losses, each an SVG document drawn with
//! [`super::charts`].
//!
//! # Layout
//!
//! One file per family of figures: `tracking` (the runs on the course),
//! `selection` (the model posterior and switches), `metrics` (multi-step
//! errors and headline bars), `losses` (training); `runs` holds what they
//! all draw from. The public items are re-exported here.

mod losses;
mod metrics;
mod runs;
mod selection;
mod tracking;

#[cfg(test)]
mod fixtures;

pub use losses::training_svg;
pub use metrics::{metrics_svg, multi_step_svg};
pub use runs::{variant_colour, PlotRun};
pub use selection::{posterior_svg, switches_svg, TerrainMark};
pub use tracking::{lateral_svg, speed_svg, trajectories_svg};
