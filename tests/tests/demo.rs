//! End-to-end tests of the simulator's main job and its command-line
//! pipelines, through the library entry points the binary calls: a tiny
//! `demo` into a temporary directory (summary, CSV logs, SVG plots, report)
//! and the `generate` → `train` → model-file round trip.

use std::path::{Path, PathBuf};

use infeat_sim::dataset::{generate, GenerateConfig, Log};
use infeat_sim::demo::{generate_job, observed_limits, run_demo, train_job, DemoConfig, TrainJob};
use infeat_sim::model_file::{ModelFile, ScalarKind};
use infeat_sim::plant::Terrain;
use infeat_sim::report::{RunSummary, Summary};

/// A fresh directory under the system's temporary directory.
fn temp_dir(name: &str) -> PathBuf {
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos());
    let dir = std::env::temp_dir().join(format!("infeat-{name}-{}-{nanos}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    dir
}

fn check_svg(path: &Path) {
    let text = std::fs::read_to_string(path).expect("SVG readable");
    assert!(
        text.starts_with("<?xml") || text.starts_with("<svg"),
        "{} does not start like SVG",
        path.display()
    );
    assert!(text.contains("<svg") && text.trim_end().ends_with("</svg>"));
    assert!(text.contains("<polyline") || text.contains("<rect"));
}

#[test]
fn tiny_demo_writes_every_output() {
    let out = temp_dir("demo");
    let config = DemoConfig {
        out: out.clone(),
        samples: 3000,
        seed: 3,
        epochs: Some(3),
        models: None,
        max_steps: 400,
        repeats: 2,
        ablation: false,
    };
    let outcome = run_demo(&config).expect("demo runs");

    // summary.json: parses into the typed summary (every field, no others)
    // and as plain JSON with exactly the documented keys.
    let summary = Summary::read(out.join("summary.json")).expect("summary parses");
    assert_eq!(summary, outcome.summary);
    let names: Vec<&str> = summary.runs.iter().map(|r| r.variant.as_str()).collect();
    assert_eq!(names, ["BLR", "DNN", "BLR-DNN", "MM"]);
    for ch in [
        &summary.model_accuracy.speed,
        &summary.model_accuracy.turn_rate,
    ] {
        assert!(ch.samples >= 200);
        for p in [&ch.forward, &ch.inverse, &ch.round_trip] {
            assert!(p.p50.is_finite() && p.p50 >= 0.0);
            assert!(p.p50 <= p.p75 && p.p75 <= p.p95);
        }
    }
    for r in &summary.runs {
        check_run(r, config.max_steps);
    }
    let raw = std::fs::read_to_string(out.join("summary.json")).expect("summary readable");
    let keys = [
        "\"variant\"",
        "\"completed\"",
        "\"time_s\"",
        "\"lateral_rms_m\"",
        "\"lateral_p95_m\"",
        "\"lateral_max_m\"",
        "\"step_cost_mean\"",
        "\"cumulative_cost\"",
        "\"constraint_violations\"",
        "\"m_rmse_v\"",
        "\"m_rmsz_v\"",
        "\"m_rmse_omega\"",
        "\"m_rmsz_omega\"",
        "\"step_time_p50_us\"",
        "\"step_time_p95_us\"",
        "\"step_time_max_us\"",
    ];
    for k in keys {
        assert_eq!(raw.matches(k).count(), 4, "{k} once per variant");
    }
    assert!(raw.contains("\"model_accuracy\"") && raw.contains("\"runs\""));

    // One CSV log per variant: the header and one row per step.
    for (r, variant) in summary.runs.iter().zip(["BLR", "DNN", "BLR-DNN", "MM"]) {
        let text = std::fs::read_to_string(out.join(format!("run_{variant}.csv"))).expect("csv");
        let mut lines = text.lines();
        let header: Vec<&str> = lines.next().expect("header").split(',').collect();
        for col in [
            "t",
            "x",
            "y",
            "theta",
            "v",
            "omega",
            "v_cmd",
            "omega_cmd",
            "feature_v",
            "feature_omega",
            "lateral_error",
            "progress",
            "active",
            "active_model",
            "mode",
            "step_us",
        ] {
            assert!(header.contains(&col), "{variant}: no column {col}");
        }
        let rows: Vec<&str> = lines.collect();
        assert!(!rows.is_empty());
        assert!(rows.len() <= config.max_steps);
        assert!(rows.iter().all(|l| l.split(',').count() == header.len()));
        let last_t: f64 = rows
            .last()
            .and_then(|l| l.split(',').next())
            .and_then(|t| t.parse().ok())
            .expect("time stamp");
        assert!((last_t - r.time_s).abs() < 1e-6);
    }
    assert!(text_has(&out.join("run_MM.csv"), "posterior_BLR-DNN"));

    for svg in [
        "trajectories.svg",
        "lateral_error.svg",
        "speed.svg",
        "mm_posterior.svg",
        "multi_step.svg",
        "metrics.svg",
        "training.svg",
    ] {
        check_svg(&out.join(svg));
    }
    let report = std::fs::read_to_string(out.join("report.md")).expect("report");
    for needle in [
        "## What was run",
        "paper",
        "M-RMSE",
        "BLR-DNN",
        "Over 2 plant seeds",
    ] {
        assert!(report.contains(needle), "report lacks {needle:?}");
    }
    assert!(ModelFile::load(out.join("models.ifm")).is_ok());
    assert!(outcome.files.iter().all(|f| f.exists()));

    // The written models drive the demo again without training.
    let again = DemoConfig {
        out: out.join("reuse"),
        models: Some(out.join("models.ifm")),
        repeats: 1,
        max_steps: 60,
        ..config
    };
    let reused = run_demo(&again).expect("demo with --models");
    assert_eq!(reused.summary.runs.len(), 4);
    assert!(!out.join("reuse/training.svg").exists());
    let _ = std::fs::remove_dir_all(&out);
}

fn text_has(path: &Path, needle: &str) -> bool {
    std::fs::read_to_string(path).is_ok_and(|t| t.contains(needle))
}

fn check_run(r: &RunSummary, max_steps: usize) {
    let finite = [
        r.time_s,
        r.lateral_rms_m,
        r.lateral_p95_m,
        r.lateral_max_m,
        r.step_cost_mean,
        r.cumulative_cost,
        r.step_time_p50_us,
        r.step_time_p95_us,
        r.step_time_max_us,
    ];
    assert!(finite.iter().all(|x| x.is_finite() && *x >= 0.0), "{r:?}");
    assert!(r.time_s <= max_steps as f64 * 0.1 + 1e-9);
    assert!(r.lateral_rms_m <= r.lateral_max_m + 1e-12);
    assert!(r.lateral_p95_m <= r.lateral_max_m + 1e-12);
    assert!(r.step_time_p50_us <= r.step_time_p95_us && r.step_time_p95_us <= r.step_time_max_us);
    assert!(r.constraint_violations <= max_steps);
    // A plan is made at nearly every sample, so the multi-step errors exist.
    for m in [r.m_rmse_v, r.m_rmsz_v, r.m_rmse_omega, r.m_rmsz_omega] {
        assert!(m.is_finite() && m >= 0.0, "{r:?}");
    }
}

#[test]
fn generate_then_train_writes_a_loadable_model_file() {
    let dir = temp_dir("train");
    let csv = dir.join("log.csv");
    let log = generate_job("snow", 800, 5, &csv).expect("generate");
    assert_eq!(Log::read_csv(&csv).expect("reads back"), log);
    let header = std::fs::read_to_string(&csv).expect("csv");
    assert!(header.starts_with("t,x,y,theta,v,omega,v_cmd,omega_cmd"));

    for scalar in [ScalarKind::F32, ScalarKind::F64] {
        let out = dir.join(format!("models-{scalar:?}.ifm"));
        let outcome = train_job(&TrainJob {
            data: csv.clone(),
            out: out.clone(),
            scalar,
            epochs: Some(2),
            seed: 1,
        })
        .expect("train");
        assert_eq!(outcome.samples, 800);
        let file = ModelFile::load(&out).expect("model file loads");
        assert_eq!(file.scalar, scalar);
        let limits = observed_limits(&log).expect("limits");
        assert_eq!(outcome.limits, limits);
        let tol = if scalar == ScalarKind::F32 { 1e-6 } else { 0.0 };
        assert!((file.speed.limits.hi - limits.v_max).abs() <= tol);
        assert!((file.turn_rate.limits.lo - limits.omega_min).abs() <= tol);
        assert!(outcome.accuracy.speed.forward.p50.is_finite());
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn train_reports_bad_csv_with_its_line() {
    let dir = temp_dir("badcsv");
    let good = generate(
        &Terrain::training(),
        &GenerateConfig {
            samples: 50,
            ..GenerateConfig::default()
        },
    )
    .expect("generate");
    let path = dir.join("bad.csv");
    good.write_csv(&path).expect("write");
    let text = std::fs::read_to_string(&path).expect("read");
    let mut lines: Vec<String> = text.lines().map(str::to_owned).collect();
    // Line 4 of the file (header = line 1): a field that is not a number.
    let line4 = lines.get_mut(3).expect("the log has a fourth line");
    let mut fields: Vec<&str> = line4.split(',').collect();
    fields[4] = "fast";
    *line4 = fields.join(",");
    std::fs::write(&path, lines.join("\n") + "\n").expect("write bad");
    let err = train_job(&TrainJob {
        data: path.clone(),
        out: dir.join("never.ifm"),
        scalar: ScalarKind::F64,
        epochs: Some(1),
        seed: 1,
    })
    .expect_err("bad CSV is rejected");
    let message = format!("{err:#}");
    assert!(message.contains("line 4"), "{message}");
    assert!(message.contains("\"fast\""), "{message}");
    assert!(!dir.join("never.ifm").exists());

    // A missing column is named.
    std::fs::write(&path, "t,x,y,theta,v,omega,v_cmd\n0,0,0,0,0,0,0\n").expect("write");
    let err = train_job(&TrainJob {
        data: path,
        out: dir.join("never.ifm"),
        scalar: ScalarKind::F64,
        epochs: Some(1),
        seed: 1,
    })
    .expect_err("missing column is rejected");
    assert!(format!("{err:#}").contains("omega_cmd"));
    assert!(generate_job("mud", 10, 1, &dir.join("x.csv")).is_err());
    let _ = std::fs::remove_dir_all(&dir);
}
