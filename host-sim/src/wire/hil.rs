//! Hardware in the loop: the simulator's plant driven by a node over the
//! serial protocol, in lockstep (the plant waits for each command, so the
//! result does not depend on the host's speed).
//!
//! The pipeline of [`run_hil`]:
//!
//! 1. **build**: `cargo build --release` in `firmware-example/` (a no-op
//!    when the firmware is fresh);
//! 2. **launch**: QEMU `mps2-an386` with UART0 on a TCP socket and
//!    semihosting on its standard output;
//! 3. **drive**: upload the course, start, then one state estimate per
//!    sample and the plant stepped with the command that answers it, and
//!    stop — all over the serial link, or with `--link can` all as CAN
//!    frames (`docs/infeat.dbc`; the upload as segmented transfers) in
//!    SLCAN on UART1, logged to `DIR/can.log` in candump format;
//! 4. **finish**: stop, read the firmware's report (stack peak) and the
//!    ELF's flash and RAM sizes;
//! 5. **reference**: the same course through the same node code over the
//!    same link, in-process in `f32`, for the agreement check;
//! 6. **write**: `summary.json` with the demo's run summary and the
//!    firmware's figures.
//!
//! `--target tcp:ADDR` skips 1, 2 and the firmware figures: any node that
//! speaks the serial protocol (e.g. `infeat-sim node`) is driven alike.

use std::io::{BufRead, BufReader, Read, Write};
use std::net::{SocketAddr, TcpListener, TcpStream};
use std::path::{Path as FsPath, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use anyhow::{bail, Context};
use infeat::controller::{Command as Cmd, MeasurementStatus, StepMode, StepReport};
use infeat::model_file::ModelFile;
use infeat::node::{preset, NodeSettings, PaperNode};
use infeat::path::Path;
use infeat::protocol::can::{self, CanFrame};
use infeat::protocol::message::{
    command_flags, CommandMsg, HostMessage, Mode, NodeMessage, StateEstimate, Telemetry, UploadKind,
};
use infeat::protocol::slcan::{self, SlcanDecoder};
use infeat::protocol::{encode_path, path_upload_len};
use infeat::qp::QpStatus;
use infeat::smpc::SmpcInfo;
use infeat::Twist;
use serde::Serialize;

use super::impaired::Wire;
use crate::running::closed_loop::StepRecord;
use crate::running::metrics::{analyse, RunSummary};
use crate::wire::impaired::LinkFaults;
use crate::wire::link::{config_content, HostLink};
use crate::world::course::{course_start, test_course};
use crate::world::plant::{Plant, PlantConfig};
use crate::world::stats::nearest_rank;

/// Where the node runs.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Target {
    /// The firmware example in QEMU.
    Qemu,
    /// Any node behind TCP at this address.
    Tcp(String),
}

impl std::str::FromStr for Target {
    type Err = anyhow::Error;
    fn from_str(s: &str) -> anyhow::Result<Self> {
        match s {
            "qemu" => Ok(Target::Qemu),
            _ => match s.strip_prefix("tcp:") {
                Some(addr) if !addr.is_empty() => Ok(Target::Tcp(addr.to_owned())),
                _ => bail!("target must be `qemu` or `tcp:ADDR`, not {s:?}"),
            },
        }
    }
}

/// Which link carries the protocol.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Link {
    /// The serial protocol (COBS frames) on UART0.
    Serial,
    /// CAN frames as SLCAN on UART1.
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

/// The firmware's figures.
#[derive(Debug, Clone, Serialize)]
pub struct FirmwareFigures {
    /// Instructions per control step (from the node's step time at one
    /// instruction per nanosecond, checked against the calibration loop).
    pub instructions_per_step_p50: f64,
    /// 99th percentile of the same.
    pub instructions_per_step_p99: f64,
    /// Largest.
    pub instructions_per_step_max: f64,
    /// Stack high-water mark, boot or control loop.
    pub stack_peak_bytes: u64,
    /// Code and read-only data (`.vector_table`, `.text`, `.rodata`, `.data`'s image).
    pub flash_bytes: u64,
    /// Statics (`.data`, `.bss`, `.uninit`).
    pub ram_bytes: u64,
    /// The stack peak when the node was configured at boot, before the
    /// first control step.
    pub stack_peak_boot_bytes: u64,
    /// The stack peak of the control loop (uploads, steps, decoding) after
    /// the boot.
    pub stack_peak_run_bytes: u64,
    /// Instructions per nanosecond of virtual time the calibration loop
    /// measured (1 under `-icount shift=0`).
    pub calibration_instructions_per_ns: f64,
    /// The longest time the firmware's loop was awake between two commands
    /// (decoding all that arrived, garbage included, and the step), µs: a
    /// sample's load, which must stay below the 100 ms sample.
    pub sample_busy_max_us: u64,
}

