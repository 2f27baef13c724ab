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
//!   path's continuous reference heading at that point
//!   ([`crate::path`]); the lag error is zero there except where the
//!   projection is pinned (see *The lag term* below);
//! * chance constraints (eq. 15–16) on lateral error, speed and turn rate,
//!   tightened by `q·σ` with `σ` from covariance propagation through the
//!   linearised model and `q` from [`crate::chance`]; they are soft with an
//!   exact `ℓ1` penalty so the QP is always feasible;
//! * bounds on the features from the command limits at the current state
//!   (the reachable-feature interval of [`crate::input_feature`]), so the
//!   commands the inverse produces stay within limits.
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
//! are those of the true cost. Before, the QP carried `w_l t tᵀ` at every
//! step: a stiffness against along-path changes of the plan that the true
//! cost (and so the line search) never saw.
//!
//! Model predictive contouring control (progress as a decision variable
//! with a reward for progress) was not adopted; the options measured, on
//! `infeat-sim demo` (five seeds, mean cumulative cost and time; lateral
//! RMS and maximum within a millimetre of each other, but for the DNN run
//! without a lag term, whose RMS is diluted by four minutes past the end):
//!
//! | variant | `w_l t tᵀ` everywhere (before) | no lag term | lag only where pinned |
//! |---|---|---|---|
//! | BLR | 42.8, 70.1 s | 45.9, 70.0 s | 46.0, 70.1 s |
//! | DNN | 76.4, 58.7 s | 221, **0/5 completed** | 76.5, 58.7 s |
//! | BLR-DNN | 26.4, 70.2 s | 29.0, 80.4 s | 26.1, 70.2 s |
//! | MM | 27.9, 70.5 s | 30.3, 72.7 s | 29.1, 70.5 s |
//!
//! Removing the lag term removes the only position feedback at the end of
//! the path: the DNN variant, whose frozen model mispredicts its speed,
//! then drove on past the end at about 0.2 m/s believing it was stopping,
//! and never finished; BLR-DNN took 10 s longer to settle. Keeping the
//! term where it exists keeps the stop and drops the hidden stiffness.
//! That stiffness had damped BLR's along-path corrections: BLR's cumulative
//! cost rises by about 7 % without it (MM's by 4 %, BLR-DNN's falls by 1 %),
//! the price of a QP that models the cost it is judged by.
//!
//! The continuous reference heading ([`crate::path`]; before, each
//! segment's own direction, jumping 11.25° at the vertices of the course's
//! bends) moves with the projection, so the heading error depends on the
//! planned position through the progress, `∂ψ/∂p = κ ∂s/∂p`; the QP
//! models that too, in its position terms. Measured on top of
//! the pinned lag term, five seeds: cumulative cost BLR 46.0 → 45.3, DNN
//! 76.5 → 75.7, BLR-DNN 26.1 → 25.5, MM 29.1 → 28.5 (the report's cost is
//! taken against the same reference, so part of that is the metric),
//! times unchanged, lateral RMS up by under a millimetre (BLR 22 → 23 mm,
//! BLR-DNN 14 → 15 mm; maxima within 2 mm).
//!
//! Condensing exploits the structure: the speed, turn-rate, acceleration,
//! jerk and heading terms depend on `z` through matrices fixed for the whole
//! sample (the channels are linear), so their Hessian block is built once
//! per sample; only the position rows change with the linearisation point.
//!
//! The Hessian itself is the first pass's for the whole sample: the later
//! passes re-linearise the gradient, the lateral rows, the tightening and
//! the feature bounds, and keep the QP's Cholesky factor
//! ([`DenseQp::solve_same_hessian`]). A fixed positive definite Hessian
//! still gives each pass a descent direction for the line search, and a
//! fixed point of the passes is a KKT point of the same problem, since
//! only the step's curvature is older. It saves two of the three `60 × 60`
//! factorisations and the position Hessian's rebuild: 15 % of the
//! controller's instructions per step when it was made (`step_profile`,
//! 3.38 M → 2.88 M). Where the first pass's guess was poor its curvature
//! can be far from a later pass's, and that pass's QP then wandered for up
//! to 180 iterations (the slowest step doubled, 0.8 → 1.7 ms): a later pass
//! gets [`KEPT_HESSIAN_ITERATIONS`] on the kept Hessian, then re-linearises
//! the Hessian too and solves afresh ([`SmpcInfo::hessian_refreshes`]; 11
//! of the 594 later passes of `step_profile`'s 300 steps). Measured on 20
//! plant seeds of the test course against a fresh Hessian in every pass,
//! the closed loop is no worse: BLR-DNN's median cumulative cost 116.8 →
//! 116.5 and lateral RMS 11.2 → 10.8 mm; MM's 120.6 → 120.4 and 11.8 →
//! 11.5 mm.
//!
//! The feature bounds, by contrast, are evaluated anew after every accepted
//! pass, at the accepted plan: a plan whose bounds were taken at the
//! sample's first guess asked a learned feature for up to 1.4 beyond reach
//! at its later stages (`stage_bounds_follow_the_learned_features_reachable_set`),
//! at half the bounds' cost.

use nalgebra::{SMatrix, SVector};

use crate::blr::RecursiveBlr;
use crate::chance::tightening;
use crate::dynamics::{ChannelLinear, JointCovariance, StateCovariance, Unicycle};
use crate::path::{Path, SpeedProfile};
use crate::qp::{DenseQp, QpSettings, QpStatus};
use crate::scalar::{cos, sin, sqrt, wrap_angle, zeros};
use crate::{Channel, Interval, Scalar, State, Twist};

/// Weights of the SMPC cost (eq. 24–25). All must be finite and `≥ 0`.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(deny_unknown_fields))]
pub struct CostWeights<T> {
    /// Contouring (lateral) error, 1/m².
    pub contouring: T,
    /// Lag (along-path) error, 1/m²: non-zero only where the projection of
    /// a planned position is pinned, above all past the end of the path
    /// (see the [module docs](self)).
    pub lag: T,
    /// Heading error against the path tangent, 1/rad².
    pub heading: T,
    /// Speed error against the path's speed reference.
    pub speed: T,
    /// Turn-rate error against `v_ref·κ`.
    pub turn_rate: T,
    /// Acceleration `ξ'` of `[v, ω]` (`R_ξ'`, diagonal).
    pub accel: [T; 2],
    /// Jerk `ξ''` of `[v, ω]` (`R_ξ''`, diagonal).
    pub jerk: [T; 2],
    /// Multiplier of the state terms at the last horizon step (`ℓ_f`).
    pub terminal: T,
}

impl<T: Scalar> CostWeights<T> {
    /// The weights in the order of the configuration message
    /// (`docs/PROTOCOL.md`): contouring, lag, heading, speed, turn rate,
    /// acceleration `[v, ω]`, jerk `[v, ω]`, terminal.
    pub fn to_array(&self) -> [T; 10] {
        [
            self.contouring,
            self.lag,
            self.heading,
            self.speed,
            self.turn_rate,
            self.accel[0],
            self.accel[1],
            self.jerk[0],
            self.jerk[1],
            self.terminal,
        ]
    }

    /// The weights from [`CostWeights::to_array`]'s order.
    pub fn from_array(w: [T; 10]) -> Self {
        let [contouring, lag, heading, speed, turn_rate, a_v, a_w, j_v, j_w, terminal] = w;
        CostWeights {
            contouring,
            lag,
            heading,
            speed,
            turn_rate,
            accel: [a_v, a_w],
            jerk: [j_v, j_w],
            terminal,
        }
    }

    /// The same weights in another scalar type (rounded to it).
    pub fn cast<U: Scalar>(&self) -> CostWeights<U> {
        let c = |x: T| U::of(x.to_f64());
        CostWeights {
            contouring: c(self.contouring),
            lag: c(self.lag),
            heading: c(self.heading),
            speed: c(self.speed),
            turn_rate: c(self.turn_rate),
            accel: self.accel.map(c),
            jerk: self.jerk.map(c),
            terminal: c(self.terminal),
        }
    }
}

/// State constraints held with probability `≥ 1 − ε` (eq. 15–16).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StateLimits<T> {
    /// Largest admissible lateral (contouring) error, m.
    pub lateral: T,
    /// Admissible speed, m/s.
    pub speed: Interval<T>,
    /// Admissible turn rate, rad/s.
    pub turn_rate: Interval<T>,
    /// Violation probability per constraint and step.
    pub epsilon: T,
    /// Exact-penalty price per unit of violation of a tightened constraint.
    pub soft_penalty: T,
}

/// Configuration of the SMPC.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SmpcConfig<T> {
    /// Sample time, s.
    pub dt: T,
    /// Linearisation passes per sample (paper: 3).
    pub relinearisations: u8,
    /// Cost weights.
    pub weights: CostWeights<T>,
    /// Chance constraints.
    pub limits: StateLimits<T>,
    /// Speed reference along the path.
    pub speed_profile: SpeedProfile<T>,
    /// How far ahead of the previous step's progress the projection of a
    /// planned position is searched, m.
    pub progress_window: T,
    /// Settings of the QP solver.
    pub qp: QpSettings<T>,
}

impl<T: Scalar> SmpcConfig<T> {
    /// All zero (invalid: `dt = 0`; the blank state of an unconfigured
    /// controller).
    pub(crate) const fn zeroed() -> Self {
        SmpcConfig {
            dt: T::ZERO,
            relinearisations: 0,
            weights: CostWeights {
                contouring: T::ZERO,
                lag: T::ZERO,
                heading: T::ZERO,
                speed: T::ZERO,
                turn_rate: T::ZERO,
                accel: [T::ZERO; 2],
                jerk: [T::ZERO; 2],
                terminal: T::ZERO,
            },
            limits: StateLimits {
                lateral: T::ZERO,
                speed: Interval::ZERO,
                turn_rate: Interval::ZERO,
                epsilon: T::ZERO,
                soft_penalty: T::ZERO,
            },
            speed_profile: SpeedProfile::zeroed(),
            progress_window: T::ZERO,
            qp: QpSettings::zeroed(),
        }
    }
}

