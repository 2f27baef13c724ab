//! Fault injection: the firmware's node (in `f32`, on the host, on a
//! virtual clock) driven around a course over the serial protocol or the
//! CAN link while the link, the state estimates, the plant or the host's
//! requests misbehave — one run per scenario of [`scenarios::table`].
//!
//! The pipeline of [`run_faults`], per scenario:
//!
//! 1. **set up** over a clean link: the course uploaded, the node started;
//! 2. **drive**: each 100 ms sample the host measures the plant, sends the
//!    estimate (through the scenario's faults) and any request, the node
//!    answers, the plant moves under the last command that reached it
//!    (a drive holds its last command), and the node is polled every
//!    10 ms in between (its watchdog and heartbeat). The host restarts a
//!    node its watchdog stopped, as a supervising host would;
//! 3. **score**: every command the node *sent* (before the link's faults)
//!    against its limits and its per-sample step, the stops and the
//!    recovery, the true path against the course;
//! 4. **judge** each rule of [`Rules`], and write `faults.json` and
//!    `faults.md`.
//!
//! A scenario runs under `catch_unwind`: a panic anywhere in the node is
//! counted in `panics`, not a crash of the run.

pub(crate) mod link;
pub mod scenarios;

use std::collections::VecDeque;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::PathBuf;

use anyhow::{bail, Context};
use infeat::controller::ControllerConfig;
use infeat::protocol::can::{self, CanFrame};
use infeat::protocol::message::{
    command_flags, CommandMsg, HostMessage, Mode, NackCode, NodeConfig, NodeMessage, StateEstimate,
    UploadBegin, UploadChunk, UploadCommit, UploadKind, Variant,
};
use infeat::protocol::serial::crc32;
use infeat::protocol::slcan::{self, SlcanDecoder};
use infeat::protocol::{encode_path, path_upload_len, MAX_CHUNK};
use infeat::{State, Twist};
use serde::Serialize;

use crate::closed_loop::{course_start, test_course, StepRecord};
use crate::hil::{preset_node, report_of, HostNode, FIRMWARE_MODELS};
use crate::link::HostLink;
use crate::plant::{Plant, PlantConfig};
use crate::report::analyse;
use link::Wire;
use scenarios::{Course, EstimateFault, LinkKind, PlantFault, Request, Scenario, Window};

const DT_US: u64 = 100_000;
const TICK_US: u64 = 10_000;
const DT: f64 = 0.1;

/// Samples in a row that must be optimal, on the path, for the node to
/// count as recovered.
const RECOVERED_SAMPLES: usize = 10;
/// Lateral error within which a sample counts as on the path, m.
const RECOVERED_LATERAL_M: f64 = 0.25;
/// A stop not recovered from this long after it ended breaks the rules, s.
pub const UNRECOVERED_AFTER_S: f64 = 10.0;

/// A run of the table.
#[derive(Debug, Clone)]
pub struct FaultsConfig {
    /// Output directory.
    pub out: PathBuf,
    /// Step limit of each scenario (10 Hz).
    pub max_steps: usize,
    /// Seed of the plant and of the faults.
    pub seed: u64,
    /// The plant (its `test` terrain is driven on).
    pub plant: PlantConfig,
    /// Run only the scenarios whose names contain one of these (all when
    /// empty).
    pub only: Vec<String>,
    /// Whether every scenario must finish its course (a full run: enough
    /// steps for a lap).
    pub require_completion: bool,
}

impl FaultsConfig {
    /// The full table, a lap each (at most 3 000 steps), seed 1.
    pub fn new(out: PathBuf) -> Self {
        FaultsConfig {
            out,
            max_steps: 3_000,
            seed: 1,
            plant: PlantConfig::default(),
            only: Vec::new(),
            require_completion: true,
        }
    }
}

/// `[v, ω]` of a command change.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Default)]
pub struct CommandStep {
    /// m/s.
    pub v: f64,
    /// rad/s.
    pub omega: f64,
}

/// What the host's requests of a scenario got.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RequestOutcome {
    /// Bad requests sent (commits of a bad upload, configurations).
    pub bad_sent: usize,
    /// Of them refused with the expected code.
    pub refused: usize,
    /// The expected code.
    pub expected_code: String,
    /// Whether the models and the configuration were as before after every
    /// bad request.
    pub unchanged: bool,
    /// Whether a good request after them was accepted (`null` when none
    /// was sent).
    pub good_accepted: Option<bool>,
}

/// The node's own counts at the end of a scenario.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct NodeCounts {
    /// State estimates received.
    pub states: u32,
    /// Controller steps that planned.
    pub steps: u32,
    /// Requests refused.
    pub nacks: u32,
    /// Frames whose payload did not parse.
    pub bad_payloads: u32,
    /// Frames with an unknown id.
    pub unknown_ids: u32,
    /// Watchdog stops.
    pub watchdog_trips: u32,
    /// Frames or SLCAN lines the link's decoder rejected.
    pub frames_rejected: u32,
}

