//! Driving logs: generating them on the simulated robot, reading and writing
//! them as CSV, and deriving the per-channel training tuples of the paper's
//! data set `D = {u_i, s_i, ξ_i, ξ'_i}` (Sec. III-A1).
//!
//! # CSV format
//!
//! One row per sample, a header naming the columns
//! `t,x,y,theta,v,omega,v_cmd,omega_cmd` ([`CSV_COLUMNS`]; SI units,
//! radians). Columns are found by name, so their order is free and extra
//! columns are ignored; whitespace around fields is trimmed and lines
//! starting with `#` are comments. Row `k` holds the state measured at `t_k`
//! and the command sent at `t_k`, which the robot then applied until
//! `t_{k+1}`; a sample the localisation lost is left out. Reading rejects, naming the line: a missing column, a row with
//! another number of fields, a field that is not a number, a non-finite
//! value, and a time stamp that does not increase strictly. Samples need not
//! be evenly spaced: every finite difference uses its own interval.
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
//! [`generate`] drives the [`Plant`] with rich excitation: each command
//! channel independently follows random segments (0.5 s to 4 s by default)
//! that hold a level, ramp to a new level, oscillate, or stop, within the
//! [`CommandLimits`]. The default is the paper's 25 042 training samples at
//! 10 Hz on the training terrain.
//!
//! # Example
//!
//! ```
//! use infeat::Channel;
//! use infeat_sim::dataset::{generate, ChannelData, GenerateConfig, Log};
//! use infeat_sim::plant::Terrain;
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
//! # Ok::<(), infeat_sim::dataset::DatasetError>(())
//! ```

use std::fmt;
use std::io;
use std::path::Path;

use infeat::{Channel, Interval, Pose, State, Twist};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::world::plant::{MeasurementNoise, Plant, PlantError, Terrain, Vehicle};

/// The CSV columns, in the order [`Log::write_csv_to`] writes them.
pub const CSV_COLUMNS: [&str; 8] = ["t", "x", "y", "theta", "v", "omega", "v_cmd", "omega_cmd"];

/// One logged sample: the measured state at `t` and the command sent at `t`.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct LogRow {
    /// Time, s.
    pub t: f64,
    /// East, m.
    pub x: f64,
    /// North, m.
    pub y: f64,
    /// Heading, rad.
    pub theta: f64,
    /// Forward speed, m/s.
    pub v: f64,
    /// Turn rate, rad/s.
    pub omega: f64,
    /// Speed command, m/s.
    pub v_cmd: f64,
    /// Turn-rate command, rad/s.
    pub omega_cmd: f64,
}

impl LogRow {
    /// A row from a time, a state and a command.
    pub fn new(t: f64, state: &State<f64>, command: &Twist<f64>) -> Self {
        Self {
            t,
            x: state.pose.x,
            y: state.pose.y,
            theta: state.pose.theta,
            v: state.twist.v,
            omega: state.twist.omega,
            v_cmd: command.v,
            omega_cmd: command.omega,
        }
    }

    /// The measured state.
    pub fn state(&self) -> State<f64> {
        State {
            pose: Pose {
                x: self.x,
                y: self.y,
                theta: self.theta,
            },
            twist: self.twist(),
        }
    }

    /// The measured body velocity `ξ = [v, ω]`.
    pub fn twist(&self) -> Twist<f64> {
        Twist {
            v: self.v,
            omega: self.omega,
        }
    }

    /// The command (`v_cmd`, `ω_cmd`).
    pub fn command(&self) -> Twist<f64> {
        Twist {
            v: self.v_cmd,
            omega: self.omega_cmd,
        }
    }

    /// The values in [`CSV_COLUMNS`] order.
    pub fn values(&self) -> [f64; 8] {
        [
            self.t,
            self.x,
            self.y,
            self.theta,
            self.v,
            self.omega,
            self.v_cmd,
            self.omega_cmd,
        ]
    }

    fn from_values(v: [f64; 8]) -> Self {
        let [t, x, y, theta, v, omega, v_cmd, omega_cmd] = v;
        Self {
            t,
            x,
            y,
            theta,
            v,
            omega,
            v_cmd,
            omega_cmd,
        }
    }
}

