//! The `generate` and `train` jobs: a log generated on a terrain (or read
//! from a CSV file or a rosbag2), the four networks trained on it with
//! progress output, and the model set and model file that come out.

use std::path::{Path, PathBuf};

use anyhow::Context;
use infeat::{Channel, Interval};

use crate::learning::model_file::{ModelFile, ScalarKind};
use crate::learning::model_set::ModelSet;
use crate::learning::training::{
    evaluate_pair, train, ChannelAccuracy, EpochReport, ModelAccuracy, TrainConfig,
};
use crate::world::dataset::bag::{read_bag, BagOptions};
use crate::world::dataset::{generate_observed, ChannelData, GenerateConfig, Log};
use crate::world::plant::{PlantConfig, Terrain};
use crate::world::progress::Progress;

/// The training configuration for an optional forward-epoch count.
pub fn train_config(epochs: Option<usize>, seed: u64) -> TrainConfig {
    let d = TrainConfig::default();
    match epochs {
        Some(e) => TrainConfig {
            epochs: e.max(1),
            inverse_epochs: (e.max(1) * d.inverse_epochs).div_ceil(d.epochs.max(1)),
            seed,
            ..d
        },
        None => TrainConfig { seed, ..d },
    }
}

/// Trains with a progress bar (or plain lines) over every epoch of the
/// four networks.
pub fn train_with_progress(
    what: &str,
    log: &Log,
    tc: &TrainConfig,
) -> Result<crate::learning::training::TrainedModels, crate::learning::training::TrainError> {
    let epochs = 2 * (tc.epochs + tc.inverse_epochs) as u64;
    let progress = Progress::new(&format!("{what}: training"), epochs);
    let report = |r: &EpochReport| {
        progress.inc(|| {
            format!(
                "{:?} {} epoch {}/{}: train L1 {:.4}, validation L1 {:.4}",
                r.channel, r.role, r.epoch, r.epochs, r.train_loss, r.validation_loss
            )
        })
    };
    train(log, tc, &report)
}

/// [`generate`](crate::world::dataset::generate) with a progress bar (or plain lines).
pub fn generate_with_progress(
    what: &str,
    terrain: &Terrain,
    gen: &GenerateConfig,
) -> Result<Log, crate::world::dataset::DatasetError> {
    let progress = Progress::new(
        &format!("{what}: generating on the {} terrain", terrain.name),
        gen.samples as u64 + 1,
    );
    generate_observed(terrain, gen, Some(&progress))
}

/// Prints an accuracy table (percentiles 50/75/95).
pub fn print_accuracy(title: &str, a: &ModelAccuracy) {
    eprintln!("{title}");
    eprintln!(
        "  {:<10} {:<11} {:>8} {:>8} {:>8}",
        "channel", "error", "p50", "p75", "p95"
    );
    for (name, ch) in [("speed", &a.speed), ("turn rate", &a.turn_rate)] {
        for (what, p) in [
            ("forward", &ch.forward),
            ("inverse", &ch.inverse),
            ("round trip", &ch.round_trip),
        ] {
            eprintln!(
                "  {:<10} {:<11} {:>8.4} {:>8.4} {:>8.4}",
                name, what, p.p50, p.p75, p.p95
            );
        }
    }
}

/// Accuracy of a model file's pairs on every transition of `log`.
pub fn file_accuracy(file: &ModelFile, log: &Log) -> ModelAccuracy {
    let transitions = log.transitions();
    let on = |c: Channel| -> ChannelAccuracy {
        let m = file.channel(c);
        evaluate_pair(
            &m.forward,
            &m.inverse,
            &ChannelData::from_transitions(&transitions, c).samples,
        )
    };
    ModelAccuracy {
        speed: on(Channel::Speed),
        turn_rate: on(Channel::TurnRate),
    }
}
/// Generates `samples` on `plant`'s training terrain, aligns them to its
/// latency, trains the four networks and fits both pair kinds' initial
/// online models, as the demo does (progress on standard error).
pub fn train_on_plant(
    plant: &PlantConfig,
    samples: usize,
    epochs: Option<usize>,
    seed: u64,
) -> anyhow::Result<ModelSet> {
    let gen = GenerateConfig::on_plant(plant, samples, seed);
    let log = generate_with_progress("train", &plant.terrains.training, &gen)?
        .with_latency(plant.vehicle.latency_samples)?;
    let trained = train_with_progress("train", &log, &train_config(epochs, seed))?;
    ModelSet::new(
        trained,
        &log,
        gen.limits,
        crate::learning::model_set::online_forgetting(),
    )
}

