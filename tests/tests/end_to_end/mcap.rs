//! rosbag2/MCAP in and out, against independent tools: a bag written by
//! `rosbags` from the simulated robot's log trains the model file its CSV
//! trains, to the bit; a run driven with that file is written as MCAP that
//! `mcap-ros2-support` and `rosbags` both decode to the values logged; and
//! that MCAP trains in turn. The bag reader's errors name what is wrong.
//!
//! The Python checks need `python3` with `mcap`, `mcap-ros2-support` and
//! `rosbags` (the test command installs them): with `CI=true` their absence
//! fails the test; elsewhere it is skipped with the reason printed.

use std::path::{Path, PathBuf};

use infeat_sim::learning::jobs::{generate_job, train_job, train_job_from, BagTopics, TrainJob};
use infeat_sim::learning::model_file::{ModelFile, ScalarKind};
use infeat_sim::report::run::run_job;
use infeat_sim::running::scenario::Scenario;
use infeat_sim::world::plant::PlantConfig;
use infeat_tests::{check_mcap, mcap_tools_missing, tool_present};

fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("infeat-mcap-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("temp dir");
    dir
}

/// Trains on `data` (a CSV, a bag directory or an `.mcap` file) for two
/// epochs with the simulated drive's one sample of latency; the model
/// file's bytes.
fn train_on(data: &Path, out: &Path) -> Vec<u8> {
    train_job(&TrainJob {
        data: data.to_path_buf(),
        out: out.to_path_buf(),
        scalar: ScalarKind::F64,
        epochs: Some(2),
        seed: 4,
        latency_samples: 1,
    })
    .unwrap_or_else(|e| panic!("training on {}: {e:#}", data.display()));
    std::fs::read(out).expect("model file")
}

/// The course of the run below: 14 m with a left turn.
const COURSE: [[f64; 2]; 6] = [
    [0.0, 0.0],
    [8.0, 0.0],
    [9.5, 0.4],
    [10.6, 1.5],
    [11.0, 3.0],
    [11.0, 6.0],
];

#[test]
fn a_rosbags_bag_trains_its_csv_model_file_and_runs_come_back_as_mcap() {
    if !tool_present(mcap_tools_missing()) {
        return;
    }
    let dir = temp_dir("roundtrip");
    // The simulated robot's log (dropouts included), then the same rows as
    // a rosbag2 written by rosbags: Twist commands in a bag directory from
    // t = 0, TwistStamped in one starting at a Unix time.
    let generated = dir.join("generated.csv");
    generate_job(&PlantConfig::default(), "training", 600, 7, &generated).expect("generates");
    let plain = dir.join("plain");
    let stamped = dir.join("stamped");
    check_mcap(&["bag".as_ref(), generated.as_os_str(), plain.as_os_str()]);
    check_mcap(&[
        "bag".as_ref(),
        generated.as_os_str(),
        stamped.as_os_str(),
        "--start-ns".as_ref(),
        "1700000000123456789".as_ref(),
        "--stamped".as_ref(),
    ]);
    // Same rows, same times to the bag's nanosecond: the same file, to the
    // bit, whichever way it is read.
    let from_csv = train_on(&plain.join("log.csv"), &dir.join("csv.ifm"));
    let from_dir = train_on(&plain.join("bag"), &dir.join("dir.ifm"));
    let from_file = train_on(&stamped.join("bag/bag.mcap"), &dir.join("file.ifm"));
    assert!(
        from_csv == from_dir,
        "the bag directory trains another file"
    );
    assert!(
        from_csv == from_file,
        "the stamped .mcap trains another file"
    );
    ModelFile::load(dir.join("dir.ifm")).expect("the model file loads");

    // A run with the bag's model file, as MCAP: what `run` writes checks
    // against its CSV, and the same drive's course and plans exactly.
    let scenario = dir.join("small.toml");
    std::fs::write(
        &scenario,
        format!(
            "name = \"small\"\nvariant = \"MM\"\nseeds = [5]\nmax_steps = 200\nterrain = \"test\"\n\
             models = \"dir.ifm\"\n[course]\nwaypoints = {COURSE:?}\n"
        ),
    )
    .expect("scenario");
    let out = dir.join("run");
    let files = run_job(&scenario, None, &out).expect("runs");
    let mcap = out.join("run_5.mcap");
    assert!(files.contains(&mcap), "{files:?}");
    let runs = Scenario::load(&scenario)
        .expect("scenario")
        .prepare()
        .expect("prepared")
        .drive_logged(&infeat::smpc::SmpcConfig::default().weights)
        .expect("drives");
    let run = &runs[0];
    let plans: Vec<serde_json::Value> = run
        .records
        .iter()
        .zip(&run.analysis.samples)
        .filter(|(r, _)| r.report.mode == infeat::controller::StepMode::Optimal)
        .filter_map(|(r, _)| {
            let poses = r.predicted_poses.as_ref()?;
            Some(serde_json::json!({
                "t_ns": (r.t * 1e9).round() as u64,
                "poses": poses.iter().map(|p| [p.x, p.y, p.theta]).collect::<Vec<_>>(),
            }))
        })
        .collect();
    assert!(plans.len() > 100, "{} plans", plans.len());
    let expect = dir.join("expect.json");
    let json = serde_json::json!({"runs": [{
        "mcap": mcap,
        "csv": out.join("run_5.csv"),
        "course": COURSE,
        "plans": plans,
    }]});
    std::fs::write(&expect, json.to_string()).expect("expect.json");
    check_mcap(&["check".as_ref(), expect.as_os_str()]);

    // And the run's MCAP is a bag `train` reads: measured odometry on
    // /odom, the commands on /cmd_vel.
    train_job_from(
        &TrainJob {
            data: mcap,
            out: dir.join("again.ifm"),
            scalar: ScalarKind::F32,
            epochs: Some(1),
            seed: 1,
            latency_samples: 0,
        },
        &BagTopics::default(),
    )
    .expect("a run's MCAP trains");
    let _ = std::fs::remove_dir_all(&dir);
}

/// The demo's MCAP file per variant (in `out`, the variants `names`):
/// `mcap-ros2-support` and `rosbags` decode it to its CSV's values, with the
/// test course and a plan per sample the SMPC planned at.
pub(crate) fn check_demo_mcaps(out: &Path, names: &[&str]) {
    for name in names {
        assert!(
            out.join(format!("run_{name}.mcap")).exists(),
            "no MCAP of {name}"
        );
    }
    if !tool_present(mcap_tools_missing()) {
        return;
    }
    let runs: Vec<serde_json::Value> = names
        .iter()
        .map(|name| {
            serde_json::json!({
                "mcap": out.join(format!("run_{name}.mcap")),
                "csv": out.join(format!("run_{name}.csv")),
                "course": infeat_sim::world::course::test_course(),
                "plans": "optimal",
            })
        })
        .collect();
    let expect = out.join("expect_mcap.json");
    std::fs::write(&expect, serde_json::json!({ "runs": runs }).to_string()).expect("expect");
    check_mcap(&["check".as_ref(), expect.as_os_str()]);
}