/// `summary.json` of a HIL run.
#[derive(Debug, Clone, Serialize)]
pub struct HilSummary {
    /// `"qemu"` or `"tcp:ADDR"`.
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

/// A byte link to a node.
trait Transport {
    fn send(&mut self, bytes: &[u8]) -> anyhow::Result<()>;
    /// Bytes the node sent, waiting up to `timeout` for at least one.
    fn recv(&mut self, timeout: Duration) -> anyhow::Result<Vec<u8>>;
    /// Lets `dt` of the node's time pass (in-process only).
    fn advance(&mut self, _dt_us: u64) {}
    /// The CAN link to the same node, if there is one.
    fn can(&mut self) -> Option<&mut dyn CanLink> {
        None
    }
}

/// The serial link over TCP, and the CAN link beside it when used.
struct TcpTransport(TcpStream, Option<SlcanTcp>);

impl Transport for TcpTransport {
    fn can(&mut self) -> Option<&mut dyn CanLink> {
        self.1.as_mut().map(|c| c as &mut dyn CanLink)
    }

    fn send(&mut self, bytes: &[u8]) -> anyhow::Result<()> {
        self.0.write_all(bytes).context("writing to the node")
    }

    fn recv(&mut self, timeout: Duration) -> anyhow::Result<Vec<u8>> {
        self.0.set_read_timeout(Some(timeout))?;
        let mut buf = [0u8; 4096];
        match self.0.read(&mut buf) {
            Ok(0) => bail!("the node closed the link"),
            Ok(n) => Ok(buf[..n].to_vec()),
            Err(e)
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                ) =>
            {
                Ok(Vec::new())
            }
            Err(e) => Err(e).context("reading from the node"),
        }
    }
}

/// The node the host runs: the firmware's, in f32 with two candidates.
pub type HostNode = PaperNode<f32, 2>;

/// The preset node in-process, on a virtual clock.
struct InProcess {
    node: Box<HostNode>,
    now_us: u64,
    pending: Vec<u8>,
    /// Whether the CAN link is used; its frames waiting, and its log.
    can: bool,
    pending_can: Vec<CanFrame>,
    log: String,
    /// Reads the garbage of a flood as the firmware reads its UART1.
    slcan: SlcanDecoder,
}

impl InProcess {
    fn new(can: bool) -> anyhow::Result<Self> {
        Ok(InProcess {
            node: preset_node(FIRMWARE_MODELS)?,
            now_us: 0,
            pending: Vec::new(),
            can,
            pending_can: Vec::new(),
            log: String::new(),
            slcan: SlcanDecoder::new(),
        })
    }
}

impl CanLink for InProcess {
    fn send_raw(&mut self, bytes: &[u8]) -> anyhow::Result<()> {
        // Through an SLCAN decoder, as the firmware reads its UART1.
        let frames: Vec<CanFrame> = bytes.iter().filter_map(|&c| self.slcan.push(c)).collect();
        let now = self.now_us;
        for f in &frames {
            let out = &mut self.pending_can;
            self.node
                .receive_can(f, &mut || now, &mut |g: &CanFrame| out.push(*g));
        }
        Ok(())
    }

    fn send(&mut self, frames: &[CanFrame], t: f64) -> anyhow::Result<()> {
        let now = self.now_us;
        for f in frames {
            candump_line(&mut self.log, t, f);
            let out = &mut self.pending_can;
            self.node
                .receive_can(f, &mut || now, &mut |g: &CanFrame| out.push(*g));
        }
        Ok(())
    }

    fn recv(&mut self, _timeout: Duration, t: f64) -> anyhow::Result<Vec<CanFrame>> {
        let out = std::mem::take(&mut self.pending_can);
        for f in &out {
            candump_line(&mut self.log, t, f);
        }
        Ok(out)
    }

    fn candump(&self) -> &str {
        &self.log
    }
}

/// The watchdog of a flood run: 3 s at 10 Hz (see [`drive`]).
const FLOOD_WATCHDOG_SAMPLES: u8 = 30;

/// The model file the firmware bakes in.
pub static FIRMWARE_MODELS: &[u8] = infeat::preset::MODEL_FILE;

/// The node the firmware runs, built on the host from the model file
/// `models` (the firmware's own: [`FIRMWARE_MODELS`]).
pub fn preset_node(models: &[u8]) -> anyhow::Result<Box<HostNode>> {
    preset_node_weighted(models, None)
}

