//! Lap after lap: one controller, its online models never reset, drives
//! the course again and again, with a controlled stop between laps —
//! held while estimates keep streaming — and a start, as the node does.
//!
//! The question is whether a lap depends on what came before it: every
//! lap's lateral RMS must stay within [`LAP_TOLERANCE`] of lap 1's, and
//! the stop must leave the online models and the selection exactly as the
//! lap left them.
//!
//! A start is the node's start from stop: [`Controller::restart`] (the path
//! from its beginning, the plan dropped) and [`Controller::resume`] (the
//! selection's window and the transition it would learn next dropped; the
//! online models, the posterior and the command history kept). The next lap starts from where the robot
//! stands. On a closed course (its last waypoint on its first, as the test
//! course is) that is the start; on an open one the robot is placed at the
//! start, at rest, before the start.
//!
//! [`Controller::restart`]: infeat::controller::Controller::restart
//! [`Controller::resume`]: infeat::controller::Controller::resume

use std::path::PathBuf;

use anyhow::Context;
use infeat::blr::RecursiveBlr;
use infeat::controller::{CandidateModel, PaperController};
use infeat::smpc::SmpcConfig;
use infeat::{Interval, Pose, State, Twist};
use serde::Serialize;

use crate::learning::model_file::ModelFile;
use crate::learning::model_set::ModelSet;
use crate::running::closed_loop::{
    candidates_of, controller, drive, plant, RunConfig, StepRecord, Variant,
};
use crate::running::metrics::analyse;
use crate::wire::laps::{node_laps, NodeSnapshot};
use crate::world::course::{course_length, course_start, test_course};
use crate::world::dataset::GenerateConfig;
use crate::world::plant::{Plant, PlantConfig};
use crate::world::progress::Progress;

use super::demo::networks::{data_stage, networks_stage};
use super::demo::DemoConfig;

/// Every lap's lateral RMS within this share of lap 1's.
pub const LAP_TOLERANCE: f64 = 0.10;

/// The variants driven lap after lap.
pub const LAP_VARIANTS: [Variant; 2] = [Variant::Mm, Variant::BlrDnn];

/// A course is closed when its last waypoint is this close to its first, m.
pub const CLOSED_WITHIN_M: f64 = 1e-6;

/// Settings of [`run_laps`]: what `infeat-sim laps`'s flags set.
#[derive(Debug, Clone, PartialEq)]
pub struct LapsConfig {
    /// The simulated robot; it drives on its test terrain.
    pub plant: PlantConfig,
    /// Use this model file instead of training on `plant`.
    pub models: Option<PathBuf>,
    /// Training samples (when training).
    pub samples: usize,
    /// Forward-model epochs when training (`None`: the default).
    pub epochs: Option<usize>,
    /// Seed of the data and the training; the plant seeds are the demo's
    /// (`seed + 7` onwards), so that lap 1 is the demo's test-terrain run.
    pub seed: u64,
    /// Plant seeds per variant.
    pub seeds: usize,
    /// Laps per run.
    pub laps: usize,
    /// How long each stop between laps is held, s.
    pub stop_s: f64,
    /// Step limit of each lap (10 Hz).
    pub max_steps: usize,
    /// The course's waypoints.
    pub course: Vec<[f64; 2]>,
    /// The variants driven.
    pub variants: Vec<Variant>,
    /// Also drive MM lap after lap on the node behind TCP, with the
    /// firmware's model file and its two candidates ([`node_variant`]).
    pub node: bool,
    /// A fresh controller for every lap (the same plant and its noise
    /// stream): the experiment that separates what a lap inherits from
    /// the laps before it from what its own noise does.
    pub fresh_each_lap: bool,
}

impl Default for LapsConfig {
    fn default() -> Self {
        Self {
            plant: PlantConfig::default(),
            models: None,
            samples: GenerateConfig::default().samples,
            epochs: None,
            seed: 1,
            seeds: 3,
            laps: 5,
            stop_s: 10.0,
            max_steps: 3000,
            course: test_course(),
            variants: LAP_VARIANTS.to_vec(),
            node: false,
            fresh_each_lap: false,
        }
    }
}

