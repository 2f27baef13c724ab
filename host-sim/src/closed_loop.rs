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
//! pairs").

use std::time::Instant;

use infeat::blr::{Forgetting, NigPrior, RecursiveBlr};
use infeat::controller::{CandidateModel, Controller, ControllerConfig, StepMode, StepReport};
use infeat::input_feature::{FeatureModel, IdentityFeature, InputFeatureModel, Refinement};
use infeat::model_selection::SelectorConfig;
use infeat::path::Path;
use infeat::smpc::SmpcConfig;
use infeat::{Channel, Interval, Pose, Scalar, State, Twist};
use nalgebra::{Matrix2, Vector2};

use crate::dataset::{ChannelData, CommandLimits, Log};
use crate::plant::{MeasurementNoise, Plant, Terrain};
use crate::training::{PairKind, TrainedModels};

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

/// The trained pairs and both pair kinds' initial online models.
#[derive(Debug, Clone)]
pub struct ModelSet {
    /// Learned forward and inverse networks, per channel.
    pub trained: TrainedModels,
    /// Online models of the identity pair fitted to the training data.
    pub identity_online: [RecursiveBlr<f64, 2>; 2],
    /// Online models of the learned pair fitted to the training data.
    pub learned_online: [RecursiveBlr<f64, 2>; 2],
    /// Command limits the data were collected in and the controller obeys.
    pub limits: CommandLimits,
}

impl ModelSet {
    /// Fits both pair kinds' online models to the training `log` by batch
    /// Bayesian linear regression from a weak prior.
    pub fn new(
        trained: TrainedModels,
        log: &Log,
        limits: CommandLimits,
        forgetting: Forgetting<f64>,
    ) -> anyhow::Result<Self> {
        // Weak prior: w ≈ (1, 0) (feature = acceleration), wide, with a
        // noise scale of order (0.3 m/s²)²; the data dominate it at once.
        let prior = NigPrior {
            mean: Vector2::new(1.0, 0.0),
            covariance: Matrix2::identity() * 10.0,
            a: 2.0,
            b: 0.1,
        };
        let mut identity = Vec::new();
        let mut learned = Vec::new();
        for ch in Channel::ALL {
            let data = ChannelData::from_log(log, ch);
            let t = trained.channel(ch);
            identity.push(t.initial_blr(&data, PairKind::Identity, prior, forgetting)?);
            learned.push(t.initial_blr(&data, PairKind::Learned, prior, forgetting)?);
        }
        let pair = |v: Vec<RecursiveBlr<f64, 2>>| -> anyhow::Result<[RecursiveBlr<f64, 2>; 2]> {
            v.try_into()
                .map_err(|_| anyhow::anyhow!("two channels expected"))
        };
        Ok(Self {
            trained,
            identity_online: pair(identity)?,
            learned_online: pair(learned)?,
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
        let f = |ch| FeatureModel::Learned(self.trained.channel(ch).learned_feature());
        CandidateModel {
            features: [f(Channel::Speed), f(Channel::TurnRate)],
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

/// The controller configuration the simulator uses for `M` candidates.
pub fn controller_config<T: Scalar, const M: usize>(
    limits: [Interval<T>; 2],
    noise: &MeasurementNoise,
) -> ControllerConfig<T, M> {
    let f = T::of;
    // A tiny floor keeps the state covariance positive for noise-free runs.
    let std = |s: f64| f(s.max(1e-4));
    ControllerConfig {
        smpc: SmpcConfig::default(),
        command_limits: limits,
        selection: SelectorConfig::default(),
        measurement_std: [
            std(noise.position),
            std(noise.position),
            std(noise.heading),
            std(noise.speed),
            std(noise.turn_rate),
        ],
        stop_rate: [f(1.0), f(2.0)],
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

/// One logged step of a closed-loop run.
#[derive(Debug, Clone, Copy)]
pub struct StepRecord {
    /// Time since the run started, s.
    pub t: f64,
    /// True state before the command.
    pub state: State<f64>,
    /// The controller's report.
    pub report: StepReport<f64>,
    /// Wall time of `Controller::step`, µs.
    pub step_us: f64,
    /// Wall time of the same step's network evaluations, replayed alone, µs.
    pub learned_us: f64,
    /// Predicted speed means and variances along the horizon (M-RMSE/Z).
    pub predicted_v: Option<([f64; HORIZON], [f64; HORIZON])>,
}

/// Settings of one run.
#[derive(Debug, Clone)]
pub struct RunConfig {
    /// Terrain the robot drives on.
    pub terrain: Terrain,
    /// Sensor noise.
    pub noise: MeasurementNoise,
    /// Course waypoints.
    pub course: Vec<[f64; 2]>,
    /// Longest run, in samples.
    pub max_steps: usize,
    /// Seed of the plant's noise.
    pub seed: u64,
}

/// Runs `candidates` on the plant until the course is finished or
/// `max_steps` pass, in scalar `T` (the models are cast from `f64`).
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
    let config = controller_config::<T, M>(tl, &cfg.noise);
    let dt = config.smpc.dt.to_f64();
    let mut ctrl = Box::new(
        SimController::<T, M>::new(config, cands, path).map_err(|e| anyhow::anyhow!("{e}"))?,
    );

    let start = cfg.course.first().copied().unwrap_or([0.0, 0.0]);
    let heading = match cfg.course.get(1) {
        Some(p) => (p[1] - start[1]).atan2(p[0] - start[0]),
        None => 0.0,
    };
    let initial = State {
        pose: Pose {
            x: start[0],
            y: start[1],
            theta: heading,
        },
        twist: Twist::default(),
    };
    let mut plant = Plant::checked(cfg.terrain.clone(), initial, cfg.noise, cfg.seed)?;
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
        let predicted_v = ctrl.plan().map(|p| {
            let mut mean = [0.0; HORIZON];
            let mut var = [0.0; HORIZON];
            for i in 0..HORIZON {
                mean[i] = p.states[i].twist.v.to_f64();
                var[i] = p.variance[0][i].to_f64();
            }
            (mean, var)
        });
        log.push(StepRecord {
            t: k as f64 * dt,
            state: truth,
            report: report_f64(&report),
            step_us,
            learned_us,
            predicted_v,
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
            for c in 0..2 {
                if let FeatureModel::Learned(l) = &cand.features[c] {
                    sink += l.feature(&xi, cmd[c]);
                }
            }
        }
    }
    if report.mode == StepMode::Optimal {
        let active = &ctrl.candidates()[report.active];
        for c in 0..2 {
            if let FeatureModel::Learned(l) = &active.features[c] {
                sink += l.reachable(&measured.twist, &limits[c]).lo;
                sink += l
                    .command(&measured.twist, report.features[c], &limits[c])
                    .command;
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
