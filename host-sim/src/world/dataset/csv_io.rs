//! Reading and writing a [`Log`] as CSV (the format is in the
//! [module docs](super)): columns found by name, every rejected row named by
//! its line.

use std::io;
use std::path::Path;

use super::error::DatasetError;
use super::log::{check_row, Log};
use super::row::{LogRow, CSV_COLUMNS};

impl Log {
    /// Reads a CSV log from a file (see the [module docs](super)).
    pub fn read_csv(path: impl AsRef<Path>) -> Result<Self, DatasetError> {
        let file = std::fs::File::open(path)?;
        Self::read_csv_from(io::BufReader::new(file))
    }

    /// Reads a CSV log from any reader (see the [module docs](super)).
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
}