impl<T: Scalar> Default for SmpcConfig<T> {
    /// The paper's sizes (10 Hz, 3 re-linearisations) with cost weights
    /// from a tune (`infeat-sim tune --scenario scenarios/tuning.toml`:
    /// BLR-DNN on the simulator's realistic skid-steer plant, a 71 m
    /// stadium that is not the demo's test course, three seeds; CMA-ES from
    /// the first guesses contouring 20, heading 2, speed 2, turn rate 0.2,
    /// acceleration 0.5, jerk 0.02, terminal 5, which lowered its objective
    /// by 19 %, lateral RMS 2.50 → 1.37 cm; the contouring factor sat at
    /// that search's bound of `e³`), rounded to two figures. A re-run with
    /// the search as it is now (recombination weights `ln((λ+1)/2) − ln i`,
    /// a box of `e^±4`, samples outside it repaired) found 0.04492 at best
    /// against these weights' 0.04474, a flat optimum, so they were kept.
    fn default() -> Self {
        let f = T::of;
        Self {
            dt: f(0.1),
            relinearisations: 3,
            weights: CostWeights {
                contouring: f(400.0),
                lag: f(2.0),
                heading: f(0.66),
                speed: f(12.0),
                turn_rate: f(1.2),
                accel: [f(0.12), f(0.12)],
                jerk: [f(0.0036), f(0.0036)],
                terminal: f(2.5),
            },
            limits: StateLimits {
                lateral: f(0.75),
                speed: Interval {
                    lo: f(-0.2),
                    hi: f(1.6),
                },
                turn_rate: Interval {
                    lo: f(-1.0),
                    hi: f(1.0),
                },
                epsilon: f(0.05),
                soft_penalty: f(200.0),
            },
            speed_profile: SpeedProfile::default(),
            progress_window: f(1.0),
            qp: QpSettings::default(),
        }
    }
}

impl<T: Scalar> SmpcConfig<T> {
    /// Checks every field; `Err` names the first bad one.
    pub fn validate(&self) -> Result<(), SmpcError> {
        let nonneg = |x: T| x.finite() && x >= T::ZERO;
        let ok_w = self.weights.to_array().iter().all(|&x| nonneg(x));
        if !ok_w {
            return Err(SmpcError::InvalidConfig("weights must be finite and >= 0"));
        }
        if !(self.dt.finite() && self.dt > T::ZERO) {
            return Err(SmpcError::InvalidConfig("dt must be finite and > 0"));
        }
        if self.relinearisations == 0 {
            return Err(SmpcError::InvalidConfig("relinearisations must be >= 1"));
        }
        let l = &self.limits;
        if !(l.lateral.finite() && l.lateral > T::ZERO) {
            return Err(SmpcError::InvalidConfig(
                "lateral limit must be finite and > 0",
            ));
        }
        if Interval::new(l.speed.lo, l.speed.hi).is_none()
            || Interval::new(l.turn_rate.lo, l.turn_rate.hi).is_none()
        {
            return Err(SmpcError::InvalidConfig(
                "speed and turn-rate limits must be finite intervals",
            ));
        }
        if !(l.epsilon.finite() && l.epsilon > T::ZERO && l.epsilon < T::of(0.5)) {
            return Err(SmpcError::InvalidConfig("epsilon must be in (0, 0.5)"));
        }
        if !(l.soft_penalty.finite() && l.soft_penalty > T::ZERO) {
            return Err(SmpcError::InvalidConfig(
                "soft penalty must be finite and > 0",
            ));
        }
        if !(self.progress_window.finite() && self.progress_window > T::ZERO) {
            return Err(SmpcError::InvalidConfig(
                "progress window must be finite and > 0",
            ));
        }
        Ok(())
    }
}

/// Why the SMPC could not produce a plan.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SmpcError {
    /// A configuration field is out of range.
    InvalidConfig(&'static str),
    /// The measured state, its covariance or a bound is not finite.
    InvalidInput,
    /// The first QP failed; the previous plan is kept.
    Solver(QpStatus),
}

impl core::fmt::Display for SmpcError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            SmpcError::InvalidConfig(why) => write!(f, "invalid SMPC configuration: {why}"),
            SmpcError::InvalidInput => f.write_str("non-finite SMPC input"),
            SmpcError::Solver(s) => write!(f, "QP solver failed: {s:?}"),
        }
    }
}

impl core::error::Error for SmpcError {}

/// What the SMPC is given at one sample.
#[derive(Clone, Copy)]
pub struct SmpcInput<'a, T: Scalar> {
    /// Measured (estimated) state.
    pub state: State<T>,
    /// Its covariance, order `[x, y, θ, v, ω]`.
    pub covariance: StateCovariance<T>,
    /// `ξ'` over the last sample, `[v', ω']`, for the first jerk term.
    pub previous_rate: [T; 2],
    /// The active model's online models, speed then turn rate.
    pub channels: [&'a RecursiveBlr<T, 2>; 2],
    /// Features reachable within the command limits at the current state:
    /// the bounds of every stage unless `stage_bounds` is given.
    pub feature_bounds: [Interval<T>; 2],
    /// The bounds of each stage at the velocity it starts from. A learned
    /// feature's reachable interval moves with the speed, so the SMPC asks
    /// for every stage's bounds at each pass's linearisation point (stage
    /// `i > 0` starts from the guess's state after step `i − 1`); `None`
    /// applies `feature_bounds` to all stages.
    pub stage_bounds: Option<&'a dyn StageBounds<T>>,
    /// Path progress (arc length) at the last sample, m.
    pub progress: T,
}

// By hand: `StageBounds` has no `Debug` supertrait (see there).
impl<T: Scalar> core::fmt::Debug for SmpcInput<'_, T> {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("SmpcInput")
            .field("state", &self.state)
            .field("covariance", &self.covariance)
            .field("previous_rate", &self.previous_rate)
            .field("channels", &self.channels)
            .field("feature_bounds", &self.feature_bounds)
            .field(
                "stage_bounds",
                &self.stage_bounds.map(|_| "dyn StageBounds"),
            )
            .field("progress", &self.progress)
            .finish()
    }
}

/// Bounds on the input features of one stage, given the velocity the stage
/// starts from: what a caller with command limits and feature models
/// supplies (see [`SmpcInput::stage_bounds`]). An interval that is not
/// finite or is empty is replaced by [`SmpcInput::feature_bounds`].
///
/// No `Debug` supertrait: it would put a `Debug::fmt` in every
/// `dyn StageBounds` vtable, and with it float formatting and its panics
/// into the firmware's control step (the `panic-never` check).
pub trait StageBounds<T: Scalar> {
    /// `[speed, turn rate]` feature bounds of stage `stage` starting at `xi`.
    fn bounds(&self, stage: usize, xi: &Twist<T>) -> [Interval<T>; 2];
}

/// The optimal plan and the predictions along it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Plan<T, const H: usize> {
    /// Planned input features, `[speed channel, turn-rate channel]`.
    pub features: [[T; H]; 2],
    /// Predicted mean state after each step.
    pub states: [State<T>; H],
    /// Predicted variance of `[v, ω]` after each step (for M-RMSZ).
    pub variance: [[T; H]; 2],
    /// Predicted standard deviation of the lateral error after each step.
    pub lateral_std: [T; H],
    /// Path progress of each planned position.
    pub progress: [T; H],
}

impl<T: Scalar, const H: usize> Plan<T, H> {
    const fn zeroed() -> Self {
        Self {
            features: [[T::ZERO; H]; 2],
            states: [State::ZERO; H],
            variance: [[T::ZERO; H]; 2],
            lateral_std: [T::ZERO; H],
            progress: [T::ZERO; H],
        }
    }
}

impl<T: Scalar, const H: usize> Default for Plan<T, H> {
    fn default() -> Self {
        Self::zeroed()
    }
}

/// How one sample's optimisation went.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SmpcInfo<T> {
    /// Status of the last QP solved.
    pub qp_status: QpStatus,
    /// QP iterations over all passes.
    pub qp_iterations: u32,
    /// Passes whose QP was solved.
    pub passes: u8,
    /// Passes whose step the line search accepted.
    pub accepted: u8,
    /// Bit `k` set: pass `k`'s QP found its warm-started working set (the
    /// last sample's, shifted, for pass 0; the pass before's after it)
    /// already optimal, one active-set iteration per proximal round.
    /// Passes from the ninth (index 8) on are not recorded.
    pub warm_start_held: u8,
    /// Later passes whose QP did not settle within
    /// [`KEPT_HESSIAN_ITERATIONS`] on the sample's kept Hessian and was
    /// solved again on a fresh one.
    pub hessian_refreshes: u8,
    /// True cost (merit) of the warm start.
    pub merit_initial: T,
    /// True cost (merit) of the returned plan, under the uncertainty
    /// propagated along it. Each accepted step lowered the cost under the
    /// uncertainty of its pass; since the tightening then moves with the
    /// plan, this may differ from `merit_initial` either way.
    pub merit_final: T,
    /// Largest predicted violation of a tightened constraint along the plan.
    pub max_violation: T,
}

/// The nonlinear cost of a feature plan, as the line search sees it
/// ([`Smpc::true_cost`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrueCost<T> {
    /// The smooth part, eq. 24–25: `½ Σ` of the weighted squared tracking,
    /// heading, acceleration and jerk residuals of the mean rollout. The
    /// first pass's QP is its Gauss–Newton model; the later passes keep
    /// that curvature with their own gradient (see the module docs).
    pub cost: T,
    /// The exact `ℓ1` penalty of the tightened constraints,
    /// `soft_penalty · Σ violation` (non-smooth where a constraint is at
    /// its bound).
    pub penalty: T,
}

impl<T: Scalar> TrueCost<T> {
    /// The merit the line search compares, `cost + penalty`.
    pub fn merit(&self) -> T {
        self.cost + self.penalty
    }
}

/// Predicted trajectory with its projection on the path.
#[derive(Debug, Clone, Copy)]
struct Rollout<T, const H: usize> {
    states: [State<T>; H],
    progress: [T; H],
    contouring: [T; H],
    /// `∂e_c/∂p`: the normal of the segment the contouring error is
    /// measured against (not that of `path_heading`, the smoothed reference).
    normal: [[T; 2]; H],
    lag: [T; H],
    /// `∂e_l/∂p`: zero unless the projection is pinned.
    lag_gradient: [[T; 2]; H],
    path_heading: [T; H],
    /// `∂ψ/∂p = κ ∂s/∂p` of the reference heading at the projection.
    heading_gradient: [[T; 2]; H],
    speed_ref: [T; H],
    turn_ref: [T; H],
}

impl<T: Scalar, const H: usize> Default for Rollout<T, H> {
    fn default() -> Self {
        Self::zeroed()
    }
}

