//! Closed-loop runs: the core's [`PaperController`] driving the simulated
//! [`Plant`] along a course, with every step logged and timed.
//!
//! The paper's four variants (Table I) are configurations of the same
//! controller, built here from one set of trained models:
//!
//! | variant | candidates |
//! | --- | --- |
//! | BLR | identity pair, adapting online model |
//! | DNN | learned pair, frozen online model |
//! | BLR-DNN | learned pair, adapting online model |
//! | MM | both of the above, selected online (uniform prior) |
//!
//! Every candidate's online model starts from the batch fit to the training
//! data (Sec. V: "initial values for the linear model parameters are
//! calculated using the dataset used to train the input-feature model
//! pairs"), its confidence cut to the memory of the online model's
//! forgetting ([`temper`](crate::learning::model_set::temper)): the raw
//! posterior of 25 000 samples would take about 55 s of driving before new
//! data moved it.
//!
//! [`run`] logs per step the true and measured state, the controller's
//! report, its wall time, the plan's predicted means and variances of both
//! channels (for the paper's M-RMSE/M-RMSZ, eq. 26), the model posterior and
//! the active candidate's online weights ([`StepRecord`]).

use std::time::Instant;

use infeat::blr::RecursiveBlr;
use infeat::controller::{
    CandidateModel, ControllerConfig, FeatureBounds, FeatureRef, PaperController, StepMode,
    StepReport, SwitchHandover,
};
use infeat::input_feature::{FeatureModel, InputFeatureModel, Refinement};
use infeat::path::{Path, SpeedProfile};
use infeat::smpc::{CostWeights, SmpcConfig};
use infeat::{Channel, Interval, Pose, Scalar, State, Twist};

use crate::learning::model_set::ModelSet;
use crate::world::course::{course_start, COURSE_POINTS};
use crate::world::plant::{MeasurementNoise, Plant, PlantConfig, Terrain, TerrainChange, Vehicle};

/// Horizon of the controller the simulator runs, [`PaperController`] (the
/// paper's sizes, which the firmware shares).
pub const HORIZON: usize = 30;

/// One of the paper's variants (Table I).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Variant {
    /// Identity pair with online adaptation.
    Blr,
    /// Learned pair, frozen online model.
    Dnn,
    /// Learned pair with online adaptation.
    BlrDnn,
    /// Online model selection between BLR and BLR-DNN.
    Mm,
}

impl Variant {
    /// All four, in the paper's order.
    pub const ALL: [Variant; 4] = [Variant::Blr, Variant::Dnn, Variant::BlrDnn, Variant::Mm];

    /// The name used in reports and `summary.json`.
    pub fn name(self) -> &'static str {
        match self {
            Variant::Blr => "BLR",
            Variant::Dnn => "DNN",
            Variant::BlrDnn => "BLR-DNN",
            Variant::Mm => "MM",
        }
    }
}

/// The controller configuration the simulator uses for `M` candidates
/// ([`infeat::node::preset::config`], which the firmware shares less its
/// chip's work budget: a host run has no deadline), told the sensing's
/// noise and the drive's command latency, as a user who has calibrated
/// both would tell it.
pub fn controller_config<T: Scalar, const M: usize>(
    limits: [Interval<T>; 2],
    noise: &MeasurementNoise,
    latency_samples: usize,
) -> ControllerConfig<T, M> {
    // A tiny floor keeps the state covariance positive for noise-free runs.
    let mut config = infeat::node::preset::config(limits, noise.std().map(|s| T::of(s.max(1e-4))));
    config.command_latency = latency_samples.min(infeat::controller::MAX_COMMAND_LATENCY) as u8;
    config
}

/// The plan's predictions of one channel along the horizon: entry `i` is
/// the predicted mean and variance `plan_offset + i + 1` samples ahead (for
/// the paper's M-RMSE and M-RMSZ, eq. 26; see [`StepRecord::plan_offset`]).
pub type ChannelPrediction = ([f64; HORIZON], [f64; HORIZON]);

