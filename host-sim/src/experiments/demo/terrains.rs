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

use infeat::controller::{CandidateModel, SwitchHandover};
use serde::Serialize;

use crate::learning::model_set::ModelSet;
use crate::running::closed_loop::{run_candidates, RunConfig, StepRecord};
use crate::running::metrics::{analyse, RunAnalysis, RunSummary};
use crate::world::dataset::GenerateConfig;
use crate::world::plant::{PlantConfig, TerrainChange};
use crate::world::progress::Progress;

use super::config::DemoConfig;
use super::selection::{self, SelectionFigures};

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
    /// MM-T's selection figures.
    pub selection: SelectionFigures,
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
pub fn crossing(records: &[StepRecord], at_m: f64) -> Option<&StepRecord> {
    records.iter().find(|r| r.travelled >= at_m)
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
    let evidence = crate::running::closed_loop::controller_config::<f64, 4>(limits, &cfg.noise, 0)
        .selection
        .evidence;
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
            selection: selection::figures(&mm_t, &cfg, &names, evidence),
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

/// What the three-terrain stage measured, and on what.
#[derive(Debug, Clone)]
pub struct TerrainStage {
    /// Every seed's runs (`terrains.json`).
    pub three: ThreeTerrains,
    /// The first seed's MM-T run.
    pub plotted: PlottedRun,
    /// The stage's run ([`three_terrain_run`]), first seed.
    pub cfg: RunConfig,
}

/// The demo's three-terrain stage: a pair trained on each of the other
/// two terrains as the demo trained `sand` ([`train_terrain_pairs`]), then
/// the stage's runs over `seeds` plant seeds from `run_cfg.seed`.
pub fn terrains_stage(
    config: &DemoConfig,
    sand: &ModelSet,
    run_cfg: &RunConfig,
    seeds: usize,
) -> anyhow::Result<TerrainStage> {
    eprintln!("demo: training a pair on each of the other two terrains");
    let pairs = train_terrain_pairs(
        &config.plant,
        sand,
        config.samples,
        config.epochs,
        config.seed,
    )?;
    let (three, plotted) = run_stage(&pairs, run_cfg, &config.plant, seeds)?;
    Ok(TerrainStage {
        three,
        plotted,
        cfg: three_terrain_run(run_cfg, &config.plant),
    })
}
