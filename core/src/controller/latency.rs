//! Where the robot will be when the next command takes effect: the
//! measurement carried through the commands already sent but not yet
//! acting ([`ControllerConfig::command_latency`]).
//!
//! [`ControllerConfig::command_latency`]: super::config::ControllerConfig::command_latency

use nalgebra::SVector;

use super::learning::channel_models;
use crate::candidate::CandidateRef;
use crate::dynamics::{StateCovariance, Unicycle};
use crate::input_feature::InputFeatureModel;
use crate::{Channel, Scalar, State};

/// Where the SMPC starts: the state, the rate `[v', ω']` and the state's
/// covariance.
pub(super) type Start<T> = (State<T>, [T; 2], StateCovariance<T>);

/// `measured` (the measured state, the last transition's rate and the
/// measurement covariance) carried through the `pending` commands, newest
/// first, with `cand` (the SMPC's own [`Unicycle`] model: its mean, and
/// the covariance grown by each step's predictive variance), and the last
/// of those samples' rates: where the robot will be, how sure that is, and
/// how it will be accelerating, when the next command takes effect.
/// `measured` itself with nothing pending or when the prediction is not
/// finite.
pub(super) fn through_latency<T: Scalar>(
    cand: &CandidateRef<'_, T>,
    dt: T,
    pending: &[[T; 2]],
    measured: Start<T>,
) -> Start<T> {
    let model = Unicycle {
        dt,
        channels: channel_models(cand),
    };
    let (mut state, mut rate, mut covariance) = measured;
    for pending in pending.iter().rev() {
        let a = core::array::from_fn(|c: usize| cand.features[c].feature(&state.twist, pending[c]));
        let next = model.step(&state, a);
        if !(next.twist.v.finite() && next.twist.omega.finite() && next.pose.x.finite()) {
            return measured;
        }
        let noise = core::array::from_fn(|c: usize| {
            let phi = SVector::<T, 2>::new(a[c], state.twist.get(Channel::ALL[c]));
            cand.online[c].predict(&phi).variance
        });
        model.propagate_covariance(&state, &mut covariance, noise);
        rate = core::array::from_fn(|c: usize| {
            model.channels[c].rate(state.twist.get(Channel::ALL[c]), a[c])
        });
        state = next;
    }
    if !covariance.iter().all(|x| x.finite()) {
        return measured;
    }
    (state, rate, covariance)
}
