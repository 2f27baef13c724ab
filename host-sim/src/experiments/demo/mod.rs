//! The simulator's main job and its command-line pipelines.
//!
//! * [`run_demo`] (`infeat-sim demo`): the whole of the paper's Sec. IV–V on
//!   the simulated robot — generate training data on the training terrain,
//!   train the four networks, measure their accuracy on held-out data
//!   (Sec. IV-B), run BLR, DNN, BLR-DNN and MM around the test course on the
//!   test terrain (Sec. V) and write `report.md`, SVG plots, one CSV log per
//!   run and `summary.json` (definitions in [`crate::report`]).
//! * [`train_job`] (`infeat-sim train`): train on a user's log and write the
//!   versioned model file ([`crate::learning::model_file`]).
//! * [`generate_job`] (`infeat-sim generate`): write a generated log, to
//!   show the CSV format ([`crate::world::dataset`]).
//!
//! Stage messages and training progress go to standard error; where the
//! results went, to standard output.

pub mod adaptation;
pub mod anchors;
pub mod saturation;
pub mod terrains;

pub use adaptation::{AdaptationCheck, Expectation};
pub use anchors::{AnchorOutcome, FairComparison};

use std::fmt::Write as _;
use std::path::PathBuf;
use std::time::Instant;

use anyhow::Context;
use infeat::blr::Forgetting;
use infeat::controller::StepMode;
use infeat::model_selection::SelectorConfig;
use infeat::smpc::SmpcConfig;
use infeat::Interval;

use crate::learning::jobs::{
    file_accuracy, generate_with_progress, print_accuracy, train_config, train_with_progress,
};
use crate::learning::model_file::{ModelFile, ScalarKind};
use crate::learning::model_set::{InitialConfidence, ModelSet};
use crate::learning::training::{EpochReport, ModelAccuracy};
use crate::report::{
    lateral_svg, metrics_svg, multi_step_svg, posterior_svg, report_markdown, speed_svg,
    training_svg, trajectories_svg, write_run_csv, PlotRun, ReportInput,
};
use crate::running::closed_loop::run_variant;
use crate::running::closed_loop::{RunConfig, StepRecord, Variant};
use crate::running::metrics::{analyse, RunAnalysis, Summary};
use crate::world::course::test_course;
use crate::world::dataset::{generate, GenerateConfig, Log};
use crate::world::plant::{DriveModel, PlantConfig, Terrain, TerrainChange};
use crate::world::progress::Progress;

/// Settings of [`run_demo`].
#[derive(Debug, Clone, PartialEq)]
pub struct DemoConfig {
    /// Output directory.
    pub out: PathBuf,
    /// Training samples (the paper's 25 042 by default).
    pub samples: usize,
    /// Seed of the data, the training and the closed-loop runs.
    pub seed: u64,
    /// Forward-model epochs (`None`: [`TrainConfig::default`]); the inverse
    /// models get the default's ratio of epochs, 10/3 as many.
    pub epochs: Option<usize>,
    /// Use this model file instead of training.
    pub models: Option<PathBuf>,
    /// Step limit of each closed-loop run (10 Hz).
    pub max_steps: usize,
    /// Plant seeds each variant is run with (at least 1): the first run is
    /// the one logged, plotted and in `summary.json`; `report.md` sums up
    /// all of them.
    pub repeats: usize,
    /// Also run BLR, BLR-DNN and MM from the untempered batch posterior
    /// (see [`crate::learning::model_set::temper`]) and report the difference.
    pub ablation: bool,
    /// The simulated robot ([`PlantConfig::default`]: the realistic one).
    pub plant: PlantConfig,
    /// The SMPC's cost weights (the runs are scored with the default ones
    /// either way).
    pub weights: infeat::smpc::CostWeights<f64>,
}

impl Default for DemoConfig {
    fn default() -> Self {
        Self {
            out: PathBuf::from("out/demo"),
            samples: GenerateConfig::default().samples,
            seed: 1,
            epochs: None,
            models: None,
            max_steps: 3000,
            repeats: 5,
            ablation: true,
            plant: PlantConfig::default(),
            weights: SmpcConfig::<f64>::default().weights,
        }
    }
}

/// What [`run_demo`] produced.
#[derive(Debug, Clone)]
pub struct DemoOutcome {
    /// The contents of `summary.json`.
    pub summary: Summary,
    /// Every file written.
    pub files: Vec<PathBuf>,
    /// Wall time of the whole demo, s.
    pub wall_s: f64,
}

/// One variant's headline run.
#[derive(Debug, Clone)]
struct VariantRun {
    variant: Variant,
    /// Every step, up to the finish (the runner stops there).
    records: Vec<StepRecord>,
    /// Names of its candidate models.
    candidates: Vec<&'static str>,
    analysis: RunAnalysis,
}

/// The four networks and what the report says of them.
struct Networks {
    file: ModelFile,
    models: ModelSet,
    /// Accuracy on the training's validation split (trained here only).
    validation: Option<ModelAccuracy>,
    /// Every epoch of the four networks (trained here only).
    history: Vec<EpochReport>,
    /// Where the networks came from, for the report.
    model_source: String,
    train_s: f64,
    /// Accuracy on the held-out log.
    accuracy: ModelAccuracy,
}