/// One scenario's line of `faults.json`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FaultEntry {
    /// The scenario.
    pub name: String,
    /// What it does.
    pub summary: String,
    /// `serial` or `can`.
    pub link: LinkKind,
    /// Whether the robot finished the course.
    pub completed: bool,
    /// Largest true lateral error, m.
    pub lateral_max_m: f64,
    /// Samples whose true state broke the SMPC's constraints (lateral,
    /// speed, turn rate).
    pub constraint_violations: usize,
    /// Commands the node sent.
    pub commands: usize,
    /// Of them not finite or outside the command limits.
    pub commands_out_of_limits: usize,
    /// Largest change between two consecutive commands the node sent.
    pub max_command_step: CommandStep,
    /// The documented per-sample limit (`command_step` of the controller).
    pub command_step_limit: CommandStep,
    /// Panics (the scenario ends at the first).
    pub panics: usize,
    /// The panic's message.
    pub panic_message: Option<String>,
    /// Controlled stops begun (the fallback's stop ramp or the watchdog).
    pub safe_stops: usize,
    /// Whether the scenario owes one.
    pub stop_due: bool,
    /// From the end of the disturbance until the node has been optimal and
    /// on the path (within 0.25 m) for 10 samples, s (`null`: no
    /// disturbance to recover from, or never recovered — see `broken_rules`).
    pub recovery_s: Option<f64>,
    /// Controlled stops the scenario did not schedule that the node did
    /// not recover from within [`UNRECOVERED_AFTER_S`].
    pub unrecovered_stops: usize,
    /// Time driven, s.
    pub time_s: f64,
    /// Progress along the course at the end, m, and the course's length.
    pub progress_m: [f64; 2],
    /// Commands that reached the drive.
    pub commands_applied: usize,
    /// Frames lost and bits flipped on the link, both ways.
    pub frames_dropped: usize,
    /// Bits flipped.
    pub bits_flipped: usize,
    /// The node's counts.
    pub node: NodeCounts,
    /// The requests' outcome, for the scenarios that make requests.
    pub requests: Option<RequestOutcome>,
    /// Rules broken (empty: all met).
    pub broken_rules: Vec<String>,
}

/// `faults.json`.
#[derive(Debug, Clone, Serialize)]
pub struct FaultsReport {
    /// Step limit of each scenario.
    pub max_steps: usize,
    /// Seed.
    pub seed: u64,
    /// Whether every rule held in every scenario.
    pub all_rules_met: bool,
    /// The scenarios.
    pub scenarios: Vec<FaultEntry>,
}

/// The rules every scenario is judged by.
#[derive(Debug, Clone, Copy)]
pub struct Rules {
    /// Whether the course must be finished.
    pub require_completion: bool,
}

impl Rules {
    /// The rules `e` breaks.
    pub fn broken(&self, e: &FaultEntry, scenario: &Scenario) -> Vec<String> {
        let mut broken = Vec::new();
        if e.panics > 0 {
            broken.push(format!(
                "panicked: {}",
                e.panic_message.as_deref().unwrap_or("?")
            ));
        }
        if e.commands == 0 {
            broken.push("no command".into());
        }
        if e.commands_out_of_limits > 0 {
            broken.push(format!(
                "{} commands out of limits",
                e.commands_out_of_limits
            ));
        }
        // f32 on the wire, and CAN's scaled signals (1 mm/s, 1 mrad/s).
        let tol = match e.link {
            LinkKind::Serial => 1e-6,
            LinkKind::Can => 1.5e-3,
        };
        let (s, l) = (e.max_command_step, e.command_step_limit);
        if !(s.v <= l.v + tol && s.omega <= l.omega + tol) {
            broken.push(format!(
                "command step {:.4} m/s, {:.4} rad/s beyond the limit {} m/s, {} rad/s",
                s.v, s.omega, l.v, l.omega
            ));
        }
        if scenario.stop_due && e.safe_stops == 0 {
            broken.push("no controlled stop where one was due".into());
        }
        if scenario.disturbance.is_some() && e.recovery_s.is_none() && e.panics == 0 {
            broken.push("did not recover".into());
        }
        if e.unrecovered_stops > 0 {
            broken.push(format!("{} stops not recovered from", e.unrecovered_stops));
        }
        if self.require_completion && !e.completed {
            broken.push("did not finish the course".into());
        }
        if let Some(r) = &e.requests {
            if r.refused != r.bad_sent {
                broken.push(format!(
                    "{} of {} bad requests refused with {}",
                    r.refused, r.bad_sent, r.expected_code
                ));
            }
            if !r.unchanged {
                broken.push("a bad request changed the node".into());
            }
            if r.good_accepted == Some(false) {
                broken.push("the good request after the bad one was refused".into());
            }
        }
        broken
    }
}

/// Runs the table and writes `faults.json` and `faults.md` to `cfg.out`.
pub fn run_faults(cfg: &FaultsConfig) -> anyhow::Result<FaultsReport> {
    std::fs::create_dir_all(&cfg.out).with_context(|| format!("creating {}", cfg.out.display()))?;
    let table: Vec<Scenario> = scenarios::table()
        .into_iter()
        .filter(|s| cfg.only.is_empty() || cfg.only.iter().any(|o| s.name.contains(o.as_str())))
        .collect();
    if table.is_empty() {
        bail!("no scenario matches {:?}", cfg.only);
    }
    let rules = Rules {
        require_completion: cfg.require_completion,
    };
    let mut entries = Vec::with_capacity(table.len());
    for (i, scenario) in table.iter().enumerate() {
        let t0 = std::time::Instant::now();
        let mut entry =
            run_scenario(scenario, cfg).with_context(|| format!("scenario {}", scenario.name))?;
        entry.broken_rules = rules.broken(&entry, scenario);
        eprintln!(
            "faults: [{}/{}] {:<30} {} in {:.1} s",
            i + 1,
            table.len(),
            scenario.name,
            if entry.broken_rules.is_empty() {
                "rules met".to_owned()
            } else {
                format!("BROKEN: {}", entry.broken_rules.join("; "))
            },
            t0.elapsed().as_secs_f64()
        );
        entries.push(entry);
    }
    let report = FaultsReport {
        max_steps: cfg.max_steps,
        seed: cfg.seed,
        all_rules_met: entries.iter().all(|e| e.broken_rules.is_empty()),
        scenarios: entries,
    };
    let json = cfg.out.join("faults.json");
    std::fs::write(&json, serde_json::to_string_pretty(&report)? + "\n")
        .with_context(|| format!("writing {}", json.display()))?;
    let md = cfg.out.join("faults.md");
    std::fs::write(&md, markdown(&report)).with_context(|| format!("writing {}", md.display()))?;
    Ok(report)
}

