//! Closed-loop runs: the core's [`Controller`] driving the simulated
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
//! forgetting ([`temper`]): the raw posterior of 25 000 samples would take
//! about 55 s of driving before new data moved it.
//!
//! [`run`] logs per step the true and measured state, the controller's
//! report, its wall time, the plan's predicted means and variances of both
//! channels (for the paper's M-RMSE/M-RMSZ, eq. 26), the model posterior and
//! the active candidate's online weights ([`StepRecord`]).

use std::time::Instant;

use infeat::blr::{Forgetting, NigPrior, RecursiveBlr};
use infeat::controller::{
    CandidateModel, Controller, ControllerConfig, FeatureBounds, StepMode, StepReport,
    SwitchHandover,
};
use infeat::input_feature::{
    FeatureModel, IdentityFeature, InputFeatureModel, LearnedFeature, Refinement,
};
use infeat::path::{Path, SpeedProfile};
use infeat::smpc::{CostWeights, SmpcConfig};
use infeat::{Channel, Interval, Pose, Scalar, State, Twist};
use nalgebra::{Matrix2, Vector2};

use crate::dataset::{ChannelData, CommandLimits, Log};
use crate::model_file::ModelFile;
use crate::plant::{MeasurementNoise, Plant, PlantConfig, Terrain, TerrainChange, Vehicle};
use crate::training::{identity_blr_samples, TrainedModels};
use infeat::model_file::OnlineRecord;

/// Horizon, selection window and path capacity of the simulated controller
/// (the paper's sizes).
pub const HORIZON: usize = 30;
/// Waypoint capacity of a course.
pub const COURSE_POINTS: usize = 256;

/// The controller the simulator runs, for `M` candidates.
pub type SimController<T, const M: usize> = Controller<T, M, 20, HORIZON, 60, 90, COURSE_POINTS>;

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

/// The forgetting of the online models the simulator builds (demo, `train`,
/// benchmarks): `λ_w = λ_σ = 0.995`, memories of about 200 samples (20 s at
/// 10 Hz). Measured on the realistic plant with the tuned weights (5 seeds
/// each, BLR-DNN over DNN, lateral RMS / cumulative cost) for λ_w = 0.99,
/// 0.995, 0.999: training terrain 0.86/0.89, 0.90/0.99, 1.00/1.03; test
/// terrain 0.90/0.80, 0.93/0.83, 1.05/0.93; sand → snow halfway 1.00/1.22,
/// 0.77/0.89, 0.95/0.92. Only 0.995 meets the demo's three adaptation
/// targets: a memory of 100 samples chases the noise of the finite-difference
/// targets (2 cm/s at 10 Hz is about 0.3 m/s²) and loses on the terrain
/// change; one of 1000 follows the change too slowly.
pub fn online_forgetting() -> Forgetting<f64> {
    Forgetting {
        weights: 0.995,
        noise: 0.995,
    }
}

/// How certain the initial online models are.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum InitialConfidence {
    /// The batch posterior of all training samples as it is.
    Batch,
    /// The batch posterior [`temper`]ed to the forgetting's memory (the
    /// default).
    ForgettingMemory,
}

/// The learned pairs and both pair kinds' initial online models.
#[derive(Debug, Clone)]
pub struct ModelSet {
    /// Learned forward and inverse networks, speed then turn rate.
    pub learned: [LearnedFeature<f64>; 2],
    /// Online models of the identity pair fitted to the training data.
    pub identity_online: [RecursiveBlr<f64, 2>; 2],
    /// Online models of the learned pair fitted to the training data.
    pub learned_online: [RecursiveBlr<f64, 2>; 2],
    /// Command limits the data were collected in and the controller obeys.
    pub limits: CommandLimits,
}

impl ModelSet {
    /// The trained pairs with both pair kinds' online models fitted to the
    /// training `log` ([`ModelSet::from_features`]).
    pub fn new(
        trained: TrainedModels,
        log: &Log,
        limits: CommandLimits,
        forgetting: Forgetting<f64>,
    ) -> anyhow::Result<Self> {
        Self::from_features(
            [
                trained.speed.learned_feature(),
                trained.turn_rate.learned_feature(),
            ],
            log,
            limits,
            forgetting,
        )
    }