/// [`preset_node`] with the SMPC's cost weights `weights` instead of the
/// preset's.
pub fn preset_node_weighted(
    models: &[u8],
    weights: Option<infeat::smpc::CostWeights<f32>>,
) -> anyhow::Result<Box<HostNode>> {
    let path = Path::new(&[[0.0f32, 0.0], [100.0, 0.0]]).map_err(|e| anyhow::anyhow!("{e}"))?;
    let file = ModelFile::<f32>::decode(models).map_err(|e| anyhow::anyhow!("model file: {e}"))?;
    let candidates = file
        .candidates::<2>()
        .context("two candidates")?
        .map_err(|e| anyhow::anyhow!("model file: {e}"))?;
    let mut config = preset::config_for(&file);
    if let Some(w) = weights {
        config.smpc.weights = w;
    }
    let ctrl = infeat::controller::PaperController::<f32, 2>::new(config, candidates, path)
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    Ok(Box::new(HostNode::new(ctrl, NodeSettings::default())))
}

impl Transport for InProcess {
    fn send(&mut self, bytes: &[u8]) -> anyhow::Result<()> {
        let now = self.now_us;
        let out = &mut self.pending;
        self.node
            .receive(bytes, &mut || now, &mut |b: &[u8]| out.extend_from_slice(b));
        Ok(())
    }

    fn recv(&mut self, _timeout: Duration) -> anyhow::Result<Vec<u8>> {
        Ok(std::mem::take(&mut self.pending))
    }

    fn advance(&mut self, dt_us: u64) {
        self.now_us += dt_us;
        let now = self.now_us;
        match self.node.state_link() {
            infeat::node::Link::Serial => {
                let out = &mut self.pending;
                self.node
                    .poll(&mut || now, &mut |b: &[u8]| out.extend_from_slice(b));
            }
            infeat::node::Link::Can => {
                let out = &mut self.pending_can;
                self.node
                    .poll_can(&mut || now, &mut |g: &CanFrame| out.push(*g));
            }
        }
    }

    fn can(&mut self) -> Option<&mut dyn CanLink> {
        if self.can {
            Some(self)
        } else {
            None
        }
    }
}

/// A CAN link to a node: frames out, frames in, and a candump log.
trait CanLink {
    fn send(&mut self, frames: &[CanFrame], t: f64) -> anyhow::Result<()>;
    /// Sends bytes that are no frames (garbage) on the SLCAN line.
    fn send_raw(&mut self, bytes: &[u8]) -> anyhow::Result<()>;
    /// Frames the node sent, waiting up to `timeout` for at least one.
    fn recv(&mut self, timeout: Duration, t: f64) -> anyhow::Result<Vec<CanFrame>>;
    /// The traffic so far in candump format.
    fn candump(&self) -> &str;
}

fn write_candump(out: &FsPath, log: &str) -> anyhow::Result<()> {
    let path = out.join("can.log");
    std::fs::write(&path, log).with_context(|| format!("writing {}", path.display()))
}

/// One candump line: `(time) can0 123#DEADBEEF`.
fn candump_line(out: &mut String, t: f64, f: &CanFrame) {
    use std::fmt::Write as _;
    let _ = write!(out, "({t:.6}) can0 {:03X}#", f.id);
    for b in f.bytes() {
        let _ = write!(out, "{b:02X}");
    }
    out.push('\n');
}

/// SLCAN over a TCP socket (QEMU's UART1).
struct SlcanTcp {
    stream: TcpStream,
    decoder: SlcanDecoder,
    log: String,
}

impl SlcanTcp {
    fn new(stream: TcpStream) -> Self {
        SlcanTcp {
            stream,
            decoder: SlcanDecoder::new(),
            log: String::new(),
        }
    }
}

impl CanLink for SlcanTcp {
    fn send_raw(&mut self, bytes: &[u8]) -> anyhow::Result<()> {
        self.stream
            .write_all(bytes)
            .context("writing SLCAN to the node")
    }

    fn send(&mut self, frames: &[CanFrame], t: f64) -> anyhow::Result<()> {
        let mut bytes = Vec::new();
        for f in frames {
            let mut line = [0u8; slcan::MAX_LINE + 1];
            let n = slcan::encode(f, &mut line);
            bytes.extend_from_slice(&line[..n]);
            candump_line(&mut self.log, t, f);
        }
        self.stream
            .write_all(&bytes)
            .context("writing SLCAN to the node")
    }

    fn recv(&mut self, timeout: Duration, t: f64) -> anyhow::Result<Vec<CanFrame>> {
        self.stream.set_read_timeout(Some(timeout))?;
        let mut buf = [0u8; 4096];
        let n = match self.stream.read(&mut buf) {
            Ok(0) => bail!("the node closed the CAN link"),
            Ok(n) => n,
            Err(e)
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                ) =>
            {
                0
            }
            Err(e) => return Err(e).context("reading SLCAN from the node"),
        };
        let mut out = Vec::new();
        for &c in &buf[..n] {
            if let Some(f) = self.decoder.push(c) {
                candump_line(&mut self.log, t, &f);
                out.push(f);
            }
        }
        Ok(out)
    }

    fn candump(&self) -> &str {
        &self.log
    }
}