/// The demo's stage 2: trains the four networks on `log` (or loads the
/// model file `config.models`) and scores them on `held_out`.
fn networks_stage(
    config: &DemoConfig,
    log: &Log,
    gen: &GenerateConfig,
    held_out: &Log,
    held_out_cfg: &GenerateConfig,
) -> anyhow::Result<Networks> {
    let t_train = Instant::now();
    let tc = train_config(config.epochs, config.seed);
    let (file, models, validation, history, model_source) = match &config.models {
        Some(path) => {
            eprintln!("demo: loading the networks from {}", path.display());
            let file = ModelFile::load(path)
                .with_context(|| format!("loading the model file {}", path.display()))?;
            let models = ModelSet::from_model_file(&file)?;
            (
                file,
                models,
                None,
                Vec::new(),
                format!("loaded from `{}`", path.display()),
            )
        }
        None => {
            eprintln!(
                "demo: training the four networks ({} forward + {} inverse epochs per channel, batch {}, two threads)",
                tc.epochs, tc.inverse_epochs, tc.batch_size
            );
            let trained = train_with_progress("demo", log, &tc)?;
            // The initial online models are fitted to the training log
            // (Sec. V) and travel in the model file.
            let models = ModelSet::new(
                trained.clone(),
                log,
                gen.limits,
                crate::learning::model_set::online_forgetting(),
            )?;
            let file = ModelFile::from_models(&models, ScalarKind::F64)?;
            let history: Vec<EpochReport> = trained
                .speed
                .history
                .iter()
                .chain(&trained.turn_rate.history)
                .copied()
                .collect();
            let src = format!(
                "trained here: {} forward and {} inverse epochs per channel, batch {}, Adam {} → {}, 20 % validation split, seed {}",
                tc.epochs, tc.inverse_epochs, tc.batch_size, tc.learning_rate, tc.final_learning_rate, tc.seed
            );
            (file, models, Some(trained.accuracy()), history, src)
        }
    };
    let train_s = t_train.elapsed().as_secs_f64();
    let accuracy = file_accuracy(&file, held_out);
    if let Some(v) = &validation {
        print_accuracy("demo: accuracy on the validation split", v);
    }
    print_accuracy(
        &format!(
            "demo: accuracy on {} held-out samples (training terrain, seed {})",
            held_out.len().saturating_sub(1),
            held_out_cfg.seed
        ),
        &accuracy,
    );
    Ok(Networks {
        file,
        models,
        validation,
        history,
        model_source,
        train_s,
        accuracy,
    })
}

/// What [`variant_runs`] drove.
struct VariantRuns {
    /// The first seed's runs, whole (logged and plotted).
    runs: Vec<VariantRun>,
    /// Every seed's summaries, one per variant.
    per_seed: Vec<Vec<crate::running::metrics::RunSummary>>,
    /// Every seed's mean speeds on the straights, one per variant.
    straight: Vec<Vec<f64>>,
}

/// Every variant's runs on `run_cfg`'s course over `seeds` plant seeds from
/// `run_cfg.seed`.
fn variant_runs(
    models: &ModelSet,
    limits: [Interval<f64>; 2],
    run_cfg: &RunConfig,
    smpc: &SmpcConfig<f64>,
    seeds: usize,
    progress: &Progress,
) -> anyhow::Result<VariantRuns> {
    let cap = smpc.speed_profile.v_max();
    let mut runs: Vec<VariantRun> = Vec::new();
    for v in Variant::ALL {
        let t0 = Instant::now();
        let (records, names) = run_variant(models, v, limits, run_cfg)?;
        let analysis = analyse(v.name(), &records, &run_cfg.course, smpc)?;
        let s = &analysis.summary;
        progress.inc(|| {
            format!(
                "{} (plant seed {}) {} in {:.1} s of robot time ({} steps, {:.2} s wall): lateral RMS {:.3} m, mean step cost {:.3}",
                v.name(),
                run_cfg.seed,
                if s.completed { "finished" } else { "did NOT finish" },
                s.time_s,
                analysis.samples.len(),
                t0.elapsed().as_secs_f64(),
                s.lateral_rms_m,
                s.step_cost_mean
            )
        });
        runs.push(VariantRun {
            variant: v,
            records,
            candidates: names,
            analysis,
        });
    }
    let mut per_seed = vec![runs
        .iter()
        .map(|r| r.analysis.summary.clone())
        .collect::<Vec<_>>()];
    let mut straight = vec![runs
        .iter()
        .map(|r| straight_speed(&r.records, &r.analysis, cap))
        .collect::<Vec<_>>()];
    for r in 1..seeds {
        let cfg = RunConfig {
            seed: run_cfg.seed.wrapping_add(r as u64),
            ..run_cfg.clone()
        };
        let mut row = Vec::new();
        let mut speeds = Vec::new();
        for v in Variant::ALL {
            let (records, _) = run_variant(models, v, limits, &cfg)?;
            let analysis = analyse(v.name(), &records, &run_cfg.course, smpc)?;
            speeds.push(straight_speed(&records, &analysis, cap));
            let s = analysis.summary;
            progress.inc(|| {
                format!(
                    "{} (plant seed {}): cumulative cost {:.1}",
                    s.variant, cfg.seed, s.cumulative_cost
                )
            });
            row.push(s);
        }
        per_seed.push(row);
        straight.push(speeds);
    }
    Ok(VariantRuns {
        runs,
        per_seed,
        straight,
    })
}

