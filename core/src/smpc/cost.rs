//! The true (nonlinear) cost of a feature plan, eq. 24–25, as the line
//! search prices its candidates: the mean rollout through the unicycle and
//! the channel models, projected on the path; contouring, lag and heading
//! error, speed and turn-rate error against the path's reference,
//! acceleration and jerk by finite differences; plus the exact `ℓ1` penalty
//! of the tightened constraints.

use nalgebra::SVector;

use super::interface::SmpcInput;
use super::workspace::{Rollout, Smpc};
use crate::dynamics::{ChannelLinear, Unicycle};
use crate::path::Path;
use crate::scalar::{fmax, wrap_angle};
use crate::Scalar;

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

impl<T: Scalar, const H: usize, const Z: usize, const C: usize> Smpc<T, H, Z, C> {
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

    /// Mean rollout of features `z` with its projection on the path.
    pub(super) fn rollout<const P: usize>(
        &self,
        model: &Unicycle<T>,
        path: &Path<T, P>,
        input: &SmpcInput<'_, T>,
        z: &impl core::ops::Index<usize, Output = T>,
        out: &mut Rollout<T, H>,
    ) {
        let mut s = input.state;
        let mut hint = input.progress;
        let mut near = None;
        for i in 0..H {
            s = model.step(&s, [z[i], z[H + i]]);
            out.states[i] = s;
            let (p, segment) = path.nearest(
                [s.pose.x, s.pose.y],
                hint,
                self.config.progress_window,
                near,
            );
            hint = p.s;
            near = Some(segment);
            out.progress[i] = p.s;
            out.contouring[i] = p.contouring;
            out.normal[i] = p.normal;
            out.lag[i] = p.lag;
            out.lag_gradient[i] = p.d_lag_dp;
            out.path_heading[i] = p.point.heading;
            let k = p.point.curvature;
            out.heading_gradient[i] = [k * p.d_progress_dp[0], k * p.d_progress_dp[1]];
            let v_ref = self
                .config
                .speed_profile
                .speed_ref_near(path, p.s, k, segment);
            out.speed_ref[i] = v_ref;
            out.turn_ref[i] = v_ref * p.point.curvature;
        }
    }

    /// True cost of a rollout (eq. 24–25) plus the exact penalty of the
    /// tightened constraints, with the current uncertainty.
    pub(super) fn merit(&self, r: &Rollout<T, H>, input: &SmpcInput<'_, T>) -> T {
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

    pub(super) fn total_violation(&self, r: &Rollout<T, H>) -> T {
        let mut v = T::ZERO;
        for i in 0..H {
            let s = r.states[i];
            for (k, value) in [r.contouring[i], s.twist.v, s.twist.omega]
                .into_iter()
                .enumerate()
            {
                let (lo, hi) = self.tightened(k, i);
                v += fmax(value - hi, T::ZERO) + fmax(lo - value, T::ZERO);
            }
        }
        v
    }

    pub(super) fn max_violation(&self, r: &Rollout<T, H>) -> T {
        let l = &self.config.limits;
        let mut v = T::ZERO;
        for i in 0..H {
            let s = r.states[i];
            v = fmax(v, r.contouring[i].abs() - l.lateral);
            v = v.max(s.twist.v - l.speed.hi).max(l.speed.lo - s.twist.v);
            v = v
                .max(s.twist.omega - l.turn_rate.hi)
                .max(l.turn_rate.lo - s.twist.omega);
        }
        v
    }
}
