//! The path a user takes with a real board, over pseudo-terminals: `hil
//! --target serial:` drives the firmware in QEMU with its UART0 on a pty,
//! and the host's node served by `node --serial` on one end of a null-modem
//! pair of ptys; the course is driven as in-process, and the run's MCAP
//! decodes in `mcap-ros2-support` and `rosbags` to the values logged.
//!
//! The QEMU run needs `qemu-system-arm` and the `thumbv7em-none-eabihf`
//! target, the MCAP check `python3` with `mcap`, `mcap-ros2-support` and
//! `rosbags`: with `CI=true` their absence fails the test; elsewhere it is
//! skipped with the reason printed.

use std::io::Write;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::Duration;

use infeat_sim::report::hil::{hil_job, HilOutcome};
use infeat_sim::wire::hil::{HilConfig, Target};
use infeat_sim::wire::serial_device::{serve_serial, FirmwareOnPty, SerialDevice};
use infeat_sim::world::course::test_course;
use serialport::{SerialPort, TTYPort};

use super::hil::{assert_agrees, out_dir, qemu_missing, STEPS};

/// Two pseudo-terminals whose masters are joined, as a null-modem cable
/// joins two serial ports: what is written to one slave is read from the
/// other. The relay stops when this is dropped.
struct NullModem {
    ends: [SerialDevice; 2],
    stop: Arc<AtomicBool>,
    relays: Vec<JoinHandle<()>>,
    // Open until the relay stops, so that a master never reads a hang-up
    // while nobody else has its slave open.
    _slaves: [TTYPort; 2],
}

fn relay(mut from: TTYPort, mut to: TTYPort, stop: Arc<AtomicBool>) -> JoinHandle<()> {
    std::thread::spawn(move || {
        let _ = from.set_timeout(Duration::from_millis(5));
        let mut buf = [0u8; 4096];
        while !stop.load(Ordering::Relaxed) {
            match std::io::Read::read(&mut from, &mut buf) {
                Ok(n) if n > 0 => {
                    if to.write_all(&buf[..n]).is_err() {
                        return;
                    }
                }
                // Nothing yet, or no slave open for a moment.
                _ => std::thread::sleep(Duration::from_millis(1)),
            }
        }
    })
}

impl NullModem {
    fn new() -> Self {
        let (ma, sa) = TTYPort::pair().expect("a pty");
        let (mb, sb) = TTYPort::pair().expect("a pty");
        let end = |s: &TTYPort| SerialDevice {
            path: s.name().expect("the slave's path"),
            baud: 115_200,
        };
        let ends = [end(&sa), end(&sb)];
        let stop = Arc::new(AtomicBool::new(false));
        let clone = |m: &TTYPort| m.try_clone_native().expect("clone");
        let relays = vec![
            relay(clone(&ma), clone(&mb), stop.clone()),
            relay(mb, ma, stop.clone()),
        ];
        NullModem {
            ends,
            stop,
            relays,
            _slaves: [sa, sb],
        }
    }
}

impl Drop for NullModem {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        for r in self.relays.drain(..) {
            let _ = r.join();
        }
    }
}

/// The run over a serial device agrees with the in-process run of the
/// same node code exactly (the same f32 code on the same bytes), and has
/// no firmware figures.
fn assert_serial_run(o: &HilOutcome, device: &SerialDevice) {
    let s = &o.summary;
    assert_eq!(s.target, format!("serial:{device}"));
    assert_agrees(s);
    assert_eq!(s.lateral_rms_ratio, 1.0, "{s:?}");
    assert_eq!((s.steps_missed, s.steps_late), (0, 0), "{s:?}");
    assert!(s.firmware.is_none());
}

/// The HIL run's MCAP against its CSV and the test course, with the
/// Python readers.
fn check_run_mcap(o: &HilOutcome, name: &str) {
    if !infeat_tests::tool_present(infeat_tests::mcap_tools_missing()) {
        return;
    }
    let expect = out_dir(&format!("{name}-expect")).with_extension("json");
    let json = serde_json::json!({"runs": [{
        "mcap": o.mcap, "csv": o.csv, "course": test_course(),
    }]});
    std::fs::write(&expect, json.to_string()).expect("expect.json");
    infeat_tests::check_mcap(&["check".as_ref(), expect.as_os_str()]);
    let _ = std::fs::remove_file(&expect);
}

#[test]
fn the_host_node_on_a_serial_device_drives_the_course_as_in_process() {
    let modem = NullModem::new();
    let [node_end, host_end] = modem.ends.clone();
    let node = std::thread::spawn(move || serve_serial(&node_end, None, None, None));
    let mut cfg = HilConfig::new(Target::Serial(host_end.clone()), out_dir("serial-node"));
    cfg.max_steps = STEPS;
    let o = hil_job(&cfg).expect("HIL over a serial device");
    assert_serial_run(&o, &host_end);
    check_run_mcap(&o, "serial-node");
    // Unplugged, the node's device hangs up and its server ends.
    drop(modem);
    let ended = node.join().expect("node thread");
    assert!(ended.is_err(), "the node served past its device's hang-up");
    let _ = std::fs::remove_dir_all(&cfg.out);
}

#[test]
fn the_firmware_in_qemu_drives_the_course_over_a_pty() {
    if !infeat_tests::tool_present(qemu_missing()) {
        return;
    }
    let firmware = HilConfig::new(Target::Qemu, std::path::PathBuf::new()).firmware_dir;
    let board = FirmwareOnPty::start(&firmware).expect("the firmware in QEMU on a pty");
    let device = board.device().clone();
    let mut cfg = HilConfig::new(Target::Serial(device.clone()), out_dir("serial-qemu"));
    cfg.max_steps = STEPS;
    let o = hil_job(&cfg).expect("HIL over QEMU's pty");
    assert_serial_run(&o, &device);
    check_run_mcap(&o, "serial-qemu");
    let _ = std::fs::remove_dir_all(&cfg.out);
}
