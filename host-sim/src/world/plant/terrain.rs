//! Surfaces: what the ground does to the tracks ([`Ground`], used by the
//! skid-steer drive) and the premise model's channel dynamics, under one
//! name ([`Terrain`]), and where along a course the surface changes
//! ([`TerrainChange`]).

use infeat::{Channel, Twist};
use serde::{Deserialize, Serialize};

use super::premise::ChannelDynamics;
use super::PlantError;

/// What a surface does to a skid-steer vehicle's tracks, per unit of the
/// vehicle's mass (see [`super::skid_steer`] for the equations).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Ground {
    /// `μ`: peak traction coefficient; one side's traction saturates at
    /// `μ g / 2` (it carries half the weight).
    pub traction: f64,
    /// `s₀`: slip speed (track speed over ground speed, m/s) at which the
    /// traction curve bends; larger on loose ground.
    pub slip_speed: f64,
    /// `c_r`: rolling resistance, m/s².
    pub rolling: f64,
    /// `b`: viscous resistance, 1/s.
    pub viscous: f64,
    /// `c_t`: scrub drag of turning on the forward motion, m/s² per rad/s:
    /// turning costs speed.
    pub scrub: f64,
    /// `M₀`: lateral skid resistance to turning, as a yaw moment per unit of
    /// mass, m²/s² (`μ_lat g L / 4` for a track contact of length `L`).
    pub skid_moment: f64,
    /// `ω₀`: turn rate over which the skid resistance builds up, rad/s;
    /// must be positive.
    pub skid_smoothing: f64,
    /// `κ`: growth of the skid resistance with speed, s/m (the track
    /// bulldozes more soil sideways the faster it goes).
    pub skid_speed_gain: f64,
    /// Standard deviations of the ride's random accelerations (speed m/s²,
    /// turn rate rad/s²), one draw held per sample.
    pub roughness: [f64; 2],
}

impl Ground {
    fn check(&self, terrain: &str) -> Result<(), PlantError> {
        let values = [
            self.traction,
            self.slip_speed,
            self.rolling,
            self.viscous,
            self.scrub,
            self.skid_moment,
            self.skid_smoothing,
            self.skid_speed_gain,
            self.roughness[0],
            self.roughness[1],
        ];
        let positive = self.traction > 0.0 && self.slip_speed > 0.0 && self.skid_smoothing > 0.0;
        if values.iter().all(|x| x.is_finite() && *x >= 0.0) && positive {
            Ok(())
        } else {
            Err(PlantError::InvalidTerrain(format!(
                "{terrain}, ground: parameters must be finite and non-negative; traction, slip_speed and skid_smoothing positive"
            )))
        }
    }
}

/// A surface the robot drives on: its [`Ground`] for the skid-steer drive
/// and both channels' dynamics for the premise model.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Terrain {
    /// Name for reports and logs.
    pub name: String,
    /// The ground under the tracks (skid-steer drive).
    pub ground: Ground,
    /// Premise model, speed channel, driven by `v_cmd`.
    pub speed: ChannelDynamics,
    /// Premise model, turn-rate channel, driven by `ω_cmd`.
    pub turn_rate: ChannelDynamics,
}

