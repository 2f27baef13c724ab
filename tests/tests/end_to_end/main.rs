//! Host end to end: the simulator's pipelines as the command line runs
//! them — closed-loop runs on the premise plant and on the Rapier plant,
//! the demo and its report, laps driven one after another with a stop
//! between them, data generation and training (against a reference
//! trainer too), the model-file round trip, scenario files, tuning, the
//! comparison table, the QP benchmark against DAQP, and rosbag2/MCAP in
//! and out against rosbags and mcap-ros2-support.
//!
//! One test binary of three: `properties` checks the core's math alone,
//! `wire` the protocol, the node and the hardware in the loop. A file is a
//! module, named for what it tests.

mod adaptation;
mod closed_loop;
mod compare;
mod daqp;
mod demo;
mod laps;
mod mcap;
mod rapier_plant;
mod sim_training;
mod trainer_reference;
mod tune;
