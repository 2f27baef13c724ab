//! The online model update: every transition is scored by every
//! candidate's predictive density and then learned by every candidate that
//! adapts, active or not (Sec. III-B), its regressors evaluated at the
//! candidate's velocity estimate ([`super::estimate`]).

use nalgebra::SVector;

use super::estimate::Estimate;
use crate::blr::Predictive;
use crate::candidate::{CandidatePool, CandidateRef};
use crate::dynamics::ChannelLinear;
use crate::input_feature::InputFeatureModel;
use crate::{Channel, Scalar, State, Twist};

/// The start of the transition the online models learn next: the last
/// usable measurement's velocity and the command that acts after it.
#[derive(Debug, Clone, Copy)]
pub(super) struct Previous<T> {
    pub(super) twist: Twist<T>,
    pub(super) command: [T; 2],
}

/// A transition as the candidates saw it.
#[derive(Debug, Clone, Copy)]
pub(super) struct Transition<T, const M: usize> {
    /// The observed rate `(ξ_k − ξ_{k−1})/dt` per channel.
    pub(super) rate: [T; 2],
    /// Each candidate's log predictive density of it.
    pub(super) log_likelihood: [T; M],
    /// Each candidate's regressors `[ξ'^f, ξ]` per channel.
    pub(super) regressors: [[SVector<T, 2>; 2]; M],
    /// Each candidate's regressors at the measured state, where the
    /// selection scores it.
    pub(super) measured_regressors: [[SVector<T, 2>; 2]; M],
}

/// How a transition is learned: the settings of
/// [`ControllerConfig`](super::ControllerConfig) the update reads.
#[derive(Debug, Clone, Copy)]
pub(super) struct LearnSettings<T> {
    pub(super) dt: T,
    pub(super) innovation_clip: T,
    pub(super) estimate_gain: T,
    pub(super) outlier_gate: T,
    /// Measurement standard deviations of `[v, ω]`.
    pub(super) velocity_std: [T; 2],
}

/// Scores the transition from `prev` to `measured` under every candidate
/// and lets every adapting candidate learn it, its regressors at the
/// candidate's velocity estimate and its rate clipped to `innovation_clip`
/// predictive standard deviations; then moves each estimate on to
/// `measured`.
pub(super) fn learn<T: Scalar, const M: usize, const L: usize>(
    candidates: &mut CandidatePool<T, M, L>,
    estimates: &mut [Estimate<T>; M],
    prev: &Previous<T>,
    measured: &State<T>,
    settings: &LearnSettings<T>,
) -> Transition<T, M> {
    let dt = settings.dt;
    let rate = [
        (measured.twist.v - prev.twist.v) / dt,
        (measured.twist.omega - prev.twist.omega) / dt,
    ];
    let mut log_likelihood = [T::ZERO; M];
    let mut regressors = [[SVector::<T, 2>::zeros(); 2]; M];
    let mut measured_regressors = [[SVector::<T, 2>::zeros(); 2]; M];
    for (j, (cand, estimate)) in candidates.iter_mut().zip(estimates.iter_mut()).enumerate() {
        // Predicted before this sample is learned, so that the next
        // transition's regressors hold none of this sample's noise.
        let prediction = estimate.predict(
            &cand.features,
            cand.online,
            &prev.command,
            dt,
            &measured.twist,
        );
        let outliers = Estimate::outliers(
            &prediction,
            &measured.twist,
            settings.outlier_gate,
            settings.velocity_std,
        );
        for ch in Channel::ALL {
            let c = ch.index();
            // Only a state-dependent feature learns at the estimate: the
            // identity pair's command regressor holds no noise, and its
            // linear model, wrong on a real drive, predicts worse than the
            // measurement measures (docs/DECISIONS.md).
            let at_estimate = cand.features[c].depends_on_state();
            let gain = if at_estimate {
                settings.estimate_gain
            } else {
                T::ZERO
            };
            let from = estimate.regressor_state(&prev.twist, gain);
            let f = cand.features[c].feature(&from, prev.command[c]);
            let phi = SVector::<T, 2>::new(f, from.get(ch));
            regressors[j][c] = phi;
            let predictive = cand.online[c].predict(&phi);
            // Selection scores every candidate alike, at the measured
            // state, as the paper's eq. 17 does.
            let f_measured = cand.features[c].feature(&prev.twist, prev.command[c]);
            let phi_measured = SVector::<T, 2>::new(f_measured, prev.twist.get(ch));
            measured_regressors[j][c] = phi_measured;
            log_likelihood[j] += if phi_measured == phi {
                predictive.log_density(rate[c])
            } else {
                cand.online[c].predict(&phi_measured).log_density(rate[c])
            };
            let gated = at_estimate && estimate.skips(outliers, ch);
            if cand.adapt && !gated {
                let y = clip_innovation(&predictive, rate[c], settings.innovation_clip);
                // A rejected (non-finite) sample leaves the model as it was.
                let _ = cand.online[c].update(&phi, y);
            }
        }
        estimate.correct(
            prediction,
            &measured.twist,
            settings.estimate_gain,
            outliers,
        );
    }
    Transition {
        rate,
        log_likelihood,
        regressors,
        measured_regressors,
    }
}

/// The transition's rate as `cand`'s online models explain it from its
/// `regressors` (the observed `rate` where that is not finite): what the
/// first jerk term starts from. 2 cm/s of speed noise at 10 Hz is
/// ~0.3 m/s² on `Δv/dt`, which the jerk weight would otherwise chase from
/// sample to sample.
pub(super) fn explained_rate<T: Scalar>(
    cand: &CandidateRef<'_, T>,
    regressors: &[SVector<T, 2>; 2],
    rate: &[T; 2],
) -> [T; 2] {
    core::array::from_fn(|c| {
        let estimate = cand.online[c].weights().dot(&regressors[c]);
        if estimate.finite() {
            estimate
        } else {
            rate[c]
        }
    })
}

/// `cand`'s online models as the linear channel models of the dynamics.
pub(super) fn channel_models<T: Scalar>(cand: &CandidateRef<'_, T>) -> [ChannelLinear<T>; 2] {
    core::array::from_fn(|c: usize| ChannelLinear::from_weights(cand.online[c].weights()))
}

/// `y` clipped to `clip` predictive standard deviations around the
/// prediction `p` (`y` itself for `clip = 0` or a prediction that is not
/// finite).
fn clip_innovation<T: Scalar>(p: &Predictive<T>, y: T, clip: T) -> T {
    if clip <= T::ZERO {
        return y;
    }
    let bound = clip * crate::scalar::sqrt(p.variance);
    if !(p.mean.finite() && bound.finite()) {
        return y;
    }
    y.max(p.mean - bound).min(p.mean + bound)
}

/// Anchors every adapting candidate's online models at their posterior
/// with `strength`. A model whose `P` cannot be inverted stays unanchored:
/// it still learns, with plain forgetting.
pub(super) fn anchor<T: Scalar, const M: usize, const L: usize>(
    candidates: &mut CandidatePool<T, M, L>,
    strength: T,
) {
    for cand in candidates.iter_mut().filter(|c| c.adapt) {
        for online in cand.online.iter_mut() {
            let _ = online.anchor_at_posterior(strength);
        }
    }
}