/// One logged step of a closed-loop run.
#[derive(Debug, Clone)]
pub struct StepRecord {
    /// Time since the run started, s.
    pub t: f64,
    /// True state before the command.
    pub state: State<f64>,
    /// The noisy measurement the controller was given.
    pub measured: State<f64>,
    /// The controller's report.
    pub report: StepReport<f64>,
    /// Wall time of `Controller::step`, µs.
    pub step_us: f64,
    /// Wall time of the same step's network evaluations, replayed alone, µs.
    pub learned_us: f64,
    /// Samples between this step and the plan's start: the command latency
    /// the controller was told, through which it carries the state before
    /// planning (0 without latency).
    pub plan_offset: usize,
    /// Predicted speed means and variances along the horizon, when this
    /// step's SMPC made a plan ([`StepMode::Optimal`]).
    pub predicted_v: Option<ChannelPrediction>,
    /// Predicted turn-rate means and variances, likewise.
    pub predicted_omega: Option<ChannelPrediction>,
    /// Predicted mean poses along the horizon, likewise (the plan the MCAP
    /// log shows).
    pub predicted_poses: Option<Box<[Pose<f64>; HORIZON]>>,
    /// Posterior probability of each candidate after this step (eq. 17; it
    /// changes every selection period).
    pub posterior: Vec<f64>,
    /// Each candidate's one-step log predictive density of the transition
    /// this step observed, as the selection recorded it (empty when the
    /// step observed none: the first sample, a gap, a stop).
    pub log_likelihoods: Vec<f64>,
    /// The same under each candidate's reference (as loaded) online
    /// models.
    pub reference_log_likelihoods: Vec<f64>,
    /// Distance the robot has driven, m (what terrain changes are
    /// scheduled by).
    pub travelled: f64,
    /// The active candidate's online model after this step's update, per
    /// channel (speed, turn rate): weights `[w_feature, w_state]` of eq. 19
    /// and the noise variance estimate `σ²`.
    pub online: [[f64; 3]; 2],
}

/// Settings of one run.
#[derive(Debug, Clone)]
pub struct RunConfig {
    /// The robot: drive model, geometry, loops, command latency.
    pub vehicle: Vehicle,
    /// Terrain the robot starts on.
    pub terrain: Terrain,
    /// Where along the way the terrain changes (by distance driven).
    pub terrain_changes: Vec<TerrainChange>,
    /// The localisation's noise, outliers and dropouts.
    pub noise: MeasurementNoise,
    /// Course waypoints.
    pub course: Vec<[f64; 2]>,
    /// Longest run, in samples.
    pub max_steps: usize,
    /// Seed of the plant's noise.
    pub seed: u64,
    /// The SMPC's cost weights.
    pub weights: CostWeights<f64>,
    /// The command latency the controller is told, samples (`None`: the
    /// vehicle's own, as a user who has measured it would tell it).
    pub told_latency: Option<usize>,
    /// What the SMPC starts from after a model switch.
    pub switch_handover: SwitchHandover,
    /// Where the SMPC's feature bounds come from.
    pub feature_bounds: FeatureBounds,
    /// The SMPC's speed reference (`None`: the default profile).
    pub speed_profile: Option<SpeedProfile<f64>>,
}

impl RunConfig {
    /// A run on `course` on one terrain of the plant `plant`, with its
    /// vehicle and sensing.
    pub fn on(
        plant: &PlantConfig,
        terrain: Terrain,
        course: Vec<[f64; 2]>,
        max_steps: usize,
        seed: u64,
    ) -> Self {
        Self {
            vehicle: plant.vehicle,
            terrain,
            terrain_changes: Vec::new(),
            noise: plant.sensing,
            course,
            max_steps,
            seed,
            weights: SmpcConfig::<f64>::default().weights,
            told_latency: None,
            switch_handover: SwitchHandover::default(),
            feature_bounds: FeatureBounds::default(),
            speed_profile: None,
        }
    }
}

impl RunConfig {
    /// The SMPC configuration a run is scored with: the default weights
    /// (so that runs with other weights stay comparable) and the run's
    /// speed reference.
    pub fn scoring(&self) -> SmpcConfig<f64> {
        SmpcConfig {
            speed_profile: self.speed_profile.unwrap_or_default(),
            ..SmpcConfig::default()
        }
    }
}