impl<T: Scalar, const H: usize> Rollout<T, H> {
    const fn zeroed() -> Self {
        Self {
            states: [State::ZERO; H],
            progress: [T::ZERO; H],
            contouring: [T::ZERO; H],
            normal: [[T::ZERO; 2]; H],
            lag: [T::ZERO; H],
            lag_gradient: [[T::ZERO; 2]; H],
            path_heading: [T::ZERO; H],
            heading_gradient: [[T::ZERO; 2]; H],
            speed_ref: [T::ZERO; H],
            turn_ref: [T::ZERO; H],
        }
    }
}

/// The SMPC and its workspace for horizon `H` (`Z = 2H` decision variables,
/// `C = 3H` constraint rows; checked at compile time).
///
/// About 160 kB in `f64` and half that in `f32` for `H = 30`; keep it in a
/// `static` or on the heap of the host, never on a small stack.
#[derive(Debug, Clone)]
pub struct Smpc<T: Scalar, const H: usize, const Z: usize, const C: usize> {
    config: SmpcConfig<T>,
    qp: DenseQp<T, Z, C>,
    /// `∂v_i/∂a_v` (row `i − 1` ↔ state `i`), fixed per sample.
    gv: Causal<T, H>,
    /// `∂ω_i/∂a_ω`.
    gw: Causal<T, H>,
    /// `∂θ_i/∂a_ω`.
    gth: Causal<T, H>,
    /// Scratch for one `H × H` block of a Hessian being built.
    scratch: SMatrix<T, H, H>,
    z: SVector<T, Z>,
    trial: SVector<T, Z>,
    guess: Rollout<T, H>,
    sigma: [[T; H]; 3],
    /// Tightening quantile `q` of this sample.
    quantile: T,
    /// Discrete channel gains `ξ⁺ = α ξ + β a` of this sample.
    alpha: [T; 2],
    beta: [T; 2],
    variance: [[T; H]; 2],
    /// Feature bounds of each stage at the current linearisation point.
    bounds: [[Interval<T>; 2]; H],
    /// Joint covariance of state and weights along the guess.
    joint: JointCovariance<T>,
    plan: Plan<T, H>,
    has_plan: bool,
    /// Samples since the plan was made (0: made at the last solve).
    plan_age: u8,
}

/// Active-set iterations a later pass's QP gets with the first pass's
/// Hessian before the pass re-linearises the Hessian as well. Most such
/// solves need one to three; where the first pass's guess was poor they
/// took up to 180 (a step of up to 1.7 ms against 0.8 ms with a fresh
/// Hessian in every pass), which the cap turns into one fresh solve.
pub const KEPT_HESSIAN_ITERATIONS: u16 = 20;

/// The paper's horizon: 30 steps of both channels.
pub type Smpc30<T> = Smpc<T, 30, 60, 90>;

impl<T: Scalar, const H: usize, const Z: usize, const C: usize> Smpc<T, H, Z, C> {
    const SIZES_MATCH: () = assert!(
        H >= 2 && Z == 2 * H && C == 3 * H,
        "Smpc needs Z = 2H and C = 3H"
    );

    /// A controller with the given configuration (validated) and no plan.
    pub fn new(config: SmpcConfig<T>) -> Result<Self, SmpcError> {
        let mut smpc = Self::zeroed();
        smpc.set_config(config)?;
        Ok(smpc)
    }

    /// Zero configuration and workspace, usable in a `const` context: the
    /// blank state of an unconfigured controller, given its configuration
    /// in place by [`Smpc::set_config`].
    pub(crate) const fn zeroed() -> Self {
        #[allow(clippy::let_unit_value)]
        let () = Self::SIZES_MATCH;
        Self {
            config: SmpcConfig::zeroed(),
            qp: DenseQp::zeroed(),
            gv: Causal::zeroed(),
            gw: Causal::zeroed(),
            gth: Causal::zeroed(),
            scratch: zeros(),
            z: zeros(),
            trial: zeros(),
            guess: Rollout::zeroed(),
            sigma: [[T::ZERO; H]; 3],
            quantile: T::ZERO,
            alpha: [T::ZERO; 2],
            beta: [T::ZERO; 2],
            variance: [[T::ZERO; H]; 2],
            bounds: [[Interval::ZERO; 2]; H],
            joint: JointCovariance::zeroed(),
            plan: Plan::zeroed(),
            has_plan: false,
            plan_age: 0,
        }
    }

    /// The configuration.
    pub fn config(&self) -> &SmpcConfig<T> {
        &self.config
    }

    /// Replaces the configuration (validated; on error nothing changes)
    /// and forgets the plan, which the old weights and limits made.
    pub fn set_config(&mut self, config: SmpcConfig<T>) -> Result<(), SmpcError> {
        config.validate()?;
        self.config = config;
        self.reset();
        // No uncertainty from the old configuration's last solve (what
        // `Smpc::true_cost` tightens with before the next one).
        self.sigma = [[T::ZERO; H]; 3];
        self.variance = [[T::ZERO; H]; 2];
        self.quantile = T::ZERO;
        Ok(())
    }

    /// The last plan, if one was produced since construction or
    /// [`Smpc::reset`] and it still reaches the present (its age is below
    /// `H`).
    pub fn plan(&self) -> Option<&Plan<T, H>> {
        (self.has_plan && usize::from(self.plan_age) < H).then_some(&self.plan)
    }

    /// Samples since [`Smpc::plan`] was made: 0 right after a successful
    /// solve, one more for every failed solve and every
    /// [`Smpc::skip_sample`]. Step `i` of the plan belongs to the sample
    /// `i` samples after it was made.
    pub fn plan_age(&self) -> u8 {
        self.plan_age
    }

    /// Ages the plan by one sample without solving (the caller had no
    /// usable measurement), so that the next solve's warm start and the
    /// caller's fallback take the right step of it.
    pub fn skip_sample(&mut self) {
        self.plan_age = self.plan_age.saturating_add(1);
    }

    /// Forgets the plan and the QP's warm start (e.g. after a model switch,
    /// when the old plan's features mean something else).
    pub fn reset(&mut self) {
        self.has_plan = false;
        self.plan_age = 0;
        self.qp.clear_warm_start();
    }

    /// Re-expresses the plan in another model's features, keeping its
    /// predicted motion: each stage's feature `a` becomes
    /// `to[c].feature_for_rate(ξ, from[c].rate(ξ, a))` at the velocity `ξ`
    /// the stage starts from, so the next solve's guess accelerates and
    /// jerks as the old plan did (see
    /// [`crate::controller::SwitchHandover::Carry`]). The QP's working set
    /// is cleared (the bounds belong to the other model). Returns `false`,
    /// and forgets the plan as [`Smpc::reset`] does, when there is no plan
    /// or a carried feature is not finite.
    ///
    /// Stage 0 starts from the plan's own start, which the plan does not
    /// keep; it is re-expressed at stage 1's start. The next guess never
    /// uses it: it starts at least one stage later.
    pub fn carry_plan(&mut self, from: [ChannelLinear<T>; 2], to: [ChannelLinear<T>; 2]) -> bool {
        if !self.has_plan {
            return false;
        }
        let mut carried = self.plan.features;
        for (c, channel) in Channel::ALL.into_iter().enumerate() {
            for (i, a) in carried[c].iter_mut().enumerate() {
                let xi = self.plan.states[i.saturating_sub(1)].twist.get(channel);
                match to[c].feature_for_rate(xi, from[c].rate(xi, *a)) {
                    Some(f) if f.finite() => *a = f,
                    _ => {
                        self.reset();
                        return false;
                    }
                }
            }
        }
        self.plan.features = carried;
        self.qp.clear_warm_start();
        true
    }

    /// The true (nonlinear) cost of the feature plan `z` (layout as the
    /// decision vector: the `H` speed-channel features, then the `H`
    /// turn-rate ones) from `input`: the mean rollout through the
    /// unicycle and the channel models, projected on `path`, and priced as
    /// the line search of [`Smpc::solve`] prices its candidates.
    ///
    /// The constraint tightening is that of the current plan's uncertainty
    /// (the last solve's; none before the first), as in the line search,
    /// which holds it fixed within a sample.
    pub fn true_cost<const P: usize>(
        &self,
        path: &Path<T, P>,
        input: &SmpcInput<'_, T>,
        z: &SVector<T, Z>,
    ) -> TrueCost<T> {
        let model = Unicycle {
            dt: self.config.dt,
            channels: [
                ChannelLinear::from_weights(input.channels[0].weights()),
                ChannelLinear::from_weights(input.channels[1].weights()),
            ],
        };
        let mut r = Rollout::default();
        self.rollout(&model, path, input, z, &mut r);
        let penalty = self.config.limits.soft_penalty * self.total_violation(&r);
        TrueCost {
            cost: self.merit(&r, input) - penalty,
            penalty,
        }
    }

    /// Solves one sample: re-linearises `relinearisations` times about the
    /// shifted previous plan (or a plan holding the current velocities) and
    /// returns how it went; the plan is then in [`Smpc::plan`].
    ///
    /// A pass counts only if its QP is solved: `Optimal`, or stopped at the
    /// iteration cap with an iterate that meets every hard constraint (the
    /// feature bounds) within the QP's primal tolerance. If the first pass
    /// fails, the sample fails ([`SmpcError::Solver`]) and the previous
    /// plan is kept, one sample older; a later pass's failure keeps the
    /// plan of the passes before it.
    pub fn solve<const P: usize>(
        &mut self,
        path: &Path<T, P>,
        input: &SmpcInput<'_, T>,
    ) -> Result<SmpcInfo<T>, SmpcError> {
        self.solve_observed(path, input, |_| {})
    }