    /// Everything a model file holds: the learned pairs, the command limits
    /// and both pair kinds' initial online models (no log needed).
    pub fn from_model_file(file: &ModelFile) -> anyhow::Result<Self> {
        let (learned, limits) = Self::pairs_of(file)?;
        let blr = |r: &OnlineRecord<f64>| {
            r.blr()
                .map_err(|e| anyhow::anyhow!("model file, initial online model: {e}"))
        };
        let pair = |rs: &[OnlineRecord<f64>; 2]| -> anyhow::Result<[RecursiveBlr<f64, 2>; 2]> {
            Ok([blr(&rs[0])?, blr(&rs[1])?])
        };
        Ok(Self {
            learned,
            identity_online: pair(&file.identity_online)?,
            learned_online: pair(&file.learned_online)?,
            limits,
        })
    }

    /// A model file's learned pairs (speed, turn rate) and command limits.
    pub fn pairs_of(file: &ModelFile) -> anyhow::Result<([LearnedFeature<f64>; 2], CommandLimits)> {
        let pair = |ch| {
            file.channel(ch)
                .learned_feature::<f64>(Refinement::default())
                .map_err(|e| anyhow::anyhow!("model file, {ch:?} channel: {e}"))
        };
        let (speed, turn) = (
            file.channel(Channel::Speed).limits,
            file.channel(Channel::TurnRate).limits,
        );
        let limits = CommandLimits {
            v_min: speed.lo,
            v_max: speed.hi,
            omega_min: turn.lo,
            omega_max: turn.hi,
        };
        Ok(([pair(Channel::Speed)?, pair(Channel::TurnRate)?], limits))
    }

    /// Both pair kinds' online models for the learned pairs `learned`
    /// (speed, turn rate), fitted to `log` by batch Bayesian linear
    /// regression from a weak prior (Sec. V: "initial values for the linear
    /// model parameters are calculated using the dataset used to train the
    /// input-feature model pairs"), then [`temper`]ed to the memory of
    /// `forgetting`.
    pub fn from_features(
        learned: [LearnedFeature<f64>; 2],
        log: &Log,
        limits: CommandLimits,
        forgetting: Forgetting<f64>,
    ) -> anyhow::Result<Self> {
        Self::with_confidence(
            learned,
            log,
            limits,
            forgetting,
            InitialConfidence::ForgettingMemory,
        )
    }

    /// As [`ModelSet::from_features`], with the initial online models'
    /// confidence chosen by `confidence`.
    pub fn with_confidence(
        learned: [LearnedFeature<f64>; 2],
        log: &Log,
        limits: CommandLimits,
        forgetting: Forgetting<f64>,
        confidence: InitialConfidence,
    ) -> anyhow::Result<Self> {
        // Weak prior: w ≈ (1, 0) (feature = acceleration), wide, with a
        // noise scale of order (0.3 m/s²)²; the data dominate it at once.
        let prior = NigPrior {
            mean: Vector2::new(1.0, 0.0),
            covariance: Matrix2::identity() * 10.0,
            a: 2.0,
            b: 0.1,
        };
        let fit = |samples: Vec<([f64; 2], f64)>| {
            let n = samples.len();
            let batch = RecursiveBlr::from_batch(
                prior,
                forgetting,
                samples
                    .into_iter()
                    .map(|([a, b], y)| (Vector2::new(a, b), y)),
            )
            .map_err(|e| anyhow::anyhow!("initial online model: {e}"))?;
            match confidence {
                InitialConfidence::Batch => Ok(batch),
                InitialConfidence::ForgettingMemory => temper(&batch, n, forgetting),
            }
        };
        let transitions = log.transitions();
        let mut identity = Vec::new();
        let mut fitted = Vec::new();
        for (ch, pair) in Channel::ALL.into_iter().zip(&learned) {
            let data = ChannelData::from_transitions(&transitions, ch);
            identity.push(fit(identity_blr_samples(&data))?);
            let samples = data
                .samples
                .iter()
                .map(|s| ([pair.forward().forward(&s.inputs()), s.own(ch)], s.rate))
                .collect();
            fitted.push(fit(samples)?);
        }
        let pair = |v: Vec<RecursiveBlr<f64, 2>>| -> anyhow::Result<[RecursiveBlr<f64, 2>; 2]> {
            v.try_into()
                .map_err(|_| anyhow::anyhow!("two channels expected"))
        };
        Ok(Self {
            learned,
            identity_online: pair(identity)?,
            learned_online: pair(fitted)?,
            limits,
        })
    }

