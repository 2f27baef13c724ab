//! The dynamics model inside the SMPC: the unicycle kinematics `h` (paper
//! eq. 18) and, per channel, the model that is linear in the input feature
//! (eq. 19), discretised with Euler's method; mean and covariance
//! propagation by linearisation (Sec. III-A4).
//!
//! With the online model's posterior mean weights `w = [w_f, w_ξ]` a channel
//! steps as `ξ⁺ = ξ + dt·(w_f·a + w_ξ·ξ)`, i.e. `ξ⁺ = α ξ + β a` with
//! `α = 1 + dt·w_ξ` and `β = dt·w_f`: exactly linear in the input feature
//! `a`, which is why the SMPC can optimise `a` without ever evaluating a
//! network. Only the kinematics need linearising.
//!
//! The state vector order used by every Jacobian here is
//! `[x, y, θ, v, ω]`.
//!
//! ```
//! use infeat::dynamics::{ChannelLinear, Unicycle};
//! use infeat::{Pose, State, Twist};
//!
//! let model = Unicycle {
//!     dt: 0.1f64,
//!     channels: [ChannelLinear::new(1.0, -1.0), ChannelLinear::new(1.0, -1.0)],
//! };
//! let s = State { pose: Pose::default(), twist: Twist { v: 1.0, omega: 0.0 } };
//! // A feature equal to the speed keeps the speed constant: v' = a − v = 0.
//! let next = model.step(&s, [1.0, 0.0]);
//! assert!((next.twist.v - 1.0).abs() < 1e-12);
//! assert!((next.pose.x - 0.1).abs() < 1e-12);
//! ```

use nalgebra::{SMatrix, SVector};

use crate::scalar::{cos, sin};
use crate::{Pose, Scalar, State, Twist};

/// Length of the state vector `[x, y, θ, v, ω]`.
pub const STATE_DIM: usize = 5;

/// State covariance in the order `[x, y, θ, v, ω]`.
pub type StateCovariance<T> = SMatrix<T, STATE_DIM, STATE_DIM>;

/// Length of the weight vector of both channels,
/// `[w_f,v, w_ξ,v, w_f,ω, w_ξ,ω]` (each channel in its online model's
/// regressor order `φ = [a, ξ]`).
pub const WEIGHT_DIM: usize = 4;

/// Joint covariance of the state and the channel weights, in blocks: the
/// augmented vector is `[x, y, θ, v, ω, w_f,v, w_ξ,v, w_f,ω, w_ξ,ω]`.
///
/// The weights are uncertain but constant over the horizon, so an error in
/// them is the same error at every step: it must be carried along with the
/// state ([`Unicycle::propagate_joint`]) rather than added afresh at each
/// step as independent noise, which would let it average out.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointCovariance<T: Scalar> {
    /// Covariance of the state.
    pub state: StateCovariance<T>,
    /// Cross covariance of the state (rows) and the weights (columns).
    pub state_weights: SMatrix<T, STATE_DIM, WEIGHT_DIM>,
    /// Covariance of the weights (block diagonal for independent channels);
    /// unchanged by the propagation.
    pub weights: SMatrix<T, WEIGHT_DIM, WEIGHT_DIM>,
}

impl<T: Scalar> JointCovariance<T> {
    /// State covariance `state`, weights uncorrelated with it, with
    /// covariance `wv` (speed channel) and `ww` (turn-rate channel), e.g.
    /// [`crate::blr::RecursiveBlr::weight_covariance`] of each.
    pub fn new(state: StateCovariance<T>, wv: &SMatrix<T, 2, 2>, ww: &SMatrix<T, 2, 2>) -> Self {
        let mut weights = SMatrix::<T, WEIGHT_DIM, WEIGHT_DIM>::zeros();
        weights.fixed_view_mut::<2, 2>(0, 0).copy_from(wv);
        weights.fixed_view_mut::<2, 2>(2, 2).copy_from(ww);
        Self {
            state,
            state_weights: SMatrix::zeros(),
            weights,
        }
    }
}

impl<T: Scalar> JointCovariance<T> {
    /// All zero, usable in a `const` context.
    pub const fn zeroed() -> Self {
        Self {
            state: crate::scalar::zeros(),
            state_weights: crate::scalar::zeros(),
            weights: crate::scalar::zeros(),
        }
    }
}

impl<T: Scalar> Default for JointCovariance<T> {
    fn default() -> Self {
        Self::zeroed()
    }
}

/// One channel's continuous-time model `ξ' = w_f·a + w_ξ·ξ` (eq. 19 without
/// the noise term), with the online model's posterior mean weights.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ChannelLinear<T> {
    /// Weight of the input feature, `w_f`.
    pub w_feature: T,
    /// Weight of the channel's own state, `w_ξ`.
    pub w_state: T,
}

