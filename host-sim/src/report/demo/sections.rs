//! The report's sections on the paper's variants against their anchors:
//! pure pursuit, fair in time, and whether the online adaptation helps or
//! hurts. Every verdict follows from the numbers of the stages.

use std::fmt::Write as _;

use crate::experiments::demo::adaptation::{
    mean, AdaptationCheck, Expectation, NO_WORSE_TOLERANCE, SEED_SHARE,
};
use crate::experiments::demo::anchors::{AnchorOutcome, STRAIGHT_SPEED_TOLERANCE, TARGET_RATIO};
use crate::experiments::demo::terrain_anchors::TerrainAnchor;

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
    s.push_str(&terrain_anchor_lines(&outcome.terrains));
    s
}

/// BLR-DNN against pure pursuit on each terrain, with its verdicts.
fn terrain_anchor_lines(terrains: &[TerrainAnchor]) -> String {
    let mut s = String::new();
    if terrains.is_empty() {
        return s;
    }
    s.push_str(
        "\nOn each of the plant's terrains, BLR-DNN against the most accurate pure pursuit that \
         laps at least as fast (the same sweep, course and seeds on that terrain; means over the \
         seeds):\n\n\
         | terrain | BLR-DNN laps done | lap time (s) | lateral RMS (m) | best pure pursuit as fast | its RMS (m) | ratio | target | verdict |\n\
         |---|---|---|---|---|---|---|---|---|\n",
    );
    for t in terrains {
        let (pp, pp_rms) = t.best_pure_pursuit.as_ref().map_or_else(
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
            "| {}{} | {}/{} | {:.1} | {:.4} | {pp} | {pp_rms} | {:.2} | ≤ {:.1}× | **{}** |",
            t.terrain,
            if t.low_friction {
                " (low friction)"
            } else {
                ""
            },
            t.completed,
            t.laps,
            t.time_s,
            t.lateral_rms_m,
            t.ratio,
            t.target_ratio,
            if t.met { "met" } else { "not met" }
        );
    }
    s
}

/// The report's section on the checks; every verdict follows from the
/// checks' numbers.
pub fn adaptation_section(checks: &[AdaptationCheck]) -> String {
    let mut s = String::from(
        "DNN (learned pair, frozen online model) against BLR-DNN (the same pair, adapting), \
         means over the plant seeds, and the seeds on which BLR-DNN meets the target in both figures:\n\n\
         | scenario | DNN lateral RMS (m) | BLR-DNN lateral RMS (m) | DNN cum. cost | BLR-DNN cum. cost | ratios RMS / cost | seeds meeting it (RMS and cost) | laps done DNN / BLR-DNN | target | verdict |\n\
         |---|---|---|---|---|---|---|---|---|---|\n",
    );
    for c in checks {
        let [rms, cost] = c.ratios();
        let _ = writeln!(
            s,
            "| {} | {:.4} | {:.4} | {:.1} | {:.1} | {rms:.2} / {cost:.2} | {}/{} seeds | {}/{} / {}/{} | {} | **{}** |",
            c.scenario,
            mean(&c.dnn, |r| r.lateral_rms_m),
            mean(&c.blr_dnn, |r| r.lateral_rms_m),
            mean(&c.dnn, |r| r.cumulative_cost),
            mean(&c.blr_dnn, |r| r.cumulative_cost),
            c.seeds_meeting(),
            c.dnn.len(),
            c.dnn.iter().filter(|r| r.completed).count(),
            c.dnn.len(),
            c.blr_dnn.iter().filter(|r| r.completed).count(),
            c.blr_dnn.len(),
            match c.expectation {
                Expectation::NoWorse => format!(
                    "no worse (≤ {:.0} % above) in the means and on {:.0} % of the seeds",
                    100.0 * NO_WORSE_TOLERANCE,
                    100.0 * SEED_SHARE
                ),
                Expectation::Better => format!(
                    "better in both on {:.0} % of the seeds",
                    100.0 * SEED_SHARE
                ),
            },
            if c.met() { "met" } else { "not met" }
        );
    }
    s
}