/// Sends an estimate as its two frames and reads until the command and
/// the telemetry answering `seq` are in.
fn answer_can(
    c: &mut dyn CanLink,
    estimate: &StateEstimate,
    seq: u16,
    t: f64,
) -> anyhow::Result<(Option<CommandMsg>, Option<Telemetry>)> {
    c.send(&can::encode_state(estimate, seq), t)?;
    let deadline = Instant::now() + LINK_TIMEOUT;
    let (mut cmd, mut solver, mut path) = (None, None, None);
    while Instant::now() < deadline && (cmd.is_none() || path.is_none()) {
        for f in c.recv(Duration::from_millis(500), t)? {
            if let Some([v, omega, answers, flags]) = can::COMMAND.decode::<4>(&f) {
                if answers as u16 == seq {
                    cmd = Some(CommandMsg {
                        v: v as f32,
                        omega: omega as f32,
                        answers: seq,
                        flags: flags as u8,
                    });
                }
            } else if let Some(x) = can::TELEMETRY.decode::<4>(&f) {
                solver = Some(x);
            } else if let Some([progress, lateral, answers]) = can::TELEMETRY_PATH.decode::<3>(&f) {
                if answers as u16 == seq {
                    path = Some([progress, lateral]);
                }
            }
        }
    }
    let tele = match (solver, path) {
        (Some([active, status, iterations, step_us]), Some([progress, lateral])) => {
            Some(Telemetry {
                answers: seq,
                active: active as u8,
                models: 0,
                probabilities: [0.0; 4],
                weights: [[f32::NAN; 2]; 2],
                noise_variance: [f32::NAN; 2],
                solver_status: status as u8,
                qp_iterations: iterations as u16,
                step_us: step_us as u32,
                progress: progress as f32,
                lateral_error: lateral as f32,
            })
        }
        _ => None,
    };
    Ok((cmd, tele))
}

/// What one lockstep course produced.
struct Driven {
    records: Vec<StepRecord>,
    /// Estimates no command answered.
    missed: usize,
    /// Commands that carried the watchdog's flag.
    watchdog: usize,
}

const LINK_TIMEOUT: Duration = Duration::from_secs(20);

/// Sends `msg` and waits for its ack (or fails on a nack).
fn request(t: &mut dyn Transport, link: &mut HostLink, frame: &[u8]) -> anyhow::Result<()> {
    t.send(frame)?;
    let deadline = Instant::now() + LINK_TIMEOUT;
    while Instant::now() < deadline {
        for r in link.receive(&t.recv(Duration::from_millis(200))?) {
            match r.msg {
                NodeMessage::Ack(_) => return Ok(()),
                NodeMessage::Nack(n) => bail!("the node refused a request: {:?}", n.code),
                _ => {}
            }
        }
    }
    bail!("no answer from the node within {LINK_TIMEOUT:?}")
}

/// Sends `frames` on the CAN link and waits for the `NODE_ACK` of request
/// `message` number `seq` (or fails on its nack).
fn request_can(
    c: &mut dyn CanLink,
    frames: &[CanFrame],
    message: u8,
    seq: u16,
) -> anyhow::Result<()> {
    c.send(frames, 0.0)?;
    let deadline = Instant::now() + LINK_TIMEOUT;
    while Instant::now() < deadline {
        for f in c.recv(Duration::from_millis(200), 0.0)? {
            if let Some([request, ack_seq, code]) = can::NODE_ACK.decode::<3>(&f) {
                if request as u8 != message || ack_seq as u16 != seq {
                    continue;
                }
                if code != 0.0 {
                    bail!("the node refused request {message:#04x}: nack code {code}");
                }
                return Ok(());
            }
        }
    }
    bail!("no NODE_ACK from the node within {LINK_TIMEOUT:?}")
}

/// The host's CAN requests: uploads as segmented transfers, modes as
/// `MODE` frames (the node numbers those in order).
struct CanRequests {
    modes: u16,
}

impl CanRequests {
    /// Sends each transfer and waits for its `NODE_ACK`.
    fn transfers(
        c: &mut dyn CanLink,
        transfers: &[crate::wire::link::CanTransfer],
    ) -> anyhow::Result<()> {
        for x in transfers {
            request_can(c, &x.frames, x.message, u16::from(x.transfer))?;
        }
        Ok(())
    }