/// Runs `candidates` on the plant until the course is finished or
/// `max_steps` pass, in scalar `T` (the models are cast from `f64`). The
/// controller is told the drive's latency ([`controller_config`]): its
/// online models learn each transition from the command that acted over
/// it, and it plans from the state the commands in flight lead to.
pub fn run<T: Scalar, const M: usize>(
    candidates: &[CandidateModel<f64>; M],
    limits: [Interval<f64>; 2],
    cfg: &RunConfig,
) -> anyhow::Result<(Vec<StepRecord>, [CandidateModel<f64>; M])> {
    let mut ctrl = controller::<T, M>(candidates, limits, cfg)?;
    let mut plant = plant(cfg)?;
    let log = drive(&mut ctrl, &mut plant, cfg.max_steps);
    // Hand the adapted online models back in f64 (for the next lap).
    let mut out = candidates.clone();
    for (o, c) in out.iter_mut().zip(ctrl.candidates()) {
        for ch in 0..2 {
            o.online[ch] = c.online[ch]
                .cast::<f64>()
                .map_err(|e| anyhow::anyhow!("{e}"))?;
        }
    }
    Ok((log, out))
}

/// The controller [`run`] drives with: `candidates` cast to `T`, on
/// `cfg`'s course, told the drive's latency ([`controller_config`]).
pub fn controller<T: Scalar, const M: usize>(
    candidates: &[CandidateModel<f64>; M],
    limits: [Interval<f64>; 2],
    cfg: &RunConfig,
) -> anyhow::Result<Box<PaperController<T, M>>> {
    let cast = |c: &CandidateModel<f64>| -> anyhow::Result<CandidateModel<T>> {
        let f = |m: &FeatureModel<f64>| {
            m.cast::<T>(Refinement::default())
                .map_err(|e| anyhow::anyhow!("{e}"))
        };
        let o = |b: &RecursiveBlr<f64, 2>| b.cast::<T>().map_err(|e| anyhow::anyhow!("{e}"));
        Ok(CandidateModel {
            features: [f(&c.features[0])?, f(&c.features[1])?],
            online: [o(&c.online[0])?, o(&c.online[1])?],
            adapt: c.adapt,
        })
    };
    let cands: Vec<CandidateModel<T>> =
        candidates.iter().map(cast).collect::<anyhow::Result<_>>()?;
    let cands: [CandidateModel<T>; M] = cands
        .try_into()
        .map_err(|_| anyhow::anyhow!("candidate count"))?;
    let pts: Vec<[T; 2]> = cfg
        .course
        .iter()
        .map(|p| [T::of(p[0]), T::of(p[1])])
        .collect();
    let path = Path::<T, COURSE_POINTS>::new(&pts).map_err(|e| anyhow::anyhow!("course: {e}"))?;
    let tl = [
        Interval {
            lo: T::of(limits[0].lo),
            hi: T::of(limits[0].hi),
        },
        Interval {
            lo: T::of(limits[1].lo),
            hi: T::of(limits[1].hi),
        },
    ];
    let mut config = controller_config::<T, M>(
        tl,
        &cfg.noise,
        cfg.told_latency.unwrap_or(cfg.vehicle.latency_samples),
    );
    config.smpc.weights = cfg.weights.cast::<T>();
    config.switch_handover = cfg.switch_handover;
    config.feature_bounds = cfg.feature_bounds;
    if let Some(p) = cfg.speed_profile {
        config.smpc.speed_profile =
            SpeedProfile::new(T::of(p.v_max()), T::of(p.a_lat_max()), T::of(p.decel()))
                .map_err(|e| anyhow::anyhow!("speed profile: {e}"))?;
    }
    Ok(Box::new(
        PaperController::<T, M>::new(config, cands, path).map_err(|e| anyhow::anyhow!("{e}"))?,
    ))
}

/// The plant [`run`] drives: `cfg`'s, at rest at its course's start.
pub fn plant(cfg: &RunConfig) -> anyhow::Result<Plant> {
    let initial = course_start(&cfg.course);
    Ok(Plant::checked(
        cfg.vehicle,
        cfg.terrain.clone(),
        initial,
        cfg.noise,
        cfg.seed,
    )?
    .with_terrain_changes(&cfg.terrain_changes)?)
}

