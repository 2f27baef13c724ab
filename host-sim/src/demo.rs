//! The simulator's main job and its command-line pipelines.
//!
//! * [`run_demo`] (`infeat-sim demo`): the whole of the paper's Sec. IV–V on
//!   the simulated robot — generate training data on the training terrain,
//!   train the four networks, measure their accuracy on held-out data
//!   (Sec. IV-B), run BLR, DNN, BLR-DNN and MM around the test course on the
//!   test terrain (Sec. V) and write `report.md`, SVG plots, one CSV log per
//!   run and `summary.json` (definitions in [`crate::report`]).
//! * [`train_job`] (`infeat-sim train`): train on a user's log and write the
//!   versioned model file ([`crate::model_file`]).
//! * [`generate_job`] (`infeat-sim generate`): write a generated log, to
//!   show the CSV format ([`crate::dataset`]).
//!
//! Stage messages and training progress go to standard error; where the
//! results went, to standard output.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::Context;
use infeat::blr::Forgetting;
use infeat::controller::{CandidateModel, StepMode};
use infeat::model_selection::SelectorConfig;
use infeat::smpc::SmpcConfig;
use infeat::{Channel, Interval};

use crate::closed_loop::{
    run, test_course, InitialConfidence, ModelSet, RunConfig, StepRecord, Variant,
};
use crate::dataset::{generate, ChannelData, CommandLimits, GenerateConfig, Log};
use crate::model_file::{ModelFile, ScalarKind};
use crate::plant::{MeasurementNoise, Terrain};
use crate::report::{
    analyse, lateral_svg, metrics_svg, multi_step_svg, posterior_svg, report_markdown, speed_svg,
    training_svg, trajectories_svg, write_run_csv, PlotRun, ReportInput, RunAnalysis, Summary,
};
use crate::training::{
    evaluate_pair, train, ChannelAccuracy, EpochReport, ModelAccuracy, TrainConfig,
};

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
    /// (see [`crate::closed_loop::temper`]) and report the difference.
    pub ablation: bool,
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

/// The training configuration for an optional forward-epoch count.
pub fn train_config(epochs: Option<usize>, seed: u64) -> TrainConfig {
    let d = TrainConfig::default();
    match epochs {
        Some(e) => TrainConfig {
            epochs: e.max(1),
            inverse_epochs: (e.max(1) * d.inverse_epochs).div_ceil(d.epochs.max(1)),
            seed,
            ..d
        },
        None => TrainConfig { seed, ..d },
    }
}

/// Prints a line per network about ten times over its training.
fn print_progress(r: &EpochReport) {
    let every = (r.epochs / 10).max(1);
    if r.epoch % every == 0 || r.epoch == r.epochs || r.epoch == 1 {
        eprintln!(
            "  {:<8} {:<7} epoch {:>4}/{:<4} train L1 {:.4}  validation L1 {:.4}",
            format!("{:?}", r.channel),
            r.role.to_string(),
            r.epoch,
            r.epochs,
            r.train_loss,
            r.validation_loss
        );
    }
}

/// Prints an accuracy table (percentiles 50/75/95).
pub fn print_accuracy(title: &str, a: &ModelAccuracy) {
    eprintln!("{title}");
    eprintln!(
        "  {:<10} {:<11} {:>8} {:>8} {:>8}",
        "channel", "error", "p50", "p75", "p95"
    );
    for (name, ch) in [("speed", &a.speed), ("turn rate", &a.turn_rate)] {
        for (what, p) in [
            ("forward", &ch.forward),
            ("inverse", &ch.inverse),
            ("round trip", &ch.round_trip),
        ] {
            eprintln!(
                "  {:<10} {:<11} {:>8.4} {:>8.4} {:>8.4}",
                name, what, p.p50, p.p75, p.p95
            );
        }
    }
}

/// Accuracy of a model file's pairs on every transition of `log`.
fn file_accuracy(file: &ModelFile, log: &Log) -> ModelAccuracy {
    let transitions = log.transitions();
    let on = |c: Channel| -> ChannelAccuracy {
        let m = file.channel(c);
        evaluate_pair(
            &m.forward,
            &m.inverse,
            &ChannelData::from_transitions(&transitions, c).samples,
        )
    };
    ModelAccuracy {
        speed: on(Channel::Speed),
        turn_rate: on(Channel::TurnRate),
    }
}

