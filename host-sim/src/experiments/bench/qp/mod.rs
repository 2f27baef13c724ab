//! `infeat-sim bench qp`: the core's dense QP solver against Clarabel and
//! OSQP on the same MPC-like QPs, in one process.
//!
//! The QP set is recorded from two closed-loop runs with horizon 30 and two
//! inputs per stage (60 variables):
//!
//! * **the SMPC's own QPs**: the core's [`infeat::controller::PaperController`]
//!   (the paper's BLR variant: identity features, online model fitted to a
//!   training log) driving the simulated robot on the test terrain around
//!   the 82 m test course; every one of its three passes per sample is
//!   recorded just before it is solved (90 rows: lateral, speed and
//!   turn-rate chance constraints, all soft; feature bounds);
//! * a planar double integrator tracking a circle, kept because its optimum
//!   has many more active constraints than the SMPC's: input bounds, hard
//!   input-rate rows, soft speed and position-corridor rows (180 rows).
//!
//! Every solver gets every QP in the same form; the soft rows (exact ℓ1
//! penalty) become one slack variable per row for Clarabel and OSQP, which
//! is how a user of those solvers would write them. Warm starts follow the
//! sequence: each QP starts from the previous QP's solution, shifted by one
//! stage when the horizon moved. Timings are the median of
//! [`REPEATS`] runs per QP; the figures in `bench.json` are medians over the
//! set. Problem data is converted to each solver's format outside the
//! timed region.
//!
//! Clarabel and OSQP are built with infeat-sim's `peers` feature (OSQP
//! needs cmake). Without it the benchmark runs ours and DAQP alone: the
//! table says the peers were not built, and in `bench.json` their columns
//! are `null` and `peers_not_built` says why.
//!
//! The stages of [`run_with`]: the set is recorded (`problems`, built with
//! `condense`), every solver runs on it (`solve` for ours and the timing,
//! `peers` for Clarabel and OSQP), the figures are summarised (`summary`),
//! and the problems are exported for DAQP (`export`).

mod condense;
mod data;
mod export;
#[cfg(feature = "peers")]
mod peers;
mod problems;
mod run;
mod solve;
mod summary;

pub use data::{QpData, Solver, HORIZON, INPUTS, MAXROWS, NV, PEER_TOLERANCE, REPEATS};
#[cfg(feature = "peers")]
pub use peers::{clarabel_objectives, osqp_cold_objectives, PeerForm};
pub use problems::problem_set;
pub use run::{run, run_with};
pub use solve::{load, shift_working_set, PeerRuns, Run};
pub use summary::{Summary, PEERS_NOT_BUILT};
