//! The bag's files and the two streams read from them: every message on the
//! odometry and command topics, decoded, in the order recorded, with the
//! recorder's time stamp (the MCAP log time).

use std::collections::{BTreeMap, HashMap};
use std::path::{Path as FsPath, PathBuf};

use super::super::ros::{cdr, Odometry, RosMessage, Twist, TwistStamped};
use super::error::BagError;

/// The types read from the odometry topic.
pub const ODOMETRY_TYPES: &[&str] = &[Odometry::NAME];
/// The types read from the command topic.
pub const COMMAND_TYPES: &[&str] = &[Twist::NAME, TwistStamped::NAME];

/// One odometry message on the plane.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct OdometrySample {
    pub ns: u64,
    pub x: f64,
    pub y: f64,
    pub theta: f64,
    pub v: f64,
    pub omega: f64,
}

/// One command message.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct CommandSample {
    pub ns: u64,
    pub v: f64,
    pub omega: f64,
}

/// The two streams of a bag.
#[derive(Debug, Clone, Default)]
pub(super) struct Streams {
    pub odometry: Vec<OdometrySample>,
    pub commands: Vec<CommandSample>,
    /// The command topic's type.
    pub command_type: String,
}

/// The `.mcap` files of `path`: the file itself, or those of a rosbag2
/// directory (one with `metadata.yaml`), in the order rosbag2 splits them
/// (`name_0.mcap`, `name_1.mcap`, …, `name_10.mcap`).
pub(super) fn bag_files(path: &FsPath) -> Result<Vec<PathBuf>, BagError> {
    let io = |error| BagError::Io {
        path: path.to_path_buf(),
        error,
    };
    let not = |why: String| BagError::NotABag {
        path: path.to_path_buf(),
        why,
    };
    if !path.is_dir() {
        std::fs::metadata(path).map_err(io)?;
        return Ok(vec![path.to_path_buf()]);
    }
    let metadata = path.join("metadata.yaml");
    if !metadata.is_file() {
        return Err(not(
            "a directory without metadata.yaml is not a rosbag2 (give the .mcap file itself)"
                .into(),
        ));
    }
    let mut files = Vec::new();
    let mut others = Vec::new();
    for entry in std::fs::read_dir(path).map_err(io)? {
        let p = entry.map_err(io)?.path();
        let name = p.file_name().map(|n| n.to_string_lossy().into_owned());
        match name {
            Some(n) if n.ends_with(".mcap") => files.push(p),
            Some(n) if n.ends_with(".db3") || n.contains(".mcap.") => others.push(n),
            _ => {}
        }
    }
    if files.is_empty() {
        let why = match others.first() {
            Some(n) if n.ends_with(".db3") => format!(
                "the bag is in sqlite3 storage ({n}); convert it to MCAP with `ros2 bag convert` (storage_id: mcap)"
            ),
            Some(n) => format!(
                "the bag's files are compressed whole ({n}); decompress them with `ros2 bag decompress`"
            ),
            None => "no .mcap files in the rosbag2 directory".into(),
        };
        return Err(not(why));
    }
    files.sort_by_key(|p| split_key(p));
    Ok(files)
}

/// A file name as (stem before its split number, split number, name), so
/// that `_10` sorts after `_9`.
fn split_key(p: &FsPath) -> (String, u64, String) {
    let name = p
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let stem = name.trim_end_matches(".mcap");
    let digits = stem.len() - stem.trim_end_matches(|c: char| c.is_ascii_digit()).len();
    let (head, number) = stem.split_at(stem.len() - digits);
    (head.to_owned(), number.parse().unwrap_or(0), name)
}

/// What a channel's messages are read as.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Kind {
    Odometry,
    Twist,
    TwistStamped,
    Skipped,
}

