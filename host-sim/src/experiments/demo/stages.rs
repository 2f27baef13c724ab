//! The demo as a sequence of named stages, and the plain results they
//! leave for the report.

use std::time::Instant;

use infeat::blr::Forgetting;
use infeat::smpc::SmpcConfig;

use crate::running::closed_loop::{RunConfig, Variant};
use crate::running::metrics::RunSummary;
use crate::world::course::test_course;
use crate::world::dataset::GenerateConfig;
use crate::world::progress::Progress;

use super::adaptation::{checks_stage, AdaptationCheck};
use super::anchors::{anchor_stage, AnchorOutcome};
use super::config::DemoConfig;
use super::networks::{data_stage, networks_stage, Networks};
use super::saturation::{saturation_stage, SaturationStage};
use super::straights::{speed_note_input, SpeedNoteInput};
use super::terrain_anchors::terrain_anchors_stage;
use super::terrains::{terrains_stage, TerrainStage};
use super::variants::{ablation_runs, batch_posterior, variant_runs, VariantRuns};

/// Wall times of the demo's parts.
#[derive(Debug, Clone, Copy)]
pub struct Timings {
    /// When the demo started (the report's wall time runs from here).
    pub started: Instant,
    /// Training or loading the networks, s.
    pub train_s: f64,
    /// The paper's closed loop: the variants, the ablation and the
    /// adaptation checks, s.
    pub loop_s: f64,
    /// The stages beyond the paper, s.
    pub beyond_s: f64,
    /// The pure-pursuit anchors, s.
    pub anchor_s: f64,
}

/// Everything the demo's stages found, for the report to write.
#[derive(Debug, Clone)]
pub struct DemoResults {
    /// How the training data were generated.
    pub gen: GenerateConfig,
    /// How the held-out data were generated.
    pub held_out_cfg: GenerateConfig,
    /// The four networks and their accuracy.
    pub networks: Networks,
    /// The online models' forgetting.
    pub forgetting: Forgetting<f64>,
    /// The test course's points.
    pub course: Vec<[f64; 2]>,
    /// Its length, m.
    pub course_length: f64,
    /// The headline run's settings (the first plant seed).
    pub run_cfg: RunConfig,
    /// The controller's settings the runs are scored with.
    pub smpc: SmpcConfig<f64>,
    /// The paper's four variants over the seeds.
    pub variants: VariantRuns,
    /// The ablation's runs from the untempered batch posterior (empty
    /// without the ablation).
    pub ablation: Vec<RunSummary>,
    /// The adaptation checks.
    pub checks: Vec<AdaptationCheck>,
    /// Beyond the paper: three terrains along one course.
    pub terrains: TerrainStage,
    /// Beyond the paper: a course that saturates the commands.
    pub saturation: SaturationStage,
    /// Pure pursuit against the variants, fair in time.
    pub anchor: AnchorOutcome,
    /// The numbers of the note on speed.
    pub speed: SpeedNoteInput,
    /// Wall times.
    pub timings: Timings,
}

/// Runs every stage of the demo (see the [module docs](super)); writes
/// nothing but progress to standard error.
pub fn run_stages(config: &DemoConfig) -> anyhow::Result<DemoResults> {
    let started = Instant::now();

    // 1–2. The data on the training terrain; the four networks trained
    // on them, or from a model file.
    let data = data_stage(config)?;
    let networks = networks_stage(config, &data)?;
    let models = &networks.models;

    // 3. The paper's closed loop on the test terrain.
    let forgetting = crate::learning::model_set::online_forgetting();
    let limits = models.command_limits::<f64>()?;
    let course = test_course();
    let course_length =
        infeat::path::Path::<f64, { crate::world::course::COURSE_POINTS }>::new(&course)
            .map_err(|e| anyhow::anyhow!("course: {e}"))?
            .length();
    let run_cfg = RunConfig {
        weights: config.weights,
        ..RunConfig::on(
            &config.plant,
            config.plant.terrains.test.clone(),
            course.clone(),
            config.max_steps,
            config.seed.wrapping_add(7),
        )
    };
    let smpc = SmpcConfig::<f64>::default();
    let t_loop = Instant::now();
    let ablated: &[Variant] = if config.ablation {
        &[Variant::Blr, Variant::BlrDnn, Variant::Mm]
    } else {
        &[]
    };
    let seeds = config.repeats.max(1);
    // Two adaptation scenarios besides the test terrain, DNN and BLR-DNN.
    let run_count = Variant::ALL.len() * seeds + ablated.len() + 2 * 2 * seeds;
    let progress = Progress::new("demo: closed-loop runs", run_count as u64);
    let cap = smpc.speed_profile.v_max();
    let variants = variant_runs(models, limits, &run_cfg, &smpc, seeds, &progress)?;
    let batch = batch_posterior(&networks.file, &data.log, forgetting)?;
    let ablation = ablation_runs(&batch, ablated, limits, &run_cfg, &smpc, &progress)?;
    let checks = checks_stage(
        models,
        &run_cfg,
        &config.plant,
        course_length,
        &variants.per_seed,
        seeds,
        &progress,
    )?;
    let loop_s = t_loop.elapsed().as_secs_f64();

    // Beyond the paper: three terrains along one course, and a course
    // that saturates the commands.
    let t_beyond = Instant::now();
    let terrains = terrains_stage(config, models, &run_cfg, seeds)?;
    let saturation = saturation_stage(models, &run_cfg, &config.plant, seeds)?;
    let beyond_s = t_beyond.elapsed().as_secs_f64();

    // Anchors: pure pursuit on the same course, plant and seeds.
    let t_anchor = Instant::now();
    eprintln!(
        "demo: sweeping pure pursuit ({} settings × {seeds} seeds)",
        crate::running::pure_pursuit::LOOKAHEADS.len() * crate::running::pure_pursuit::SPEEDS.len()
    );
    let mut anchor = anchor_stage(&run_cfg, seeds, &variants.per_seed, &variants.straight, cap)?;
    let test_runs: Vec<RunSummary> = variants
        .per_seed
        .iter()
        .filter_map(|row| {
            row.iter()
                .find(|r| r.variant == Variant::BlrDnn.name())
                .cloned()
        })
        .collect();
    let training_runs = checks.first().map_or_else(Vec::new, |c| c.blr_dnn.clone());
    let terrain_progress =
        Progress::new("demo: each terrain against pure pursuit", seeds as u64 + 2);
    anchor.terrains = terrain_anchors_stage(
        models,
        &run_cfg,
        &config.plant,
        seeds,
        &training_runs,
        &test_runs,
        &anchor.sweep,
        &terrain_progress,
    )?;
    let anchor_s = t_anchor.elapsed().as_secs_f64();

    let speed = speed_note_input(&variants.runs, models, &smpc, &config.plant);
    Ok(DemoResults {
        gen: data.gen,
        held_out_cfg: data.held_out_cfg,
        forgetting,
        course,
        course_length,
        run_cfg,
        smpc,
        variants,
        ablation,
        checks,
        terrains,
        saturation,
        anchor,
        speed,
        timings: Timings {
            started,
            train_s: networks.train_s,
            loop_s,
            beyond_s,
            anchor_s,
        },
        networks,
    })
}
