//! The demo's three-terrain stage, beyond the paper's two: one course that
//! crosses sand (the training terrain), pavement (the test terrain) and
//! snow, driven by
//!
//! * **BLR-DNN** — the pair learned on sand, adapting;
//! * **MM** — the paper's selection between the identity pair and the sand
//!   pair;
//! * **MM-T** — selection among the identity pair and one pair learned on
//!   each terrain, each with its online model fitted to its own terrain's
//!   data;
//! * **MM-T (paper handover)** — MM-T with the paper's switching, which
//!   assumes zero acceleration and jerk at a switch
//!   ([`SwitchHandover::AssumeRest`]), against MM-T's carried motion
//!   ([`SwitchHandover::Carry`]).
//!
//! Every figure of the report's section comes from [`ThreeTerrains`],
//! which `terrains.json` holds.

use std::fmt::Write as _;

use infeat::controller::{CandidateModel, SwitchHandover};
use serde::Serialize;

use crate::learning::model_set::ModelSet;
use crate::report::TerrainMark;
use crate::running::closed_loop::{run_candidates, RunConfig, StepRecord};
use crate::running::metrics::{analyse, RunAnalysis, RunSummary};
use crate::world::dataset::GenerateConfig;
use crate::world::plant::{PlantConfig, TerrainChange};
use crate::world::progress::Progress;

/// How long after a switch its speed dip is looked for, s.
pub const DIP_WINDOW_S: f64 = 3.0;

/// Names of the stage's variants, in the report's order.
pub const VARIANTS: [&str; 4] = ["BLR-DNN", "MM", "MM-T", "MM-T (paper handover)"];

/// A learned pair and its initial online models, for one terrain.
#[derive(Debug, Clone)]
pub struct TerrainPair {
    /// The terrain it was trained on.
    pub terrain: String,
    /// The pair and both pair kinds' online models, fitted to that
    /// terrain's data.
    pub models: ModelSet,
}

/// Trains a pair on the pavement and the snow terrains of `plant` as the
/// demo trains the sand pair (same sample count, epochs and seed; the data
/// from their own seeds), and returns the three pairs, sand first.
pub fn train_terrain_pairs(
    plant: &PlantConfig,
    sand: &ModelSet,
    samples: usize,
    epochs: Option<usize>,
    seed: u64,
) -> anyhow::Result<Vec<TerrainPair>> {
    let mut pairs = vec![TerrainPair {
        terrain: plant.terrains.training.name.clone(),
        models: sand.clone(),
    }];
    for (k, terrain) in [&plant.terrains.test, &plant.terrains.snow]
        .into_iter()
        .enumerate()
    {
        let gen = GenerateConfig::on_plant(plant, samples, seed.wrapping_add(101 * (k as u64 + 1)));
        let log = crate::learning::jobs::generate_with_progress("terrains", terrain, &gen)?
            .with_latency(plant.vehicle.latency_samples)?;
        let trained = crate::learning::jobs::train_with_progress(
            "terrains",
            &log,
            &crate::learning::jobs::train_config(epochs, seed),
        )?;
        pairs.push(TerrainPair {
            terrain: terrain.name.clone(),
            models: ModelSet::new(
                trained,
                &log,
                gen.limits,
                crate::learning::model_set::online_forgetting(),
            )?,
        });
    }
    Ok(pairs)
}

/// The stage's course: the test course driven twice (165 m, at most twice
/// `base`'s steps), starting on sand, onto pavement at 40 m and onto snow
/// at 120 m — both in the middle of a straight, so that the robot is at
/// speed when the ground changes.
pub fn three_terrain_run(base: &RunConfig, plant: &PlantConfig) -> RunConfig {
    let lap = crate::world::course::test_course();
    let mut course = lap.clone();
    course.extend(lap.iter().skip(1).copied());
    RunConfig {
        terrain: plant.terrains.training.clone(),
        terrain_changes: vec![
            TerrainChange {
                at_m: 40.0,
                terrain: plant.terrains.test.clone(),
            },
            TerrainChange {
                at_m: 120.0,
                terrain: plant.terrains.snow.clone(),
            },
        ],
        course,
        // Two laps.
        max_steps: 2 * base.max_steps,
        ..base.clone()
    }
}

