//! End-to-end tests of the simulator's main job and its command-line
//! pipelines, through the library entry points the binary calls: a tiny
//! `demo` into a temporary directory (summary, CSV logs, SVG plots, report)
//! and the `generate` → `train` → model-file round trip.

use std::path::{Path, PathBuf};

use infeat::blr::Forgetting;
use infeat_sim::experiments::demo::{DemoConfig, FrozenModelCheck, SpeedNoteInput, StraightSpeed};
use infeat_sim::learning::jobs::{generate_job, observed_limits, train_job, TrainJob};
use infeat_sim::learning::model_file::{ModelFile, ScalarKind};
use infeat_sim::report::demo::{ablation_note, run_demo, speed_note, terrain_contrast};
use infeat_sim::running::metrics::{RunSummary, Summary};
use infeat_sim::world::dataset::{generate, GenerateConfig, Log};
use infeat_sim::world::plant::{PlantConfig, Terrain};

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
        plant: PlantConfig::default(),
        weights: infeat::smpc::SmpcConfig::default().weights,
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
        "\"max_command_step_v\"",
        "\"max_command_step_omega\"",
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
        "switches.svg",
    ] {
        check_svg(&out.join(svg));
    }
    let report = std::fs::read_to_string(out.join("report.md")).expect("report");
    assert!(report.contains("max Δv_cmd (m/s)") && report.contains("max Δω_cmd (rad/s)"));
    for needle in [
        "## What was run",
        "paper",
        "M-RMSE",
        "BLR-DNN",
        "Over 2 plant seeds",
        "## Against pure pursuit, fair in time",
        "## Does adaptation help or hurt?",
        "training → snow",
        "## Beyond the paper: three terrains along one course",
        "## Beyond the paper: a course that saturates the commands",
    ] {
        assert!(report.contains(needle), "report lacks {needle:?}");
    }
    beyond_the_paper_follows_its_json(&out, &report);
    // The anchors: every setting of the sweep on the plant seeds, each
    // variant set against it; the adaptation checks: DNN and BLR-DNN on
    // both seeds of three scenarios.
    let anchors: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("anchors.json")).expect("anchors"))
            .expect("anchors parse");
    assert_eq!(anchors["sweep"].as_array().map(Vec::len), Some(36));
    assert!(anchors["sweep"]
        .as_array()
        .into_iter()
        .flatten()
        .all(|s| s["laps"] == 2));
    assert_eq!(anchors["comparisons"].as_array().map(Vec::len), Some(4));
    let checks: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(out.join("adaptation.json")).expect("adaptation"),
    )
    .expect("adaptation parses");
    let checks = checks.as_array().expect("a list");
    assert_eq!(checks.len(), 3);
    for c in checks {
        assert_eq!(c["dnn"].as_array().map(Vec::len), Some(2), "{c}");
        assert_eq!(c["blr_dnn"].as_array().map(Vec::len), Some(2), "{c}");
    }
    assert!(ModelFile::load(out.join("models.ifm")).is_ok());
    assert!(outcome.files.iter().all(|f| f.exists()));
    super::mcap::check_demo_mcaps(&out, &names);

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