/// The candidates of a variant with their names.
fn candidates_of(models: &ModelSet, v: Variant) -> (Vec<CandidateModel<f64>>, Vec<&'static str>) {
    match v {
        Variant::Blr => (vec![models.identity_candidate()], vec!["BLR"]),
        Variant::Dnn => (vec![models.learned_candidate(false)], vec!["DNN"]),
        Variant::BlrDnn => (vec![models.learned_candidate(true)], vec!["BLR-DNN"]),
        Variant::Mm => (
            vec![models.identity_candidate(), models.learned_candidate(true)],
            vec!["BLR", "BLR-DNN"],
        ),
    }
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

fn run_variant(
    models: &ModelSet,
    v: Variant,
    limits: [Interval<f64>; 2],
    cfg: &RunConfig,
) -> anyhow::Result<(Vec<StepRecord>, Vec<&'static str>)> {
    let (cands, names) = candidates_of(models, v);
    let records = match cands.len() {
        1 => {
            let c: [CandidateModel<f64>; 1] = cands
                .try_into()
                .map_err(|_| anyhow::anyhow!("one candidate expected"))?;
            run::<f64, 1>(&c, limits, cfg)?.0
        }
        _ => {
            let c: [CandidateModel<f64>; 2] = cands
                .try_into()
                .map_err(|_| anyhow::anyhow!("two candidates expected"))?;
            run::<f64, 2>(&c, limits, cfg)?.0
        }
    };
    Ok((records, names))
}

/// Runs the whole demo (see the [module docs](self)) and writes its files
/// into `config.out`.
pub fn run_demo(config: &DemoConfig) -> anyhow::Result<DemoOutcome> {
    let started = Instant::now();
    let out = &config.out;
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let mut files = Vec::new();

    // 1. Data on the training terrain, and a held-out log from another seed.
    let gen = GenerateConfig {
        samples: config.samples,
        seed: config.seed,
        ..GenerateConfig::default()
    };
    eprintln!(
        "demo: generating {} training samples on the training terrain (seed {})",
        gen.samples, gen.seed
    );
    let log = generate(&Terrain::training(), &gen)?;
    let held_out_cfg = GenerateConfig {
        samples: (config.samples / 5).max(200),
        seed: config.seed.wrapping_add(1_000_003),
        ..GenerateConfig::default()
    };
    let held_out = generate(&Terrain::training(), &held_out_cfg)?;

    // 2. The four networks: trained here, or from a model file.
    let t_train = Instant::now();
    let tc = train_config(config.epochs, config.seed);
    let (file, validation, history, model_source) = match &config.models {
        Some(path) => {
            eprintln!("demo: loading the networks from {}", path.display());
            let file = ModelFile::load(path)
                .with_context(|| format!("loading the model file {}", path.display()))?;
            (
                file,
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
            let trained = train(&log, &tc, &print_progress)?;
            let file = ModelFile::from_trained(&trained, &gen.limits, ScalarKind::F64)?;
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
            (file, Some(trained.accuracy()), history, src)
        }
    };
    let train_s = t_train.elapsed().as_secs_f64();
    let accuracy = file_accuracy(&file, &held_out);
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
    let models_path = out.join("models.ifm");
    file.save(&models_path)
        .with_context(|| format!("writing {}", models_path.display()))?;
    files.push(models_path);

    // 3. Closed loop on the test terrain.
    let (pairs, file_limits) = ModelSet::pairs_of(&file)?;
    let models = ModelSet::from_features(pairs.clone(), &log, file_limits, Forgetting::default())?;
    let limits = models.command_limits::<f64>()?;
    let course = test_course();
    let run_cfg = RunConfig {
        terrain: Terrain::test(),
        noise: MeasurementNoise::default(),
        course: course.clone(),
        max_steps: config.max_steps,
        seed: config.seed.wrapping_add(7),
    };
    let smpc = SmpcConfig::<f64>::default();
    let mut runs: Vec<VariantRun> = Vec::new();
    let t_loop = Instant::now();
    for v in Variant::ALL {
        let t0 = Instant::now();
        let (records, names) = run_variant(&models, v, limits, &run_cfg)?;
        let analysis = analyse(v.name(), &records, &course, &smpc)?;
        let s = &analysis.summary;
        eprintln!(
            "demo: {:<7} {} in {:.1} s of robot time ({} steps, {:.2} s wall): lateral RMS {:.3} m, mean step cost {:.3}",
            v.name(),
            if s.completed { "finished" } else { "did NOT finish" },
            s.time_s,
            analysis.samples.len(),
            t0.elapsed().as_secs_f64(),
            s.lateral_rms_m,
            s.step_cost_mean
        );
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
    for r in 1..config.repeats.max(1) {
        let cfg = RunConfig {
            seed: run_cfg.seed.wrapping_add(r as u64),
            ..run_cfg.clone()
        };
        let mut row = Vec::new();
        for v in Variant::ALL {
            let (records, _) = run_variant(&models, v, limits, &cfg)?;
            row.push(analyse(v.name(), &records, &course, &smpc)?.summary);
        }
        eprintln!(
            "demo: plant seed {}: cumulative cost {}",
            cfg.seed,
            row.iter()
                .map(|s| format!("{} {:.1}", s.variant, s.cumulative_cost))
                .collect::<Vec<_>>()
                .join(", ")
        );
        per_seed.push(row);
    }
    // Ablation: the untempered batch posterior as the initial online models.
    let batch_models = ModelSet::with_confidence(
        pairs,
        &log,
        file_limits,
        Forgetting::default(),
        InitialConfidence::Batch,
    )?;
    let mut ablation = Vec::new();
    let ablated: &[Variant] = if config.ablation {
        &[Variant::Blr, Variant::BlrDnn, Variant::Mm]
    } else {
        &[]
    };
    for &v in ablated {
        let (records, _) = run_variant(&batch_models, v, limits, &run_cfg)?;
        ablation.push(analyse(v.name(), &records, &course, &smpc)?.summary);
    }
    let loop_s = t_loop.elapsed().as_secs_f64();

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
            gen.samples, gen.limits.v_min, gen.limits.v_max, gen.limits.omega_min, gen.limits.omega_max, gen.seed
        ),
        format!(
            "Held-out data: {} samples on the same terrain, seed {}.",
            held_out_cfg.samples, held_out_cfg.seed
        ),
        format!(
            "Networks (3 → 3×20 ReLU → 1, 941 parameters each, L1 loss): {model_source} ({train_s:.1} s)."
        ),
        "Online models: batch Bayesian linear regression on the training data for both pairs (identity and learned), its confidence tempered to the memory of the default forgetting (λ_w = 0.99, λ_σ = 0.995; see the note below).".into(),
        format!(
            "Closed loop: the test course (an 82 m loop: two 28.7 m straights and two 4 m-radius half circles, counter-clockwise, starting at rest) on the `test` terrain, default sensor noise, plant seed {} for the headline run ({} seeds in all, {}…{}), at most {} steps (10 Hz); the same seeds for every variant.",
            run_cfg.seed,
            config.repeats.max(1),
            run_cfg.seed,
            run_cfg.seed.wrapping_add(config.repeats.max(1) as u64 - 1),
            run_cfg.max_steps
        ),
        format!(
            "Controller: horizon {}, {} re-linearisations, the default SMPC weights and limits (lateral ±{} m, v ∈ [{}, {}] m/s, ω ∈ [{}, {}] rad/s, ε = {}), speed reference ≤ {} m/s; MM selects every {} samples with a {} % dead band and a uniform prior; f64.",
            crate::closed_loop::HORIZON,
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
            "Wall time: {total_s:.1} s in all ({train_s:.1} s networks, {loop_s:.1} s closed loop), this host."
        ),
    ];
    let mut notes = vec![format!(
        "Samples whose command did not come from a fresh SMPC plan (fallback or stopping): {}. MM switched model {mm_switches} times.",
        non_optimal.join(", ")
    )];
    notes.push(speed_note(&runs, &models, &smpc));
    if !ablation.is_empty() {
        notes.push(ablation_note(&summaries, &ablation));
    }
    notes.push(format!(
        "Caveats: a simulated plant, one course, {} plant seed(s); the simulated test terrain differs \
         from the training terrain by construction (more grip, less rolling resistance, stiffer skid \
         resistance), which is what the online adaptation has to absorb; the controller weights are \
         the defaults of `SmpcConfig`, the same for every variant and not tuned.",
        per_seed.len()
    ));
    let report = report_markdown(&ReportInput {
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

/// Mean true speed of each headline run where the course's speed reference
/// is at its cap (the straights), and what the learned forward model and
/// the two terrains say about full command at the DNN run's speed.
fn speed_note(runs: &[VariantRun], models: &ModelSet, smpc: &SmpcConfig<f64>) -> String {
    let cap = smpc.speed_profile.v_max();
    let straight_speed = |rec: &[StepRecord], a: &RunAnalysis| {
        let v: Vec<f64> = rec
            .iter()
            .zip(&a.samples)
            .filter(|(_, s)| s.speed_ref >= cap - 1e-9)
            .map(|(r, _)| r.state.twist.v)
            .collect();
        v.iter().sum::<f64>() / v.len().max(1) as f64
    };
    let speeds: Vec<(Variant, f64)> = runs
        .iter()
        .map(|r| (r.variant, straight_speed(&r.records, &r.analysis)))
        .collect();
    let list = speeds
        .iter()
        .map(|(v, x)| format!("{} {x:.2}", v.name()))
        .collect::<Vec<_>>()
        .join(", ");
    let v_dnn = speeds
        .iter()
        .find(|(v, _)| *v == Variant::Dnn)
        .map_or(cap, |x| x.1);
    let u_max = models.limits.v_max;
    let feature = models.learned[0].forward().forward(&[v_dnn, 0.0, u_max]);
    let rate = |t: Terrain| {
        t.mean_rates(
            &infeat::Twist {
                v: v_dnn,
                omega: 0.0,
            },
            &infeat::Twist {
                v: u_max,
                omega: 0.0,
            },
        )
        .v
    };
    let w = models.learned_online[0].weights();
    let predicted = w[0] * feature + w[1] * v_dnn;
    format!(
        "Speed on the straights (reference {cap} m/s), mean of the true speed: {list} m/s. \
         At the DNN run's {v_dnn:.2} m/s with full command ({u_max} m/s) the learned forward model \
         gives the feature {feature:.2} m/s² and DNN's frozen online model predicts {predicted:+.2} m/s²; \
         the training terrain's true mean acceleration there is {:+.2} m/s², the test terrain's \
         {:+.2} m/s². So the frozen model expects a deceleration that the paved terrain never \
         gives, keeps the command at its limit and overspeeds (hence its large M-RMSE v); the \
         online adaptation of BLR and BLR-DNN learns the difference (see `multi_step.svg`).",
        rate(Terrain::training()),
        rate(Terrain::test()),
    )
}

/// The headline runs beside the same variants started from the untempered
/// batch posterior.
fn ablation_note(
    tempered: &[crate::report::RunSummary],
    batch: &[crate::report::RunSummary],
) -> String {
    let mut s = String::from(
        "Initial online models: the batch fit to all training samples is as certain as 25 000 \
         samples make it, and with the default forgetting (λ_w = 0.99) it takes some 550 samples \
         (55 s) before new data move it (`closed_loop::temper`). The demo therefore starts every \
         online model from the batch mean with its confidence cut to the forgetting's memory \
         (about 100 samples for the weights, 200 for the noise). The same headline seed with the \
         untempered batch posterior:\n\n\
         | variant | initial model | lateral RMS (m) | step cost mean | cumulative cost | M-RMSE v (m/s) | M-RMSZ v |\n|---|---|---|---|---|---|---|\n",
    );
    for b in batch {
        if let Some(t) = tempered.iter().find(|t| t.variant == b.variant) {
            for (label, r) in [("tempered (used)", t), ("batch", b)] {
                s.push_str(&format!(
                    "| {} | {label} | {:.3} | {:.3} | {:.1} | {:.4} | {:.2} |\n",
                    r.variant,
                    r.lateral_rms_m,
                    r.step_cost_mean,
                    r.cumulative_cost,
                    r.m_rmse_v,
                    r.m_rmsz_v
                ));
            }
        }
    }
    s
}

fn print_comparison(runs: &[crate::report::RunSummary]) {
    println!(
        "{:<8} {:>5} {:>7} {:>8} {:>8} {:>8} {:>9} {:>10} {:>5} {:>8} {:>7} {:>8} {:>7} {:>7} {:>7} {:>7}",
        "variant", "done", "time s", "lat rms", "lat p95", "lat max", "cost/stp", "cum cost", "viol",
        "rmse v", "rmsz v", "rmse ω", "rmsz ω", "p50 µs", "p95 µs", "max µs"
    );
    for r in runs {
        println!(
            "{:<8} {:>5} {:>7.1} {:>8.3} {:>8.3} {:>8.3} {:>9.3} {:>10.1} {:>5} {:>8.4} {:>7.2} {:>8.4} {:>7.2} {:>7.0} {:>7.0} {:>7.0}",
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
            r.step_time_max_us
        );
    }
}

/// Settings of [`train_job`].
#[derive(Debug, Clone, PartialEq)]
pub struct TrainJob {
    /// The log to train on (CSV, [`crate::dataset`] format).
    pub data: PathBuf,
    /// Where to write the model file.
    pub out: PathBuf,
    /// Precision of the model file.
    pub scalar: ScalarKind,
    /// Forward-model epochs (`None`: the default); see [`train_config`].
    pub epochs: Option<usize>,
    /// Seed of the split, initialisation and batch order.
    pub seed: u64,
}

/// What [`train_job`] produced.
#[derive(Debug, Clone, PartialEq)]
pub struct TrainOutcome {
    /// Transitions trained on.
    pub samples: usize,
    /// The command limits written to the file: the range of the log's
    /// commands (the networks know nothing outside it).
    pub limits: CommandLimits,
    /// Accuracy on the 20 % validation split.
    pub accuracy: ModelAccuracy,
    /// The model file written.
    pub file: PathBuf,
}

/// The range of a log's commands as limits; fails when a channel's
/// commands do not vary.
pub fn observed_limits(log: &Log) -> anyhow::Result<CommandLimits> {
    let range = |f: fn(&crate::dataset::LogRow) -> f64| {
        log.rows()
            .iter()
            .map(f)
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), x| {
                (lo.min(x), hi.max(x))
            })
    };
    let (v_min, v_max) = range(|r| r.v_cmd);
    let (omega_min, omega_max) = range(|r| r.omega_cmd);
    for (name, lo, hi) in [("v_cmd", v_min, v_max), ("omega_cmd", omega_min, omega_max)] {
        // Log values are finite (checked on reading).
        if hi <= lo {
            anyhow::bail!(
                "the log's {name} does not vary (range [{lo}, {hi}]): nothing to learn the command's effect from"
            );
        }
    }
    Ok(CommandLimits {
        v_min,
        v_max,
        omega_min,
        omega_max,
    })
}

/// Trains both channels' pairs on a user's log, prints their accuracy and
/// writes the model file.
pub fn train_job(job: &TrainJob) -> anyhow::Result<TrainOutcome> {
    eprintln!("train: reading {}", job.data.display());
    let log =
        Log::read_csv(&job.data).with_context(|| format!("reading {}", job.data.display()))?;
    let limits = observed_limits(&log)?;
    let tc = train_config(job.epochs, job.seed);
    eprintln!(
        "train: {} transitions over {:.1} s; command range v_cmd [{:.3}, {:.3}] m/s, ω_cmd [{:.3}, {:.3}] rad/s",
        log.len().saturating_sub(1),
        log.duration(),
        limits.v_min,
        limits.v_max,
        limits.omega_min,
        limits.omega_max
    );
    eprintln!(
        "train: training the four networks ({} forward + {} inverse epochs per channel)",
        tc.epochs, tc.inverse_epochs
    );
    let trained = train(&log, &tc, &print_progress)?;
    let accuracy = trained.accuracy();
    print_accuracy("train: accuracy on the validation split", &accuracy);
    let file = ModelFile::from_trained(&trained, &limits, job.scalar)?;
    if let Some(dir) = job.out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    file.save(&job.out)
        .with_context(|| format!("writing {}", job.out.display()))?;
    println!("train: wrote {}", job.out.display());
    Ok(TrainOutcome {
        samples: log.len().saturating_sub(1),
        limits,
        accuracy,
        file: job.out.clone(),
    })
}

/// Generates `samples` transitions on the named terrain preset and writes
/// them as CSV to `out`.
pub fn generate_job(terrain: &str, samples: usize, seed: u64, out: &Path) -> anyhow::Result<Log> {
    let t = Terrain::preset(terrain).with_context(|| {
        format!(
            "unknown terrain {terrain:?}; one of {}",
            Terrain::PRESETS.join(", ")
        )
    })?;
    let log = generate(
        &t,
        &GenerateConfig {
            samples,
            seed,
            ..GenerateConfig::default()
        },
    )?;
    if let Some(dir) = out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    log.write_csv(out)
        .with_context(|| format!("writing {}", out.display()))?;
    println!(
        "generate: wrote {} rows ({} transitions on the {terrain} terrain) to {}",
        log.len(),
        log.len().saturating_sub(1),
        out.display()
    );
    Ok(log)
}