/// Settings of [`train_job`].
#[derive(Debug, Clone, PartialEq)]
pub struct TrainJob {
    /// The log to train on: CSV ([`crate::world::dataset`] format), or a
    /// rosbag2 in MCAP storage (an `.mcap` file or a bag directory,
    /// [`crate::world::dataset::bag`]) read with [`BagTopics`].
    pub data: PathBuf,
    /// Where to write the model file.
    pub out: PathBuf,
    /// Precision of the model file.
    pub scalar: ScalarKind,
    /// Forward-model epochs (`None`: the default); see [`train_config`].
    pub epochs: Option<usize>,
    /// Seed of the split, initialisation and batch order.
    pub seed: u64,
    /// Samples of command latency of the robot that logged the data: each
    /// transition is learned from the command logged this many samples
    /// before its start ([`Log::with_latency`]).
    pub latency_samples: usize,
}

/// What [`train_job`] produced.
#[derive(Debug, Clone, PartialEq)]
pub struct TrainOutcome {
    /// Transitions trained on.
    pub samples: usize,
    /// The command limits written to the file: the range of the log's
    /// commands (the networks know nothing outside it), speed then turn
    /// rate.
    pub limits: [Interval<f64>; 2],
    /// Accuracy on the 20 % validation split.
    pub accuracy: ModelAccuracy,
    /// The model file written.
    pub file: PathBuf,
}

/// The range of a log's commands as limits; fails when a channel's
/// commands do not vary.
pub fn observed_limits(log: &Log) -> anyhow::Result<[Interval<f64>; 2]> {
    let range = |f: fn(&crate::world::dataset::LogRow) -> f64| {
        log.rows()
            .iter()
            .map(f)
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), x| {
                (lo.min(x), hi.max(x))
            })
    };
    let (v_min, v_max) = range(|r| r.v_cmd);
    let (omega_min, omega_max) = range(|r| r.omega_cmd);
    for (name, lo, hi) in [("v_cmd", v_min, v_max), ("omega_cmd", omega_min, omega_max)] {
        // Log values are finite (checked on reading).
        if hi <= lo {
            anyhow::bail!(
                "the log's {name} does not vary (range [{lo}, {hi}]): nothing to learn the command's effect from"
            );
        }
    }
    Ok([
        Interval {
            lo: v_min,
            hi: v_max,
        },
        Interval {
            lo: omega_min,
            hi: omega_max,
        },
    ])
}

/// The topics a bag is read from by [`train_job_from`].
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct BagTopics {
    /// `nav_msgs/msg/Odometry`.
    pub odometry: String,
    /// `geometry_msgs/msg/Twist` or `TwistStamped`.
    pub commands: String,
}

impl Default for BagTopics {
    /// `/odom` and `/cmd_vel`.
    fn default() -> Self {
        let o = BagOptions::default();
        Self {
            odometry: o.odometry_topic,
            commands: o.command_topic,
        }
    }
}

/// Whether `path` is read as a rosbag2: a directory, or a file named
/// `.mcap`.
pub fn is_bag(path: &Path) -> bool {
    path.is_dir()
        || path
            .extension()
            .is_some_and(|e| e.eq_ignore_ascii_case("mcap"))
}