/// Drives `plant` with `ctrl` from where both stand until the controller
/// reports the path finished or `max_steps` pass, logging every step
/// (times from this call's start). The finishing step's command is not
/// applied: the caller stops the robot or starts it again.
pub fn drive<T: Scalar, const M: usize>(
    ctrl: &mut PaperController<T, M>,
    plant: &mut Plant,
    max_steps: usize,
) -> Vec<StepRecord> {
    let dt = ctrl.config().smpc.dt.to_f64();
    let mut log = Vec::with_capacity(max_steps.min(100_000));
    let mut previous: Option<(Twist<T>, [T; 2])> = None;
    for k in 0..max_steps {
        let truth = plant.state();
        let m = plant.measure();
        let measured = State {
            pose: Pose {
                x: T::of(m.pose.x),
                y: T::of(m.pose.y),
                theta: T::of(m.pose.theta),
            },
            twist: Twist {
                v: T::of(m.twist.v),
                omega: T::of(m.twist.omega),
            },
        };
        let seen = ctrl.selector().samples_seen();
        let t0 = Instant::now();
        let report = ctrl.step(&measured);
        let step_us = t0.elapsed().as_secs_f64() * 1e6;
        let learned_us = replay_learned(ctrl, previous, &measured, &report);
        let cmd = [report.command.v, report.command.omega];
        previous = Some((measured.twist, cmd));
        let fresh = ctrl.selector().samples_seen() != seen;
        let observed = |k: usize| -> Vec<f64> {
            if fresh {
                ctrl.last_log_likelihoods()[k]
                    .iter()
                    .map(|x| x.to_f64())
                    .collect()
            } else {
                Vec::new()
            }
        };
        // Only a plan made at this step predicts from this measurement.
        let plan = ctrl.plan().filter(|_| report.mode == StepMode::Optimal);
        let prediction = |c: usize| {
            plan.map(|p| {
                let mut mean = [0.0; HORIZON];
                let mut var = [0.0; HORIZON];
                for i in 0..HORIZON {
                    mean[i] = p.states[i].twist.get(Channel::ALL[c]).to_f64();
                    var[i] = p.variance[c][i].to_f64();
                }
                (mean, var)
            })
        };
        log.push(StepRecord {
            t: k as f64 * dt,
            state: truth,
            measured: m,
            report: report_f64(&report),
            step_us,
            learned_us,
            plan_offset: usize::from(ctrl.config().command_latency),
            log_likelihoods: observed(0),
            reference_log_likelihoods: observed(1),
            travelled: plant.travelled(),
            predicted_v: prediction(0),
            predicted_omega: prediction(1),
            predicted_poses: plan.map(|p| {
                Box::new(std::array::from_fn(|i| {
                    let q = &p.states[i].pose;
                    Pose {
                        x: q.x.to_f64(),
                        y: q.y.to_f64(),
                        theta: q.theta.to_f64(),
                    }
                }))
            }),
            posterior: ctrl
                .selector()
                .posterior()
                .iter()
                .map(|p| p.to_f64())
                .collect(),
            online: ctrl
                .candidates()
                .get(report.active)
                .map_or([[f64::NAN; 3]; 2], |c| {
                    let row = |b: &RecursiveBlr<T, 2>| {
                        [
                            b.weights()[0].to_f64(),
                            b.weights()[1].to_f64(),
                            b.noise_variance().to_f64(),
                        ]
                    };
                    [row(&c.online[0]), row(&c.online[1])]
                }),
        });
        if report.mode == StepMode::Finished {
            break;
        }
        plant.step(
            Twist {
                v: cmd[0].to_f64(),
                omega: cmd[1].to_f64(),
            },
            dt,
        );
    }
    log
}

/// [`run`] for one to four candidates given as a list, returning the
/// steps only.
pub fn run_candidates(
    candidates: Vec<CandidateModel<f64>>,
    limits: [Interval<f64>; 2],
    cfg: &RunConfig,
) -> anyhow::Result<Vec<StepRecord>> {
    fn fixed<const M: usize>(
        c: Vec<CandidateModel<f64>>,
    ) -> anyhow::Result<[CandidateModel<f64>; M]> {
        c.try_into()
            .map_err(|c: Vec<_>| anyhow::anyhow!("{M} candidates expected, got {}", c.len()))
    }
    Ok(match candidates.len() {
        1 => run::<f64, 1>(&fixed(candidates)?, limits, cfg)?.0,
        2 => run::<f64, 2>(&fixed(candidates)?, limits, cfg)?.0,
        3 => run::<f64, 3>(&fixed(candidates)?, limits, cfg)?.0,
        4 => run::<f64, 4>(&fixed(candidates)?, limits, cfg)?.0,
        n => anyhow::bail!("1 to 4 candidates supported, got {n}"),
    })
}