/// The table as Markdown.
pub fn markdown(r: &FaultsReport) -> String {
    let mut s = String::from(
        "| scenario | link | completed | lateral max m | violations | out of limits | max step v, ω | panics | stops (due) | recovery s | rules |\n\
         |---|---|---|---|---|---|---|---|---|---|---|\n",
    );
    for e in &r.scenarios {
        s += &format!(
            "| {} | {} | {} | {:.3} | {} | {} of {} | {:.3}, {:.3} | {} | {}{} | {} | {} |\n",
            e.name,
            match e.link {
                LinkKind::Serial => "serial",
                LinkKind::Can => "CAN",
            },
            if e.completed { "yes" } else { "no" },
            e.lateral_max_m,
            e.constraint_violations,
            e.commands_out_of_limits,
            e.commands,
            e.max_command_step.v,
            e.max_command_step.omega,
            e.panics,
            e.safe_stops,
            if e.stop_due { " (due)" } else { "" },
            e.recovery_s.map_or("–".to_owned(), |r| format!("{r:.1}")),
            if e.broken_rules.is_empty() {
                "met".to_owned()
            } else {
                format!("**broken**: {}", e.broken_rules.join("; "))
            },
        );
    }
    s
}

/// What the host hears from the node.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Heard {
    Command(CommandMsg),
    Ack { id: u8 },
    Nack { id: u8, code: u8 },
}

/// The node on a virtual clock, the wire both ways, and the host's end of
/// the link.
struct Bench {
    node: Box<HostNode>,
    link: LinkKind,
    now_us: u64,
    /// Bytes on their way to the node, with their arrival time.
    to_node: VecDeque<(u64, Vec<u8>)>,
    up: Wire,
    down: Wire,
    host: HostLink,
    /// Decodes the node's serial frames as sent, before the wire.
    sent_decoder: HostLink,
    node_slcan: SlcanDecoder,
    host_slcan: SlcanDecoder,
    /// Every command the node sent, in order.
    sent: Vec<CommandMsg>,
    heard: Vec<Heard>,
}

impl Bench {
    fn new(link: LinkKind, faults: scenarios::LinkFaults, seed: u64) -> anyhow::Result<Self> {
        Ok(Bench {
            node: preset_node(FIRMWARE_MODELS)?,
            link,
            now_us: 0,
            to_node: VecDeque::new(),
            up: Wire::new(faults, seed ^ 0x5eed_0001),
            down: Wire::new(faults, seed ^ 0x5eed_0002),
            host: HostLink::new(),
            sent_decoder: HostLink::new(),
            node_slcan: SlcanDecoder::new(),
            host_slcan: SlcanDecoder::new(),
            sent: Vec::new(),
            heard: Vec::new(),
        })
    }

    /// The wire frames of a host message: one serial frame, or the SLCAN
    /// lines of its CAN frames (a state as `STATE_POSE` and `STATE_TWIST`,
    /// a mode as `MODE`, anything else as a segmented transfer).
    fn frames_of(&mut self, msg: &HostMessage<'_>) -> Vec<Vec<u8>> {
        match self.link {
            LinkKind::Serial => vec![self.host.frame(msg)],
            LinkKind::Can => {
                let frames: Vec<CanFrame> = match msg {
                    HostMessage::State(s) => {
                        let seq = self.host.next_seq();
                        // Keep the serial numbering in step: CAN states
                        // carry their own sequence number.
                        let _ = self.host.frame(msg);
                        can::encode_state(s, seq).to_vec()
                    }
                    HostMessage::Mode(m) => vec![can::encode_mode(*m)],
                    other => self.host.transfer(other),
                };
                frames.iter().map(slcan_line).collect()
            }
        }
    }

    /// Sends `msg` through the wire's faults, arriving after `delay_us`.
    fn send(&mut self, msg: &HostMessage<'_>, delay_us: u64) {
        for f in self.frames_of(msg) {
            let mut bytes = Vec::new();
            self.up.pass(&f, &mut bytes);
            self.queue(bytes, delay_us);
        }
    }

    /// Sends frames through the wire's faults, now.
    fn pass_all(&mut self, frames: Vec<Vec<u8>>) {
        for f in frames {
            let mut bytes = Vec::new();
            self.up.pass(&f, &mut bytes);
            self.queue(bytes, 0);
        }
    }

    /// Sends `msg` on a clean wire, now.
    fn send_clean(&mut self, msg: &HostMessage<'_>) {
        for f in self.frames_of(msg) {
            self.queue(f, 0);
        }
    }

    fn queue(&mut self, bytes: Vec<u8>, delay_us: u64) {
        let at = self.now_us + delay_us;
        let i = self.to_node.partition_point(|(t, _)| *t <= at);
        self.to_node.insert(i, (at, bytes));
    }

    /// Garbage at line rate, ahead of what is queued now.
    fn flood(&mut self, n: usize) {
        let end = match self.link {
            LinkKind::Serial => 0x00,
            LinkKind::Can => b'\r',
        };
        let g = self.up.garbage(n, end);
        self.queue(g, 0);
    }

