//! The SMPC's settings: the cost weights, the chance constraints' limits,
//! the configuration with its defaults and checks, and why a sample fails.

use crate::path::SpeedProfile;
use crate::qp::{QpSettings, QpStatus};
use crate::{Interval, Scalar};

/// Weights of the SMPC cost (eq. 24–25). All must be finite and `≥ 0`.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(deny_unknown_fields))]
pub struct CostWeights<T> {
    /// Contouring (lateral) error, 1/m².
    pub contouring: T,
    /// Lag (along-path) error, 1/m²: non-zero only where the projection of
    /// a planned position is pinned, above all past the end of the path
    /// (see the [module docs](crate::smpc)).
    pub lag: T,
    /// Heading error against the path tangent, 1/rad².
    pub heading: T,
    /// Speed error against the path's speed reference.
    pub speed: T,
    /// Turn-rate error against `v_ref·κ`.
    pub turn_rate: T,
    /// Acceleration `ξ'` of `[v, ω]` (`R_ξ'`, diagonal).
    pub accel: [T; 2],
    /// Jerk `ξ''` of `[v, ω]` (`R_ξ''`, diagonal).
    pub jerk: [T; 2],
    /// Multiplier of the state terms at the last horizon step (`ℓ_f`).
    pub terminal: T,
}

impl<T: Scalar> CostWeights<T> {
    /// The weights in the order of the configuration message
    /// (`docs/PROTOCOL.md`): contouring, lag, heading, speed, turn rate,
    /// acceleration `[v, ω]`, jerk `[v, ω]`, terminal.
    pub fn to_array(&self) -> [T; 10] {
        [
            self.contouring,
            self.lag,
            self.heading,
            self.speed,
            self.turn_rate,
            self.accel[0],
            self.accel[1],
            self.jerk[0],
            self.jerk[1],
            self.terminal,
        ]
    }

    /// The weights from [`CostWeights::to_array`]'s order.
    pub fn from_array(w: [T; 10]) -> Self {
        let [contouring, lag, heading, speed, turn_rate, a_v, a_w, j_v, j_w, terminal] = w;
        CostWeights {
            contouring,
            lag,
            heading,
            speed,
            turn_rate,
            accel: [a_v, a_w],
            jerk: [j_v, j_w],
            terminal,
        }
    }

    /// The same weights in another scalar type (rounded to it).
    pub fn cast<U: Scalar>(&self) -> CostWeights<U> {
        let c = |x: T| U::of(x.to_f64());
        CostWeights {
            contouring: c(self.contouring),
            lag: c(self.lag),
            heading: c(self.heading),
            speed: c(self.speed),
            turn_rate: c(self.turn_rate),
            accel: self.accel.map(c),
            jerk: self.jerk.map(c),
            terminal: c(self.terminal),
        }
    }
}

/// State constraints held with probability `≥ 1 − ε` (eq. 15–16).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StateLimits<T> {
    /// Largest admissible lateral (contouring) error, m.
    pub lateral: T,
    /// Admissible speed, m/s.
    pub speed: Interval<T>,
    /// Admissible turn rate, rad/s.
    pub turn_rate: Interval<T>,
    /// Violation probability per constraint and step.
    pub epsilon: T,
    /// Exact-penalty price per unit of violation of a tightened constraint.
    pub soft_penalty: T,
}

/// Configuration of the SMPC.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SmpcConfig<T> {
    /// Sample time, s.
    pub dt: T,
    /// Linearisation passes per sample (paper: 3).
    pub relinearisations: u8,
    /// Cost weights.
    pub weights: CostWeights<T>,
    /// Chance constraints.
    pub limits: StateLimits<T>,
    /// Speed reference along the path.
    pub speed_profile: SpeedProfile<T>,
    /// How far ahead of the previous step's progress the projection of a
    /// planned position is searched, m.
    pub progress_window: T,
    /// Settings of the QP solver.
    pub qp: QpSettings<T>,
    /// The QP work one sample may spend over all its passes, in the units
    /// of [`QpSettings::max_work`] (about an instruction of the firmware's
    /// Cortex-M4F each): a deadline counted, not timed, so a chip and its
    /// host twin stop at the same iterate. Where it runs out, the pass then solving
    /// stops at its dual iterate, clamped into the feature bounds and
    /// taken only if the line search accepts it, and the sample ends
    /// there ([`SmpcInfo::budget_spent`](crate::smpc::SmpcInfo::budget_spent)).
    /// Default `u32::MAX`: none. Must be `> 0`.
    pub work_budget: u32,
}

