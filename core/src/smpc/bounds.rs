//! The command-aware feature bounds: each stage's reachable-feature interval
//! at the velocity it starts from (from the caller's
//! [`StageBounds`](crate::smpc::StageBounds), or the input's fixed bounds),
//! evaluated at each pass's linearisation point, and the bounds the warm
//! start is clamped into.

use super::interface::SmpcInput;
use super::workspace::{Rollout, Smpc};
use crate::dynamics::Unicycle;
use crate::path::Path;
use crate::{Interval, Scalar};

impl<T: Scalar, const H: usize, const Z: usize, const C: usize> Smpc<T, H, Z, C> {
    /// The feature bounds of every stage at the guess (stage 0 at the
    /// measured velocity); a guess outside them is moved into them and
    /// rolled out again, so that the line search runs between two points
    /// within the bounds (its merit does not price them).
    pub(super) fn update_bounds<const P: usize>(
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