/// One lap's figures.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Lap {
    /// 1 for the first.
    pub lap: usize,
    /// Whether the controller finished the course.
    pub completed: bool,
    /// Time to the finish, s.
    pub time_s: f64,
    /// Lateral RMS of the true position, m.
    pub lateral_rms_m: f64,
    /// Largest lateral error, m.
    pub lateral_max_m: f64,
    /// Cumulative cost, scored with the default weights.
    pub cumulative_cost: f64,
    /// Model switches during the lap.
    pub switches: usize,
    /// Lateral RMS over lap 1's.
    pub rms_ratio: f64,
    /// Cumulative cost over lap 1's.
    pub cost_ratio: f64,
    /// How far from the course's start the robot stood when the lap began, m.
    pub start_offset_m: f64,
    /// The active candidate's online models at the lap's end, per channel
    /// (speed, turn rate): `[w_feature, w_state, σ²]`.
    pub online_end: [[f64; 3]; 2],
}

/// One stop between laps.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Stop {
    /// The lap it followed.
    pub after_lap: usize,
    /// Samples held, each with an estimate.
    pub samples: usize,
    /// Every candidate's online models after the stop equal to those
    /// before it.
    pub online_unchanged: bool,
    /// The posterior and the active candidate after the stop equal to
    /// those before it.
    pub selection_unchanged: bool,
    /// How far the robot rolled while stopped, m.
    pub rolled_m: f64,
    /// Its true speed at the end of the stop, m/s.
    pub final_speed: f64,
}

/// One variant's laps on one plant seed.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SeedLaps {
    /// Seed of the plant's noise.
    pub plant_seed: u64,
    /// The laps in order.
    pub laps: Vec<Lap>,
    /// The stops between them.
    pub stops: Vec<Stop>,
    /// Every lap completed and within [`LAP_TOLERANCE`] of lap 1's lateral
    /// RMS, either way: the verdict.
    pub met: bool,
    /// Every lap completed and at most [`LAP_TOLERANCE`] above lap 1's
    /// lateral RMS (a lap may be better by any margin).
    pub no_worse: bool,
}

/// One variant over the seeds.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct VariantLaps {
    /// Its name.
    pub variant: String,
    /// Its candidates' names.
    pub candidates: Vec<String>,
    /// Where it ran: `"in process"` or `"TCP node"`.
    pub runs_on: String,
    /// One entry per plant seed.
    pub seeds: Vec<SeedLaps>,
    /// Every seed met: the variant's verdict.
    pub met: bool,
}

impl SeedLaps {
    /// The laps and stops of one plant seed, with their verdicts.
    pub fn of(plant_seed: u64, laps: Vec<Lap>, stops: Vec<Stop>) -> Self {
        let all = |ok: fn(f64) -> bool| laps.iter().all(|l| l.completed && ok(l.rms_ratio));
        let met = all(|r| (r - 1.0).abs() <= LAP_TOLERANCE);
        let no_worse = all(|r| r <= 1.0 + LAP_TOLERANCE);
        Self {
            plant_seed,
            laps,
            stops,
            met,
            no_worse,
        }
    }
}

impl VariantLaps {
    /// A variant's runs, with its verdict.
    pub fn of(variant: &str, candidates: Vec<String>, runs_on: &str, seeds: Vec<SeedLaps>) -> Self {
        Self {
            variant: variant.to_owned(),
            candidates,
            runs_on: runs_on.to_owned(),
            met: seeds.iter().all(|s| s.met),
            seeds,
        }
    }

    /// Seeds on which the verdict is met.
    pub fn seeds_met(&self) -> usize {
        self.seeds.iter().filter(|s| s.met).count()
    }

    /// Seeds on which no lap is worse than lap 1 by more than the tolerance.
    pub fn seeds_no_worse(&self) -> usize {
        self.seeds.iter().filter(|s| s.no_worse).count()
    }
}

/// What [`run_laps`] found: `laps.json`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LapsReport {
    /// Where the models came from.
    pub model_source: String,
    /// The terrain driven on.
    pub terrain: String,
    /// The course's length, m.
    pub course_length_m: f64,
    /// Whether the course is closed (the next lap starts where the robot
    /// stands) or not (the robot is placed at the start).
    pub course_closed: bool,
    /// Laps per run.
    pub laps: usize,
    /// How long each stop was held, s.
    pub stop_s: f64,
    /// The verdict's tolerance on lap 1's lateral RMS.
    pub tolerance: f64,
    /// Every variant's runs.
    pub variants: Vec<VariantLaps>,
}

impl LapsReport {
    /// Whether every variant met the verdict on every seed.
    pub fn met(&self) -> bool {
        self.variants.iter().all(|v| v.seeds.iter().all(|s| s.met))
    }

