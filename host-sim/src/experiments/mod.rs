//! The experiments: the paper's demo and the stages beyond it, the fault
//! bench, tuning, and the benchmarks.

pub mod bench;
pub mod demo;
pub mod faults;
pub mod tune;
