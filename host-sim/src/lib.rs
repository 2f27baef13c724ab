//! Host simulator for infeat: the robot plant, data generation and CSV
//! import, training, the paper's experiments, benchmarks and plots.
#![deny(missing_docs)]

pub mod bench;
pub mod closed_loop;
pub mod compare;
pub mod dataset;
pub mod demo;
pub mod faults;
pub mod hil;
pub mod link;
pub mod model_file;
pub mod node_server;
pub mod plant;
pub mod progress;
pub mod pure_pursuit;
pub mod report;
pub mod scenario;
pub mod training;
pub mod tune;