    fn mode(&mut self, c: &mut dyn CanLink, mode: Mode) -> anyhow::Result<()> {
        let seq = self.modes;
        self.modes = self.modes.wrapping_add(1);
        let id = HostMessage::Mode(mode).id();
        request_can(c, &[can::encode_mode(mode)], id, seq)
    }
}

/// Stage 3: upload the course, start, drive in lockstep.
fn drive(
    t: &mut dyn Transport,
    over_can: bool,
    course: &[[f64; 2]],
    cfg: &HilConfig,
    upload_key: Option<&[u8; 32]>,
) -> anyhow::Result<Driven> {
    let (plant, max_steps, seed, flood_bytes) =
        (&cfg.plant, cfg.max_steps, cfg.seed, cfg.flood_bytes);
    let mut link = HostLink::new();
    let mut flood = Wire::new(LinkFaults::default(), seed ^ 0xf100d);
    let mut missed = 0;
    let mut watchdog = 0;
    let mut held = CommandMsg {
        v: 0.0,
        omega: 0.0,
        answers: 0,
        flags: 0,
    };
    let mut data = vec![0u8; path_upload_len(course.len())];
    encode_path(course, &mut data).map_err(|e| anyhow::anyhow!("course: {e}"))?;
    let mut can_requests = CanRequests { modes: 0 };
    // QEMU hands the firmware one byte per turn of its main loop, at the
    // host's pace rather than the line's, and the firmware's clock runs in
    // real time while it sleeps: on a loaded host a flood's bytes can take
    // longer than the 300 ms watchdog. The flood run widens it to 3 s, so
    // that it measures the firmware's deadline, not the host's pace.
    let widened = match flood_bytes {
        0 => None,
        _ => Some(infeat::protocol::message::NodeConfig {
            watchdog_samples: FLOOD_WATCHDOG_SAMPLES,
            ..preset_node(FIRMWARE_MODELS)?.config_message()
        }),
    };
    // Under a key, uploads are authenticated with a counter that grows
    // from run to run: the Unix time in seconds.
    let counter = u32::try_from(
        std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_secs()),
    )
    .unwrap_or(u32::MAX - 1);
    if over_can {
        let c = t.can().context("no CAN link to the node")?;
        let transfers = match upload_key {
            Some(key) => link.can_upload_authenticated(UploadKind::Path, &data, key, counter),
            None => link.can_upload(UploadKind::Path, &data),
        };
        CanRequests::transfers(c, &transfers).context("uploading the course over CAN")?;
        if let Some(w) = &widened {
            let transfers = match upload_key {
                Some(key) => link.can_upload_authenticated(
                    UploadKind::Config,
                    &config_content(w),
                    key,
                    counter + 1,
                ),
                None => {
                    let transfer = link.next_transfer();
                    vec![crate::wire::link::CanTransfer {
                        message: HostMessage::Config(*w).id(),
                        transfer,
                        frames: link.transfer(&HostMessage::Config(*w)),
                    }]
                }
            };
            CanRequests::transfers(c, &transfers).context("widening the watchdog over CAN")?;
        }
        can_requests
            .mode(c, Mode::Start)
            .context("starting the node over CAN")?;
    } else {
        let frames = match upload_key {
            Some(key) => link.upload_authenticated(UploadKind::Path, &data, key, counter),
            None => link.upload(UploadKind::Path, &data),
        };
        for frame in frames {
            request(t, &mut link, &frame).context("uploading the course")?;
        }
        if let Some(w) = &widened {
            let frames = match upload_key {
                Some(key) => link.upload_authenticated(
                    UploadKind::Config,
                    &config_content(w),
                    key,
                    counter + 1,
                ),
                None => vec![link.frame(&HostMessage::Config(*w))],
            };
            for frame in frames {
                request(t, &mut link, &frame).context("widening the watchdog")?;
            }
        }
        let start = link.frame(&HostMessage::Mode(Mode::Start));
        request(t, &mut link, &start).context("starting the node")?;
    }

    let initial = course_start(course);
    let dt = 0.1;
    let mut plant = Plant::checked(
        plant.vehicle,
        plant.terrains.test.clone(),
        initial,
        plant.sensing,
        seed,
    )?;
    let mut records = Vec::new();
    for k in 0..max_steps {
        let truth = plant.state();
        let m = plant.measure();
        let estimate = StateEstimate {
            stamp_us: (k as u64) * 100_000,
            pose: [m.pose.x as f32, m.pose.y as f32, m.pose.theta as f32],
            twist: [m.twist.v as f32, m.twist.omega as f32],
            std: None,
        };
        let (cmd, tele) = if over_can {
            let seq = k as u16;
            let c = t.can().context("no CAN link to the node")?;
            if flood_bytes > 0 {
                c.send_raw(&flood.garbage(flood_bytes, b'\r'))?;
            }
            answer_can(c, &estimate, seq, k as f64 * dt)?
        } else {
            let seq = link.next_seq();
            if flood_bytes > 0 {
                t.send(&flood.garbage(flood_bytes, 0x00))?;
            }
            t.send(&link.frame(&HostMessage::State(estimate)))?;
            answer(t, &mut link, seq)?
        };
        // A command that does not come is counted; the drive holds the
        // last one.
        let cmd = match cmd {
            Some(c) => c,
            None => {
                missed += 1;
                if missed >= 10 {
                    bail!(
                        "no command for 10 state estimates within {LINK_TIMEOUT:?} each (step {k})"
                    );
                }
                held
            }
        };
        held = cmd;
        watchdog += usize::from(cmd.flags & command_flags::WATCHDOG != 0);
        let report = report_of(&cmd, tele.as_ref());
        let finished = report.mode == StepMode::Finished;
        records.push(StepRecord {
            t: k as f64 * dt,
            state: truth,
            measured: m,
            report,
            step_us: tele.map_or(f64::NAN, |t| f64::from(t.step_us)),
            learned_us: f64::NAN,
            plan_offset: 0,
            travelled: plant.travelled(),
            predicted_v: None,
            predicted_omega: None,
            posterior: tele.map_or(Vec::new(), |t| {
                t.probabilities[..usize::from(t.models).min(4)]
                    .iter()
                    .map(|&p| f64::from(p))
                    .collect()
            }),
            online: tele.map_or([[f64::NAN; 3]; 2], |t| {
                [0, 1].map(|c| {
                    [
                        f64::from(t.weights[c][0]),
                        f64::from(t.weights[c][1]),
                        f64::from(t.noise_variance[c]),
                    ]
                })
            }),
        });
        if finished {
            break;
        }
        plant.step(
            Twist {
                v: f64::from(cmd.v),
                omega: f64::from(cmd.omega),
            },
            dt,
        );
        t.advance(100_000);
    }
    if over_can {
        let c = t.can().context("no CAN link to the node")?;
        can_requests
            .mode(c, Mode::Stop)
            .context("stopping the node over CAN")?;
    } else {
        let stop = link.frame(&HostMessage::Mode(Mode::Stop));
        request(t, &mut link, &stop).context("stopping the node")?;
    }
    Ok(Driven {
        records,
        missed,
        watchdog,
    })
}