    /// Delivers what has arrived by now, polls the node, and hears its
    /// answers through the wire.
    fn tick(&mut self) {
        let now = self.now_us;
        let mut out_serial = Vec::new();
        let mut out_can = Vec::new();
        while self.to_node.front().is_some_and(|(t, _)| *t <= now) {
            let Some((_, bytes)) = self.to_node.pop_front() else {
                break;
            };
            match self.link {
                LinkKind::Serial => self.node.receive(&bytes, &mut || now, &mut |b: &[u8]| {
                    out_serial.push(b.to_vec())
                }),
                LinkKind::Can => {
                    for &c in &bytes {
                        if let Some(frame) = self.node_slcan.push(c) {
                            self.node
                                .receive_can(&frame, &mut || now, &mut |g: &CanFrame| {
                                    out_can.push(*g)
                                });
                        }
                    }
                }
            }
        }
        match self.link {
            LinkKind::Serial => self
                .node
                .poll(&mut || now, &mut |b: &[u8]| out_serial.push(b.to_vec())),
            LinkKind::Can => self
                .node
                .poll_can(&mut || now, &mut |g: &CanFrame| out_can.push(*g)),
        }
        for frame in out_serial {
            for r in self.sent_decoder.receive(&frame) {
                if let NodeMessage::Command(c) = r.msg {
                    self.sent.push(c);
                }
            }
            let mut bytes = Vec::new();
            self.down.pass(&frame, &mut bytes);
            for r in self.host.receive(&bytes) {
                match r.msg {
                    NodeMessage::Command(c) => self.heard.push(Heard::Command(c)),
                    NodeMessage::Ack(a) => self.heard.push(Heard::Ack { id: a.id }),
                    NodeMessage::Nack(n) => self.heard.push(Heard::Nack {
                        id: n.id,
                        code: n.code.code(),
                    }),
                    _ => {}
                }
            }
        }
        for frame in out_can {
            if let Some(c) = command_of(&frame) {
                self.sent.push(c);
            }
            let mut bytes = Vec::new();
            self.down.pass(&slcan_line(&frame), &mut bytes);
            for &c in &bytes {
                let Some(f) = self.host_slcan.push(c) else {
                    continue;
                };
                if let Some(c) = command_of(&f) {
                    self.heard.push(Heard::Command(c));
                } else if let Some([id, _seq, code]) = can::NODE_ACK.decode::<3>(&f) {
                    let id = id as u8;
                    self.heard.push(if code == 0.0 {
                        Heard::Ack { id }
                    } else {
                        Heard::Nack {
                            id,
                            code: code as u8,
                        }
                    });
                }
            }
        }
    }

    fn counts(&self) -> NodeCounts {
        let s = self.node.stats();
        let slcan = self.node_slcan.stats();
        NodeCounts {
            states: s.states,
            steps: s.steps,
            nacks: s.nacks,
            bad_payloads: s.bad_payloads,
            unknown_ids: s.unknown_ids,
            watchdog_trips: s.watchdog_trips,
            frames_rejected: self
                .node
                .decoder_stats()
                .rejected()
                .saturating_add(slcan.malformed)
                .saturating_add(slcan.oversize),
        }
    }

    /// What a bad request must leave as it was: the configuration and the
    /// networks.
    fn fingerprint(&self) -> String {
        let c = self.node.controller();
        format!(
            "{:?}{:?}",
            c.config(),
            c.candidates().each_ref().map(|m| &m.features)
        )
    }
}

fn slcan_line(f: &CanFrame) -> Vec<u8> {
    let mut line = [0u8; slcan::MAX_LINE + 1];
    let n = slcan::encode(f, &mut line);
    line[..n].to_vec()
}

fn command_of(f: &CanFrame) -> Option<CommandMsg> {
    let [v, omega, answers, flags] = can::COMMAND.decode::<4>(f)?;
    Some(CommandMsg {
        v: v as f32,
        omega: omega as f32,
        answers: answers as u16,
        flags: flags as u8,
    })
}

/// The scenario's course.
pub fn course_of(c: Course) -> Vec<[f64; 2]> {
    match c {
        Course::Test => test_course(),
        Course::Hairpin => {
            let r = 1.0;
            let mut pts: Vec<[f64; 2]> = (0..=6).map(|i| [2.5 * f64::from(i), 0.0]).collect();
            for k in 1..16 {
                let a = -std::f64::consts::FRAC_PI_2 + std::f64::consts::PI * f64::from(k) / 16.0;
                pts.push([15.0 + r * a.cos(), r + r * a.sin()]);
            }
            pts.extend((0..=6).rev().map(|i| [2.5 * f64::from(i), 2.0 * r]));
            pts
        }
        Course::SelfCrossing => {
            // Gerono's lemniscate, 24 m wide, once round from its crossing.
            let n = 96;
            (0..=n)
                .map(|k| {
                    let t = std::f64::consts::TAU * f64::from(k) / f64::from(n);
                    [12.0 * t.sin(), 6.0 * t.sin() * t.cos()]
                })
                .collect()
        }
    }
}

/// The messages of a whole upload, with the announced CRC changed by
/// `crc_xor` (0: the right one).
fn upload_messages(kind: UploadKind, data: &[u8], crc_xor: u32) -> Vec<HostMessage<'_>> {
    let mut msgs = vec![HostMessage::UploadBegin(UploadBegin {
        kind,
        length: u32::try_from(data.len()).unwrap_or(u32::MAX),
        crc: crc32(data) ^ crc_xor,
    })];
    for (i, chunk) in data.chunks(MAX_CHUNK).enumerate() {
        msgs.push(HostMessage::UploadChunk(UploadChunk {
            offset: u32::try_from(i * MAX_CHUNK).unwrap_or(u32::MAX),
            data: chunk,
        }));
    }
    msgs.push(HostMessage::UploadCommit(UploadCommit { kind }));
    msgs
}

/// The node's configuration message for `c`.
pub(crate) fn node_config_of(c: &ControllerConfig<f32, 2>, watchdog_samples: u8) -> NodeConfig {
    let w = &c.smpc.weights;
    NodeConfig {
        speed_limits: [c.command_limits[0].lo, c.command_limits[0].hi],
        turn_rate_limits: [c.command_limits[1].lo, c.command_limits[1].hi],
        command_step: c.command_step,
        stop_rate: c.stop_rate,
        weights: [
            w.contouring,
            w.lag,
            w.heading,
            w.speed,
            w.turn_rate,
            w.accel[0],
            w.accel[1],
            w.jerk[0],
            w.jerk[1],
            w.terminal,
        ],
        stale_after: c.stale_after,
        watchdog_samples,
        variant: Variant::AsBuilt,
    }
}