    /// The identity candidate (the paper's BLR).
    pub fn identity_candidate(&self) -> CandidateModel<f64> {
        let id = FeatureModel::Identity(IdentityFeature);
        CandidateModel {
            features: [id.clone(), id],
            online: self.identity_online.clone(),
            adapt: true,
        }
    }

    /// The learned candidate, adapting (BLR-DNN) or frozen (DNN).
    pub fn learned_candidate(&self, adapt: bool) -> CandidateModel<f64> {
        let [speed, turn] = self.learned.clone();
        CandidateModel {
            features: [FeatureModel::Learned(speed), FeatureModel::Learned(turn)],
            online: self.learned_online.clone(),
            adapt,
        }
    }

    /// The command limits as intervals.
    pub fn command_limits<T: Scalar>(&self) -> anyhow::Result<[Interval<T>; 2]> {
        let i = |ch| {
            self.limits
                .interval(ch)
                .map(|iv| Interval {
                    lo: T::of(iv.lo),
                    hi: T::of(iv.hi),
                })
                .ok_or_else(|| anyhow::anyhow!("invalid command limits"))
        };
        Ok([i(Channel::Speed)?, i(Channel::TurnRate)?])
    }
}

/// The batch posterior `batch` of `n` training samples, with its
/// confidence cut to the memory of the online model's `forgetting`.
///
/// The batch fit of 25 000 samples is as certain as 25 000 samples make it:
/// its covariance factor is about `1/n` of what the recursive update holds
/// in steady state, `(1 − λ_w)·(Σφφᵀ/n)⁻¹`. Forgetting inflates it by only
/// `1/λ_w` per sample, so the online model would need `ln(n (1 − λ_w))/(1 −
/// λ_w)` ≈ 550 samples (55 s at 10 Hz, most of a lap of the test course)
/// before new data moved it; measured on the test terrain, the identity
/// pair's predicted acceleration at full speed was still 0.35 m/s² off after
/// 200 samples. So the mean is the batch mean, but the covariance factor is
/// scaled by `n (1 − λ_w)` and the noise shape `a` capped at its steady
/// state `1/(2(1 − λ_σ))` (with `b` scaled alike, so the noise estimate
/// `b/a` is kept): the state a recursive model with this forgetting reaches
/// on the training data stream, but with the information of every sample.
/// Without forgetting (`λ = 1`) the batch posterior is returned as it is.
pub fn temper(
    batch: &RecursiveBlr<f64, 2>,
    n: usize,
    forgetting: Forgetting<f64>,
) -> anyhow::Result<RecursiveBlr<f64, 2>> {
    let post = batch.posterior();
    let memory_w = 1.0 / (1.0 - forgetting.weights);
    let settled_a = 0.5 / (1.0 - forgetting.noise);
    let scale = (n as f64 / memory_w).max(1.0);
    let a = post.a.min(settled_a);
    let tempered = NigPrior {
        mean: post.mean,
        covariance: post.covariance * scale,
        a,
        b: post.b * a / post.a,
    };
    RecursiveBlr::new(tempered, forgetting)
        .and_then(|b| b.with_guards(*batch.guards()))
        .map_err(|e| anyhow::anyhow!("tempering the initial online model: {e}"))
}

/// The controller configuration the simulator uses for `M` candidates
/// ([`infeat::node::preset::config`], which the firmware shares), told the
/// sensing's noise and the drive's command latency, as a user who has
/// calibrated both would tell it.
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

/// The length of `course` as the controller's path measures it (0 for a
/// course the path does not take).
pub fn course_length(course: &[[f64; 2]]) -> f64 {
    Path::<f64, COURSE_POINTS>::new(course).map_or(0.0, |p| p.length())
}