/// Runs the whole demo (see the [module docs](self)) and writes its files
/// into `config.out`.
pub fn run_demo(config: &DemoConfig) -> anyhow::Result<DemoOutcome> {
    let started = Instant::now();
    let out = &config.out;
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let mut files = Vec::new();

    // 1. Data on the training terrain, and a held-out log from another seed.
    let gen = GenerateConfig::on_plant(&config.plant, config.samples, config.seed);
    eprintln!(
        "demo: generating {} training samples on the training terrain (seed {})",
        gen.samples, gen.seed
    );
    let training_terrain = &config.plant.terrains.training;
    // The networks and the initial online models learn each transition
    // from the command that acted over it (the drive's latency back).
    let latency = config.plant.vehicle.latency_samples;
    let log = generate_with_progress("demo", training_terrain, &gen)?.with_latency(latency)?;
    let held_out_cfg = GenerateConfig {
        samples: (config.samples / 5).max(200),
        seed: config.seed.wrapping_add(1_000_003),
        ..gen.clone()
    };
    let held_out = generate(training_terrain, &held_out_cfg)?.with_latency(latency)?;

    // 2. The four networks: trained here, or from a model file.
    let Networks {
        file,
        models,
        validation,
        history,
        model_source,
        train_s,
        accuracy,
    } = networks_stage(config, &log, &gen, &held_out, &held_out_cfg)?;
    let models_path = out.join("models.ifm");
    file.save(&models_path)
        .with_context(|| format!("writing {}", models_path.display()))?;
    files.push(models_path);

    // 3. Closed loop on the test terrain.
    let (pairs, file_limits) = ModelSet::pairs_of(&file)?;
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
    let VariantRuns {
        runs,
        per_seed,
        straight,
    } = variant_runs(&models, limits, &run_cfg, &smpc, seeds, &progress)?;
    // Ablation: the untempered batch posterior as the initial online models.
    let batch_models = ModelSet::with_confidence(
        pairs,
        &log,
        file_limits,
        forgetting,
        InitialConfidence::Batch,
    )?;
    let mut ablation = Vec::new();
    for &v in ablated {
        let (records, _) = run_variant(&batch_models, v, limits, &run_cfg)?;
        let s = analyse(v.name(), &records, &course, &smpc)?.summary;
        progress.inc(|| {
            format!(
                "{} from the untempered batch posterior: cumulative cost {:.1}",
                s.variant, s.cumulative_cost
            )
        });
        ablation.push(s);
    }
    // Adaptation checks: where the learned model is right, and across a
    // change of terrain halfway round.
    let on_training = RunConfig {
        terrain: training_terrain.clone(),
        ..run_cfg.clone()
    };
    let changing = RunConfig {
        terrain: training_terrain.clone(),
        terrain_changes: vec![TerrainChange {
            at_m: 0.5 * course_length,
            terrain: config.plant.terrains.snow.clone(),
        }],
        ..run_cfg.clone()
    };
    let pick = |v: Variant| -> Vec<crate::running::metrics::RunSummary> {
        per_seed
            .iter()
            .filter_map(|row| row.iter().find(|r| r.variant == v.name()).cloned())
            .collect()
    };
    let checks = vec![
        adaptation::check(
            "training terrain (the learned model is right)",
            Expectation::NoWorse,
            &models,
            &on_training,
            seeds,
            &progress,
        )?,
        AdaptationCheck {
            scenario: "test terrain".into(),
            expectation: Expectation::Better,
            dnn: pick(Variant::Dnn),
            blr_dnn: pick(Variant::BlrDnn),
        },
        adaptation::check(
            &format!("training → snow at {:.0} m", 0.5 * course_length),
            Expectation::Better,
            &models,
            &changing,
            seeds,
            &progress,
        )?,
    ];
    let loop_s = t_loop.elapsed().as_secs_f64();

    // Beyond the paper: three terrains along one course.
    let t_beyond = Instant::now();
    let beyond = beyond_the_paper(config, &models, &run_cfg, seeds)?;
    let beyond_s = t_beyond.elapsed().as_secs_f64();

    // Anchors: pure pursuit on the same course, plant and seeds.
    let t_anchor = Instant::now();
    eprintln!(
        "demo: sweeping pure pursuit ({} settings × {seeds} seeds)",
        crate::running::pure_pursuit::LOOKAHEADS.len() * crate::running::pure_pursuit::SPEEDS.len()
    );
    let anchor = anchors::anchor_stage(&run_cfg, seeds, &per_seed, &straight, cap)?;
    let anchor_s = t_anchor.elapsed().as_secs_f64();

    // 4. Files.
    for VariantRun {
        variant: v,
        records,
        candidates: names,
        analysis,
    } in &runs
    {
        let p = out.join(format!("run_{}.csv", v.name()));
        write_run_csv(&p, records, analysis, names)?;
        files.push(p);
    }
    let plot_runs: Vec<PlotRun<'_>> = runs
        .iter()
        .map(
            |VariantRun {
                 variant: v,
                 records,
                 candidates: names,
                 analysis,
             }| PlotRun {
                variant: v.name(),
                records,
                analysis,
                candidates: names,
            },
        )
        .collect();
    let summaries: Vec<_> = runs.iter().map(|r| r.analysis.summary.clone()).collect();
    let threshold = SelectorConfig::<f64, 2>::default().threshold;
    let mut svgs: Vec<(&str, String, &str)> = vec![
        (
            "trajectories.svg",
            trajectories_svg(&plot_runs, &course),
            "the four trajectories over the course",
        ),
        (
            "lateral_error.svg",
            lateral_svg(&plot_runs, smpc.limits.lateral),
            "lateral error against time per variant",
        ),
        (
            "speed.svg",
            speed_svg(&plot_runs),
            "speed (with the course's reference) and turn rate against time",
        ),
        (
            "multi_step.svg",
            multi_step_svg(&plot_runs),
            "M-RMSE and M-RMSZ of speed and turn rate against time (paper Fig. 6)",
        ),
        (
            "metrics.svg",
            metrics_svg(&summaries),
            "headline figures per variant (paper Fig. 5 and the means of Fig. 6)",
        ),
    ];
    if let Some(mm) = plot_runs.iter().find(|r| r.variant == "MM") {
        svgs.push((
            "mm_posterior.svg",
            posterior_svg(mm, threshold),
            "MM's model posterior against time, dead band shaded (paper Fig. 7)",
        ));
    }
    if !history.is_empty() {
        svgs.push((
            "training.svg",
            training_svg(&history),
            "training and validation loss per epoch of the four networks",
        ));
    }
    for (name, svg, what) in &beyond.svgs {
        svgs.push((name, svg.clone(), what));
    }
    let mut file_notes: Vec<(String, String)> = Vec::new();
    for (name, svg, what) in &svgs {
        let p = out.join(name);
        std::fs::write(&p, svg).with_context(|| format!("writing {}", p.display()))?;
        files.push(p);
        file_notes.push(((*name).to_owned(), (*what).to_owned()));
    }
    for VariantRun { variant: v, .. } in &runs {
        file_notes.push((
            format!("run_{}.csv", v.name()),
            format!("per-step log of {} (true and measured state, command, features, errors, active model, mode, step time)", v.name()),
        ));
    }
    file_notes.push((
        "summary.json".into(),
        "model accuracy and the comparison figures".into(),
    ));
    file_notes.push((
        "models.ifm".into(),
        "the networks in the versioned model file (IFM1, f64); `--models` reuses it".into(),
    ));

    let summary = Summary {
        model_accuracy: accuracy,
        runs: summaries.clone(),
    };
    let summary_path = out.join("summary.json");
    summary.write(&summary_path)?;
    files.push(summary_path);

    let mm = runs.iter().find(|r| r.variant == Variant::Mm);
    let mm_share = mm.map(|r| {
        let n = r.records.len().max(1);
        r.records.iter().filter(|x| x.report.active == 1).count() as f64 / n as f64
    });
    let mm_switches = mm.map_or(0, |r| {
        r.records
            .iter()
            .filter(|x| x.report.switched.is_some())
            .count()
    });
    let non_optimal: Vec<String> = runs
        .iter()
        .map(|r| {
            let bad = r
                .records
                .iter()
                .filter(|x| !matches!(x.report.mode, StepMode::Optimal | StepMode::Finished))
                .count();
            format!("{} {bad}/{}", r.variant.name(), r.records.len())
        })
        .collect();
    let total_s = started.elapsed().as_secs_f64();
    let setup = vec![
        format!(
            "Training data: {} samples at 10 Hz on the `training` terrain (random command segments within v_cmd ∈ [{}, {}] m/s, ω_cmd ∈ [{}, {}] rad/s, sensor noise), seed {}.",
            gen.samples, gen.limits[0].lo, gen.limits[0].hi, gen.limits[1].lo, gen.limits[1].hi, gen.seed
        ),
        plant_line(&config.plant),
        format!(
            "Held-out data: {} samples on the same terrain, seed {}.",
            held_out_cfg.samples, held_out_cfg.seed
        ),
        format!(
            "Networks (3 → 3×20 ReLU → 1, 941 parameters each, L1 loss): {model_source} ({train_s:.1} s)."
        ),
        format!(
            "Online models: batch Bayesian linear regression on the training data for both pairs (identity and learned), its confidence tempered to the memory of the default forgetting (λ_w = {}, λ_σ = {}{}).",
            forgetting.weights,
            forgetting.noise,
            if ablation.is_empty() { "" } else { "; see the note below" }
        ),
        format!(
            "Closed loop: the test course (a loop of {course_length:.1} m: two straights joined by two half circles, counter-clockwise, starting at rest) on the `test` terrain, sensor noise {} m position, {} rad heading, {} m/s speed, {} rad/s turn rate (standard deviations), plant seed {} for the headline run ({} seeds in all, {}…{}), at most {} steps (10 Hz); the same seeds for every variant.",
            run_cfg.noise.position,
            run_cfg.noise.heading,
            run_cfg.noise.speed,
            run_cfg.noise.turn_rate,
            run_cfg.seed,
            config.repeats.max(1),
            run_cfg.seed,
            run_cfg.seed.wrapping_add(config.repeats.max(1) as u64 - 1),
            run_cfg.max_steps
        ),
        format!(
            "Controller: horizon {}, {} re-linearisations, the default SMPC weights and limits (lateral ±{} m, v ∈ [{}, {}] m/s, ω ∈ [{}, {}] rad/s, ε = {}), speed reference ≤ {} m/s; MM selects every {} samples with a {} % dead band and a uniform prior; f64.",
            crate::running::closed_loop::HORIZON,
            smpc.relinearisations,
            smpc.limits.lateral,
            smpc.limits.speed.lo,
            smpc.limits.speed.hi,
            smpc.limits.turn_rate.lo,
            smpc.limits.turn_rate.hi,
            smpc.limits.epsilon,
            smpc.speed_profile.v_max(),
            SelectorConfig::<f64, 2>::default().period,
            100.0 * threshold
        ),
        format!(
            "Wall time: {total_s:.1} s in all ({train_s:.1} s networks, {loop_s:.1} s closed loop, {beyond_s:.1} s beyond the paper, {anchor_s:.1} s pure pursuit), this host."
        ),
    ];
    let mut notes = vec![format!(
        "Samples whose command did not come from a fresh SMPC plan (fallback or stopping): {}. MM switched model {mm_switches} times.",
        non_optimal.join(", ")
    )];
    notes.push(speed_note(&speed_note_input(
        &runs,
        &models,
        &smpc,
        &config.plant,
    )));
    if !ablation.is_empty() {
        notes.push(ablation_note(
            &summaries,
            &ablation,
            gen.samples,
            forgetting,
        ));
    }
    notes.push(format!(
        "Caveats: a simulated plant, one course, {} plant seed(s); the simulated test terrain differs \
         from the training terrain by construction ({}), which is what the online adaptation has to \
         absorb, besides the drive's latency and unmodelled dynamics; the controller weights are \
         {}, the same for every variant (every run is scored with the default weights).",
        per_seed.len(),
        terrain_contrast_for(config.plant.vehicle.model, training_terrain, &run_cfg.terrain),
        if config.weights == SmpcConfig::<f64>::default().weights {
            "the defaults of `SmpcConfig`, tuned for BLR-DNN on `scenarios/tuning.toml` (another \
             course, other seeds) and for no other variant"
        } else {
            "those of the `--weights` file"
        }
    ));
    let mut sections = vec![
        (
            "Against pure pursuit, fair in time".to_owned(),
            anchors::anchor_section(&anchor),
        ),
        (
            "Does adaptation help or hurt?".to_owned(),
            adaptation::adaptation_section(&checks),
        ),
    ];
    sections.extend(beyond.sections);
    for (name, value) in [
        ("anchors.json", serde_json::to_value(&anchor)?),
        ("adaptation.json", serde_json::to_value(&checks)?),
    ]
    .into_iter()
    .chain(beyond.json)
    {
        let p = out.join(name);
        std::fs::write(&p, serde_json::to_string_pretty(&value)?)
            .with_context(|| format!("writing {}", p.display()))?;
        files.push(p);
    }
    file_notes.push((
        "anchors.json".into(),
        "the pure-pursuit sweep, its front and the fair-in-time comparison".into(),
    ));
    file_notes.push((
        "adaptation.json".into(),
        "DNN and BLR-DNN per seed in the three adaptation scenarios".into(),
    ));
    file_notes.extend(beyond.json_notes);
    let report = report_markdown(&ReportInput {
        sections,
        setup,
        held_out: &accuracy,
        validation: validation.as_ref(),
        runs: &summaries,
        mm_learned_share: mm_share,
        per_seed: &per_seed,
        notes,
        files: file_notes,
    });
    let report_path = out.join("report.md");
    std::fs::write(&report_path, report)
        .with_context(|| format!("writing {}", report_path.display()))?;
    files.push(report_path);

    print_comparison(&summaries);
    println!(
        "demo: wrote {} files to {} in {:.1} s",
        files.len(),
        out.display(),
        total_s
    );
    println!("  {}", out.join("report.md").display());
    println!("  {}", out.join("summary.json").display());
    Ok(DemoOutcome {
        summary,
        files,
        wall_s: total_s,
    })
}