/// The configurations of [`Request::ConfigOutOfRange`].
fn bad_configs(good: &NodeConfig) -> Vec<NodeConfig> {
    let mut v = Vec::new();
    let mut c = *good;
    c.speed_limits = [c.speed_limits[1], c.speed_limits[0]];
    v.push(c);
    let mut c = *good;
    c.speed_limits[1] = f32::INFINITY;
    v.push(c);
    let mut c = *good;
    c.weights[0] = f32::NAN;
    v.push(c);
    let mut c = *good;
    c.command_step[0] = -0.2;
    v.push(c);
    let mut c = *good;
    c.stop_rate = [50.0, 50.0];
    v.push(c);
    let mut c = *good;
    c.watchdog_samples = 0;
    v.push(c);
    // Beyond the commands the model file's networks were trained on.
    let mut c = *good;
    c.speed_limits[1] *= 10.0;
    v.push(c);
    let mut c = *good;
    c.turn_rate_limits[0] *= 10.0;
    v.push(c);
    // Limits without zero: the controlled stop could not be commanded.
    let mut c = *good;
    c.speed_limits[0] = 0.3;
    v.push(c);
    v
}

/// A request being made over the samples of a run: its frames, each with
/// the sample it goes out at, and what came back.
struct RequestPlan {
    pending: VecDeque<(usize, Vec<u8>)>,
    /// The message whose answers count: the commit, or the configuration.
    answered_id: u8,
    expected: NackCode,
    /// Bad commits or configurations sent; the good one, if any, follows.
    bad_sent: usize,
    good_sent: bool,
    /// Answers to `answered_id` heard so far.
    answers: usize,
    refused: usize,
    good_accepted: Option<bool>,
    /// The first sample of the good request: the node may change from
    /// there on.
    good_from: usize,
}

/// Chunks a host sends per sample: about what a 115 200 baud line carries
/// beside the estimates.
const CHUNKS_PER_SAMPLE: usize = 4;