    /// [`Smpc::solve`], showing each QP to `on_qp` just before it is solved
    /// (data and warm start loaded): one per pass, and a second for a pass
    /// whose QP on the kept Hessian was capped and is solved again on a
    /// fresh one (see the module docs). How the benchmark records the
    /// SMPC's own QPs. Costs nothing when the closure does nothing.
    pub fn solve_observed<const P: usize>(
        &mut self,
        path: &Path<T, P>,
        input: &SmpcInput<'_, T>,
        mut on_qp: impl FnMut(&DenseQp<T, Z, C>),
    ) -> Result<SmpcInfo<T>, SmpcError> {
        if !input_is_finite(input) {
            self.skip_sample();
            return Err(SmpcError::InvalidInput);
        }
        let dt = self.config.dt;
        let w = [input.channels[0].weights(), input.channels[1].weights()];
        let model = Unicycle {
            dt,
            channels: [
                ChannelLinear::from_weights(w[0]),
                ChannelLinear::from_weights(w[1]),
            ],
        };
        self.quantile = self.quantile_for(input);
        self.build_fixed(&model);
        self.initial_guess(&model, input);

        let mut info = SmpcInfo {
            qp_status: QpStatus::Optimal,
            qp_iterations: 0,
            passes: 0,
            accepted: 0,
            warm_start_held: 0,
            hessian_refreshes: 0,
            merit_initial: T::ZERO,
            merit_final: T::ZERO,
            max_violation: T::ZERO,
        };
        let mut merit = T::ZERO;
        for pass in 0..self.config.relinearisations {
            // The guess rollout is current: either fresh (pass 0) or the
            // accepted candidate of the previous pass.
            if pass == 0 {
                let z = self.z;
                let mut r = Rollout::default();
                self.rollout(&model, path, input, &z, &mut r);
                self.guess = r;
                self.update_bounds(&model, path, input);
                self.propagate_uncertainty(&model, input);
                merit = self.merit(&self.guess, input);
                info.merit_initial = merit;
            }
            // The Hessian is the first pass's, kept (with its factor) by
            // the passes after it: see the module docs.
            let first = pass == 0;
            self.build_qp(&model, input, first);
            on_qp(&self.qp);
            let qi = if first {
                self.qp.solve(&self.config.qp)
            } else {
                let settings = self.config.qp;
                let capped = QpSettings {
                    max_iterations: settings.max_iterations.min(KEPT_HESSIAN_ITERATIONS),
                    ..settings
                };
                let kept = self.qp.solve_same_hessian(&capped);
                if kept.status == QpStatus::IterationLimit
                    && settings.max_iterations > capped.max_iterations
                {
                    // The first pass's curvature is too far from this
                    // one's: re-linearise the Hessian too.
                    info.qp_iterations += u32::from(kept.iterations);
                    info.hessian_refreshes += 1;
                    self.fixed_hessian();
                    self.build_qp(&model, input, true);
                    on_qp(&self.qp);
                    self.qp.solve(&settings)
                } else {
                    kept
                }
            };
            info.qp_status = qi.status;
            info.qp_iterations += u32::from(qi.iterations);
            if qi.status == QpStatus::Optimal && qi.iterations == qi.proximal_rounds && pass < 8 {
                info.warm_start_held |= 1 << pass;
            }
            let usable = match qi.status {
                QpStatus::Optimal => self.qp.solution().iter().all(|x| x.finite()),
                // The dual iterate is primal feasible only by chance.
                QpStatus::IterationLimit => {
                    self.qp.hard_violation() <= self.config.qp.primal_tolerance
                }
                QpStatus::Infeasible | QpStatus::NumericalFailure => false,
            };
            if !usable {
                if pass == 0 {
                    // Nothing of this sample is usable: keep the old plan,
                    // aged, and let the caller fall back on it.
                    self.skip_sample();
                    return Err(SmpcError::Solver(qi.status));
                }
                break;
            }
            info.passes += 1;
            // Backtracking on the true cost: plain Gauss–Newton steps can
            // overshoot where the kinematics bend.
            let mut t = T::ONE;
            let mut accepted = false;
            for _ in 0..4 {
                let step = self.qp.solution();
                for k in 0..Z {
                    self.trial[k] = self.z[k] + t * step[k];
                }
                let trial = self.trial;
                let mut cand = Rollout::default();
                self.rollout(&model, path, input, &trial, &mut cand);
                let m = self.merit(&cand, input);
                if m <= merit {
                    self.z = trial;
                    self.guess = cand;
                    merit = m;
                    accepted = true;
                    break;
                }
                t *= T::of(0.5);
            }
            if !accepted {
                break;
            }
            info.accepted += 1;
            self.update_bounds(&model, path, input);
            self.propagate_uncertainty(&model, input);
            // The tightening moved with the plan: the next pass's trials are
            // compared with the accepted plan's cost under the same
            // uncertainty, not the one it was accepted under.
            merit = self.merit(&self.guess, input);
        }
        info.merit_final = merit;
        info.max_violation = self.max_violation(&self.guess);
        self.store_plan();
        Ok(info)
    }

    /// `∂v/∂a_v`, `∂ω/∂a_ω`, `∂θ/∂a_ω` and the Hessian of every term that
    /// does not depend on the linearisation point.
    fn build_fixed(&mut self, model: &Unicycle<T>) {
        let dt = self.config.dt;
        // A range, not an array of pairs: the optimiser then sees `c < 2`.
        for c in 0..2 {
            let g = if c == 0 { &mut self.gv } else { &mut self.gw };
            let (alpha, beta) = model.channels[c].discrete(dt);
            self.alpha[c] = alpha;
            self.beta[c] = beta;
            // Row r is state r+1: ∂ξ_{r+1}/∂a_j = α^{r−j} β for j ≤ r.
            let mut coef = beta;
            for k in 0..H {
                g.c[k] = coef;
                coef *= alpha;
            }
        }
        // θ_{i} = θ_0 + dt Σ_{l<i} ω_l with ω_0 fixed: row r (state r+1) sums
        // ω rows < r, so lag k sums the turn-rate map's lags below k.
        self.gth.c[0] = T::ZERO;
        for k in 1..H {
            self.gth.c[k] = self.gth.c[k - 1] + dt * self.gw.c[k - 1];
        }

        // Speed and turn-rate constraint rows are as fixed as the channels.
        self.qp.a.as_mut_slice().fill(T::ZERO);
        for r in 0..H {
            for j in 0..=r {
                self.qp.a[(H + r, j)] = self.gv.at(r, j);
                self.qp.a[(2 * H + r, H + j)] = self.gw.at(r, j);
            }
        }
        self.fixed_hessian();
    }

    /// The fixed terms' Hessian blocks, written over the QP's `H` (the
    /// maps of [`Self::build_fixed`] must be current): what a sample's first
    /// pass starts from, and a refreshed later pass again.
    fn fixed_hessian(&mut self) {
        let dt = self.config.dt;
        // Every fixed term is a quadratic in one channel's states ξ_1..ξ_H
        // (or the headings θ_1..θ_H): tracking is diagonal, acceleration
        // and jerk are finite differences, so `X` is pentadiagonal in state
        // space and the Hessian block is `Gᵀ X G`, applied with the filter
        // recursions in O(H²). No fixed term couples the channels: the
        // blocks go on the QP Hessian's diagonal, where the first pass adds
        // the position terms.
        self.qp.h.as_mut_slice().fill(T::ZERO);
        let wts = self.config.weights;
        let term = wts.terminal;
        let weight_at = |w: T, r: usize| if r + 1 == H { w * term } else { w };
        for c in 0..2 {
            let w_track = if c == 0 { wts.speed } else { wts.turn_rate };
            let x = &mut self.scratch;
            x.as_mut_slice().fill(T::ZERO);
            for r in 0..H {
                x[(r, r)] += weight_at(w_track, r);
            }
            // acc_r = (ξ_{r+1} − ξ_r)/dt: row r of D is e_r/dt − e_{r−1}/dt
            // (ξ_0 is measured). jerk_r = (acc_r − acc_{r−1})/dt.
            let inv = T::ONE / dt;
            for r in 0..H {
                let d_row = [(r, inv), (r.wrapping_sub(1), -inv)];
                add_sparse_outer(x, wts.accel[c], &d_row);
                let j_row = [
                    (r, inv * inv),
                    (r.wrapping_sub(1), -T::of(2.0) * inv * inv),
                    (r.wrapping_sub(2), inv * inv),
                ];
                add_sparse_outer(x, wts.jerk[c], &j_row);
            }
            // Entries on the measured ξ_0 and acc_{−1} fall outside `x`:
            // constants of the residuals, they only enter the gradient.
            let (alpha, beta) = (self.alpha[c], self.beta[c]);
            right_geometric(x, alpha, beta);
            let mut t = x.transpose();
            right_geometric(&mut t, alpha, beta);
            let mut block = self.qp.h.fixed_view_mut::<H, H>(c * H, c * H);
            block += t;
        }
        // Heading rows: θ = θ̄ + G_θ δa_ω with G_θ = dt·L·G_ω.
        let x = &mut self.scratch;
        x.as_mut_slice().fill(T::ZERO);
        for r in 0..H {
            x[(r, r)] = weight_at(wts.heading, r);
        }
        let (aw, bw) = (self.alpha[1], dt * self.beta[1]);
        right_strict_suffix(x);
        right_geometric(x, aw, bw);
        let mut t = x.transpose();
        right_strict_suffix(&mut t);
        right_geometric(&mut t, aw, bw);
        let mut block = self.qp.h.fixed_view_mut::<H, H>(H, H);
        block += t;
        // Rounding leaves the blocks a hair off symmetric; the QP wants exact.
        let h = &mut self.qp.h;
        for base in [0, H] {
            // `Z = 2H` (`SIZES_MATCH`); the `min` shows the
            // optimiser that the indices stay inside `h`.
            for r in base..(base + H).min(Z) {
                for c in base..r {
                    let m = (h[(r, c)] + h[(c, r)]) * T::of(0.5);
                    h[(r, c)] = m;
                    h[(c, r)] = m;
                }
            }
        }
    }

    /// Shifted previous plan, or features that hold the current velocities.
    /// The QP's working set moves along with the plan: constraint `k` of
    /// step `i + 1` last sample is constraint `k` of step `i` now.
    fn initial_guess(&mut self, model: &Unicycle<T>, input: &SmpcInput<'_, T>) {
        // The plan's step for now is `age + 1` samples after the one it
        // was made at; a plan that no longer reaches now is no guess.
        let shift = usize::from(self.plan_age) + 1;
        let from_plan = self.has_plan && shift < H;
        if from_plan {
            let ws = self.qp.working_set_mut();
            for block in ws
                .bounds
                .chunks_exact_mut(H)
                .chain(ws.rows.chunks_exact_mut(H))
            {
                block.copy_within(shift.., 0);
            }
        } else {
            self.qp.clear_warm_start();
        }
        for c in 0..2 {
            if from_plan {
                for i in 0..H {
                    let src = (i + shift).min(H - 1);
                    self.z[c * H + i] = warm_bound(input, c, i).clamp(self.plan.features[c][src]);
                }
            } else {
                let xi = if c == 0 {
                    input.state.twist.v
                } else {
                    input.state.twist.omega
                };
                let hold = model.channels[c].holding_feature(xi).unwrap_or(T::ZERO);
                for i in 0..H {
                    self.z[c * H + i] = warm_bound(input, c, i).clamp(hold);
                }
            }
        }
    }

