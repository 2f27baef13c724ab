//! Reading a rosbag2 in MCAP storage into a [`Log`]: the robot's odometry
//! and the commands it was sent, aligned onto the controller's sample time.
//!
//! # What is read
//!
//! An `.mcap` file, or a rosbag2 directory (one with `metadata.yaml`) and
//! every `.mcap` file in it, in split order. The odometry is
//! `nav_msgs/msg/Odometry` (default topic `/odom`): the pose's position and
//! yaw, the twist's `linear.x` (forward speed) and `angular.z` (turn rate),
//! the twist in the body frame as ROS 2 defines it. The commands are
//! `geometry_msgs/msg/Twist` or `geometry_msgs/msg/TwistStamped` (default
//! `/cmd_vel`), the same two components. Messages are CDR, decoded into
//! serde structs of the ROS 2 definitions ([`super::ros`]); other topics
//! are skipped. Chunks may be uncompressed or zstd-compressed (what ROS 2's
//! MCAP storage writes).
//!
//! Every message is timed by the bag's log time, the recorder's clock: one
//! clock for both streams (an unstamped `Twist` has no other), where a
//! header's stamp may come from another machine's or a simulation's clock.
//!
//! # Alignment onto the sample time
//!
//! The grid is `t_k = t_0 + k·Δ` from the first odometry message, `Δ` the
//! sample time (0.1 s, the controller's). Grid point `k` takes the
//! odometry message nearest to it within half a sample, with that
//! message's own time (so each finite difference uses the real interval,
//! and no value is interpolated); faster odometry is thereby decimated,
//! and a jittered or drifting clock still lands one message per sample. A
//! grid point with no message that near is left out.
//!
//! The command of a row is the one in effect over its sample: the last
//! command logged at or before the middle of the interval, `t + Δ/2`. A
//! controller answering the odometry within half a sample is thus matched
//! to the sample it answers, and a faster command stream is read at the
//! middle of each interval. A row with no command yet, or whose command is
//! older than [`Log::GAP_FACTOR`] samples at that point (the command stream
//! has a gap), is left out.
//!
//! Times count from the first odometry message. Rows left out make gaps
//! that [`Log::transitions`] treats as it treats a CSV's: one lost sample
//! is bridged, more break the log there. `--latency-samples` then applies
//! to the aligned log as to a CSV ([`Log::with_latency`]).
//!
//! # Errors
//!
//! [`BagError`] names what is wrong: a missing topic (listing the topics
//! there, with their types), a topic of a type not read for it, a message
//! that does not decode, a time jump (a stamp not after the previous one
//! on its topic), fewer aligned samples than asked for (with what the
//! streams held), a file that is no MCAP or a rosbag2 in another storage.
//!
//! ```no_run
//! use infeat_sim::world::dataset::bag::{read_bag, BagOptions};
//!
//! let bag = read_bag("run.mcap".as_ref(), &BagOptions::default())?;
//! println!("{} samples from {} odometry messages", bag.log.len(), bag.odometry_messages);
//! # Ok::<(), infeat_sim::world::dataset::bag::BagError>(())
//! ```

use std::path::Path as FsPath;

use super::log::Log;

pub mod align;
pub mod error;
pub mod source;

pub use align::Alignment;
pub use error::BagError;
pub use source::{COMMAND_TYPES, ODOMETRY_TYPES};

/// How a bag is read.
#[derive(Debug, Clone, PartialEq)]
pub struct BagOptions {
    /// The odometry topic.
    pub odometry_topic: String,
    /// The command topic.
    pub command_topic: String,
    /// The sample time the streams are aligned onto, s.
    pub sample_time: f64,
    /// Fewest aligned samples accepted.
    pub min_samples: usize,
}

impl Default for BagOptions {
    /// `/odom`, `/cmd_vel`, 0.1 s, at least 2 samples.
    fn default() -> Self {
        Self {
            odometry_topic: "/odom".into(),
            command_topic: "/cmd_vel".into(),
            sample_time: 0.1,
            min_samples: 2,
        }
    }
}

/// A bag read into a log, with what the reading kept and left out.
#[derive(Debug, Clone, PartialEq)]
pub struct BagLog {
    /// The aligned log.
    pub log: Log,
    /// The files read.
    pub files: usize,
    /// Odometry messages read.
    pub odometry_messages: usize,
    /// Command messages read.
    pub command_messages: usize,
    /// The command topic's type.
    pub command_type: String,
    /// The odometry's median rate, Hz (0 for fewer than two messages).
    pub odometry_hz: f64,
    /// The commands' median rate, Hz (likewise).
    pub command_hz: f64,
    /// The first odometry message's log time, ns (`t = 0` of the log).
    pub start_ns: u64,
    /// Grid points with no odometry message near them.
    pub without_odometry: usize,
    /// Grid points with no command in effect.
    pub without_command: usize,
}

/// Reads the bag at `path` (see the [module docs](self)).
pub fn read_bag(path: &FsPath, options: &BagOptions) -> Result<BagLog, BagError> {
    let files = source::bag_files(path)?;
    let streams = source::read_streams(&files, &options.odometry_topic, &options.command_topic)?;
    let sample_ns = (options.sample_time * 1e9).round().max(1.0) as u64;
    let a = align::align(&streams, sample_ns);
    let hz = |ns: Option<u64>| ns.filter(|&d| d > 0).map_or(0.0, |d| 1e9 / d as f64);
    let odometry_hz = hz(align::median_interval(
        streams.odometry.iter().map(|s| s.ns),
    ));
    let command_hz = hz(align::median_interval(
        streams.commands.iter().map(|s| s.ns),
    ));
    let needed = options.min_samples.max(2);
    if a.rows.len() < needed {
        return Err(BagError::TooFewSamples {
            got: a.rows.len(),
            needed,
            streams: describe(&streams, options, &a),
        });
    }
    Ok(BagLog {
        log: Log::new(a.rows)?,
        files: files.len(),
        odometry_messages: streams.odometry.len(),
        command_messages: streams.commands.len(),
        command_type: streams.command_type,
        odometry_hz,
        command_hz,
        start_ns: a.start_ns,
        without_odometry: a.without_odometry,
        without_command: a.without_command,
    })
}

/// What the streams held, for [`BagError::TooFewSamples`]: counts and time
/// spans (from the first odometry message, or the first command when there
/// is no odometry), and what alignment left out.
fn describe(streams: &source::Streams, options: &BagOptions, a: &Alignment) -> String {
    let origin = streams
        .odometry
        .first()
        .map(|s| s.ns)
        .or(streams.commands.first().map(|s| s.ns))
        .unwrap_or(0);
    let at = |ns: u64| (i128::from(ns) - i128::from(origin)) as f64 * 1e-9;
    let span = |first: Option<u64>, last: Option<u64>| match (first, last) {
        (Some(a), Some(b)) => format!("{:.3} s to {:.3} s", at(a), at(b)),
        _ => "none".into(),
    };
    format!(
        "{} odometry message(s) on {}, {}; {} command message(s) on {}, {}; {} grid point(s) without odometry, {} without a command in effect",
        streams.odometry.len(),
        options.odometry_topic,
        span(streams.odometry.first().map(|s| s.ns), streams.odometry.last().map(|s| s.ns)),
        streams.commands.len(),
        options.command_topic,
        span(streams.commands.first().map(|s| s.ns), streams.commands.last().map(|s| s.ns)),
        a.without_odometry,
        a.without_command,
    )
}