/// What the stages beyond the paper add to the demo's outputs.
struct Beyond {
    /// Report sections: title and body.
    sections: Vec<(String, String)>,
    /// SVG files: name, contents, what they show.
    svgs: Vec<(&'static str, String, &'static str)>,
    /// JSON files: name and contents.
    json: Vec<(&'static str, serde_json::Value)>,
    /// What each JSON file holds.
    json_notes: Vec<(String, String)>,
}

/// The stages beyond the paper: three terrains along one course (pairs
/// trained on each, switches against the changes, the handover at a
/// switch) and a course that saturates the commands.
fn beyond_the_paper(
    config: &DemoConfig,
    sand: &ModelSet,
    run_cfg: &RunConfig,
    seeds: usize,
) -> anyhow::Result<Beyond> {
    eprintln!("demo: training a pair on each of the other two terrains");
    let pairs = terrains::train_terrain_pairs(
        &config.plant,
        sand,
        config.samples,
        config.epochs,
        config.seed,
    )?;
    let (three, plotted) = terrains::run_stage(&pairs, run_cfg, &config.plant, seeds)?;
    let three_cfg = terrains::three_terrain_run(run_cfg, &config.plant);
    let names: Vec<&str> = three.candidates.iter().map(String::as_str).collect();
    let plot = PlotRun {
        variant: "MM-T",
        records: &plotted.records,
        analysis: &plotted.analysis,
        candidates: &names,
    };
    let threshold = SelectorConfig::<f64, 4>::default().threshold;
    let saturated = saturation::run_stage(sand, run_cfg, &config.plant, seeds)?;
    let saturation_cfg = saturation::saturation_run(run_cfg, &config.plant)?;
    Ok(Beyond {
        sections: vec![
            (
                "Beyond the paper: three terrains along one course".to_owned(),
                terrains::section(&three, &three_cfg),
            ),
            (
                "Beyond the paper: a course that saturates the commands".to_owned(),
                saturation::section(&saturated, &saturation_cfg),
            ),
        ],
        svgs: vec![(
            "switches.svg",
            crate::report::switches_svg(&plot, &terrains::terrain_marks(&plotted.records, &three_cfg), threshold),
            "MM-T's posterior and active model against the terrain changes (first seed)",
        )],
        json: vec![
            ("terrains.json", serde_json::to_value(&three)?),
            ("saturation.json", serde_json::to_value(&saturated)?),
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

/// The report's line on the plant, every figure from `plant`.
fn plant_line(plant: &PlantConfig) -> String {
    let (v, n) = (&plant.vehicle, &plant.sensing);
    let drive = match v.model {
        DriveModel::SkidSteer => format!(
            "the skid-steer drive (track width {} m, speed loops of gain {} /s limited to {} m/s² a track)",
            v.track_width, v.loop_gain, v.torque_limit
        ),
        DriveModel::Premise => "the premise drive (each channel exactly of the method's form)".to_owned(),
    };
    let outliers = if n.outlier_probability > 0.0 {
        format!(
            "one sample in {:.0} an outlier of {} σ",
            1.0 / n.outlier_probability,
            n.outlier_scale
        )
    } else {
        "no outliers".to_owned()
    };
    let dropouts = if n.dropout_probability > 0.0 && n.dropout_samples > 0 {
        format!(
            "one sample in {:.0} the start of a {}-sample dropout",
            1.0 / n.dropout_probability,
            n.dropout_samples
        )
    } else {
        "no dropouts".to_owned()
    };
    format!(
        "Plant: {drive}, {} sample(s) of command latency, which the controller is told (it learns each transition from the command that acted over it and plans from where the commands in flight lead); localisation noise {} m, {} rad, {} m/s, {} rad/s, {outliers}, {dropouts} (every parameter: `infeat-sim config`).",
        v.latency_samples, n.position, n.heading, n.speed, n.turn_rate
    )
}

/// Mean true speed of a run where the course's speed reference is at its
/// cap `cap` (the straights); NaN without such a sample.
fn straight_speed(records: &[StepRecord], analysis: &RunAnalysis, cap: f64) -> f64 {
    let v: Vec<f64> = records
        .iter()
        .zip(&analysis.samples)
        .filter(|(_, s)| s.speed_ref >= cap - 1e-9)
        .map(|(r, _)| r.state.twist.v)
        .collect();
    if v.is_empty() {
        f64::NAN
    } else {
        v.iter().sum::<f64>() / v.len() as f64
    }
}

/// One variant's speed on the straights of the headline run (the samples
/// at which the course's speed reference is at its cap).
#[derive(Debug, Clone, PartialEq)]
pub struct StraightSpeed {
    /// `"BLR"`, `"DNN"`, `"BLR-DNN"` or `"MM"`.
    pub variant: String,
    /// Mean true speed, m/s (NaN without a straight sample).
    pub mean: f64,
    /// Largest true speed, m/s.
    pub max: f64,
    /// Share of the straight samples whose speed command was at its upper
    /// limit (within 1 mm/s).
    pub command_at_limit: f64,
    /// The run's M-RMSE of speed, m/s.
    pub m_rmse_v: f64,
}

/// What the frozen model of the DNN run says at DNN's straight speed under
/// full speed command, beside the two terrains' true mean acceleration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrozenModelCheck {
    /// DNN's mean true speed on the straights, m/s.
    pub speed: f64,
    /// The full speed command, m/s.
    pub command: f64,
    /// The learned forward model's feature there, m/s².
    pub feature: f64,
    /// DNN's frozen online model's predicted acceleration there, m/s².
    pub frozen_prediction: f64,
    /// The training terrain's true mean acceleration there, m/s².
    pub training_truth: f64,
    /// The test terrain's true mean acceleration there, m/s².
    pub test_truth: f64,
}

/// Everything [`speed_note`] states, as plain numbers.
#[derive(Debug, Clone, PartialEq)]
pub struct SpeedNoteInput {
    /// The course's speed reference on the straights, m/s.
    pub reference: f64,
    /// Relative excess over the reference that counts as overspeed (0.05 =
    /// 5 %).
    pub overspeed_tolerance: f64,
    /// Difference between a model's predicted and the true acceleration
    /// below which the note calls them in agreement, m/s².
    pub agreement_tolerance: f64,
    /// Every variant's straight speed.
    pub runs: Vec<StraightSpeed>,
    /// The frozen (DNN) model at DNN's straight speed, when DNN ran.
    pub frozen: Option<FrozenModelCheck>,
    /// Adapting variants' online models at the end of their runs: their
    /// predicted acceleration at the same point as
    /// [`SpeedNoteInput::frozen`].
    pub adapted: Vec<(String, f64)>,
}

/// The speed note's numbers for the headline runs.
fn speed_note_input(
    runs: &[VariantRun],
    models: &ModelSet,
    smpc: &SmpcConfig<f64>,
    plant: &PlantConfig,
) -> SpeedNoteInput {
    let cap = smpc.speed_profile.v_max();
    let u_max = models.limits[0].hi;
    let runs_in: Vec<StraightSpeed> = runs
        .iter()
        .map(|r| {
            let straight: Vec<&StepRecord> = r
                .records
                .iter()
                .zip(&r.analysis.samples)
                .filter(|(_, s)| s.speed_ref >= cap - 1e-9)
                .map(|(rec, _)| rec)
                .collect();
            let n = straight.len();
            StraightSpeed {
                variant: r.variant.name().to_owned(),
                mean: straight_speed(&r.records, &r.analysis, cap),
                max: straight
                    .iter()
                    .map(|x| x.state.twist.v)
                    .fold(f64::NAN, f64::max),
                command_at_limit: straight
                    .iter()
                    .filter(|x| x.report.command.v >= u_max - 1e-3)
                    .count() as f64
                    / n.max(1) as f64,
                m_rmse_v: r.analysis.summary.m_rmse_v,
            }
        })
        .collect();
    let frozen = runs_in
        .iter()
        .find(|r| r.variant == Variant::Dnn.name())
        .filter(|r| r.mean.is_finite())
        // The terrains' true mean acceleration at a speed and command is a
        // closed form of the premise model only; the skid-steer drive's
        // depends on its tracks' state too.
        .filter(|_| plant.vehicle.model == DriveModel::Premise)
        .map(|dnn| {
            let v = dnn.mean;
            let feature = models.learned[0].forward().forward(&[v, 0.0, u_max]);
            let rate = |t: Terrain| {
                t.mean_rates(
                    &infeat::Twist { v, omega: 0.0 },
                    &infeat::Twist {
                        v: u_max,
                        omega: 0.0,
                    },
                )
                .v
            };
            let w = models.learned_online[0].weights();
            FrozenModelCheck {
                speed: v,
                command: u_max,
                feature,
                frozen_prediction: w[0] * feature + w[1] * v,
                training_truth: rate(plant.terrains.training.clone()),
                test_truth: rate(plant.terrains.test.clone()),
            }
        });
    // The adapted models at the end of the single-model adapting runs (MM's
    // active model changes, so it is left out).
    let adapted = frozen.map_or_else(Vec::new, |f| {
        runs.iter()
            .filter(|r| matches!(r.variant, Variant::Blr | Variant::BlrDnn))
            .filter_map(|r| {
                let w = r.records.last()?.online[0];
                let phi = if r.variant == Variant::Blr {
                    f.command
                } else {
                    f.feature
                };
                Some((r.variant.name().to_owned(), w[0] * phi + w[1] * f.speed))
            })
            .collect()
    });
    SpeedNoteInput {
        reference: cap,
        overspeed_tolerance: 0.05,
        agreement_tolerance: 0.1,
        runs: runs_in,
        frozen,
        adapted,
    }
}

/// The note on speed: how fast each variant drove the straights, which was
/// fastest, which overspeeds, and — when DNN ran — whether its frozen model
/// explains its speed. Every claim is decided by the numbers of `input`.
pub fn speed_note(input: &SpeedNoteInput) -> String {
    let cap = input.reference;
    let tol = input.overspeed_tolerance;
    let pct = |v: f64| 100.0 * (v - cap) / cap;
    let mut s = format!(
        "Speed on the straights (where the course's speed reference is at its cap of {cap} m/s), \
         mean / max of the true speed: {} m/s.",
        input
            .runs
            .iter()
            .map(|r| format!("{} {:.2} / {:.2}", r.variant, r.mean, r.max))
            .collect::<Vec<_>>()
            .join(", ")
    );
    let finite: Vec<&StraightSpeed> = input.runs.iter().filter(|r| r.mean.is_finite()).collect();
    let fastest = finite
        .iter()
        .copied()
        .max_by(|a, b| a.mean.total_cmp(&b.mean));
    let Some(fastest) = fastest else {
        s.push_str(" No run reached a straight, so there is nothing to compare.");
        return s;
    };
    let _ = write!(
        s,
        " Fastest on the straights: {} ({:.2} m/s, {:+.0} % against the reference).",
        fastest.variant,
        fastest.mean,
        pct(fastest.mean)
    );
    let over: Vec<&StraightSpeed> = finite
        .iter()
        .copied()
        .filter(|r| r.mean > cap * (1.0 + tol))
        .collect();
    let peaks: Vec<&StraightSpeed> = finite
        .iter()
        .copied()
        .filter(|r| r.mean <= cap * (1.0 + tol) && r.max > cap * (1.0 + tol))
        .collect();
    let list = |v: &[&StraightSpeed], f: fn(&StraightSpeed) -> f64| {
        v.iter()
            .map(|r| format!("{} {:+.0} %", r.variant, pct(f(r))))
            .collect::<Vec<_>>()
            .join(", ")
    };
    if over.is_empty() {
        let _ = write!(
            s,
            " No variant's mean speed exceeds the reference by more than {:.0} %.",
            100.0 * tol
        );
    } else {
        let _ = write!(
            s,
            " Overspeeding by more than {:.0} % on average: {}.",
            100.0 * tol,
            list(&over, |r| r.mean)
        );
    }
    if !peaks.is_empty() {
        let _ = write!(
            s,
            " Peak speed more than {:.0} % above the reference, though not on average: {}.",
            100.0 * tol,
            list(&peaks, |r| r.max)
        );
    } else if over.is_empty() {
        s.push_str(" No peak exceeds it by that much either.");
    }
    let Some(f) = input.frozen else {
        return s;
    };
    let dnn = finite.iter().find(|r| r.variant == Variant::Dnn.name());
    let _ = write!(
        s,
        " At DNN's {:.2} m/s with full command ({} m/s) the learned forward model gives the \
         feature {:.2} m/s² and DNN's frozen online model predicts {:+.2} m/s²; the true mean \
         acceleration there is {:+.2} m/s² on the training terrain and {:+.2} m/s² on the test \
         terrain.",
        f.speed, f.command, f.feature, f.frozen_prediction, f.training_truth, f.test_truth
    );
    let gap = f.frozen_prediction - f.test_truth;
    let at_limit = dnn.map_or(f64::NAN, |d| d.command_at_limit);
    let dnn_over = dnn.is_some_and(|d| d.mean > cap * (1.0 + tol));
    if gap.abs() <= input.agreement_tolerance {
        s.push_str(&format!(
            " The frozen model agrees with the test terrain there (within {} m/s²), so model \
             error does not explain DNN's speed",
            input.agreement_tolerance
        ));
        s.push_str(if dnn_over {
            "; its overspeed has another cause."
        } else {
            "."
        });
    } else if gap < 0.0 {
        s.push_str(&format!(
            " The frozen model under-predicts the test terrain's acceleration there by {:.2} m/s²",
            -gap
        ));
        if f.frozen_prediction < 0.0 && f.test_truth > 0.0 {
            s.push_str(" — it expects a deceleration where the test terrain accelerates");
        }
        s.push_str(&format!(
            "; DNN's speed command was at its limit for {:.0} % of its straight samples.",
            100.0 * at_limit
        ));
        if dnn_over && at_limit >= 0.5 {
            s.push_str(
                " That is consistent with DNN's overspeed: a model that expects less \
                 acceleration than the terrain gives asks for more command than holding the \
                 reference needs.",
            );
        } else if dnn_over {
            s.push_str(
                " DNN overspeeds, but with its command mostly below the limit, so the \
                 under-prediction at full command is not the whole story.",
            );
        } else {
            s.push_str(&format!(
                " Yet DNN does not overspeed by more than {:.0} % on average, so the \
                 under-prediction did not show as overspeed in this run.",
                100.0 * tol
            ));
        }
    } else {
        s.push_str(&format!(
            " The frozen model over-predicts the test terrain's acceleration there by {gap:.2} \
             m/s²; DNN's speed command was at its limit for {:.0} % of its straight samples{}.",
            100.0 * at_limit,
            if dnn_over {
                ", and it overspeeds all the same: the over-prediction does not explain that"
            } else {
                ""
            }
        ));
    }
    if let (Some(d), Some(worst)) = (
        dnn,
        finite
            .iter()
            .filter(|r| r.m_rmse_v.is_finite())
            .max_by(|a, b| a.m_rmse_v.total_cmp(&b.m_rmse_v)),
    ) {
        if worst.variant == d.variant {
            s.push_str(&format!(
                " DNN has the largest M-RMSE v of the runs ({:.4} m/s).",
                d.m_rmse_v
            ));
        } else {
            s.push_str(&format!(
                " DNN's M-RMSE v ({:.4} m/s) is not the largest: {} has {:.4} m/s.",
                d.m_rmse_v, worst.variant, worst.m_rmse_v
            ));
        }
    }
    for (name, q) in &input.adapted {
        let (e_adapted, e_frozen) = ((q - f.test_truth).abs(), gap.abs());
        s.push_str(&format!(
            " After its run, {name}'s adapted online model predicts {q:+.2} m/s² at the same \
             point: {}.",
            if e_adapted + 1e-9 < e_frozen {
                format!(
                    "closer to the test terrain than the frozen model ({e_adapted:.2} vs \
                     {e_frozen:.2} m/s² off), so its adaptation learned part of the difference"
                )
            } else {
                format!(
                    "no closer to the test terrain than the frozen model ({e_adapted:.2} vs \
                     {e_frozen:.2} m/s² off), so its adaptation did not learn the difference there"
                )
            }
        ));
    }
    s
}

/// The headline runs (`tempered`) beside the same variants started from
/// the untempered batch posterior (`batch`) of `samples` training samples,
/// with the online models' `forgetting`. The memories and the catch-up time
/// are computed from `samples` and `forgetting` (see
/// [`crate::learning::model_set::temper`]); the closing sentence from the table.
pub fn ablation_note(
    tempered: &[crate::running::metrics::RunSummary],
    batch: &[crate::running::metrics::RunSummary],
    samples: usize,
    forgetting: Forgetting<f64>,
) -> String {
    let memory = |l: f64| 1.0 / (1.0 - l);
    let (mem_w, mem_s) = (memory(forgetting.weights), memory(forgetting.noise));
    let mut s = String::new();
    let excess = samples as f64 / mem_w;
    if forgetting.weights >= 1.0 {
        s.push_str(
            "Initial online models: without forgetting (λ_w = 1) the tempered and the batch \
             posterior are the same. ",
        );
    } else if excess > 1.0 {
        let catch_up = excess.ln() * mem_w;
        let _ = write!(
            s,
            "Initial online models: the batch fit to all {samples} training samples is as \
             certain as {samples} samples make it, and with the forgetting λ_w = {} it takes \
             some {catch_up:.0} samples ({:.0} s at 10 Hz) before new data move it \
             (`closed_loop::temper`). The demo therefore starts every online model from the \
             batch mean with its confidence cut to the forgetting's memory (about {mem_w:.0} \
             samples for the weights, {mem_s:.0} for the noise, λ_σ = {}). ",
            forgetting.weights,
            catch_up * 0.1,
            forgetting.noise
        );
    } else {
        let _ = write!(
            s,
            "Initial online models: {samples} training samples are no more than the \
             forgetting's memory of about {mem_w:.0} samples (λ_w = {}), so tempering leaves \
             the batch posterior's weights as they are (it caps only the noise shape, at a \
             memory of {mem_s:.0} samples). ",
            forgetting.weights
        );
    }
    s.push_str(
        "The same headline seed with the untempered batch posterior:\n\n\
         | variant | initial model | lateral RMS (m) | step cost mean | cumulative cost | M-RMSE v (m/s) | M-RMSZ v |\n|---|---|---|---|---|---|---|\n",
    );
    let mut lower = Vec::new();
    let mut pairs = 0;
    for b in batch {
        if let Some(t) = tempered.iter().find(|t| t.variant == b.variant) {
            pairs += 1;
            if t.cumulative_cost < b.cumulative_cost {
                lower.push(format!(
                    "{} {:+.0} %",
                    t.variant,
                    100.0 * (t.cumulative_cost - b.cumulative_cost) / b.cumulative_cost
                ));
            }
            for (label, r) in [("tempered (used)", t), ("batch", b)] {
                let _ = writeln!(
                    s,
                    "| {} | {label} | {:.3} | {:.3} | {:.1} | {:.4} | {:.2} |",
                    r.variant,
                    r.lateral_rms_m,
                    r.step_cost_mean,
                    r.cumulative_cost,
                    r.m_rmse_v,
                    r.m_rmsz_v
                );
            }
        }
    }
    let _ = write!(
        s,
        "\nThe tempered start has the lower cumulative cost for {} of {pairs} variants{}.",
        lower.len(),
        if lower.is_empty() {
            String::new()
        } else {
            format!(" ({})", lower.join(", "))
        }
    );
    s
}

/// [`terrain_contrast`] for the premise model, the ground's parameters
/// for the skid-steer drive.
pub fn terrain_contrast_for(model: DriveModel, from: &Terrain, to: &Terrain) -> String {
    if model == DriveModel::Premise {
        return terrain_contrast(from, to);
    }
    let (f, t) = (&from.ground, &to.ground);
    let parts: Vec<String> = [
        ("traction", f.traction, t.traction),
        ("slip speed (m/s)", f.slip_speed, t.slip_speed),
        ("rolling resistance (m/s²)", f.rolling, t.rolling),
        ("viscous resistance (1/s)", f.viscous, t.viscous),
        ("scrub drag of turning", f.scrub, t.scrub),
        (
            "skid resistance to turning (m²/s²)",
            f.skid_moment,
            t.skid_moment,
        ),
    ]
    .into_iter()
    .filter(|(_, a, b)| (a - b).abs() > 1e-12)
    .map(|(what, a, b)| format!("{} {what}: {a} → {b}", if b > a { "more" } else { "less" }))
    .collect();
    if parts.is_empty() {
        "no difference in the ground".into()
    } else {
        parts.join(", ")
    }
}

/// How the terrain `to` differs from `from`, parameter by parameter, in
/// words decided by the numbers: the speed channel's gain and traction
/// limit (grip), its Coulomb and viscous drag (rolling resistance), the
/// turn-rate channel's Coulomb term (skid resistance to turning) and gain.
pub fn terrain_contrast(from: &Terrain, to: &Terrain) -> String {
    let cmp = |what: &str, a: f64, b: f64, more: &str, less: &str| -> Option<String> {
        if (a - b).abs() <= 1e-12 {
            None
        } else {
            Some(format!(
                "{} {what}: {a} → {b}",
                if b > a { more } else { less }
            ))
        }
    };
    let (fs, ts) = (&from.speed, &to.speed);
    let (fw, tw) = (&from.turn_rate, &to.turn_rate);
    let parts: Vec<String> = [
        cmp("speed gain", fs.gain, ts.gain, "more", "less"),
        cmp(
            "traction limit",
            fs.saturation,
            ts.saturation,
            "a higher",
            "a lower",
        ),
        cmp(
            "rolling resistance (Coulomb)",
            fs.coulomb,
            ts.coulomb,
            "more",
            "less",
        ),
        cmp("speed drag", fs.drag, ts.drag, "more", "less"),
        cmp(
            "skid resistance to turning (Coulomb)",
            fw.coulomb,
            tw.coulomb,
            "more",
            "less",
        ),
        cmp("turning gain", fw.gain, tw.gain, "more", "less"),
        cmp("turn-rate drag", fw.drag, tw.drag, "more", "less"),
    ]
    .into_iter()
    .flatten()
    .collect();
    if parts.is_empty() {
        "no difference in gain, traction, resistance or drag".into()
    } else {
        parts.join(", ")
    }
}

fn print_comparison(runs: &[crate::running::metrics::RunSummary]) {
    println!(
        "{:<8} {:>5} {:>7} {:>8} {:>8} {:>8} {:>9} {:>10} {:>5} {:>8} {:>7} {:>8} {:>7} {:>7} {:>7} {:>7} {:>7} {:>7}",
        "variant", "done", "time s", "lat rms", "lat p95", "lat max", "cost/stp", "cum cost", "viol",
        "rmse v", "rmsz v", "rmse ω", "rmsz ω", "p50 µs", "p95 µs", "max µs", "max Δv", "max Δω"
    );
    for r in runs {
        println!(
            "{:<8} {:>5} {:>7.1} {:>8.3} {:>8.3} {:>8.3} {:>9.3} {:>10.1} {:>5} {:>8.4} {:>7.2} {:>8.4} {:>7.2} {:>7.0} {:>7.0} {:>7.0} {:>7.3} {:>7.3}",
            r.variant,
            if r.completed { "yes" } else { "no" },
            r.time_s,
            r.lateral_rms_m,
            r.lateral_p95_m,
            r.lateral_max_m,
            r.step_cost_mean,
            r.cumulative_cost,
            r.constraint_violations,
            r.m_rmse_v,
            r.m_rmsz_v,
            r.m_rmse_omega,
            r.m_rmsz_omega,
            r.step_time_p50_us,
            r.step_time_p95_us,
            r.step_time_max_us,
            r.max_command_step_v,
            r.max_command_step_omega
        );
    }
}
