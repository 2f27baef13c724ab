//! The rigid-body robot's build: what the skid-steer drive's parameters
//! ([`super::super::Vehicle`]) do not already say.

use serde::{Deserialize, Serialize};

use super::super::PlantError;

/// Mass and geometry of the four-wheel robot of [`super::RapierDrive`]
/// (`[vehicle.rapier]` in the plant file). The track width, the yaw
/// inertia, the drivetrain inertia, the speed loops and their torque limit
/// are the [`super::super::Vehicle`]'s.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RapierBody {
    /// The whole robot, wheels included, kg.
    pub mass: f64,
    /// Distance between the front and the rear axle, m.
    pub wheelbase: f64,
    /// Wheel radius, m.
    pub wheel_radius: f64,
    /// Wheel width (the cylinder's length), m.
    pub wheel_width: f64,
    /// One wheel's mass, kg (part of `mass`).
    pub wheel_mass: f64,
    /// Height of the chassis' centre of mass above the axles, m.
    pub cog_height: f64,
}

impl Default for RapierBody {
    /// An 80 kg robot on 9 cm wheels, its axles 0.2 m apart: short for its
    /// width, so that the wheels' sideways scrub leaves the drive enough
    /// torque to turn on high friction.
    fn default() -> Self {
        Self {
            mass: 80.0,
            wheelbase: 0.2,
            wheel_radius: 0.09,
            wheel_width: 0.08,
            wheel_mass: 3.0,
            cog_height: 0.1,
        }
    }
}

impl RapierBody {
    /// Checks that the geometry is positive, the wheels lighter than the
    /// robot and the yaw inertia `mass · yaw_gyration²` more than twice the
    /// wheels' share of it at `track_width`.
    pub fn validate(&self, track_width: f64, yaw_gyration: f64) -> Result<(), PlantError> {
        let positive = [
            self.mass,
            self.wheelbase,
            self.wheel_radius,
            self.wheel_width,
            self.wheel_mass,
        ];
        if !(positive.iter().all(|x| x.is_finite() && *x > 0.0)
            && self.cog_height.is_finite()
            && self.cog_height >= 0.0)
        {
            return Err(PlantError::InvalidVehicle(
                "rapier: mass, wheelbase, wheel_radius, wheel_width and wheel_mass must be finite and positive, cog_height non-negative",
            ));
        }
        if 4.0 * self.wheel_mass >= 0.5 * self.mass {
            return Err(PlantError::InvalidVehicle(
                "rapier: the four wheels must weigh less than half the robot",
            ));
        }
        if self.mass * yaw_gyration * yaw_gyration
            <= 8.0 * self.wheel_mass * self.wheels_arm2(track_width)
        {
            return Err(PlantError::InvalidVehicle(
                "rapier: yaw_gyration too small: the wheels would carry half the yaw inertia or more",
            ));
        }
        Ok(())
    }

    /// Squared distance of a wheel from the centre, m².
    pub(super) fn wheels_arm2(&self, track_width: f64) -> f64 {
        0.25 * (self.wheelbase * self.wheelbase + track_width * track_width)
    }
}
