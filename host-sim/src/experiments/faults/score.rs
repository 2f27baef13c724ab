//! Stage 3 of a scenario: its entry from the records, the stops and the
//! recovery, and its CSV log.

use std::path::PathBuf;

use anyhow::Context;
use infeat::protocol::message::{command_flags, CommandMsg};

use crate::running::closed_loop::StepRecord;
use crate::running::metrics::analyse;

use super::bench::Bench;
use super::requests::RequestPlan;
use super::scenarios::{Scenario, Window};
use super::{CommandStep, FaultEntry, RequestOutcome, UNRECOVERED_AFTER_S};

/// Samples in a row that must be optimal, on the path, for the node to
/// count as recovered.
pub(super) const RECOVERED_SAMPLES: usize = 10;
/// Lateral error within which a sample counts as on the path, m.
pub(super) const RECOVERED_LATERAL_M: f64 = 0.25;
/// From the end of disturbance `w` until the node has been optimal (no
/// fallback, stop or watchdog), on the path and back at speed (80 % of its
/// mean true speed over the 2 s before `w`) for [`RECOVERED_SAMPLES`]
/// samples, s.
pub(super) fn recovery(
    records: &[StepRecord],
    flags: &[u8],
    lateral: &[f64],
    w: Window,
) -> Option<f64> {
    let before: Vec<f64> = records
        .iter()
        .filter(|r| r.t >= w.from_s - 2.0 && r.t < w.from_s)
        .map(|r| r.state.twist.v)
        .collect();
    let speed = 0.8 * before.iter().sum::<f64>() / before.len().max(1) as f64;
    let n = records.len().min(lateral.len()).min(flags.len());
    let finished = |i: usize| flags[i] & command_flags::STEP_MODE_MASK == 3;
    let good = |i: usize| {
        let mode = flags[i] & command_flags::STEP_MODE_MASK;
        (mode == 0 || mode == 3)
            && flags[i] & command_flags::WATCHDOG == 0
            && lateral[i].abs() < RECOVERED_LATERAL_M
            && (records[i].state.twist.v >= speed || finished(i))
    };
    (0..n)
        .filter(|&i| records[i].t >= w.to_s - 1e-9)
        .find(|&i| {
            let end = (i + RECOVERED_SAMPLES).min(n);
            // A run that finished in the meantime counts as recovered.
            (i..end).all(good) && (end - i == RECOVERED_SAMPLES || finished(end - 1))
        })
        .map(|i| records[i].t - w.to_s)
}

/// What [`drive`] hands to [`score`] besides the records.
pub(super) struct Score {
    /// Where the scenario's log goes.
    pub(super) log: PathBuf,
    pub(super) limits: [infeat::Interval<f32>; 2],
    pub(super) step_limit: CommandStep,
    pub(super) unchanged: bool,
    pub(super) finished: bool,
    pub(super) commands_applied: usize,
    pub(super) requests: Option<RequestPlan>,
}

