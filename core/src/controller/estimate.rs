//! The learner's velocity estimate: where each transition the online models
//! learn starts from.
//!
//! A transition is learned as `y = (ξ_k − ξ_{k−1})/dt` against the
//! regressors `φ = [f(ξ_{k−1}, u), ξ_{k−1}]`. Evaluated at the *measured*
//! `ξ_{k−1}`, the regressors carry that sample's measurement noise `n`,
//! which the target carries too, as `−n/dt`: the two errors are correlated,
//! and least squares turns the correlation into a bias of the weights
//! (errors in variables), worst along the weakly excited direction of the
//! nearly collinear `[f, ξ]`. A localisation outlier in `ξ_{k−1}` is the
//! extreme case: the innovation clip bounds its target but not its
//! regressor, and one sample can swing a weight.
//!
//! So each candidate keeps its own estimate of the velocity, a fixed-gain
//! filter on its own online model: the regressors of the transition into
//! sample `k` are evaluated at the estimate's one-step *prediction* of
//! `ξ_{k−1}`, made before `ξ_{k−1}` was measured, which holds none of
//! `n_{k−1}` or `n_k`. The target stays the measured difference, whose
//! noise is then independent of the regressors. A measurement farther than
//! [`ControllerConfig::outlier_gate`] measurement standard deviations from
//! the estimate's prediction is an outlier: neither transition it belongs
//! to is learned, and the estimate keeps its prediction.
//!
//! [`ControllerConfig::outlier_gate`]: super::ControllerConfig::outlier_gate

use nalgebra::SVector;

use crate::blr::RecursiveBlr;
use crate::candidate::FeatureRef;
use crate::input_feature::InputFeatureModel;
use crate::{Channel, Scalar, Twist};

/// One candidate's velocity estimate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Estimate<T> {
    /// The estimate after the last measurement.
    filtered: Twist<T>,
    /// Its one-step prediction of the last measured sample, made before
    /// that sample was measured: where the next transition's regressors are
    /// evaluated.
    predicted: Twist<T>,
    /// Whether the last measurement of each channel was an outlier (then
    /// the transition out of it is not learned either).
    outlier: [bool; 2],
}

impl<T: Scalar> Estimate<T> {
    /// No estimate: the blank state of an unconfigured controller.
    pub(super) const ZERO: Self = Estimate {
        filtered: Twist {
            v: T::ZERO,
            omega: T::ZERO,
        },
        predicted: Twist {
            v: T::ZERO,
            omega: T::ZERO,
        },
        outlier: [false; 2],
    };

    /// A fresh estimate at a measurement (after a gap, or at the start).
    pub(super) fn at(measured: &Twist<T>) -> Self {
        Self {
            filtered: *measured,
            predicted: *measured,
            outlier: [false; 2],
        }
    }

    /// Where the regressors of the next transition are evaluated: the
    /// prediction (`gain > 0`), or the measurement itself (`gain = 0`, the
    /// paper's formulation).
    pub(super) fn regressor_state(&self, measured: &Twist<T>, gain: T) -> Twist<T> {
        if gain > T::ZERO {
            self.predicted
        } else {
            *measured
        }
    }

    /// Whether the transition from the last sample to a measurement that
    /// [`Estimate::observe`] judged an outlier (or out of one) is to be
    /// skipped.
    pub(super) fn skips(&self, now_outlier: [bool; 2], ch: Channel) -> bool {
        now_outlier[ch.index()] || self.outlier[ch.index()]
    }

    /// The estimate's prediction of the sample after the last one, under
    /// a candidate's pairs `features` and online models `online` and the
    /// command `command` that acted over the interval (per channel `ξ + dt·wᵀ[f(ξ, u), ξ]`; the measurement where
    /// that is not finite).
    pub(super) fn predict(
        &self,
        features: &[FeatureRef<'_, T>; 2],
        online: &[RecursiveBlr<T, 2>; 2],
        command: &[T; 2],
        dt: T,
        measured: &Twist<T>,
    ) -> Twist<T> {
        let xi = self.filtered;
        let channel = |ch: Channel| {
            let c = ch.index();
            let x = xi.get(ch);
            let f = features[c].feature(&xi, command[c]);
            let next = x + dt * online[c].weights().dot(&SVector::<T, 2>::new(f, x));
            if next.finite() {
                next
            } else {
                measured.get(ch)
            }
        };
        Twist {
            v: channel(Channel::Speed),
            omega: channel(Channel::TurnRate),
        }
    }

    /// Which channels of `measured` are outliers against `prediction`:
    /// farther than `gate` measurement standard deviations `std` from it
    /// (none for `gate = 0`).
    pub(super) fn outliers(
        prediction: &Twist<T>,
        measured: &Twist<T>,
        gate: T,
        std: [T; 2],
    ) -> [bool; 2] {
        core::array::from_fn(|c| {
            let ch = Channel::ALL[c];
            gate > T::ZERO && (measured.get(ch) - prediction.get(ch)).abs() > gate * std[c]
        })
    }

    /// Corrects `prediction` towards `measured` with `gain` (an outlier
    /// channel keeps its prediction) and remembers it as the start of the
    /// next transition.
    pub(super) fn correct(
        &mut self,
        prediction: Twist<T>,
        measured: &Twist<T>,
        gain: T,
        outlier: [bool; 2],
    ) {
        let channel = |ch: Channel| {
            let (p, m) = (prediction.get(ch), measured.get(ch));
            if outlier[ch.index()] || gain <= T::ZERO {
                // Gain 0 (the measured regressors) still tracks the
                // measurement, for the outlier test.
                if outlier[ch.index()] {
                    p
                } else {
                    m
                }
            } else {
                p + gain * (m - p)
            }
        };
        self.filtered = Twist {
            v: channel(Channel::Speed),
            omega: channel(Channel::TurnRate),
        };
        self.predicted = prediction;
        self.outlier = outlier;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_outlier_is_held_at_the_prediction() {
        let mut e = Estimate::<f64>::at(&Twist { v: 1.0, omega: 0.0 });
        let p = Twist {
            v: 1.0_f64,
            omega: 0.0,
        };
        let m = Twist {
            v: 1.5,
            omega: 0.01,
        };
        let out = Estimate::outliers(&p, &m, 5.0, [0.02, 0.02]);
        assert_eq!(out, [true, false]);
        e.correct(p, &m, 0.3, out);
        assert_eq!(e.filtered.v, 1.0);
        assert!((e.filtered.omega - 0.003).abs() < 1e-12);
        assert!(e.skips([false, false], Channel::Speed));
        assert!(!e.skips([false, false], Channel::TurnRate));
    }
}
