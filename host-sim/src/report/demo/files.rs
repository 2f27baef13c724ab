//! Writes the demo's results into its output directory: the model file,
//! a CSV log and an MCAP file per variant, the SVG plots, `summary.json`, the stages' JSON
//! files and `report.md`; then prints the comparison and where the files
//! went.

use std::path::PathBuf;

use anyhow::Context;

use crate::experiments::demo::{run_stages, DemoConfig, DemoResults, VariantRun};
use crate::report::mcap::write_run_mcap;
use crate::report::{
    lateral_svg, metrics_svg, multi_step_svg, posterior_svg, report_markdown, speed_svg,
    training_svg, trajectories_svg, write_run_csv, PlotRun, ReportInput,
};
use crate::running::closed_loop::Variant;
use crate::running::metrics::{RunSummary, Summary};

use super::beyond::beyond;
use super::notes::notes;
use super::sections::{adaptation_section, anchor_section};
use super::selection::{selection_report, selection_section};
use super::setup::setup_lines;
use crate::experiments::demo::selection::mm_against_candidates;

/// What the demo wrote.
#[derive(Debug, Clone)]
pub struct DemoOutcome {
    /// The contents of `summary.json`.
    pub summary: Summary,
    /// Every file written.
    pub files: Vec<PathBuf>,
    /// Wall time of the whole demo, s.
    pub wall_s: f64,
}

/// `infeat-sim demo`: runs every stage ([`run_stages`]) and [`write()`]s
/// the results into `config.out`, which is created first, so that a
/// directory that cannot be written fails before the stages run.
pub fn run_demo(config: &DemoConfig) -> anyhow::Result<DemoOutcome> {
    create_out(config)?;
    let results = run_stages(config)?;
    write(&results, config)
}

fn create_out(config: &DemoConfig) -> anyhow::Result<()> {
    let out = &config.out;
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))
}

/// Writes the files of `results` into `config.out` (see the [module
/// docs](self)) and prints the comparison table and where they went.
pub fn write(results: &DemoResults, config: &DemoConfig) -> anyhow::Result<DemoOutcome> {
    create_out(config)?;
    let out = &config.out;
    let mut files = Vec::new();
    let models_path = out.join("models.ifm");
    results
        .networks
        .file
        .save(&models_path)
        .with_context(|| format!("writing {}", models_path.display()))?;
    files.push(models_path);

    let runs = &results.variants.runs;
    let smpc = &results.smpc;
    let history = &results.networks.history;
    let accuracy = results.networks.accuracy;
    for VariantRun {
        variant: v,
        records,
        candidates: names,
        analysis,
    } in runs
    {
        let p = out.join(format!("run_{}.csv", v.name()));
        write_run_csv(&p, records, analysis, names)?;
        files.push(p);
        let p = out.join(format!("run_{}.mcap", v.name()));
        let run = PlotRun {
            variant: v.name(),
            records,
            analysis,
            candidates: names,
        };
        write_run_mcap(&p, &run, &results.course)?;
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
    let threshold = infeat::node::preset::selection::<f64, 2>().threshold;
    let mut svgs: Vec<(&str, String, &str)> = vec![
        (
            "trajectories.svg",
            trajectories_svg(&plot_runs, &results.course),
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
            training_svg(history),
            "training and validation loss per epoch of the four networks",
        ));
    }
    let beyond = beyond(&results.terrains, &results.saturation)?;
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
    for VariantRun { variant: v, .. } in runs {
        file_notes.push((
            format!("run_{}.csv", v.name()),
            format!("per-step log of {} (true and measured state, command, features, errors, active model, mode, step time)", v.name()),
        ));
        file_notes.push((
            format!("run_{}.mcap", v.name()),
            format!("{} as ROS 2 messages (odometry, commands, course, plans, status) for Foxglove, PlotJuggler or `train --data`", v.name()),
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
    let total_s = results.timings.started.elapsed().as_secs_f64();
    let mut sections = vec![
        (
            "Against pure pursuit, fair in time".to_owned(),
            anchor_section(&results.anchor),
        ),
        (
            "Does adaptation help or hurt?".to_owned(),
            adaptation_section(&results.checks),
        ),
    ];
    let selection = selection_report(
        &results.terrains.three,
        mm_against_candidates(&results.variants.per_seed),
    );
    sections.push((
        "Does the selection pick the pair that predicts best?".to_owned(),
        selection_section(&results.terrains.three, &selection),
    ));
    sections.extend(beyond.sections);
    for (name, value) in [
        ("anchors.json", serde_json::to_value(&results.anchor)?),
        ("adaptation.json", serde_json::to_value(&results.checks)?),
        ("selection.json", serde_json::to_value(&selection)?),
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
    file_notes.push((
        "selection.json".into(),
        "the selection's verdicts: the three-terrain run's over the seeds (per seed in terrains.json) and MM against its better candidate".into(),
    ));
    file_notes.extend(beyond.json_notes);
    let report = report_markdown(&ReportInput {
        sections,
        setup: setup_lines(results, config, total_s),
        held_out: &accuracy,
        validation: results.networks.validation.as_ref(),
        runs: &summaries,
        mm_learned_share: mm_share,
        per_seed: &results.variants.per_seed,
        notes: notes(results, config),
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

/// The comparison table on standard output.
fn print_comparison(runs: &[RunSummary]) {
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
