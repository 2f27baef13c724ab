//! The caller's side of one sample: what the SMPC is given (the measured
//! state, the online models, the feature bounds, and the per-stage bounds a
//! caller may supply) and the plan it returns.

use crate::blr::RecursiveBlr;
use crate::dynamics::StateCovariance;
use crate::{Interval, Scalar, State, Twist};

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

    /// Per channel, Lipschitz constants `[L_v, L_ω]` of both ends of the
    /// bounds in the starting velocity, at every stage, up to rounding:
    /// lets the SMPC skip re-evaluating bounds that cannot have moved onto
    /// the plan. `None` (the default): always evaluate.
    fn state_lipschitz(&self) -> Option<[[T; 2]; 2]> {
        None
    }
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
    pub(super) const fn zeroed() -> Self {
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

/// Whether the measured state, its covariance, the last rate, the progress
/// and the fixed feature bounds are finite (the bounds also non-empty).
pub(super) fn input_is_finite<T: Scalar>(input: &SmpcInput<'_, T>) -> bool {
    let valid = |b: &Interval<T>| b.lo.finite() && b.hi.finite() && b.lo <= b.hi;
    input.state.is_finite()
        && input.covariance.iter().all(|x| x.finite())
        && input.previous_rate.iter().all(|x| x.finite())
        && input.progress.finite()
        && input.feature_bounds.iter().all(valid)
}
