//! The report's sections beyond the paper: three terrains along one
//! course and a course that saturates the commands, with the switches
//! plot and the stages' JSON files. Every sentence follows from the
//! stages' numbers.

use std::fmt::Write as _;

use crate::experiments::demo::saturation::{SaturationRun, SaturationStage};
use crate::experiments::demo::terrains::{
    crossing, mean, Dips, SeedRuns, TerrainStage, ThreeTerrains, DIP_WINDOW_S, VARIANTS,
};
use crate::report::{switches_svg, PlotRun, TerrainMark};
use crate::running::closed_loop::{RunConfig, StepRecord};

/// What the stages beyond the paper add to the demo's outputs.
#[derive(Debug, Clone)]
pub struct Beyond {
    /// Report sections: title and body.
    pub sections: Vec<(String, String)>,
    /// SVG files: name, contents, what they show.
    pub svgs: Vec<(&'static str, String, &'static str)>,
    /// JSON files: name and contents.
    pub json: Vec<(&'static str, serde_json::Value)>,
    /// What each JSON file holds.
    pub json_notes: Vec<(String, String)>,
}

/// The sections, the switches plot and the JSON files of the three-terrain
/// stage `terrains` and the saturation stage `saturation`.
pub fn beyond(terrains: &TerrainStage, saturation: &SaturationStage) -> anyhow::Result<Beyond> {
    let TerrainStage {
        three,
        plotted,
        cfg: three_cfg,
    } = terrains;
    let names: Vec<&str> = three.candidates.iter().map(String::as_str).collect();
    let plot = PlotRun {
        variant: "MM-T",
        records: &plotted.records,
        analysis: &plotted.analysis,
        candidates: &names,
    };
    let threshold = infeat::node::preset::selection::<f64, 4>().threshold;
    Ok(Beyond {
        sections: vec![
            (
                "Beyond the paper: three terrains along one course".to_owned(),
                terrains_section(three, three_cfg),
            ),
            (
                "Beyond the paper: a course that saturates the commands".to_owned(),
                saturation_section(&saturation.runs, &saturation.cfg),
            ),
        ],
        svgs: vec![(
            "switches.svg",
            switches_svg(&plot, &terrain_marks(&plotted.records, three_cfg), threshold),
            "MM-T's posterior and active model against the terrain changes (first seed)",
        )],
        json: vec![
            ("terrains.json", serde_json::to_value(three)?),
            ("saturation.json", serde_json::to_value(&saturation.runs)?),
        ],
        json_notes: vec![
            (
                "terrains.json".into(),
                "the three-terrain stage per seed: summaries, switches with their speed dips, the response to each terrain change".into(),
            ),
            (
                "saturation.json".into(),
                "the saturation course per variant, feature bounds and seed: summaries and the shares of commands at a limit".into(),
            ),
        ],
    })
}

/// `cfg`'s terrain changes the run in `records` reached, as marks for a
/// chart: the time the robot crossed each.
pub fn terrain_marks(records: &[StepRecord], cfg: &RunConfig) -> Vec<TerrainMark> {
    cfg.terrain_changes
        .iter()
        .filter_map(|c| {
            let r = crossing(records, c.at_m)?;
            Some(TerrainMark {
                t: r.t,
                terrain: c.terrain.name.clone(),
            })
        })
        .collect()
}

/// The section on the three-terrain stage; every sentence follows from
/// `stage`'s numbers.
pub fn terrains_section(stage: &ThreeTerrains, cfg: &RunConfig) -> String {
    let mut s = String::new();
    let n = stage.seeds.len();
    let changes: Vec<String> = cfg
        .terrain_changes
        .iter()
        .map(|c| format!("{} at {:.0} m", c.terrain.name, c.at_m))
        .collect();
    let _ = writeln!(
        s,
        "The test course driven twice ({:.0} m) from the {} terrain, onto {} (distance driven), over {n} plant seeds. \
         MM-T selects among {} ({} candidates: the identity pair and a pair trained on each terrain, each with its online model fitted to its own terrain's data), \
         with the demo's selection settings. MM-T carries the plan's accelerations across a switch; MM-T (paper handover) assumes zero acceleration and jerk at a switch, as the paper's implementation did (Sec. V-A).\n",
        crate::world::course::course_length(&cfg.course),
        cfg.terrain.name,
        changes.join(", then "),
        stage.candidates.join(", "),
        stage.candidates.len(),
    );
    s.push_str("| variant | lateral RMS (m) | lateral max (m) | cumulative cost | time (s) | completed |\n|---|---|---|---|---|---|\n");
    for (v, name) in VARIANTS.iter().enumerate() {
        let runs = stage.runs_of(v);
        let _ = writeln!(
            s,
            "| {name} | {:.4} | {:.3} | {:.1} | {:.1} | {}/{} |",
            stage.mean_of(v, |r| r.lateral_rms_m),
            stage.mean_of(v, |r| r.lateral_max_m),
            stage.mean_of(v, |r| r.cumulative_cost),
            stage.mean_of(v, |r| r.time_s),
            runs.iter().filter(|r| r.completed).count(),
            runs.len()
        );
    }
    let cost = |v: usize| stage.mean_of(v, |r| r.cumulative_cost);
    let (blr_dnn, mm_t, paper) = (cost(0), cost(2), cost(3));
    let _ = writeln!(
        s,
        "\nMM-T's mean cumulative cost is {:.1}, {:.2}× BLR-DNN's {:.1} (lower on {} of {n} seeds); the paper's MM (identity and sand pairs) {:.2}×.",
        mm_t,
        mm_t / blr_dnn,
        blr_dnn,
        stage
            .seeds
            .iter()
            .filter(|r| match (r.summaries.get(2), r.summaries.first()) {
                (Some(m), Some(b)) => m.cumulative_cost < b.cumulative_cost,
                _ => false,
            })
            .count(),
        cost(1) / blr_dnn,
    );
    let per_run = |f: fn(&SeedRuns) -> usize| {
        stage.seeds.iter().map(f).sum::<usize>() as f64 / n.max(1) as f64
    };
    let _ = writeln!(
        s,
        "\nMM-T switched {:.1} times per run on average (with the paper's handover {:.1}), for {} terrain changes; its largest posterior averaged {:.2} over the steps, against {:.2} for candidates it could not tell apart at all.",
        per_run(|r| r.switches.len()),
        per_run(|r| r.paper_switches.len()),
        cfg.terrain_changes.len(),
        mean(stage.seeds.iter().map(|r| r.mean_top_posterior)),
        1.0 / stage.candidates.len().max(1) as f64,
    );

    s.push_str("\n**Switches against the terrain changes** (MM-T, every seed):\n\n| seed | change | crossed at (s) | first switch | delay (s) | delay to the terrain's own pair (s) |\n|---|---|---|---|---|---|\n");
    for seed in &stage.seeds {
        for c in &seed.changes {
            let (first, delay) = match &c.first_switch {
                Some(sw) => (
                    format!("{} → {} at {:.1} s", sw.from, sw.to, sw.t),
                    format!("{:.1}", sw.t - c.t),
                ),
                None => ("none before the next change".to_owned(), "—".to_owned()),
            };
            let own = if c.active_at_change == c.terrain {
                "0 (already active)".to_owned()
            } else {
                c.delay_to_own_pair_s
                    .map_or("never".to_owned(), |d| format!("{d:.1}"))
            };
            let _ = writeln!(
                s,
                "| {} | → {} at {:.0} m | {:.1} | {first} | {delay} | {own} |",
                seed.seed, c.terrain, c.at_m, c.t
            );
        }
    }
    for (k, change) in cfg.terrain_changes.iter().enumerate() {
        let delays: Vec<f64> = stage
            .seeds
            .iter()
            .filter_map(|r| r.changes.get(k).and_then(|c| c.delay_to_own_pair_s))
            .collect();
        let _ = writeln!(
            s,
            "\nOnto {}: MM-T reached the {} pair on {} of {n} seeds{}.",
            change.terrain.name,
            change.terrain.name,
            delays.len(),
            if delays.is_empty() {
                String::new()
            } else {
                format!(
                    ", {:.1} s after the change on average ({:.1}–{:.1} s)",
                    mean(delays.iter().copied()),
                    delays.iter().copied().fold(f64::INFINITY, f64::min),
                    delays.iter().copied().fold(0.0, f64::max)
                )
            }
        );
    }

    let switches: usize = stage.seeds.iter().map(|r| r.switches.len()).sum();
    let driven = stage.mean_of(2, |r| r.time_s) * n as f64;
    if switches > 0 {
        let interval = driven / switches as f64;
        let others = stage.candidates.len().saturating_sub(1);
        let _ = writeln!(
            s,
            "\nFor comparison: MM-T switched every {interval:.1} s on average; switching at that rate to one of the other {others} candidates at random would reach a given pair after about {others} × {interval:.1} = {:.0} s on average.",
            others as f64 * interval
        );
    }

    let fig = |x: f64| {
        if x.is_finite() {
            format!("{x:.3}")
        } else {
            "—".to_owned()
        }
    };
    let (dip_carry, max_carry, n_carry) = stage.dips(Dips::Carried);
    let (dip_paper, max_paper, n_paper) = stage.dips(Dips::Paper);
    let (dip_none, max_none, n_none) = stage.dips(Dips::NoSwitch);
    let (dip_none_paper, max_none_paper, n_none_paper) = stage.dips(Dips::NoSwitchPaper);
    let _ = writeln!(
        s,
        "\n**Speed at a switch.** A switch's dip is how much further the true speed falls below the course's speed reference within {DIP_WINDOW_S} s after the switch than it was at the switch, so that bends and the stop at the finish, which the reference asks for, do not count. BLR-DNN, which never switches, is measured at the places (distance driven) where each MM-T run switched.\n\n\
         | run | handover | dips measured | mean dip (m/s) | largest dip (m/s) | cumulative cost | time (s) |\n|---|---|---|---|---|---|---|\n\
         | MM-T | carried | {n_carry} | {} | {} | {mm_t:.1} | {:.1} |\n\
         | BLR-DNN, where MM-T switched | no switch | {n_none} | {} | {} | {blr_dnn:.1} | {:.1} |\n\
         | MM-T (paper handover) | zero acceleration and jerk | {n_paper} | {} | {} | {paper:.1} | {:.1} |\n\
         | BLR-DNN, where MM-T (paper handover) switched | no switch | {n_none_paper} | {} | {} | {blr_dnn:.1} | {:.1} |\n",
        fig(dip_carry),
        fig(max_carry),
        stage.mean_of(2, |r| r.time_s),
        fig(dip_none),
        fig(max_none),
        stage.mean_of(0, |r| r.time_s),
        fig(dip_paper),
        fig(max_paper),
        stage.mean_of(3, |r| r.time_s),
        fig(dip_none_paper),
        fig(max_none_paper),
        stage.mean_of(0, |r| r.time_s),
    );
    // "Clearly more": half as much again, and a centimetre per second.
    let clearly_more = |x: f64, baseline: f64| x > 1.5 * baseline + 0.01;
    let verdict = if n_paper == 0 || n_none_paper == 0 || n_carry == 0 {
        "MM-T or its paper-handover run made no switch (or BLR-DNN never reached its places), so the dips cannot be compared.".to_owned()
    } else {
        let paper_dips = if clearly_more(dip_paper, dip_none_paper) {
            format!("the paper's handover dips clearly more than BLR-DNN does at the same places ({dip_paper:.3} against {dip_none_paper:.3} m/s): the paper's dip reproduces")
        } else if dip_paper > dip_none_paper {
            format!("the paper's handover dips more than BLR-DNN does at the same places, but not clearly (by less than half as much again and 0.01 m/s: {dip_paper:.3} against {dip_none_paper:.3} m/s)")
        } else {
            format!("the paper's handover dips no more than BLR-DNN does at the same places ({dip_paper:.3} against {dip_none_paper:.3} m/s): the paper's dip does not reproduce on this plant and controller")
        };
        let carried = if clearly_more(dip_carry, dip_none) {
            "clearly more than"
        } else if dip_carry > dip_none {
            "more than, but not clearly more than,"
        } else {
            "no more than"
        };
        format!(
            "At its switches, {paper_dips}. Carried, MM-T dips {dip_carry:.3} m/s, {carried} BLR-DNN's {dip_none:.3} m/s at its places. MM-T's cumulative cost is {:.2}× the paper handover's ({} of {n} seeds lower).",
            mm_t / paper,
            stage
                .seeds
                .iter()
                .filter(|r| match (r.summaries.get(2), r.summaries.get(3)) {
                    (Some(c), Some(p)) => c.cumulative_cost < p.cumulative_cost,
                    _ => false,
                })
                .count(),
        )
    };
    let _ = writeln!(s, "{verdict}");
    s
}

/// The section on the saturation stage; every sentence follows from
/// `runs`' numbers.
pub fn saturation_section(runs: &[SaturationRun], cfg: &RunConfig) -> String {
    let mut s = String::new();
    let seeds = runs.first().map_or(0, |first| {
        runs.iter()
            .filter(|r| r.variant == first.variant && r.command_aware)
            .count()
    });
    let profile = cfg.speed_profile.unwrap_or_default();
    let _ = writeln!(
        s,
        "The saturation course ({:.0} m: two 30 m straights joined by hairpins of 2.5 m radius) on the {} terrain, the speed reference raised to {} m/s with {} m/s² in the bends, over {seeds} plant seeds: \
         with the command-aware feature bounds (the features each stage's commands can reach), and without them (the paper's formulation: only the states are bounded, and the inverse clamps what the plan asks for into the limits).\n",
        crate::world::course::course_length(&cfg.course),
        cfg.terrain.name,
        profile.v_max(),
        profile.a_lat_max(),
    );
    s.push_str("| variant | feature bounds | lateral RMS (m) | lateral max (m) | violations | cumulative cost | time (s) | v at limit | ω at limit | ω plan beyond the limits | completed |\n|---|---|---|---|---|---|---|---|---|---|---|\n");
    let mut rows = Vec::new();
    for variant in ["BLR", "BLR-DNN"] {
        for aware in [true, false] {
            let sel = || {
                runs.iter()
                    .filter(move |r| r.variant == variant && r.command_aware == aware)
            };
            let m = |f: fn(&SaturationRun) -> f64| mean(sel().map(f));
            let row = (
                variant,
                aware,
                m(|r| r.summary.lateral_rms_m),
                m(|r| r.summary.cumulative_cost),
            );
            let _ = writeln!(
                s,
                "| {variant} | {} | {:.4} | {:.3} | {:.1} | {:.1} | {:.1} | {:.0} % | {:.0} % | {:.0} % | {}/{} |",
                if aware { "command-aware" } else { "unbounded" },
                row.2,
                m(|r| r.summary.lateral_max_m),
                m(|r| r.summary.constraint_violations as f64),
                row.3,
                m(|r| r.summary.time_s),
                100.0 * m(|r| r.saturation.at_limit[0]),
                100.0 * m(|r| r.saturation.at_limit[1]),
                100.0 * m(|r| r.saturation.unreached[1]),
                sel().filter(|r| r.summary.completed).count(),
                sel().count(),
            );
            rows.push(row);
        }
    }
    s.push('\n');
    for pair in rows.chunks(2) {
        if let [aware, free] = pair {
            let _ = writeln!(
                s,
                "{}: without the command-aware bounds, lateral RMS {:.2}× and cumulative cost {:.2}× those with them.",
                aware.0,
                free.2 / aware.2,
                free.3 / aware.3
            );
        }
    }
    s
}
