//! A run as an MCAP file, in ROS 2's form: every channel CDR with a
//! `ros2msg` schema (the full definition with its dependencies), so that
//! Foxglove, PlotJuggler, `rosbags` and `mcap-ros2-support` open every
//! channel, and `train --data` reads it back.
//!
//! | topic | type | per |
//! | --- | --- | --- |
//! | `/ground_truth/odom` | `nav_msgs/msg/Odometry` | sample: the true state |
//! | `/odom` | `nav_msgs/msg/Odometry` | sample: the measured state (none where the localisation lost it) |
//! | `/cmd_vel` | `geometry_msgs/msg/TwistStamped` | sample: the command |
//! | `/course` | `nav_msgs/msg/Path` | run: the course, at its start |
//! | `/plan` | `nav_msgs/msg/Path` | sample with a plan: its predicted poses |
//! | `/infeat/status` | `infeat_msgs/msg/ControllerStatus` | sample: lateral error, mode, active model, posteriors ([`status`]) |
//!
//! Poses are in the frame `map` (the course's), twists in `base_link`
//! (forward speed in `linear.x`, turn rate in `angular.z`). Each message's
//! log time is its header's stamp, the sample's time from the run's start;
//! a plan's poses are stamped at the samples they predict. Chunks are
//! zstd-compressed; the header's profile is `ros2`.

use std::collections::BTreeMap;
use std::io::{BufWriter, Seek, Write};
use std::path::Path as FsPath;

use anyhow::Context;
use infeat::controller::StepMode;

use crate::report::PlotRun;
use crate::running::metrics::mode_name;
use crate::world::dataset::ros::{
    cdr, Header, Odometry, Path, Pose, PoseStamped, RosMessage, Twist, TwistStamped,
};

pub mod status;

pub use status::ControllerStatus;

/// The frame of every pose.
pub const MAP_FRAME: &str = "map";
/// The robot's body frame.
pub const BODY_FRAME: &str = "base_link";
/// The sample time the plan's poses are stamped with, s.
const SAMPLE_TIME: f64 = 0.1;

/// An MCAP file of ROS 2 messages being written.
struct RosMcap<W: Write + Seek> {
    writer: mcap::Writer<W>,
    /// Per topic: channel id and the next sequence number.
    channels: BTreeMap<&'static str, (u16, u32)>,
}

impl<W: Write + Seek> RosMcap<W> {
    fn new(out: W) -> anyhow::Result<Self> {
        let writer = mcap::WriteOptions::new()
            .profile("ros2")
            .library(concat!("infeat-sim ", env!("CARGO_PKG_VERSION")))
            .compression(Some(mcap::Compression::Zstd))
            // One thread: the output is the same on every machine, and the
            // shared cores stay with the runs.
            .compression_threads(0)
            .create(out)?;
        Ok(Self {
            writer,
            channels: BTreeMap::new(),
        })
    }

    fn channel<M: RosMessage>(&mut self, topic: &'static str) -> anyhow::Result<()> {
        let schema = self
            .writer
            .add_schema(M::NAME, "ros2msg", M::definition().as_bytes())?;
        let id = self
            .writer
            .add_channel(schema, topic, "cdr", &BTreeMap::new())?;
        self.channels.insert(topic, (id, 0));
        Ok(())
    }

    fn write<M: RosMessage>(&mut self, topic: &'static str, ns: u64, m: &M) -> anyhow::Result<()> {
        let (id, sequence) = self
            .channels
            .get_mut(topic)
            .with_context(|| format!("no channel {topic}"))?;
        let header = mcap::records::MessageHeader {
            channel_id: *id,
            sequence: *sequence,
            log_time: ns,
            publish_time: ns,
        };
        *sequence += 1;
        self.writer
            .write_to_known_channel(&header, &cdr::encode(m))?;
        Ok(())
    }
}

/// A time in s from the run's start as ns.
fn nanos(t: f64) -> u64 {
    (t * 1e9).round().max(0.0) as u64
}

fn odometry(ns: u64, s: &infeat::State<f64>) -> Odometry {
    let mut m = Odometry {
        header: Header::at(ns, MAP_FRAME),
        child_frame_id: BODY_FRAME.into(),
        ..Odometry::default()
    };
    m.pose.pose = Pose::planar(s.pose.x, s.pose.y, s.pose.theta);
    m.twist.twist = Twist::planar(s.twist.v, s.twist.omega);
    m
}

