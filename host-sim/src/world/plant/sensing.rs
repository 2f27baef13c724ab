//! The localisation the controller sees: a stereo visual-odometry pipeline's
//! estimate, with Gaussian noise, occasional outliers and dropouts.

use infeat::{Pose, State, Twist};
use rand::RngExt;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};

use super::PlantError;

/// What [`super::Plant::measure`] adds to the true state, in SI units.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MeasurementNoise {
    /// Position noise, m (x and y, standard deviation).
    pub position: f64,
    /// Heading noise, rad.
    pub heading: f64,
    /// Speed noise, m/s.
    pub speed: f64,
    /// Turn-rate noise, rad/s.
    pub turn_rate: f64,
    /// Chance per sample that the estimate is an outlier: every component's
    /// error is `outlier_scale` times its standard deviation (a feature
    /// mismatch in the odometry).
    pub outlier_probability: f64,
    /// Size of an outlier in standard deviations.
    pub outlier_scale: f64,
    /// Chance per sample that the estimate drops out (the pipeline lost
    /// track): the measurement is missing (not finite) for
    /// `dropout_samples` samples.
    pub dropout_probability: f64,
    /// Length of a dropout, samples.
    pub dropout_samples: usize,
}

impl MeasurementNoise {
    /// Exact measurements.
    pub fn none() -> Self {
        Self {
            position: 0.0,
            heading: 0.0,
            speed: 0.0,
            turn_rate: 0.0,
            outlier_probability: 0.0,
            outlier_scale: 0.0,
            dropout_probability: 0.0,
            dropout_samples: 0,
        }
    }

    /// The quiet estimator the simulator used before the realistic one:
    /// 1 cm, 0.1°, 3 mm/s, 3 mrad/s, no outliers or dropouts.
    pub fn quiet() -> Self {
        Self {
            position: 0.01,
            heading: 0.002,
            speed: 0.003,
            turn_rate: 0.003,
            ..Self::none()
        }
    }

    /// The standard deviations `[x, y, θ, v, ω]`.
    pub fn std(&self) -> [f64; 5] {
        [
            self.position,
            self.position,
            self.heading,
            self.speed,
            self.turn_rate,
        ]
    }

    pub(super) fn check(&self) -> Result<(), PlantError> {
        let values = [
            self.position,
            self.heading,
            self.speed,
            self.turn_rate,
            self.outlier_scale,
        ];
        let chance = |p: f64| (0.0..=1.0).contains(&p);
        if values.iter().all(|x| x.is_finite() && *x >= 0.0)
            && chance(self.outlier_probability)
            && chance(self.dropout_probability)
            && self.dropout_samples <= 1000
        {
            Ok(())
        } else {
            Err(PlantError::InvalidMeasurementNoise)
        }
    }
}

impl Default for MeasurementNoise {
    /// A stereo visual-odometry pipeline: 1 cm, 0.3°, 2 cm/s, 0.02 rad/s;
    /// one sample in 200 an outlier of 6 σ, one in 500 the start of a
    /// dropout of 3 samples.
    fn default() -> Self {
        Self {
            position: 0.01,
            heading: 0.005,
            speed: 0.02,
            turn_rate: 0.02,
            outlier_probability: 0.005,
            outlier_scale: 6.0,
            dropout_probability: 0.002,
            dropout_samples: 3,
        }
    }
}

/// The estimator's random state: the noise and how long a dropout lasts.
#[derive(Debug, Clone)]
pub(super) struct Sensor {
    pub(super) noise: MeasurementNoise,
    dropout_left: usize,
}

impl Sensor {
    pub(super) fn new(noise: MeasurementNoise) -> Self {
        Self {
            noise,
            dropout_left: 0,
        }
    }

    /// One estimate of `truth`, or `None` during a dropout.
    pub(super) fn measure(
        &mut self,
        truth: &State<f64>,
        rng: &mut ChaCha8Rng,
    ) -> Option<State<f64>> {
        let n = self.noise;
        // Every draw is taken on every sample, so that the rest of the
        // stream does not shift with the outliers and dropouts.
        let dropout = rng.random::<f64>() < n.dropout_probability;
        let outlier = rng.random::<f64>() < n.outlier_probability;
        let mut e = [0.0; 5];
        for (e, s) in e.iter_mut().zip(n.std()) {
            let z: f64 = StandardNormal.sample(rng);
            *e = s * if outlier {
                n.outlier_scale * z.signum()
            } else {
                z
            };
        }
        if dropout {
            self.dropout_left = n.dropout_samples;
        }
        if self.dropout_left > 0 {
            self.dropout_left -= 1;
            return None;
        }
        Some(State {
            pose: Pose {
                x: truth.pose.x + e[0],
                y: truth.pose.y + e[1],
                theta: truth.pose.theta + e[2],
            },
            twist: Twist {
                v: truth.twist.v + e[3],
                omega: truth.twist.omega + e[4],
            },
        })
    }
}