/// Stage 3: the entry of a driven scenario.
pub(super) fn score(
    s: &Scenario,
    b: &Bench,
    course: &[[f64; 2]],
    records: &[StepRecord],
    flags: &[u8],
    x: Score,
) -> anyhow::Result<FaultEntry> {
    let smpc = infeat::smpc::SmpcConfig::<f64>::default();
    let analysis = analyse(s.name, records, course, &smpc)?;
    let lateral: Vec<f64> = analysis.samples.iter().map(|m| m.lateral).collect();
    let lim = x.limits;
    let out_of_limits = b
        .sent
        .iter()
        .filter(|c| !(lim[0].contains(c.v) && lim[1].contains(c.omega)))
        .count();
    let mut max_step = CommandStep::default();
    for w in b.sent.windows(2) {
        // NaN makes the step NaN, which no limit admits.
        let dv = f64::from((w[1].v - w[0].v).abs());
        let dw = f64::from((w[1].omega - w[0].omega).abs());
        max_step.v = if dv.is_nan() {
            f64::NAN
        } else {
            max_step.v.max(dv)
        };
        max_step.omega = if dw.is_nan() {
            f64::NAN
        } else {
            max_step.omega.max(dw)
        };
    }
    let stopping = |c: &CommandMsg| {
        c.flags & command_flags::STEP_MODE_MASK == 2 || c.flags & command_flags::WATCHDOG != 0
    };
    let mut safe_stops = 0;
    let mut was = false;
    for c in &b.sent {
        let now = stopping(c);
        safe_stops += usize::from(now && !was);
        was = now;
    }
    write_log(&x.log, records, flags, &lateral)?;
    // A scheduled disturbance counts from its end; a stop the scenario did
    // not schedule (a watchdog trip under lost frames) from the stop's end,
    // the slowest of them.
    let (recovery_s, unrecovered_stops) = match s.disturbance {
        Some(w) => (recovery(records, flags, &lateral, w), 0),
        None => {
            let mut worst: Option<f64> = None;
            let mut unrecovered = 0;
            for w in stop_episodes(records, flags) {
                let end = records.last().map_or(0.0, |r| r.t);
                match recovery(records, flags, &lateral, w) {
                    Some(r) => worst = Some(worst.map_or(r, |x| x.max(r))),
                    // A run cut short may end before the recovery could; a
                    // stop still on at the end counts from its start.
                    None if end - if w.to_s >= end { w.from_s } else { w.to_s }
                        > UNRECOVERED_AFTER_S =>
                    {
                        unrecovered += 1
                    }
                    None => {}
                }
            }
            (worst, unrecovered)
        }
    };
    let requests = x.requests.map(|r| RequestOutcome {
        bad_sent: r.bad_sent,
        refused: r.refused,
        expected_code: format!("{:?}", r.expected),
        unchanged: x.unchanged,
        good_accepted: r.good_sent.then_some(r.good_accepted.unwrap_or(false)),
    });
    Ok(FaultEntry {
        name: s.name.into(),
        summary: s.summary.into(),
        link: s.link,
        completed: x.finished,
        lateral_max_m: analysis.summary.lateral_max_m,
        constraint_violations: analysis.summary.constraint_violations,
        commands: b.sent.len(),
        commands_out_of_limits: out_of_limits,
        max_command_step: max_step,
        command_step_limit: x.step_limit,
        panics: 0,
        panic_message: None,
        safe_stops,
        stop_due: s.stop_due,
        recovery_s,
        unrecovered_stops,
        time_s: records.last().map_or(0.0, |r| r.t),
        progress_m: [
            analysis.samples.last().map_or(0.0, |m| m.progress),
            crate::world::course::course_length(course),
        ],
        commands_applied: x.commands_applied,
        frames_dropped: b.up.dropped + b.down.dropped,
        bits_flipped: b.up.flipped + b.down.flipped,
        faults_injected: b.injected,
        node: b.counts(),
        requests,
        broken_rules: Vec::new(),
    })
}

/// `DIR/<scenario>.csv`: per sample the true state, the command the drive
/// held, its flags and the true lateral error.
pub(super) fn write_log(
    path: &std::path::Path,
    records: &[StepRecord],
    flags: &[u8],
    lateral: &[f64],
) -> anyhow::Result<()> {
    let mut w =
        csv::Writer::from_path(path).with_context(|| format!("writing {}", path.display()))?;
    w.write_record([
        "t",
        "x",
        "y",
        "theta",
        "v",
        "omega",
        "v_cmd",
        "omega_cmd",
        "flags",
        "lateral",
    ])?;
    for ((r, f), l) in records.iter().zip(flags).zip(lateral) {
        let st = &r.state;
        w.serialize((
            r.t,
            st.pose.x,
            st.pose.y,
            st.pose.theta,
            st.twist.v,
            st.twist.omega,
            r.report.command.v,
            r.report.command.omega,
            f,
            l,
        ))?;
    }
    w.flush()?;
    Ok(())
}

/// The spans over which the drive held a stopping command (the fallback's
/// stop ramp or the watchdog's).
pub(super) fn stop_episodes(records: &[StepRecord], flags: &[u8]) -> Vec<Window> {
    let stopping =
        |f: u8| f & command_flags::STEP_MODE_MASK == 2 || f & command_flags::WATCHDOG != 0;
    let mut out = Vec::new();
    let mut from = None;
    for (r, &f) in records.iter().zip(flags) {
        match (from, stopping(f)) {
            (None, true) => from = Some(r.t),
            (Some(t0), false) => {
                out.push(Window {
                    from_s: t0,
                    to_s: r.t,
                });
                from = None;
            }
            _ => {}
        }
    }
    if let (Some(t0), Some(last)) = (from, records.last()) {
        out.push(Window {
            from_s: t0,
            to_s: last.t,
        });
    }
    out
}