/// One switch of the active model.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SwitchEvent {
    /// When, s.
    pub t: f64,
    /// Distance driven, m.
    pub at_m: f64,
    /// The candidate switched from.
    pub from: String,
    /// The candidate switched to.
    pub to: String,
    /// The true speed at the switch, m/s.
    pub speed: f64,
    /// Its speed dip ([`speed_dip`]), m/s.
    pub dip: f64,
}

/// When the robot crossed one terrain change, and MM-T's answer to it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ChangeResponse {
    /// The terrain entered.
    pub terrain: String,
    /// Where, m.
    pub at_m: f64,
    /// When the robot got there, s.
    pub t: f64,
    /// The first switch after it (before the next change), if any.
    pub first_switch: Option<SwitchEvent>,
    /// Seconds from the change to the first switch onto the pair trained
    /// on the terrain entered, if one came before the next change (0 when
    /// that pair was already active).
    pub delay_to_own_pair_s: Option<f64>,
    /// The candidate active when the robot crossed the change.
    pub active_at_change: String,
}

/// One seed's runs of the stage.
#[derive(Debug, Clone, Serialize)]
pub struct SeedRuns {
    /// The plant seed.
    pub seed: u64,
    /// One summary per entry of [`VARIANTS`].
    pub summaries: Vec<RunSummary>,
    /// MM-T's switches.
    pub switches: Vec<SwitchEvent>,
    /// MM-T (paper handover)'s switches.
    pub paper_switches: Vec<SwitchEvent>,
    /// BLR-DNN's [`speed_dip`] where MM-T switched ([`dips_at`]).
    pub blr_dnn_dips: Vec<f64>,
    /// BLR-DNN's [`speed_dip`] where MM-T (paper handover) switched.
    pub blr_dnn_dips_paper: Vec<f64>,
    /// MM-T's response to each terrain change.
    pub changes: Vec<ChangeResponse>,
    /// MM-T's largest candidate posterior, averaged over its steps (a
    /// selector that cannot tell its candidates apart stays near
    /// `1 / candidates`).
    pub mean_top_posterior: f64,
}

/// The whole stage.
#[derive(Debug, Clone, Serialize)]
pub struct ThreeTerrains {
    /// MM-T's candidates, in index order.
    pub candidates: Vec<String>,
    /// Per seed.
    pub seeds: Vec<SeedRuns>,
}

/// The first seed's MM-T run, for the plot.
#[derive(Debug, Clone)]
pub struct PlottedRun {
    /// Every step.
    pub records: Vec<StepRecord>,
    /// Its analysis.
    pub analysis: RunAnalysis,
}

/// How far the true speed falls further below the speed reference within
/// [`DIP_WINDOW_S`] after step `k` than it was at `k`, m/s (0 if it does
/// not): a switch's dip, with what the course itself asks for (bends, the
/// stop at the finish) taken out.
pub fn speed_dip(records: &[StepRecord], analysis: &RunAnalysis, k: usize) -> f64 {
    let deficit = |j: usize| match (records.get(j), analysis.samples.get(j)) {
        (Some(r), Some(m)) => m.speed_ref - r.state.twist.v,
        _ => f64::NAN,
    };
    let Some(t0) = records.get(k).map(|r| r.t) else {
        return f64::NAN;
    };
    let at = deficit(k);
    (k..records.len().min(analysis.samples.len()))
        .take_while(|&j| records[j].t <= t0 + DIP_WINDOW_S)
        .map(deficit)
        .fold(at, f64::max)
        - at
}

/// The switches in `records`, with their speed dips.
pub fn switches(
    records: &[StepRecord],
    analysis: &RunAnalysis,
    names: &[String],
) -> Vec<SwitchEvent> {
    let name = |j: usize| names.get(j).cloned().unwrap_or_else(|| format!("#{j}"));
    records
        .iter()
        .enumerate()
        .filter_map(|(k, r)| {
            let sw = r.report.switched?;
            Some(SwitchEvent {
                t: r.t,
                at_m: r.travelled,
                from: name(sw.from),
                to: name(sw.to),
                speed: r.state.twist.v,
                dip: speed_dip(records, analysis, k),
            })
        })
        .collect()
}

