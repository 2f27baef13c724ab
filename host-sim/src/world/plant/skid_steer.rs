//! A skid-steer drive, like the paper's Clearpath Grizzly: two tracks, each
//! behind its own speed loop, that turn the vehicle by slipping sideways.
//!
//! Everything is per unit of the vehicle's mass. With `s = ∓1` for the
//! left and right track, half width `h = B/2`, gravity `g`:
//!
//! ```text
//! targets       w*ᵢ = v_cmd + sᵢ h ω_cmd                 (ideal differential drive)
//! speed loop    Tᵢ  = T_max tanh(K (w*ᵢ − wᵢ) / T_max)     (P loop, torque limit)
//! traction      Fᵢ  = (μ g / 2) tanh((wᵢ − gᵢ) / s₀),     gᵢ = v + sᵢ h ω
//! track         J ẇᵢ = Tᵢ − Fᵢ
//! forward       v'  = F_l + F_r − (c_r + c_t |ω|) sgn v − b v + η_v
//! yaw           r² ω' = (F_r − F_l) h − M₀ (1 + κ |v|) tanh(ω / ω₀) + r² η_ω
//! ```
//!
//! (`sgn v` smoothed as `tanh(v / 0.05)`). What the controller meets here
//! and not in the paper's premise:
//!
//! * **The turn rate falls short of the command.** Turning needs a yaw
//!   moment `M₀ (1 + κ|v|)` against the tracks' sideways skid, which the
//!   speed loops only produce from a tracking error. At steady state the
//!   differential `(ω_cmd − ω) B` the loops lose is that moment's share of
//!   their softness, so a command below about `2 M₀ / (K B²)` hardly turns
//!   the robot at all and the ratio `ω/ω_cmd` grows with the command, falls
//!   with speed and differs between terrains.
//! * **The speed falls short of the command**, by the rolling, viscous and
//!   scrub resistance over the loop gain, more on loose ground and in
//!   turns, where the outer track runs into its torque limit: turning
//!   costs speed.
//! * **Slip**: on low traction (`μ g / 2` below the torque limit) the
//!   tracks spin up under hard acceleration.
//! * **Coupling**: the speed channel's acceleration depends on the turn
//!   command and the turn channel's on the speed command, through the
//!   loops' saturation, while the method's features only see their own
//!   command.
//!
//! The latency and the sensing are the [`super::Plant`]'s, for both drive
//! models.

use infeat::Twist;
use serde::{Deserialize, Serialize};

use super::rapier::RapierBody;
use super::terrain::Ground;
use super::PlantError;

/// Gravity, m/s².
pub const GRAVITY: f64 = 9.81;
/// Speed over which the Coulomb resistance builds up, m/s.
const COULOMB_SMOOTHING: f64 = 0.05;

/// Which equations move the robot.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum DriveModel {
    /// The skid-steer drive of this module (the default).
    #[default]
    SkidSteer,
    /// The paper's premise: each channel exactly of the method's form
    /// ([`super::premise`]).
    Premise,
    /// A four-wheel robot in the Rapier rigid-body engine, its forces from
    /// the contact solver ([`super::rapier`]).
    Rapier,
}

/// The vehicle: its drive model, geometry, track speed loops and command
/// latency.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Vehicle {
    /// Which equations move the robot.
    pub model: DriveModel,
    /// Samples of command latency `d`: the command given at sample `k`
    /// acts over the interval after sample `k + d`; the zero command acts
    /// before the first one arrives.
    pub latency_samples: usize,
    /// RK4 substeps per sample (at least 1); the plant takes more where a
    /// stiff traction curve needs them ([`Vehicle::stable_substep`]). The
    /// Rapier drive takes exactly this many physics steps per sample.
    pub substeps: usize,
    /// `B`: track width (the lever of the tracks' forces), m.
    pub track_width: f64,
    /// `r`: yaw radius of gyration (`I = m r²`), m.
    pub yaw_gyration: f64,
    /// `J`: rotating inertia of one track's drivetrain, reflected to the
    /// track, per unit of the vehicle's mass.
    pub track_inertia: f64,
    /// `K`: proportional gain of each track's speed loop, (m/s²)/(m/s).
    pub loop_gain: f64,
    /// `T_max`: torque limit of each track's motor, as a force per unit of
    /// the vehicle's mass, m/s².
    pub torque_limit: f64,
    /// Mass and geometry of the rigid-body robot (the Rapier drive only).
    pub rapier: RapierBody,
}

impl Default for Vehicle {
    /// A Grizzly-like skid-steer robot: 0.9 m track width, one sample of
    /// latency, loops of gain 3 /s limited to 0.6 m/s² a side (about
    /// 1 m/s² of acceleration on level ground).
    fn default() -> Self {
        Self {
            model: DriveModel::SkidSteer,
            latency_samples: 1,
            substeps: 20,
            track_width: 0.9,
            yaw_gyration: 0.55,
            track_inertia: 0.25,
            loop_gain: 3.0,
            torque_limit: 0.6,
            rapier: RapierBody::default(),
        }
    }
}

impl Vehicle {
    /// The paper's premise: the premise drive model, no latency, 4 RK4
    /// substeps (what the simulator ran before the skid-steer drive).
    pub fn premise() -> Self {
        Self {
            model: DriveModel::Premise,
            latency_samples: 0,
            substeps: 4,
            ..Self::default()
        }
    }