/// The stages beyond the paper: their JSON holds every seed's runs, and
/// the report's figures are the ones the JSON implies.
fn beyond_the_paper_follows_its_json(out: &Path, report: &str) {
    let read = |name: &str| -> serde_json::Value {
        serde_json::from_str(&std::fs::read_to_string(out.join(name)).expect(name)).expect(name)
    };
    let terrains = read("terrains.json");
    let names: Vec<&str> = terrains["candidates"]
        .as_array()
        .expect("candidates")
        .iter()
        .filter_map(|c| c.as_str())
        .collect();
    assert_eq!(
        names.len(),
        4,
        "identity and three terrain pairs: {names:?}"
    );
    let seeds = terrains["seeds"].as_array().expect("seeds");
    assert_eq!(seeds.len(), 2);
    let mut carried = 0;
    for seed in seeds {
        assert_eq!(seed["summaries"].as_array().map(Vec::len), Some(4));
        for key in ["switches", "paper_switches"] {
            for sw in seed[key].as_array().expect("switches") {
                for end in ["from", "to"] {
                    let n = sw[end].as_str().expect("a name");
                    assert!(names.contains(&n), "{key}: {n} is no candidate");
                }
                assert!(sw["dip"].as_f64().is_some(), "a dip: {sw}");
            }
        }
        carried += seed["switches"].as_array().map_or(0, Vec::len);
        // One response per terrain change the robot reached.
        assert!(seed["changes"].as_array().map_or(0, Vec::len) <= 2);
    }
    let row = report
        .lines()
        .find(|l| l.starts_with("| MM-T | carried |"))
        .expect("the handover table's carried row");
    assert_eq!(
        row.split('|').nth(3).map(str::trim),
        Some(carried.to_string().as_str()),
        "{row}"
    );

    let saturation = read("saturation.json");
    let runs = saturation.as_array().expect("runs");
    assert_eq!(runs.len(), 2 * 2 * 2, "two variants, two bounds, two seeds");
    for r in runs {
        for share in ["at_limit", "unreached"] {
            for x in r["saturation"][share].as_array().expect("shares") {
                let x = x.as_f64().expect("a share");
                assert!((0.0..=1.0).contains(&x), "{share}: {x}");
            }
        }
    }
    let mean_cost = |variant: &str, aware: bool| {
        let sel: Vec<f64> = runs
            .iter()
            .filter(|r| r["variant"] == variant && r["command_aware"] == aware)
            .filter_map(|r| r["summary"]["cumulative_cost"].as_f64())
            .collect();
        sel.iter().sum::<f64>() / sel.len() as f64
    };
    let ratio = mean_cost("BLR-DNN", false) / mean_cost("BLR-DNN", true);
    let line = format!("cumulative cost {ratio:.2}× those with them");
    assert!(report.contains(&line), "report lacks {line:?}");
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
    // Command steps: a change between two samples, within the command range
    // (the demo's limits are v_cmd ∈ [−0.5, 1.6] m/s, ω_cmd ∈ [−1.2, 1.2] rad/s).
    assert!((0.0..=2.1 + 1e-9).contains(&r.max_command_step_v), "{r:?}");
    assert!(
        (0.0..=2.4 + 1e-9).contains(&r.max_command_step_omega),
        "{r:?}"
    );
    // A plan is made at nearly every sample, so the multi-step errors exist.
    for m in [r.m_rmse_v, r.m_rmsz_v, r.m_rmse_omega, r.m_rmsz_omega] {
        assert!(m.is_finite() && m >= 0.0, "{r:?}");
    }
}

#[test]
fn generate_then_train_writes_a_loadable_model_file() {
    let dir = temp_dir("train");
    let csv = dir.join("log.csv");
    let log = generate_job(&PlantConfig::default(), "snow", 800, 5, &csv).expect("generate");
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
            latency_samples: 0,
        })
        .expect("train");
        assert_eq!(outcome.samples, 800);
        let file = ModelFile::load(&out).expect("model file loads");
        assert_eq!(file.scalar, scalar);
        let limits = observed_limits(&log).expect("limits");
        assert_eq!(outcome.limits, limits);
        let tol = if scalar == ScalarKind::F32 { 1e-6 } else { 0.0 };
        assert!((file.speed.limits.hi - limits[0].hi).abs() <= tol);
        assert!((file.turn_rate.limits.lo - limits[1].lo).abs() <= tol);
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
        latency_samples: 0,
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
        latency_samples: 0,
    })
    .expect_err("missing column is rejected");
    assert!(format!("{err:#}").contains("omega_cmd"));
    assert!(generate_job(&PlantConfig::default(), "mud", 10, 1, &dir.join("x.csv")).is_err());
    let _ = std::fs::remove_dir_all(&dir);
}

