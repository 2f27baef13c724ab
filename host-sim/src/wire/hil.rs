//! Hardware in the loop: the simulator's plant driven by a node over the
//! serial protocol, in lockstep (the plant waits for each command, so the
//! result does not depend on the host's speed).
//!
//! The pipeline of [`run_hil`]:
//!
//! 1. **build**: `cargo build --release` in `firmware-example/` (a no-op
//!    when the firmware is fresh);
//! 2. **launch**: QEMU `netduinoplus2` (an STM32F405RG) with USART1 on a
//!    TCP socket and semihosting on its standard output;
//! 3. **drive**: upload the course, start, then one state estimate per
//!    sample and the plant stepped with the command that answers it, and
//!    stop — all over the serial link, or with `--link can` all as CAN
//!    frames (`docs/infeat.dbc`; the upload as segmented transfers) in
//!    SLCAN on USART2, logged to `DIR/can.log` in candump format;
//! 4. **finish**: stop, read the firmware's report (stack peak) and the
//!    ELF's flash and RAM sizes;
//! 5. **reference**: the same course through the same node code over the
//!    same link, in-process in `f32`, for the agreement check;
//! 6. **write**: `summary.json` with the demo's run summary and the
//!    firmware's figures (and, from QEMU, `steps.csv`: each step's
//!    instructions and QP iterations).
//!
//! `--target tcp:ADDR` skips 1, 2 and the firmware figures: any node that
//! speaks the serial protocol (e.g. `infeat-sim node`) is driven alike.
//! `--target serial:PATH[@BAUD]` does the same over a serial device, a
//! board's ([`super::serial_device`]).

use std::net::TcpStream;
use std::path::{Path as FsPath, PathBuf};
use std::time::{Duration, Instant};

use anyhow::{bail, Context};
use infeat::smpc::SmpcConfig;
use serde::Serialize;

use super::drive::{drive, Driven, Lockstep};
use super::firmware::{build_firmware, write_steps_csv};
use super::serial_device::{drive_serial, SerialDevice};
use super::session::Booted;
use super::transport::{write_candump, InProcess, TcpTransport, Transport};
use crate::running::closed_loop::StepRecord;
use crate::running::metrics::{analyse, RunSummary};
use crate::world::course::test_course;
use crate::world::plant::PlantConfig;

pub use super::firmware::FirmwareFigures;
pub use super::preset::{preset_node, preset_node_weighted, HostNode, FIRMWARE_MODELS};

/// Where the node runs.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Target {
    /// The firmware example in QEMU.
    Qemu,
    /// Any node behind TCP at this address.
    Tcp(String),
    /// A node on a serial device.
    Serial(SerialDevice),
}

impl std::str::FromStr for Target {
    type Err = anyhow::Error;
    fn from_str(s: &str) -> anyhow::Result<Self> {
        match s {
            "qemu" => Ok(Target::Qemu),
            _ => match (s.strip_prefix("tcp:"), s.strip_prefix("serial:")) {
                (Some(addr), _) if !addr.is_empty() => Ok(Target::Tcp(addr.to_owned())),
                (_, Some(device)) => Ok(Target::Serial(device.parse()?)),
                _ => bail!("target must be `qemu`, `tcp:ADDR` or `serial:PATH[@BAUD]`, not {s:?}"),
            },
        }
    }
}

/// Which link carries the protocol.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Link {
    /// The serial protocol (COBS frames) on USART1.
    Serial,
    /// CAN frames as SLCAN on USART2.
    Can,
}

/// A hardware-in-the-loop run.
#[derive(Debug, Clone)]
pub struct HilConfig {
    /// Where the node runs.
    pub target: Target,
    /// Which link.
    pub link: Link,
    /// Output directory.
    pub out: PathBuf,
    /// Step limit (10 Hz).
    pub max_steps: usize,
    /// Plant seed.
    pub seed: u64,
    /// The plant (its `test` terrain is driven on).
    pub plant: PlantConfig,
    /// `firmware-example/`.
    pub firmware_dir: PathBuf,
    /// Random bytes sent ahead of each state estimate, in bursts each
    /// ended by the link's delimiter (0: none;
    /// [`crate::wire::impaired::LINE_RATE_BYTES`]: a 115 200 baud line
    /// full).
    pub flood_bytes: usize,
    /// The node's pre-shared upload key, if it has one: the course (and a
    /// flood run's configuration) go up as authenticated uploads.
    pub upload_key: Option<[u8; 32]>,
}