    /// The feature bounds of every stage at the guess (stage 0 at the
    /// measured velocity); a guess outside them is moved into them and
    /// rolled out again, so that the line search runs between two points
    /// within the bounds (its merit does not price them).
    fn update_bounds<const P: usize>(
        &mut self,
        model: &Unicycle<T>,
        path: &Path<T, P>,
        input: &SmpcInput<'_, T>,
    ) {
        let valid = |b: &Interval<T>| b.lo.finite() && b.hi.finite() && b.lo <= b.hi;
        for i in 0..H {
            self.bounds[i] = match input.stage_bounds {
                Some(sb) => {
                    let xi = if i == 0 {
                        input.state.twist
                    } else {
                        self.guess.states[i - 1].twist
                    };
                    let mut b = sb.bounds(i, &xi);
                    for (bc, fallback) in b.iter_mut().zip(&input.feature_bounds) {
                        if !valid(bc) {
                            *bc = *fallback;
                        }
                    }
                    b
                }
                None => input.feature_bounds,
            };
        }
        let mut moved = false;
        for c in 0..2 {
            for i in 0..H {
                let k = c * H + i;
                let inside = self.bounds[i][c].clamp(self.z[k]);
                moved |= inside != self.z[k];
                self.z[k] = inside;
            }
        }
        if moved {
            let z = self.z;
            let mut r = Rollout::default();
            self.rollout(model, path, input, &z, &mut r);
            self.guess = r;
        }
    }

    /// Mean rollout of features `z` with its projection on the path.
    fn rollout<const P: usize>(
        &self,
        model: &Unicycle<T>,
        path: &Path<T, P>,
        input: &SmpcInput<'_, T>,
        z: &SVector<T, Z>,
        out: &mut Rollout<T, H>,
    ) {
        let mut s = input.state;
        let mut hint = input.progress;
        for i in 0..H {
            s = model.step(&s, [z[i], z[H + i]]);
            out.states[i] = s;
            let p = path.project([s.pose.x, s.pose.y], hint, self.config.progress_window);
            hint = p.s;
            out.progress[i] = p.s;
            out.contouring[i] = p.contouring;
            out.normal[i] = p.normal;
            out.lag[i] = p.lag;
            out.lag_gradient[i] = p.d_lag_dp;
            out.path_heading[i] = p.point.heading;
            let k = p.point.curvature;
            out.heading_gradient[i] = [k * p.d_progress_dp[0], k * p.d_progress_dp[1]];
            let v_ref = self.config.speed_profile.speed_ref(path, p.s);
            out.speed_ref[i] = v_ref;
            out.turn_ref[i] = v_ref * p.point.curvature;
        }
    }

    /// Covariance along the guess: lateral, speed and turn-rate standard
    /// deviations after each step.
    ///
    /// The state is propagated jointly with both channels' weights
    /// ([`Unicycle::propagate_joint`]): an error in `w` persists over the
    /// horizon, so its effect accumulates coherently instead of entering
    /// each step as fresh noise. The weights start uncorrelated with the
    /// measured state, with the NIG posterior's marginal covariance
    /// `b/(a − 1)·P`; the per-step noise is `b/(a − 1)` alone.
    fn propagate_uncertainty(&mut self, model: &Unicycle<T>, input: &SmpcInput<'_, T>) {
        let [cv, cw] = input.channels;
        self.joint = JointCovariance::new(
            input.covariance,
            &cv.weight_covariance(),
            &cw.weight_covariance(),
        );
        let mut noise = [T::ZERO; 2];
        for (n, ch) in noise.iter_mut().zip(input.channels) {
            let var = ch.noise_variance();
            *n = if var.finite() && var > T::ZERO {
                var
            } else {
                T::ZERO
            };
        }
        let mut prev = input.state;
        for i in 0..H {
            let a = [self.z[i], self.z[H + i]];
            model.propagate_joint(&prev, a, &mut self.joint, noise);
            let cov = &self.joint.state;
            let psi = self.guess.path_heading[i];
            let (nx, ny) = (-sin(psi), cos(psi));
            let lat =
                nx * nx * cov[(0, 0)] + T::of(2.0) * nx * ny * cov[(0, 1)] + ny * ny * cov[(1, 1)];
            self.sigma[0][i] = sqrt(lat.max(T::ZERO));
            self.sigma[1][i] = sqrt(cov[(3, 3)].max(T::ZERO));
            self.sigma[2][i] = sqrt(cov[(4, 4)].max(T::ZERO));
            self.variance[0][i] = cov[(3, 3)];
            self.variance[1][i] = cov[(4, 4)];
            prev = self.guess.states[i];
        }
    }

    /// Tightened bounds `[lo, hi]` of constraint family `k` at step `i`: the
    /// margin is the standard deviation `σ` times the multiplier of
    /// [`quantile_for`](Self::quantile_for), which is per standard deviation
    /// (not the Student-t quantile itself, which is per scale).
    fn tightened(&self, k: usize, i: usize) -> (T, T) {
        let l = &self.config.limits;
        // `k < 3` and `i < H` at both callers; a stray index reads σ = 0.
        let sigma = self.sigma.get(k).and_then(|s| s.get(i)).copied();
        let m = self.quantile * sigma.unwrap_or(T::ZERO);
        let (lo, hi) = match k {
            0 => (-l.lateral + m, l.lateral - m),
            1 => (l.speed.lo + m, l.speed.hi - m),
            _ => (l.turn_rate.lo + m, l.turn_rate.hi - m),
        };
        if lo <= hi {
            (lo, hi)
        } else {
            let mid = (lo + hi) * T::of(0.5);
            (mid, mid)
        }
    }

    /// The tightening margin of this sample per standard deviation `σ`.
    ///
    /// `σ` comes from covariance propagation with the predictive
    /// *variances*, while the Student-t quantile `t_{1−ε,ν}` is in units of
    /// the t's *scale*; per standard deviation the margin is
    /// `k(ε, ν) = t_{1−ε,ν}·√((ν − 2)/ν)` ([`crate::chance::std_tightening`]),
    /// exact for the noise of one channel (`ν = 2a`, all steps sharing its
    /// `σ²`). `σ` also sums the other channel and the Gaussian initial state
    /// covariance, and `k` is not monotone in `ν` (at `ε = 0.05` heavier tails
    /// give a *smaller* `k`), so the largest of both channels' `k` and the
    /// Gaussian `z_{1−ε}` is used: exact when the source with the largest
    /// `k` dominates `σ`, conservative otherwise (at `ε = 0.05` the Gaussian
    /// `1.645` always wins, above every channel's `k`).
    fn quantile_for(&self, input: &SmpcInput<'_, T>) -> T {
        use crate::chance::std_tightening;
        let epsilon = self.config.limits.epsilon;
        let mut k = std_tightening(epsilon, T::MAX).unwrap_or(T::ZERO);
        for channel in input.channels {
            let nu = channel.a() + channel.a();
            // A `RecursiveBlr` keeps a > 1 (ν > 2), so the multiplier always
            // exists; the fallback (the per-scale quantile, an overestimate
            // per standard deviation) is unreachable.
            let kc = std_tightening(epsilon, nu).unwrap_or_else(|| tightening(epsilon, nu));
            k = k.max(kc);
        }
        k
    }

    /// Condenses the QP in `δ = z − z̄` about the current guess.
    /// With `hessian`, adds the position terms' Hessian to the fixed blocks
    /// [`Self::build_fixed`] left in the QP's `H` (once per sample);
    /// without, `H` is left as it is.
    fn build_qp(&mut self, model: &Unicycle<T>, input: &SmpcInput<'_, T>, hessian: bool) {
        let dt = self.config.dt;
        let wts = self.config.weights;
        let term = wts.terminal;
        // Position Jacobians by the recursion
        // ∂p_{i+1} = ∂p_i + dt c_i ∂v_i + dt v_i c⊥_i ∂θ_i, with ∂v_0 = ∂θ_0 = 0.
        // Row 0 (state 1) does not depend on the features; the recursion
        // overwrites every other row.
        // Each row is needed once, for the contouring row `n·∂p` of its
        // state (the lateral constraint row), so only the current row is
        // kept.
        // The maps are causal: state r + 1 depends on the features of
        // stages 0..=r alone, so row r has nonzeros only in the first r
        // columns of each channel, and the rest of the row keeps the zero
        // `build_fixed` wrote.
        let mut px = SVector::<T, Z>::zeros();
        let mut py = SVector::<T, Z>::zeros();
        for r in 0..H {
            let [nx, ny] = self.guess.normal[r];
            for c in 0..2 {
                for j in c * H..c * H + r {
                    self.qp.a[(r, j)] = nx * px[j] + ny * py[j];
                }
            }
            if r + 1 == H {
                break;
            }
            let st = self.guess.states[r];
            let (c, s) = (cos(st.pose.theta), sin(st.pose.theta));
            let v = st.twist.v;
            for j in 0..=r {
                let dv = self.gv.c[r - j];
                let dth = self.gth.c[r - j];
                px[j] += dt * c * dv;
                py[j] += dt * s * dv;
                px[H + j] -= dt * v * s * dth;
                py[H + j] += dt * v * c * dth;
            }
        }
        self.qp.g.fill(T::ZERO);
        self.add_position_terms(hessian);
        let g = &mut self.qp.g;
        for c in 0..2 {
            let ch = model.channels[c];
            let gm = if c == 0 { &self.gv } else { &self.gw };
            let w_track = if c == 0 { wts.speed } else { wts.turn_rate };
            // Tracking residuals and the acceleration / jerk residuals of the guess.
            let mut y_track = SVector::<T, H>::zeros();
            let mut y_acc = SVector::<T, H>::zeros();
            let mut prev_xi = if c == 0 {
                input.state.twist.v
            } else {
                input.state.twist.omega
            };
            let mut prev_acc = input.previous_rate[c];
            let (wa, wj) = (wts.accel[c], wts.jerk[c] / (dt * dt));
            let mut jerk_w = SVector::<T, H>::zeros();
            for r in 0..H {
                let st = self.guess.states[r];
                let xi = if c == 0 { st.twist.v } else { st.twist.omega };
                let reference = if c == 0 {
                    self.guess.speed_ref[r]
                } else {
                    self.guess.turn_ref[r]
                };
                let wt = if r + 1 == H { term } else { T::ONE };
                y_track[r] = w_track * wt * (xi - reference);
                let acc = (xi - prev_xi) / dt;
                y_acc[r] = wa * acc;
                jerk_w[r] = wj * (acc - prev_acc);
                prev_xi = xi;
                prev_acc = acc;
            }
            // Jerk is D·acc, so its gradient pulls back through Dᵀ.
            for r in 0..H {
                let next = if r + 1 < H { jerk_w[r + 1] } else { T::ZERO };
                y_acc[r] += jerk_w[r] - next;
            }
            // acc_r = w_f a_r + w_ξ ξ_r with ∂ξ_r/∂a = row r−1 of G.
            let gb = &mut g.as_mut_slice()[c * H..(c + 1) * H];
            for (o, &y) in gb.iter_mut().zip(y_acc.iter()) {
                *o += ch.w_feature * y;
            }
            let mut shifted = SVector::<T, H>::zeros();
            for r in 0..H - 1 {
                shifted[r] = y_acc[r + 1];
            }
            gm.add_transpose_times(ch.w_state, shifted.as_slice(), gb);
            gm.add_transpose_times(T::ONE, y_track.as_slice(), gb);
        }
        let mut yh = SVector::<T, H>::zeros();
        for r in 0..H {
            let wt = if r + 1 == H { term } else { T::ONE };
            let e = wrap_angle(self.guess.states[r].pose.theta - self.guess.path_heading[r]);
            yh[r] = wts.heading * wt * e;
        }
        self.gth
            .add_transpose_times(T::ONE, yh.as_slice(), &mut g.as_mut_slice()[H..2 * H]);

        // Constraint rows: lateral, speed, turn rate after each step.
        let rho = self.config.limits.soft_penalty;
        // The lateral rows were written above, the speed and turn-rate rows
        // by `build_fixed`.
        for r in 0..H {
            let st = self.guess.states[r];
            let now = [self.guess.contouring[r], st.twist.v, st.twist.omega];
            for (k, &value) in now.iter().enumerate() {
                let (lo, hi) = self.tightened(k, r);
                self.qp.bl[k * H + r] = lo - value;
                self.qp.bu[k * H + r] = hi - value;
                self.qp.soft[k * H + r] = rho;
            }
        }
        for c in 0..2 {
            for i in 0..H {
                let b = self.bounds[i][c];
                let k = c * H + i;
                self.qp.lb[k] = b.lo - self.z[k];
                self.qp.ub[k] = b.hi - self.z[k];
            }
        }
        // The sizes are the const capacities, which cannot fail.
        let _ = self.qp.set_dims(Z, C);
    }

