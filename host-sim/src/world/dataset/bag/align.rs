//! The two streams aligned onto the sample time: for each grid point the
//! odometry message nearest to it, with the command in effect over the
//! sample (the rules are in the [module docs](super)).

use super::super::log::Log;
use super::super::row::LogRow;
use super::source::{CommandSample, OdometrySample, Streams};

/// What alignment kept and left out.
#[derive(Debug, Clone, PartialEq)]
pub struct Alignment {
    /// The rows, one per grid point kept.
    pub rows: Vec<LogRow>,
    /// The first odometry message's log time, ns: `t = 0` of the rows.
    pub start_ns: u64,
    /// Grid points in the odometry's span with no message within half a
    /// sample of them.
    pub without_odometry: usize,
    /// Grid points left out because no command was in effect over the
    /// sample (none yet, or the last one older than
    /// [`Log::GAP_FACTOR`] samples).
    pub without_command: usize,
}

/// The median interval of increasing stamps, ns (`None` for fewer than two).
pub(super) fn median_interval(ns: impl Iterator<Item = u64>) -> Option<u64> {
    let stamps: Vec<u64> = ns.collect();
    let mut d: Vec<u64> = stamps.windows(2).map(|w| w[1] - w[0]).collect();
    d.sort_unstable();
    d.get(d.len() / 2).copied()
}

/// Aligns the streams onto a grid of `sample_ns` from the first odometry
/// message.
pub(super) fn align(streams: &Streams, sample_ns: u64) -> Alignment {
    let Some(first) = streams.odometry.first() else {
        return Alignment {
            rows: Vec::new(),
            start_ns: 0,
            without_odometry: 0,
            without_command: 0,
        };
    };
    let start_ns = first.ns;
    let sample_ns = sample_ns.max(1);
    // The message nearest to each grid point (a tie goes to the later grid
    // point, so no message serves two).
    let mut chosen: Vec<(u64, u64, &OdometrySample)> = Vec::new();
    for s in &streams.odometry {
        let rel = s.ns - start_ns;
        let k = (rel + sample_ns / 2) / sample_ns;
        let off = rel.abs_diff(k * sample_ns);
        match chosen.last_mut() {
            Some((kk, best, slot)) if *kk == k => {
                if off < *best {
                    *best = off;
                    *slot = s;
                }
            }
            _ => chosen.push((k, off, s)),
        }
    }
    let grid_points = chosen.last().map_or(0, |c| c.0 as usize + 1);
    let without_odometry = grid_points - chosen.len();

    let max_age = (Log::GAP_FACTOR * sample_ns as f64) as u64;
    let commands: &[CommandSample] = &streams.commands;
    let mut j = 0;
    let mut rows = Vec::with_capacity(chosen.len());
    let mut without_command = 0;
    for (_, _, s) in chosen {
        // The command in effect at the middle of the sample's interval.
        let middle = s.ns + sample_ns / 2;
        while j < commands.len() && commands[j].ns <= middle {
            j += 1;
        }
        let Some(c) = j.checked_sub(1).map(|i| &commands[i]) else {
            without_command += 1;
            continue;
        };
        if middle - c.ns > max_age {
            without_command += 1;
            continue;
        }
        rows.push(LogRow {
            // Relative to the first message in integers first: a Unix time
            // in ns does not fit an f64's 53 bits.
            t: (s.ns - start_ns) as f64 / 1e9,
            x: s.x,
            y: s.y,
            theta: s.theta,
            v: s.v,
            omega: s.omega,
            v_cmd: c.v,
            omega_cmd: c.omega,
        });
    }
    Alignment {
        rows,
        start_ns,
        without_odometry,
        without_command,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: u64 = 1_000_000;

    fn odom(ns: u64, v: f64) -> OdometrySample {
        OdometrySample {
            ns,
            x: 0.0,
            y: 0.0,
            theta: 0.0,
            v,
            omega: 0.0,
        }
    }

    fn cmd(ns: u64, v: f64) -> CommandSample {
        CommandSample { ns, v, omega: -v }
    }

    #[test]
    fn faster_odometry_is_decimated_to_the_nearest_message_per_sample() {
        // 50 Hz odometry with 3 ms of offset, commands at 10 Hz 5 ms after
        // the grid points; a 1 s start offset as a bag's Unix time has.
        let t0 = 1_700_000_000_000 * MS;
        let streams = Streams {
            odometry: (0..46)
                .map(|i| odom(t0 + i * 20 * MS + 3 * MS, i as f64))
                .collect(),
            commands: (0..10)
                .map(|i| cmd(t0 + i * 100 * MS + 5 * MS, i as f64))
                .collect(),
            command_type: String::new(),
        };
        let a = align(&streams, 100 * MS);
        assert_eq!(a.start_ns, t0 + 3 * MS);
        assert_eq!((a.without_odometry, a.without_command), (0, 0));
        let got: Vec<(f64, f64, f64)> = a.rows.iter().map(|r| (r.t, r.v, r.v_cmd)).collect();
        assert_eq!(got.len(), 10);
        for (k, (t, v, u)) in got.into_iter().enumerate() {
            assert!((t - 0.1 * k as f64).abs() < 1e-12, "{t}");
            assert_eq!(v, 5.0 * k as f64, "every fifth odometry message");
            assert_eq!(u, k as f64, "the command sent just after the sample");
        }
    }

    #[test]
    fn gaps_in_either_stream_leave_samples_out() {
        // Odometry every 100 ms but 400..700 ms lost; commands stop after
        // 1.0 s (the last at 1.0 s acts until 1.0 + 0.25 − 0.05).
        let odometry = [
            0u64, 100, 200, 300, 700, 800, 900, 1000, 1100, 1200, 1300, 1400,
        ]
        .iter()
        .map(|&t| odom(t * MS, t as f64))
        .collect();
        let commands = (0..=10).map(|i| cmd(i * 100 * MS, i as f64)).collect();
        let a = align(
            &Streams {
                odometry,
                commands,
                command_type: String::new(),
            },
            100 * MS,
        );
        assert_eq!(a.without_odometry, 3);
        // 1.2 s: the last command (1.0 s) is 0.25 s older than 1.25 s,
        // still in effect; 1.3 and 1.4 s: stale.
        assert_eq!(a.without_command, 2);
        let times: Vec<u64> = a.rows.iter().map(|r| (r.t * 1e3).round() as u64).collect();
        assert_eq!(times, [0, 100, 200, 300, 700, 800, 900, 1000, 1100, 1200]);
        assert_eq!(a.rows[9].v_cmd, 10.0);
    }
}