/// Why a log could not be read, written, checked or generated.
///
/// `line` is the 1-based line of the CSV file (the header is line 1); for
/// rows given directly to [`Log::new`] it is the line the row would have in
/// the file [`Log::write_csv_to`] writes, i.e. row index + 2.
#[derive(Debug)]
pub enum DatasetError {
    /// Reading or writing the file failed.
    Io(io::Error),
    /// The CSV structure is broken (e.g. a row with another number of
    /// fields, invalid UTF-8).
    Csv {
        /// Line of the offending record, when known.
        line: Option<u64>,
        /// The CSV reader's message.
        message: String,
    },
    /// The header lacks these required columns.
    MissingColumns(Vec<&'static str>),
    /// A required column appears more than once in the header.
    DuplicateColumn(&'static str),
    /// A field is not a number.
    Malformed {
        /// CSV line.
        line: u64,
        /// Column name.
        column: &'static str,
        /// The field as read.
        value: String,
    },
    /// A value is NaN or infinite.
    NonFinite {
        /// CSV line.
        line: u64,
        /// Column name.
        column: &'static str,
    },
    /// A time stamp is not greater than the one before it.
    NonMonotoneTime {
        /// CSV line of the later row.
        line: u64,
        /// Its time stamp.
        t: f64,
        /// The previous row's time stamp.
        previous: f64,
    },
    /// A generation setting is out of range.
    InvalidConfig(&'static str),
    /// The plant rejected its parameters.
    Plant(PlantError),
}

impl fmt::Display for DatasetError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Io(e) => write!(f, "log I/O failed: {e}"),
            Self::Csv {
                line: Some(line),
                message,
            } => write!(f, "line {line}: malformed CSV: {message}"),
            Self::Csv {
                line: None,
                message,
            } => write!(f, "malformed CSV: {message}"),
            Self::MissingColumns(cols) => write!(
                f,
                "CSV header lacks column(s) {} (need {})",
                cols.join(", "),
                CSV_COLUMNS.join(",")
            ),
            Self::DuplicateColumn(c) => write!(f, "CSV header names column {c} twice"),
            Self::Malformed {
                line,
                column,
                value,
            } => write!(f, "line {line}: column {column}: {value:?} is not a number"),
            Self::NonFinite { line, column } => {
                write!(f, "line {line}: column {column} is not finite")
            }
            Self::NonMonotoneTime { line, t, previous } => write!(
                f,
                "line {line}: time {t} s does not increase (previous row: {previous} s)"
            ),
            Self::InvalidConfig(what) => write!(f, "invalid data-generation setting: {what}"),
            Self::Plant(e) => write!(f, "{e}"),
        }
    }
}

impl std::error::Error for DatasetError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            Self::Io(e) => Some(e),
            Self::Plant(e) => Some(e),
            _ => None,
        }
    }
}

impl From<io::Error> for DatasetError {
    fn from(e: io::Error) -> Self {
        Self::Io(e)
    }
}

impl From<PlantError> for DatasetError {
    fn from(e: PlantError) -> Self {
        Self::Plant(e)
    }
}

impl From<csv::Error> for DatasetError {
    fn from(e: csv::Error) -> Self {
        if e.is_io_error() {
            if let csv::ErrorKind::Io(io) = e.into_kind() {
                return Self::Io(io);
            }
            return Self::Csv {
                line: None,
                message: "I/O error".into(),
            };
        }
        Self::Csv {
            line: e.position().map(|p| p.line()),
            message: e.to_string(),
        }
    }
}

/// A checked log: every value finite, time strictly increasing.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Log {
    rows: Vec<LogRow>,
}

/// The line a row would have in the CSV file (header on line 1).
fn line_of(index: usize) -> u64 {
    index as u64 + 2
}

fn check_row(row: &LogRow, line: u64, previous: Option<f64>) -> Result<(), DatasetError> {
    for (value, column) in row.values().iter().zip(CSV_COLUMNS) {
        if !value.is_finite() {
            return Err(DatasetError::NonFinite { line, column });
        }
    }
    match previous {
        Some(previous) if row.t <= previous => Err(DatasetError::NonMonotoneTime {
            line,
            t: row.t,
            previous,
        }),
        _ => Ok(()),
    }
}

