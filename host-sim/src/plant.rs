//! A simulated Clearpath-Grizzly-like ground robot: the plant that the
//! training data are collected on and the controller is tested against.
//!
//! The pose follows the known unicycle kinematics of the paper's eq. 18,
//! `x' = v cos θ`, `y' = v sin θ`, `θ' = ω`. Speed and turn rate each have
//! unknown actuator dynamics driven by their own command, of exactly the
//! form the method assumes (eq. 2 and 19):
//!
//! ```text
//! ξ' = [f'(v, ω, u), ξ] · [k, −b] + η,     η ~ N(0, σ²)
//! ```
//!
//! with the nonlinear part `f'` that of a skid-steer drive behind a speed
//! loop whose motors saturate ([`ChannelDynamics`]): a `tanh` torque curve
//! of the tracking error `e = u − ξ` behind a soft deadband, with a gain
//! that droops with speed (back-EMF), less smoothed Coulomb friction
//! (rolling resistance, or skid resistance for turning); `k` is the share of
//! actuator effort that becomes acceleration (mass, grip) and `b` a viscous
//! drag. The two channels are coupled through `f'`: turning costs the speed
//! channel drive force, and driving forward eases the skid resistance to
//! turning.
//!
//! A [`Terrain`] holds both channels' parameters. Its presets stand for the
//! paper's surfaces: [`Terrain::training`] (the sand and gravel of the UTIAS
//! Mars Dome, where the training data were collected), [`Terrain::test`]
//! (the paved parking area of the closed-loop tests, Sec. V-A: more grip and
//! a much stiffer skid resistance, so both `k` and `f'` differ) and
//! [`Terrain::snow`] (little grip, weak traction-limited acceleration).
//!
//! [`Plant::step`] holds the command and one draw of the process noise for a
//! sample period (zero-order hold, as a drive controller at 10 Hz sees it)
//! and integrates with classic RK4 substeps; [`Plant::measure`] adds
//! Gaussian measurement noise. Everything is driven by a seeded ChaCha8
//! generator, so a run is a deterministic function of its seed.
//!
//! # Example
//!
//! ```
//! use infeat::{State, Twist};
//! use infeat_sim::plant::{MeasurementNoise, Plant, Terrain};
//!
//! let mut robot = Plant::new(Terrain::training(), State::default(), MeasurementNoise::none(), 7);
//! for _ in 0..50 {
//!     robot.step(Twist { v: 1.0, omega: 0.0 }, 0.1);
//! }
//! let s = robot.state();
//! assert!(s.twist.v > 0.5 && s.twist.v < 1.1);
//! assert!(s.pose.x > 2.0);
//! ```

use infeat::{Channel, Pose, State, Twist};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};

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

    fn check(&self, what: &'static str) -> Result<(), PlantError> {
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
            Err(PlantError::InvalidTerrain(what))
        }
    }
}

/// A surface the robot drives on: both channels' dynamics.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Terrain {
    /// Name for reports and logs.
    pub name: String,
    /// Speed channel, driven by `v_cmd`.
    pub speed: ChannelDynamics,
    /// Turn-rate channel, driven by `ω_cmd`.
    pub turn_rate: ChannelDynamics,
}