/// Where a run on `course` starts: at rest on its first waypoint, heading
/// towards the second (the origin, heading along x, for a course too short
/// to say).
pub fn course_start(course: &[[f64; 2]]) -> State<f64> {
    let start = course.first().copied().unwrap_or([0.0, 0.0]);
    let heading = match course.get(1) {
        Some(p) => (p[1] - start[1]).atan2(p[0] - start[0]),
        None => 0.0,
    };
    State {
        pose: Pose {
            x: start[0],
            y: start[1],
            theta: heading,
        },
        twist: Twist::default(),
    }
}

/// The paper's test course: an 82 m loop — two 28.7 m straights joined by
/// two half circles of 4 m radius — driven once, counter-clockwise, from
/// the middle of the first straight.
pub fn test_course() -> Vec<[f64; 2]> {
    let (half, r) = (14.35, 4.0);
    let mut pts = vec![[0.0, 0.0], [half, 0.0]];
    let arc = |cx: f64, cy: f64, from: f64, pts: &mut Vec<[f64; 2]>| {
        for k in 1..=16 {
            let a = from + std::f64::consts::PI * k as f64 / 16.0;
            pts.push([cx + r * a.cos(), cy + r * a.sin()]);
        }
    };
    arc(half, r, -std::f64::consts::FRAC_PI_2, &mut pts);
    pts.push([-half, 2.0 * r]);
    arc(-half, r, std::f64::consts::FRAC_PI_2, &mut pts);
    pts.push([0.0, 0.0]);
    pts
}

/// A course for tuning, unlike the test course: a 71 m stadium — two 20 m
/// straights joined by two half circles of 5 m radius — driven once,
/// counter-clockwise, from the start of the first straight.
pub fn tuning_course() -> Vec<[f64; 2]> {
    stadium(20.0, 5.0)
}

/// Two straights of `length` joined by half circles of radius `r`, from
/// the start of the first straight, counter-clockwise, not closed.
fn stadium(length: f64, r: f64) -> Vec<[f64; 2]> {
    let mut pts = vec![[0.0, 0.0], [length, 0.0]];
    let arc = |cx: f64, cy: f64, from: f64, pts: &mut Vec<[f64; 2]>| {
        for k in 1..=16 {
            let a = from + std::f64::consts::PI * k as f64 / 16.0;
            pts.push([cx + r * a.cos(), cy + r * a.sin()]);
        }
    };
    arc(length, r, -std::f64::consts::FRAC_PI_2, &mut pts);
    pts.push([0.0, 2.0 * r]);
    arc(0.0, r, std::f64::consts::FRAC_PI_2, &mut pts);
    pts
}

/// A course that drives the commands to their limits: a 76 m stadium of
/// two 30 m straights joined by hairpins of 2.5 m radius, driven once,
/// counter-clockwise, from the start of the first straight. With the
/// speed reference raised to the speed limit, the straights ask for the
/// top speed command and the hairpins for turn rates near the turn-rate
/// limit, more on a terrain that slips.
pub fn saturation_course() -> Vec<[f64; 2]> {
    stadium(30.0, 2.5)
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
    /// Posterior probability of each candidate after this step (eq. 17; it
    /// changes every selection period).
    pub posterior: Vec<f64>,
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
    let dt = config.smpc.dt.to_f64();
    let mut ctrl = Box::new(
        SimController::<T, M>::new(config, cands, path).map_err(|e| anyhow::anyhow!("{e}"))?,
    );

    let initial = course_start(&cfg.course);
    let mut plant = Plant::checked(
        cfg.vehicle,
        cfg.terrain.clone(),
        initial,
        cfg.noise,
        cfg.seed,
    )?
    .with_terrain_changes(&cfg.terrain_changes)?;
    let mut log = Vec::with_capacity(cfg.max_steps.min(100_000));
    let mut previous: Option<(Twist<T>, [T; 2])> = None;
    for k in 0..cfg.max_steps {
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
        let t0 = Instant::now();
        let report = ctrl.step(&measured);
        let step_us = t0.elapsed().as_secs_f64() * 1e6;
        let learned_us = replay_learned(&ctrl, previous, &measured, &report);
        let cmd = [report.command.v, report.command.omega];
        previous = Some((measured.twist, cmd));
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
            travelled: plant.travelled(),
            predicted_v: prediction(0),
            predicted_omega: prediction(1),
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
    ctrl: &SimController<T, M>,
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
                if let FeatureModel::Learned(l) = feature {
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
            if let FeatureModel::Learned(l) = feature {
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