impl HilConfig {
    /// Defaults for `target`: the serial link, the test course, 3 000 steps.
    pub fn new(target: Target, out: PathBuf) -> Self {
        HilConfig {
            target,
            link: Link::Serial,
            out,
            max_steps: 3000,
            seed: 1,
            plant: PlantConfig::default(),
            firmware_dir: PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../firmware-example"),
            flood_bytes: 0,
            upload_key: None,
        }
    }
}

/// `summary.json` of a HIL run.
#[derive(Debug, Clone, Serialize)]
pub struct HilSummary {
    /// `"qemu"`, `"tcp:ADDR"` or `"serial:PATH@BAUD"`.
    pub target: String,
    /// `"serial"` or `"can"`.
    pub link: String,
    /// The run, scored as the demo scores its runs.
    pub run: RunSummary,
    /// The same course through the same node code in-process in `f32`.
    pub in_process: RunSummary,
    /// `run.lateral_rms_m / in_process.lateral_rms_m`.
    pub lateral_rms_ratio: f64,
    /// Garbage bytes sent ahead of each state estimate.
    pub flood_bytes_per_sample: usize,
    /// State estimates no command answered within the link's 20 s timeout
    /// (the drive then held
    /// its last command).
    pub steps_missed: usize,
    /// Commands whose step, as the node timed it (`step_us` of its
    /// telemetry, from the estimate's arrival to the command), took longer
    /// than the 100 ms sample.
    pub steps_late: usize,
    /// The longest step the node timed, µs.
    pub step_us_max: f64,
    /// Commands that carried the watchdog's flag (the node had gone
    /// without an estimate for longer than its watchdog allows).
    pub watchdog_commands: usize,
    /// The firmware's figures (QEMU only).
    #[serde(flatten)]
    pub firmware: Option<FirmwareFigures>,
}

/// Runs the pipeline in the module docs and writes `summary.json`.
pub fn run_hil(cfg: &HilConfig) -> anyhow::Result<HilSummary> {
    run_hil_logged(cfg).map(|(summary, _)| summary)
}

/// [`run_hil`], with the run's steps as the demo logs its runs.
pub fn run_hil_logged(cfg: &HilConfig) -> anyhow::Result<(HilSummary, Vec<StepRecord>)> {
    let over_can = cfg.link == Link::Can;
    let link_name = if over_can { "can" } else { "serial" };
    std::fs::create_dir_all(&cfg.out).with_context(|| format!("creating {}", cfg.out.display()))?;
    let course = test_course();
    let lockstep = Lockstep {
        course: &course,
        plant: &cfg.plant,
        max_steps: cfg.max_steps,
        seed: cfg.seed,
        flood_bytes: cfg.flood_bytes,
        over_can,
        // The firmware (and its reference, the same node in-process) gets
        // its own model file uploaded; another node keeps its models.
        models: (cfg.target == Target::Qemu).then_some(FIRMWARE_MODELS),
    };
    let (driven, firmware) = match &cfg.target {
        Target::Qemu => {
            let (driven, figures) = drive_firmware(cfg, &lockstep, link_name)?;
            (driven, Some(figures))
        }
        Target::Tcp(addr) => (drive_tcp(addr, cfg, &lockstep)?, None),
        Target::Serial(device) => (
            drive_serial(device, &lockstep, cfg.upload_key.as_ref())?,
            None,
        ),
    };
    let reference = drive_in_process(&lockstep)?;
    let summary = summarise(cfg, link_name, &course, &driven, &reference, firmware)?;
    write_summary(&cfg.out, &summary)?;
    Ok((summary, driven.records))
}