impl<T: Scalar> ChannelLinear<T> {
    /// `ξ' = w_feature·a + w_state·ξ`.
    pub fn new(w_feature: T, w_state: T) -> Self {
        Self { w_feature, w_state }
    }

    /// The weights as the regressor order of the online model, `[w_f, w_ξ]`.
    pub fn from_weights(w: &SVector<T, 2>) -> Self {
        Self::new(w[0], w[1])
    }

    /// `(α, β)` of the discrete step `ξ⁺ = α ξ + β a` at sample time `dt`.
    #[inline]
    pub fn discrete(&self, dt: T) -> (T, T) {
        (T::ONE + dt * self.w_state, dt * self.w_feature)
    }

    /// The time derivative `ξ'` for feature `a` at `ξ`.
    #[inline]
    pub fn rate(&self, xi: T, a: T) -> T {
        self.w_feature * a + self.w_state * xi
    }

    /// The feature that holds `ξ` where it is (`ξ' = 0`), if the feature
    /// weight is not negligible.
    pub fn holding_feature(&self, xi: T) -> Option<T> {
        self.feature_for_rate(xi, T::ZERO)
    }

    /// The feature that gives the rate `rate` at `ξ`, if the feature weight
    /// is not negligible: the inverse of [`ChannelLinear::rate`].
    pub fn feature_for_rate(&self, xi: T, rate: T) -> Option<T> {
        (self.w_feature.abs() > T::EPSILON).then(|| (rate - self.w_state * xi) / self.w_feature)
    }
}

/// Euler-discretised unicycle with one linear-in-feature model per channel.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Unicycle<T> {
    /// Sample time, s.
    pub dt: T,
    /// Speed and turn-rate channel models, in [`crate::Channel`] order.
    pub channels: [ChannelLinear<T>; 2],
}

impl<T: Scalar> Unicycle<T> {
    /// Mean one-step prediction for input features `a = [a_v, a_ω]`.
    pub fn step(&self, s: &State<T>, a: [T; 2]) -> State<T> {
        let dt = self.dt;
        let Pose { x, y, theta } = s.pose;
        let Twist { v, omega } = s.twist;
        State {
            pose: Pose {
                x: x + dt * v * cos(theta),
                y: y + dt * v * sin(theta),
                theta: theta + dt * omega,
            },
            twist: Twist {
                v: v + dt * self.channels[0].rate(v, a[0]),
                omega: omega + dt * self.channels[1].rate(omega, a[1]),
            },
        }
    }

    /// Jacobian of [`Unicycle::step`] with respect to the state.
    pub fn state_jacobian(&self, s: &State<T>) -> StateCovariance<T> {
        let dt = self.dt;
        let (c, sn) = (cos(s.pose.theta), sin(s.pose.theta));
        let v = s.twist.v;
        let mut j = StateCovariance::<T>::identity();
        j[(0, 2)] = -dt * v * sn;
        j[(0, 3)] = dt * c;
        j[(1, 2)] = dt * v * c;
        j[(1, 3)] = dt * sn;
        j[(2, 4)] = dt;
        j[(3, 3)] = self.channels[0].discrete(dt).0;
        j[(4, 4)] = self.channels[1].discrete(dt).0;
        j
    }

    /// Jacobian of [`Unicycle::step`] with respect to the features
    /// (constant: the model is linear in them).
    pub fn feature_jacobian(&self) -> SMatrix<T, STATE_DIM, 2> {
        let mut j = SMatrix::<T, STATE_DIM, 2>::zeros();
        j[(3, 0)] = self.channels[0].discrete(self.dt).1;
        j[(4, 1)] = self.channels[1].discrete(self.dt).1;
        j
    }

    /// The entries of the state Jacobian `A` (see `state_jacobian`) that are
    /// not those of the identity, for the written-out covariance products.
    fn sparse_jacobian(&self, s: &State<T>) -> SparseJacobian<T> {
        let dt = self.dt;
        let (c, sn) = (cos(s.pose.theta), sin(s.pose.theta));
        let v = s.twist.v;
        SparseJacobian {
            a02: -dt * v * sn,
            a03: dt * c,
            a12: dt * v * c,
            a13: dt * sn,
            av: self.channels[0].discrete(dt).0,
            aw: self.channels[1].discrete(dt).0,
        }
    }

