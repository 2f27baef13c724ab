//! The bench of a scenario: the node — in-process on a virtual clock, or
//! the firmware in QEMU ([`Chip`]) —, the faulty wire both ways, and the
//! host's end of the link, on either link.
//!
//! The in-process node answers at once; the firmware is waited for: at a
//! sample until the command and telemetry answering its estimate are in,
//! in the set-up until the request is answered.

use std::collections::VecDeque;
use std::time::{Duration, Instant};

use infeat::protocol::can::{self, CanFrame};
use infeat::protocol::message::{CommandMsg, HostMessage, NodeConfig, NodeMessage, Telemetry};
use infeat::protocol::slcan::{self, SlcanDecoder};

use crate::wire::drive::can_telemetry;
use crate::wire::link::{Description, HostLink, NodeTransfers};
use crate::wire::preset::{preset_node, HostNode, FIRMWARE_MODELS};

use super::chip::Chip;
use super::scenarios::{LinkFaults, LinkKind};
use super::NodeCounts;
use crate::wire::impaired::Wire;

/// How long the firmware may take to answer an estimate or a request (a
/// step on a loaded host, or a model file's commit).
const ANSWER_TIMEOUT: Duration = Duration::from_secs(20);

/// What the host hears from the node.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) enum Heard {
    Command(CommandMsg),
    Ack { id: u8 },
    Nack { id: u8, code: u8 },
}

/// The node end of the bench.
pub(super) enum NodeEnd {
    /// The firmware's node in-process, on the bench's virtual clock.
    Host(Box<HostNode>),
    /// The firmware in QEMU.
    Chip(Box<Chip>),
}

/// What the bench waits for from the firmware before a tick ends.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Awaiting {
    Nothing,
    /// An ack or a nack.
    Reply,
    /// The command and the telemetry answering this estimate.
    Step(u16),
    /// The whole description.
    Description,
}

/// The node, the wire both ways, and the host's end of the link.
pub(super) struct Bench {
    pub(super) end: NodeEnd,
    pub(super) link: LinkKind,
    pub(super) now_us: u64,
    /// Bytes on their way to the node, with their arrival time.
    pub(super) to_node: VecDeque<(u64, Vec<u8>)>,
    pub(super) up: Wire,
    pub(super) down: Wire,
    pub(super) host: HostLink,
    /// Decodes the node's serial frames as sent, before the wire.
    pub(super) sent_decoder: HostLink,
    pub(super) node_slcan: SlcanDecoder,
    pub(super) host_slcan: SlcanDecoder,
    /// Every command the node sent, in order.
    pub(super) sent: Vec<CommandMsg>,
    pub(super) heard: Vec<Heard>,
    /// Faults the scenario put into estimates, requests and the plant.
    pub(super) injected: usize,
    /// The last telemetry the node sent.
    pub(super) telemetry: Option<Telemetry>,
    /// The last CAN `TELEMETRY` frame's signals, awaiting its
    /// `TELEMETRY_PATH`.
    can_solver: Option<[f64; 4]>,
    node_transfers: NodeTransfers,
    /// The parts of the node's description heard since the last request.
    described: Vec<NodeMessage>,
    /// The sequence number of the last estimate framed.
    state_seq: Option<u16>,
    awaiting: Awaiting,
}

impl Bench {
    /// The firmware's node in-process.
    pub(super) fn new(link: LinkKind, faults: LinkFaults, seed: u64) -> anyhow::Result<Self> {
        let node = preset_node(FIRMWARE_MODELS)?;
        Ok(Self::with(NodeEnd::Host(node), link, faults, seed))
    }

    /// The firmware in QEMU.
    pub(super) fn on_chip(chip: Chip, link: LinkKind, faults: LinkFaults, seed: u64) -> Self {
        Self::with(NodeEnd::Chip(Box::new(chip)), link, faults, seed)
    }