fn straight(
    variant: &str,
    mean: f64,
    max: f64,
    command_at_limit: f64,
    m_rmse_v: f64,
) -> StraightSpeed {
    StraightSpeed {
        variant: variant.into(),
        mean,
        max,
        command_at_limit,
        m_rmse_v,
    }
}

/// The speed note states what the numbers say: fed the numbers of a run in
/// which DNN's frozen model under-predicts the test terrain and DNN
/// overspeeds with its command at the limit, and the numbers of a run in
/// which nothing overspeeds and the frozen model is right, the claims flip.
#[test]
fn speed_note_follows_the_numbers() {
    let overspeed = SpeedNoteInput {
        reference: 1.2,
        overspeed_tolerance: 0.05,
        agreement_tolerance: 0.1,
        runs: vec![
            straight("BLR", 1.20, 1.48, 0.1, 0.054),
            straight("DNN", 1.47, 1.50, 0.99, 0.503),
            straight("BLR-DNN", 1.21, 1.25, 0.1, 0.032),
            straight("MM", 1.20, 1.24, 0.1, 0.033),
        ],
        frozen: Some(FrozenModelCheck {
            speed: 1.47,
            command: 1.6,
            feature: -0.25,
            frozen_prediction: -0.24,
            training_truth: -0.31,
            test_truth: 0.13,
        }),
        adapted: vec![("BLR".into(), 0.02), ("BLR-DNN".into(), 0.10)],
    };
    let a = speed_note(&overspeed);
    for claim in [
        "Fastest on the straights: DNN (1.47 m/s, +22 %",
        "Overspeeding by more than 5 % on average: DNN +22 %.",
        "though not on average: BLR +23 %.",
        "under-predicts the test terrain's acceleration there by 0.37 m/s²",
        "expects a deceleration where the test terrain accelerates",
        "at its limit for 99 % of its straight samples",
        "consistent with DNN's overspeed",
        "DNN has the largest M-RMSE v",
        "BLR's adapted online model predicts +0.02 m/s² at the same point: closer",
        "BLR-DNN's adapted online model predicts +0.10 m/s² at the same point: closer",
    ] {
        assert!(a.contains(claim), "missing {claim:?} in:\n{a}");
    }
    assert!(!a.contains("No variant's mean speed exceeds"), "{a}");

    let calm = SpeedNoteInput {
        runs: vec![
            straight("BLR", 1.22, 1.25, 0.2, 0.061),
            straight("DNN", 1.15, 1.19, 0.1, 0.030),
            straight("BLR-DNN", 1.18, 1.22, 0.1, 0.028),
            straight("MM", 1.19, 1.23, 0.1, 0.029),
        ],
        frozen: Some(FrozenModelCheck {
            speed: 1.15,
            command: 1.6,
            feature: 0.2,
            frozen_prediction: 0.15,
            training_truth: -0.1,
            test_truth: 0.13,
        }),
        adapted: vec![("BLR".into(), 0.30), ("BLR-DNN".into(), 0.14)],
        ..overspeed.clone()
    };
    let b = speed_note(&calm);
    for claim in [
        "Fastest on the straights: BLR (1.22 m/s, +2 %",
        "No variant's mean speed exceeds the reference by more than 5 %.",
        "No peak exceeds it by that much either.",
        "The frozen model agrees with the test terrain there (within 0.1 m/s²)",
        "DNN's M-RMSE v (0.0300 m/s) is not the largest: BLR has 0.0610 m/s.",
        "BLR's adapted online model predicts +0.30 m/s² at the same point: no closer",
        "BLR-DNN's adapted online model predicts +0.14 m/s² at the same point: closer",
    ] {
        assert!(b.contains(claim), "missing {claim:?} in:\n{b}");
    }
    for absent in [
        "Overspeeding",
        "under-predicts",
        "expects a deceleration",
        "consistent with DNN's overspeed",
        "DNN has the largest M-RMSE v",
    ] {
        assert!(
            !b.contains(absent),
            "{absent:?} should not be claimed:\n{b}"
        );
    }

    // Under-prediction without overspeed is said as such.
    let slow_dnn = SpeedNoteInput {
        runs: vec![
            straight("BLR", 1.20, 1.24, 0.1, 0.054),
            straight("DNN", 1.22, 1.25, 0.9, 0.2),
        ],
        adapted: Vec::new(),
        ..overspeed.clone()
    };
    let c = speed_note(&slow_dnn);
    assert!(
        c.contains("Yet DNN does not overspeed by more than 5 % on average"),
        "{c}"
    );
    assert!(!c.contains("consistent with DNN's overspeed"), "{c}");

    // Without DNN there is no model check at all.
    let no_dnn = SpeedNoteInput {
        runs: vec![straight("BLR", 1.20, 1.24, 0.1, 0.054)],
        frozen: None,
        adapted: Vec::new(),
        ..overspeed
    };
    let d = speed_note(&no_dnn);
    assert!(
        d.contains("Fastest on the straights: BLR") && !d.contains("frozen"),
        "{d}"
    );
}