    /// Checks the geometry and the loops.
    pub fn validate(&self) -> Result<(), PlantError> {
        let positive = [
            self.track_width,
            self.yaw_gyration,
            self.track_inertia,
            self.loop_gain,
            self.torque_limit,
        ];
        if !positive.iter().all(|x| x.is_finite() && *x > 0.0) {
            return Err(PlantError::InvalidVehicle(
                "track_width, yaw_gyration, track_inertia, loop_gain and torque_limit must be finite and positive",
            ));
        }
        if self.model == DriveModel::Rapier {
            self.rapier.validate(self.track_width, self.yaw_gyration)?;
        }
        if self.substeps == 0 || self.substeps > 1000 {
            return Err(PlantError::InvalidVehicle("substeps must be in 1..=1000"));
        }
        if self.latency_samples > infeat::controller::MAX_COMMAND_LATENCY {
            return Err(PlantError::InvalidVehicle(
                "latency_samples must be at most 8 (the controller's MAX_COMMAND_LATENCY)",
            ));
        }
        Ok(())
    }

    /// The longest RK4 substep that stays stable on `ground`, s: a bound on
    /// the fastest rate of the linearised dynamics, the sum of the slip of a
    /// track against the body, `(μg/2)/s₀ · (1/J + 2 + 2h²/r²) + K/J`, the
    /// skid resistance's `M₀ (1 + 2κ) / (ω₀ r²)` (up to 2 m/s) and the
    /// Coulomb terms' `(c_r + c_t)/0.05` (up to 1 rad/s); RK4 is stable to
    /// about `2.78/rate`, of which a 10 % margin is kept.
    pub fn stable_substep(&self, ground: &Ground) -> f64 {
        let h = 0.5 * self.track_width;
        let slope = 0.5 * ground.traction * GRAVITY / ground.slip_speed;
        let r2 = self.yaw_gyration * self.yaw_gyration;
        let rate = slope * (1.0 / self.track_inertia + 2.0 + 2.0 * h * h / r2)
            + self.loop_gain / self.track_inertia
            + ground.skid_moment * (1.0 + 2.0 * ground.skid_speed_gain)
                / (ground.skid_smoothing * r2)
            + (ground.rolling + ground.scrub) / COULOMB_SMOOTHING;
        2.5 / rate
    }

    /// Most RK4 substeps a sample may take.
    pub const MAX_SUBSTEPS: usize = 10_000;

    /// Checks that a sample of `dt` seconds on `ground` needs at most
    /// [`Vehicle::MAX_SUBSTEPS`] substeps.
    pub fn check_stiffness(&self, ground: &Ground, dt: f64) -> Result<(), PlantError> {
        if self.model == DriveModel::SkidSteer
            && dt / self.stable_substep(ground) > Self::MAX_SUBSTEPS as f64
        {
            return Err(PlantError::InvalidVehicle(
                "the terrain's traction or skid curve is too steep to integrate (slip_speed or skid_smoothing too small)",
            ));
        }
        Ok(())
    }

    /// The ideal differential-drive track speeds `[w*_l, w*_r]` for a
    /// command.
    pub fn track_targets(&self, command: &Twist<f64>) -> [f64; 2] {
        let h = 0.5 * self.track_width;
        [command.v - h * command.omega, command.v + h * command.omega]
    }

    /// The speed loop's force `T` on a track running at `track` with the
    /// target `target`.
    pub fn loop_force(&self, track: f64, target: f64) -> f64 {
        self.torque_limit * (self.loop_gain * (target - track) / self.torque_limit).tanh()
    }

    /// The ground's traction on a track running at `track` over ground
    /// moving at `ground`.
    pub fn traction(ground: &Ground, track: f64, ground_speed: f64) -> f64 {
        0.5 * ground.traction * GRAVITY * ((track - ground_speed) / ground.slip_speed).tanh()
    }

    /// The noise-free rates `[v', ω', ẇ_l, ẇ_r]` at body velocity `xi` with
    /// track speeds `tracks` under `command` on `ground`.
    pub fn rates(
        &self,
        ground: &Ground,
        xi: &Twist<f64>,
        tracks: [f64; 2],
        command: &Twist<f64>,
    ) -> [f64; 4] {
        let h = 0.5 * self.track_width;
        let targets = self.track_targets(command);
        let ground_speed = [xi.v - h * xi.omega, xi.v + h * xi.omega];
        let traction = [0, 1].map(|i| Self::traction(ground, tracks[i], ground_speed[i]));
        let drive = [0, 1].map(|i| self.loop_force(tracks[i], targets[i]));
        let sgn_v = (xi.v / COULOMB_SMOOTHING).tanh();
        let resist =
            (ground.rolling + ground.scrub * xi.omega.abs()) * sgn_v + ground.viscous * xi.v;
        let skid = ground.skid_moment
            * (1.0 + ground.skid_speed_gain * xi.v.abs())
            * (xi.omega / ground.skid_smoothing).tanh();
        let r2 = self.yaw_gyration * self.yaw_gyration;
        [
            traction[0] + traction[1] - resist,
            ((traction[1] - traction[0]) * h - skid) / r2,
            (drive[0] - traction[0]) / self.track_inertia,
            (drive[1] - traction[1]) / self.track_inertia,
        ]
    }
}