/// Reads until the command and the telemetry answering `seq` are in.
fn answer(
    t: &mut dyn Transport,
    link: &mut HostLink,
    seq: u16,
) -> anyhow::Result<(Option<CommandMsg>, Option<Telemetry>)> {
    let deadline = Instant::now() + LINK_TIMEOUT;
    let (mut cmd, mut tele) = (None, None);
    while Instant::now() < deadline {
        for r in link.receive(&t.recv(Duration::from_millis(500))?) {
            match r.msg {
                NodeMessage::Command(c) if c.answers == seq => cmd = Some(c),
                NodeMessage::Telemetry(x) if x.answers == seq => tele = Some(x),
                _ => {}
            }
        }
        if cmd.is_some() && tele.is_some() {
            break;
        }
    }
    Ok((cmd, tele))
}

/// The step report the demo's scoring reads, from what the wire carries.
pub(crate) fn report_of(c: &CommandMsg, t: Option<&Telemetry>) -> StepReport<f64> {
    let mode = match c.flags & command_flags::STEP_MODE_MASK {
        0 => StepMode::Optimal,
        1 => StepMode::Fallback(1),
        2 => StepMode::Stopping,
        _ => StepMode::Finished,
    };
    let smpc = t.filter(|t| t.solver_status != 255).map(|t| SmpcInfo {
        qp_status: match t.solver_status {
            0 => QpStatus::Optimal,
            1 => QpStatus::IterationLimit,
            2 => QpStatus::Infeasible,
            _ => QpStatus::NumericalFailure,
        },
        qp_iterations: u32::from(t.qp_iterations),
        passes: 0,
        accepted: 0,
        warm_start_held: 0,
        hessian_refreshes: 0,
        merit_initial: f64::NAN,
        merit_final: f64::NAN,
        max_violation: f64::NAN,
    });
    StepReport {
        command: Cmd {
            v: f64::from(c.v),
            omega: f64::from(c.omega),
        },
        mode,
        measurement: if c.flags & command_flags::MEASUREMENT_USED != 0 {
            MeasurementStatus::Valid
        } else {
            MeasurementStatus::NotFinite
        },
        active: t.map_or(0, |t| usize::from(t.active)),
        switched: None,
        smpc,
        smpc_error: None,
        features: [0.0; 2],
        inversion_residual: [0.0; 2],
        progress: t.map_or(f64::NAN, |t| f64::from(t.progress)),
        lateral_error: t.map_or(f64::NAN, |t| f64::from(t.lateral_error)),
        log_likelihood: f64::NAN,
    }
}