    /// Covariance after one step, linearised about `s`: `A Σ Aᵀ + Q` where
    /// `Q` holds the channels' one-step predictive variances of `ξ'`
    /// (`noise = [var v', var ω']`) scaled by `dt²`.
    pub fn propagate_covariance(&self, s: &State<T>, cov: &mut StateCovariance<T>, noise: [T; 2]) {
        // `A` is the identity but for seven entries (see `state_jacobian`),
        // so `A Σ Aᵀ` is written out: a sixth of the flops of two dense
        // 5×5 products, and this runs 3·H times per sample.
        self.propagate_covariance_along(&self.sparse_jacobian(s), cov, noise);
    }

    /// [`Unicycle::propagate_covariance`] with the Jacobian at the state
    /// already taken (its sine and cosine are a third of a stage's
    /// propagation on the microcontroller).
    fn propagate_covariance_along(
        &self,
        jac: &SparseJacobian<T>,
        cov: &mut StateCovariance<T>,
        noise: [T; 2],
    ) {
        let dt = self.dt;
        let SparseJacobian {
            a02,
            a03,
            a12,
            a13,
            av,
            aw,
        } = *jac;
        // B = A Σ, row by row; built whole, not zeroed and then written.
        let col = |i: usize, j: usize| cov[(i, j)];
        let b: [[T; STATE_DIM]; STATE_DIM] = [
            core::array::from_fn(|j| col(0, j) + a02 * col(2, j) + a03 * col(3, j)),
            core::array::from_fn(|j| col(1, j) + a12 * col(2, j) + a13 * col(3, j)),
            core::array::from_fn(|j| col(2, j) + dt * col(4, j)),
            core::array::from_fn(|j| av * col(3, j)),
            core::array::from_fn(|j| aw * col(4, j)),
        ];
        // Σ' = B Aᵀ, column by column.
        for (i, row) in b.iter().enumerate() {
            cov[(i, 0)] = row[0] + a02 * row[2] + a03 * row[3];
            cov[(i, 1)] = row[1] + a12 * row[2] + a13 * row[3];
            cov[(i, 2)] = row[2] + dt * row[4];
            cov[(i, 3)] = av * row[3];
            cov[(i, 4)] = aw * row[4];
        }
        let dt2 = dt * dt;
        cov[(3, 3)] += dt2 * noise[0];
        cov[(4, 4)] += dt2 * noise[1];
        // Rounding makes `A Σ Aᵀ` drift off symmetry over a long horizon.
        for r in 0..STATE_DIM {
            for c in 0..r {
                let m = (cov[(r, c)] + cov[(c, r)]) * T::of(0.5);
                cov[(r, c)] = m;
                cov[(c, r)] = m;
            }
        }
    }
}

impl<T: Scalar> Unicycle<T> {
    /// Jacobian of [`Unicycle::step`] from `s` with features `a` with
    /// respect to the weights `[w_f,v, w_ξ,v, w_f,ω, w_ξ,ω]`: row `v` is
    /// `dt·[a_v, v]`, row `ω` is `dt·[a_ω, ω]` (`dt·φᵀ` of each channel).
    pub fn weight_jacobian(&self, s: &State<T>, a: [T; 2]) -> SMatrix<T, STATE_DIM, WEIGHT_DIM> {
        let dt = self.dt;
        let mut j = SMatrix::<T, STATE_DIM, WEIGHT_DIM>::zeros();
        j[(3, 0)] = dt * a[0];
        j[(3, 1)] = dt * s.twist.v;
        j[(4, 2)] = dt * a[1];
        j[(4, 3)] = dt * s.twist.omega;
        j
    }

