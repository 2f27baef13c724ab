//! # infeat — stochastic MPC over learned input features
//!
//! An allocation-free `no_std` implementation of *Meta Learning With Paired
//! Forward and Inverse Models for Efficient Receding Horizon Control*: small
//! MLPs learned offline map a command to an *input feature* and back, a
//! recursive Bayesian linear regression adapts the dynamics online, and a
//! stochastic MPC optimises the input feature instead of the command.
//!
//! ```
//! use infeat::blr::{Forgetting, NigPrior, RecursiveBlr};
//! use infeat::controller::{CandidateModel, Controller, ControllerConfig, StepMode};
//! use infeat::input_feature::{FeatureModel, IdentityFeature};
//! use infeat::model_selection::SelectorConfig;
//! use infeat::path::Path;
//! use infeat::smpc::SmpcConfig;
//! use infeat::{Interval, Pose, State, Twist};
//! use nalgebra::{Matrix2, Vector2};
//!
//! // The paper's "BLR" variant: the command is the input feature and an
//! // online model learns v' = w₁·v_cmd + w₂·v (and likewise for ω).
//! let prior = NigPrior { mean: Vector2::new(2.0, -2.0), covariance: Matrix2::identity(), a: 2.0, b: 0.01 };
//! let online = RecursiveBlr::new(prior, Forgetting::default())?;
//! let identity = FeatureModel::Identity(IdentityFeature);
//! let candidate = CandidateModel { features: [identity.clone(), identity], online: [online.clone(), online], adapt: true };
//! let config = ControllerConfig {
//!     smpc: SmpcConfig::default(),
//!     command_limits: [Interval { lo: -0.5, hi: 1.5 }, Interval { lo: -1.0, hi: 1.0 }],
//!     selection: SelectorConfig::default(),
//!     measurement_std: [0.02, 0.02, 0.01, 0.02, 0.02],
//!     stop_rate: [1.0, 2.0],
//!     command_step: [0.2, 0.4],
//!     stale_after: 3,
//!     innovation_clip: 3.0,
//!     estimate_gain: 0.0,
//!     outlier_gate: 0.0,
//!     command_latency: 0,
//!     anchor_strength: 0.0,
//!     switch_handover: Default::default(),
//!     feature_bounds: Default::default(),
//! };
//! let path = Path::<f64, 16>::new(&[[0.0, 0.0], [10.0, 0.0], [10.0, 10.0]])?;
//! // About 195 kB in f64: keep it on the heap of a host (a static on an MCU).
//! let mut controller = Box::new(Controller::<f64, 1, 20, 30, 60, 90, 16>::new(config, [candidate], path)?);
//!
//! assert!(core::mem::size_of_val(&*controller) < 200_000);
//!
//! let measured = State { pose: Pose { x: 0.0, y: 0.3, theta: 0.0 }, twist: Twist::default() };
//! let step = controller.step(&measured);
//! assert_eq!(step.mode, StepMode::Optimal);
//! assert!(step.command.v > 0.0 && step.command.v <= 1.5);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
//!
//! One module per block of the paper's Fig. 2, in the order data flows
//! through a sample:
//!
//! | module | block |
//! | --- | --- |
//! | [`state`] | the state `s = [x, y, θ]`, `ξ = [v, ω]` and shared value types |
//! | [`mlp`] | the fixed-size networks behind the input-feature models |
//! | [`input_feature`] | forward and inverse input-feature models, identity and learned (eq. 9, 20–23) |
//! | [`blr`] | the online model: recursive Bayesian linear regression (eq. 10) |
//! | [`model_selection`] | online model selection among candidate pairs (eq. 17) |
//! | [`dynamics`] | unicycle kinematics and the linear-in-feature channel models (eq. 18–19) |
//! | [`path`] | the reference path, contouring and lag errors (paper ref. \[36\]) |
//! | [`chance`] | chance-constraint tightening by the predictive quantile (eq. 15–16) |
//! | [`qp`] | the dense QP solver the SMPC is built on |
//! | [`smpc`] | stochastic MPC over input features (eq. 11–16, 24–25) |
//! | [`controller`] | one sample of Fig. 2: update, select, optimise, invert, limit |
//!
//! Around them, what puts the controller on a robot:
//!
//! | module | role |
//! | --- | --- |
//! | [`model_file`] | the trained models and initial online models in one checked file |
//! | [`protocol`] | the serial protocol (`docs/PROTOCOL.md`), the CAN frames (`docs/infeat.dbc`), SLCAN, uploads |
//! | [`node`] | the device-side application: messages in, a step per estimate, commands out, watchdog, heartbeat |
//! | [`preset`] | the reference robot: the configuration and model file the firmware example ships with |
//!
//! Everything is generic over [`Scalar`] (`f32` on the MCU, `f64` on the
//! host); transcendental math is routed through [`scalar`] so both targets
//! compute with the same `libm`. Nothing allocates and nothing panics on any
//! input: fallible steps return a `Result` or a status.
#![cfg_attr(not(test), no_std)]
#![forbid(unsafe_code)]
#![deny(missing_docs)]

pub mod blr;
mod candidate;
pub mod chance;
mod checksum;
pub mod controller;
pub mod dynamics;
pub mod input_feature;
pub mod mlp;
pub mod model_file;
pub mod model_selection;
pub mod node;
pub mod path;
pub mod preset;
pub mod protocol;
pub mod qp;
pub mod scalar;
pub mod smpc;
pub mod state;
#[cfg(test)]
mod test_rng;

pub use scalar::Scalar;
pub use state::{Channel, Interval, Pose, State, Twist};
