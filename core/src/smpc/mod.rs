//! Stochastic MPC over input features (paper Sec. III-A4, eq. 11–16 and
//! 24–25).
//!
//! The decision variables are the mean input features of both channels over
//! the horizon, `z = [a_v,0 … a_v,H−1, a_ω,0 … a_ω,H−1]`, never the commands:
//! the learned networks do not enter the optimisation. Given the online
//! model's weights, speed and turn rate are exactly linear in `z`
//! ([`crate::dynamics`]); only the unicycle kinematics are linearised, about
//! the current guess, and the problem is re-linearised a few times per
//! sample (default 3), each pass warm-started from the last.
//!
//! Each pass condenses a dense QP in the feature *step* `δ = z − z̄` and
//! solves it with [`DenseQp`]:
//!
//! * cost (eq. 24–25): contouring and lag error, heading error, speed and
//!   turn-rate error against the path's speed reference, acceleration and
//!   jerk of `ξ` by finite differences, with a terminal weight on the last
//!   step. No term penalises the feature itself, so every candidate model
//!   sees the same cost;
//! * contouring control (the paper's ref. \[36\]): each horizon step's
//!   reference point is the projection of the *planned* position onto the
//!   path, searched forward from the previous step's, so the reference
//!   advances with the planned progress, not with the clock. The heading
//!   error and the turn-rate reference `v_ref·κ` are taken against the
//!   path's continuous reference heading at that point ([`crate::path`]),
//!   which moves with the projection: the QP models the heading error's
//!   dependence on the position, `∂ψ/∂p = κ ∂s/∂p`, in its position terms;
//! * chance constraints (eq. 15–16) on lateral error, speed and turn rate,
//!   tightened by `q·σ` with `σ` from covariance propagation through the
//!   linearised model and `q` from [`crate::chance`]; they are soft with an
//!   exact `ℓ1` penalty so the QP is always feasible;
//! * bounds on the features from the command limits at the current state
//!   (the reachable-feature interval of [`crate::input_feature`]), so the
//!   commands the inverse produces stay within limits. A learned feature's
//!   reachable interval moves with the speed, so the bounds are evaluated
//!   anew at every accepted pass's plan.
//!
//! A backtracking line search on the true nonlinear cost (with the soft
//! constraint penalty as an exact merit function) accepts a pass's step only
//! if it does not raise the cost under that pass's uncertainty; the cost is
//! then re-evaluated under the uncertainty propagated along the accepted
//! plan, so each pass compares its trials with a cost of the same kind.
//!
//! ## The lag term
//!
//! Because every planned position is projected onto the path, its lag error
//! `e_l = tᵀ(p − r(s))` is zero wherever the nearest point lies inside a
//! segment, and stays zero as the position moves: its gradient there is
//! zero. It is non-zero only where the projection is *pinned*: past the end
//! of the path (the overshoot), at an end of the search window, or at a
//! vertex outside a bend; there `s` stays put and `∂e_l/∂p = t`
//! ([`crate::path::Projection::d_lag_dp`]). The QP's Gauss–Newton model
//! uses exactly that gradient, so its position terms `w_c n nᵀ + w_l g gᵀ`
//! are those of the true cost. Past the end of the path the term is the
//! only position feedback, the one that makes the robot stop. Why progress
//! is not a decision variable (model predictive contouring control): see
//! docs/DECISIONS.md.
//!
//! ## The kept Hessian
//!
//! The speed, turn-rate, acceleration, jerk and heading terms depend on `z`
//! through matrices fixed for the whole sample (the channels are linear), so
//! their Hessian block is built once per sample; only the position rows
//! change with the linearisation point. The Hessian itself is the first
//! pass's for the whole sample: the later passes re-linearise the gradient,
//! the lateral rows, the tightening and the feature bounds, and keep the
//! QP's Cholesky factor ([`DenseQp::solve_same_hessian`]). A fixed positive
//! definite Hessian still gives each pass a descent direction for the line
//! search, and a fixed point of the passes is a KKT point of the same
//! problem, since only the step's curvature is older. Where the first
//! pass's guess was poor its curvature can be far from a later pass's, so a
//! later pass gets [`KEPT_HESSIAN_ITERATIONS`] on the kept Hessian, and no
//! more work than the first pass's setup (past which a fresh solve costs
//! no more), then re-linearises the Hessian too and solves afresh
//! ([`SmpcInfo::hessian_refreshes`]), warm started from the bounds and
//! the speed and turn-rate rows the capped solve was itself warm started
//! with and kept; the passes after a refreshed one take a fresh Hessian at
//! once. A sample's first QP starts from the last sample's working set
//! shifted by one stage, less the lateral rows, which the new guess
//! re-linearises (docs/DECISIONS.md has the measurements).
//!
//!
//! ## The work budget
//!
//! A sample's QPs may be given a budget of work
//! ([`SmpcConfig::work_budget`], in units of about one instruction of the
//! firmware's Cortex-M4F, counted from the kernels' sizes): a chip's
//! deadline that is the same count on every machine. Each QP gets what is
//! left; another starts only where that pays twice the costliest setup
//! (factorisation and warm-start rebuild) seen in the sample. Where the
//! budget runs out, the QP's dual iterate is clamped into the feature
//! bounds, the line search judges it like any step, and the sample ends
//! ([`SmpcInfo::budget_spent`]). The plan stays within the bounds and no
//! worse than the guess; it has had fewer passes.
//!
//! [`DenseQp`]: crate::qp::DenseQp
//! [`DenseQp::solve_same_hessian`]: crate::qp::DenseQp::solve_same_hessian

// The files, lowest first: each uses only those above it.
// The settings.
mod config;
// The horizon's causal maps and their recursions.
mod causal;
// The input of a sample and the plan.
mod interface;
// The `Smpc` struct and its rollout buffer.
mod workspace;
// Covariance propagation and the constraints' tightening.
mod uncertainty;
// The rollout and the true cost (eq. 24–25).
mod cost;
// The feature bounds of each stage.
mod bounds;
// The plan between samples: warm start, ageing, model-switch handover.
mod plan;
// The condensed QP.
mod condensing;
// The solve loop, construction and configuration.
mod solve;

pub use config::{CostWeights, SmpcConfig, SmpcError, StateLimits};
pub use cost::TrueCost;
pub use interface::{Plan, SmpcInput, StageBounds};
pub use solve::{SmpcInfo, KEPT_HESSIAN_ITERATIONS};
pub use workspace::{Smpc, Smpc30};
