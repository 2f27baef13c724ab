//! The simulated robot: the plant that the training data are collected on
//! and the controller is tested against.
//!
//! The pose follows the unicycle kinematics of the paper's eq. 18,
//! `x' = v cos θ`, `y' = v sin θ`, `θ' = ω`. What moves `v` and `ω` is the
//! [`Vehicle`]'s [`DriveModel`]:
//!
//! * [`DriveModel::SkidSteer`] (the default, [`skid_steer`]): two tracks
//!   behind speed loops with a torque limit, traction that saturates with
//!   slip and a skid resistance to turning, so the robot turns at a
//!   fraction of the commanded rate, runs below the commanded speed, slips
//!   on low traction, and each channel depends on both commands, none of
//!   which the method's model has;
//! * [`DriveModel::Premise`] ([`premise`]): the paper's own premise, each
//!   channel exactly of the method's form;
//! * [`DriveModel::Rapier`] ([`rapier`]): a four-wheel robot in the Rapier
//!   rigid-body engine, every force between wheels and ground from its
//!   contact solver (`scenarios/rapier.toml`).
//!
//! Around each: [`Vehicle::latency_samples`] of command latency, process
//! noise (the terrain's roughness) held over each sample, a [`Terrain`]
//! that can change along the way ([`TerrainChange`], by distance driven),
//! and a visual-odometry-like estimate with outliers and dropouts
//! ([`MeasurementNoise`]). Every parameter has a documented default and
//! can be set from a TOML file ([`PlantConfig`], `infeat-sim config`).
//!
//! [`Plant::step`] holds the command and one draw of the process noise for a
//! sample period (zero-order hold, as a drive controller at 10 Hz sees it)
//! and integrates with classic RK4 substeps (the Rapier drive: fixed
//! physics steps). Everything is driven by a
//! seeded ChaCha8 generator, so a run is a deterministic function of its
//! seed.
//!
//! # Example
//!
//! ```
//! use infeat::{State, Twist};
//! use infeat_sim::world::plant::{MeasurementNoise, Plant, Terrain, Vehicle};
//!
//! let vehicle = Vehicle::default();
//! let mut robot = Plant::new(vehicle, Terrain::test(), State::default(), MeasurementNoise::none(), 7);
//! for _ in 0..80 {
//!     robot.step(Twist { v: 1.0, omega: 0.4 }, 0.1);
//! }
//! let s = robot.state();
//! // The skid-steer robot runs below its speed command and turns at well
//! // under half the commanded rate.
//! assert!(s.twist.v > 0.8 && s.twist.v < 1.0);
//! assert!(s.twist.omega > 0.05 && s.twist.omega < 0.2);
//! ```

pub mod config;
pub mod premise;
pub mod rapier;
mod sensing;
pub mod skid_steer;
pub mod terrain;

use std::collections::VecDeque;

use infeat::{Pose, State, Twist};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

pub use config::PlantConfig;
pub use premise::ChannelDynamics;
pub use rapier::{RapierBody, RapierDrive};
pub use sensing::MeasurementNoise;
pub use skid_steer::{DriveModel, Vehicle};
pub use terrain::{Ground, Terrain, TerrainChange};

use sensing::Sensor;

/// Why a plant could not be built.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum PlantError {
    /// A terrain parameter is out of range; says which.
    InvalidTerrain(String),
    /// A vehicle parameter is out of range; says which.
    InvalidVehicle(&'static str),
    /// A measurement-noise figure is non-finite or negative, or a chance
    /// outside `[0, 1]`.
    InvalidMeasurementNoise,
    /// Terrain changes must be at finite, non-negative, increasing
    /// distances.
    InvalidTerrainChanges,
}

impl std::fmt::Display for PlantError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            PlantError::InvalidTerrain(what) => write!(f, "invalid terrain ({what})"),
            PlantError::InvalidVehicle(what) => write!(f, "invalid vehicle: {what}"),
            PlantError::InvalidMeasurementNoise => write!(
                f,
                "measurement noise must be finite and non-negative, its chances in [0, 1]"
            ),
            PlantError::InvalidTerrainChanges => write!(
                f,
                "terrain changes must be at finite, non-negative, increasing distances"
            ),
        }
    }
}

impl std::error::Error for PlantError {}

/// Integrated state: pose, twist, track speeds, distance driven.
type Integrated = [f64; 8];

