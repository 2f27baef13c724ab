//! `infeat-sim train`: the four networks trained on a log (CSV or a
//! rosbag2 in MCAP storage), into a model file.

use std::path::PathBuf;

use clap::ValueEnum;
use infeat_sim::learning::jobs::{train_job_from, BagTopics, TrainJob};
use infeat_sim::learning::model_file::ScalarKind;

#[derive(Debug, clap::Args)]
pub struct Args {
    /// The log: a CSV file, or a rosbag2 in MCAP storage (an `.mcap`
    /// file, or a bag directory with metadata.yaml), its odometry and
    /// commands aligned onto the controller's 0.1 s sample time.
    #[arg(long)]
    data: PathBuf,
    /// The bag's odometry topic (nav_msgs/msg/Odometry).
    #[arg(long, default_value = "/odom")]
    odom_topic: String,
    /// The bag's command topic (geometry_msgs/msg/Twist or TwistStamped).
    #[arg(long, default_value = "/cmd_vel")]
    cmd_topic: String,
    /// The model file to write.
    #[arg(long, default_value = "models.ifm")]
    out: PathBuf,
    /// Precision of the model file (f32 is what a microcontroller runs).
    #[arg(long, value_enum, default_value_t = Scalar::F64)]
    scalar: Scalar,
    /// Forward-model epochs (the inverse models get 10/3 as many);
    /// default 60.
    #[arg(long)]
    epochs: Option<usize>,
    /// Seed of the split, initialisation and batch order.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// The robot's command latency in samples: each transition is
    /// learned from the command logged this many samples before it.
    #[arg(long, default_value_t = 0)]
    latency_samples: usize,
}

#[derive(Debug, Clone, Copy, ValueEnum)]
enum Scalar {
    F32,
    F64,
}

/// Trains, prints the accuracy and writes the model file.
pub fn run(args: Args) -> anyhow::Result<()> {
    let topics = BagTopics {
        odometry: args.odom_topic,
        commands: args.cmd_topic,
    };
    train_job_from(
        &TrainJob {
            data: args.data,
            out: args.out,
            scalar: match args.scalar {
                Scalar::F32 => ScalarKind::F32,
                Scalar::F64 => ScalarKind::F64,
            },
            epochs: args.epochs,
            seed: args.seed,
            latency_samples: args.latency_samples,
        },
        &topics,
    )?;
    Ok(())
}
