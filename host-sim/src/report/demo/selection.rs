//! The report's section on the selection's targets: the three-terrain
//! run's own-pair share, switch count and best predictor's posterior per
//! seed, and MM against its better candidate on the test course. Every
//! verdict follows from the numbers of
//! [`crate::experiments::demo::selection`].

use std::fmt::Write as _;

use infeat::model_selection::Evidence;
use serde::Serialize;

use crate::experiments::demo::selection::{
    terrain_verdicts, MmAgainstCandidates, TerrainVerdicts, BEST_FOR_S, BEST_POSTERIOR,
    EXTRA_SWITCHES, MM_TOLERANCE, OWN_PAIR_SHARE, SETTLE_S,
};
use crate::experiments::demo::terrains::ThreeTerrains;

/// What `selection.json` holds.
#[derive(Debug, Clone, Serialize)]
pub struct SelectionReport {
    /// The three-terrain run's verdicts over the seeds (the per-seed
    /// figures are in `terrains.json`).
    pub three_terrains: TerrainVerdicts,
    /// MM against its better candidate on the test course.
    pub mm: Option<MmAgainstCandidates>,
}

/// The verdicts of `three` and `mm`.
pub fn selection_report(three: &ThreeTerrains, mm: Option<MmAgainstCandidates>) -> SelectionReport {
    let per_seed: Vec<_> = three.seeds.iter().map(|s| &s.selection).collect();
    SelectionReport {
        three_terrains: terrain_verdicts(&per_seed),
        mm,
    }
}

fn verdict(met: bool) -> &'static str {
    if met {
        "met"
    } else {
        "not met"
    }
}

fn fig(x: f64, digits: usize) -> String {
    if x.is_finite() {
        format!("{x:.digits$}")
    } else {
        "—".to_owned()
    }
}

/// The section; every verdict follows from `report`'s and `three`'s
/// numbers.
pub fn selection_section(three: &ThreeTerrains, report: &SelectionReport) -> String {
    let mut s = String::new();
    let v = &report.three_terrains;
    let changes = three
        .seeds
        .first()
        .map_or(0, |r| r.selection.own_pair.len());
    let _ = writeln!(
        s,
        "MM-T in the three-terrain run, per seed. *Own pair*: the share of the samples from {SETTLE_S} s after each \
         change to the next (or the finish) on which the pair trained on the terrain entered was active (target ≥ {:.0} % \
         after every change). *Switches*: target at most the {changes} changes + {EXTRA_SWITCHES}. *Predicts best*: the \
         candidate with the lowest mean one-step negative log predictive density over the last 2 s; *settled*: the \
         samples on which one candidate had been best for {BEST_FOR_S} s, and the share of them on which its posterior \
         was at least {BEST_POSTERIOR} (target: all). *Active not best*: the share of the run spent on a candidate that \
         predicted worse than another over the last 2 s. These are judged on the densities the selection weighs ({}); \
         the *adapting* columns judge them on the adapting online models' densities instead (eq. 17's), for comparison.\n",
        100.0 * OWN_PAIR_SHARE,
        three.seeds.first().map_or("–", |r| match r.selection.evidence {
            Evidence::Adapting => "the adapting online models', eq. 17's",
            Evidence::Reference => "each candidate's online models as loaded, its reference",
            Evidence::Both => "the sum of the adapting and the reference models' log densities",
        }),
    );
    let names: Vec<String> = three
        .seeds
        .first()
        .map(|r| {
            r.selection
                .own_pair
                .iter()
                .map(|o| o.terrain.clone())
                .collect()
        })
        .unwrap_or_default();
    let _ = write!(s, "| seed |");
    for n in &names {
        let _ = write!(s, " own pair on {n} |");
    }
    s.push_str(
        " switches | settled samples | posterior ≥ 0.8 on | lowest | active not best | adapting: settled | posterior ≥ 0.8 on | active not best |\n|---|",
    );
    for _ in &names {
        s.push_str("---|");
    }
    s.push_str("---|---|---|---|---|---|---|---|\n");
    for seed in &three.seeds {
        let f = &seed.selection;
        let _ = write!(s, "| {} |", seed.seed);
        for o in &f.own_pair {
            let _ = write!(s, " {} % |", fig(100.0 * o.share, 0));
        }
        let _ = writeln!(
            s,
            " {} of {} | {} | {} % | {} | {} % | {} | {} % | {} % |",
            f.switches,
            f.switches_allowed,
            f.settled.samples,
            fig(100.0 * f.settled.share, 0),
            fig(f.settled.min_posterior, 2),
            fig(100.0 * f.settled.active_not_best_share, 0),
            f.adapting.samples,
            fig(100.0 * f.adapting.share, 0),
            fig(100.0 * f.adapting.active_not_best_share, 0),
        );
    }
    let _ = writeln!(
        s,
        "\n| target | seeds meeting it | needed | verdict |\n|---|---|---|---|\n\
         | own pair active ≥ {:.0} % after every change | {} of {} | {} | **{}** |\n\
         | at most changes + {EXTRA_SWITCHES} switches | {} of {} | every seed | **{}** |\n\
         | the pair best for {BEST_FOR_S} s has posterior ≥ {BEST_POSTERIOR} | {} of {} | every seed | **{}** |",
        100.0 * OWN_PAIR_SHARE,
        v.own_pair_seeds,
        v.seeds,
        v.own_pair_needed,
        verdict(v.own_pair_met),
        v.switches_seeds,
        v.seeds,
        verdict(v.switches_met),
        v.posterior_seeds,
        v.seeds,
        verdict(v.posterior_met),
    );
    match &report.mm {
        Some(mm) => {
            let [rms, cost] = mm.ratios();
            let within = |r: &[f64]| r.iter().filter(|&&x| x <= 1.0 + MM_TOLERANCE).count();
            let _ = writeln!(
                s,
                "\nMM on the single-terrain test course over {} seeds: mean lateral RMS {:.4} m, {rms:.2}× its better \
                 candidate's ({} {:.4} m; within {:.0} % on {} of {} seeds); mean cumulative cost {:.1}, {cost:.2}× its \
                 better candidate's ({} {:.1}; within on {} of {}). Target: both means within {:.0} % — **{}**.",
                mm.seeds,
                mm.mm_lateral_rms_m,
                mm.best_lateral_variant,
                mm.best_lateral_rms_m,
                100.0 * MM_TOLERANCE,
                within(&mm.lateral_ratio_per_seed),
                mm.seeds,
                mm.mm_cumulative_cost,
                mm.best_cost_variant,
                mm.best_cumulative_cost,
                within(&mm.cost_ratio_per_seed),
                mm.seeds,
                100.0 * MM_TOLERANCE,
                verdict(mm.met),
            );
        }
        None => s.push_str("\nMM, BLR or BLR-DNN did not run on the test course: no verdict.\n"),
    }
    s
}
