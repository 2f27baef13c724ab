//! The command-aware feature bounds: each stage's reachable-feature interval
//! at the velocity it starts from (from the caller's
//! [`StageBounds`](crate::smpc::StageBounds), or the input's fixed bounds),
//! evaluated at each pass's linearisation point, and the bounds the warm
//! start is clamped into.

use super::interface::SmpcInput;
use super::workspace::{Rollout, Smpc};
use crate::dynamics::Unicycle;
use crate::path::Path;
use crate::scalar::fmax;
use crate::{Interval, Scalar};

/// Which evaluation of the sample's stage bounds a call of
/// [`Smpc::update_bounds`] is.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) enum BoundsCall<T> {
    /// The first: every stage.
    First,
    /// A later one whose bounds a QP will use: every stage but the first,
    /// whose bounds (at the measured velocity) have not changed.
    Again,
    /// The last, after the sample's last pass, whose bounds no QP uses:
    /// they only keep the plan within them. The guess has moved by `t`
    /// times the QP's step since the bounds were evaluated (and that
    /// evaluation moved no feature), so a stage whose features lie further
    /// inside its bounds than the velocity's change can move them keeps
    /// them, unevaluated: the bounds it would compute hold the features
    /// anyway.
    Last {
        /// The line search's accepted step length.
        t: T,
    },
}

/// Kept between a bound that was not re-evaluated and the feature it holds:
/// far above the rounding noise of an evaluation (with moderate weights,
/// within `64 ε` of the value), relative to `max(1, |bound|)`.
const CERTIFICATE_MARGIN: f64 = 4096.0;

impl<T: Scalar, const H: usize, const Z: usize, const C: usize> Smpc<T, H, Z, C> {
    /// The feature bounds of every stage at the guess (stage 0 at the
    /// measured velocity); a guess outside them is moved into them and
    /// rolled out again, so that the line search runs between two points
    /// within the bounds (its merit does not price them). Returns whether
    /// the guess was moved.
    pub(super) fn update_bounds<const P: usize>(
        &mut self,
        model: &Unicycle<T>,
        path: &Path<T, P>,
        input: &SmpcInput<'_, T>,
        call: BoundsCall<T>,
    ) -> bool {
        let valid = |b: &Interval<T>| b.lo.finite() && b.hi.finite() && b.lo <= b.hi;
        let first = if call == BoundsCall::First { 0 } else { 1 };
        // How far each stage's starting velocity can have moved since the
        // last evaluation, `[v, ω]` (the last call only; the velocities
        // follow the features linearly, whatever the pose).
        let lipschitz = match call {
            BoundsCall::Last { .. } => input.stage_bounds.and_then(|sb| sb.state_lipschitz()),
            _ => None,
        };
        let t = match call {
            BoundsCall::Last { t } => t,
            _ => T::ZERO,
        };
        let alpha = model.channels.map(|ch| ch.discrete(model.dt));
        let mut moved_by = [T::ZERO; 2];
        for i in first..H {
            if let (Some(l), Some(previous)) = (lipschitz, i.checked_sub(1)) {
                let step = self.qp.solution();
                for (c, (d, (a, b))) in moved_by.iter_mut().zip(alpha).enumerate() {
                    let dz = (t * step[c * H + previous]).abs();
                    *d = a.abs() * *d + b.abs() * dz;
                }
                if self.holds_without_evaluation(i, &l, &moved_by, input) {
                    continue;
                }
            }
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
        moved
    }

    /// Whether stage `i`'s bounds, evaluated at a starting velocity that has
    /// since moved by at most `moved_by` (`[v, ω]`), certainly still hold
    /// its features if evaluated again: each feature lies inside them by
    /// more than the bounds can have moved (`l` per channel, `[L_v, L_ω]`)
    /// and a margin for rounding. A fallback bound (the input's fixed
    /// one, used where an evaluation was not valid) is always evaluated.
    fn holds_without_evaluation(
        &self,
        i: usize,
        l: &[[T; 2]; 2],
        moved_by: &[T; 2],
        input: &SmpcInput<'_, T>,
    ) -> bool {
        let eps = T::of(CERTIFICATE_MARGIN) * T::EPSILON;
        (0..2).all(|c| {
            let b = self.bounds[i][c];
            let shift = (l[c][0] * moved_by[0] + l[c][1] * moved_by[1]) * T::of(1.0 + 1e-3);
            let margin = shift + eps * fmax(T::ONE, fmax(b.lo.abs(), b.hi.abs()));
            let z = self.z[c * H + i];
            b != input.feature_bounds[c] && z > b.lo + margin && z < b.hi - margin
        })
    }
}

/// The bounds the warm start is clamped into: `feature_bounds` at the
/// first stage, or at every stage when there are no per-stage bounds (the
/// later stages' bounds are known only once the guess is rolled out; the
/// QP then moves the guess into them).
#[inline]
pub(super) fn warm_bound<T: Scalar>(input: &SmpcInput<'_, T>, c: usize, i: usize) -> Interval<T> {
    if i == 0 || input.stage_bounds.is_none() {
        input.feature_bounds[c]
    } else {
        Interval {
            lo: -T::MAX,
            hi: T::MAX,
        }
    }
}