/// The ablation note's memories and catch-up time come from the sample
/// count and the forgetting, its verdict from the table.
#[test]
fn ablation_note_follows_the_numbers() {
    let run = |variant: &str, cumulative_cost: f64| RunSummary {
        variant: variant.into(),
        completed: true,
        time_s: 70.0,
        lateral_rms_m: 0.02,
        lateral_p95_m: 0.04,
        lateral_max_m: 0.06,
        step_cost_mean: cumulative_cost / 700.0,
        cumulative_cost,
        constraint_violations: 0,
        m_rmse_v: 0.05,
        m_rmsz_v: 1.0,
        m_rmse_omega: 0.02,
        m_rmsz_omega: 1.0,
        step_time_p50_us: 200.0,
        step_time_p95_us: 400.0,
        step_time_max_us: 900.0,
        max_command_step_v: 0.5,
        max_command_step_omega: 0.1,
    };
    let tempered = [run("BLR", 40.0), run("BLR-DNN", 30.0)];
    let batch = [run("BLR", 80.0), run("BLR-DNN", 20.0)];
    let a = ablation_note(&tempered, &batch, 25_042, Forgetting::default());
    assert!(a.contains("all 25042 training samples"), "{a}");
    // ln(25 042 · 0.01) / 0.01 ≈ 552 samples.
    assert!(a.contains("some 552 samples (55 s at 10 Hz)"), "{a}");
    assert!(
        a.contains("about 100 samples for the weights, 200 for the noise"),
        "{a}"
    );
    assert!(
        a.contains("lower cumulative cost for 1 of 2 variants (BLR -50 %)"),
        "{a}"
    );
    let b = ablation_note(&batch, &tempered, 60, Forgetting::default());
    assert!(
        b.contains("60 training samples are no more than the forgetting's memory"),
        "{b}"
    );
    assert!(
        b.contains("lower cumulative cost for 1 of 2 variants (BLR-DNN -33 %)"),
        "{b}"
    );
    let c = ablation_note(&tempered, &batch, 25_042, Forgetting::none());
    assert!(c.contains("without forgetting"), "{c}");
}

/// The caveat's terrain comparison lists what differs, with the numbers.
#[test]
fn terrain_contrast_follows_the_parameters() {
    let t = terrain_contrast(&Terrain::training(), &Terrain::test());
    assert!(t.contains("more speed gain: 1 → 1.25"), "{t}");
    assert!(
        t.contains("less rolling resistance (Coulomb): 0.25 → 0.12"),
        "{t}"
    );
    assert!(
        t.contains("more skid resistance to turning (Coulomb): 0.3 → 0.6"),
        "{t}"
    );
    let same = terrain_contrast(&Terrain::training(), &Terrain::training());
    assert!(same.starts_with("no difference"), "{same}");
    let snow = terrain_contrast(&Terrain::training(), &Terrain::snow());
    assert!(snow.contains("less speed gain: 1 → 0.7"), "{snow}");
}
