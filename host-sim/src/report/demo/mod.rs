//! The demo's outputs: [`run_demo`] runs the stages of
//! [`crate::experiments::demo`] and [`write()`] puts their results into the
//! output directory as `report.md`, the SVG plots, a CSV log per variant,
//! `summary.json`, the stages' JSON files and the model file.
//!
//! [`setup`] is the report's "What was run", [`notes`] the notes under the
//! comparison, [`sections`] the sections on the anchors and the
//! adaptation checks, [`selection`] the selection's targets, [`beyond`]
//! those beyond the paper.

pub mod beyond;
pub mod files;
pub mod notes;
pub mod sections;
pub mod selection;
pub mod setup;

pub use files::{run_demo, write, DemoOutcome};
pub use notes::{ablation_note, speed_note, terrain_contrast, terrain_contrast_for};