/// Replays, alone and timed, the network work the controller's step did:
/// every learned candidate's feature of the last command (for its online
/// model), then the active pair's reachable interval and inverse.
fn replay_learned<T: Scalar, const M: usize>(
    ctrl: &PaperController<T, M>,
    previous: Option<(Twist<T>, [T; 2])>,
    measured: &State<T>,
    report: &StepReport<T>,
) -> f64 {
    let limits = ctrl.config().command_limits;
    let t0 = Instant::now();
    let mut sink = T::ZERO;
    if let Some((xi, cmd)) = previous {
        for cand in ctrl.candidates() {
            for (feature, u) in cand.features.iter().zip(cmd) {
                if let FeatureRef::Learned(l) = feature {
                    sink += l.feature(&xi, u);
                }
            }
        }
    }
    if let Some(active) = ctrl
        .candidates()
        .get(report.active)
        .filter(|_| report.mode == StepMode::Optimal)
    {
        for ((feature, limit), a) in active.features.iter().zip(&limits).zip(report.features) {
            if let FeatureRef::Learned(l) = feature {
                sink += l.reachable(&measured.twist, limit).lo;
                sink += l.command(&measured.twist, a, limit).command;
            }
        }
    }
    std::hint::black_box(sink);
    t0.elapsed().as_secs_f64() * 1e6
}

fn report_f64<T: Scalar>(r: &StepReport<T>) -> StepReport<f64> {
    let f = |x: T| x.to_f64();
    StepReport {
        command: infeat::controller::Command {
            v: f(r.command.v),
            omega: f(r.command.omega),
        },
        mode: r.mode,
        measurement: r.measurement,
        active: r.active,
        switched: r.switched.map(|s| infeat::model_selection::Switch {
            from: s.from,
            to: s.to,
            probability: f(s.probability),
        }),
        smpc: r.smpc.map(|i| infeat::smpc::SmpcInfo {
            qp_status: i.qp_status,
            qp_iterations: i.qp_iterations,
            passes: i.passes,
            accepted: i.accepted,
            warm_start_held: i.warm_start_held,
            hessian_refreshes: i.hessian_refreshes,
            qp_work: i.qp_work,
            budget_spent: i.budget_spent,
            merit_initial: f(i.merit_initial),
            merit_final: f(i.merit_final),
            max_violation: f(i.max_violation),
        }),
        smpc_error: r.smpc_error,
        features: [f(r.features[0]), f(r.features[1])],
        inversion_residual: [f(r.inversion_residual[0]), f(r.inversion_residual[1])],
        progress: f(r.progress),
        lateral_error: f(r.lateral_error),
        log_likelihood: f(r.log_likelihood),
    }
}

/// The candidates of a variant with their names.
pub fn candidates_of(
    models: &ModelSet,
    v: Variant,
) -> (Vec<CandidateModel<f64>>, Vec<&'static str>) {
    match v {
        Variant::Blr => (vec![models.identity_candidate()], vec!["BLR"]),
        Variant::Dnn => (vec![models.learned_candidate(false)], vec!["DNN"]),
        Variant::BlrDnn => (vec![models.learned_candidate(true)], vec!["BLR-DNN"]),
        Variant::Mm => (
            vec![models.identity_candidate(), models.learned_candidate(true)],
            vec!["BLR", "BLR-DNN"],
        ),
    }
}

/// Runs variant `v` of `models` in closed loop: its records and its
/// candidates' names.
pub fn run_variant(
    models: &ModelSet,
    v: Variant,
    limits: [Interval<f64>; 2],
    cfg: &RunConfig,
) -> anyhow::Result<(Vec<StepRecord>, Vec<&'static str>)> {
    let (cands, names) = candidates_of(models, v);
    Ok((run_candidates(cands, limits, cfg)?, names))
}
