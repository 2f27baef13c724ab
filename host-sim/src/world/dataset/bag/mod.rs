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

#[cfg(test)]
mod tests {
    use std::collections::BTreeMap;
    use std::path::PathBuf;

    use super::*;
    use crate::world::dataset::ros::{cdr, Odometry, Pose, RosMessage, Twist};

    /// A bag of odometry on `/odom` at `odom_ms` and Twist commands on
    /// `/cmd_vel` at `cmd_ms` (plus an IMU-typed topic nobody reads).
    fn bag(name: &str, odom_ms: &[u64], cmd_ms: &[u64], odom_type: &str) -> PathBuf {
        let path =
            std::env::temp_dir().join(format!("infeat-bag-{name}-{}.mcap", std::process::id()));
        let file = std::fs::File::create(&path).expect("create");
        let mut w = mcap::WriteOptions::new()
            .profile("ros2")
            .create(std::io::BufWriter::new(file))
            .expect("writer");
        let mut channel = |topic: &str, ty: &str, text: String| {
            let s = w
                .add_schema(ty, "ros2msg", text.as_bytes())
                .expect("schema");
            w.add_channel(s, topic, "cdr", &BTreeMap::new())
                .expect("channel")
        };
        let odom = channel("/odom", odom_type, Odometry::definition());
        let cmd = channel("/cmd_vel", Twist::NAME, Twist::definition());
        let imu = channel("/imu", "sensor_msgs/msg/Imu", String::new());
        let mut write = |channel_id: u16, ms: u64, data: Vec<u8>| {
            let header = mcap::records::MessageHeader {
                channel_id,
                sequence: 0,
                log_time: ms * 1_000_000,
                publish_time: ms * 1_000_000,
            };
            w.write_to_known_channel(&header, &data).expect("message");
        };
        for &ms in odom_ms {
            let mut m = Odometry::default();
            m.pose.pose = Pose::planar(0.0, 0.0, 0.0);
            m.twist.twist = Twist::planar(ms as f64 * 1e-3, 0.0);
            write(odom, ms, cdr::encode(&m));
        }
        for &ms in cmd_ms {
            write(cmd, ms, cdr::encode(&Twist::planar(1.0, 0.5)));
        }
        write(imu, 0, vec![0, 1, 0, 0]);
        w.finish().expect("finish");
        path
    }

    fn every(step: u64, n: u64) -> Vec<u64> {
        (0..n).map(|i| i * step).collect()
    }

    fn err(path: &FsPath, options: &BagOptions) -> String {
        let e = read_bag(path, options).expect_err("an error");
        e.to_string()
    }

    #[test]
    fn a_bag_reads_and_its_errors_name_what_is_wrong() {
        let good = bag("good", &every(100, 30), &every(100, 30), Odometry::NAME);
        let b = read_bag(&good, &BagOptions::default()).expect("reads");
        assert_eq!((b.log.len(), b.files, b.odometry_messages), (30, 1, 30));
        assert!((b.odometry_hz - 10.0).abs() < 1e-9 && b.command_type == Twist::NAME);
        assert_eq!(b.log.rows()[3].v_cmd, 1.0);

        let o = BagOptions {
            odometry_topic: "/odometry".into(),
            ..BagOptions::default()
        };
        let e = err(&good, &o);
        assert!(
            e.contains("no topic /odometry")
                && e.contains("/odom (nav_msgs/msg/Odometry)")
                && e.contains("/imu (sensor_msgs/msg/Imu)"),
            "{e}"
        );
        let o = BagOptions {
            command_topic: "/imu".into(),
            ..BagOptions::default()
        };
        let e = err(&good, &o);
        assert!(
            e.contains("/imu holds sensor_msgs/msg/Imu, not geometry_msgs/msg/Twist"),
            "{e}"
        );
        let o = BagOptions {
            min_samples: 31,
            ..BagOptions::default()
        };
        let e = err(&good, &o);
        assert!(
            e.contains("too few samples: 30") && e.contains("31 needed"),
            "{e}"
        );

        let jump = bag(
            "jump",
            &[0, 100, 200, 150, 300],
            &every(100, 4),
            Odometry::NAME,
        );
        let e = err(&jump, &BagOptions::default());
        assert!(
            e.contains("/odom, message 3: time jump") && e.contains("0.150000000 s"),
            "{e}"
        );

        // Commands only after the odometry ends: nothing aligns.
        let apart = bag("apart", &every(100, 10), &[5000, 5100], Odometry::NAME);
        let e = err(&apart, &BagOptions::default());
        assert!(
            e.contains("too few samples: 0") && e.contains("10 without a command in effect"),
            "{e}"
        );

        let typed = bag(
            "typed",
            &every(100, 10),
            &every(100, 10),
            "nav_msgs/msg/Path",
        );
        let e = err(&typed, &BagOptions::default());
        assert!(
            e.contains("/odom holds nav_msgs/msg/Path, not nav_msgs/msg/Odometry"),
            "{e}"
        );

        let dir = std::env::temp_dir().join(format!("infeat-bag-dir-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).expect("dir");
        assert!(err(&dir, &BagOptions::default()).contains("without metadata.yaml"));
        std::fs::write(dir.join("metadata.yaml"), "storage_identifier: sqlite3\n").expect("yaml");
        std::fs::write(dir.join("bag_0.db3"), "").expect("db3");
        assert!(err(&dir, &BagOptions::default()).contains("sqlite3 storage"));
        std::fs::rename(&good, dir.join("bag_0.mcap")).expect("move");
        assert_eq!(
            read_bag(&dir, &BagOptions::default())
                .expect("a directory")
                .log
                .len(),
            30
        );
        let _ = std::fs::remove_dir_all(&dir);
        for p in [jump, apart, typed] {
            let _ = std::fs::remove_file(p);
        }
    }
}