    /// Adds the contouring and lag terms to the QP's Hessian and gradient.
    ///
    /// Written out, `δp_s = Σ_{l<s} B_l u_l` with `u_l = (δv_l, δθ_l)` and
    /// `B_l = dt·[c_l, v̄_l c⊥_l]` (eq. 18 linearised), and the position cost
    /// is `½ Σ_s δp_sᵀ Q_s δp_s` with `Q_s = w_c n nᵀ + w_l g gᵀ + w_θ h hᵀ`,
    /// `g` the lag error's gradient, zero unless the projection is pinned
    /// (see the [module docs](self)), and `h = κ ∂s/∂p` the reference
    /// heading's, through which the heading error depends on the position
    /// (its dependence on the heading itself is in the fixed block). The
    /// Gauss–Newton cross terms between the two, `−w_θ (∂θ (hᵀ∂p)ᵀ + …)`,
    /// are left out: they would cost an `H × H × Z` product per pass, and
    /// their size is `κ`-small (on a 16-chord arc of curvature 0.014 1/m,
    /// 6e-3 against |H| = 15). The Hessian stays positive semi-definite and
    /// the gradient is exact. So the
    /// Hessian in `u` has blocks `B_lᵀ S_{max(l,m)+1} B_m`, `S_k = Σ_{s≥k} Q_s`
    /// — one 2-vector dot per entry after a suffix sum — and the map from
    /// the features to `u` is a geometric filter (`∂v/∂a_v`) and a running
    /// sum of one (`∂θ/∂a_ω`), applied by recursions in `O(H²)`. Forming
    /// `JᵀJ` from the position rows instead costs `O(H³)` and was a third of
    /// the controller's time.
    fn add_position_terms(&mut self, hessian: bool) {
        let dt = self.config.dt;
        let w = self.config.weights;
        let zero2 = [T::ZERO; 2];
        // B_l's columns for states l = 1..H−1 at index l−1.
        let mut bv = [zero2; H];
        let mut bt = [zero2; H];
        for k in 0..H - 1 {
            let st = self.guess.states[k];
            let (c, s, v) = (cos(st.pose.theta), sin(st.pose.theta), st.twist.v);
            bv[k] = [dt * c, dt * s];
            bt[k] = [-dt * v * s, dt * v * c];
        }
        // Suffix sums of Q (symmetric 2×2 as [xx, xy, yy]) and of the
        // position gradients q_s = w_c ē_c n + w_l ē_l g − w_θ ē_θ h, by
        // state index − 1.
        let mut suffix = [[T::ZERO; 3]; H];
        let mut q_suffix = [zero2; H];
        let mut acc = [T::ZERO; 3];
        let mut q_acc = zero2;
        for r in (0..H).rev() {
            let [nx, ny] = self.guess.normal[r];
            let wt = if r + 1 == H { w.terminal } else { T::ONE };
            let [gx, gy] = self.guess.lag_gradient[r];
            let [hx, hy] = self.guess.heading_gradient[r];
            let (wc, wl, wh) = (w.contouring * wt, w.lag * wt, w.heading * wt);
            acc[0] += wc * nx * nx + wl * gx * gx + wh * hx * hx;
            acc[1] += wc * nx * ny + wl * gx * gy + wh * hx * hy;
            acc[2] += wc * ny * ny + wl * gy * gy + wh * hy * hy;
            let (ec, el) = (wc * self.guess.contouring[r], wl * self.guess.lag[r]);
            let eh = wh * wrap_angle(self.guess.states[r].pose.theta - self.guess.path_heading[r]);
            q_acc[0] += ec * nx + el * gx - eh * hx;
            q_acc[1] += ec * ny + el * gy - eh * hy;
            suffix[r] = acc;
            q_suffix[r] = q_acc;
        }
        // T_k = S_{k+2} b_k (state k+1's successors), and the gradient in u.
        let mut tv = [zero2; H];
        let mut tt = [zero2; H];
        let mut gu_v = SVector::<T, H>::zeros();
        let mut gu_t = SVector::<T, H>::zeros();
        for k in 0..H - 1 {
            tv[k] = sym2_apply(&suffix[k + 1], &bv[k]);
            tt[k] = sym2_apply(&suffix[k + 1], &bt[k]);
            gu_v[k] = dot2(&bv[k], &q_suffix[k + 1]);
            gu_t[k] = dot2(&bt[k], &q_suffix[k + 1]);
        }
        // Gradient: Gᵀ g_u.
        let g = self.qp.g.as_mut_slice();
        self.gv
            .add_transpose_times(T::ONE, gu_v.as_slice(), &mut g[..H]);
        self.gth
            .add_transpose_times(T::ONE, gu_t.as_slice(), &mut g[H..2 * H]);
        if !hessian {
            return;
        }
        // From u to the features: Gᵀ X G by the filters' recursions.
        let (av, bv_gain) = (self.alpha[0], self.beta[0]);
        let (aw, bw_gain) = (self.alpha[1], self.beta[1]);
        let to_v = |x: &mut SMatrix<T, H, H>| right_geometric(x, av, bv_gain);
        // θ_k = θ_0 + dt Σ_{q<k} ω_q: a strict running sum, then ω's filter.
        let to_w = |x: &mut SMatrix<T, H, H>| {
            right_strict_suffix(x);
            right_geometric(x, aw, dt * bw_gain);
        };
        // Hessian in u, one block (vv, vω, ωω) at a time in `scratch`:
        // X_ab[k][k'] = b^a_k · T^b_k' (k ≤ k') or T^a_k · b^b_k'.
        let half = T::of(0.5);
        for (a_is_v, b_is_v) in [(true, true), (true, false), (false, false)] {
            let (ba, ta) = if a_is_v { (&bv, &tv) } else { (&bt, &tt) };
            let (bb, tb) = if b_is_v { (&bv, &tv) } else { (&bt, &tt) };
            let x = &mut self.scratch;
            x.as_mut_slice().fill(T::ZERO);
            for k in 0..H - 1 {
                for kk in 0..H - 1 {
                    x[(k, kk)] = if k <= kk {
                        dot2(&ba[k], &tb[kk])
                    } else {
                        dot2(&ta[k], &bb[kk])
                    };
                }
            }
            let h = &mut self.qp.h;
            match (a_is_v, b_is_v) {
                // vv block: Gvᵀ X Gv.
                (true, true) => {
                    to_v(x);
                    let mut t = x.transpose();
                    to_v(&mut t);
                    for r in 0..H {
                        for c in 0..H {
                            h[(r, c)] += half * (t[(r, c)] + t[(c, r)]);
                        }
                    }
                }
                // vω block: Gvᵀ X Gθ, i.e. (Gθᵀ Xᵀ Gv)ᵀ: rows ω, columns v.
                (true, false) => {
                    to_w(x);
                    let mut u = x.transpose();
                    to_v(&mut u);
                    for r in 0..H {
                        for c in 0..H {
                            h[(H + r, c)] += u[(r, c)];
                            h[(c, H + r)] += u[(r, c)];
                        }
                    }
                }
                // ωω block: Gθᵀ X Gθ.
                _ => {
                    to_w(x);
                    let mut ww = x.transpose();
                    to_w(&mut ww);
                    for r in 0..H {
                        for c in 0..H {
                            h[(H + r, H + c)] += half * (ww[(r, c)] + ww[(c, r)]);
                        }
                    }
                }
            }
        }
    }

