//! [`DatasetError`]: why a log could not be read, written, checked or
//! generated, with the CSV line where a line is known.

use std::fmt;
use std::io;

use super::row::CSV_COLUMNS;
use crate::world::plant::PlantError;

/// Why a log could not be read, written, checked or generated.
///
/// `line` is the 1-based line of the CSV file (the header is line 1); for
/// rows given directly to [`Log::new`](super::Log::new) it is the line the
/// row would have in the file [`Log::write_csv_to`](super::Log::write_csv_to)
/// writes, i.e. row index + 2.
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