/// Stage 1.
fn build_firmware(dir: &FsPath) -> anyhow::Result<PathBuf> {
    eprintln!("hil: building the firmware in {}", dir.display());
    let status = Command::new("cargo")
        .args(["build", "--release", "--quiet"])
        .current_dir(dir)
        // The host workspace's settings must not leak into the firmware's.
        .env_remove("RUSTFLAGS")
        .env_remove("CARGO_TARGET_DIR")
        .status()
        .context("running cargo for the firmware")?;
    if !status.success() {
        bail!("the firmware did not build ({status})");
    }
    let elf = dir.join("target/thumbv7em-none-eabihf/release/infeat-firmware");
    if !elf.exists() {
        bail!("the firmware build left no {}", elf.display());
    }
    Ok(elf)
}

/// A QEMU process that is killed when dropped.
struct Qemu {
    child: Child,
    lines: mpsc::Receiver<String>,
}

impl Drop for Qemu {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

impl Qemu {
    /// The next line of semihosting output that starts with `prefix`.
    fn line(&self, prefix: &str, timeout: Duration) -> anyhow::Result<String> {
        let deadline = Instant::now() + timeout;
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            match self.lines.recv_timeout(left) {
                Ok(l) if l.starts_with(prefix) => return Ok(l),
                Ok(l) if l.contains("infeat-firmware: error") || l.contains("panic") => {
                    bail!("the firmware failed: {l}")
                }
                Ok(_) => {}
                Err(_) => bail!("no {prefix:?} line from the firmware within {timeout:?}"),
            }
        }
    }
}

fn free_port() -> anyhow::Result<u16> {
    let l = TcpListener::bind("127.0.0.1:0").context("finding a free port")?;
    Ok(l.local_addr()?.port())
}

fn connect(port: u16, what: &str) -> anyhow::Result<TcpStream> {
    let addr: SocketAddr = ([127, 0, 0, 1], port).into();
    let deadline = Instant::now() + Duration::from_secs(20);
    let stream = loop {
        match TcpStream::connect(addr) {
            Ok(s) => break s,
            Err(_) if Instant::now() < deadline => std::thread::sleep(Duration::from_millis(50)),
            Err(e) => return Err(e).with_context(|| format!("connecting to QEMU's {what}")),
        }
    };
    stream.set_nodelay(true)?;
    Ok(stream)
}

/// Stage 2: QEMU with UART0 and UART1 on local TCP ports; a connection to
/// UART0, and to UART1 when `can`.
fn launch_qemu(elf: &FsPath, can: bool) -> anyhow::Result<(Qemu, TcpStream, Option<TcpStream>)> {
    let port = free_port()?;
    let port1 = free_port()?;
    let mut child = Command::new("qemu-system-arm")
        .args([
            "-machine",
            "mps2-an386",
            "-nographic",
            "-monitor",
            "none",
            "-semihosting-config",
            "enable=on,target=native",
            "-icount",
            "shift=0",
            "-chardev",
            &format!("socket,id=uart0,host=127.0.0.1,port={port},server=on,wait=off"),
            "-serial",
            "chardev:uart0",
            "-chardev",
            &format!("socket,id=uart1,host=127.0.0.1,port={port1},server=on,wait=off"),
            "-serial",
            "chardev:uart1",
            "-kernel",
        ])
        .arg(elf)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
        .context("starting qemu-system-arm (apt-get install qemu-system-arm)")?;
    let stdout = child.stdout.take().context("QEMU's standard output")?;
    let (tx, lines) = mpsc::channel();
    std::thread::spawn(move || {
        for line in BufReader::new(stdout).lines().map_while(Result::ok) {
            if tx.send(line).is_err() {
                break;
            }
        }
    });
    let qemu = Qemu { child, lines };
    let uart0 = connect(port, "UART0")?;
    let uart1 = if can {
        Some(connect(port1, "UART1")?)
    } else {
        None
    };
    Ok((qemu, uart0, uart1))
}

fn field(line: &str, key: &str) -> anyhow::Result<u64> {
    line.split_whitespace()
        .find_map(|kv| kv.strip_prefix(key).and_then(|v| v.strip_prefix('=')))
        .with_context(|| format!("no {key} in {line:?}"))?
        .parse()
        .with_context(|| format!("{key} in {line:?}"))
}

