//! Hardware in the loop, short: the test course's first 15 s driven in
//! lockstep by a node over the serial protocol — behind TCP on the host,
//! and the firmware in QEMU — and checked against the same node in-process.
//!
//! The fault bench against the firmware in QEMU runs here too, shortened.
//!
//! The QEMU run needs `qemu-system-arm` and the `thumbv7em-none-eabihf`
//! target: with `CI=true` their absence fails the test; elsewhere it is
//! skipped with the reason printed.

use std::net::TcpListener;
use std::process::Command;

use infeat_sim::wire::hil::{run_hil, HilConfig, HilSummary, Target};

pub(crate) const STEPS: usize = 150;

pub(crate) fn out_dir(name: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("infeat-hil-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

/// The run agrees with the in-process run of the same node code: the
/// bound is 5 % on lateral RMS; the same f32 code on the same inputs gives
/// the same commands, so the runs are expected to be equal.
pub(crate) fn assert_agrees(s: &HilSummary) {
    assert!(s.run.time_s >= 14.0, "drove {} s", s.run.time_s);
    assert!(s.run.lateral_rms_m.is_finite() && s.run.lateral_rms_m > 0.0);
    assert!(
        (s.lateral_rms_ratio - 1.0).abs() <= 0.05,
        "lateral RMS {} against {} in-process",
        s.run.lateral_rms_m,
        s.in_process.lateral_rms_m
    );
    assert_eq!(s.run.constraint_violations, 0);
    // CAN carries the command rounded to the nearest 0.001 m/s
    // (docs/infeat.dbc): two commands a full step apart can arrive one
    // quantum further apart. Serial carries the `f32` itself.
    let quantum = if s.link == "can" { 0.001 } else { 0.0 };
    assert!(
        s.run.max_command_step_v <= 0.2 + quantum + 1e-6,
        "command step {} on {}",
        s.run.max_command_step_v,
        s.link
    );
}

#[test]
fn a_node_behind_tcp_drives_the_course_as_in_process() {
    let listener = TcpListener::bind("127.0.0.1:0").expect("bind");
    let addr = listener.local_addr().expect("address");
    let server = std::thread::spawn(move || {
        infeat_sim::wire::node_server::serve_on(listener, None, Some(1))
    });
    let out = out_dir("tcp");
    let mut cfg = HilConfig::new(Target::Tcp(addr.to_string()), out.clone());
    cfg.max_steps = STEPS;
    let s = run_hil(&cfg).expect("HIL over TCP");
    assert_agrees(&s);
    assert!(s.firmware.is_none());
    assert!(out.join("summary.json").exists());
    server.join().expect("server thread").expect("server");
}

/// A drive with no latency, a host that applies each command at once and
/// tells the node a latency of 0 (the HIL drive tells it the plant's):
/// the node behind TCP tracks as the in-process controller set the same
/// way, within 2 % of its lateral RMS (the full course, 5 seeds, in the
/// change's record: within 0.3 %).
#[test]
fn a_node_told_no_latency_tracks_as_the_controller_in_process() {
    use infeat::model_file::ModelFile;
    use infeat::smpc::SmpcConfig;
    use infeat_sim::running::closed_loop::{run, RunConfig};
    use infeat_sim::running::metrics::analyse;
    use infeat_sim::world::course::test_course;

    let mut plant = infeat_sim::world::plant::PlantConfig::default();
    plant.vehicle.latency_samples = 0;
    let listener = TcpListener::bind("127.0.0.1:0").expect("bind");
    let addr = listener.local_addr().expect("address");
    let server = std::thread::spawn(move || {
        infeat_sim::wire::node_server::serve_on(listener, None, Some(1))
    });
    let mut cfg = HilConfig::new(Target::Tcp(addr.to_string()), out_dir("latency-0"));
    cfg.max_steps = STEPS;
    cfg.plant = plant.clone();
    let s = run_hil(&cfg).expect("HIL over TCP");
    server.join().expect("server thread").expect("server");

    let file = ModelFile::<f64>::decode(infeat_sim::wire::hil::FIRMWARE_MODELS).expect("models");
    let candidates = file.candidates::<2>().expect("two").expect("valid");
    let course = test_course();
    let mut rc = RunConfig::on(
        &plant,
        plant.terrains.test.clone(),
        course.clone(),
        STEPS,
        1,
    );
    rc.told_latency = Some(0);
    let (records, _) = run::<f32, 2>(&candidates, file.command_limits(), &rc).expect("run");
    let smpc = SmpcConfig::<f64>::default();
    let in_process = analyse("MM", &records, &course, &smpc)
        .expect("scored")
        .summary;
    let ratio = s.run.lateral_rms_m / in_process.lateral_rms_m;
    assert!(
        (ratio - 1.0).abs() <= 0.02,
        "lateral RMS {} over TCP against {} in process",
        s.run.lateral_rms_m,
        in_process.lateral_rms_m
    );
}

pub(crate) fn qemu_missing() -> Option<String> {
    let qemu = Command::new("qemu-system-arm").arg("--version").output();
    if !qemu.is_ok_and(|o| o.status.success()) {
        return Some("qemu-system-arm not found (apt-get install qemu-system-arm)".into());
    }
    let targets = Command::new("rustup")
        .args(["target", "list", "--installed"])
        .output();
    match targets {
        Ok(o) if String::from_utf8_lossy(&o.stdout).contains("thumbv7em-none-eabihf") => None,
        _ => Some("the thumbv7em-none-eabihf target is not installed".into()),
    }
}

#[test]
fn the_firmware_in_qemu_drives_the_course_as_in_process() {
    if !infeat_tests::tool_present(qemu_missing()) {
        return;
    }
    let out = out_dir("qemu");
    let mut cfg = HilConfig::new(Target::Qemu, out.clone());
    cfg.max_steps = STEPS;
    let s = run_hil(&cfg).expect("HIL in QEMU");
    assert_agrees(&s);
    let fw = s.firmware.expect("firmware figures");
    // Under -icount shift=0 the calibration loop runs one instruction per
    // nanosecond; anything else means the clock or the counting is off.
    assert!(
        (fw.calibration_instructions_per_ns - 1.0).abs() < 1e-3,
        "{fw:?}"
    );
    assert!(
        fw.instructions_per_step_p50 > 1e5
            && fw.instructions_per_step_p50 <= fw.instructions_per_step_max
    );
    assert!(
        fw.stack_peak_bytes > 0 && fw.flash_bytes > 0 && fw.ram_bytes > 0,
        "{fw:?}"
    );
    eprintln!(
        "hil qemu: instructions p50 {:.0} p99 {:.0} max {:.0}, stack {} B, flash {} B, RAM {} B",
        fw.instructions_per_step_p50,
        fw.instructions_per_step_p99,
        fw.instructions_per_step_max,
        fw.stack_peak_bytes,
        fw.flash_bytes,
        fw.ram_bytes
    );
}

#[test]
fn the_firmware_in_qemu_drives_the_course_over_can() {
    if !infeat_tests::tool_present(qemu_missing()) {
        return;
    }
    let out = out_dir("qemu-can");
    let mut cfg = HilConfig::new(Target::Qemu, out.clone());
    cfg.max_steps = STEPS;
    cfg.link = infeat_sim::wire::hil::Link::Can;
    let s = run_hil(&cfg).expect("HIL in QEMU over CAN");
    assert_eq!(s.link, "can");
    assert_agrees(&s);
    // The log is candump's format, and every frame is one of the DBC's.
    let log = std::fs::read_to_string(out.join("can.log")).expect("can.log");
    let ids: Vec<u16> = infeat::protocol::can::MESSAGES
        .iter()
        .map(|m| m.id)
        .collect();
    let mut lines = 0;
    let mut seen = std::collections::BTreeSet::new();
    for line in log.lines() {
        let mut parts = line.split_whitespace();
        let time = parts.next().expect("time");
        assert!(time.starts_with('(') && time.ends_with(')'), "{line}");
        assert_eq!(parts.next(), Some("can0"), "{line}");
        let (id, data) = parts
            .next()
            .expect("frame")
            .split_once('#')
            .expect("ID#DATA");
        let id = u16::from_str_radix(id, 16).expect("hex id");
        assert!(ids.contains(&id), "{line}: not a DBC frame");
        seen.insert(id);
        assert!(data.len() % 2 == 0 && data.len() <= 16, "{line}");
        lines += 1;
    }
    // Per step: two state frames, a command and two telemetry frames.
    assert!(lines >= 5 * STEPS, "{lines} lines");
    // The course went up as segmented transfers and the node was started
    // and stopped with MODE frames, each acknowledged: CAN alone.
    use infeat::protocol::can::{MODE, NODE_ACK, TRANSFER_DATA, TRANSFER_START};
    for m in [TRANSFER_START, TRANSFER_DATA, MODE, NODE_ACK] {
        assert!(seen.contains(&m.id), "no {} frame in can.log", m.name);
    }
}

#[test]
fn the_firmware_keeps_its_deadline_while_garbage_floods_the_link() {
    if !infeat_tests::tool_present(qemu_missing()) {
        return;
    }
    let out = out_dir("qemu-flood");
    let mut cfg = HilConfig::new(Target::Qemu, out.clone());
    cfg.max_steps = STEPS;
    cfg.flood_bytes = infeat_sim::experiments::faults::scenarios::LINE_RATE_BYTES;
    let s = run_hil(&cfg).expect("HIL in QEMU under a flood");
    assert_eq!(s.flood_bytes_per_sample, 1152);
    // Every estimate answered, every step inside its 100 ms sample, and
    // the (widened, 3 s) watchdog never tripped.
    assert_eq!((s.steps_missed, s.steps_late), (0, 0), "{s:?}");
    assert_eq!(s.watchdog_commands, 0, "{s:?}");
    assert!(s.step_us_max > 0.0 && s.step_us_max < 100_000.0);
    // The firmware's loop, decoding the garbage and stepping, was awake
    // for less than a sample between any two commands.
    let fw = s.firmware.as_ref().expect("firmware figures");
    assert!(
        fw.sample_busy_max_us > 0 && fw.sample_busy_max_us < 100_000,
        "{fw:?}"
    );
    // The garbage changed nothing the node did: the in-process node got
    // the same bytes.
    assert_agrees(&s);
    assert_eq!(s.lateral_rms_ratio, 1.0);
}

#[test]
fn a_node_with_an_upload_key_takes_only_authenticated_courses() {
    let key = [0x5a; 32];
    let listener = TcpListener::bind("127.0.0.1:0").expect("bind");
    let addr = listener.local_addr().expect("address");
    let server = std::thread::spawn(move || {
        infeat_sim::wire::node_server::serve_on_with_key(listener, key, Some(2))
    });
    // Without the key the course is refused, and nothing is driven.
    let mut cfg = HilConfig::new(Target::Tcp(addr.to_string()), out_dir("tcp-nokey"));
    cfg.max_steps = STEPS;
    let err = run_hil(&cfg).expect_err("a plain upload to a keyed node");
    assert!(format!("{err:#}").contains("Unauthenticated"), "{err:#}");
    // With it, the course goes up authenticated and is driven as before.
    cfg.out = out_dir("tcp-key");
    cfg.upload_key = Some(key);
    let s = run_hil(&cfg).expect("HIL with the key");
    assert_agrees(&s);
    server.join().expect("server thread").expect("server");
}

/// The handlers' stack `memory.x` reserves (`_handler_stack_bytes`: the
/// measured peak of 1 324 B and a 512 B margin): a fault path that goes
/// deeper must be measured again there.
const HANDLER_STACK_PEAK_MAX: usize = 1840;

#[test]
fn a_fault_on_the_chip_ends_with_the_safe_frame_on_both_links() {
    if !infeat_tests::tool_present(qemu_missing()) {
        return;
    }
    use infeat_sim::wire::fault_port::{force_fault, ForcedFault};
    let dir = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../firmware-example");
    for fault in [
        ForcedFault::HardFault,
        ForcedFault::StackOverflow,
        ForcedFault::Panic,
    ] {
        let out = force_fault(&dir, fault).expect("the forced fault");
        assert!(out.safe(), "{fault:?}: {out:?}");
        let named = match fault {
            ForcedFault::Panic => "panic",
            _ => "hard fault",
        };
        assert!(out.error_line.contains(named), "{fault:?}: {out:?}");
        // The handlers' stack (`memory.x`'s `_handler_stack_bytes`) holds
        // the fault path with its margin.
        let peak = out
            .handler_stack_peak_bytes
            .expect("the handlers' stack peak");
        println!("{fault:?}: handler stack peak {peak} B");
        assert!(
            peak > 0 && peak <= HANDLER_STACK_PEAK_MAX,
            "{fault:?}: {peak} B"
        );
    }
}

/// The fault bench against the firmware in QEMU, shortened: a frozen
/// estimate over serial (the stop ramp, then the recovery) and a model
/// upload with a wrong CRC over CAN (refused, the node unchanged), each
/// judged by the in-process table's rules, with the firmware's
/// instructions per step; a scenario timed on the bench's clock is listed
/// as not run, with the reason.
#[test]
fn fault_scenarios_on_the_chip_keep_the_rules_and_report_their_steps() {
    if !infeat_tests::tool_present(qemu_missing()) {
        return;
    }
    use infeat_sim::experiments::faults::{
        chip_markdown, run_faults_on_chip, FaultsConfig, Verdict,
    };
    let out = out_dir("qemu-faults");
    // The frozen estimate's recovery ends at 12.7 s; the bad upload is
    // refused, and the node asked whether it changed, by 7.2 s.
    let run = |only: &[&str], steps: usize| {
        let mut cfg = FaultsConfig::new(out.clone());
        cfg.max_steps = steps;
        cfg.require_completion = false;
        cfg.only = only.iter().map(|s| s.to_string()).collect();
        let dir = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../firmware-example");
        let r = run_faults_on_chip(&cfg, &dir).expect("the fault table on the chip");
        let table = chip_markdown(&r);
        eprintln!("{table}");
        assert!(r.all_rules_met, "{table}");
        let largest = r.instructions_per_step_max;
        (r.scenarios, largest, table)
    };
    let (frozen, frozen_max, _) = run(&["sensor-frozen", "can-host-lost-1s"], 150);
    let (upload, upload_max, _) = run(&["can-model-upload-bad-checksum"], 80);
    for (e, steps, largest) in [(&frozen[0], 150, frozen_max), (&upload[0], 80, upload_max)] {
        let name = &e.name;
        assert_eq!(e.verdict, Verdict::Pass, "{name}: {:?}", e.broken_rules);
        // The firmware kept answering: every estimate, the stop at the end,
        // no reset.
        assert!(e.firmware_up && e.down_reason.is_none(), "{name}: {e:?}");
        assert_eq!((e.steps, e.unanswered), (steps, 0), "{name}");
        // Every step timed, and its instructions reported.
        let f = e.instructions.expect("instructions per step");
        assert_eq!(f.steps_timed, steps, "{name}");
        assert!(
            f.max.is_finite() && f.max >= f.p99 && f.p99 >= f.p50 && f.p50 > 1e5,
            "{name}: {f:?}"
        );
        assert_eq!(e.max_within_limit, Some(f.max <= 8e6), "{name}");
        assert_eq!(largest, Some(f.max), "{name}");
        // The same f32 code on the same bytes: what the in-process node did.
        assert_eq!(e.agrees_with_in_process, Some(true), "{name}: {e:?}");
        assert!(out.join(format!("{name}.steps.csv")).exists(), "{name}");
    }
    assert_eq!(frozen[0].name, "sensor-frozen");
    let x = frozen[0].entry.as_ref().expect("scored");
    assert!(x.safe_stops >= 1 && x.recovery_s.is_some(), "{x:?}");
    assert_eq!(upload[0].name, "can-model-upload-bad-checksum");
    let x = upload[0].entry.as_ref().expect("scored");
    let q = x.requests.as_ref().expect("requests");
    assert_eq!((q.bad_sent, q.refused, q.unchanged), (1, 1, true), "{q:?}");
    let timed = &frozen[1];
    assert_eq!(timed.name, "can-host-lost-1s");
    assert_eq!(timed.verdict, Verdict::NotRun);
    assert!(
        timed
            .not_run
            .as_deref()
            .is_some_and(|w| w.contains("clock")),
        "{timed:?}"
    );
    let json = std::fs::read_to_string(out.join("faults-qemu.json")).expect("faults-qemu.json");
    assert!(json.contains("\"instructions_per_step_max\""));
}

/// The shipped firmware links no semihosting (without a debugger a
/// semihosting call is itself a fault): the crate is not in its build,
/// and is in the QEMU test build's, which the check must be able to see.
#[test]
fn the_shipped_firmware_has_no_semihosting() {
    let dir = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../firmware-example");
    let deps = |features: &[&str]| {
        let out = Command::new(env!("CARGO"))
            .args(["tree", "--prefix", "none", "-e", "normal"])
            .args(features)
            .current_dir(&dir)
            .env_remove("CARGO_TARGET_DIR")
            .env_remove("RUSTFLAGS")
            .output()
            .expect("cargo tree");
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        String::from_utf8_lossy(&out.stdout).into_owned()
    };
    assert!(!deps(&[]).contains("cortex-m-semihosting"));
    assert!(deps(&["--features", "qemu"]).contains("cortex-m-semihosting"));
}