    /// Joint covariance of state and weights after one step from `s` with
    /// features `a`, linearised about `s` and the mean weights: with
    /// `A` = [`Unicycle::state_jacobian`], `B` = [`Unicycle::weight_jacobian`]
    /// and `W` the (constant) weight covariance,
    ///
    /// ```text
    /// Σ_ss ← A Σ_ss Aᵀ + A Σ_sw Bᵀ + B Σ_swᵀ Aᵀ + B W Bᵀ + Q,
    /// Σ_sw ← A Σ_sw + B W,
    /// ```
    ///
    /// the blocks of `Ā Σ Āᵀ + Q` for the augmented `Ā = [[A, B], [0, I]]`.
    /// `Q` is `dt²·noise` on `v` and `ω`, where `noise` is the variance of
    /// the channels' additive noise alone (the NIG posterior's `b/(a − 1)`),
    /// without the weight part `φᵀPφ` of the one-step predictive variance:
    /// that part is `B W Bᵀ` here.
    pub fn propagate_joint(
        &self,
        s: &State<T>,
        a: [T; 2],
        cov: &mut JointCovariance<T>,
        noise: [T; 2],
    ) {
        let dt = self.dt;
        let jac = self.sparse_jacobian(s);
        let SparseJacobian {
            a02,
            a03,
            a12,
            a13,
            av,
            aw,
        } = jac;
        // A Σ_sw with the old cross block (A is the identity but for seven entries).
        let x = &mut cov.state_weights;
        for j in 0..WEIGHT_DIM {
            let (c0, c1, c2, c3, c4) = (x[(0, j)], x[(1, j)], x[(2, j)], x[(3, j)], x[(4, j)]);
            x[(0, j)] = c0 + a02 * c2 + a03 * c3;
            x[(1, j)] = c1 + a12 * c2 + a13 * c3;
            x[(2, j)] = c2 + dt * c4;
            x[(3, j)] = av * c3;
            x[(4, j)] = aw * c4;
        }
        self.propagate_covariance_along(&jac, &mut cov.state, noise);
        // B's two non-zero rows, one channel's 2-block each.
        let bv = [dt * a[0], dt * s.twist.v];
        let bw = [dt * a[1], dt * s.twist.omega];
        // A Σ_sw Bᵀ has columns v and ω only; add it and its transpose.
        for i in 0..STATE_DIM {
            let mv = x[(i, 0)] * bv[0] + x[(i, 1)] * bv[1];
            let mw = x[(i, 2)] * bw[0] + x[(i, 3)] * bw[1];
            cov.state[(i, 3)] += mv;
            cov.state[(3, i)] += mv;
            cov.state[(i, 4)] += mw;
            cov.state[(4, i)] += mw;
        }
        // B W Bᵀ, and B W into the cross block.
        let w = &cov.weights;
        let mut bw_rows = [[T::ZERO; WEIGHT_DIM]; 2];
        for j in 0..WEIGHT_DIM {
            bw_rows[0][j] = bv[0] * w[(0, j)] + bv[1] * w[(1, j)];
            bw_rows[1][j] = bw[0] * w[(2, j)] + bw[1] * w[(3, j)];
        }
        let vv = bw_rows[0][0] * bv[0] + bw_rows[0][1] * bv[1];
        let vw = bw_rows[0][2] * bw[0] + bw_rows[0][3] * bw[1];
        let ww = bw_rows[1][2] * bw[0] + bw_rows[1][3] * bw[1];
        cov.state[(3, 3)] += vv;
        cov.state[(4, 4)] += ww;
        cov.state[(3, 4)] += vw;
        cov.state[(4, 3)] += vw;
        for j in 0..WEIGHT_DIM {
            x[(3, j)] += bw_rows[0][j];
            x[(4, j)] += bw_rows[1][j];
        }
    }
}

/// The state as the vector `[x, y, θ, v, ω]`.
pub fn state_vector<T: Scalar>(s: &State<T>) -> SVector<T, STATE_DIM> {
    SVector::<T, STATE_DIM>::from([s.pose.x, s.pose.y, s.pose.theta, s.twist.v, s.twist.omega])
}

/// The state from the vector `[x, y, θ, v, ω]`.
pub fn state_from_vector<T: Scalar>(v: &SVector<T, STATE_DIM>) -> State<T> {
    State {
        pose: Pose {
            x: v[0],
            y: v[1],
            theta: v[2],
        },
        twist: Twist {
            v: v[3],
            omega: v[4],
        },
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn written_out_propagation_equals_the_dense_products() {
        let m = Unicycle {
            dt: 0.1,
            channels: [ChannelLinear::new(1.7, -1.2), ChannelLinear::new(2.5, -3.1)],
        };
        let s = State {
            pose: Pose {
                x: 1.0,
                y: -2.0,
                theta: 0.7,
            },
            twist: Twist {
                v: 1.3,
                omega: -0.4,
            },
        };
        let l = SMatrix::<f64, 5, 5>::from_fn(|r, c| {
            if c <= r {
                0.1 * (1 + r + 2 * c) as f64
            } else {
                0.0
            }
        });
        let mut cov = l * l.transpose();
        let a = m.state_jacobian(&s);
        let mut dense = a * cov * a.transpose();
        dense[(3, 3)] += 0.01 * 0.3;
        dense[(4, 4)] += 0.01 * 0.2;
        m.propagate_covariance(&s, &mut cov, [0.3, 0.2]);
        assert!((dense - cov).amax() < 1e-14, "{}", (dense - cov).amax());
    }
}

/// `∂x⁺/∂θ`, `∂x⁺/∂v`, `∂y⁺/∂θ`, `∂y⁺/∂v` and the channels' `∂ξ⁺/∂ξ`: the
/// entries of the unicycle's state Jacobian besides the identity's
/// (and `∂θ⁺/∂ω = dt`).
#[derive(Debug, Clone, Copy)]
struct SparseJacobian<T> {
    a02: T,
    a03: T,
    a12: T,
    a13: T,
    av: T,
    aw: T,
}
