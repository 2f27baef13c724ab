//! Lap after lap: `infeat-sim laps`'s experiment and files on a short
//! closed course — MM and BLR-DNN in process, and MM on the node behind
//! TCP with the firmware's model file, one seed, two laps with a held stop
//! and a start between them — checked for the fields of `laps.json` and
//! for the stop leaving the online models and the selection untouched.

use infeat_sim::experiments::laps::{is_closed, run_laps, LapsConfig, LAP_TOLERANCE};
use infeat_sim::report::laps::write_laps;
use serde_json::Value;

/// A closed 22 m stadium: 5 m straights, half circles of 2 m radius,
/// ending on its first waypoint.
fn short_loop() -> Vec<[f64; 2]> {
    let (length, r) = (5.0, 2.0);
    let mut pts = vec![[0.0, 0.0], [length, 0.0]];
    let arc = |cx: f64, cy: f64, from: f64, pts: &mut Vec<[f64; 2]>| {
        for k in 1..=12 {
            let a = from + std::f64::consts::PI * f64::from(k) / 12.0;
            pts.push([cx + r * a.cos(), cy + r * a.sin()]);
        }
    };
    arc(length, r, -std::f64::consts::FRAC_PI_2, &mut pts);
    pts.push([0.0, 2.0 * r]);
    arc(0.0, r, std::f64::consts::FRAC_PI_2, &mut pts);
    *pts.last_mut().expect("points") = [0.0, 0.0];
    pts
}

#[test]
fn two_laps_with_a_stop_keep_the_online_models() {
    let course = short_loop();
    assert!(is_closed(&course));
    let config = LapsConfig {
        samples: 2000,
        epochs: Some(2),
        seed: 3,
        seeds: 1,
        laps: 2,
        stop_s: 10.0,
        max_steps: 600,
        course,
        node: true,
        ..LapsConfig::default()
    };
    let report = run_laps(&config).expect("laps");
    let dir = std::env::temp_dir().join(format!("infeat-laps-{}", std::process::id()));
    write_laps(&dir, &report).expect("written");
    let json: Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("laps.json")).expect("laps.json"))
            .expect("JSON");
    let md = std::fs::read_to_string(dir.join("laps.md")).expect("laps.md");
    let _ = std::fs::remove_dir_all(&dir);

    assert_eq!(json["laps"], 2);
    assert_eq!(json["stop_s"], 10.0);
    assert_eq!(json["course_closed"], true);
    assert_eq!(json["tolerance"], LAP_TOLERANCE);
    let variants = json["variants"].as_array().expect("variants");
    let names: Vec<&str> = variants
        .iter()
        .map(|v| v["variant"].as_str().expect("name"))
        .collect();
    assert_eq!(names, ["MM", "BLR-DNN", "MM"]);
    let runs_on: Vec<&str> = variants
        .iter()
        .map(|v| v["runs_on"].as_str().expect("runs_on"))
        .collect();
    assert_eq!(runs_on[..2], ["in process", "in process"]);
    assert!(runs_on[2].starts_with("TCP node"), "{}", runs_on[2]);
    for v in variants {
        let seeds = v["seeds"].as_array().expect("seeds");
        assert_eq!(seeds.len(), 1);
        let seed = &seeds[0];
        let laps = seed["laps"].as_array().expect("laps");
        assert_eq!(laps.len(), 2);
        for (i, lap) in laps.iter().enumerate() {
            assert_eq!(lap["lap"], i + 1);
            assert_eq!(lap["completed"], true, "{} lap {}", v["variant"], i + 1);
            for key in [
                "time_s",
                "lateral_rms_m",
                "lateral_max_m",
                "cumulative_cost",
            ] {
                let x = lap[key].as_f64().expect(key);
                assert!(x.is_finite() && x > 0.0, "{key} = {x}");
            }
            assert!(lap["switches"].is_u64());
            let ratio = lap["rms_ratio"].as_f64().expect("ratio");
            let rms = lap["lateral_rms_m"].as_f64().expect("rms");
            let first = laps[0]["lateral_rms_m"].as_f64().expect("rms");
            assert!((ratio - rms / first).abs() < 1e-12);
        }
        // The robot stood about where it stopped, at the start of the
        // closed course.
        assert!(laps[1]["start_offset_m"].as_f64().expect("offset") < 0.2);
        let verdict = laps
            .iter()
            .all(|l| (l["rms_ratio"].as_f64().expect("ratio") - 1.0).abs() <= LAP_TOLERANCE);
        assert_eq!(seed["met"], verdict);
        assert_eq!(
            v["met"], verdict,
            "one seed: the variant's verdict is the seed's"
        );
        assert!(seed["no_worse"].is_boolean());
        let stops = seed["stops"].as_array().expect("stops");
        assert_eq!(stops.len(), 1);
        assert_eq!(stops[0]["after_lap"], 1);
        assert_eq!(stops[0]["samples"], 100);
        assert_eq!(stops[0]["online_unchanged"], true, "{}", v["variant"]);
        assert_eq!(stops[0]["selection_unchanged"], true, "{}", v["variant"]);
        assert!(stops[0]["final_speed"].as_f64().expect("speed").abs() < 0.05);
    }
    assert!(report.stops_invariant());
    assert!(md.contains("## MM (BLR, BLR-DNN), in process") && md.contains("## BLR-DNN (BLR-DNN)"));
    assert!(md.contains("## MM (BLR, BLR-DNN), TCP node"));
    assert!(md.contains("| variant | runs on | seeds met | verdict |"));
    assert!(md.contains("| plant seed | lap 1 | lap 2 | verdict | no worse |"));
}