    /// True cost of a rollout (eq. 24–25) plus the exact penalty of the
    /// tightened constraints, with the current uncertainty.
    fn merit(&self, r: &Rollout<T, H>, input: &SmpcInput<'_, T>) -> T {
        let dt = self.config.dt;
        let w = &self.config.weights;
        let half = T::of(0.5);
        let mut cost = T::ZERO;
        let mut prev = input.state.twist;
        let mut prev_acc = input.previous_rate;
        for i in 0..H {
            let s = r.states[i];
            let wt = if i + 1 == H { w.terminal } else { T::ONE };
            let e_h = wrap_angle(s.pose.theta - r.path_heading[i]);
            let e_v = s.twist.v - r.speed_ref[i];
            let e_w = s.twist.omega - r.turn_ref[i];
            cost += wt
                * (w.contouring * r.contouring[i] * r.contouring[i]
                    + w.lag * r.lag[i] * r.lag[i]
                    + w.heading * e_h * e_h
                    + w.speed * e_v * e_v
                    + w.turn_rate * e_w * e_w);
            let acc = [(s.twist.v - prev.v) / dt, (s.twist.omega - prev.omega) / dt];
            for c in 0..2 {
                let jerk = (acc[c] - prev_acc[c]) / dt;
                cost += w.accel[c] * acc[c] * acc[c] + w.jerk[c] * jerk * jerk;
            }
            prev = s.twist;
            prev_acc = acc;
        }
        half * cost + self.config.limits.soft_penalty * self.total_violation(r)
    }

    fn total_violation(&self, r: &Rollout<T, H>) -> T {
        let mut v = T::ZERO;
        for i in 0..H {
            let s = r.states[i];
            for (k, value) in [r.contouring[i], s.twist.v, s.twist.omega]
                .into_iter()
                .enumerate()
            {
                let (lo, hi) = self.tightened(k, i);
                v += (value - hi).max(T::ZERO) + (lo - value).max(T::ZERO);
            }
        }
        v
    }

    fn max_violation(&self, r: &Rollout<T, H>) -> T {
        let l = &self.config.limits;
        let mut v = T::ZERO;
        for i in 0..H {
            let s = r.states[i];
            v = v.max(r.contouring[i].abs() - l.lateral);
            v = v.max(s.twist.v - l.speed.hi).max(l.speed.lo - s.twist.v);
            v = v
                .max(s.twist.omega - l.turn_rate.hi)
                .max(l.turn_rate.lo - s.twist.omega);
        }
        v
    }

    fn store_plan(&mut self) {
        for c in 0..2 {
            for i in 0..H {
                self.plan.features[c][i] = self.z[c * H + i];
                self.plan.variance[c][i] = self.variance[c][i];
            }
        }
        self.plan.states = self.guess.states;
        self.plan.lateral_std = self.sigma[0];
        self.plan.progress = self.guess.progress;
        self.has_plan = true;
        self.plan_age = 0;
    }
}

/// `M b` for a symmetric 2×2 `M` stored as `[xx, xy, yy]`.
#[inline(always)]
fn sym2_apply<T: Scalar>(m: &[T; 3], b: &[T; 2]) -> [T; 2] {
    [m[0] * b[0] + m[1] * b[1], m[1] * b[0] + m[2] * b[1]]
}

#[inline(always)]
fn dot2<T: Scalar>(a: &[T; 2], b: &[T; 2]) -> T {
    a[0] * b[0] + a[1] * b[1]
}

/// A causal `H × H` map: lower-triangular Toeplitz, entry `(r, j)` is
/// `c[r − j]` for `j ≤ r` and zero above the diagonal. The SMPC's maps from
/// a channel's features to its states (and headings) are of this kind — a
/// time-invariant filter along the horizon — so `H` numbers stand for the
/// `H²` of a dense matrix (three of them were 10.8 kB of the `f32`
/// controller).
#[derive(Debug, Clone, Copy)]
struct Causal<T, const H: usize> {
    c: [T; H],
}

impl<T: Scalar, const H: usize> Causal<T, H> {
    const fn zeroed() -> Self {
        Causal { c: [T::ZERO; H] }
    }

    /// Entry `(r, j)`.
    #[inline]
    fn at(&self, r: usize, j: usize) -> T {
        if j <= r {
            self.c[r - j]
        } else {
            T::ZERO
        }
    }

    /// `out += alpha · Gᵀ x` (`out` and `x` of length `H`).
    fn add_transpose_times(&self, alpha: T, x: &[T], out: &mut [T]) {
        for (j, o) in out.iter_mut().enumerate().take(H) {
            let mut dot = T::ZERO;
            // Row r = j + t of column j holds c[t]: the same terms in the
            // same order as indexing c[r - j], without the index.
            for (&ct, &xr) in self.c.iter().zip(x.iter().take(H).skip(j)) {
                dot += ct * xr;
            }
            *o += alpha * dot;
        }
    }
}

/// `x ← x·G` for the geometric filter `G[k][j] = α^{k−j} β` (`j ≤ k`),
/// the map from one channel's features to its states: a backward
/// recursion over columns instead of a matrix product.
fn right_geometric<T: Scalar, const H: usize>(x: &mut SMatrix<T, H, H>, alpha: T, beta: T) {
    let mut acc = [T::ZERO; H];
    for col in x.as_mut_slice().chunks_exact_mut(H).rev() {
        for (a, c) in acc.iter_mut().zip(col.iter_mut()) {
            *a = *a * alpha + *c;
            *c = beta * *a;
        }
    }
}

/// `x ← x·L` for the strict running sum `L[k][q] = 1` (`q < k`): column `q`
/// becomes the sum of the columns after it.
fn right_strict_suffix<T: Scalar, const H: usize>(x: &mut SMatrix<T, H, H>) {
    let mut acc = [T::ZERO; H];
    for col in x.as_mut_slice().chunks_exact_mut(H).rev() {
        for (a, c) in acc.iter_mut().zip(col.iter_mut()) {
            let old = *c;
            *c = *a;
            *a += old;
        }
    }
}

/// `x += w·d dᵀ` for a sparse row `d` given as `(index, value)` pairs;
/// indices outside `x` (the measured state before the horizon) are dropped.
fn add_sparse_outer<T: Scalar, const H: usize>(x: &mut SMatrix<T, H, H>, w: T, d: &[(usize, T)]) {
    for &(i, di) in d {
        for &(j, dj) in d {
            if let Some(e) = x.get_mut((i, j)) {
                *e += w * di * dj;
            }
        }
    }
}

fn input_is_finite<T: Scalar>(input: &SmpcInput<'_, T>) -> bool {
    let valid = |b: &Interval<T>| b.lo.finite() && b.hi.finite() && b.lo <= b.hi;
    input.state.is_finite()
        && input.covariance.iter().all(|x| x.finite())
        && input.previous_rate.iter().all(|x| x.finite())
        && input.progress.finite()
        && input.feature_bounds.iter().all(valid)
}

