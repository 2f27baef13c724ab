//! Generating a log on the simulated robot: random piecewise excitation of
//! each command channel (hold, ramp, oscillate, stop) within the command
//! limits, optionally on a jittered time grid.

use infeat::{Channel, Interval, State, Twist};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::error::DatasetError;
use super::limits::{as_fields, channel_limits, DEFAULT_COMMAND_LIMITS};
use super::log::Log;
use super::row::LogRow;
use crate::world::plant::{MeasurementNoise, Plant, Terrain, Vehicle};

/// Settings of [`generate`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GenerateConfig {
    /// Training samples (transitions); the log has one row more.
    pub samples: usize,
    /// Nominal sampling period, s.
    pub dt: f64,
    /// Each period is drawn uniformly from `dt · [1 − jitter, 1 + jitter]`
    /// (irregular logging); `0` for a regular grid, at most `0.9`.
    pub dt_jitter: f64,
    /// Shortest and longest excitation segment, s.
    pub segment_s: [f64; 2],
    /// Command limits, speed then turn rate; every command stays inside
    /// them.
    #[serde(with = "as_fields")]
    pub limits: [Interval<f64>; 2],
    /// Sensor noise added to the logged states (a dropout leaves its
    /// samples out of the log, as a logger would).
    pub measurement_noise: MeasurementNoise,
    /// The robot: drive model, geometry, loops, latency.
    pub vehicle: Vehicle,
    /// Seed of the excitation and the plant's noise.
    pub seed: u64,
}

impl Default for GenerateConfig {
    /// The paper's 25 042 samples at 10 Hz, default limits, the realistic
    /// vehicle and sensing ([`Vehicle::default`], [`MeasurementNoise::default`]).
    fn default() -> Self {
        Self {
            samples: 25_042,
            dt: 0.1,
            dt_jitter: 0.0,
            segment_s: [0.5, 4.0],
            limits: DEFAULT_COMMAND_LIMITS,
            measurement_noise: MeasurementNoise::default(),
            vehicle: Vehicle::default(),
            seed: 1,
        }
    }
}

impl GenerateConfig {
    /// The defaults with `samples` and `seed` on `plant`'s vehicle and
    /// sensing (drive `plant`'s terrains with it).
    pub fn on_plant(plant: &crate::world::plant::PlantConfig, samples: usize, seed: u64) -> Self {
        Self {
            samples,
            seed,
            measurement_noise: plant.sensing,
            vehicle: plant.vehicle,
            ..Self::default()
        }
    }

    fn check(&self) -> Result<(), DatasetError> {
        let [short, long] = self.segment_s;
        if !(self.dt.is_finite() && self.dt > 0.0) {
            return Err(DatasetError::InvalidConfig("dt must be positive"));
        }
        if !(0.0..=0.9).contains(&self.dt_jitter) {
            return Err(DatasetError::InvalidConfig("dt_jitter must be in [0, 0.9]"));
        }
        if !(short.is_finite() && long.is_finite() && short > 0.0 && short <= long) {
            return Err(DatasetError::InvalidConfig(
                "segment_s must be positive and ordered",
            ));
        }
        if channel_limits(&self.limits, Channel::Speed).is_none()
            || channel_limits(&self.limits, Channel::TurnRate).is_none()
        {
            return Err(DatasetError::InvalidConfig(
                "command limits must be finite and ordered",
            ));
        }
        Ok(())
    }
}

/// One excitation segment of one command channel.
#[derive(Debug, Clone, Copy)]
enum Segment {
    Hold(f64),
    Ramp {
        from: f64,
        to: f64,
        t0: f64,
        t1: f64,
    },
    Sine {
        centre: f64,
        amplitude: f64,
        period: f64,
        phase: f64,
    },
}

impl Segment {
    fn value(&self, t: f64) -> f64 {
        match *self {
            Segment::Hold(u) => u,
            Segment::Ramp { from, to, t0, t1 } => {
                let s = ((t - t0) / (t1 - t0)).clamp(0.0, 1.0);
                from + s * (to - from)
            }
            Segment::Sine {
                centre,
                amplitude,
                period,
                phase,
            } => centre + amplitude * (std::f64::consts::TAU * t / period + phase).sin(),
        }
    }
}

/// Random piecewise excitation of one command channel within `[lo, hi]`.
#[derive(Debug)]
struct Excitation {
    lo: f64,
    hi: f64,
    segment: Segment,
    ends_at: f64,
}

impl Excitation {
    fn new(limits: Interval<f64>) -> Self {
        Self {
            lo: limits.lo,
            hi: limits.hi,
            segment: Segment::Hold(0.0),
            ends_at: 0.0,
        }
    }

