//! The command-aware feature bounds: each stage's reachable-feature interval
//! at the velocity it starts from (from the caller's
//! [`StageBounds`](crate::smpc::StageBounds), or the input's fixed bounds),
//! evaluated at each pass's linearisation point, and the bounds the warm
//! start is clamped into. The first stage's bounds (at the measured
//! velocity) are evaluated once a sample; after the last pass, whose bounds
//! no QP uses, a stage whose features the caller's Lipschitz constants
//! show to lie inside its bounds wherever the velocity moved them keeps
//! them unevaluated. Both give the plan that evaluating every stage gives.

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
        // The last call's stages whose bounds still hold, found first in a
        // frame of its own, off the evaluations' deeper stack.
        let kept = match call {
            BoundsCall::Last { t } => self.certified_stages(model, input, t),
            _ => 0,
        };
        for i in first..H {
            if i < 64 && (kept >> i) & 1 == 1 {
                continue;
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

    /// The stages (bit `i`: stage `i`, below 64) whose bounds the last call
    /// need not evaluate again: evaluated at starting velocities that have
    /// since moved by at most what `t` times the QP's step moves them (the
    /// velocities follow the features linearly, whatever the pose), they
    /// certainly still hold the stage's features: each feature lies inside
    /// them by more than the bounds can have moved (the stage bounds'
    /// Lipschitz constants) and a margin for rounding. A fallback bound
    /// (the input's fixed one, used where an evaluation was not valid) is
    /// always evaluated.
    #[inline(never)]
    fn certified_stages(&self, model: &Unicycle<T>, input: &SmpcInput<'_, T>, t: T) -> u64 {
        let Some(l) = input.stage_bounds.and_then(|sb| sb.state_lipschitz()) else {
            return 0;
        };
        let eps = T::of(CERTIFICATE_MARGIN) * T::EPSILON;
        let alpha = model.channels.map(|ch| ch.discrete(model.dt));
        let step = self.qp.solution();
        let mut moved_by = [T::ZERO; 2];
        let mut kept = 0u64;
        for i in 1..H.min(64) {
            for (c, (d, (a, b))) in moved_by.iter_mut().zip(alpha).enumerate() {
                let dz = (t * step[c * H + i - 1]).abs();
                *d = a.abs() * *d + b.abs() * dz;
            }
            let holds = (0..2).all(|c| {
                let b = self.bounds[i][c];
                let shift = (l[c][0] * moved_by[0] + l[c][1] * moved_by[1]) * T::of(1.0 + 1e-3);
                let margin = shift + eps * fmax(T::ONE, fmax(b.lo.abs(), b.hi.abs()));
                let z = self.z[c * H + i];
                b != input.feature_bounds[c] && z > b.lo + margin && z < b.hi - margin
            });
            if holds {
                kept |= 1 << i;
            }
        }
        kept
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

#[cfg(test)]
mod tests {
    use core::cell::Cell;

    use crate::candidate::CandidateModel;
    use crate::dynamics::StateCovariance;
    use crate::input_feature::{FeatureModel, InputFeatureModel};
    use crate::model_file::ModelFile;
    use crate::path::Path;
    use crate::preset::MODEL_FILE;
    use crate::smpc::config::SmpcConfig;
    use crate::smpc::interface::{SmpcInput, StageBounds};
    use crate::smpc::workspace::Smpc30;
    use crate::{Interval, Pose, State, Twist};

    /// The controller's command-aware bounds: at stage `i`, the features
    /// reached with commands within `(i + 1)` steps of the last command.
    struct Windows<'a> {
        features: &'a [FeatureModel<f64>; 2],
        limits: [Interval<f64>; 2],
        last: [f64; 2],
        certify: bool,
        evaluations: Cell<usize>,
    }

    impl StageBounds<f64> for Windows<'_> {
        fn bounds(&self, stage: usize, xi: &Twist<f64>) -> [Interval<f64>; 2] {
            self.evaluations.set(self.evaluations.get() + 1);
            core::array::from_fn(|c| {
                let reach = 0.2 * (stage + 1) as f64;
                let window = Interval {
                    lo: self.limits[c].lo.max(self.last[c] - reach),
                    hi: self.limits[c].hi.min(self.last[c] + reach),
                };
                self.features[c].reachable(xi, &window)
            })
        }

        fn state_lipschitz(&self) -> Option<[[f64; 2]; 2]> {
            let l = [0, 1].map(|c| self.features[c].state_lipschitz());
            if self.certify {
                Some([l[0]?, l[1]?])
            } else {
                None
            }
        }
    }

    /// Skipping the last evaluation of a stage's bounds where the Lipschitz
    /// bound certifies them changes nothing: with the shipped model file's
    /// networks, a closed loop settling onto a line gives the very
    /// plans and infos that evaluating every stage gives, with fewer
    /// evaluations.
    #[test]
    fn certified_stages_plan_as_evaluated_ones() {
        let file = ModelFile::<f64>::decode(MODEL_FILE).expect("the preset file decodes");
        let [_, learned]: [CandidateModel<f64>; 2] =
            file.candidates().expect("two").expect("valid");
        let limits = file.command_limits();
        let path = Path::<f64, 4>::new(&[[0.0, 0.0], [60.0, 0.0]]).expect("path");
        let mut smpc = [0, 1].map(|_| Smpc30::<f64>::new(SmpcConfig::default()).expect("config"));
        // Settling onto the line at speed (few bounds active), and turning
        // onto it from rest (bounds active, features clamped).
        let starts = [
            (
                Pose {
                    x: 0.0,
                    y: 0.1,
                    theta: -0.05,
                },
                Twist { v: 0.8, omega: 0.0 },
            ),
            (
                Pose {
                    x: 0.0,
                    y: 0.4,
                    theta: -0.3,
                },
                Twist::default(),
            ),
        ];
        let mut evaluations = [0; 2];
        for (pose, twist) in starts {
            let mut state = State { pose, twist };
            let (mut last, mut progress) = ([twist.v, twist.omega], 0.0);
            for s in &mut smpc {
                s.reset();
            }
            for _ in 0..40 {
                let mut plans = Vec::new();
                for (k, s) in smpc.iter_mut().enumerate() {
                    let windows = Windows {
                        features: &learned.features,
                        limits,
                        last,
                        certify: k == 1,
                        evaluations: Cell::new(0),
                    };
                    let start = windows.bounds(0, &state.twist);
                    let input = SmpcInput {
                        state,
                        covariance: StateCovariance::identity() * 1e-4,
                        previous_rate: [0.0; 2],
                        channels: [&learned.online[0], &learned.online[1]],
                        feature_bounds: start,
                        stage_bounds: Some(&windows),
                        progress,
                    };
                    let info = s.solve(&path, &input).expect("solved");
                    evaluations[k] += windows.evaluations.get();
                    plans.push((info, *s.plan().expect("plan")));
                }
                assert_eq!(plans[0], plans[1]);
                let plan = plans[0].1;
                for (c, l) in last.iter_mut().enumerate() {
                    let a = plan.features[c][0];
                    *l = learned.features[c]
                        .command(&state.twist, a, &limits[c])
                        .command;
                }
                state = plan.states[0];
                progress = plan.progress[0];
            }
        }
        assert!(
            evaluations[1] < evaluations[0],
            "nothing certified: {evaluations:?}"
        );
    }
}