/// Frames the scenario's request, on the samples it goes out at.
fn plan_requests(
    s: &Scenario,
    b: &mut Bench,
    config: &ControllerConfig<f32, 2>,
) -> anyhow::Result<Option<RequestPlan>> {
    let sample = |at_s: f64| (at_s / DT).round() as usize;
    let mut plan = RequestPlan {
        pending: VecDeque::new(),
        answered_id: HostMessage::UploadCommit(UploadCommit {
            kind: UploadKind::Model,
        })
        .id(),
        expected: NackCode::BadChecksum,
        bad_sent: 0,
        good_sent: false,
        answers: 0,
        refused: 0,
        good_accepted: None,
        good_from: usize::MAX,
    };
    fn put(b: &mut Bench, plan: &mut RequestPlan, at: usize, msgs: &[HostMessage<'_>]) {
        for (i, m) in msgs.iter().enumerate() {
            for f in b.frames_of(m) {
                plan.pending.push_back((at + i / CHUNKS_PER_SAMPLE, f));
            }
        }
    }
    match s.request {
        Request::None => return Ok(None),
        Request::ModelUploadCutOff { at_s } => {
            let msgs = upload_messages(UploadKind::Model, FIRMWARE_MODELS, 0);
            let half = msgs.len() / 2;
            put(b, &mut plan, sample(at_s), &msgs[..half]);
            plan.good_from = sample(at_s + 5.0);
            let at = plan.good_from;
            put(b, &mut plan, at, &msgs);
            plan.good_sent = true;
        }
        Request::ModelUploadBadChecksum { at_s } => {
            let msgs = upload_messages(UploadKind::Model, FIRMWARE_MODELS, 1);
            put(b, &mut plan, sample(at_s), &msgs);
            plan.bad_sent = 1;
        }
        Request::ConfigOutOfRange { at_s } => {
            let good = node_config_of(config, b.node_settings_watchdog());
            plan.answered_id = HostMessage::Config(good).id();
            plan.expected = NackCode::BadConfig;
            let bad = bad_configs(&good);
            for (i, c) in bad.iter().enumerate() {
                put(b, &mut plan, sample(at_s) + i, &[HostMessage::Config(*c)]);
            }
            plan.bad_sent = bad.len();
            // The good configuration after them, which must be taken.
            plan.good_from = sample(at_s) + bad.len() + 1;
            let at = plan.good_from;
            put(b, &mut plan, at, &[HostMessage::Config(good)]);
            plan.good_sent = true;
        }
    }
    Ok(Some(plan))
}

impl Bench {
    /// The watchdog the preset node runs with.
    fn node_settings_watchdog(&self) -> u8 {
        infeat::node::NodeSettings::DEFAULT.watchdog_samples
    }
}

/// The host's side of supervision: a node whose watchdog stopped it, or
/// that is not in `Start`, is started again.
fn supervise(b: &mut Bench, last: Option<&CommandMsg>) {
    let Some(c) = last else {
        return;
    };
    let mode = (c.flags >> command_flags::NODE_MODE_SHIFT) & command_flags::NODE_MODE_MASK;
    if c.flags & command_flags::WATCHDOG != 0 || mode != Mode::Start.code() {
        b.send(&HostMessage::Mode(Mode::Start), 0);
    }
}

/// The estimate of sample `k` after the scenario's estimate faults.
fn estimate_of(
    m: &State<f64>,
    k: usize,
    s: &Scenario,
    b: &mut Bench,
    frozen: &mut Option<StateEstimate>,
) -> StateEstimate {
    let t = k as f64 * DT;
    let mut e = StateEstimate {
        stamp_us: k as u64 * DT_US,
        pose: [m.pose.x as f32, m.pose.y as f32, m.pose.theta as f32],
        twist: [m.twist.v as f32, m.twist.omega as f32],
        std: None,
    };
    match s.estimate {
        // The draws happen in the guards, once per estimate.
        EstimateFault::Outliers {
            probability,
            jump_m,
        } if b.up.chance() < probability => {
            let a = b.up.angle();
            e.pose[0] += (jump_m * a.cos()) as f32;
            e.pose[1] += (jump_m * a.sin()) as f32;
        }
        EstimateFault::NotANumber { probability, burst }
            if burst.contains(t) || b.up.chance() < probability =>
        {
            e.pose[0] = f32::NAN;
        }
        EstimateFault::Frozen(w) => {
            if w.contains(t) {
                if let Some(f) = frozen {
                    // A frozen estimator still publishes, with fresh stamps.
                    return StateEstimate {
                        stamp_us: e.stamp_us,
                        ..*f
                    };
                }
            }
            *frozen = Some(e);
        }
        _ => {}
    }
    e
}

/// Sends the estimate through the scenario's duplication, delay or
/// reordering.
fn send_estimate(
    b: &mut Bench,
    s: &Scenario,
    e: StateEstimate,
    held_back: &mut Option<Vec<Vec<u8>>>,
) {
    let msg = HostMessage::State(e);
    match s.estimate {
        EstimateFault::Duplicated(p) => {
            let twice = b.up.chance() < p;
            for f in b.frames_of(&msg) {
                for _ in 0..(1 + usize::from(twice)) {
                    let mut out = Vec::new();
                    b.up.pass(&f, &mut out);
                    b.queue(out, 0);
                }
            }
        }
        EstimateFault::Delayed {
            probability,
            delay_ms,
        } => {
            let late = b.up.chance() < probability;
            b.send(&msg, if late { delay_ms * 1000 } else { 0 });
        }
        EstimateFault::Reordered(p) => {
            // Framed now, numbered now: held back, it arrives after a newer
            // frame, as a link that reorders delivers it.
            let frames = b.frames_of(&msg);
            if let Some(h) = held_back.take() {
                b.pass_all(frames);
                b.pass_all(h);
            } else if b.up.chance() < p {
                *held_back = Some(frames);
            } else {
                b.pass_all(frames);
            }
        }
        _ => b.send(&msg, 0),
    }
}

/// Takes what the host heard: the last command reaches the drive, and the
/// answers to the scenario's request are scored.
fn absorb(
    heard: &[Heard],
    applied: &mut Option<CommandMsg>,
    applied_count: &mut usize,
    mut plan: Option<&mut RequestPlan>,
) {
    for h in heard {
        match *h {
            Heard::Command(c) => {
                *applied = Some(c);
                *applied_count += 1;
            }
            Heard::Ack { id } | Heard::Nack { id, .. } => {
                let Some(p) = plan.as_deref_mut() else {
                    continue;
                };
                if id != p.answered_id {
                    continue;
                }
                let i = p.answers;
                p.answers += 1;
                if i < p.bad_sent {
                    if matches!(*h, Heard::Nack { code, .. } if code == p.expected.code()) {
                        p.refused += 1;
                    }
                } else if i == p.bad_sent && p.good_sent {
                    p.good_accepted = Some(matches!(h, Heard::Ack { .. }));
                }
            }
        }
    }
}

/// From the end of disturbance `w` until the node has been optimal (no
/// fallback, stop or watchdog), on the path and back at speed (80 % of its
/// mean true speed over the 2 s before `w`) for [`RECOVERED_SAMPLES`]
/// samples, s.
fn recovery(records: &[StepRecord], flags: &[u8], lateral: &[f64], w: Window) -> Option<f64> {
    let before: Vec<f64> = records
        .iter()
        .filter(|r| r.t >= w.from_s - 2.0 && r.t < w.from_s)
        .map(|r| r.state.twist.v)
        .collect();
    let speed = 0.8 * before.iter().sum::<f64>() / before.len().max(1) as f64;
    let n = records.len().min(lateral.len()).min(flags.len());
    let finished = |i: usize| flags[i] & command_flags::STEP_MODE_MASK == 3;
    let good = |i: usize| {
        let mode = flags[i] & command_flags::STEP_MODE_MASK;
        (mode == 0 || mode == 3)
            && flags[i] & command_flags::WATCHDOG == 0
            && lateral[i].abs() < RECOVERED_LATERAL_M
            && (records[i].state.twist.v >= speed || finished(i))
    };
    (0..n)
        .filter(|&i| records[i].t >= w.to_s - 1e-9)
        .find(|&i| {
            let end = (i + RECOVERED_SAMPLES).min(n);
            // A run that finished in the meantime counts as recovered.
            (i..end).all(good) && (end - i == RECOVERED_SAMPLES || finished(end - 1))
        })
        .map(|i| records[i].t - w.to_s)
}

/// A scenario's entry, or the panic it ended in.
fn run_scenario(s: &Scenario, cfg: &FaultsConfig) -> anyhow::Result<FaultEntry> {
    match catch_unwind(AssertUnwindSafe(|| drive(s, cfg))) {
        Ok(r) => r,
        Err(p) => {
            let msg = p
                .downcast_ref::<String>()
                .cloned()
                .or_else(|| p.downcast_ref::<&str>().map(|s| (*s).to_owned()))
                .unwrap_or_else(|| "a panic without a message".into());
            Ok(FaultEntry {
                name: s.name.into(),
                summary: s.summary.into(),
                link: s.link,
                completed: false,
                lateral_max_m: f64::NAN,
                constraint_violations: 0,
                commands: 0,
                commands_out_of_limits: 0,
                max_command_step: CommandStep::default(),
                command_step_limit: CommandStep::default(),
                panics: 1,
                panic_message: Some(msg),
                safe_stops: 0,
                stop_due: s.stop_due,
                recovery_s: None,
                unrecovered_stops: 0,
                time_s: 0.0,
                progress_m: [0.0, 0.0],
                commands_applied: 0,
                frames_dropped: 0,
                bits_flipped: 0,
                node: NodeCounts {
                    states: 0,
                    steps: 0,
                    nacks: 0,
                    bad_payloads: 0,
                    unknown_ids: 0,
                    watchdog_trips: 0,
                    frames_rejected: 0,
                },
                requests: None,
                broken_rules: Vec::new(),
            })
        }
    }
}

/// Stage 1: the course and the start, on a clean wire.
fn set_up(b: &mut Bench, course: &[[f64; 2]]) -> anyhow::Result<()> {
    let mut data = vec![0u8; path_upload_len(course.len())];
    encode_path(course, &mut data).map_err(|e| anyhow::anyhow!("course: {e}"))?;
    let msgs = upload_messages(UploadKind::Path, &data, 0);
    for m in msgs.iter().chain([&HostMessage::Mode(Mode::Start)]) {
        b.send_clean(m);
        b.tick();
        match b.heard.pop() {
            Some(Heard::Ack { .. }) => {}
            other => bail!("setting up: message {:#04x} answered {other:?}", m.id()),
        }
    }
    b.heard.clear();
    Ok(())
}

/// Stages 2 and 3.
fn drive(s: &Scenario, cfg: &FaultsConfig) -> anyhow::Result<FaultEntry> {
    let course = course_of(s.course);
    let mut b = Bench::new(s.link, s.link_faults, cfg.seed)?;
    set_up(&mut b, &course)?;

    let mut vehicle = cfg.plant.vehicle;
    if let PlantFault::TorqueLimit(f) = s.plant {
        vehicle.torque_limit *= f;
    }
    let mut plant = Plant::checked(
        vehicle,
        cfg.plant.terrains.test.clone(),
        course_start(&course),
        cfg.plant.sensing,
        cfg.seed,
    )?;

    let config = *b.node.controller().config();
    let limits = config.command_limits;
    let step_limit = CommandStep {
        v: f64::from(config.command_step[0]),
        omega: f64::from(config.command_step[1]),
    };
    let mut requests = plan_requests(s, &mut b, &config)?;
    let before = b.fingerprint();
    let mut unchanged = true;

    let mut records: Vec<StepRecord> = Vec::new();
    let mut flags: Vec<u8> = Vec::new();
    let mut applied: Option<CommandMsg> = None;
    let mut commands_applied = 0;
    let mut held_back: Option<Vec<Vec<u8>>> = None;
    let mut frozen: Option<StateEstimate> = None;
    let mut finished = false;
    for k in 0..cfg.max_steps {
        let t = k as f64 * DT;
        b.now_us = k as u64 * DT_US;
        if let PlantFault::TerrainChange { at_s, terrain } = s.plant {
            if (t - at_s).abs() < DT / 2.0 {
                let ground = cfg
                    .plant
                    .terrains
                    .get(terrain)
                    .with_context(|| format!("no terrain {terrain:?} in the plant file"))?;
                plant.set_terrain(ground.clone());
            }
        }
        let truth = plant.state();
        let measured = plant.measure();
        let silent = s.link_faults.host_silent.is_some_and(|w| w.contains(t));
        if !silent {
            supervise(&mut b, applied.as_ref());
            if let Some(r) = requests.as_mut() {
                while r.pending.front().is_some_and(|(at, _)| *at <= k) {
                    if let Some((_, bytes)) = r.pending.pop_front() {
                        let mut out = Vec::new();
                        b.up.pass(&bytes, &mut out);
                        b.queue(out, 0);
                    }
                }
            }
            let flood = s.link_faults.flood_bytes;
            if flood > 0 {
                b.flood(flood / 2);
            }
            let estimate = estimate_of(&measured, k, s, &mut b, &mut frozen);
            send_estimate(&mut b, s, estimate, &mut held_back);
            if flood > 0 {
                b.flood(flood - flood / 2);
            }
        }
        b.tick();
        let heard = std::mem::take(&mut b.heard);
        absorb(
            &heard,
            &mut applied,
            &mut commands_applied,
            requests.as_mut(),
        );
        // The drive holds the last command that reached it (zero before
        // the first).
        let cmd = applied.unwrap_or(CommandMsg {
            v: 0.0,
            omega: 0.0,
            answers: 0,
            flags: 0,
        });
        records.push(StepRecord {
            t,
            state: truth,
            measured,
            report: report_of(&cmd, None),
            step_us: f64::NAN,
            learned_us: f64::NAN,
            plan_offset: 0,
            travelled: plant.travelled(),
            predicted_v: None,
            predicted_omega: None,
            posterior: Vec::new(),
            online: [[f64::NAN; 3]; 2],
        });
        flags.push(cmd.flags);
        if requests.as_ref().is_some_and(|r| k < r.good_from) {
            unchanged &= b.fingerprint() == before;
        }
        if cmd.flags & command_flags::STEP_MODE_MASK == 3 {
            finished = true;
            break;
        }
        plant.step(
            Twist {
                v: f64::from(cmd.v),
                omega: f64::from(cmd.omega),
            },
            DT,
        );
        for j in 1..(DT_US / TICK_US) {
            b.now_us = k as u64 * DT_US + j * TICK_US;
            b.tick();
            let heard = std::mem::take(&mut b.heard);
            absorb(
                &heard,
                &mut applied,
                &mut commands_applied,
                requests.as_mut(),
            );
        }
    }
    score(
        s,
        &b,
        &course,
        &records,
        &flags,
        Score {
            log: cfg.out.join(format!("{}.csv", s.name)),
            limits,
            step_limit,
            unchanged,
            finished,
            commands_applied,
            requests,
        },
    )
}

/// What [`drive`] hands to [`score`] besides the records.
struct Score {
    /// Where the scenario's log goes.
    log: PathBuf,
    limits: [infeat::Interval<f32>; 2],
    step_limit: CommandStep,
    unchanged: bool,
    finished: bool,
    commands_applied: usize,
    requests: Option<RequestPlan>,
}

/// Stage 3: the entry of a driven scenario.
fn score(
    s: &Scenario,
    b: &Bench,
    course: &[[f64; 2]],
    records: &[StepRecord],
    flags: &[u8],
    x: Score,
) -> anyhow::Result<FaultEntry> {
    let smpc = infeat::smpc::SmpcConfig::<f64>::default();
    let analysis = analyse(s.name, records, course, &smpc)?;
    let lateral: Vec<f64> = analysis.samples.iter().map(|m| m.lateral).collect();
    let lim = x.limits;
    let out_of_limits = b
        .sent
        .iter()
        .filter(|c| !(lim[0].contains(c.v) && lim[1].contains(c.omega)))
        .count();
    let mut max_step = CommandStep::default();
    for w in b.sent.windows(2) {
        // NaN makes the step NaN, which no limit admits.
        let dv = f64::from((w[1].v - w[0].v).abs());
        let dw = f64::from((w[1].omega - w[0].omega).abs());
        max_step.v = if dv.is_nan() {
            f64::NAN
        } else {
            max_step.v.max(dv)
        };
        max_step.omega = if dw.is_nan() {
            f64::NAN
        } else {
            max_step.omega.max(dw)
        };
    }
    let stopping = |c: &CommandMsg| {
        c.flags & command_flags::STEP_MODE_MASK == 2 || c.flags & command_flags::WATCHDOG != 0
    };
    let mut safe_stops = 0;
    let mut was = false;
    for c in &b.sent {
        let now = stopping(c);
        safe_stops += usize::from(now && !was);
        was = now;
    }
    write_log(&x.log, records, flags, &lateral)?;
    // A scheduled disturbance counts from its end; a stop the scenario did
    // not schedule (a watchdog trip under lost frames) from the stop's end,
    // the slowest of them.
    let (recovery_s, unrecovered_stops) = match s.disturbance {
        Some(w) => (recovery(records, flags, &lateral, w), 0),
        None => {
            let mut worst: Option<f64> = None;
            let mut unrecovered = 0;
            for w in stop_episodes(records, flags) {
                let end = records.last().map_or(0.0, |r| r.t);
                match recovery(records, flags, &lateral, w) {
                    Some(r) => worst = Some(worst.map_or(r, |x| x.max(r))),
                    // A run cut short may end before the recovery could.
                    None if end - w.to_s > UNRECOVERED_AFTER_S => unrecovered += 1,
                    None => {}
                }
            }
            (worst, unrecovered)
        }
    };
    let requests = x.requests.map(|r| RequestOutcome {
        bad_sent: r.bad_sent,
        refused: r.refused,
        expected_code: format!("{:?}", r.expected),
        unchanged: x.unchanged,
        good_accepted: r.good_sent.then_some(r.good_accepted.unwrap_or(false)),
    });
    Ok(FaultEntry {
        name: s.name.into(),
        summary: s.summary.into(),
        link: s.link,
        completed: x.finished,
        lateral_max_m: analysis.summary.lateral_max_m,
        constraint_violations: analysis.summary.constraint_violations,
        commands: b.sent.len(),
        commands_out_of_limits: out_of_limits,
        max_command_step: max_step,
        command_step_limit: x.step_limit,
        panics: 0,
        panic_message: None,
        safe_stops,
        stop_due: s.stop_due,
        recovery_s,
        unrecovered_stops,
        time_s: records.last().map_or(0.0, |r| r.t),
        progress_m: [
            analysis.samples.last().map_or(0.0, |m| m.progress),
            crate::closed_loop::course_length(course),
        ],
        commands_applied: x.commands_applied,
        frames_dropped: b.up.dropped + b.down.dropped,
        bits_flipped: b.up.flipped + b.down.flipped,
        node: b.counts(),
        requests,
        broken_rules: Vec::new(),
    })
}

/// `DIR/<scenario>.csv`: per sample the true state, the command the drive
/// held, its flags and the true lateral error.
fn write_log(
    path: &std::path::Path,
    records: &[StepRecord],
    flags: &[u8],
    lateral: &[f64],
) -> anyhow::Result<()> {
    let mut w =
        csv::Writer::from_path(path).with_context(|| format!("writing {}", path.display()))?;
    w.write_record([
        "t",
        "x",
        "y",
        "theta",
        "v",
        "omega",
        "v_cmd",
        "omega_cmd",
        "flags",
        "lateral",
    ])?;
    for ((r, f), l) in records.iter().zip(flags).zip(lateral) {
        let st = &r.state;
        w.serialize((
            r.t,
            st.pose.x,
            st.pose.y,
            st.pose.theta,
            st.twist.v,
            st.twist.omega,
            r.report.command.v,
            r.report.command.omega,
            f,
            l,
        ))?;
    }
    w.flush()?;
    Ok(())
}

/// The spans over which the drive held a stopping command (the fallback's
/// stop ramp or the watchdog's).
fn stop_episodes(records: &[StepRecord], flags: &[u8]) -> Vec<Window> {
    let stopping =
        |f: u8| f & command_flags::STEP_MODE_MASK == 2 || f & command_flags::WATCHDOG != 0;
    let mut out = Vec::new();
    let mut from = None;
    for (r, &f) in records.iter().zip(flags) {
        match (from, stopping(f)) {
            (None, true) => from = Some(r.t),
            (Some(t0), false) => {
                out.push(Window {
                    from_s: t0,
                    to_s: r.t,
                });
                from = None;
            }
            _ => {}
        }
    }
    if let (Some(t0), Some(last)) = (from, records.last()) {
        out.push(Window {
            from_s: t0,
            to_s: last.t,
        });
    }
    out
}