impl Log {
    /// A log from rows, checked as the CSV reader checks them.
    pub fn new(rows: Vec<LogRow>) -> Result<Self, DatasetError> {
        let mut previous = None;
        for (i, row) in rows.iter().enumerate() {
            check_row(row, line_of(i), previous)?;
            previous = Some(row.t);
        }
        Ok(Self { rows })
    }

    /// The rows.
    pub fn rows(&self) -> &[LogRow] {
        &self.rows
    }

    /// The rows, by value.
    pub fn into_rows(self) -> Vec<LogRow> {
        self.rows
    }

    /// Number of rows.
    pub fn len(&self) -> usize {
        self.rows.len()
    }

    /// `true` for a log without rows.
    pub fn is_empty(&self) -> bool {
        self.rows.is_empty()
    }

    /// Time from the first to the last row, s (0 for fewer than two rows).
    pub fn duration(&self) -> f64 {
        match (self.rows.first(), self.rows.last()) {
            (Some(a), Some(b)) => b.t - a.t,
            _ => 0.0,
        }
    }

    /// Reads a CSV log from a file (see the [module docs](self)).
    pub fn read_csv(path: impl AsRef<Path>) -> Result<Self, DatasetError> {
        let file = std::fs::File::open(path)?;
        Self::read_csv_from(io::BufReader::new(file))
    }

    /// Reads a CSV log from any reader (see the [module docs](self)).
    pub fn read_csv_from(reader: impl io::Read) -> Result<Self, DatasetError> {
        let mut csv = csv::ReaderBuilder::new()
            .has_headers(true)
            .trim(csv::Trim::All)
            .comment(Some(b'#'))
            .from_reader(reader);
        let header = csv.headers()?.clone();
        let mut index = [usize::MAX; 8];
        let mut missing = Vec::new();
        for (slot, column) in index.iter_mut().zip(CSV_COLUMNS) {
            let mut found = header.iter().enumerate().filter(|(_, h)| *h == column);
            match (found.next(), found.next()) {
                (Some((i, _)), None) => *slot = i,
                (Some(_), Some(_)) => return Err(DatasetError::DuplicateColumn(column)),
                (None, _) => missing.push(column),
            }
        }
        if !missing.is_empty() {
            return Err(DatasetError::MissingColumns(missing));
        }

        let mut rows = Vec::new();
        let mut previous = None;
        let mut record = csv::StringRecord::new();
        while csv.read_record(&mut record)? {
            let line = record.position().map_or(0, |p| p.line());
            let mut values = [0.0; 8];
            for ((value, &i), column) in values.iter_mut().zip(index.iter()).zip(CSV_COLUMNS) {
                // The reader is not flexible, so every record has the
                // header's field count and `i` is in range.
                let field = record.get(i).unwrap_or("");
                *value = field.parse().map_err(|_| DatasetError::Malformed {
                    line,
                    column,
                    value: field.to_string(),
                })?;
            }
            let row = LogRow::from_values(values);
            check_row(&row, line, previous)?;
            previous = Some(row.t);
            rows.push(row);
        }
        Ok(Self { rows })
    }

    /// Writes the log as CSV to a file, creating or truncating it.
    pub fn write_csv(&self, path: impl AsRef<Path>) -> Result<(), DatasetError> {
        let file = std::fs::File::create(path)?;
        self.write_csv_to(io::BufWriter::new(file))
    }

    /// Writes the log as CSV (header, then one row per sample; numbers in
    /// the shortest form that reads back to the same `f64`).
    pub fn write_csv_to(&self, writer: impl io::Write) -> Result<(), DatasetError> {
        // The header is written explicitly so that it is there for an empty
        // log too; the rows' fields are in the same order.
        let mut csv = csv::WriterBuilder::new()
            .has_headers(false)
            .from_writer(writer);
        csv.write_record(CSV_COLUMNS)?;
        for row in &self.rows {
            csv.serialize(row)?;
        }
        csv.flush()?;
        Ok(())
    }

