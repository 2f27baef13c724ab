//! A checked log ([`Log`]) and its finite-difference transitions: gaps left
//! out, the commands re-aligned to a drive's latency.

use infeat::Twist;

use super::error::DatasetError;
use super::row::{LogRow, CSV_COLUMNS};

/// A checked log: every value finite, time strictly increasing.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Log {
    pub(super) rows: Vec<LogRow>,
}

/// The line a row would have in the CSV file (header on line 1).
fn line_of(index: usize) -> u64 {
    index as u64 + 2
}

/// Checks one row (at CSV `line`) as [`Log::new`] and the CSV reader do:
/// every value finite, the time after the `previous` row's.
pub(super) fn check_row(
    row: &LogRow,
    line: u64,
    previous: Option<f64>,
) -> Result<(), DatasetError> {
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
}
