//! # infeat — stochastic MPC over learned input features
//!
//! An allocation-free `no_std` implementation of *Meta Learning With Paired
//! Forward and Inverse Models for Efficient Receding Horizon Control*: small
//! MLPs learned offline map a command to an *input feature* and back, a
//! recursive Bayesian linear regression adapts the dynamics online, and a
//! stochastic MPC optimises the input feature instead of the command.
//!
//! One module per block of the paper's Fig. 2:
//!
//! | module | block |
//! | --- | --- |
//! | [`mlp`] | the fixed-size networks behind the forward and inverse input-feature models |
//! | [`chance`] | chance-constraint tightening by the predictive quantile (eq. 15–16) |
//! | [`dynamics`] | the unicycle kinematics and the linear-in-feature channel models inside the SMPC (eq. 18–19) |
//! | [`input_feature`] | forward and inverse input-feature models, identity and learned |
//! | [`blr`] | the online model: recursive Bayesian linear regression |
//! | [`model_selection`] | online model selection among several model pairs (eq. 17) |
//! | [`path`] | the reference path and contouring errors (paper ref. [36]) |
//! | [`qp`] | the dense QP solver the SMPC is built on |
//! | [`state`] | the state `s = [x, y, θ]`, `ξ = [v, ω]` and shared value types |
//!
//! Everything is generic over [`Scalar`] (`f32` on the MCU, `f64` on the
//! host); transcendental math is routed through [`scalar`] so both targets
//! compute with the same `libm`.
#![cfg_attr(not(any(test, feature = "std")), no_std)]
#![forbid(unsafe_code)]
#![deny(missing_docs)]

pub mod blr;
pub mod chance;
pub mod controller;
pub mod dynamics;
pub mod input_feature;
pub mod mlp;
pub mod model_selection;
pub mod path;
pub mod qp;
pub mod scalar;
pub mod smpc;
pub mod state;

pub use scalar::Scalar;
pub use state::{Channel, Interval, Pose, State, Twist};