    fn command(&mut self, t: f64, segment_s: [f64; 2], rng: &mut ChaCha8Rng) -> f64 {
        if t >= self.ends_at {
            let current = self.segment.value(t).clamp(self.lo, self.hi);
            let length = rng.random_range(segment_s[0]..=segment_s[1]);
            let level = rng.random_range(self.lo..=self.hi);
            let kind: f64 = rng.random();
            self.segment = if kind < 0.1 {
                Segment::Hold(0.0_f64.clamp(self.lo, self.hi))
            } else if kind < 0.55 {
                Segment::Hold(level)
            } else if kind < 0.85 {
                Segment::Ramp {
                    from: current,
                    to: level,
                    t0: t,
                    t1: t + length,
                }
            } else {
                let room = (level - self.lo).min(self.hi - level);
                Segment::Sine {
                    centre: level,
                    amplitude: rng.random_range(0.0..=room.max(0.0)),
                    period: rng.random_range(1.0..=6.0),
                    phase: rng.random_range(0.0..std::f64::consts::TAU),
                }
            };
            self.ends_at = t + length;
        }
        self.segment.value(t).clamp(self.lo, self.hi)
    }
}

/// Drives a [`Plant`] on `terrain` from rest at the origin with random
/// excitation (see the [module docs](super)) and logs `samples + 1` measured
/// rows (driving on through a dropout, whose samples are not logged).
/// Deterministic in `config.seed`.
pub fn generate(terrain: &Terrain, config: &GenerateConfig) -> Result<Log, DatasetError> {
    generate_observed(terrain, config, None)
}

/// [`generate`], counting each sample on `progress` (a job of
/// `config.samples + 1` steps).
pub fn generate_observed(
    terrain: &Terrain,
    config: &GenerateConfig,
    progress: Option<&crate::world::progress::Progress>,
) -> Result<Log, DatasetError> {
    // Checked: both limits finite and ordered.
    config.check()?;
    let [v_limits, omega_limits] = config.limits;
    // Separate streams so that the excitation does not shift when the
    // plant's noise model draws differently.
    let mut rng = ChaCha8Rng::seed_from_u64(config.seed);
    let plant_seed = rng.random::<u64>();
    let mut plant = Plant::checked(
        config.vehicle,
        terrain.clone(),
        State::default(),
        config.measurement_noise,
        plant_seed,
    )?;
    let mut v_excitation = Excitation::new(v_limits);
    let mut omega_excitation = Excitation::new(omega_limits);

    let mut rows = Vec::with_capacity(config.samples.saturating_add(1));
    let mut t = 0.0;
    // Until `samples + 1` rows are logged: a dropout's samples are driven
    // but not logged.
    while rows.len() <= config.samples {
        let command = Twist {
            v: v_excitation.command(t, config.segment_s, &mut rng),
            omega: omega_excitation.command(t, config.segment_s, &mut rng),
        };
        let measured = plant.measure();
        if measured.twist.v.is_finite() {
            rows.push(LogRow::new(t, &measured, &command));
            if let Some(p) = progress {
                p.inc(|| format!("t = {t:.0} s"));
            }
        }
        if rows.len() <= config.samples {
            let jitter = if config.dt_jitter > 0.0 {
                rng.random_range(-config.dt_jitter..=config.dt_jitter)
            } else {
                0.0
            };
            let dt = config.dt * (1.0 + jitter);
            plant.step(command, dt);
            t += dt;
        }
    }
    Log::new(rows)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn generated_commands_stay_within_limits_and_vary() {
        let config = GenerateConfig {
            samples: 2000,
            ..GenerateConfig::default()
        };
        let log = generate(&Terrain::training(), &config).expect("generates");
        let [v, omega] = config.limits;
        let (mut lo_v, mut hi_v) = (f64::INFINITY, f64::NEG_INFINITY);
        for r in log.rows() {
            assert!(r.v_cmd >= v.lo && r.v_cmd <= v.hi);
            assert!(r.omega_cmd >= omega.lo && r.omega_cmd <= omega.hi);
            lo_v = lo_v.min(r.v_cmd);
            hi_v = hi_v.max(r.v_cmd);
        }
        assert!(hi_v - lo_v > 1.5, "speed commands span only {lo_v}..{hi_v}");
        assert_eq!(log, generate(&Terrain::training(), &config).expect("again"));
    }

    #[test]
    fn jittered_periods_are_used_as_logged() {
        let config = GenerateConfig {
            samples: 50,
            dt_jitter: 0.3,
            ..GenerateConfig::default()
        };
        let log = generate(&Terrain::training(), &config).expect("generates");
        let tr = log.transitions();
        assert!(tr.iter().any(|t| (t.dt - 0.1).abs() > 0.01));
        for (t, w) in tr.iter().zip(log.rows().windows(2)) {
            assert_eq!(t.dt, w[1].t - w[0].t);
            assert_eq!(t.rate.v, (w[1].v - w[0].v) / t.dt);
        }
    }

    /// The limits keep the named fields of their serialised form.
    #[test]
    fn limits_serialise_as_named_fields() {
        let config = GenerateConfig::default();
        let json = serde_json::to_value(&config).expect("serialises");
        assert_eq!(
            json["limits"],
            serde_json::json!({"v_min": -0.5, "v_max": 1.6, "omega_min": -1.0, "omega_max": 1.0})
        );
        let back: GenerateConfig = serde_json::from_value(json).expect("reads back");
        assert_eq!(back, config);
    }
}
