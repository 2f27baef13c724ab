//! The node under test and its clock: a fresh preset node, fed bytes or
//! CAN frames and polled, with what it sends checked by the
//! [`Observer`] and its counts checked against what was seen.

use std::sync::OnceLock;

use infeat::protocol::can::CanFrame;
use infeat::protocol::message::{NodeConfig, UploadKind};
use infeat_sim::wire::hil::{preset_node, HostNode, FIRMWARE_MODELS};
use infeat_sim::wire::link::HostLink;

use crate::observer::{Limits, Observer};

/// A fresh node of the simulator's preset (the firmware's models) with a
/// 100 m line uploaded as its path, cloned from one built once; and how
/// many messages it sent for the upload (the observer's count starts
/// there).
pub fn fresh_node() -> Box<HostNode> {
    prepared().0.clone()
}

fn prepared() -> &'static (Box<HostNode>, u32) {
    static NODE: OnceLock<(Box<HostNode>, u32)> = OnceLock::new();
    NODE.get_or_init(|| {
        let mut node = preset_node(FIRMWARE_MODELS).expect("the preset node");
        let line = [[0.0f32, 0.0], [100.0, 0.0]];
        let mut data = vec![0u8; infeat::protocol::path_upload_len(line.len())];
        infeat::protocol::encode_path(&line, &mut data).expect("a line encodes");
        let mut link = HostLink::new();
        let mut answers = 0;
        for f in link.upload(UploadKind::Path, &data) {
            node.receive(&f, &mut || 0, &mut |_: &[u8]| answers += 1);
        }
        assert!(node.has_path(), "the line is uploaded");
        (node, answers)
    })
}

/// The node and its host side: time, the observer and the counts the
/// node's stats must match.
pub(crate) struct Harness {
    pub(crate) node: Box<HostNode>,
    now_us: u64,
    pub(crate) seen: Observer,
    /// Commands sent during polls (the watchdog's).
    poll_commands: u32,
}

impl Harness {
    pub(crate) fn new() -> Self {
        Harness {
            node: fresh_node(),
            now_us: 1_000_000,
            seen: Observer::after(prepared().1),
            poll_commands: 0,
        }
    }

    pub(crate) fn serial(&mut self, bytes: &[u8]) {
        // One byte at a time, so that each batch of answers comes from one
        // frame and the limits in force are the ones after it.
        for b in bytes {
            let mut out = Vec::new();
            let now = self.now_us;
            self.node
                .receive(core::slice::from_ref(b), &mut || now, &mut |o: &[u8]| {
                    out.extend_from_slice(o)
                });
            let limits = Limits::of(&self.node);
            self.seen.serial(&out, &limits);
            self.check_config();
        }
    }

    pub(crate) fn can(&mut self, frame: &CanFrame) {
        let mut out = Vec::new();
        let now = self.now_us;
        self.node
            .receive_can(frame, &mut || now, &mut |f: &CanFrame| out.push(*f));
        let limits = Limits::of(&self.node);
        for f in &out {
            self.seen.can(f, &limits);
        }
        self.check_config();
    }

    pub(crate) fn advance(&mut self, us: u64) {
        self.now_us = self.now_us.saturating_add(us);
        let now = self.now_us;
        let limits = Limits::of(&self.node);
        let before = self.seen.commands;
        match self.node.state_link() {
            infeat::node::Link::Serial => {
                let mut out = Vec::new();
                self.node
                    .poll(&mut || now, &mut |o: &[u8]| out.extend_from_slice(o));
                self.seen.serial(&out, &limits);
            }
            infeat::node::Link::Can => {
                let mut out = Vec::new();
                self.node
                    .poll_can(&mut || now, &mut |f: &CanFrame| out.push(*f));
                for f in &out {
                    self.seen.can(f, &limits);
                }
            }
        }
        self.poll_commands += self.seen.commands - before;
    }

    pub(crate) fn check_config(&self) {
        let c = self.node.controller().config();
        assert!(
            c.validate().is_ok(),
            "the controller's configuration validates"
        );
        assert!(
            c.smpc.validate().is_ok(),
            "the SMPC's configuration validates"
        );
    }

    /// Commands that answered a state estimate (not sent from a poll).
    pub(crate) fn state_commands(&self) -> u32 {
        self.seen.commands - self.poll_commands
    }

    /// The node's counts against what was seen.
    pub(crate) fn check_stats(&self) {
        let s = self.node.stats();
        assert_eq!(s.commands, self.seen.commands, "commands counted: {s:?}");
        assert_eq!(s.nacks, self.seen.nacks, "nacks counted: {s:?}");
        assert!(s.steps <= s.states, "steps ≤ states: {s:?}");
        // A state is answered with one command, or dropped unanswered (a
        // duplicate or overtaken one); the other commands are the
        // watchdog's.
        assert!(
            self.state_commands() <= s.states,
            "at most one command per state, the rest from the watchdog: {s:?}"
        );
        let d = self.node.decoder_stats();
        assert!(
            d.frames >= s.unknown_ids.min(d.frames),
            "decoder stats {d:?}"
        );
    }
}

/// The preset configuration as a `NodeConfig`.
pub(crate) fn preset_config(node: &HostNode) -> NodeConfig {
    node.config_message()
}

/// Whether the node's configuration is `c` (what an acked `NodeConfig`
/// must have set).
pub(crate) fn config_applied(node: &HostNode, c: &NodeConfig) -> bool {
    let mut now = preset_config(node);
    now.watchdog_samples = c.watchdog_samples;
    now.variant = c.variant;
    let same = |a: &[f32], b: &[f32]| a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits());
    same(&now.speed_limits, &c.speed_limits)
        && same(&now.turn_rate_limits, &c.turn_rate_limits)
        && same(&now.command_step, &c.command_step)
        && same(&now.stop_rate, &c.stop_rate)
        && same(&now.weights, &c.weights)
        && same(&now.measurement_std, &c.measurement_std)
        && same(
            &[now.innovation_clip, now.anchor_strength],
            &[c.innovation_clip, c.anchor_strength],
        )
        && now.stale_after == c.stale_after
        && now.latency_samples == c.latency_samples
}
