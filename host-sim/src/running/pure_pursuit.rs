//! The anchor a user runs today: a pure-pursuit path follower
//! (Coulter 1992) on the same plant, course, command limits and command
//! steps as the SMPC, swept over its lookahead and speed command.
//!
//! Each sample it projects the measured position onto the course, aims at
//! the point `lookahead` metres further along it and commands the arc that
//! reaches it: `ω_cmd = v_cmd · 2 sin α / L`, where `α` is the bearing of
//! that point from the robot's heading. The speed command is constant,
//! `speed`, ramped down as `√(2 a d)` over the last `d` metres with the
//! SMPC speed profile's braking deceleration `a`, so it stops at the end as
//! the SMPC does; the lap ends, as the controller's does, within 5 cm of
//! the end at below 5 cm/s. A lost measurement holds the last command.
//!
//! ```
//! use infeat_sim::running::closed_loop::RunConfig;
//! use infeat_sim::world::course::test_course;
//! use infeat_sim::world::plant::PlantConfig;
//! use infeat_sim::running::pure_pursuit::{lap, PurePursuit};
//!
//! let plant = PlantConfig::default();
//! let cfg = RunConfig::on(&plant, plant.terrains.test.clone(), test_course(), 3000, 1);
//! let pp = PurePursuit { lookahead: 1.5, speed: 1.0 };
//! let result = lap(&pp, &cfg, &PurePursuit::limits())?;
//! assert!(result.completed && result.lateral_rms_m < 0.5);
//! # Ok::<(), anyhow::Error>(())
//! ```

use infeat::path::{Path, SpeedProfile};
use infeat::smpc::SmpcConfig;
use infeat::{Interval, State, Twist};
use serde::Serialize;

use crate::running::closed_loop::RunConfig;
use crate::world::course::{course_start, COURSE_POINTS};
use crate::world::dataset::DEFAULT_COMMAND_LIMITS;
use crate::world::plant::Plant;

/// One pure-pursuit setting.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct PurePursuit {
    /// Lookahead distance along the course, m.
    pub lookahead: f64,
    /// Speed command, m/s.
    pub speed: f64,
}

/// Command range and per-sample command steps, as the SMPC's controller
/// has them.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PursuitLimits {
    /// `v_cmd` and `ω_cmd` ranges.
    pub command: [Interval<f64>; 2],
    /// Largest change of each command per sample.
    pub step: [f64; 2],
}

impl PurePursuit {
    /// The default command limits ([`DEFAULT_COMMAND_LIMITS`]) and the
    /// controller preset's command steps (0.2 m/s, 0.4 rad/s).
    pub fn limits() -> PursuitLimits {
        PursuitLimits {
            command: DEFAULT_COMMAND_LIMITS,
            step: [0.2, 0.4],
        }
    }

    /// The command for the measured state `m` at progress `s` on `path`.
    fn command(
        &self,
        path: &Path<f64, COURSE_POINTS>,
        m: &State<f64>,
        s: f64,
        decel: f64,
    ) -> Twist<f64> {
        let remaining = (path.length() - s).max(0.0);
        let target = path.point_at((s + self.lookahead).min(path.length()));
        let (dx, dy) = (target.x - m.pose.x, target.y - m.pose.y);
        let alpha = dy.atan2(dx) - m.pose.theta;
        let distance = dx.hypot(dy).max(1e-3);
        let v = if remaining < 0.05 {
            0.0
        } else {
            self.speed.min((2.0 * decel * remaining).sqrt().max(0.15))
        };
        Twist {
            v,
            omega: v * 2.0 * alpha.sin() / distance,
        }
    }
}

/// The figures of one pure-pursuit lap.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct LapResult {
    /// The setting.
    pub setting: PurePursuit,
    /// Plant seed.
    pub seed: u64,
    /// Reached the end of the course and stopped.
    pub completed: bool,
    /// Lap time, s.
    pub time_s: f64,
    /// RMS of the true lateral error, m.
    pub lateral_rms_m: f64,
    /// Largest true lateral error, m.
    pub lateral_max_m: f64,
    /// Mean true speed where the SMPC's speed reference is at its cap (the
    /// straights), m/s.
    pub straight_speed: f64,
}

