//! The bench of a scenario: the node on a virtual clock, the faulty wire
//! both ways, and the host's end of the link, on either link.

use std::collections::VecDeque;

use infeat::protocol::can::{self, CanFrame};
use infeat::protocol::message::{CommandMsg, HostMessage, NodeMessage};
use infeat::protocol::slcan::{self, SlcanDecoder};

use crate::wire::link::HostLink;
use crate::wire::preset::{preset_node, HostNode, FIRMWARE_MODELS};

use super::scenarios::{LinkFaults, LinkKind};
use super::NodeCounts;
use crate::wire::impaired::Wire;

/// What the host hears from the node.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) enum Heard {
    Command(CommandMsg),
    Ack { id: u8 },
    Nack { id: u8, code: u8 },
}

/// The node on a virtual clock, the wire both ways, and the host's end of
/// the link.
pub(super) struct Bench {
    pub(super) node: Box<HostNode>,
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
}

impl Bench {
    pub(super) fn new(link: LinkKind, faults: LinkFaults, seed: u64) -> anyhow::Result<Self> {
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
            injected: 0,
        })
    }

    /// The wire frames of a host message: one serial frame, or the SLCAN
    /// lines of its CAN frames (a state as `STATE_POSE` and `STATE_TWIST`,
    /// a mode as `MODE`, anything else as a segmented transfer).
    pub(super) fn frames_of(&mut self, msg: &HostMessage<'_>) -> Vec<Vec<u8>> {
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

    /// Delivers what has arrived by now, polls the node, and hears its
    /// answers through the wire.
    pub(super) fn tick(&mut self) {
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

    pub(super) fn counts(&self) -> NodeCounts {
        let s = self.node.stats();
        let slcan = self.node_slcan.stats();
        NodeCounts {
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
    pub(super) fn fingerprint(&self) -> String {
        let c = self.node.controller();
        format!(
            "{:?}{:?}",
            c.config(),
            c.candidates().each_ref().map(|m| &m.features)
        )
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