/// [`speed_dip`] of a run without switches at the places (distance
/// driven) where another run switched: what the course alone does there.
pub fn dips_at(records: &[StepRecord], analysis: &RunAnalysis, places: &[SwitchEvent]) -> Vec<f64> {
    places
        .iter()
        .filter_map(|e| records.iter().position(|r| r.travelled >= e.at_m))
        .map(|k| speed_dip(records, analysis, k))
        .collect()
}

/// The first step at or past `at_m` metres driven.
fn crossing(records: &[StepRecord], at_m: f64) -> Option<&StepRecord> {
    records.iter().find(|r| r.travelled >= at_m)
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

/// MM-T's response to each of `cfg`'s terrain changes.
pub fn change_responses(
    records: &[StepRecord],
    cfg: &RunConfig,
    switches: &[SwitchEvent],
    names: &[String],
) -> Vec<ChangeResponse> {
    let crossing = |at_m: f64| crossing(records, at_m);
    let crossed = |at_m: f64| crossing(at_m).map(|r| r.t);
    cfg.terrain_changes
        .iter()
        .enumerate()
        .filter_map(|(k, change)| {
            let at = crossing(change.at_m)?;
            let t = at.t;
            let active = names.get(at.report.active).cloned().unwrap_or_default();
            let until = cfg
                .terrain_changes
                .get(k + 1)
                .and_then(|next| crossed(next.at_m))
                .unwrap_or(f64::INFINITY);
            let within = || switches.iter().filter(|s| s.t >= t && s.t < until);
            Some(ChangeResponse {
                terrain: change.terrain.name.clone(),
                at_m: change.at_m,
                t,
                first_switch: within().next().cloned(),
                // Already on the terrain's pair when the ground changed: no wait.
                delay_to_own_pair_s: if active == change.terrain.name {
                    Some(0.0)
                } else {
                    within()
                        .find(|s| s.to == change.terrain.name)
                        .map(|s| s.t - t)
                },
                active_at_change: active,
            })
        })
        .collect()
}

/// Runs the stage over `seeds` plant seeds from `base.seed`.
pub fn run_stage(
    pairs: &[TerrainPair],
    base: &RunConfig,
    plant: &PlantConfig,
    seeds: usize,
) -> anyhow::Result<(ThreeTerrains, PlottedRun)> {
    let sand = pairs
        .first()
        .ok_or_else(|| anyhow::anyhow!("the sand pair is missing"))?;
    let limits = sand.models.command_limits::<f64>()?;
    let cfg = three_terrain_run(base, plant);
    let scoring = cfg.scoring();
    let mut names = vec!["BLR".to_owned()];
    names.extend(pairs.iter().map(|p| p.terrain.clone()));
    let terrain_candidates = || {
        let mut c = vec![sand.models.identity_candidate()];
        c.extend(pairs.iter().map(|p| p.models.learned_candidate(true)));
        c
    };
    let progress = Progress::new(
        "demo: three terrains",
        (VARIANTS.len() * seeds.max(1)) as u64,
    );
    let mut out = Vec::new();
    let mut plotted = None;
    for i in 0..seeds.max(1) as u64 {
        let cfg = RunConfig {
            seed: cfg.seed.wrapping_add(i),
            ..cfg.clone()
        };
        let paper = RunConfig {
            switch_handover: SwitchHandover::AssumeRest,
            ..cfg.clone()
        };
        let runs: [(Vec<CandidateModel<f64>>, &RunConfig); 4] = [
            (vec![sand.models.learned_candidate(true)], &cfg),
            (
                vec![
                    sand.models.identity_candidate(),
                    sand.models.learned_candidate(true),
                ],
                &cfg,
            ),
            (terrain_candidates(), &cfg),
            (terrain_candidates(), &paper),
        ];
        let mut summaries = Vec::new();
        let mut logs = Vec::new();
        for ((cands, run_cfg), variant) in runs.into_iter().zip(VARIANTS) {
            let records = run_candidates(cands, limits, run_cfg)?;
            let analysis = analyse(variant, &records, &run_cfg.course, &scoring)?;
            let s = analysis.summary.clone();
            progress.inc(|| {
                format!(
                    "{variant} (plant seed {}): lateral RMS {:.3} m, cumulative cost {:.1}, {:.1} s",
                    run_cfg.seed, s.lateral_rms_m, s.cumulative_cost, s.time_s
                )
            });
            summaries.push(s);
            logs.push((records, analysis));
        }
        let [(blr_dnn, blr_dnn_analysis), _, (mm_t, mm_t_analysis), (paper, paper_analysis)]: [_;
            4] = logs
            .try_into()
            .map_err(|_| anyhow::anyhow!("four runs expected"))?;
        let switches_t = switches(&mm_t, &mm_t_analysis, &names);
        let paper_switches = switches(&paper, &paper_analysis, &names);
        out.push(SeedRuns {
            seed: cfg.seed,
            summaries,
            changes: change_responses(&mm_t, &cfg, &switches_t, &names),
            blr_dnn_dips: dips_at(&blr_dnn, &blr_dnn_analysis, &switches_t),
            blr_dnn_dips_paper: dips_at(&blr_dnn, &blr_dnn_analysis, &paper_switches),
            mean_top_posterior: mean(
                mm_t.iter()
                    .map(|r| r.posterior.iter().copied().fold(0.0, f64::max)),
            ),
            switches: switches_t,
            paper_switches,
        });
        if plotted.is_none() {
            plotted = Some(PlottedRun {
                records: mm_t,
                analysis: mm_t_analysis,
            });
        }
    }
    let plotted = plotted.ok_or_else(|| anyhow::anyhow!("no run"))?;
    Ok((
        ThreeTerrains {
            candidates: names,
            seeds: out,
        },
        plotted,
    ))
}

/// The mean of `xs`; NaN when there are none, so that a missing figure
/// shows as missing rather than as 0.
pub(crate) fn mean(xs: impl IntoIterator<Item = f64>) -> f64 {
    let (sum, n) = xs
        .into_iter()
        .fold((0.0, 0usize), |(s, n), x| (s + x, n + 1));
    if n == 0 {
        f64::NAN
    } else {
        sum / n as f64
    }
}

impl ThreeTerrains {
    /// Variant `v`'s runs, one per seed.
    pub fn runs_of(&self, v: usize) -> Vec<&RunSummary> {
        self.seeds
            .iter()
            .filter_map(|s| s.summaries.get(v))
            .collect()
    }

    /// Mean of `f` over variant `v`'s runs.
    pub fn mean_of(&self, v: usize, f: fn(&RunSummary) -> f64) -> f64 {
        mean(self.runs_of(v).into_iter().map(f))
    }

    /// Mean and largest speed dip, and their count: over every switch of
    /// MM-T ([`Dips::Carried`]), of MM-T with the paper's handover
    /// ([`Dips::Paper`]), or of BLR-DNN where MM-T switched
    /// ([`Dips::NoSwitch`], [`Dips::NoSwitchPaper`]). Both figures are
    /// NaN when nothing was measured.
    pub fn dips(&self, which: Dips) -> (f64, f64, usize) {
        let all: Vec<f64> = self
            .seeds
            .iter()
            .flat_map(|s| match which {
                Dips::Carried => s.switches.iter().map(|e| e.dip).collect::<Vec<_>>(),
                Dips::Paper => s.paper_switches.iter().map(|e| e.dip).collect(),
                Dips::NoSwitch => s.blr_dnn_dips.clone(),
                Dips::NoSwitchPaper => s.blr_dnn_dips_paper.clone(),
            })
            .collect();
        (
            mean(all.iter().copied()),
            all.iter().copied().reduce(f64::max).unwrap_or(f64::NAN),
            all.len(),
        )
    }
}

/// Whose speed dips [`ThreeTerrains::dips`] sums up.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Dips {
    /// MM-T's, at its switches.
    Carried,
    /// MM-T (paper handover)'s, at its switches.
    Paper,
    /// BLR-DNN's, where MM-T switched.
    NoSwitch,
    /// BLR-DNN's, where MM-T (paper handover) switched.
    NoSwitchPaper,
}

/// The report's section; every sentence follows from `stage`'s numbers.
pub fn section(stage: &ThreeTerrains, cfg: &RunConfig) -> String {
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
