//! Host simulator for infeat: the robot plant, data generation and import,
//! training, closed-loop runs, the wire to a node or the firmware, the
//! experiments, and their reports.
//!
//! The modules are layers, each importing only those below it:
//! [`world`] → [`learning`] → [`running`] → [`wire`] → [`experiments`] →
//! [`report`]; the `infeat-sim` binary is the command line over them.
#![deny(missing_docs)]

pub mod experiments;
pub mod learning;
pub mod report;
pub mod running;
pub mod wire;
pub mod world;