    /// One [`Transition`] per pair of consecutive rows, each with its own
    /// interval, except across a gap: an interval more than
    /// [`Log::GAP_FACTOR`] times the log's median is where samples were lost
    /// (a localisation dropout), and the command logged before it need not
    /// be the one that acted over it.
    pub fn transitions(&self) -> Vec<Transition> {
        let mut intervals: Vec<f64> = self.rows.windows(2).map(|w| w[1].t - w[0].t).collect();
        intervals.sort_unstable_by(f64::total_cmp);
        let gap = intervals
            .get(intervals.len() / 2)
            .map_or(f64::INFINITY, |median| Self::GAP_FACTOR * median);
        self.rows
            .windows(2)
            .filter_map(|w| match w {
                [a, b] if b.t - a.t <= gap => Some(Transition::between(a, b)),
                _ => None,
            })
            .collect()
    }

    /// The log with each row's command replaced by the command that acted
    /// over the interval after it on a drive with `latency` samples of
    /// command latency: the one logged `latency` samples (median intervals)
    /// earlier. A row without a logged command that far back, within half
    /// an interval, is left out (the first `latency` rows, and rows just
    /// after a gap). `latency = 0` returns the log as it is.
    pub fn with_latency(&self, latency: usize) -> Result<Self, DatasetError> {
        if latency == 0 {
            return Ok(self.clone());
        }
        let mut intervals: Vec<f64> = self.rows.windows(2).map(|w| w[1].t - w[0].t).collect();
        intervals.sort_unstable_by(f64::total_cmp);
        let Some(&median) = intervals.get(intervals.len() / 2) else {
            return Ok(self.clone());
        };
        let back = latency as f64 * median;
        let mut rows = Vec::with_capacity(self.rows.len());
        let mut j = 0;
        for row in &self.rows {
            let target = row.t - back;
            while j + 1 < self.rows.len() && self.rows[j + 1].t <= target + 0.5 * median {
                j += 1;
            }
            let source = &self.rows[j];
            if (source.t - target).abs() <= 0.5 * median && source.t < row.t {
                rows.push(LogRow {
                    v_cmd: source.v_cmd,
                    omega_cmd: source.omega_cmd,
                    ..*row
                });
            }
        }
        Self::new(rows)
    }

    /// An interval this many times the median one is a gap in the log.
    pub const GAP_FACTOR: f64 = 2.5;
}

/// Two consecutive samples as one finite-difference tuple: state and
/// command at `t_k`, rate over `[t_k, t_{k+1}]`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Transition {
    /// `t_k`, s.
    pub t: f64,
    /// `t_{k+1} − t_k`, s (positive).
    pub dt: f64,
    /// Measured `ξ_k = [v, ω]`.
    pub twist: Twist<f64>,
    /// Command `u_k` applied over the interval.
    pub command: Twist<f64>,
    /// `ξ'_k = (ξ_{k+1} − ξ_k) / dt`.
    pub rate: Twist<f64>,
}

impl Transition {
    /// The transition from row `a` to row `b` (`b.t > a.t`).
    pub fn between(a: &LogRow, b: &LogRow) -> Self {
        let dt = b.t - a.t;
        Self {
            t: a.t,
            dt,
            twist: a.twist(),
            command: a.command(),
            rate: Twist {
                v: (b.v - a.v) / dt,
                omega: (b.omega - a.omega) / dt,
            },
        }
    }
}

/// One training tuple of one channel: inputs `(v, ω, u)`, target `ξ'`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ChannelSample {
    /// Forward speed, m/s.
    pub v: f64,
    /// Turn rate, rad/s.
    pub omega: f64,
    /// The channel's command.
    pub command: f64,
    /// The channel's measured rate `ξ'`.
    pub rate: f64,
}

impl ChannelSample {
    /// The forward model's inputs `[v, ω, u]` (paper eq. 20–21).
    pub fn inputs(&self) -> [f64; 3] {
        [self.v, self.omega, self.command]
    }

    /// The channel's own state component `ξ` (the regressor next to the
    /// input feature in eq. 19).
    pub fn own(&self, channel: Channel) -> f64 {
        match channel {
            Channel::Speed => self.v,
            Channel::TurnRate => self.omega,
        }
    }

    /// The channel's tuple of a transition.
    pub fn of(transition: &Transition, channel: Channel) -> Self {
        Self {
            v: transition.twist.v,
            omega: transition.twist.omega,
            command: transition.command.get(channel),
            rate: transition.rate.get(channel),
        }
    }
}

/// All training tuples of one channel.
#[derive(Debug, Clone, PartialEq)]
pub struct ChannelData {
    /// Which channel.
    pub channel: Channel,
    /// The tuples, in time order.
    pub samples: Vec<ChannelSample>,
}

