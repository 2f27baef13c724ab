//! The demo's anchor stage: pure pursuit swept over lookahead and speed on
//! the test course, its front of lateral RMS against lap time, and each
//! SMPC variant against every setting that laps at least as fast
//! ([`crate::running::pure_pursuit`]).

use std::fmt::Write as _;

use serde::Serialize;

use crate::running::closed_loop::RunConfig;
use crate::running::metrics::RunSummary;
use crate::running::pure_pursuit::{best_within, front, sweep, PurePursuit, SettingSummary};

/// BLR-DNN's lateral RMS must be at most this share of the best pure
/// pursuit that laps at least as fast (issue 9's target).
pub const TARGET_RATIO: f64 = 0.7;
/// The straights' mean speed must be within this share of the reference.
pub const STRAIGHT_SPEED_TOLERANCE: f64 = 0.03;

/// One SMPC variant against the pure-pursuit settings that lap at least as
/// fast, means over the plant seeds.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FairComparison {
    /// `"BLR"`, `"DNN"`, `"BLR-DNN"` or `"MM"`.
    pub variant: String,
    /// Laps the variant completed, of `laps`.
    pub completed: usize,
    /// Seeds run.
    pub laps: usize,
    /// Mean lap time, s.
    pub time_s: f64,
    /// Mean lateral RMS, m.
    pub lateral_rms_m: f64,
    /// Mean true speed on the straights, m/s.
    pub straight_speed: f64,
    /// The most accurate pure pursuit at a mean lap time of at most
    /// `time_s`, if any completed every lap that fast.
    pub best_pure_pursuit: Option<SettingSummary>,
    /// `lateral_rms_m` over the pure pursuit's.
    pub ratio: f64,
}

/// What the anchor stage measured.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct AnchorOutcome {
    /// Every setting of the sweep.
    pub sweep: Vec<SettingSummary>,
    /// The sweep's front of lateral RMS against lap time.
    pub front: Vec<SettingSummary>,
    /// Each variant against the front.
    pub comparisons: Vec<FairComparison>,
    /// The course's speed reference on the straights, m/s.
    pub reference_speed: f64,
}

/// Sweeps pure pursuit on `cfg` over `seeds` plant seeds and sets every
/// variant of `per_seed` (summaries per seed, per variant) with its
/// straight speeds `straight[seed][variant]` against it.
pub fn anchor_stage(
    cfg: &RunConfig,
    seeds: usize,
    per_seed: &[Vec<RunSummary>],
    straight: &[Vec<f64>],
    reference_speed: f64,
) -> anyhow::Result<AnchorOutcome> {
    let sweep = sweep(cfg, seeds, &PurePursuit::limits())?;
    let front = front(&sweep);
    let variants = per_seed.first().map_or(0, Vec::len);
    let comparisons = (0..variants)
        .map(|v| {
            let runs: Vec<&RunSummary> = per_seed.iter().filter_map(|row| row.get(v)).collect();
            let n = runs.len().max(1) as f64;
            let time_s = runs.iter().map(|r| r.time_s).sum::<f64>() / n;
            let lateral_rms_m = runs.iter().map(|r| r.lateral_rms_m).sum::<f64>() / n;
            let speeds: Vec<f64> = straight
                .iter()
                .filter_map(|row| row.get(v).copied())
                .collect();
            let best = best_within(&sweep, time_s).cloned();
            FairComparison {
                variant: runs.first().map_or_else(String::new, |r| r.variant.clone()),
                completed: runs.iter().filter(|r| r.completed).count(),
                laps: runs.len(),
                time_s,
                lateral_rms_m,
                straight_speed: speeds.iter().sum::<f64>() / speeds.len().max(1) as f64,
                ratio: best
                    .as_ref()
                    .map_or(f64::NAN, |b| lateral_rms_m / b.lateral_rms_m),
                best_pure_pursuit: best,
            }
        })
        .collect();
    Ok(AnchorOutcome {
        sweep,
        front,
        comparisons,
        reference_speed,
    })
}

/// The report's section on the anchors; every verdict follows from
/// `outcome`'s numbers.
pub fn anchor_section(outcome: &AnchorOutcome) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "Pure pursuit (constant speed command, ramped down to stop at the end; the SMPC's command \
         limits and per-sample command steps) swept over {} lookaheads × {} speed commands on the \
         same course, plant and seeds. Its front of lateral RMS against lap time (settings that \
         completed every lap and that no other setting beats in both):\n",
        crate::running::pure_pursuit::LOOKAHEADS.len(),
        crate::running::pure_pursuit::SPEEDS.len()
    );
    s.push_str("| lookahead (m) | speed command (m/s) | lap time (s) | lateral RMS (m) | lateral max (m) | straight speed (m/s) |\n|---|---|---|---|---|---|\n");
    for f in &outcome.front {
        let _ = writeln!(
            s,
            "| {} | {} | {:.1} | {:.4} | {:.4} | {:.3} |",
            f.setting.lookahead,
            f.setting.speed,
            f.time_s,
            f.lateral_rms_m,
            f.lateral_max_m,
            f.straight_speed
        );
    }
    let _ = writeln!(
        s,
        "\nEach SMPC variant against the most accurate pure pursuit that laps at least as fast \
         (means over the seeds; straight speed against the reference {} m/s):\n",
        outcome.reference_speed
    );
    s.push_str("| variant | laps done | lap time (s) | lateral RMS (m) | straight speed (m/s) | best pure pursuit as fast | its RMS (m) | ratio |\n|---|---|---|---|---|---|---|---|\n");
    for c in &outcome.comparisons {
        let (pp, pp_rms) = c.best_pure_pursuit.as_ref().map_or_else(
            || ("none this fast".to_owned(), "–".to_owned()),
            |b| {
                (
                    format!(
                        "L {} m, {} m/s ({:.1} s)",
                        b.setting.lookahead, b.setting.speed, b.time_s
                    ),
                    format!("{:.4}", b.lateral_rms_m),
                )
            },
        );
        let _ = writeln!(
            s,
            "| {} | {}/{} | {:.1} | {:.4} | {:.3} | {pp} | {pp_rms} | {:.2} |",
            c.variant, c.completed, c.laps, c.time_s, c.lateral_rms_m, c.straight_speed, c.ratio
        );
    }
    if let Some(bd) = outcome.comparisons.iter().find(|c| c.variant == "BLR-DNN") {
        let all_done = bd.completed == bd.laps;
        // No pure pursuit lapping as fast: faster than all of them.
        let ratio_met = all_done && (bd.ratio <= TARGET_RATIO || bd.best_pure_pursuit.is_none());
        let speed_err = (bd.straight_speed - outcome.reference_speed) / outcome.reference_speed;
        let speed_met = all_done && speed_err.abs() <= STRAIGHT_SPEED_TOLERANCE;
        let _ = writeln!(
            s,
            "\nTargets: BLR-DNN's lateral RMS at most {TARGET_RATIO}× the best pure pursuit as fast — \
             **{}** ({}); mean speed on the straights within {:.0} % of the reference — **{}** \
             ({:+.1} %).",
            if ratio_met { "met" } else { "not met" },
            match (all_done, bd.best_pure_pursuit.is_some()) {
                (false, _) => format!("BLR-DNN completed {} of {} laps", bd.completed, bd.laps),
                (true, true) => format!("{:.2}×", bd.ratio),
                (true, false) => "faster than every pure pursuit that completed its laps".to_owned(),
            },
            100.0 * STRAIGHT_SPEED_TOLERANCE,
            if speed_met { "met" } else { "not met" },
            100.0 * speed_err
        );
    }
    s
}