/// The simulated robot: true state, vehicle, terrain, noise and its random
/// stream.
#[derive(Debug, Clone)]
pub struct Plant {
    vehicle: Vehicle,
    terrain: Terrain,
    /// Changes still ahead, nearest first.
    changes: VecDeque<TerrainChange>,
    s: Integrated,
    /// Commands on their way to the drive, oldest first.
    in_flight: VecDeque<Twist<f64>>,
    applied: Twist<f64>,
    sensor: Sensor,
    rng: ChaCha8Rng,
    /// The rigid-body world of the Rapier drive (`None` for the others).
    rapier: Option<Box<RapierDrive>>,
}

impl Plant {
    /// A robot at `initial` (its tracks rolling with it) on `terrain`;
    /// `seed` fixes every noise draw. Parameters are not checked here; see
    /// [`Plant::checked`].
    pub fn new(
        vehicle: Vehicle,
        terrain: Terrain,
        initial: State<f64>,
        measurement_noise: MeasurementNoise,
        seed: u64,
    ) -> Self {
        let mut plant = Self {
            vehicle,
            terrain,
            changes: VecDeque::new(),
            s: [0.0; 8],
            in_flight: std::iter::repeat_n(Twist::default(), vehicle.latency_samples).collect(),
            applied: Twist::default(),
            sensor: Sensor::new(measurement_noise),
            rng: ChaCha8Rng::seed_from_u64(seed),
            rapier: None,
        };
        if vehicle.model == DriveModel::Rapier {
            plant.rapier = Some(Box::new(RapierDrive::new(
                &vehicle,
                &plant.terrain.ground,
                initial,
            )));
        }
        plant.set_state(initial);
        plant
    }

    /// [`Plant::new`] after validating the vehicle, the terrain and the
    /// noise.
    pub fn checked(
        vehicle: Vehicle,
        terrain: Terrain,
        initial: State<f64>,
        measurement_noise: MeasurementNoise,
        seed: u64,
    ) -> Result<Self, PlantError> {
        vehicle.validate()?;
        terrain.validate()?;
        vehicle.check_stiffness(&terrain.ground, 0.1)?;
        measurement_noise.check()?;
        Ok(Self::new(
            vehicle,
            terrain,
            initial,
            measurement_noise,
            seed,
        ))
    }

    /// Schedules terrain changes by distance driven (increasing `at_m`).
    pub fn with_terrain_changes(mut self, changes: &[TerrainChange]) -> Result<Self, PlantError> {
        let mut last = 0.0;
        for c in changes {
            if !(c.at_m.is_finite() && c.at_m >= last) {
                return Err(PlantError::InvalidTerrainChanges);
            }
            c.terrain.validate()?;
            self.vehicle.check_stiffness(&c.terrain.ground, 0.1)?;
            last = c.at_m;
        }
        self.changes = changes.iter().cloned().collect();
        self.apply_changes();
        Ok(self)
    }

    /// The vehicle.
    pub fn vehicle(&self) -> &Vehicle {
        &self.vehicle
    }

    /// The terrain under the robot now.
    pub fn terrain(&self) -> &Terrain {
        &self.terrain
    }

    /// Moves the robot onto another terrain, keeping its state.
    pub fn set_terrain(&mut self, terrain: Terrain) {
        if let Some(drive) = &mut self.rapier {
            drive.set_ground(&terrain.ground);
        }
        self.terrain = terrain;
    }

    /// The true state.
    pub fn state(&self) -> State<f64> {
        let s = &self.s;
        State {
            pose: Pose {
                x: s[0],
                y: s[1],
                theta: s[2],
            },
            twist: Twist {
                v: s[3],
                omega: s[4],
            },
        }
    }

    /// Replaces the true state; the tracks roll with the ground (no slip).
    pub fn set_state(&mut self, state: State<f64>) {
        if let Some(drive) = &mut self.rapier {
            drive.place(state);
        }
        let h = 0.5 * self.vehicle.track_width;
        let (v, w) = (state.twist.v, state.twist.omega);
        self.s = [
            state.pose.x,
            state.pose.y,
            state.pose.theta,
            v,
            w,
            v - h * w,
            v + h * w,
            self.s[7],
        ];
    }

    /// Track speeds `[w_l, w_r]`, m/s (the premise model has no tracks:
    /// its ground speeds).
    pub fn tracks(&self) -> [f64; 2] {
        [self.s[5], self.s[6]]
    }

    /// Distance driven so far, m.
    pub fn travelled(&self) -> f64 {
        self.s[7]
    }

    /// The command that acted over the last interval (after the latency).
    pub fn applied(&self) -> Twist<f64> {
        self.applied
    }