    fn with(end: NodeEnd, link: LinkKind, faults: LinkFaults, seed: u64) -> Self {
        Bench {
            end,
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
            injected: 0,
            telemetry: None,
            can_solver: None,
            node_transfers: NodeTransfers::default(),
            described: Vec::new(),
            state_seq: None,
            awaiting: Awaiting::Nothing,
        }
    }

    /// The firmware in QEMU, if that is the node.
    pub(super) fn chip(&mut self) -> Option<&mut Chip> {
        match &mut self.end {
            NodeEnd::Chip(c) => Some(c),
            NodeEnd::Host(_) => None,
        }
    }

    /// Whether the node is the firmware in QEMU.
    pub(super) fn is_chip(&self) -> bool {
        matches!(self.end, NodeEnd::Chip(_))
    }

    /// Whether the firmware's link ended (never for the in-process node).
    pub(super) fn is_down(&self) -> bool {
        matches!(&self.end, NodeEnd::Chip(c) if c.down.is_some())
    }

    /// The node's configuration in use.
    pub(super) fn config_message(&self) -> anyhow::Result<NodeConfig> {
        match &self.end {
            NodeEnd::Host(node) => Ok(node.config_message()),
            NodeEnd::Chip(c) => c
                .config
                .ok_or_else(|| anyhow::anyhow!("the firmware has not described itself")),
        }
    }

    /// The node's command limits and its per-sample command step.
    pub(super) fn command_limits(&self) -> anyhow::Result<([infeat::Interval<f32>; 2], [f32; 2])> {
        match &self.end {
            NodeEnd::Host(node) => {
                let c = node.controller().config();
                Ok((c.command_limits, c.command_step))
            }
            NodeEnd::Chip(_) => {
                let c = self.config_message()?;
                let interval = |[lo, hi]: [f32; 2]| infeat::Interval { lo, hi };
                Ok((
                    [interval(c.speed_limits), interval(c.turn_rate_limits)],
                    c.command_step,
                ))
            }
        }
    }

    /// On the chip, the next tick waits for the answer to the request just
    /// sent.
    pub(super) fn await_reply(&mut self) {
        self.awaiting = Awaiting::Reply;
    }

    /// On the chip, the next tick waits for the command and telemetry
    /// answering the estimate just framed (if one was).
    pub(super) fn await_step(&mut self) {
        if let Some(seq) = self.state_seq.take() {
            self.awaiting = Awaiting::Step(seq);
        }
    }

    /// The node's description, asked for on a clean wire.
    pub(super) fn describe(&mut self) -> Option<Description> {
        self.described.clear();
        self.send_clean(&HostMessage::Describe);
        self.awaiting = Awaiting::Description;
        self.tick();
        Description::from_messages(&self.described)
    }