/// The course as a path: each point heading to the next (the last as the
/// one before it).
pub fn course_path(ns: u64, course: &[[f64; 2]]) -> Path {
    let heading = |i: usize| {
        let (a, b) = match (course.get(i), course.get(i + 1)) {
            (Some(a), Some(b)) => (a, b),
            _ if i > 0 => (&course[i - 1], &course[i]),
            _ => return 0.0,
        };
        (b[1] - a[1]).atan2(b[0] - a[0])
    };
    Path {
        header: Header::at(ns, MAP_FRAME),
        poses: course
            .iter()
            .enumerate()
            .map(|(i, p)| PoseStamped {
                header: Header::at(ns, MAP_FRAME),
                pose: Pose::planar(p[0], p[1], heading(i)),
            })
            .collect(),
    }
}

/// Writes one run (its records, scored, and its candidates' names) with
/// the course it followed as an MCAP file (see the [module docs](self)).
/// As the CSV log, it holds the samples up to the finish.
pub fn write_run_mcap(path: &FsPath, run: &PlotRun<'_>, course: &[[f64; 2]]) -> anyhow::Result<()> {
    let file =
        std::fs::File::create(path).with_context(|| format!("creating {}", path.display()))?;
    write_run_mcap_to(BufWriter::new(file), run, course)
        .with_context(|| format!("writing {}", path.display()))
}

/// [`write_run_mcap`] to any seekable writer.
pub fn write_run_mcap_to<W: Write + Seek>(
    out: W,
    run: &PlotRun<'_>,
    course: &[[f64; 2]],
) -> anyhow::Result<()> {
    let mut m = RosMcap::new(out)?;
    m.channel::<Odometry>("/ground_truth/odom")?;
    m.channel::<Odometry>("/odom")?;
    m.channel::<TwistStamped>("/cmd_vel")?;
    m.channel::<Path>("/course")?;
    m.channel::<Path>("/plan")?;
    m.channel::<ControllerStatus>("/infeat/status")?;
    let start = run.records.first().map_or(0, |r| nanos(r.t));
    m.write("/course", start, &course_path(start, course))?;
    let candidates: Vec<String> = run.candidates.iter().map(|c| (*c).to_owned()).collect();
    for (r, s) in run.records.iter().zip(&run.analysis.samples) {
        let ns = nanos(r.t);
        m.write("/ground_truth/odom", ns, &odometry(ns, &r.state))?;
        // A sample the localisation lost is not published, as a robot's
        // odometry would not be.
        let measured = [
            r.measured.pose.x,
            r.measured.pose.y,
            r.measured.pose.theta,
            r.measured.twist.v,
            r.measured.twist.omega,
        ];
        if measured.iter().all(|v| v.is_finite()) {
            m.write("/odom", ns, &odometry(ns, &r.measured))?;
        }
        let command = TwistStamped {
            header: Header::at(ns, BODY_FRAME),
            twist: Twist::planar(r.report.command.v, r.report.command.omega),
        };
        m.write("/cmd_vel", ns, &command)?;
        if let (Some(poses), StepMode::Optimal) = (&r.predicted_poses, r.report.mode) {
            let plan = Path {
                header: Header::at(ns, MAP_FRAME),
                poses: poses
                    .iter()
                    .enumerate()
                    .map(|(i, p)| PoseStamped {
                        header: Header::at(
                            nanos(r.t + (r.plan_offset + i + 1) as f64 * SAMPLE_TIME),
                            MAP_FRAME,
                        ),
                        pose: Pose::planar(p.x, p.y, p.theta),
                    })
                    .collect(),
            };
            m.write("/plan", ns, &plan)?;
        }
        let status = ControllerStatus {
            header: Header::at(ns, ""),
            lateral_error: s.lateral,
            lateral_error_measured: r.report.lateral_error,
            heading_error: s.heading,
            progress: s.progress,
            mode: mode_name(r.report.mode),
            active: u32::try_from(r.report.active).unwrap_or(u32::MAX),
            active_model: run
                .candidates
                .get(r.report.active)
                .copied()
                .unwrap_or("?")
                .to_owned(),
            candidates: candidates.clone(),
            posterior: (0..candidates.len())
                .map(|j| r.posterior.get(j).copied().unwrap_or(f64::NAN))
                .collect(),
        };
        m.write("/infeat/status", ns, &status)?;
    }
    m.writer.finish()?;
    Ok(())
}
