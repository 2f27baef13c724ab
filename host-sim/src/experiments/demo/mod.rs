//! The simulator's main job, `infeat-sim demo`: the whole of the paper's
//! Sec. IV–V on the simulated robot, and two stages beyond it.
//!
//! [`run_stages`] runs the stages in order, each a function of its own:
//!
//! 1. the data: training data on the training terrain and a held-out log
//!    ([`networks::data_stage`]);
//! 2. the networks: the four trained (or loaded from a model file) and
//!    scored on the held-out log, Sec. IV-B ([`networks::networks_stage`]);
//! 3. the paper's four variants, BLR, DNN, BLR-DNN and MM, on the test
//!    course on the test terrain over the plant seeds, Sec. V
//!    ([`variants::variant_runs`]), and the ablation from the untempered
//!    batch posterior ([`variants::ablation_runs`]);
//! 4. the adaptation checks, DNN against BLR-DNN in three scenarios
//!    ([`adaptation::checks_stage`]);
//! 5. beyond the paper: three terrains along one course
//!    ([`terrains::terrains_stage`]) and a course that saturates the
//!    commands ([`saturation::saturation_stage`]);
//! 6. the anchors: pure pursuit swept on the same course, each variant
//!    against it fair in time ([`anchors::anchor_stage`]), and BLR-DNN
//!    against it on each of the plant's terrains
//!    ([`terrain_anchors::terrain_anchors_stage`]).
//!
//! They return plain numbers and runs ([`DemoResults`]); `report::demo`
//! writes them as `report.md`, the SVG plots, the CSV logs and the JSON
//! files. Stage messages and progress go to standard error.

pub mod adaptation;
pub mod anchors;
pub mod config;
pub mod networks;
pub mod saturation;
pub mod selection;
pub mod stages;
pub mod straights;
pub mod terrain_anchors;
pub mod terrains;
pub mod variants;

pub use adaptation::{AdaptationCheck, Expectation};
pub use anchors::{AnchorOutcome, FairComparison};
pub use config::DemoConfig;
pub use networks::{Data, Networks};
pub use stages::{run_stages, DemoResults, Timings};
pub use straights::{FrozenModelCheck, SpeedNoteInput, StraightSpeed};
pub use terrain_anchors::TerrainAnchor;
pub use variants::{VariantRun, VariantRuns};