impl Terrain {
    /// Names accepted by [`Terrain::preset`].
    pub const PRESETS: [&'static str; 3] = ["training", "test", "snow"];

    /// Sand and gravel (the paper's UTIAS Mars Dome): the training terrain.
    /// Moderate grip, soft rolling resistance, rough (noisy) ride.
    pub fn training() -> Self {
        Self {
            name: "training".into(),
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
    /// more grip, so more of the drive becomes acceleration and the
    /// traction limit rises, little rolling resistance and a smooth ride, but
    /// a skid-steer scrubs hard on pavement: twice the skid resistance to
    /// turning and less of the turning effort arrives.
    pub fn test() -> Self {
        Self {
            name: "test".into(),
            speed: ChannelDynamics {
                gain: 1.25,
                saturation: 1.8,
                coulomb: 0.12,
                drag: 0.2,
                noise_std: 0.05,
                ..Self::training().speed
            },
            turn_rate: ChannelDynamics {
                gain: 0.8,
                coulomb: 0.6,
                coupling: 0.8,
                drag: 0.5,
                noise_std: 0.05,
                ..Self::training().turn_rate
            },
        }
    }

    /// Packed snow: little grip, so acceleration is traction-limited and
    /// sluggish, skid resistance low.
    pub fn snow() -> Self {
        Self {
            name: "snow".into(),
            speed: ChannelDynamics {
                gain: 0.7,
                saturation: 0.9,
                coulomb: 0.15,
                drag: 0.25,
                noise_std: 0.12,
                ..Self::training().speed
            },
            turn_rate: ChannelDynamics {
                gain: 0.9,
                saturation: 0.9,
                coulomb: 0.15,
                noise_std: 0.1,
                ..Self::training().turn_rate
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

    /// The dynamics of one channel.
    pub fn channel(&self, channel: Channel) -> &ChannelDynamics {
        match channel {
            Channel::Speed => &self.speed,
            Channel::TurnRate => &self.turn_rate,
        }
    }

    /// The noise-free rates `ξ' = [v', ω']` at body velocity `xi` under the
    /// command `command` (`command.v = v_cmd`, `command.omega = ω_cmd`).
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
        self.speed.check("speed channel")?;
        self.turn_rate.check("turn-rate channel")
    }
}

/// Standard deviations of the Gaussian noise [`Plant::measure`] adds, in SI
/// units (a stereo-camera localisation system, as on the paper's robot).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct MeasurementNoise {
    /// Position noise, m (x and y).
    pub position: f64,
    /// Heading noise, rad.
    pub heading: f64,
    /// Speed noise, m/s.
    pub speed: f64,
    /// Turn-rate noise, rad/s.
    pub turn_rate: f64,
}

impl MeasurementNoise {
    /// Exact measurements.
    pub fn none() -> Self {
        Self {
            position: 0.0,
            heading: 0.0,
            speed: 0.0,
            turn_rate: 0.0,
        }
    }

    fn check(&self) -> Result<(), PlantError> {
        let values = [self.position, self.heading, self.speed, self.turn_rate];
        if values.iter().all(|x| x.is_finite() && *x >= 0.0) {
            Ok(())
        } else {
            Err(PlantError::InvalidMeasurementNoise)
        }
    }
}

impl Default for MeasurementNoise {
    /// Visual-odometry-like noise: 1 cm, 0.1°, 3 mm/s, 3 mrad/s.
    fn default() -> Self {
        Self {
            position: 0.01,
            heading: 0.002,
            speed: 0.003,
            turn_rate: 0.003,
        }
    }
}

/// Why a plant could not be built or stepped.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PlantError {
    /// A terrain parameter is non-finite or negative, or a scale not
    /// positive; names the channel.
    InvalidTerrain(&'static str),
    /// A measurement-noise standard deviation is non-finite or negative.
    InvalidMeasurementNoise,
}

impl std::fmt::Display for PlantError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            PlantError::InvalidTerrain(what) => write!(
                f,
                "invalid terrain ({what}): parameters must be finite and non-negative, scales positive"
            ),
            PlantError::InvalidMeasurementNoise => {
                write!(f, "measurement noise must be finite and non-negative")
            }
        }
    }
}

impl std::error::Error for PlantError {}

/// The simulated robot: true state, terrain, noise and its random stream.
#[derive(Debug, Clone)]
pub struct Plant {
    terrain: Terrain,
    state: State<f64>,
    measurement_noise: MeasurementNoise,
    substeps: usize,
    rng: ChaCha8Rng,
}

impl Plant {
    /// RK4 substeps per [`Plant::step`] by default (25 ms at 10 Hz).
    pub const DEFAULT_SUBSTEPS: usize = 4;

    /// A robot at `initial` on `terrain`; `seed` fixes every noise draw.
    /// Parameters are not checked here; see [`Plant::checked`].
    pub fn new(
        terrain: Terrain,
        initial: State<f64>,
        measurement_noise: MeasurementNoise,
        seed: u64,
    ) -> Self {
        Self {
            terrain,
            state: initial,
            measurement_noise,
            substeps: Self::DEFAULT_SUBSTEPS,
            rng: ChaCha8Rng::seed_from_u64(seed),
        }
    }

    /// [`Plant::new`] after validating the terrain and the noise.
    pub fn checked(
        terrain: Terrain,
        initial: State<f64>,
        measurement_noise: MeasurementNoise,
        seed: u64,
    ) -> Result<Self, PlantError> {
        terrain.validate()?;
        measurement_noise.check()?;
        Ok(Self::new(terrain, initial, measurement_noise, seed))
    }

    /// Sets the RK4 substeps per [`Plant::step`] (at least 1).
    pub fn with_substeps(mut self, substeps: usize) -> Self {
        self.substeps = substeps.max(1);
        self
    }

    /// The terrain.
    pub fn terrain(&self) -> &Terrain {
        &self.terrain
    }

    /// Moves the robot onto another terrain, keeping its state (a terrain
    /// change during a run).
    pub fn set_terrain(&mut self, terrain: Terrain) {
        self.terrain = terrain;
    }

    /// The true state.
    pub fn state(&self) -> State<f64> {
        self.state
    }

    /// Replaces the true state.
    pub fn set_state(&mut self, state: State<f64>) {
        self.state = state;
    }