/// Flash and RAM bytes of the firmware's ELF, by section.
fn elf_sizes(elf: &FsPath) -> anyhow::Result<(u64, u64)> {
    use object::{Object, ObjectSection};
    let data = std::fs::read(elf).with_context(|| format!("reading {}", elf.display()))?;
    let file = object::File::parse(&*data).context("parsing the firmware ELF")?;
    let size = |name: &str| file.section_by_name(name).map_or(0, |s| s.size());
    let data_len = size(".data");
    let flash = size(".vector_table") + size(".text") + size(".rodata") + data_len;
    let ram = data_len + size(".bss") + size(".uninit");
    Ok((flash, ram))
}

/// Runs the pipeline in the module docs and writes `summary.json`.
pub fn run_hil(cfg: &HilConfig) -> anyhow::Result<HilSummary> {
    let over_can = cfg.link == Link::Can;
    let link_name = if over_can { "can" } else { "serial" };
    std::fs::create_dir_all(&cfg.out).with_context(|| format!("creating {}", cfg.out.display()))?;
    let course = test_course();
    let smpc = infeat::smpc::SmpcConfig::<f64>::default();

    let (driven, firmware) = match &cfg.target {
        Target::Qemu => {
            let elf = build_firmware(&cfg.firmware_dir)?;
            let (qemu, stream, uart1) = launch_qemu(&elf, over_can)?;
            let cal = qemu.line("infeat-firmware: calibration", Duration::from_secs(30))?;
            let instructions = field(&cal, "instructions")? as f64;
            let ns = field(&cal, "ticks")? as f64 * 1e9 / field(&cal, "cpu_hz")? as f64;
            let boot = qemu.line("infeat-firmware: configured", Duration::from_secs(30))?;
            eprintln!("hil: firmware up ({cal}); driving the course over the {link_name} link");
            let mut t = TcpTransport(stream, uart1.map(SlcanTcp::new));
            let t0 = Instant::now();
            let driven = drive(&mut t, over_can, &course, cfg, cfg.upload_key.as_ref())?;
            if let Some(c) = t.can() {
                write_candump(&cfg.out, c.candump())?;
            }
            eprintln!(
                "hil: {} steps in {:.1} s of host time",
                driven.records.len(),
                t0.elapsed().as_secs_f64()
            );
            let report = qemu.line("infeat-firmware: report", Duration::from_secs(30))?;
            let (flash, ram) = elf_sizes(&elf)?;
            let boot_stack = field(&boot, "stack_peak_bytes")?;
            let run_stack = field(&report, "stack_peak_bytes")?;
            let per_ns = instructions / ns;
            let mut instr: Vec<f64> = driven
                .records
                .iter()
                .filter(|r| r.report.mode == StepMode::Optimal)
                .map(|r| r.step_us * 1000.0 * per_ns)
                .collect();
            let fw = FirmwareFigures {
                instructions_per_step_p50: nearest_rank(&mut instr, 0.50),
                instructions_per_step_p99: nearest_rank(&mut instr, 0.99),
                instructions_per_step_max: nearest_rank(&mut instr, 1.0),
                stack_peak_bytes: boot_stack.max(run_stack),
                stack_peak_boot_bytes: boot_stack,
                stack_peak_run_bytes: run_stack,
                flash_bytes: flash,
                ram_bytes: ram,
                calibration_instructions_per_ns: per_ns,
                sample_busy_max_us: field(&report, "sample_busy_max_us")?,
            };
            (driven, Some(fw))
        }
        Target::Tcp(addr) => {
            let stream =
                TcpStream::connect(addr).with_context(|| format!("connecting to {addr}"))?;
            stream.set_nodelay(true)?;
            if over_can {
                bail!("a node behind TCP speaks the serial protocol only; use --link serial");
            }
            let mut t = TcpTransport(stream, None);
            (
                drive(&mut t, false, &course, cfg, cfg.upload_key.as_ref())?,
                None,
            )
        }
    };
    eprintln!("hil: the same course in-process (f32) for the agreement check");
    let mut local = InProcess::new(over_can)?;
    let reference = drive(&mut local, over_can, &course, cfg, None)?;

    let run = analyse("MM", &driven.records, &course, &smpc)?.summary;
    let in_process = analyse("MM", &reference.records, &course, &smpc)?.summary;
    let summary = HilSummary {
        target: match &cfg.target {
            Target::Qemu => "qemu".into(),
            Target::Tcp(a) => format!("tcp:{a}"),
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
    };
    let path = cfg.out.join("summary.json");
    std::fs::write(&path, serde_json::to_string_pretty(&summary)? + "\n")
        .with_context(|| format!("writing {}", path.display()))?;
    Ok(summary)
}
