//! Driving logs: generating them on the simulated robot, reading and writing
//! them as CSV, reading them from a ROS 2 bag, and deriving the per-channel
//! training tuples of the paper's data set `D = {u_i, s_i, ξ_i, ξ'_i}`
//! (Sec. III-A1).
//!
//! # CSV format
//!
//! One row per sample, a header naming the columns
//! `t,x,y,theta,v,omega,v_cmd,omega_cmd` ([`CSV_COLUMNS`]; SI units,
//! radians). Columns are found by name, so their order is free and extra
//! columns are ignored; whitespace around fields is trimmed and lines
//! starting with `#` are comments. Row `k` holds the state measured at `t_k`
//! and the command sent at `t_k`, which the robot then applied until
//! `t_{k+1}`; a sample the localisation lost is left out. Reading rejects,
//! naming the line: a missing column, a row with another number of fields,
//! a field that is not a number, a non-finite value, and a time stamp that
//! does not increase strictly. Samples need not be evenly spaced: every
//! finite difference uses its own interval.
//!
//! # Training tuples
//!
//! [`Log::transitions`] turns consecutive rows `k, k+1` into the rate
//! `ξ'_k = (ξ_{k+1} − ξ_k) / (t_{k+1} − t_k)` under the command `u_k`;
//! [`ChannelData`] keeps one channel's inputs `(v, ω, u)` and target `ξ'`.
//! An interval more than [`Log::GAP_FACTOR`] times the median is a gap (two
//! or more lost samples) and gives no tuple; a single lost sample (twice the
//! median) is kept, as one finite difference over the longer interval under
//! the command logged at its start (the factor leaves room for jittered
//! logging, up to 1.9 times the nominal period).
//!
//! # Generating data
//!
//! [`generate`] drives the [`Plant`](crate::world::plant::Plant) with rich
//! excitation: each command channel independently follows random segments
//! (0.5 s to 4 s by default) that hold a level, ramp to a new level,
//! oscillate, or stop, within the command limits
//! ([`DEFAULT_COMMAND_LIMITS`] by default). The default is the paper's 25 042 training samples at
//! 10 Hz on the training terrain.
//!
//! # Layout
//!
//! [`row`] is one sample and the CSV columns, [`error`] the error type,
//! [`log`] the checked log and its transitions, [`csv_io`] its CSV reading
//! and writing, [`bag`] its reading from a rosbag2 in MCAP storage (with
//! [`ros`], the ROS 2 messages), [`channel`] one channel's training
//! tuples, [`limits`] the command limits, [`generation`] the data
//! generation. Their public items (but those of `bag` and `ros`) are
//! re-exported here.
//!
//! # Example
//!
//! ```
//! use infeat::Channel;
//! use infeat_sim::world::dataset::{generate, ChannelData, GenerateConfig, Log};
//! use infeat_sim::world::plant::Terrain;
//!
//! let config = GenerateConfig { samples: 200, ..GenerateConfig::default() };
//! let log = generate(&Terrain::training(), &config)?;
//! assert_eq!(log.len(), 201);
//!
//! let mut csv = Vec::new();
//! log.write_csv_to(&mut csv)?;
//! let back = Log::read_csv_from(csv.as_slice())?;
//! assert_eq!(back, log);
//!
//! let speed = ChannelData::from_log(&log, Channel::Speed);
//! assert_eq!(speed.samples.len(), log.transitions().len());
//! assert!(speed.samples.len() > 190); // less any gaps the localisation left
//! # Ok::<(), infeat_sim::world::dataset::DatasetError>(())
//! ```

pub mod bag;
pub mod channel;
pub mod csv_io;
pub mod error;
pub mod generation;
pub mod limits;
pub mod log;
pub mod ros;
pub mod row;

pub use channel::{ChannelData, ChannelSample};
pub use error::DatasetError;
pub use generation::{generate, generate_observed, GenerateConfig};
pub use limits::{channel_limits, DEFAULT_COMMAND_LIMITS};
pub use log::{Log, Transition};
pub use row::{LogRow, CSV_COLUMNS};