impl<T: Scalar> SmpcConfig<T> {
    /// All zero (invalid: `dt = 0`; the blank state of an unconfigured
    /// controller).
    pub(crate) const fn zeroed() -> Self {
        SmpcConfig {
            dt: T::ZERO,
            relinearisations: 0,
            weights: CostWeights {
                contouring: T::ZERO,
                lag: T::ZERO,
                heading: T::ZERO,
                speed: T::ZERO,
                turn_rate: T::ZERO,
                accel: [T::ZERO; 2],
                jerk: [T::ZERO; 2],
                terminal: T::ZERO,
            },
            limits: StateLimits {
                lateral: T::ZERO,
                speed: Interval::ZERO,
                turn_rate: Interval::ZERO,
                epsilon: T::ZERO,
                soft_penalty: T::ZERO,
            },
            speed_profile: SpeedProfile::zeroed(),
            progress_window: T::ZERO,
            qp: QpSettings::zeroed(),
            work_budget: 0,
        }
    }
}

impl<T: Scalar> Default for SmpcConfig<T> {
    /// The paper's sizes (10 Hz, 3 re-linearisations) with cost weights
    /// from a tune (`infeat-sim tune --scenario scenarios/tuning.toml`:
    /// BLR-DNN on the simulator's realistic skid-steer plant, on a stadium
    /// that is not the demo's test course), rounded to two figures (how
    /// they were found: docs/DECISIONS.md).
    fn default() -> Self {
        let f = T::of;
        Self {
            dt: f(0.1),
            relinearisations: 3,
            weights: CostWeights {
                contouring: f(400.0),
                lag: f(2.0),
                heading: f(0.66),
                speed: f(12.0),
                turn_rate: f(1.2),
                accel: [f(0.12), f(0.12)],
                jerk: [f(0.0036), f(0.0036)],
                terminal: f(2.5),
            },
            limits: StateLimits {
                lateral: f(0.75),
                speed: Interval {
                    lo: f(-0.2),
                    hi: f(1.6),
                },
                turn_rate: Interval {
                    lo: f(-1.0),
                    hi: f(1.0),
                },
                epsilon: f(0.05),
                soft_penalty: f(200.0),
            },
            speed_profile: SpeedProfile::default(),
            progress_window: f(1.0),
            qp: QpSettings::default(),
            work_budget: u32::MAX,
        }
    }
}

impl<T: Scalar> SmpcConfig<T> {
    /// Checks every field; `Err` names the first bad one.
    pub fn validate(&self) -> Result<(), SmpcError> {
        let nonneg = |x: T| x.finite() && x >= T::ZERO;
        let ok_w = self.weights.to_array().iter().all(|&x| nonneg(x));
        if !ok_w {
            return Err(SmpcError::InvalidConfig("weights must be finite and >= 0"));
        }
        if !(self.dt.finite() && self.dt > T::ZERO) {
            return Err(SmpcError::InvalidConfig("dt must be finite and > 0"));
        }
        if self.relinearisations == 0 {
            return Err(SmpcError::InvalidConfig("relinearisations must be >= 1"));
        }
        if self.work_budget == 0 {
            return Err(SmpcError::InvalidConfig("work budget must be > 0"));
        }
        let l = &self.limits;
        if !(l.lateral.finite() && l.lateral > T::ZERO) {
            return Err(SmpcError::InvalidConfig(
                "lateral limit must be finite and > 0",
            ));
        }
        if Interval::new(l.speed.lo, l.speed.hi).is_none()
            || Interval::new(l.turn_rate.lo, l.turn_rate.hi).is_none()
        {
            return Err(SmpcError::InvalidConfig(
                "speed and turn-rate limits must be finite intervals",
            ));
        }
        if !(l.epsilon.finite() && l.epsilon > T::ZERO && l.epsilon < T::of(0.5)) {
            return Err(SmpcError::InvalidConfig("epsilon must be in (0, 0.5)"));
        }
        if !(l.soft_penalty.finite() && l.soft_penalty > T::ZERO) {
            return Err(SmpcError::InvalidConfig(
                "soft penalty must be finite and > 0",
            ));
        }
        if !(self.progress_window.finite() && self.progress_window > T::ZERO) {
            return Err(SmpcError::InvalidConfig(
                "progress window must be finite and > 0",
            ));
        }
        Ok(())
    }
}

/// Why the SMPC could not produce a plan.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SmpcError {
    /// A configuration field is out of range.
    InvalidConfig(&'static str),
    /// The measured state, its covariance or a bound is not finite.
    InvalidInput,
    /// The first QP failed; the previous plan is kept.
    Solver(QpStatus),
}

impl core::fmt::Display for SmpcError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            SmpcError::InvalidConfig(why) => write!(f, "invalid SMPC configuration: {why}"),
            SmpcError::InvalidInput => f.write_str("non-finite SMPC input"),
            SmpcError::Solver(s) => write!(f, "QP solver failed: {s:?}"),
        }
    }
}

impl core::error::Error for SmpcError {}
