//! Benchmarks behind `infeat-sim bench`: each writes its section of
//! `DIR/bench.json` and leaves the others in place.
pub mod qp;