impl ChannelData {
    /// The channel's tuples of the given transitions.
    pub fn from_transitions(transitions: &[Transition], channel: Channel) -> Self {
        Self {
            channel,
            samples: transitions
                .iter()
                .map(|t| ChannelSample::of(t, channel))
                .collect(),
        }
    }

    /// The channel's tuples of every transition of `log`.
    pub fn from_log(log: &Log, channel: Channel) -> Self {
        Self::from_transitions(&log.transitions(), channel)
    }
}

/// The commands the robot accepts, per channel.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CommandLimits {
    /// Lowest speed command, m/s.
    pub v_min: f64,
    /// Highest speed command, m/s.
    pub v_max: f64,
    /// Lowest turn-rate command, rad/s.
    pub omega_min: f64,
    /// Highest turn-rate command, rad/s.
    pub omega_max: f64,
}

impl Default for CommandLimits {
    /// `v_cmd ∈ [−0.5, 1.6]` m/s, `ω_cmd ∈ [−1, 1]` rad/s.
    fn default() -> Self {
        Self {
            v_min: -0.5,
            v_max: 1.6,
            omega_min: -1.0,
            omega_max: 1.0,
        }
    }
}

impl CommandLimits {
    /// The channel's limits as an interval; `None` unless finite and
    /// ordered.
    pub fn interval(&self, channel: Channel) -> Option<Interval<f64>> {
        match channel {
            Channel::Speed => Interval::new(self.v_min, self.v_max),
            Channel::TurnRate => Interval::new(self.omega_min, self.omega_max),
        }
    }
}

/// Settings of [`generate`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GenerateConfig {
    /// Training samples (transitions); the log has one row more.
    pub samples: usize,
    /// Nominal sampling period, s.
    pub dt: f64,
    /// Each period is drawn uniformly from `dt · [1 − jitter, 1 + jitter]`
    /// (irregular logging); `0` for a regular grid, at most `0.9`.
    pub dt_jitter: f64,
    /// Shortest and longest excitation segment, s.
    pub segment_s: [f64; 2],
    /// Command limits; every command stays inside them.
    pub limits: CommandLimits,
    /// Sensor noise added to the logged states (a dropout leaves its
    /// samples out of the log, as a logger would).
    pub measurement_noise: MeasurementNoise,
    /// The robot: drive model, geometry, loops, latency.
    pub vehicle: Vehicle,
    /// Seed of the excitation and the plant's noise.
    pub seed: u64,
}

impl Default for GenerateConfig {
    /// The paper's 25 042 samples at 10 Hz, default limits, the realistic
    /// vehicle and sensing ([`Vehicle::default`], [`MeasurementNoise::default`]).
    fn default() -> Self {
        Self {
            samples: 25_042,
            dt: 0.1,
            dt_jitter: 0.0,
            segment_s: [0.5, 4.0],
            limits: CommandLimits::default(),
            measurement_noise: MeasurementNoise::default(),
            vehicle: Vehicle::default(),
            seed: 1,
        }
    }
}

impl GenerateConfig {
    /// The defaults with `samples` and `seed` on `plant`'s vehicle and
    /// sensing (drive `plant`'s terrains with it).
    pub fn on_plant(plant: &crate::world::plant::PlantConfig, samples: usize, seed: u64) -> Self {
        Self {
            samples,
            seed,
            measurement_noise: plant.sensing,
            vehicle: plant.vehicle,
            ..Self::default()
        }
    }

    fn check(&self) -> Result<(), DatasetError> {
        let [short, long] = self.segment_s;
        if !(self.dt.is_finite() && self.dt > 0.0) {
            return Err(DatasetError::InvalidConfig("dt must be positive"));
        }
        if !(0.0..=0.9).contains(&self.dt_jitter) {
            return Err(DatasetError::InvalidConfig("dt_jitter must be in [0, 0.9]"));
        }
        if !(short.is_finite() && long.is_finite() && short > 0.0 && short <= long) {
            return Err(DatasetError::InvalidConfig(
                "segment_s must be positive and ordered",
            ));
        }
        if self.limits.interval(Channel::Speed).is_none()
            || self.limits.interval(Channel::TurnRate).is_none()
        {
            return Err(DatasetError::InvalidConfig(
                "command limits must be finite and ordered",
            ));
        }
        Ok(())
    }
}

