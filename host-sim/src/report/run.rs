//! The outputs of `infeat-sim run`: a scenario's runs as the demo writes
//! its own, a summary, a CSV log and an MCAP file per seed, the plots and a
//! table.

/// `infeat-sim run --scenario FILE [--weights W] --out DIR`: drives every
/// seed and writes, as the demo does for its runs, `DIR/summary.json`
/// (`{"scenario", "runs": [...]}`, the demo's run fields), one CSV log per
/// seed (`run_SEED.csv`, the demo's columns) and the same run as ROS 2
/// messages (`run_SEED.mcap`, [`crate::report::mcap`]), `trajectories.svg`,
/// `lateral_error.svg` and `speed.svg` (every seed), and prints the table.
/// Returns the files written.
pub fn run_job(
    scenario: &std::path::Path,
    weights: Option<&std::path::Path>,
    out: &std::path::Path,
) -> anyhow::Result<Vec<std::path::PathBuf>> {
    use crate::report::{lateral_svg, speed_svg, trajectories_svg, write_run_csv, PlotRun};
    use anyhow::Context;
    let s = crate::running::scenario::Scenario::load(scenario)?;
    let weights = crate::running::scenario::WeightsFile::load_or_default(weights)?;
    eprintln!(
        "run: preparing {} ({}, {} seeds)",
        s.name,
        s.variant,
        s.seeds.len()
    );
    let prepared = s.prepare()?;
    let runs = prepared.drive_logged(&weights)?;
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let mut files = Vec::new();
    let summaries: Vec<crate::running::metrics::RunSummary> =
        runs.iter().map(|r| r.analysis.summary.clone()).collect();
    let path = out.join("summary.json");
    let json = serde_json::json!({ "scenario": s.name, "runs": summaries });
    std::fs::write(&path, serde_json::to_string_pretty(&json)?)
        .with_context(|| format!("writing {}", path.display()))?;
    files.push(path);
    let course = s.course_points()?;
    for r in &runs {
        let p = out.join(format!("run_{}.csv", r.seed));
        write_run_csv(&p, &r.records, &r.analysis, &r.candidates)?;
        files.push(p);
        let p = out.join(format!("run_{}.mcap", r.seed));
        let run = PlotRun {
            variant: &s.variant,
            records: &r.records,
            analysis: &r.analysis,
            candidates: &r.candidates,
        };
        crate::report::mcap::write_run_mcap(&p, &run, &course)?;
        files.push(p);
    }
    let labels: Vec<String> = runs
        .iter()
        .map(|r| format!("{} seed {}", s.variant, r.seed))
        .collect();
    let plots: Vec<PlotRun<'_>> = runs
        .iter()
        .zip(&labels)
        .map(|(r, label)| PlotRun {
            variant: label,
            records: &r.records,
            analysis: &r.analysis,
            candidates: &r.candidates,
        })
        .collect();
    let lateral_limit = infeat::smpc::SmpcConfig::<f64>::default().limits.lateral;
    for (name, svg) in [
        ("trajectories.svg", trajectories_svg(&plots, &course)),
        ("lateral_error.svg", lateral_svg(&plots, lateral_limit)),
        ("speed.svg", speed_svg(&plots)),
    ] {
        let p = out.join(name);
        std::fs::write(&p, svg).with_context(|| format!("writing {}", p.display()))?;
        files.push(p);
    }
    let rows: Vec<(String, &crate::running::metrics::RunSummary)> = runs
        .iter()
        .map(|r| (r.seed.to_string(), &r.analysis.summary))
        .collect();
    print!("{}", crate::report::labelled_table("seed", &rows));
    println!("run: wrote {} files to {}", files.len(), out.display());
    Ok(files)
}
