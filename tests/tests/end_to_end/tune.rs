//! `infeat-sim tune` and `run` on a small scenario: the search improves its
//! objective over the default weights, its figures are reproducible, and
//! the files it writes are read back by `--weights`.

use std::path::Path;

use infeat_sim::experiments::tune::{front, tune, weights_of, TuneConfig};
use infeat_sim::running::scenario::{Scenario, WeightsFile};
use infeat_sim::world::plant::PlantConfig;

/// A 14 m L-shaped course, the identity pair (BLR), one seed, models from a
/// small training run.
const SCENARIO: &str = r#"
name = "small"
variant = "BLR"
seeds = [5]
max_steps = 400
terrain = "test"

[course]
waypoints = [[0.0, 0.0], [8.0, 0.0], [9.5, 0.4], [10.6, 1.5], [11.0, 3.0], [11.0, 6.0]]

[training]
samples = 3000
epochs = 3
seed = 2
"#;

#[test]
fn a_short_tune_beats_the_defaults_and_its_weights_reproduce_it() {
    let scenario = Scenario::from_toml_str(SCENARIO, Path::new(".")).expect("scenario");
    let prepared = scenario.prepare().expect("prepared");
    let config = TuneConfig {
        generations: 3,
        population: 6,
        ..TuneConfig::default()
    };
    let outcome = tune(&prepared, &config).expect("tunes");
    assert_eq!(outcome.evaluations.len(), 1 + 3 * 6);
    assert_eq!(
        outcome.default.weights,
        infeat::smpc::SmpcConfig::default().weights
    );
    eprintln!(
        "defaults: objective {:.5} (lateral RMS {:.4} m, {:.1} s); best: {:.5} ({:.4} m, {:.1} s), factors {:?}",
        outcome.default.objective,
        outcome.default.lateral_rms_m,
        outcome.default.time_s,
        outcome.best.objective,
        outcome.best.lateral_rms_m,
        outcome.best.time_s,
        outcome.best.log_factors
    );
    assert!(outcome.default.completed == 1, "{:?}", outcome.default);
    assert!(
        outcome.best.objective < outcome.default.objective,
        "no improvement: {} against {}",
        outcome.best.objective,
        outcome.default.objective
    );
    // The search stays within its bounds and the best is one it evaluated.
    for e in outcome.evaluations.iter().filter(|e| e.generation > 0) {
        assert!(e
            .log_factors
            .iter()
            .all(|x| x.abs() <= infeat_sim::experiments::tune::LOG_BOUND));
        assert_eq!(e.weights, weights_of(&e.log_factors));
    }
    assert!(outcome.evaluations.contains(&outcome.best));
    // The front: completed, sorted by lap time, none dominated.
    let f = front(&outcome.evaluations);
    assert!(!f.is_empty());
    assert!(f
        .windows(2)
        .all(|w| w[0].time_s <= w[1].time_s && w[0].lateral_rms_m > w[1].lateral_rms_m));
    // Driving the best weights again gives the same figures (common random
    // numbers: the objective is a function of the weights).
    let again = prepared.drive(&outcome.best.weights).expect("drives");
    assert_eq!(again[0].lateral_rms_m, outcome.best.lateral_rms_m);
    // The weights file round-trips.
    let dir = std::env::temp_dir().join(format!("infeat-tune-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("dir");
    let path = dir.join("weights.toml");
    std::fs::write(
        &path,
        WeightsFile::to_toml(&outcome.best.weights).expect("toml"),
    )
    .expect("write");
    assert_eq!(
        WeightsFile::load(&path).expect("reads"),
        outcome.best.weights
    );
    std::fs::write(&path, "[weights]\ncontouring = -1.0\n").expect("write");
    assert!(WeightsFile::load(&path).is_err());
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn scenario_errors_name_what_is_wrong() {
    let base = Path::new(".");
    let cases = [
        (
            "variant = \"PID\"\nseeds = [1]\n[course]\npreset = \"test\"\n",
            "PID",
        ),
        (
            "variant = \"BLR\"\nseeds = []\n[course]\npreset = \"test\"\n",
            "seeds",
        ),
        (
            "variant = \"BLR\"\nseeds = [1]\nspeed = 3\n[course]\npreset = \"test\"\n",
            "speed",
        ),
        (
            "variant = \"BLR\"\nseeds = [1]\n[course]\npreset = \"test\"\n[controller]\nfeature_bounds = \"none\"\n",
            "feature_bounds",
        ),
        (
            "variant = \"BLR\"\nseeds = [1]\n[course]\npreset = \"test\"\n[controller]\nswitch_handover = \"drop\"\n",
            "switch_handover",
        ),
        (
            "variant = \"BLR\"\nseeds = [1]\n[course]\npreset = \"test\"\n[controller.speed_profile]\nv_max = -1.0\na_lat_max = 1.0\ndecel = 1.0\n",
            "speed_profile",
        ),
    ];
    for (text, needle) in cases {
        let e = format!("{:#}", Scenario::from_toml_str(text, base).expect_err(text));
        assert!(e.contains(needle), "{text:?}: {e}");
    }
    let two = Scenario::from_toml_str(
        "variant = \"BLR\"\nseeds = [1]\n[course]\npreset = \"test\"\nwaypoints = [[0.0, 0.0]]\n",
        base,
    )
    .expect("parses");
    assert!(format!("{:#}", two.course_points().expect_err("two sources")).contains("exactly one"));
    let missing = Scenario::from_toml_str(
        "variant = \"BLR\"\nseeds = [1]\n[course]\ncsv = \"no-such-course.csv\"\n",
        base,
    )
    .expect("parses");
    assert!(
        format!("{:#}", missing.course_points().expect_err("no file"))
            .contains("no-such-course.csv")
    );
    let terrain = Scenario::from_toml_str(
        "variant = \"BLR\"\nseeds = [1]\nterrain = \"mud\"\n[course]\npreset = \"test\"\n",
        base,
    )
    .expect("parses");
    assert!(format!("{:#}", terrain.prepare().expect_err("no such terrain")).contains("mud"));
}

/// `run --scenario` from a file writes the demo's outputs for it: the
/// summary, one CSV log per seed and the three plots, whose figures are
/// those of driving the prepared scenario directly.
#[test]
fn run_writes_the_summary_logs_and_plots_of_a_scenario_file() {
    let dir = std::env::temp_dir().join(format!("infeat-run-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("dir");
    let file = dir.join("small.toml");
    std::fs::write(&file, SCENARIO.replace("seeds = [5]", "seeds = [5, 6]")).expect("write");
    let out = dir.join("out");
    let files = infeat_sim::report::run::run_job(&file, None, &out).expect("runs");
    for name in [
        "summary.json",
        "run_5.csv",
        "run_6.csv",
        "trajectories.svg",
        "lateral_error.svg",
        "speed.svg",
    ] {
        assert!(files.contains(&out.join(name)), "{name} not reported");
        assert!(out.join(name).exists(), "{name} not written");
    }
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).expect("read"))
            .expect("parses");
    assert_eq!(summary["scenario"], "small");
    let runs = summary["runs"].as_array().expect("runs");
    assert_eq!(runs.len(), 2);
    let scenario = Scenario::load(&file).expect("scenario");
    let direct = scenario
        .prepare()
        .expect("prepared")
        .drive(&infeat::smpc::SmpcConfig::default().weights)
        .expect("drives");
    for (json, run) in runs.iter().zip(&direct) {
        assert_eq!(json["lateral_rms_m"].as_f64(), Some(run.lateral_rms_m));
        assert_eq!(json["completed"].as_bool(), Some(run.completed));
    }
    let csv = std::fs::read_to_string(out.join("run_5.csv")).expect("csv");
    assert!(
        csv.starts_with("t,x,y,theta,v,omega"),
        "{}",
        &csv[..80.min(csv.len())]
    );
    assert!(csv.lines().count() > 100);
    for svg in ["trajectories.svg", "lateral_error.svg", "speed.svg"] {
        let text = std::fs::read_to_string(out.join(svg)).expect("svg");
        assert!(
            text.contains("<svg") && text.contains("BLR seed 6"),
            "{svg}"
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// Every scenario the repository ships parses (its controller settings
/// checked on loading) and names a course; the plant files beside them (a
/// `[vehicle]` table) parse as plant files.
#[test]
fn the_shipped_scenarios_parse() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios");
    let (mut seen, mut plants) = (0, 0);
    for entry in std::fs::read_dir(&dir).expect("scenarios/") {
        let path = entry.expect("entry").path();
        if path.extension().is_some_and(|e| e == "toml") {
            let text = std::fs::read_to_string(&path).expect("reads");
            if text.lines().any(|l| l.trim() == "[vehicle]") {
                PlantConfig::load(&path).unwrap_or_else(|e| panic!("{}: {e:#}", path.display()));
                plants += 1;
                continue;
            }
            let s = Scenario::load(&path).unwrap_or_else(|e| panic!("{}: {e:#}", path.display()));
            assert!(s.course_points().expect("course").len() > 10);
            seen += 1;
        }
    }
    assert!(
        seen >= 3 && plants >= 1,
        "only {seen} scenarios and {plants} plant files found in {}",
        dir.display()
    );
}