/// One excitation segment of one command channel.
#[derive(Debug, Clone, Copy)]
enum Segment {
    Hold(f64),
    Ramp {
        from: f64,
        to: f64,
        t0: f64,
        t1: f64,
    },
    Sine {
        centre: f64,
        amplitude: f64,
        period: f64,
        phase: f64,
    },
}

impl Segment {
    fn value(&self, t: f64) -> f64 {
        match *self {
            Segment::Hold(u) => u,
            Segment::Ramp { from, to, t0, t1 } => {
                let s = ((t - t0) / (t1 - t0)).clamp(0.0, 1.0);
                from + s * (to - from)
            }
            Segment::Sine {
                centre,
                amplitude,
                period,
                phase,
            } => centre + amplitude * (std::f64::consts::TAU * t / period + phase).sin(),
        }
    }
}

/// Random piecewise excitation of one command channel within `[lo, hi]`.
#[derive(Debug)]
struct Excitation {
    lo: f64,
    hi: f64,
    segment: Segment,
    ends_at: f64,
}

impl Excitation {
    fn new(limits: Interval<f64>) -> Self {
        Self {
            lo: limits.lo,
            hi: limits.hi,
            segment: Segment::Hold(0.0),
            ends_at: 0.0,
        }
    }

    fn command(&mut self, t: f64, segment_s: [f64; 2], rng: &mut ChaCha8Rng) -> f64 {
        if t >= self.ends_at {
            let current = self.segment.value(t).clamp(self.lo, self.hi);
            let length = rng.random_range(segment_s[0]..=segment_s[1]);
            let level = rng.random_range(self.lo..=self.hi);
            let kind: f64 = rng.random();
            self.segment = if kind < 0.1 {
                Segment::Hold(0.0_f64.clamp(self.lo, self.hi))
            } else if kind < 0.55 {
                Segment::Hold(level)
            } else if kind < 0.85 {
                Segment::Ramp {
                    from: current,
                    to: level,
                    t0: t,
                    t1: t + length,
                }
            } else {
                let room = (level - self.lo).min(self.hi - level);
                Segment::Sine {
                    centre: level,
                    amplitude: rng.random_range(0.0..=room.max(0.0)),
                    period: rng.random_range(1.0..=6.0),
                    phase: rng.random_range(0.0..std::f64::consts::TAU),
                }
            };
            self.ends_at = t + length;
        }
        self.segment.value(t).clamp(self.lo, self.hi)
    }
}

/// Drives a [`Plant`] on `terrain` from rest at the origin with random
/// excitation (see the [module docs](self)) and logs `samples + 1` measured
/// rows (driving on through a dropout, whose samples are not logged).
/// Deterministic in `config.seed`.
pub fn generate(terrain: &Terrain, config: &GenerateConfig) -> Result<Log, DatasetError> {
    generate_observed(terrain, config, None)
}