    /// Whether every stop left the online models and the selection as they
    /// were.
    pub fn stops_invariant(&self) -> bool {
        self.variants.iter().all(|v| {
            v.seeds.iter().all(|s| {
                s.stops
                    .iter()
                    .all(|t| t.online_unchanged && t.selection_unchanged)
            })
        })
    }
}

/// Whether `course` ends where it starts.
pub fn is_closed(course: &[[f64; 2]]) -> bool {
    match (course.first(), course.last()) {
        (Some(a), Some(b)) if course.len() > 2 => {
            (a[0] - b[0]).hypot(a[1] - b[1]) <= CLOSED_WITHIN_M
        }
        _ => false,
    }
}

/// The models the laps drive with: `config.models`, or trained on
/// `config.plant` as the demo trains them. Also where they came from.
pub fn models_for(config: &LapsConfig) -> anyhow::Result<(ModelSet, String)> {
    match &config.models {
        Some(path) => {
            eprintln!("laps: loading the networks from {}", path.display());
            let file = ModelFile::load(path)
                .with_context(|| format!("loading the model file {}", path.display()))?;
            Ok((
                ModelSet::from_model_file(&file)?,
                format!("loaded from `{}`", path.display()),
            ))
        }
        None => {
            let demo = DemoConfig {
                samples: config.samples,
                seed: config.seed,
                epochs: config.epochs,
                plant: config.plant.clone(),
                ..DemoConfig::default()
            };
            let data = data_stage(&demo)?;
            let networks = networks_stage(&demo, &data)?;
            Ok((networks.models, networks.model_source))
        }
    }
}

/// Drives every variant of `config` lap after lap over its seeds, with the
/// models of [`models_for`].
pub fn run_laps(config: &LapsConfig) -> anyhow::Result<LapsReport> {
    let (models, model_source) = models_for(config)?;
    laps_with(config, &models, model_source)
}

/// [`run_laps`] with `models` given.
pub fn laps_with(
    config: &LapsConfig,
    models: &ModelSet,
    model_source: String,
) -> anyhow::Result<LapsReport> {
    anyhow::ensure!(config.laps >= 1, "at least one lap");
    anyhow::ensure!(
        config.stop_s.is_finite() && config.stop_s >= 0.0,
        "the stop's length must be finite and not negative"
    );
    let limits = models.command_limits::<f64>()?;
    let smpc = SmpcConfig::<f64>::default();
    let stop_samples = (config.stop_s / smpc.dt).round() as usize;
    let closed = is_closed(&config.course);
    let seeds = config.seeds.max(1);
    eprintln!(
        "laps: {} laps on the {} course ({:.0} m), {} s stops, {} seeds",
        config.laps,
        if closed { "closed" } else { "open" },
        course_length(&config.course),
        config.stop_s,
        seeds
    );
    let runs = config.variants.len() + usize::from(config.node);
    let progress = Progress::new("laps", (runs * seeds * config.laps) as u64);
    let mut variants = Vec::new();
    for &v in &config.variants {
        let (candidates, names) = candidates_of(models, v);
        let mut runs = Vec::new();
        for i in 0..seeds as u64 {
            let cfg = RunConfig::on(
                &config.plant,
                config.plant.terrains.test.clone(),
                config.course.clone(),
                config.max_steps,
                config.seed.wrapping_add(7).wrapping_add(i),
            );
            let drive = LapDrive {
                limits,
                cfg: &cfg,
                laps: config.laps,
                stop_samples,
                smpc: &smpc,
                closed,
                fresh: config.fresh_each_lap,
            };
            let (laps, stops) = drive.candidates(candidates.clone(), |lap| {
                progress.inc(|| {
                    format!(
                        "{} (plant seed {}) lap {}: lateral RMS {:.3} m ({:.2} of lap 1), {} switches",
                        v.name(),
                        cfg.seed,
                        lap.lap,
                        lap.lateral_rms_m,
                        lap.rms_ratio,
                        lap.switches
                    )
                })
            })?;
            runs.push(SeedLaps::of(cfg.seed, laps, stops));
        }
        variants.push(VariantLaps::of(
            v.name(),
            names.iter().map(|n| (*n).to_owned()).collect(),
            "in process",
            runs,
        ));
    }
    if config.node {
        variants.push(node_variant(config, stop_samples, &smpc, &progress)?);
    }
    Ok(LapsReport {
        model_source,
        terrain: config.plant.terrains.test.name.clone(),
        course_length_m: course_length(&config.course),
        course_closed: closed,
        laps: config.laps,
        stop_s: config.stop_s,
        tolerance: LAP_TOLERANCE,
        variants,
    })
}

