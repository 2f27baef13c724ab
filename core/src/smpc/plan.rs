//! The plan between samples: reading it and its age, ageing it over a
//! skipped sample, forgetting it, keeping a solve's result, the warm start
//! (the plan shifted by its age, the QP's working set with it) and, at a
//! model switch, the plan re-expressed in the other model's features.

use super::bounds::warm_bound;
use super::interface::{Plan, SmpcInput};
use super::workspace::Smpc;
use crate::dynamics::{ChannelLinear, Unicycle};
use crate::qp::Activity;
use crate::{Channel, Scalar};

impl<T: Scalar, const H: usize, const Z: usize, const C: usize> Smpc<T, H, Z, C> {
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

    /// Shifted previous plan, or features that hold the current velocities.
    /// The QP's working set moves along with the plan: constraint `k` of
    /// step `i + 1` last sample is constraint `k` of step `i` now.
    pub(super) fn initial_guess(&mut self, model: &Unicycle<T>, input: &SmpcInput<'_, T>) {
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
            // Not the lateral rows, though: they are re-linearised about
            // each sample's guess, and their shifted activity is a poor
            // guess (on the test course a fifth more iterations than
            // without, and more than a cold start; docs/DECISIONS.md).
            ws.rows
                .iter_mut()
                .take(H)
                .for_each(|a| *a = Activity::Inactive);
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

    pub(super) fn store_plan(&mut self) {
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
