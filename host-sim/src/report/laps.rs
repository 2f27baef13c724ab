//! How the laps look: `laps.json` (the figures as [`LapsReport`]
//! serialises them) and `laps.md`, a table per variant of seeds × laps
//! with each seed's verdict.

use std::fmt::Write as _;
use std::path::Path;

use anyhow::Context;

use crate::experiments::laps::{LapsReport, VariantLaps};

/// `laps.md`: the setting, then a table per variant: lateral RMS per lap
/// with its ratio to lap 1, and per seed the verdict; then the stops.
pub fn laps_markdown(report: &LapsReport) -> String {
    let mut out = String::from("# Lap after lap\n\n");
    let _ = writeln!(
        out,
        "{} laps of the {:.0} m course on the `{}` terrain with one controller per run (its online models never reset), a controlled stop held {} s with estimates streaming and a start between laps. The course is {}. Models: {}.\n",
        report.laps,
        report.course_length_m,
        report.terrain,
        report.stop_s,
        if report.course_closed {
            "closed: each lap starts where the last one stopped"
        } else {
            "open: the robot is placed at its start before each start"
        },
        report.model_source
    );
    let _ = writeln!(
        out,
        "Verdict per seed: every lap completed, its lateral RMS within {0:.0} % of lap 1's either way; \"no worse\": no lap more than {0:.0} % above lap 1's.\n",
        100.0 * report.tolerance
    );
    out.push_str("| variant | runs on | seeds met | verdict |\n|---|---|---|---|\n");
    for v in &report.variants {
        let _ = writeln!(
            out,
            "| {} | {} | {}/{} | **{}** |",
            v.variant,
            v.runs_on,
            v.seeds_met(),
            v.seeds.len(),
            if v.met { "met" } else { "not met" }
        );
    }
    out.push('\n');
    for v in &report.variants {
        variant_table(&mut out, v);
    }
    let stops: usize = report
        .variants
        .iter()
        .flat_map(|v| &v.seeds)
        .map(|s| s.stops.len())
        .sum();
    let _ = writeln!(
        out,
        "Stops: {stops}; online models and selection after each stop equal to those before it: **{}**.",
        if report.stops_invariant() { "yes" } else { "NO" }
    );
    out
}

fn variant_table(out: &mut String, v: &VariantLaps) {
    let laps = v.seeds.first().map_or(0, |s| s.laps.len());
    let _ = writeln!(
        out,
        "## {} ({}), {}\n\nLateral RMS, m (ratio to lap 1):\n",
        v.variant,
        v.candidates.join(", "),
        v.runs_on
    );
    out.push_str("| plant seed |");
    for l in 1..=laps {
        let _ = write!(out, " lap {l} |");
    }
    out.push_str(" verdict | no worse |\n|---|");
    for _ in 0..laps {
        out.push_str("---|");
    }
    out.push_str("---|---|\n");
    for s in &v.seeds {
        let _ = write!(out, "| {} |", s.plant_seed);
        for l in &s.laps {
            let mark = if l.completed { "" } else { " (not finished)" };
            if l.lap == 1 {
                let _ = write!(out, " {:.4}{mark} |", l.lateral_rms_m);
            } else {
                let _ = write!(out, " {:.4} ({:.2}){mark} |", l.lateral_rms_m, l.rms_ratio);
            }
        }
        let yes_no = |b: bool| if b { "yes" } else { "**no**" };
        let _ = writeln!(
            out,
            " {} | {} |",
            if s.met { "met" } else { "**not met**" },
            yes_no(s.no_worse)
        );
    }
    let _ = writeln!(
        out,
        "\nMet on {} of {} seeds; no worse on {}.\n\nPer lap (every seed): max lateral error, cumulative cost (ratio to lap 1), time, switches, and the active candidate's online feature weights at the lap's end:\n",
        v.seeds_met(),
        v.seeds.len(),
        v.seeds_no_worse()
    );
    out.push_str(
        "| plant seed | lap | max m | cost | time s | switches | w_feature v, ω at the end |\n|---|---|---|---|---|---|---|\n",
    );
    for s in &v.seeds {
        for l in &s.laps {
            let _ = writeln!(
                out,
                "| {} | {} | {:.3} | {:.1} ({:.2}) | {:.1} | {} | {:.3}, {:.3} |",
                s.plant_seed,
                l.lap,
                l.lateral_max_m,
                l.cumulative_cost,
                l.cost_ratio,
                l.time_s,
                l.switches,
                l.online_end[0][0],
                l.online_end[1][0]
            );
        }
    }
    out.push('\n');
}

/// Writes `dir/laps.json` and `dir/laps.md`.
pub fn write_laps(dir: &Path, report: &LapsReport) -> anyhow::Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let json = dir.join("laps.json");
    std::fs::write(&json, serde_json::to_string_pretty(report)?)
        .with_context(|| format!("writing {}", json.display()))?;
    let md = dir.join("laps.md");
    std::fs::write(&md, laps_markdown(report)).with_context(|| format!("writing {}", md.display()))
}