    /// Gives `command` (`v_cmd`, `ω_cmd`) to the drive, lets the command of
    /// [`Vehicle::latency_samples`] samples ago act for `dt` seconds with
    /// one draw of the process noise held over the interval, and returns
    /// the new true state. A non-finite or non-positive `dt` leaves the
    /// state unchanged and the command undelivered.
    pub fn step(&mut self, command: Twist<f64>, dt: f64) -> State<f64> {
        if !(dt.is_finite() && dt > 0.0) {
            return self.state();
        }
        self.in_flight.push_back(command);
        self.applied = self.in_flight.pop_front().unwrap_or_default();
        let noise = match self.vehicle.model {
            DriveModel::SkidSteer | DriveModel::Rapier => self.terrain.ground.roughness,
            DriveModel::Premise => [
                self.terrain.speed.noise_std,
                self.terrain.turn_rate.noise_std,
            ],
        };
        let noise = Twist {
            v: noise[0] * self.gaussian(),
            omega: noise[1] * self.gaussian(),
        };
        if let Some(drive) = &mut self.rapier {
            let travelled = drive.advance(&self.applied, &noise, dt);
            let (st, tracks) = (drive.state(), drive.tracks());
            let (p, xi) = (st.pose, st.twist);
            self.s = [
                p.x,
                p.y,
                p.theta,
                xi.v,
                xi.omega,
                tracks[0],
                tracks[1],
                self.s[7] + travelled,
            ];
            self.apply_changes();
            return self.state();
        }
        let substeps = match self.vehicle.model {
            DriveModel::SkidSteer => {
                let needed = (dt / self.vehicle.stable_substep(&self.terrain.ground)).ceil();
                self.vehicle
                    .substeps
                    .max(needed.min(Vehicle::MAX_SUBSTEPS as f64) as usize)
            }
            // (The Rapier drive has stepped its own world above.)
            DriveModel::Premise | DriveModel::Rapier => self.vehicle.substeps,
        }
        .max(1);
        let h = dt / substeps as f64;
        let (applied, mut s) = (self.applied, self.s);
        for _ in 0..substeps {
            s = self.rk4(&s, &applied, &noise, h);
        }
        self.s = s;
        if self.vehicle.model == DriveModel::Premise {
            // No tracks: keep them rolling with the ground.
            let st = self.state();
            self.set_state(st);
        }
        self.apply_changes();
        self.state()
    }

    /// The estimate the localisation gives of the true state: noisy, now
    /// and then an outlier, and not finite (every component NaN) during a
    /// dropout, which is how a missing measurement reaches the controller.
    pub fn measure(&mut self) -> State<f64> {
        let truth = self.state();
        self.sensor.measure(&truth, &mut self.rng).unwrap_or(State {
            pose: Pose {
                x: f64::NAN,
                y: f64::NAN,
                theta: f64::NAN,
            },
            twist: Twist {
                v: f64::NAN,
                omega: f64::NAN,
            },
        })
    }

    fn apply_changes(&mut self) {
        while self.changes.front().is_some_and(|c| self.s[7] >= c.at_m) {
            if let Some(c) = self.changes.pop_front() {
                self.set_terrain(c.terrain);
            }
        }
    }

    fn gaussian(&mut self) -> f64 {
        StandardNormal.sample(&mut self.rng)
    }

    fn derivative(&self, s: &Integrated, command: &Twist<f64>, noise: &Twist<f64>) -> Integrated {
        let [_, _, theta, v, omega, wl, wr, _] = *s;
        let xi = Twist { v, omega };
        let (rates, tracks) = match self.vehicle.model {
            DriveModel::SkidSteer => {
                let r = self
                    .vehicle
                    .rates(&self.terrain.ground, &xi, [wl, wr], command);
                (
                    Twist {
                        v: r[0],
                        omega: r[1],
                    },
                    [r[2], r[3]],
                )
            }
            DriveModel::Premise | DriveModel::Rapier => {
                (self.terrain.mean_rates(&xi, command), [0.0, 0.0])
            }
        };
        [
            v * theta.cos(),
            v * theta.sin(),
            omega,
            rates.v + noise.v,
            rates.omega + noise.omega,
            tracks[0],
            tracks[1],
            v.abs(),
        ]
    }

    fn rk4(&self, s: &Integrated, command: &Twist<f64>, noise: &Twist<f64>, h: f64) -> Integrated {
        let along = |base: &Integrated, k: &Integrated, c: f64| -> Integrated {
            std::array::from_fn(|i| base[i] + c * k[i])
        };
        let k1 = self.derivative(s, command, noise);
        let k2 = self.derivative(&along(s, &k1, 0.5 * h), command, noise);
        let k3 = self.derivative(&along(s, &k2, 0.5 * h), command, noise);
        let k4 = self.derivative(&along(s, &k3, h), command, noise);
        std::array::from_fn(|i| s[i] + h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]))
    }
}

#[cfg(test)]
mod tests;