/// [`generate`], counting each sample on `progress` (a job of
/// `config.samples + 1` steps).
pub fn generate_observed(
    terrain: &Terrain,
    config: &GenerateConfig,
    progress: Option<&crate::world::progress::Progress>,
) -> Result<Log, DatasetError> {
    config.check()?;
    let (Some(v_limits), Some(omega_limits)) = (
        config.limits.interval(Channel::Speed),
        config.limits.interval(Channel::TurnRate),
    ) else {
        return Err(DatasetError::InvalidConfig(
            "command limits must be finite and ordered",
        ));
    };
    // Separate streams so that the excitation does not shift when the
    // plant's noise model draws differently.
    let mut rng = ChaCha8Rng::seed_from_u64(config.seed);
    let plant_seed = rng.random::<u64>();
    let mut plant = Plant::checked(
        config.vehicle,
        terrain.clone(),
        State::default(),
        config.measurement_noise,
        plant_seed,
    )?;
    let mut v_excitation = Excitation::new(v_limits);
    let mut omega_excitation = Excitation::new(omega_limits);

    let mut rows = Vec::with_capacity(config.samples.saturating_add(1));
    let mut t = 0.0;
    // Until `samples + 1` rows are logged: a dropout's samples are driven
    // but not logged.
    while rows.len() <= config.samples {
        let command = Twist {
            v: v_excitation.command(t, config.segment_s, &mut rng),
            omega: omega_excitation.command(t, config.segment_s, &mut rng),
        };
        let measured = plant.measure();
        if measured.twist.v.is_finite() {
            rows.push(LogRow::new(t, &measured, &command));
            if let Some(p) = progress {
                p.inc(|| format!("t = {t:.0} s"));
            }
        }
        if rows.len() <= config.samples {
            let jitter = if config.dt_jitter > 0.0 {
                rng.random_range(-config.dt_jitter..=config.dt_jitter)
            } else {
                0.0
            };
            let dt = config.dt * (1.0 + jitter);
            plant.step(command, dt);
            t += dt;
        }
    }
    Log::new(rows)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn with_latency_takes_the_command_logged_that_many_samples_before() {
        let row = |t: f64, u: f64| LogRow {
            t,
            x: 0.0,
            y: 0.0,
            theta: 0.0,
            v: t,
            omega: 0.0,
            v_cmd: u,
            omega_cmd: -u,
        };
        // Rows every 0.1 s with a gap of three lost samples after t = 0.3.
        let times = [0.0, 0.1, 0.2, 0.3, 0.7, 0.8, 0.9];
        let log = Log::new(times.iter().map(|&t| row(t, 10.0 * t)).collect()).expect("log");
        assert_eq!(log.with_latency(0).expect("aligned"), log);
        let aligned = log.with_latency(1).expect("aligned");
        let got: Vec<(f64, f64, f64)> = aligned
            .rows()
            .iter()
            .map(|r| (r.t, r.v_cmd, r.omega_cmd))
            .collect();
        // The first row has no command before it, nor has the row after the
        // gap (t = 0.7: nothing was logged at 0.6); every other row takes
        // the previous sample's command.
        let want = [
            (0.1, 0.0, -0.0),
            (0.2, 1.0, -1.0),
            (0.3, 2.0, -2.0),
            (0.8, 7.0, -7.0),
            (0.9, 8.0, -8.0),
        ];
        assert_eq!(got.len(), want.len(), "{got:?}");
        for (g, w) in got.iter().zip(&want) {
            assert!(
                (g.0 - w.0).abs() < 1e-12 && (g.1 - w.1).abs() < 1e-9 && (g.2 - w.2).abs() < 1e-9,
                "{got:?}"
            );
        }
        // The states are the rows' own.
        assert!(aligned.rows().iter().all(|r| (r.v - r.t).abs() < 1e-12));
        // Across the gap (0.3 → 0.8) no transition is formed.
        assert!(aligned.transitions().iter().all(|t| t.dt < 0.15));
    }

    #[test]
    fn generated_commands_stay_within_limits_and_vary() {
        let config = GenerateConfig {
            samples: 2000,
            ..GenerateConfig::default()
        };
        let log = generate(&Terrain::training(), &config).expect("generates");
        let l = config.limits;
        let (mut lo_v, mut hi_v) = (f64::INFINITY, f64::NEG_INFINITY);
        for r in log.rows() {
            assert!(r.v_cmd >= l.v_min && r.v_cmd <= l.v_max);
            assert!(r.omega_cmd >= l.omega_min && r.omega_cmd <= l.omega_max);
            lo_v = lo_v.min(r.v_cmd);
            hi_v = hi_v.max(r.v_cmd);
        }
        assert!(hi_v - lo_v > 1.5, "speed commands span only {lo_v}..{hi_v}");
        assert_eq!(log, generate(&Terrain::training(), &config).expect("again"));
    }

    #[test]
    fn jittered_periods_are_used_as_logged() {
        let config = GenerateConfig {
            samples: 50,
            dt_jitter: 0.3,
            ..GenerateConfig::default()
        };
        let log = generate(&Terrain::training(), &config).expect("generates");
        let tr = log.transitions();
        assert!(tr.iter().any(|t| (t.dt - 0.1).abs() > 0.01));
        for (t, w) in tr.iter().zip(log.rows().windows(2)) {
            assert_eq!(t.dt, w[1].t - w[0].t);
            assert_eq!(t.rate.v, (w[1].v - w[0].v) / t.dt);
        }
    }
}