/// The bounds the warm start is clamped into: `feature_bounds` at the
/// first stage, or at every stage when there are no per-stage bounds (the
/// later stages' bounds are known only once the guess is rolled out; the
/// QP then moves the guess into them).
#[inline]
fn warm_bound<T: Scalar>(input: &SmpcInput<'_, T>, c: usize, i: usize) -> Interval<T> {
    if i == 0 || input.stage_bounds.is_none() {
        input.feature_bounds[c]
    } else {
        Interval {
            lo: -T::MAX,
            hi: T::MAX,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::blr::{Forgetting, NigPrior};
    use nalgebra::Matrix2;

    /// A channel model with a tight prior at weights `(w0, w1)`.
    fn channel(w0: f64, w1: f64) -> RecursiveBlr<f64, 2> {
        let prior = NigPrior {
            mean: SVector::<f64, 2>::new(w0, w1),
            covariance: Matrix2::identity() * 1e-4,
            a: 50.0,
            b: 0.5,
        };
        RecursiveBlr::new(prior, Forgetting::none()).expect("prior")
    }

    /// The condensed QP's position terms are the Gauss–Newton model of the
    /// true cost's position terms and nothing else: with the speed,
    /// turn-rate, acceleration and jerk weights zero (and limits too wide
    /// to matter), leaving the contouring, lag and heading terms (the
    /// heading reference moves with the projection), the QP gradient equals
    /// the finite-difference gradient of the merit, and where the Gauss–Newton
    /// model is exact the QP Hessian equals the merit's finite-difference
    /// Hessian entry by entry: everywhere on a zero-residual guess (driving
    /// straight along a straight path), and in the speed block when the
    /// plan overshoots the end of the path (the lag error there is linear in
    /// the speed features). A QP term without a counterpart in the true cost
    /// (a lag stiffness `w_l t tᵀ` where the planned positions are projected,
    /// so that the lag error stays zero) shows up in the speed block of the
    /// first case; a true term missing from the QP (no lag term where the
    /// projection is pinned to the end) in the third.
    #[test]
    fn qp_position_terms_are_the_true_position_cost() {
        let (bv, bw) = (channel(1.7, -1.3), channel(2.6, -2.9));
        let mut config = SmpcConfig::<f64>::default();
        config.weights = CostWeights {
            speed: 0.0,
            turn_rate: 0.0,
            accel: [0.0; 2],
            jerk: [0.0; 2],
            ..config.weights
        };
        config.limits.lateral = 100.0;
        config.limits.speed = Interval {
            lo: -50.0,
            hi: 50.0,
        };
        config.limits.turn_rate = Interval {
            lo: -50.0,
            hi: 50.0,
        };
        let model = Unicycle {
            dt: config.dt,
            channels: [
                ChannelLinear::from_weights(bv.weights()),
                ChannelLinear::from_weights(bw.weights()),
            ],
        };
        let state = |x: f64, y: f64, theta: f64, omega: f64| State {
            pose: crate::Pose { x, y, theta },
            twist: crate::Twist { v: 0.8, omega },
        };
        let input = |state: State<f64>, progress: f64| SmpcInput {
            state,
            covariance: StateCovariance::zeros(),
            previous_rate: [0.0; 2],
            channels: [&bv, &bw],
            feature_bounds: [
                Interval { lo: -3.0, hi: 3.0 },
                Interval { lo: -3.0, hi: 3.0 },
            ],
            stage_bounds: None,
            progress,
        };
        // Case 1: on a straight path, on it and aligned, no turning.
        let straight = Path::<f64, 64>::new(&[[0.0, 0.0], [60.0, 0.0]]).expect("path");
        // Case 2: a straight into a 16-chord half circle of radius 4 (the
        // demo course's bends), starting 0.25 m inside and turning.
        let mut pts = vec![[-3.0, 0.0], [0.0, 0.0]];
        for k in 1..=16 {
            let a = -core::f64::consts::FRAC_PI_2 + core::f64::consts::PI * k as f64 / 16.0;
            pts.push([4.0 * a.cos(), 4.0 + 4.0 * a.sin()]);
        }
        let bend = Path::<f64, 64>::new(&pts).expect("path");
        // Case 3: a straight path that ends 1.2 m ahead, well inside the
        // horizon.
        let short = Path::<f64, 64>::new(&[[0.0, 0.0], [2.2, 0.0]]).expect("path");
        let cases = [
            (&straight, input(state(1.0, 0.0, 0.0, 0.0), 1.0), 0.0, 60),
            (&bend, input(state(0.5, 0.25, 0.15, 0.15), 3.5), 0.12, 0),
            (&short, input(state(1.0, 0.0, 0.0, 0.0), 1.0), 0.0, 30),
        ];
        for (case, (path, input, turn, hessian_block)) in cases.into_iter().enumerate() {
            let mut smpc = Smpc30::<f64>::new(config).expect("config");
            smpc.build_fixed(&model);
            for i in 0..30 {
                smpc.z[i] = 0.5 + 0.2 * (0.7 * i as f64).sin();
                smpc.z[30 + i] = turn * (1.0 + 0.5 * (0.3 * i as f64).cos());
            }
            let z0 = smpc.z;
            let mut guess = Rollout::default();
            smpc.rollout(&model, path, &input, &z0, &mut guess);
            smpc.guess = guess;
            smpc.build_qp(&model, &input, true);
            let merit = |z: &SVector<f64, 60>| {
                let mut r = Rollout::default();
                smpc.rollout(&model, path, &input, z, &mut r);
                smpc.merit(&r, &input)
            };
            let at = |dz: &[(usize, f64)]| {
                let mut z = z0;
                for &(k, d) in dz {
                    z[k] += d;
                }
                merit(&z)
            };
            // Gradient by central differences.
            let h = 1e-6;
            let g = smpc.qp.g;
            let scale = g.amax();
            for k in 0..60 {
                let fd = (at(&[(k, h)]) - at(&[(k, -h)])) / (2.0 * h);
                assert!(
                    (fd - g[k]).abs() <= 1e-6 * scale + 1e-9,
                    "case {case}: gradient {k}: QP {} vs true {fd}",
                    g[k]
                );
            }
            assert!(
                scale > 0.0 || case == 0,
                "case {case}: no gradient to compare"
            );
            if case == 2 {
                // The plan does run past the end, not just up to it.
                let end = smpc.guess.states[29].pose.x;
                assert!(end > 2.7, "case {case}: the plan ends at x = {end}");
                assert!(smpc.guess.lag[29] > 0.5);
            }
            let h = 1e-3;
            let qh = smpc.qp.h;
            let scale = qh.amax();
            assert!(
                hessian_block == 0 || scale > 0.0,
                "case {case}: empty Hessian"
            );
            let mut worst = (0.0, 0, 0);
            for j in 0..hessian_block {
                for k in 0..=j {
                    let fd =
                        (at(&[(j, h), (k, h)]) - at(&[(j, h), (k, -h)]) - at(&[(j, -h), (k, h)])
                            + at(&[(j, -h), (k, -h)]))
                            / (4.0 * h * h);
                    let d = (fd - qh[(j, k)]).abs();
                    if d > worst.0 {
                        worst = (d, j, k);
                    }
                }
            }
            let (d, j, k) = worst;
            assert!(
                d <= 1e-6 * scale,
                "case {case}: Hessian ({j}, {k}): QP {} vs true {} (scale {scale})",
                qh[(j, k)],
                qh[(j, k)] - d
            );
        }
    }

    /// The structured position Hessian and gradient equal the dense
    /// `Σ w·JᵀJ` and `Σ w·ē·J` formed from the position Jacobian rows.
    #[test]
    fn structured_position_terms_equal_the_dense_gram() {
        let (bv, bw) = (channel(1.7, -1.3), channel(2.6, -2.9));
        let pts: [[f64; 2]; 5] = [[0.0, 0.0], [3.0, 1.0], [5.0, 4.0], [4.0, 8.0], [0.0, 10.0]];
        let path = Path::<f64, 8>::new(&pts).expect("path");
        let mut smpc = Smpc30::<f64>::new(SmpcConfig::default()).expect("config");
        let input = SmpcInput {
            state: State {
                pose: crate::Pose {
                    x: 0.2,
                    y: -0.3,
                    theta: 0.4,
                },
                twist: crate::Twist { v: 0.9, omega: 0.2 },
            },
            covariance: StateCovariance::zeros(),
            previous_rate: [0.1, -0.2],
            channels: [&bv, &bw],
            feature_bounds: [
                Interval { lo: -3.0, hi: 3.0 },
                Interval { lo: -3.0, hi: 3.0 },
            ],
            stage_bounds: None,
            progress: 0.0,
        };
        smpc.solve(&path, &input).expect("solved");
        let model = Unicycle {
            dt: 0.1,
            channels: [
                ChannelLinear::from_weights(bv.weights()),
                ChannelLinear::from_weights(bw.weights()),
            ],
        };
        smpc.build_fixed(&model);
        let fixed = smpc.qp.h;
        smpc.build_qp(&model, &input, true);
        let w = smpc.config.weights;
        let mut h = fixed;
        // The position Jacobians, by the kinematics' chain rule along the
        // guess: ∂p_{i+1} = ∂p_i + dt (c_i ∂v_i, s_i ∂v_i) + dt v_i (−s_i, c_i) ∂θ_i.
        let (mut px, mut py) = (
            SMatrix::<f64, 30, 60>::zeros(),
            SMatrix::<f64, 30, 60>::zeros(),
        );
        for r in 0..29 {
            let st = smpc.guess.states[r];
            let (c, s, v) = (st.pose.theta.cos(), st.pose.theta.sin(), st.twist.v);
            for j in 0..30 {
                let (dv, dth) = (smpc.gv.at(r, j), smpc.gth.at(r, j));
                px[(r + 1, j)] = px[(r, j)] + 0.1 * c * dv;
                py[(r + 1, j)] = py[(r, j)] + 0.1 * s * dv;
                px[(r + 1, 30 + j)] = px[(r, 30 + j)] - 0.1 * v * s * dth;
                py[(r + 1, 30 + j)] = py[(r, 30 + j)] + 0.1 * v * c * dth;
            }
        }
        let mut g = SVector::<f64, 60>::zeros();
        for r in 0..30 {
            let [nx, ny] = smpc.guess.normal[r];
            let wt = if r == 29 { w.terminal } else { 1.0 };
            let [gx, gy] = smpc.guess.lag_gradient[r];
            let [hx, hy] = smpc.guess.heading_gradient[r];
            let jc: SVector<f64, 60> = (px.row(r) * nx + py.row(r) * ny).transpose();
            let jl: SVector<f64, 60> = (px.row(r) * gx + py.row(r) * gy).transpose();
            let jh: SVector<f64, 60> = (px.row(r) * hx + py.row(r) * hy).transpose();
            // The QP's lateral rows are the contouring rows.
            let row: SVector<f64, 60> = smpc.qp.a.row(r).transpose();
            assert!(
                (row - jc).amax() <= 1e-12 * jc.amax().max(1.0),
                "lateral row {r}"
            );
            let st = smpc.guess.states[r];
            let eh = wrap_angle(st.pose.theta - smpc.guess.path_heading[r]);
            h += jc * jc.transpose() * (w.contouring * wt)
                + jl * jl.transpose() * (w.lag * wt)
                + jh * jh.transpose() * (w.heading * wt);
            g += jc * (w.contouring * wt * smpc.guess.contouring[r])
                + jl * (w.lag * wt * smpc.guess.lag[r])
                - jh * (w.heading * wt * eh);
        }
        let scale = h.amax();
        let dh = (h - smpc.qp.h).amax();
        assert!(
            dh <= 1e-12 * scale,
            "Hessian differs by {dh} (scale {scale})"
        );
        // The QP gradient also holds the channel terms; compare the position part alone.
        let mut g_struct = SVector::<f64, 60>::zeros();
        core::mem::swap(&mut g_struct, &mut smpc.qp.g);
        smpc.qp.g.fill(0.0);
        let h_keep = smpc.qp.h;
        smpc.add_position_terms(true);
        let dg = (smpc.qp.g - g).amax();
        assert!(dg <= 1e-12 * g.amax().max(1.0), "gradient differs by {dg}");
        assert!(g_struct.iter().all(|x| x.is_finite()) && h_keep.iter().all(|x| x.is_finite()));

        // The fixed block against the residual Jacobians written out: speed
        // and turn-rate tracking √w·G, acceleration w_f·e_r + w_ξ·G_{r−1},
        // jerk as its difference over dt, and heading √w·G_θ.
        let mut dense = SMatrix::<f64, 60, 60>::zeros();
        let ch = [model.channels[0], model.channels[1]];
        for c in 0..2 {
            let g = if c == 0 { smpc.gv } else { smpc.gw };
            let w_track = if c == 0 { w.speed } else { w.turn_rate };
            let mut acc_prev = SVector::<f64, 60>::zeros();
            for r in 0..30 {
                let wt = if r == 29 { w.terminal } else { 1.0 };
                let mut track = SVector::<f64, 60>::zeros();
                let mut acc = SVector::<f64, 60>::zeros();
                acc[c * 30 + r] = ch[c].w_feature;
                for j in 0..30 {
                    track[c * 30 + j] = g.at(r, j);
                    if r > 0 {
                        acc[c * 30 + j] += ch[c].w_state * g.at(r - 1, j);
                    }
                }
                let jerk = (acc - acc_prev) / 0.1;
                dense += track * track.transpose() * (w_track * wt)
                    + acc * acc.transpose() * w.accel[c]
                    + jerk * jerk.transpose() * w.jerk[c];
                acc_prev = acc;
            }
        }
        for r in 0..30 {
            let wt = if r == 29 { w.terminal } else { 1.0 };
            let mut head = SVector::<f64, 60>::zeros();
            for j in 0..30 {
                head[30 + j] = smpc.gth.at(r, j);
            }
            dense += head * head.transpose() * (w.heading * wt);
        }
        // The fixed terms fill the channels' diagonal blocks alone: the
        // others are zero in the dense reference too.
        let dfix = (dense - fixed).amax();
        assert!(
            dfix <= 1e-11 * dense.amax(),
            "fixed Hessian differs by {dfix} (scale {})",
            dense.amax()
        );
    }
}