/// Drives one lap of `cfg.course` with pure pursuit `pp`.
pub fn lap(pp: &PurePursuit, cfg: &RunConfig, limits: &PursuitLimits) -> anyhow::Result<LapResult> {
    let path =
        Path::<f64, COURSE_POINTS>::new(&cfg.course).map_err(|e| anyhow::anyhow!("course: {e}"))?;
    let smpc = SmpcConfig::<f64>::default();
    let profile: SpeedProfile<f64> = smpc.speed_profile;
    let dt = smpc.dt;
    let mut plant = Plant::checked(
        cfg.vehicle,
        cfg.terrain.clone(),
        course_start(&cfg.course),
        cfg.noise,
        cfg.seed,
    )?
    .with_terrain_changes(&cfg.terrain_changes)?;
    let (mut s_meas, mut s_true) = (0.0, 0.0);
    let mut command = Twist::default();
    let (mut sq, mut max, mut n) = (0.0, 0.0_f64, 0usize);
    let (mut straight_sum, mut straight_n) = (0.0, 0usize);
    let mut completed = false;
    let mut k = 0;
    while k < cfg.max_steps {
        let truth = plant.state();
        let true_proj = path.project([truth.pose.x, truth.pose.y], s_true, smpc.progress_window);
        s_true = true_proj.s;
        sq += true_proj.contouring * true_proj.contouring;
        max = max.max(true_proj.contouring.abs());
        n += 1;
        if profile.speed_ref(&path, s_true) >= profile.v_max() - 1e-9 {
            straight_sum += truth.twist.v;
            straight_n += 1;
        }
        let m = plant.measure();
        if m.pose.x.is_finite() {
            s_meas = path
                .project([m.pose.x, m.pose.y], s_meas, smpc.progress_window)
                .s;
            if path.length() - s_meas < 0.05 && m.twist.v.abs() < 0.05 {
                completed = true;
                break;
            }
            let wanted = pp.command(&path, &m, s_meas, profile.decel());
            let limit = |c: f64, last: f64, i: usize| {
                let l = limits.command[i];
                c.clamp(last - limits.step[i], last + limits.step[i])
                    .clamp(l.lo, l.hi)
            };
            command = Twist {
                v: limit(wanted.v, command.v, 0),
                omega: limit(wanted.omega, command.omega, 1),
            };
        }
        plant.step(command, dt);
        k += 1;
    }
    let n = n.max(1) as f64;
    Ok(LapResult {
        setting: *pp,
        seed: cfg.seed,
        completed,
        time_s: k as f64 * dt,
        lateral_rms_m: (sq / n).sqrt(),
        lateral_max_m: max,
        straight_speed: if straight_n == 0 {
            f64::NAN
        } else {
            straight_sum / straight_n as f64
        },
    })
}

/// Lookaheads of the sweep, m.
pub const LOOKAHEADS: [f64; 6] = [0.6, 0.9, 1.2, 1.6, 2.2, 3.0];
/// Speed commands of the sweep, m/s.
pub const SPEEDS: [f64; 6] = [0.6, 0.8, 1.0, 1.2, 1.4, 1.6];

/// One setting's laps over several seeds, summed up.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SettingSummary {
    /// The setting.
    pub setting: PurePursuit,
    /// Laps completed, of `laps`.
    pub completed: usize,
    /// Laps driven.
    pub laps: usize,
    /// Mean lap time, s.
    pub time_s: f64,
    /// Mean lateral RMS, m.
    pub lateral_rms_m: f64,
    /// Largest lateral error of any lap, m.
    pub lateral_max_m: f64,
    /// Mean straight speed, m/s.
    pub straight_speed: f64,
}

/// Every setting of [`LOOKAHEADS`] × [`SPEEDS`] on `cfg` with plant seeds
/// `cfg.seed ..` (`seeds` of them).
pub fn sweep(
    cfg: &RunConfig,
    seeds: usize,
    limits: &PursuitLimits,
) -> anyhow::Result<Vec<SettingSummary>> {
    let mut out = Vec::new();
    for &lookahead in &LOOKAHEADS {
        for &speed in &SPEEDS {
            let pp = PurePursuit { lookahead, speed };
            let laps = (0..seeds.max(1) as u64)
                .map(|i| {
                    lap(
                        &pp,
                        &RunConfig {
                            seed: cfg.seed.wrapping_add(i),
                            ..cfg.clone()
                        },
                        limits,
                    )
                })
                .collect::<anyhow::Result<Vec<_>>>()?;
            let n = laps.len() as f64;
            let mean = |f: fn(&LapResult) -> f64| laps.iter().map(f).sum::<f64>() / n;
            out.push(SettingSummary {
                setting: pp,
                completed: laps.iter().filter(|l| l.completed).count(),
                laps: laps.len(),
                time_s: mean(|l| l.time_s),
                lateral_rms_m: mean(|l| l.lateral_rms_m),
                lateral_max_m: laps.iter().map(|l| l.lateral_max_m).fold(0.0, f64::max),
                straight_speed: mean(|l| l.straight_speed),
            });
        }
    }
    Ok(out)
}

/// The settings on the front of lateral RMS against lap time among those
/// that completed every lap: none of them is both faster and more accurate
/// than another. Sorted by lap time.
pub fn front(settings: &[SettingSummary]) -> Vec<SettingSummary> {
    let done: Vec<SettingSummary> = settings
        .iter()
        .filter(|s| s.completed == s.laps)
        .cloned()
        .collect();
    crate::running::metrics::time_accuracy_front(&done, |s| (s.time_s, s.lateral_rms_m))
}

/// The most accurate setting that completed every lap at a mean lap time
/// of at most `time_s`.
pub fn best_within(settings: &[SettingSummary], time_s: f64) -> Option<&SettingSummary> {
    settings
        .iter()
        .filter(|s| s.completed == s.laps && s.time_s <= time_s)
        .min_by(|a, b| a.lateral_rms_m.total_cmp(&b.lateral_rms_m))
}
