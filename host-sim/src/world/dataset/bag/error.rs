//! [`BagError`]: why a rosbag2 could not be read into a log, naming the
//! file, topic or message at fault.

use std::fmt;
use std::io;
use std::path::PathBuf;

use super::super::error::DatasetError;
use super::super::ros::cdr::CdrError;

/// Why a bag could not be read into a [`Log`](super::super::Log).
#[derive(Debug)]
pub enum BagError {
    /// Opening or reading a file failed.
    Io {
        /// The file.
        path: PathBuf,
        /// What failed.
        error: io::Error,
    },
    /// The path is neither an `.mcap` file nor a rosbag2 directory with
    /// `.mcap` files (what is there instead, and what to do).
    NotABag {
        /// The path given.
        path: PathBuf,
        /// Why not.
        why: String,
    },
    /// The MCAP structure is broken, or its chunks are compressed in a way
    /// this build does not read.
    Mcap {
        /// The file.
        path: PathBuf,
        /// The reader's message.
        message: String,
    },
    /// No channel has the topic.
    MissingTopic {
        /// The topic looked for.
        topic: String,
        /// Which stream it was to be (`odometry`, `commands`) and the option
        /// that names it.
        role: &'static str,
        /// Every topic there, with its type.
        present: Vec<(String, String)>,
    },
    /// The topic's messages are not of a type read for its role.
    UnknownType {
        /// The topic.
        topic: String,
        /// Its type (schema name) and message encoding.
        found: String,
        /// The types read for it.
        expected: &'static [&'static str],
    },
    /// A message does not decode as its type.
    Decode {
        /// The topic.
        topic: String,
        /// The message's index on its topic (0-based).
        index: usize,
        /// The decoder's message.
        error: CdrError,
    },
    /// A message's time stamp is earlier than, or equal to, the one before
    /// it on the same topic.
    TimeJump {
        /// The topic.
        topic: String,
        /// The message's index on its topic (0-based).
        index: usize,
        /// Its time, ns.
        t_ns: u64,
        /// The previous message's time, ns.
        previous_ns: u64,
    },
    /// Fewer samples align onto the sample time than training needs.
    TooFewSamples {
        /// Samples aligned.
        got: usize,
        /// Samples needed.
        needed: usize,
        /// What the two streams held (messages, time spans).
        streams: String,
    },
    /// The aligned rows did not make a log.
    Dataset(DatasetError),
}

fn secs(ns: u64) -> f64 {
    ns as f64 * 1e-9
}

impl fmt::Display for BagError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Io { path, error } => write!(f, "{}: {error}", path.display()),
            // The caller names the path it gave.
            Self::NotABag { why, .. } => write!(f, "{why}"),
            Self::Mcap { path, message } => write!(f, "{}: {message}", path.display()),
            Self::MissingTopic {
                topic,
                role,
                present,
            } => {
                write!(f, "no topic {topic} ({role}) in the bag; ")?;
                if present.is_empty() {
                    return write!(f, "it has no topics");
                }
                let list: Vec<String> = present.iter().map(|(t, ty)| format!("{t} ({ty})")).collect();
                write!(f, "its topics: {}", list.join(", "))
            }
            Self::UnknownType {
                topic,
                found,
                expected,
            } => write!(
                f,
                "topic {topic} holds {found}, not {}",
                expected.join(" or ")
            ),
            Self::Decode {
                topic,
                index,
                error,
            } => write!(f, "topic {topic}, message {index}: {error}"),
            Self::TimeJump {
                topic,
                index,
                t_ns,
                previous_ns,
            } => write!(
                f,
                "topic {topic}, message {index}: time jump: its stamp {:.9} s is not after the previous message's {:.9} s (the bag's clock went back; cut the bag there)",
                secs(*t_ns),
                secs(*previous_ns)
            ),
            Self::TooFewSamples {
                got,
                needed,
                streams,
            } => write!(
                f,
                "too few samples: {got} align onto the sample time, {needed} needed ({streams})"
            ),
            Self::Dataset(e) => write!(f, "{e}"),
        }
    }
}

impl std::error::Error for BagError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            Self::Io { error, .. } => Some(error),
            Self::Decode { error, .. } => Some(error),
            Self::Dataset(e) => Some(e),
            _ => None,
        }
    }
}

impl From<DatasetError> for BagError {
    fn from(e: DatasetError) -> Self {
        Self::Dataset(e)
    }
}
