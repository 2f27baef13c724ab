//! `infeat-sim compare`: the table that the runs' `summary.json` files
//! imply, and errors that name the file and the entry.

use infeat_sim::report::compare::{markdown, rows};
use infeat_sim::running::metrics::RunSummary;
use serde_json::json;

fn run(variant: &str, lateral_rms_m: f64, time_s: f64, completed: bool) -> RunSummary {
    RunSummary {
        variant: variant.into(),
        completed,
        time_s,
        lateral_rms_m,
        lateral_p95_m: 2.0 * lateral_rms_m,
        lateral_max_m: 3.0 * lateral_rms_m,
        step_cost_mean: 0.03,
        cumulative_cost: 1000.0 * lateral_rms_m,
        constraint_violations: 2,
        m_rmse_v: 0.01,
        m_rmsz_v: 0.7,
        m_rmse_omega: 0.01,
        m_rmsz_omega: 0.8,
        step_time_p50_us: 180.4,
        step_time_p95_us: 220.0,
        step_time_max_us: 900.0,
        max_command_step_v: 0.2,
        max_command_step_omega: f64::NAN,
    }
}

fn dir(name: &str, summary: serde_json::Value) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("infeat-compare-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&d).expect("dir");
    std::fs::write(d.join("summary.json"), summary.to_string()).expect("write");
    d
}

/// A demo's two runs and a HIL run with its in-process twin: four rows in
/// the files' order, each with the numbers of its summary.
#[test]
fn compare_tabulates_what_the_summaries_say() {
    let demo = dir(
        "demo",
        json!({ "runs": [run("BLR", 0.0168, 70.6, true), run("DNN", 0.0240, 61.7, false)] }),
    );
    let hil = dir(
        "hil",
        json!({
            "target": "qemu", "link": "can",
            "run": run("MM", 0.0126, 70.4, true),
            "in_process": run("MM", 0.0126, 70.4, true),
            "lateral_rms_ratio": 1.0,
        }),
    );
    let table = rows(&[demo.clone(), hil.clone()]).expect("rows");
    let labels: Vec<&str> = table.iter().map(|r| r.label.as_str()).collect();
    assert_eq!(labels, ["BLR", "DNN", "MM (run)", "MM (in_process)"]);
    // (Debug, since the NaN of a missing figure is unequal to itself.)
    assert_eq!(
        format!("{:?}", table[1].run),
        format!("{:?}", run("DNN", 0.0240, 61.7, false))
    );
    assert_eq!(table[0].dir, demo);
    let md = markdown(&table);
    let lines: Vec<&str> = md.lines().collect();
    assert_eq!(lines.len(), 2 + 4, "{md}");
    // Every field of the summaries, in the demo report's table: lap time,
    // lateral RMS / p95 / max, step cost, cumulative cost, violations,
    // M-RMSE/M-RMSZ per channel, step times, the largest command steps
    // (n/a where a figure is missing).
    let demo_label = format!("{} · BLR", demo.display());
    assert_eq!(
        lines[2],
        format!(
            "| {demo_label} | yes | 70.6 | 0.017 | 0.034 | 0.050 | 0.030 | 16.8 | 2 | 0.0100 | 0.70 | 0.0100 | 0.80 | 180 | 220 | 900 | 0.200 | n/a |"
        )
    );
    assert!(
        lines[3].contains(" · DNN | no | 61.7 | 0.024 |"),
        "{}",
        lines[3]
    );
    assert!(
        lines[4].contains(" · MM (run) | yes | 70.4 | 0.013 |"),
        "{}",
        lines[4]
    );
    assert!(
        lines[5].contains(" · MM (in_process) | yes |"),
        "{}",
        lines[5]
    );
    for d in [demo, hil] {
        let _ = std::fs::remove_dir_all(d);
    }
}

/// A missing file, a directory without runs and a malformed entry are
/// errors that say which file and which entry.
#[test]
fn compare_errors_name_the_file_and_the_entry() {
    let missing = std::env::temp_dir().join(format!("infeat-compare-none-{}", std::process::id()));
    let e = format!(
        "{:#}",
        rows(std::slice::from_ref(&missing)).expect_err("missing")
    );
    assert!(
        e.contains(&missing.join("summary.json").display().to_string()),
        "{e}"
    );

    let empty = dir("empty", json!({ "model_accuracy": {} }));
    let e = format!(
        "{:#}",
        rows(std::slice::from_ref(&empty)).expect_err("no runs")
    );
    assert!(e.contains("holds no run"), "{e}");

    let mut bad = serde_json::to_value(run("BLR", 0.01, 70.0, true)).expect("json");
    bad["lateral_rms_m"] = json!("far");
    let broken = dir(
        "broken",
        json!({ "runs": [run("BLR", 0.01, 70.0, true), bad] }),
    );
    let e = format!(
        "{:#}",
        rows(std::slice::from_ref(&broken)).expect_err("bad entry")
    );
    assert!(e.contains("`runs[1]`"), "{e}");
    for d in [empty, broken] {
        let _ = std::fs::remove_dir_all(d);
    }
}
