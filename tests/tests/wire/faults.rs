//! `infeat-sim faults`, shortened: every scenario of the table for 25 s,
//! long enough for each fault to strike and the node to answer it. The
//! rules must hold in each, and each fault must have left its mark on the
//! node's counts (a scenario that exercised nothing would pass vacuously).

use infeat_sim::experiments::faults::{run_faults, FaultEntry, FaultsConfig, NodeCounts};

fn entry<'a>(all: &'a [FaultEntry], name: &str) -> &'a FaultEntry {
    all.iter()
        .find(|e| e.name == name)
        .unwrap_or_else(|| panic!("no scenario {name}"))
}

/// The node's own counts, which the in-process bench always has.
fn counts(e: &FaultEntry) -> NodeCounts {
    e.node
        .unwrap_or_else(|| panic!("{}: no node counts", e.name))
}

#[test]
fn every_fault_scenario_keeps_the_rules_and_strikes() {
    let out = std::env::temp_dir().join(format!("infeat-faults-{}", std::process::id()));
    let mut cfg = FaultsConfig::new(out.clone());
    cfg.max_steps = 250;
    cfg.require_completion = false;
    let report = run_faults(&cfg).expect("the table runs");
    let json = std::fs::read_to_string(out.join("faults.json")).expect("faults.json");
    assert!(json.contains("\"commands_out_of_limits\""));
    let all = &report.scenarios;
    assert!(all.len() >= 26, "{} scenarios", all.len());
    for e in all {
        assert!(
            e.broken_rules.is_empty(),
            "{}: {:?}",
            e.name,
            e.broken_rules
        );
        assert_eq!(e.panics, 0, "{}", e.name);
        assert!(e.commands >= 200, "{}: {} commands", e.name, e.commands);
    }
    assert!(report.all_rules_met);

    // Each fault struck.
    let base = entry(all, "baseline");
    assert_eq!(counts(base).frames_rejected, 0);
    assert_eq!(base.safe_stops, 0);
    for name in ["frames-dropped-1pct", "frames-dropped-10pct"] {
        assert!(entry(all, name).frames_dropped > 0, "{name}");
    }
    assert!(entry(all, "frames-dropped-10pct").frames_dropped > 20);
    for name in ["bytes-corrupted", "can-bytes-corrupted"] {
        let e = entry(all, name);
        assert!(
            e.bits_flipped > 0 && counts(e).frames_rejected > 0,
            "{name}: {e:?}"
        );
    }
    for name in ["garbage-flood", "can-garbage-flood"] {
        let e = entry(all, name);
        assert!(counts(e).frames_rejected > 500, "{name}: {e:?}");
        // The flood costs no command.
        assert_eq!(e.commands, base.commands, "{name}");
    }
    // Every fault of the estimates struck, and the node dropped the
    // duplicated, overtaken and late ones.
    for name in [
        "estimates-duplicated",
        "estimates-delayed",
        "estimates-reordered",
        "localisation-outliers",
        "localisation-nan",
        "sensor-frozen",
        "terrain-change",
        "actuator-saturation",
    ] {
        assert!(entry(all, name).faults_injected > 0, "{name}");
    }
    for name in [
        "estimates-duplicated",
        "estimates-delayed",
        "estimates-reordered",
    ] {
        let e = entry(all, name);
        assert!(counts(e).stale_states > 0, "{name}: {e:?}");
        assert!(
            counts(e).stale_states as usize <= e.faults_injected,
            "{name}"
        );
    }
    assert_eq!(counts(base).stale_states, 0);
    // The motors cut to 40 % slow the robot; the paths are other courses.
    let weak = entry(all, "actuator-saturation");
    assert!(weak.progress_m[0] < 0.8 * base.progress_m[0], "{weak:?}");
    for name in ["path-hairpin", "path-self-crossing"] {
        let e = entry(all, name);
        assert!((e.progress_m[1] - base.progress_m[1]).abs() > 1.0, "{name}");
    }
    for name in ["host-lost-1s", "can-host-lost-1s"] {
        let e = entry(all, name);
        assert_eq!(counts(e).watchdog_trips, 1, "{name}");
        let r = e.recovery_s.expect("recovered");
        assert!(r < 5.0, "{name}: {r} s");
    }
    for name in ["sensor-frozen", "localisation-nan"] {
        let e = entry(all, name);
        assert!(e.safe_stops >= 1, "{name}");
        assert!(e.recovery_s.is_some(), "{name}");
    }
    let bad_crc = entry(all, "model-upload-bad-checksum");
    let r = bad_crc.requests.as_ref().expect("requests");
    assert_eq!((r.bad_sent, r.refused, r.unchanged), (1, 1, true));
    let cut = entry(all, "model-upload-cut-off");
    let r = cut.requests.as_ref().expect("requests");
    assert_eq!((r.bad_sent, r.refused, r.unchanged), (1, 1, true));
    assert_eq!(r.good_accepted, Some(true));
    let config = entry(all, "config-out-of-range");
    let r = config.requests.as_ref().expect("requests");
    assert_eq!((r.bad_sent, r.refused, r.unchanged), (9, 9, true));
    assert_eq!(r.good_accepted, Some(true));
    let can_crc = entry(all, "can-model-upload-bad-checksum");
    let r = can_crc.requests.as_ref().expect("requests");
    assert_eq!((r.bad_sent, r.refused, r.unchanged), (1, 1, true));
    let _ = std::fs::remove_dir_all(&out);
}