/// Stages 1 to 4 on the firmware: build, launch QEMU, drive the course,
/// and read the firmware's figures.
fn drive_firmware(
    cfg: &HilConfig,
    lockstep: &Lockstep<'_>,
    link_name: &str,
) -> anyhow::Result<(Driven, FirmwareFigures)> {
    let elf = build_firmware(&cfg.firmware_dir)?;
    let fw = Booted::boot(&elf, lockstep.over_can)?;
    eprintln!(
        "hil: firmware up ({}); driving the course over the {link_name} link",
        fw.calibration
    );
    let (per_ns, boot) = (fw.per_ns, fw.boot.clone());
    let serial = fw.serial.try_clone().context("the serial link")?;
    let can = fw
        .can
        .as_ref()
        .map(TcpStream::try_clone)
        .transpose()
        .context("the CAN link")?;
    let mut t = TcpTransport::new(serial, can);
    let t0 = Instant::now();
    let driven = drive(&mut t, lockstep, cfg.upload_key.as_ref())?;
    if let Some(c) = t.can() {
        write_candump(&cfg.out, c.candump())?;
    }
    eprintln!(
        "hil: {} steps in {:.1} s of host time",
        driven.records.len(),
        t0.elapsed().as_secs_f64()
    );
    let report = fw.line("infeat-firmware: report", Duration::from_secs(30))?;
    let figures = FirmwareFigures::new(per_ns, &boot, &report, &elf, &driven.records)?;
    write_steps_csv(&cfg.out.join("steps.csv"), per_ns, &driven.records)?;
    Ok((driven, figures))
}

/// Stage 3 on a node behind TCP: the serial link only.
fn drive_tcp(addr: &str, cfg: &HilConfig, lockstep: &Lockstep<'_>) -> anyhow::Result<Driven> {
    let stream = TcpStream::connect(addr).with_context(|| format!("connecting to {addr}"))?;
    stream.set_nodelay(true)?;
    if lockstep.over_can {
        bail!("a node behind TCP speaks the serial protocol only; use --link serial");
    }
    let mut t = TcpTransport::new(stream, None);
    drive(&mut t, lockstep, cfg.upload_key.as_ref())
}

/// Stage 5: the same course through the same node code over the same
/// link, in-process in `f32`.
fn drive_in_process(lockstep: &Lockstep<'_>) -> anyhow::Result<Driven> {
    eprintln!("hil: the same course in-process (f32) for the agreement check");
    let mut local = InProcess::new(lockstep.over_can)?;
    drive(&mut local, lockstep, None)
}

/// The run and the reference scored as the demo scores its runs, with the
/// link's figures and the firmware's.
fn summarise(
    cfg: &HilConfig,
    link_name: &str,
    course: &[[f64; 2]],
    driven: &Driven,
    reference: &Driven,
    firmware: Option<FirmwareFigures>,
) -> anyhow::Result<HilSummary> {
    let smpc = SmpcConfig::<f64>::default();
    let run = analyse("MM", &driven.records, course, &smpc)?.summary;
    let in_process = analyse("MM", &reference.records, course, &smpc)?.summary;
    Ok(HilSummary {
        target: match &cfg.target {
            Target::Qemu => "qemu".into(),
            Target::Tcp(a) => format!("tcp:{a}"),
            Target::Serial(d) => format!("serial:{d}"),
        },
        link: link_name.into(),
        lateral_rms_ratio: run.lateral_rms_m / in_process.lateral_rms_m,
        flood_bytes_per_sample: cfg.flood_bytes,
        steps_missed: driven.missed,
        watchdog_commands: driven.watchdog,
        steps_late: driven
            .records
            .iter()
            .filter(|r| r.step_us > 100_000.0)
            .count(),
        step_us_max: driven.records.iter().map(|r| r.step_us).fold(0.0, f64::max),
        run,
        in_process,
        firmware,
    })
}

/// Stage 6: `summary.json`.
fn write_summary(out: &FsPath, summary: &HilSummary) -> anyhow::Result<()> {
    let path = out.join("summary.json");
    std::fs::write(&path, serde_json::to_string_pretty(summary)? + "\n")
        .with_context(|| format!("writing {}", path.display()))
}
