//! The experiments: the paper's demo and the stages beyond it, the fault
//! bench, laps driven one after another, tuning, and the benchmarks.

pub mod bench;
pub mod demo;
pub mod faults;
pub mod laps;
pub mod tune;
