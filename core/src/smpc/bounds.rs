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
    /// they only keep the plan within them. Since the bounds were
    /// evaluated, the guess has been clamped into them (by at most
    /// `clamped` per channel, and only where a feature now lies on a bound)
    /// and moved by `t` times the QP's step, so a stage whose features lie
    /// further inside its bounds than the velocity's change can move them
    /// keeps them, unevaluated: the bounds it would compute hold the
    /// features anyway.
    Last {
        /// The line search's accepted step length.
        t: T,
        /// What the call before returned: the largest clamp per channel.
        clamped: [T; 2],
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
    /// within the bounds (its merit does not price them). Returns the
    /// largest move of a feature per channel (`T::MAX` for a move that is
    /// not finite).
    pub(super) fn update_bounds<const P: usize>(
        &mut self,
        model: &Unicycle<T>,
        path: &Path<T, P>,
        input: &SmpcInput<'_, T>,
        call: BoundsCall<T>,
    ) -> [T; 2] {
        let valid = |b: &Interval<T>| b.lo.finite() && b.hi.finite() && b.lo <= b.hi;
        let first = if call == BoundsCall::First { 0 } else { 1 };
        // How far each stage's starting velocity can have moved since the
        // last evaluation, `[v, ω]` (the last call only; the velocities
        // follow the features linearly, whatever the pose).
        let lipschitz = match call {
            BoundsCall::Last { .. } => input.stage_bounds.and_then(|sb| sb.state_lipschitz()),
            _ => None,
        };
        let (t, clamped) = match call {
            BoundsCall::Last { t, clamped } => (t, clamped),
            _ => (T::ZERO, [T::ZERO; 2]),
        };
        let rounding = T::of(16.0) * T::EPSILON;
        let alpha = model.channels.map(|ch| ch.discrete(model.dt));
        let mut moved_by = [T::ZERO; 2];
        for i in first..H {
            if let (Some(l), Some(previous)) = (lipschitz, i.checked_sub(1)) {
                let step = self.qp.solution();
                for (c, (d, (a, b))) in moved_by.iter_mut().zip(alpha).enumerate() {
                    let k = c * H + previous;
                    let dz = t * step[k];
                    // A clamped feature was left on a bound: the feature
                    // before this pass's step lies there within rounding.
                    let before = self.z[k] - dz;
                    let ends = self.bounds[previous][c];
                    let near = rounding
                        * fmax(T::ONE, fmax(before.abs(), ends.lo.abs().max(ends.hi.abs())));
                    let on_bound =
                        (before - ends.lo).abs() <= near || (before - ends.hi).abs() <= near;
                    let clamp = if on_bound { clamped[c] } else { T::ZERO };
                    *d = a.abs() * *d + b.abs() * (dz.abs() + clamp);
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
        let mut largest = [T::ZERO; 2];
        for (c, m) in largest.iter_mut().enumerate() {
            for i in 0..H {
                let k = c * H + i;
                let inside = self.bounds[i][c].clamp(self.z[k]);
                if inside != self.z[k] {
                    moved = true;
                    let by = (inside - self.z[k]).abs();
                    *m = if by.finite() { fmax(*m, by) } else { T::MAX };
                }
                self.z[k] = inside;
            }
        }
        if moved {
            let z = self.z;
            let mut r = Rollout::default();
            self.rollout(model, path, input, &z, &mut r);
            self.guess = r;
        }
        largest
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
    /// networks, a closed loop turning onto a line from rest gives the very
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
        let mut state = State {
            pose: Pose {
                x: 0.0,
                y: 0.4,
                theta: -0.3,
            },
            twist: Twist::default(),
        };
        let (mut last, mut progress) = ([0.0; 2], 0.0);
        let mut evaluations = [0; 2];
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
        assert!(state.twist.v > 0.5, "never got going: {:?}", state.twist);
        assert!(
            evaluations[1] < evaluations[0],
            "nothing certified: {evaluations:?}"
        );
    }
}