    /// The wire frames of a host message: one serial frame, or the SLCAN
    /// lines of its CAN frames (a state as `STATE_POSE` and `STATE_TWIST`,
    /// a mode as `MODE`, anything else as a segmented transfer).
    pub(super) fn frames_of(&mut self, msg: &HostMessage<'_>) -> Vec<Vec<u8>> {
        match self.link {
            LinkKind::Serial => {
                if matches!(msg, HostMessage::State(_)) {
                    self.state_seq = Some(self.host.next_seq());
                }
                vec![self.host.frame(msg)]
            }
            LinkKind::Can => {
                let frames: Vec<CanFrame> = match msg {
                    HostMessage::State(s) => {
                        let seq = self.host.next_seq();
                        self.state_seq = Some(seq);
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
    pub(super) fn send(&mut self, msg: &HostMessage<'_>, delay_us: u64) {
        for f in self.frames_of(msg) {
            let mut bytes = Vec::new();
            self.up.pass(&f, &mut bytes);
            self.queue(bytes, delay_us);
        }
    }

    /// Sends frames through the wire's faults, now.
    pub(super) fn pass_all(&mut self, frames: Vec<Vec<u8>>) {
        for f in frames {
            let mut bytes = Vec::new();
            self.up.pass(&f, &mut bytes);
            self.queue(bytes, 0);
        }
    }

    /// Sends `msg` on a clean wire, now.
    pub(super) fn send_clean(&mut self, msg: &HostMessage<'_>) {
        for f in self.frames_of(msg) {
            self.queue(f, 0);
        }
    }

    pub(super) fn queue(&mut self, bytes: Vec<u8>, delay_us: u64) {
        let at = self.now_us + delay_us;
        let i = self.to_node.partition_point(|(t, _)| *t <= at);
        self.to_node.insert(i, (at, bytes));
    }

    /// Garbage at line rate, ahead of what is queued now.
    pub(super) fn flood(&mut self, n: usize) {
        let end = match self.link {
            LinkKind::Serial => 0x00,
            LinkKind::Can => b'\r',
        };
        let g = self.up.garbage(n, end);
        self.queue(g, 0);
    }

    /// Delivers what has arrived by now, polls the node (the firmware polls
    /// itself), and hears its answers through the wire.
    pub(super) fn tick(&mut self) {
        let now = self.now_us;
        let mut due = Vec::new();
        while self.to_node.front().is_some_and(|(t, _)| *t <= now) {
            if let Some((_, bytes)) = self.to_node.pop_front() {
                due.push(bytes);
            }
        }
        match &mut self.end {
            NodeEnd::Host(node) => {
                let mut out_serial = Vec::new();
                let mut out_can = Vec::new();
                for bytes in due {
                    match self.link {
                        LinkKind::Serial => node.receive(&bytes, &mut || now, &mut |b: &[u8]| {
                            out_serial.push(b.to_vec())
                        }),
                        LinkKind::Can => {
                            for &c in &bytes {
                                if let Some(frame) = self.node_slcan.push(c) {
                                    node.receive_can(&frame, &mut || now, &mut |g: &CanFrame| {
                                        out_can.push(*g)
                                    });
                                }
                            }
                        }
                    }
                }
                match self.link {
                    LinkKind::Serial => {
                        node.poll(&mut || now, &mut |b: &[u8]| out_serial.push(b.to_vec()))
                    }
                    LinkKind::Can => {
                        node.poll_can(&mut || now, &mut |g: &CanFrame| out_can.push(*g))
                    }
                }
                self.hear(out_serial, out_can);
            }
            NodeEnd::Chip(_) => self.exchange_with_chip(due),
        }
        self.awaiting = Awaiting::Nothing;
    }

    /// Writes the bytes due to the firmware, then reads what it sends
    /// until what the bench awaits is in (at most [`ANSWER_TIMEOUT`]), or
    /// only what is there already when it awaits nothing.
    fn exchange_with_chip(&mut self, due: Vec<Vec<u8>>) {
        let link = self.link;
        let Some(chip) = self.chip() else {
            return;
        };
        if chip.down.is_some() {
            return;
        }
        for bytes in due {
            if let Err(e) = chip.write(link, &bytes) {
                chip.down = Some(format!("{e:#}"));
                return;
            }
        }
        let deadline = Instant::now() + ANSWER_TIMEOUT;
        loop {
            let wait = if self.awaiting == Awaiting::Nothing {
                Duration::ZERO
            } else {
                Duration::from_millis(200)
            };
            let Some(chip) = self.chip() else {
                return;
            };
            match chip.read(link, wait) {
                Ok((serial, can)) => {
                    let got = !serial.is_empty() || !can.is_empty();
                    self.hear(serial, can);
                    if self.awaiting == Awaiting::Nothing && !got {
                        return;
                    }
                }
                Err(e) => {
                    chip.down = Some(format!("{e:#}"));
                    return;
                }
            }
            if self.answered() {
                return;
            }
            if Instant::now() >= deadline {
                let awaiting = self.awaiting;
                if let Some(chip) = self.chip() {
                    chip.unanswered += usize::from(matches!(awaiting, Awaiting::Step(_)));
                }
                return;
            }
        }
    }

    /// Whether what the bench awaits from the firmware has come.
    fn answered(&self) -> bool {
        match self.awaiting {
            Awaiting::Nothing => true,
            Awaiting::Reply => self
                .heard
                .iter()
                .any(|h| matches!(h, Heard::Ack { .. } | Heard::Nack { .. })),
            Awaiting::Step(seq) => {
                self.sent.iter().rev().take(8).any(|c| c.answers == seq)
                    && self.telemetry.is_some_and(|t| t.answers == seq)
            }
            Awaiting::Description => Description::from_messages(&self.described).is_some(),
        }
    }

    /// Takes in what the node sent: what it sent as such (its commands,
    /// telemetry and description), and what of it reached the host
    /// through the wire.
    fn hear(&mut self, out_serial: Vec<Vec<u8>>, out_can: Vec<CanFrame>) {
        for frame in out_serial {
            for r in self.sent_decoder.receive(&frame) {
                match r.msg {
                    NodeMessage::Command(c) => self.sent.push(c),
                    NodeMessage::Telemetry(t) => self.telemetry = Some(t),
                    m @ (NodeMessage::Identity(_) | NodeMessage::Config(_)) => {
                        self.described.push(m)
                    }
                    _ => {}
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
            } else if let Some(x) = can::TELEMETRY.decode::<4>(&frame) {
                self.can_solver = Some(x);
            } else if let Some([progress, lateral, answers]) =
                can::TELEMETRY_PATH.decode::<3>(&frame)
            {
                if let Some(solver) = self.can_solver.take() {
                    self.telemetry =
                        Some(can_telemetry(solver, [progress, lateral], answers as u16));
                }
            } else if let Some(m) = self.node_transfers.push(&frame) {
                self.described.push(m);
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

    /// The node's own counts: `None` for the firmware, which keeps them
    /// on the chip.
    pub(super) fn counts(&self) -> Option<NodeCounts> {
        let NodeEnd::Host(node) = &self.end else {
            return None;
        };
        let s = node.stats();
        let slcan = self.node_slcan.stats();
        Some(NodeCounts {
            states: s.states,
            steps: s.steps,
            nacks: s.nacks,
            bad_payloads: s.bad_payloads,
            unknown_ids: s.unknown_ids,
            watchdog_trips: s.watchdog_trips,
            stale_states: s.stale_states,
            auth_refused: s
                .auth_missing
                .saturating_add(s.auth_bad_tag)
                .saturating_add(s.auth_replayed),
            frames_rejected: node
                .decoder_stats()
                .rejected()
                .saturating_add(slcan.malformed)
                .saturating_add(slcan.oversize),
        })
    }

    /// What a bad request must leave as it was: the configuration and the
    /// networks (on the chip, as it describes them: its configuration and
    /// its model file's CRC); `None` when the firmware did not describe
    /// itself.
    pub(super) fn fingerprint(&mut self) -> Option<String> {
        match &self.end {
            NodeEnd::Host(node) => {
                let c = node.controller();
                Some(format!(
                    "{:?}{:?}",
                    c.config(),
                    c.candidates().each_ref().map(|m| &m.features)
                ))
            }
            NodeEnd::Chip(_) => {
                let d = self.describe()?;
                Some(format!("{:?}{:?}", d.current, d.identity.model_crc))
            }
        }
    }
}

pub(super) fn slcan_line(f: &CanFrame) -> Vec<u8> {
    let mut line = [0u8; slcan::MAX_LINE + 1];
    let n = slcan::encode(f, &mut line);
    line[..n].to_vec()
}

pub(super) fn command_of(f: &CanFrame) -> Option<CommandMsg> {
    let [v, omega, answers, flags] = can::COMMAND.decode::<4>(f)?;
    Some(CommandMsg {
        v: v as f32,
        omega: omega as f32,
        answers: answers as u16,
        flags: flags as u8,
    })
}