/// One controller's laps on one plant seed.
#[derive(Debug, Clone, Copy)]
pub struct LapDrive<'a> {
    /// The command limits.
    pub limits: [Interval<f64>; 2],
    /// The run's settings (`max_steps` per lap).
    pub cfg: &'a RunConfig,
    /// Laps.
    pub laps: usize,
    /// Samples of each stop.
    pub stop_samples: usize,
    /// What the laps are scored with.
    pub smpc: &'a SmpcConfig<f64>,
    /// Whether the course is closed ([`is_closed`]).
    pub closed: bool,
    /// A fresh controller for every lap ([`LapsConfig::fresh_each_lap`]).
    pub fresh: bool,
}

impl LapDrive<'_> {
    /// Drives one to four `candidates`; `on_lap` sees each lap as it ends.
    pub fn candidates(
        &self,
        candidates: Vec<CandidateModel<f64>>,
        on_lap: impl FnMut(&Lap),
    ) -> anyhow::Result<(Vec<Lap>, Vec<Stop>)> {
        fn fixed<const M: usize>(
            c: Vec<CandidateModel<f64>>,
        ) -> anyhow::Result<[CandidateModel<f64>; M]> {
            c.try_into()
                .map_err(|c: Vec<_>| anyhow::anyhow!("{M} candidates expected, got {}", c.len()))
        }
        match candidates.len() {
            1 => self.drive::<1>(&fixed(candidates)?, on_lap),
            2 => self.drive::<2>(&fixed(candidates)?, on_lap),
            3 => self.drive::<3>(&fixed(candidates)?, on_lap),
            4 => self.drive::<4>(&fixed(candidates)?, on_lap),
            n => anyhow::bail!("1 to 4 candidates supported, got {n}"),
        }
    }

    /// The laps with `M` candidates: lap, stop, start, lap, …
    pub fn drive<const M: usize>(
        &self,
        candidates: &[CandidateModel<f64>; M],
        mut on_lap: impl FnMut(&Lap),
    ) -> anyhow::Result<(Vec<Lap>, Vec<Stop>)> {
        let cfg = self.cfg;
        let mut ctrl = controller::<f64, M>(candidates, self.limits, cfg)?;
        let mut plant = plant(cfg)?;
        let start = course_start(&cfg.course);
        let mut laps: Vec<Lap> = Vec::with_capacity(self.laps);
        let mut stops = Vec::new();
        for lap in 1..=self.laps {
            if lap > 1 {
                stops.push(self.stop(&mut ctrl, &mut plant, lap - 1));
                if !self.closed {
                    plant.set_state(start);
                }
                if self.fresh {
                    ctrl = controller::<f64, M>(candidates, self.limits, cfg)?;
                } else {
                    // The node's start from stop.
                    ctrl.restart();
                    ctrl.resume();
                }
            }
            let at = plant.state().pose;
            let records = drive(&mut ctrl, &mut plant, cfg.max_steps);
            let figures = lap_figures(
                lap,
                &records,
                &cfg.course,
                self.smpc,
                laps.first(),
                distance(&at, &start.pose),
            )?;
            on_lap(&figures);
            laps.push(figures);
        }
        Ok((laps, stops))
    }

    /// The controlled stop after lap `after_lap`, held for `stop_samples`
    /// with an estimate every sample while the plant is stepped with the
    /// stop's command.
    fn stop<const M: usize>(
        &self,
        ctrl: &mut PaperController<f64, M>,
        plant: &mut Plant,
        after_lap: usize,
    ) -> Stop {
        let dt = self.smpc.dt;
        let online = |c: &PaperController<f64, M>| -> Vec<[RecursiveBlr<f64, 2>; 2]> {
            c.candidates().iter().map(|k| k.online.clone()).collect()
        };
        let selection = |c: &PaperController<f64, M>| (c.active(), c.selector().posterior());
        let (online_before, selection_before) = (online(ctrl), selection(ctrl));
        let at = plant.state().pose;
        for _ in 0..self.stop_samples {
            let measured = plant.measure();
            let report = ctrl.stop_step(Some(&measured));
            plant.step(
                Twist {
                    v: report.command.v,
                    omega: report.command.omega,
                },
                dt,
            );
        }
        let end: State<f64> = plant.state();
        Stop {
            after_lap,
            samples: self.stop_samples,
            online_unchanged: online(ctrl) == online_before,
            selection_unchanged: selection(ctrl) == selection_before,
            rolled_m: distance(&at, &end.pose),
            final_speed: end.twist.v,
        }
    }
}

