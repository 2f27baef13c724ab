//! The paper's premise as a plant: each channel's acceleration is exactly
//! of the form the method assumes (eq. 2 and 19),
//!
//! ```text
//! ξ' = [f'(v, ω, u), ξ] · [k, −b] + η,     η ~ N(0, σ²)
//! ```
//!
//! with no latency, no slip and no inner loop. It is kept beside the
//! skid-steer drive ([`super::skid_steer`]) as the plant on which the
//! method's assumptions hold by construction ([`super::DriveModel::Premise`]),
//! so the effect of a realistic drive can be measured against it.

use infeat::Channel;
use serde::{Deserialize, Serialize};

use super::PlantError;

/// The dynamics of one channel (speed or turn rate); see the
/// [module docs](self) for the model.
///
/// With `e = u − ξ`, the soft deadband `e_d = e − d · tanh(e / d)` and the
/// smoothed sign `sgn(ξ) = tanh(ξ / ε)`:
///
/// ```text
/// speed:      f' = A tanh(e_d / s) / (1 + g |v|) − (c + κ |ω|) sgn(v)
/// turn rate:  f' = A tanh(e_d / s) / (1 + g |ω|) − c sgn(ω) / (1 + κ |v|)
/// ξ'         = k f' − b ξ + η
/// ```
///
/// `f'` is strictly increasing in `u` (the inverse input-feature model
/// exists), with its slope vanishing only at the centre of the deadband and
/// far into saturation.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ChannelDynamics {
    /// `k`: share of actuator effort that becomes acceleration (inverse mass
    /// factor times grip), dimensionless.
    pub gain: f64,
    /// `A`: actuator saturation, the largest drive acceleration
    /// (m/s² or rad/s²).
    pub saturation: f64,
    /// `s`: tracking error at which the torque curve bends (m/s or rad/s).
    pub error_scale: f64,
    /// `d`: width of the soft deadband on the tracking error (m/s or rad/s);
    /// must be positive.
    pub deadband: f64,
    /// `g`: relative loss of drive per unit of own speed (back-EMF).
    pub gain_droop: f64,
    /// `c`: Coulomb friction, rolling or skid resistance (m/s² or rad/s²).
    pub coulomb: f64,
    /// `ε`: speed over which the Coulomb friction builds up; must be
    /// positive.
    pub coulomb_smoothing: f64,
    /// `κ`: coupling to the other channel (see the formulas above).
    pub coupling: f64,
    /// `b`: viscous drag (1/s).
    pub drag: f64,
    /// `σ`: standard deviation of the process noise `η` (m/s² or rad/s²).
    pub noise_std: f64,
}

impl ChannelDynamics {
    /// The nonlinear actuator term `f'(ξ_own, ξ_other, u)` of `channel`.
    pub fn actuator(&self, channel: Channel, own: f64, other: f64, command: f64) -> f64 {
        let e = command - own;
        let e_dead = e - self.deadband * (e / self.deadband).tanh();
        let drive = self.saturation * (e_dead / self.error_scale).tanh();
        let sign = (own / self.coulomb_smoothing).tanh();
        match channel {
            Channel::Speed => {
                drive / (1.0 + self.gain_droop * own.abs())
                    - (self.coulomb + self.coupling * other.abs()) * sign
            }
            Channel::TurnRate => {
                drive / (1.0 + self.gain_droop * own.abs())
                    - self.coulomb * sign / (1.0 + self.coupling * other.abs())
            }
        }
    }

    /// The noise-free rate `ξ' = k f' − b ξ` of `channel`.
    pub fn mean_rate(&self, channel: Channel, own: f64, other: f64, command: f64) -> f64 {
        self.gain * self.actuator(channel, own, other, command) - self.drag * own
    }

    pub(super) fn check(&self, what: &'static str) -> Result<(), PlantError> {
        let values = [
            self.gain,
            self.saturation,
            self.error_scale,
            self.deadband,
            self.gain_droop,
            self.coulomb,
            self.coulomb_smoothing,
            self.coupling,
            self.drag,
            self.noise_std,
        ];
        let positive =
            self.error_scale > 0.0 && self.deadband > 0.0 && self.coulomb_smoothing > 0.0;
        if values.iter().all(|x| x.is_finite() && *x >= 0.0) && positive {
            Ok(())
        } else {
            Err(PlantError::InvalidTerrain(what.into()))
        }
    }
}