    /// Applies `command` (`v_cmd`, `ω_cmd`) for `dt` seconds with one draw of
    /// the process noise held over the interval, and returns the new true
    /// state. A non-finite or non-positive `dt` leaves the state unchanged.
    pub fn step(&mut self, command: Twist<f64>, dt: f64) -> State<f64> {
        if !(dt.is_finite() && dt > 0.0) {
            return self.state;
        }
        let noise = Twist {
            v: self.terrain.speed.noise_std * self.gaussian(),
            omega: self.terrain.turn_rate.noise_std * self.gaussian(),
        };
        let h = dt / self.substeps as f64;
        let mut s = to_array(&self.state);
        for _ in 0..self.substeps {
            s = self.rk4(&s, &command, &noise, h);
        }
        self.state = from_array(&s);
        self.state
    }

    /// The true state with measurement noise added.
    pub fn measure(&mut self) -> State<f64> {
        let n = self.measurement_noise;
        let s = self.state;
        State {
            pose: Pose {
                x: s.pose.x + n.position * self.gaussian(),
                y: s.pose.y + n.position * self.gaussian(),
                theta: s.pose.theta + n.heading * self.gaussian(),
            },
            twist: Twist {
                v: s.twist.v + n.speed * self.gaussian(),
                omega: s.twist.omega + n.turn_rate * self.gaussian(),
            },
        }
    }

    fn gaussian(&mut self) -> f64 {
        StandardNormal.sample(&mut self.rng)
    }

    fn derivative(&self, s: &[f64; 5], command: &Twist<f64>, noise: &Twist<f64>) -> [f64; 5] {
        let [_, _, theta, v, omega] = *s;
        let rates = self.terrain.mean_rates(&Twist { v, omega }, command);
        [
            v * theta.cos(),
            v * theta.sin(),
            omega,
            rates.v + noise.v,
            rates.omega + noise.omega,
        ]
    }

    fn rk4(&self, s: &[f64; 5], command: &Twist<f64>, noise: &Twist<f64>, h: f64) -> [f64; 5] {
        let along = |base: &[f64; 5], k: &[f64; 5], c: f64| -> [f64; 5] {
            std::array::from_fn(|i| base[i] + c * k[i])
        };
        let k1 = self.derivative(s, command, noise);
        let k2 = self.derivative(&along(s, &k1, 0.5 * h), command, noise);
        let k3 = self.derivative(&along(s, &k2, 0.5 * h), command, noise);
        let k4 = self.derivative(&along(s, &k3, h), command, noise);
        std::array::from_fn(|i| s[i] + h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]))
    }
}

fn to_array(s: &State<f64>) -> [f64; 5] {
    [s.pose.x, s.pose.y, s.pose.theta, s.twist.v, s.twist.omega]
}

fn from_array(s: &[f64; 5]) -> State<f64> {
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn actuator_is_increasing_in_the_command() {
        for terrain in Terrain::PRESETS.iter().filter_map(|n| Terrain::preset(n)) {
            for channel in Channel::ALL {
                let dyn_ = terrain.channel(channel);
                for &(own, other) in &[(0.0, 0.0), (0.8, -0.4), (-0.3, 0.9)] {
                    let mut last = f64::NEG_INFINITY;
                    for i in 0..=200 {
                        let u = -1.5 + 3.5 * i as f64 / 200.0;
                        let a = dyn_.actuator(channel, own, other, u);
                        assert!(
                            a > last,
                            "{} {channel:?} not increasing at u = {u}",
                            terrain.name
                        );
                        last = a;
                    }
                }
            }
        }
    }

    #[test]
    fn same_seed_same_run_other_seed_other_run() {
        let run = |seed| {
            let mut p = Plant::new(
                Terrain::training(),
                State::default(),
                MeasurementNoise::default(),
                seed,
            );
            (0..20)
                .map(|_| {
                    p.step(Twist { v: 1.0, omega: 0.3 }, 0.1);
                    p.measure()
                })
                .collect::<Vec<_>>()
        };
        assert_eq!(run(3), run(3));
        assert_ne!(run(3), run(4));
    }

    #[test]
    fn noise_free_straight_run_settles_below_the_command() {
        let mut terrain = Terrain::training();
        terrain.speed.noise_std = 0.0;
        terrain.turn_rate.noise_std = 0.0;
        let mut p = Plant::new(terrain, State::default(), MeasurementNoise::none(), 0);
        for _ in 0..200 {
            p.step(Twist { v: 1.0, omega: 0.0 }, 0.1);
        }
        let s = p.state();
        assert!(s.twist.v > 0.7 && s.twist.v < 1.0, "v = {}", s.twist.v);
        assert_eq!(s.pose.y, 0.0);
        assert!((s.pose.x - 20.0 * s.twist.v).abs() < 2.0);
    }

    #[test]
    fn invalid_parameters_are_rejected() {
        let mut t = Terrain::training();
        t.speed.deadband = 0.0;
        assert!(t.validate().is_err());
        let n = MeasurementNoise {
            speed: f64::NAN,
            ..MeasurementNoise::default()
        };
        assert_eq!(
            Plant::checked(Terrain::test(), State::default(), n, 0).map(|_| ()),
            Err(PlantError::InvalidMeasurementNoise)
        );
    }
}
