//! Core properties: the fixed-size math of `infeat` and the controller
//! built from it, against independent references (batch posteriors,
//! tabulated quantiles, Clarabel, finite differences, plain-loop networks),
//! property tests and Monte Carlo. Everything here runs on the core crate
//! alone: no simulator plant, no wire.
//!
//! One test binary of three: `end_to_end` drives the host simulator's
//! pipelines, `wire` the protocol, the node and the hardware in the loop.
//! A file is a module, named for what it tests.

mod blr;
mod chance;
mod controller;
mod dynamics;
mod fallback;
mod input_feature;
mod learning;
mod mlp;
mod model_selection;
// A failed unwrap here is a failed test, which is what it should be.
#[allow(clippy::unwrap_used)]
mod path;
// Dense reference algebra indexes several arrays with one loop variable.
#[allow(clippy::needless_range_loop)]
mod qp;
mod qp_captured;
mod robustness;
mod smpc;