/// Reads a log to train on: a rosbag2 ([`is_bag`]) aligned onto the
/// controller's sample time, with at least `min_samples` samples, or a CSV
/// log; reports what a bag held on standard error.
pub fn read_training_log(
    data: &Path,
    topics: &BagTopics,
    min_samples: usize,
) -> anyhow::Result<Log> {
    if !is_bag(data) {
        return Log::read_csv(data).with_context(|| format!("reading {}", data.display()));
    }
    let options = BagOptions {
        odometry_topic: topics.odometry.clone(),
        command_topic: topics.commands.clone(),
        sample_time: infeat::smpc::SmpcConfig::<f64>::default().dt,
        min_samples,
    };
    let bag = read_bag(data, &options).with_context(|| format!("reading {}", data.display()))?;
    eprintln!(
        "train: {} file(s): {} odometry messages on {} ({:.1} Hz), {} commands on {} ({}, {:.1} Hz); {} samples at {} s, {} left out without odometry, {} without a command",
        bag.files,
        bag.odometry_messages,
        options.odometry_topic,
        bag.odometry_hz,
        bag.command_messages,
        options.command_topic,
        bag.command_type,
        bag.command_hz,
        bag.log.len(),
        options.sample_time,
        bag.without_odometry,
        bag.without_command
    );
    Ok(bag.log)
}

/// Trains both channels' pairs on a user's log, prints their accuracy and
/// writes the model file; a bag is read from the default topics.
pub fn train_job(job: &TrainJob) -> anyhow::Result<TrainOutcome> {
    train_job_from(job, &BagTopics::default())
}

/// [`train_job`], a bag read from `topics`.
pub fn train_job_from(job: &TrainJob, topics: &BagTopics) -> anyhow::Result<TrainOutcome> {
    eprintln!("train: reading {}", job.data.display());
    let min_samples = crate::learning::training::MIN_SAMPLES + 1 + job.latency_samples;
    let log = read_training_log(&job.data, topics, min_samples)?
        .with_latency(job.latency_samples)
        .context("aligning the commands to the latency")?;
    let limits = observed_limits(&log)?;
    let [v_limits, omega_limits] = limits;
    let tc = train_config(job.epochs, job.seed);
    eprintln!(
        "train: {} transitions over {:.1} s; command range v_cmd [{:.3}, {:.3}] m/s, ω_cmd [{:.3}, {:.3}] rad/s",
        log.len().saturating_sub(1),
        log.duration(),
        v_limits.lo,
        v_limits.hi,
        omega_limits.lo,
        omega_limits.hi
    );
    eprintln!(
        "train: training the four networks ({} forward + {} inverse epochs per channel)",
        tc.epochs, tc.inverse_epochs
    );
    let trained = train_with_progress("train", &log, &tc)?;
    let accuracy = trained.accuracy();
    print_accuracy("train: accuracy on the validation split", &accuracy);
    let models = ModelSet::new(
        trained,
        &log,
        limits,
        crate::learning::model_set::online_forgetting(),
    )?;
    let file = ModelFile::from_models(&models, job.scalar)?;
    if let Some(dir) = job.out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    file.save(&job.out)
        .with_context(|| format!("writing {}", job.out.display()))?;
    println!("train: wrote {}", job.out.display());
    Ok(TrainOutcome {
        samples: log.len().saturating_sub(1),
        limits,
        accuracy,
        file: job.out.clone(),
    })
}

/// Generates `samples` transitions on the named terrain preset of `plant`
/// and writes them as CSV to `out`.
pub fn generate_job(
    plant: &PlantConfig,
    terrain: &str,
    samples: usize,
    seed: u64,
    out: &Path,
) -> anyhow::Result<Log> {
    let t = plant.terrains.get(terrain).with_context(|| {
        format!(
            "unknown terrain {terrain:?}; one of {}",
            Terrain::PRESETS.join(", ")
        )
    })?;
    let log = generate_with_progress(
        "generate",
        t,
        &GenerateConfig::on_plant(plant, samples, seed),
    )?;
    if let Some(dir) = out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    log.write_csv(out)
        .with_context(|| format!("writing {}", out.display()))?;
    println!(
        "generate: wrote {} rows ({} transitions on the {terrain} terrain) to {}",
        log.len(),
        log.len().saturating_sub(1),
        out.display()
    );
    if plant.vehicle.latency_samples > 0 {
        println!(
            "generate: the simulated drive has {} sample(s) of command latency: train with --latency-samples {}",
            plant.vehicle.latency_samples, plant.vehicle.latency_samples
        );
    }
    Ok(log)
}