/// Lap `lap`'s figures from its steps `records`, its ratios to `first`
/// (lap 1's; `None` for lap 1 itself).
pub fn lap_figures(
    lap: usize,
    records: &[StepRecord],
    course: &[[f64; 2]],
    smpc: &SmpcConfig<f64>,
    first: Option<&Lap>,
    start_offset_m: f64,
) -> anyhow::Result<Lap> {
    let s = analyse("lap", records, course, smpc)?.summary;
    let ratio = |now: f64, lap1: Option<f64>| lap1.map_or(1.0, |l| now / l);
    Ok(Lap {
        lap,
        completed: s.completed,
        time_s: s.time_s,
        lateral_rms_m: s.lateral_rms_m,
        lateral_max_m: s.lateral_max_m,
        cumulative_cost: s.cumulative_cost,
        switches: records
            .iter()
            .filter(|r| r.report.switched.is_some())
            .count(),
        rms_ratio: ratio(s.lateral_rms_m, first.map(|l| l.lateral_rms_m)),
        cost_ratio: ratio(s.cumulative_cost, first.map(|l| l.cumulative_cost)),
        start_offset_m,
        online_end: records.last().map_or([[f64::NAN; 3]; 2], |r| r.online),
    })
}

/// MM lap after lap on the node behind TCP ([`crate::wire::laps`]): the
/// firmware's model file and its two candidates, `config.plant`'s test
/// terrain, the same plant seeds as in process.
pub fn node_variant(
    config: &LapsConfig,
    stop_samples: usize,
    smpc: &SmpcConfig<f64>,
    progress: &Progress,
) -> anyhow::Result<VariantLaps> {
    // The firmware's two candidates, in the model file's order.
    let names = vec!["BLR".to_owned(), "BLR-DNN".to_owned()];
    let start = course_start(&config.course);
    let mut runs = Vec::new();
    for i in 0..config.seeds.max(1) as u64 {
        let seed = config.seed.wrapping_add(7).wrapping_add(i);
        let driven = node_laps(
            &config.plant,
            &config.course,
            seed,
            config.laps,
            stop_samples,
            config.max_steps,
        )?;
        let mut laps: Vec<Lap> = Vec::new();
        for (k, records) in driven.laps.iter().enumerate() {
            let at = records.first().map_or(start.pose, |r| r.state.pose);
            let lap = lap_figures(
                k + 1,
                records,
                &config.course,
                smpc,
                laps.first(),
                distance(&at, &start.pose),
            )?;
            progress.inc(|| {
                format!(
                    "MM on the TCP node (plant seed {seed}) lap {}: lateral RMS {:.3} m ({:.2} of lap 1)",
                    lap.lap, lap.lateral_rms_m, lap.rms_ratio
                )
            });
            laps.push(lap);
        }
        let stops = driven
            .stops
            .iter()
            .enumerate()
            .map(|(k, st)| {
                let (b, a) = (st.before.as_ref(), st.after.as_ref());
                let same = |f: fn(&NodeSnapshot) -> Vec<u32>| match (b, a) {
                    (Some(b), Some(a)) => f(b) == f(a),
                    _ => false,
                };
                Stop {
                    after_lap: k + 1,
                    samples: st.answered,
                    online_unchanged: same(|s| {
                        s.weights
                            .iter()
                            .flatten()
                            .chain(&s.noise_variance)
                            .map(|x| x.to_bits())
                            .collect()
                    }),
                    selection_unchanged: same(|s| {
                        core::iter::once(u32::from(s.active))
                            .chain(s.posterior.iter().map(|x| x.to_bits()))
                            .collect()
                    }),
                    rolled_m: st.rolled_m,
                    final_speed: st.final_speed,
                }
            })
            .collect();
        runs.push(SeedLaps::of(seed, laps, stops));
    }
    Ok(VariantLaps::of(
        "MM",
        names,
        "TCP node (the firmware's model file, f32)",
        runs,
    ))
}

fn distance(a: &Pose<f64>, b: &Pose<f64>) -> f64 {
    (a.x - b.x).hypot(a.y - b.y)
}