/// Every odometry and command message of `files`, checked: the topics are
/// there with types read for them, every message decodes, and time stamps
/// increase on each topic.
pub(super) fn read_streams(
    files: &[PathBuf],
    odometry_topic: &str,
    command_topic: &str,
) -> Result<Streams, BagError> {
    let mut present: BTreeMap<String, String> = BTreeMap::new();
    let mut kinds: HashMap<(usize, u16), Kind> = HashMap::new();
    let mut out = Streams::default();
    for (file_index, file) in files.iter().enumerate() {
        let handle = std::fs::File::open(file).map_err(|error| BagError::Io {
            path: file.clone(),
            error,
        })?;
        let reader = mcap::io::MessageReader::new(std::io::BufReader::new(handle));
        for message in reader {
            let message = message.map_err(|e| mcap_error(file, e))?;
            let channel = &message.channel;
            let type_name = channel
                .schema
                .as_ref()
                .map_or_else(|| "no schema".to_owned(), |s| s.name.clone());
            present
                .entry(channel.topic.clone())
                .or_insert_with(|| type_name.clone());
            let kind = *kinds.entry((file_index, channel.id)).or_insert_with(|| {
                kind_of(
                    &channel.topic,
                    &type_name,
                    &channel.message_encoding,
                    odometry_topic,
                    command_topic,
                )
            });
            let topic = &channel.topic;
            let ns = message.log_time;
            match kind {
                Kind::Skipped => {}
                Kind::Odometry => {
                    let index = out.odometry.len();
                    let m: Odometry = decode(topic, index, &message.data)?;
                    check_time(topic, index, ns, out.odometry.last().map(|s| s.ns))?;
                    out.odometry.push(OdometrySample {
                        ns,
                        x: m.pose.pose.position.x,
                        y: m.pose.pose.position.y,
                        theta: m.pose.pose.orientation.yaw(),
                        v: m.twist.twist.linear.x,
                        omega: m.twist.twist.angular.z,
                    });
                }
                Kind::Twist | Kind::TwistStamped => {
                    let index = out.commands.len();
                    let twist = if kind == Kind::Twist {
                        decode::<Twist>(topic, index, &message.data)?
                    } else {
                        decode::<TwistStamped>(topic, index, &message.data)?.twist
                    };
                    check_time(topic, index, ns, out.commands.last().map(|s| s.ns))?;
                    out.command_type.clone_from(&type_name);
                    out.commands.push(CommandSample {
                        ns,
                        v: twist.linear.x,
                        omega: twist.angular.z,
                    });
                }
            }
        }
    }
    for (topic, role, expected) in [
        (odometry_topic, "odometry, --odom-topic", ODOMETRY_TYPES),
        (command_topic, "commands, --cmd-topic", COMMAND_TYPES),
    ] {
        match present.get(topic) {
            None => {
                return Err(BagError::MissingTopic {
                    topic: topic.to_owned(),
                    role,
                    present: present.into_iter().collect(),
                })
            }
            Some(found) if !expected.contains(&found.as_str()) => {
                return Err(BagError::UnknownType {
                    topic: topic.to_owned(),
                    found: found.clone(),
                    expected,
                })
            }
            Some(_) => {}
        }
    }
    Ok(out)
}

/// How a channel is read; a channel of one of the two topics with a type
/// or encoding not read for it is `Skipped` here and reported after the
/// pass (its type is in the topic list).
fn kind_of(topic: &str, type_name: &str, encoding: &str, odometry: &str, command: &str) -> Kind {
    if encoding != "cdr" {
        return Kind::Skipped;
    }
    match type_name {
        t if topic == odometry && t == Odometry::NAME => Kind::Odometry,
        t if topic == command && t == Twist::NAME => Kind::Twist,
        t if topic == command && t == TwistStamped::NAME => Kind::TwistStamped,
        _ => Kind::Skipped,
    }
}

fn decode<T: RosMessage>(topic: &str, index: usize, data: &[u8]) -> Result<T, BagError> {
    cdr::decode(data).map_err(|error| BagError::Decode {
        topic: topic.to_owned(),
        index,
        error,
    })
}

fn check_time(topic: &str, index: usize, ns: u64, previous: Option<u64>) -> Result<(), BagError> {
    match previous {
        Some(previous_ns) if ns <= previous_ns => Err(BagError::TimeJump {
            topic: topic.to_owned(),
            index,
            t_ns: ns,
            previous_ns,
        }),
        _ => Ok(()),
    }
}

fn mcap_error(file: &FsPath, e: mcap::McapError) -> BagError {
    let message = match e {
        mcap::McapError::UnsupportedCompression(c) => format!(
            "chunks compressed with {c}: zstd and uncompressed chunks are read (recompress with `mcap compress --compression zstd`)"
        ),
        mcap::McapError::BadMagic => "not an MCAP file (bad magic)".into(),
        other => format!("unreadable MCAP: {other}"),
    };
    BagError::Mcap {
        path: file.to_path_buf(),
        message,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn split_files_sort_by_their_number() {
        let mut files: Vec<PathBuf> = ["b_10.mcap", "b_2.mcap", "b_0.mcap", "a.mcap"]
            .iter()
            .map(PathBuf::from)
            .collect();
        files.sort_by_key(|p| split_key(p));
        let names: Vec<_> = files
            .iter()
            .map(|p| p.to_string_lossy().into_owned())
            .collect();
        assert_eq!(names, ["a.mcap", "b_0.mcap", "b_2.mcap", "b_10.mcap"]);
    }
}