impl Terrain {
    /// Names accepted by [`Terrain::preset`].
    pub const PRESETS: [&'static str; 3] = ["training", "test", "snow"];

    /// Sand and gravel (the paper's UTIAS Mars Dome): the training terrain.
    /// Moderate traction that builds up over a wide slip, high rolling
    /// resistance, a rough ride.
    pub fn training() -> Self {
        Self {
            name: "training".into(),
            ground: Ground {
                traction: 0.55,
                slip_speed: 0.15,
                rolling: 0.3,
                viscous: 0.1,
                scrub: 0.4,
                skid_moment: 0.15,
                skid_smoothing: 0.05,
                skid_speed_gain: 0.3,
                roughness: [0.1, 0.08],
            },
            speed: ChannelDynamics {
                gain: 1.0,
                saturation: 1.5,
                error_scale: 0.25,
                deadband: 0.05,
                gain_droop: 0.2,
                coulomb: 0.25,
                coulomb_smoothing: 0.05,
                coupling: 0.2,
                drag: 0.3,
                noise_std: 0.1,
            },
            turn_rate: ChannelDynamics {
                gain: 1.0,
                saturation: 1.2,
                error_scale: 0.2,
                deadband: 0.04,
                gain_droop: 0.3,
                coulomb: 0.3,
                coulomb_smoothing: 0.05,
                coupling: 0.5,
                drag: 0.4,
                noise_std: 0.08,
            },
        }
    }

    /// Paved parking area (the paper's closed-loop test course, Sec. V-A):
    /// high traction and little rolling resistance, a smooth ride, but a
    /// skid-steer scrubs hard on pavement: a third more skid resistance
    /// to turning than on sand.
    pub fn test() -> Self {
        let t = Self::training();
        Self {
            name: "test".into(),
            ground: Ground {
                traction: 0.8,
                slip_speed: 0.08,
                rolling: 0.08,
                viscous: 0.1,
                scrub: 0.3,
                skid_moment: 0.2,
                roughness: [0.05, 0.05],
                ..t.ground
            },
            speed: ChannelDynamics {
                gain: 1.25,
                saturation: 1.8,
                coulomb: 0.12,
                drag: 0.2,
                noise_std: 0.05,
                ..t.speed
            },
            turn_rate: ChannelDynamics {
                gain: 0.8,
                coulomb: 0.6,
                coupling: 0.8,
                drag: 0.5,
                noise_std: 0.05,
                ..t.turn_rate
            },
        }
    }

    /// Packed snow: little traction, so the tracks slip and acceleration is
    /// traction-limited, little skid resistance.
    pub fn snow() -> Self {
        let t = Self::training();
        Self {
            name: "snow".into(),
            ground: Ground {
                traction: 0.25,
                slip_speed: 0.2,
                rolling: 0.15,
                viscous: 0.1,
                scrub: 0.15,
                skid_moment: 0.08,
                roughness: [0.12, 0.1],
                ..t.ground
            },
            speed: ChannelDynamics {
                gain: 0.7,
                saturation: 0.9,
                coulomb: 0.15,
                drag: 0.25,
                noise_std: 0.12,
                ..t.speed
            },
            turn_rate: ChannelDynamics {
                gain: 0.9,
                saturation: 0.9,
                coulomb: 0.15,
                noise_std: 0.1,
                ..t.turn_rate
            },
        }
    }

    /// A preset by name (one of [`Terrain::PRESETS`]).
    pub fn preset(name: &str) -> Option<Self> {
        match name {
            "training" => Some(Self::training()),
            "test" => Some(Self::test()),
            "snow" => Some(Self::snow()),
            _ => None,
        }
    }

    /// The premise model's dynamics of one channel.
    pub fn channel(&self, channel: Channel) -> &ChannelDynamics {
        match channel {
            Channel::Speed => &self.speed,
            Channel::TurnRate => &self.turn_rate,
        }
    }

    /// The premise model's noise-free rates `ξ' = [v', ω']` at body
    /// velocity `xi` under the command `command`.
    pub fn mean_rates(&self, xi: &Twist<f64>, command: &Twist<f64>) -> Twist<f64> {
        Twist {
            v: self
                .speed
                .mean_rate(Channel::Speed, xi.v, xi.omega, command.v),
            omega: self
                .turn_rate
                .mean_rate(Channel::TurnRate, xi.omega, xi.v, command.omega),
        }
    }

    /// Checks that every parameter is finite and non-negative and the
    /// scales are positive.
    pub fn validate(&self) -> Result<(), PlantError> {
        self.ground.check(&self.name)?;
        self.speed.check("speed channel")?;
        self.turn_rate.check("turn-rate channel")
    }
}

/// The surface changes to `terrain` once the robot has driven `at_m`
/// metres (its odometer: the arc length along the course, to within the
/// tracking error).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TerrainChange {
    /// Distance driven at which the change happens, m.
    pub at_m: f64,
    /// The surface from there on.
    pub terrain: Terrain,
}
