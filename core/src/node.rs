//! The device-side application: protocol bytes in, one controller step per
//! state estimate, commands and telemetry out, with the watchdog and the
//! heartbeat (DESIGN.md: the *node*).
//!
//! The node is transport-agnostic and allocation-free: the board (or the
//! host simulator, or a TCP server) hands it received bytes with
//! [`Node::receive`], calls [`Node::poll`] often (every millisecond or so),
//! and sends whatever bytes the node gives its `tx` callback. Time comes
//! from a [`Clock`] counting microseconds from boot.
//!
//! # Behaviour
//!
//! * A state estimate in mode [`Mode::Start`] runs [`Controller::step`] and
//!   is answered with a command and telemetry. In [`Mode::Stop`] and
//!   [`Mode::Hold`] (and after the watchdog) it is answered with the
//!   controlled stop ([`Controller::stop_step`]).
//! * Watchdog: in [`Mode::Start`], when no state estimate arrived for more
//!   than `watchdog_samples` sample times, the node ramps the command to
//!   zero at the configured deceleration, one command per sample time, and
//!   stays stopped until the next start.
//! * A state estimate whose sequence number is not newer than the newest
//!   taken since the last start (a duplicate, or one a later estimate
//!   overtook) is dropped unanswered and counted
//!   ([`NodeStats::stale_states`]); it does not feed the watchdog. A start
//!   (from stop or hold, or after the watchdog), a watchdog trip, and,
//!   stopped or holding, a watchdog's span without an estimate forget the
//!   newest, for a host that restarted.
//! * A configuration may narrow the command limits of the models in use
//!   (the model file's: the commands their networks were trained on),
//!   never widen them; the limits must hold zero and, while driving, the
//!   last command ([`ControllerConfig::command_limits`]).
//! * A start after [`Mode::Stop`] follows the path from its beginning; after
//!   [`Mode::Hold`] or the watchdog it resumes from where the robot is.
//! * Heartbeat: one [`NodeHeartbeat`] per `heartbeat_period_us`.
//! * Requests (uploads, configuration, mode) are acknowledged or rejected
//!   with a code; a frame that fails its CRC is dropped and counted, since
//!   nothing in it (its id, its sequence number) can be trusted.
//! * Uploads are applied only when complete, their CRC matches and their
//!   content is valid. A path: the robot then follows it from its
//!   beginning. A model file ([`crate::model_file`]): its models and
//!   command limits replace the controller's, and the selection restarts.
//!   Both are written into the controller in place.
//! * Authentication ([`Node::set_upload_key`]): a node with a pre-shared
//!   upload key applies a path, model or configuration upload only with
//!   an [`AuthenticatedCommit`] whose tag matches
//!   ([`crate::protocol::auth`]) and whose counter is above the last
//!   accepted one; it refuses a plain commit and the plain configuration
//!   message ([`NackCode::Unauthenticated`]), a wrong tag (the same code)
//!   and a replay ([`NackCode::Replayed`]), counts each in [`NodeStats`],
//!   and changes nothing in the controller. Mode, heartbeat and state
//!   estimates are never authenticated: a stop must always get through.
//! * The same requests arrive over CAN ([`Node::receive_can`]) as segmented
//!   transfers of their serial payload
//!   ([`crate::protocol::can_transfer`]), the state estimate and the mode
//!   as the frames of `docs/infeat.dbc`.
//! * On a microcontroller the node is a `static` initialised with the
//!   `const` [`Node::unconfigured`] (all zero bits, so it sits in `.bss`)
//!   and configured in place at boot with [`Node::configure_from_file`];
//!   until then it refuses to start.

use crate::controller::{
    CandidateModel, Controller, ControllerConfig, ControllerError, StepMode, StepReport,
};
use crate::model_file::{file_len, ModelFile, ScalarKind};
use crate::path::Path;
use crate::protocol::auth::{AuthError, Authenticator, KEY_LEN, TAG_LEN};
use crate::protocol::can::{encode_node_message, CanFrame, CanInput, CanReceiver};
use crate::protocol::message::{
    command_flags, health, Ack, AuthenticatedCommit, CommandMsg, HostMessage, Mode, Nack, NackCode,
    NodeConfig, NodeHeartbeat, NodeMessage, StateEstimate, Telemetry, UploadKind, Variant,
    MAX_TELEMETRY_MODELS,
};
use crate::protocol::serial::{encode_frame, FrameDecoder};
use crate::protocol::upload::Upload;
use crate::protocol::{decode_path, MAX_ENCODED, MAX_PAYLOAD, PROTOCOL_VERSION};
use crate::qp::QpStatus;
use crate::smpc::CostWeights;
use crate::{Channel, Interval, Pose, Scalar, State, Twist};

/// Microseconds since boot.
pub trait Clock {
    /// Now, µs since boot (monotonic).
    fn now_us(&mut self) -> u64;
}

impl<F: FnMut() -> u64> Clock for F {
    fn now_us(&mut self) -> u64 {
        self()
    }
}

/// Where the node's messages go: a link's encoder.
pub trait Transmit {
    /// Sends `msg`, the node's `seq`-th message.
    fn send(&mut self, seq: u16, msg: &NodeMessage);
}

/// The serial link: each message as one frame (`docs/PROTOCOL.md`) to the
/// byte sink.
#[derive(Debug)]
pub struct Serial<F>(pub F);

impl<F: FnMut(&[u8])> Transmit for Serial<F> {
    fn send(&mut self, seq: u16, msg: &NodeMessage) {
        let mut payload = [0u8; MAX_PAYLOAD];
        let mut frame = [0u8; MAX_ENCODED];
        // Node messages are at most 59 bytes, and a MAX_ENCODED buffer
        // holds any frame: neither can fail.
        let Ok(n) = msg.encode(&mut payload) else {
            return;
        };
        let Some(body) = payload.get(..n) else {
            return;
        };
        let Ok(len) = encode_frame(msg.id(), seq, body, &mut frame) else {
            return;
        };
        if let Some(bytes) = frame.get(..len) {
            (self.0)(bytes);
        }
    }
}

/// The CAN link: each message as its frames of `docs/infeat.dbc`.
#[derive(Debug)]
pub struct Can<F>(pub F);

impl<F: FnMut(&CanFrame)> Transmit for Can<F> {
    fn send(&mut self, _seq: u16, msg: &NodeMessage) {
        encode_node_message(msg, &mut self.0);
    }
}

/// A link of the node.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Link {
    /// COBS frames (`docs/PROTOCOL.md`).
    Serial,
    /// CAN frames (`docs/infeat.dbc`).
    Can,
}

/// Settings of the node itself (the controller has its own).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct NodeSettings {
    /// Sample times without a state estimate before the watchdog stops
    /// (default 3: 300 ms at 10 Hz).
    pub watchdog_samples: u8,
    /// Period of the node's heartbeat, µs (default 1 s; 0: none).
    pub heartbeat_period_us: u64,
    /// Whether each command is followed by telemetry (default `true`).
    pub telemetry: bool,
}

impl NodeSettings {
    /// The defaults, in a `const` context.
    pub const DEFAULT: Self = NodeSettings {
        watchdog_samples: 3,
        heartbeat_period_us: 1_000_000,
        telemetry: true,
    };
}

impl Default for NodeSettings {
    fn default() -> Self {
        Self::DEFAULT
    }
}

/// Counts of what the node did, besides the decoder's own
/// ([`Node::decoder_stats`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct NodeStats {
    /// State estimates received.
    pub states: u32,
    /// Of them dropped unanswered as not newer than the newest taken (a
    /// duplicate, or one overtaken on the way): sequence numbers compared
    /// modulo 2¹⁶, as RFC 1982 compares serial numbers.
    pub stale_states: u32,
    /// Controller steps that planned ([`Controller::step`]).
    pub steps: u32,
    /// Commands sent.
    pub commands: u32,
    /// Requests rejected.
    pub nacks: u32,
    /// Frames with an id this node does not know.
    pub unknown_ids: u32,
    /// Frames whose payload did not parse.
    pub bad_payloads: u32,
    /// Times the watchdog stopped the node.
    pub watchdog_trips: u32,
    /// Heartbeats received from the host.
    pub host_heartbeats: u32,
    /// With an upload key set: plain commits and plain configuration
    /// messages refused ([`NackCode::Unauthenticated`]).
    pub auth_missing: u32,
    /// With an upload key set: authenticated commits whose tag did not
    /// match ([`NackCode::Unauthenticated`]).
    pub auth_bad_tag: u32,
    /// With an upload key set: authenticated commits with a matching tag
    /// and a counter not above the last accepted ([`NackCode::Replayed`]).
    pub auth_replayed: u32,
}

impl NodeStats {
    /// Nothing counted yet.
    pub const ZERO: Self = NodeStats {
        states: 0,
        stale_states: 0,
        steps: 0,
        commands: 0,
        nacks: 0,
        unknown_ids: 0,
        bad_payloads: 0,
        watchdog_trips: 0,
        host_heartbeats: 0,
        auth_missing: 0,
        auth_bad_tag: 0,
        auth_replayed: 0,
    };
}

/// The node around a [`Controller`] (sizes as the controller's) with room
/// for a path upload of `U` bytes (use [`crate::protocol::path_upload_len`]
/// of `P`).
#[derive(Debug, Clone)]
pub struct Node<
    T: Scalar,
    const M: usize,
    const W: usize,
    const H: usize,
    const Z: usize,
    const C: usize,
    const P: usize,
    const U: usize,
> {
    controller: Controller<T, M, W, H, Z, C, P>,
    settings: NodeSettings,
    decoder: FrameDecoder,
    upload: Upload<U>,
    /// The upload key and replay counter (all zero bits without a key).
    auth: Authenticator,
    waypoints: [[T; 2]; P],
    mode: Mode,
    watchdog_tripped: bool,
    /// Sequence number and arrival time of the last state estimate (or of
    /// the start, before the first estimate after it).
    last_state: Option<(u16, u64)>,
    /// When the watchdog's last stop command went out.
    last_stop_us: u64,
    last_heartbeat_us: Option<u64>,
    last_host_heartbeat_us: Option<u64>,
    link_errors_seen: u32,
    solver_failed: bool,
    tx_seq: u16,
    can: CanReceiver,
    state_link: Link,
    /// Requests received over CAN (they carry no sequence number).
    can_requests: u16,
    /// The sequence number of the newest state estimate taken since the
    /// last start: an estimate not newer (a duplicate, or one overtaken on
    /// the way) is dropped.
    newest_state: Option<u16>,
    /// The command limits of the models in use (the model file's, the
    /// commands their networks were trained on): a configuration may narrow
    /// them, never widen them.
    trained_limits: [Interval<T>; 2],
    stats: NodeStats,
}

/// Upload room of a [`PaperNode`]: an `f32` model file (the larger of it
/// and a path of 256 waypoints).
pub const PAPER_UPLOAD_BYTES: usize = file_len(ScalarKind::F32);

/// The node of a [`crate::controller::PaperController`] (`f64` model files
/// are too large for its upload room; the firmware takes `f32` ones).
pub type PaperNode<T, const M: usize> = Node<T, M, 20, 30, 60, 90, 256, PAPER_UPLOAD_BYTES>;

const _: () = assert!(PAPER_UPLOAD_BYTES >= crate::protocol::path_upload_len(256));

impl<
        T: Scalar,
        const M: usize,
        const W: usize,
        const H: usize,
        const Z: usize,
        const C: usize,
        const P: usize,
        const U: usize,
    > Node<T, M, W, H, Z, C, P, U>
{
    /// A node in [`Mode::Stop`] around `controller`.
    pub fn new(controller: Controller<T, M, W, H, Z, C, P>, settings: NodeSettings) -> Self {
        let mut node = Self::unconfigured();
        node.controller = controller;
        node.settings = settings;
        node.trained_limits = node.controller.config().command_limits;
        node
    }

    /// A node around an [unconfigured](Controller::unconfigured) controller,
    /// in a `const` context and all zero bits: the initial value of a
    /// `static`, so that the node (controller included) sits in `.bss` and
    /// [`Node::configure`] fills it in place, with no copy of it through
    /// the stack. It refuses [`Mode::Start`] until then.
    ///
    /// ```
    /// use infeat::node::PaperNode;
    ///
    /// static mut NODE: PaperNode<f32, 2> = PaperNode::unconfigured();
    /// ```
    pub const fn unconfigured() -> Self {
        Node {
            controller: Controller::unconfigured(),
            // Zero until configured (the defaults would put the node in
            // `.data`, an image of it in flash).
            settings: NodeSettings {
                watchdog_samples: 0,
                heartbeat_period_us: 0,
                telemetry: false,
            },
            decoder: FrameDecoder::new(),
            upload: Upload::new(),
            auth: Authenticator::new(),
            waypoints: [[T::ZERO; 2]; P],
            mode: Mode::Stop,
            watchdog_tripped: false,
            last_state: None,
            last_stop_us: 0,
            last_heartbeat_us: None,
            last_host_heartbeat_us: None,
            link_errors_seen: 0,
            solver_failed: false,
            tx_seq: 0,
            can: CanReceiver::new(),
            state_link: Link::Serial,
            can_requests: 0,
            newest_state: None,
            trained_limits: [Interval {
                lo: T::ZERO,
                hi: T::ZERO,
            }; 2],
            stats: NodeStats::ZERO,
        }
    }

    /// Configures the node and its controller in place
    /// ([`Controller::configure`]; on error nothing changes). The node
    /// stays in its mode ([`Mode::Stop`] after [`Node::unconfigured`]).
    pub fn configure(
        &mut self,
        settings: NodeSettings,
        config: ControllerConfig<T, M>,
        candidates: [CandidateModel<T>; M],
        path: Path<T, P>,
    ) -> Result<(), ControllerError> {
        self.controller.configure(config, candidates, path)?;
        self.settings = settings;
        self.trained_limits = self.controller.config().command_limits;
        Ok(())
    }

    /// [`Node::configure`] with a model file's candidates, written in place
    /// ([`Controller::configure_from_file`]): how a microcontroller boots.
    pub fn configure_from_file(
        &mut self,
        settings: NodeSettings,
        config: ControllerConfig<T, M>,
        file: &ModelFile<T>,
        path: Path<T, P>,
    ) -> Result<(), ControllerError> {
        self.controller.configure_from_file(config, file, path)?;
        self.settings = settings;
        self.trained_limits = self.controller.config().command_limits;
        Ok(())
    }

    /// Sets the pre-shared upload key (`None`: none) and the counter of the
    /// last upload accepted under it (the next must be above it).
    ///
    /// With a key, path, model and configuration uploads are applied only
    /// with an authenticated commit ([`crate::protocol::auth`]); plain
    /// commits and the plain configuration message are refused. Without
    /// one (the default), plain uploads work as they always have and an
    /// authenticated commit is refused with [`NackCode::Unsupported`].
    ///
    /// The counter protects against replay only as long as it is not
    /// forgotten: a board that keeps its key across reboots must persist
    /// [`Node::upload_counter`] after every accepted upload (e.g. in
    /// flash) and pass it back here at boot; a node that boots with 0 again
    /// takes every upload recorded since the key was set. The node does
    /// not store anything itself.
    pub fn set_upload_key(&mut self, key: Option<[u8; KEY_LEN]>, last_counter: u32) {
        self.auth.set_key(key, last_counter);
    }

    /// Whether an upload key is set.
    pub fn upload_key_set(&self) -> bool {
        self.auth.is_keyed()
    }

    /// The counter of the last authentic upload, applied or refused for
    /// its content (or the one [`Node::set_upload_key`] set): what a board
    /// persists.
    pub fn upload_counter(&self) -> u32 {
        self.auth.last_counter()
    }

    /// The configuration message that sets the node as it is (in `f32`,
    /// the variant as built): a host's starting point for a change.
    pub fn config_message(&self) -> NodeConfig {
        let c = self.controller.config();
        let f = |x: T| x.to_f64() as f32;
        let [v, w] = c.command_limits;
        NodeConfig {
            speed_limits: [f(v.lo), f(v.hi)],
            turn_rate_limits: [f(w.lo), f(w.hi)],
            command_step: c.command_step.map(f),
            stop_rate: c.stop_rate.map(f),
            weights: c.smpc.weights.to_array().map(f),
            stale_after: c.stale_after,
            watchdog_samples: self.settings.watchdog_samples,
            variant: Variant::AsBuilt,
        }
    }

    /// The controller.
    pub fn controller(&self) -> &Controller<T, M, W, H, Z, C, P> {
        &self.controller
    }

    /// The link the last state estimate came on (where the watchdog's and
    /// the heartbeat's messages belong: poll that link).
    pub fn state_link(&self) -> Link {
        self.state_link
    }

    /// The mode.
    pub fn mode(&self) -> Mode {
        self.mode
    }

    /// Whether the watchdog has stopped the node since the last start.
    pub fn watchdog_tripped(&self) -> bool {
        self.watchdog_tripped
    }

    /// What the node did.
    pub fn stats(&self) -> &NodeStats {
        &self.stats
    }

    /// What the frame decoder saw.
    pub fn decoder_stats(&self) -> &crate::protocol::serial::DecoderStats {
        self.decoder.stats()
    }

    /// Takes received bytes; answers through `tx`, one whole frame per call.
    pub fn receive(&mut self, bytes: &[u8], clock: &mut impl Clock, tx: &mut impl FnMut(&[u8])) {
        let tx = &mut Serial(tx);
        for &b in bytes {
            let Some(Ok(header)) = self.decoder.push(b) else {
                continue;
            };
            // The payload lives in the decoder, which the handler cannot
            // borrow while it changes the node: copy it out (≤ 240 bytes).
            let mut payload = [0u8; MAX_PAYLOAD];
            let n = copy_into(&mut payload, self.decoder.payload());
            self.dispatch(
                header.id,
                header.seq,
                payload.get(..n).unwrap_or_default(),
                Link::Serial,
                clock,
                tx,
            );
        }
    }

    /// Decodes the payload of serial message `id` and handles it, or
    /// answers why it cannot.
    fn dispatch(
        &mut self,
        id: u8,
        seq: u16,
        payload: &[u8],
        link: Link,
        clock: &mut impl Clock,
        tx: &mut impl Transmit,
    ) {
        match HostMessage::decode(id, payload) {
            Ok(Some(HostMessage::State(s))) => self.on_state(seq, &s, link, clock, tx),
            Ok(Some(msg)) => self.handle(seq, &msg, clock, tx),
            Ok(None) => {
                self.stats.unknown_ids = self.stats.unknown_ids.saturating_add(1);
                self.nack(id, seq, NackCode::UnknownId, tx);
            }
            Err(_) => {
                self.stats.bad_payloads = self.stats.bad_payloads.saturating_add(1);
                self.nack(id, seq, NackCode::BadPayload, tx);
            }
        }
    }

    /// Runs the watchdog and the heartbeat, answering on the serial link;
    /// call it often.
    pub fn poll(&mut self, clock: &mut impl Clock, tx: &mut impl FnMut(&[u8])) {
        self.poll_on(clock, &mut Serial(tx));
    }

    /// Takes a CAN frame (`docs/infeat.dbc`); answers with CAN frames. A
    /// state estimate is its `STATE_POSE` then its `STATE_TWIST`; uploads
    /// and configuration come as segmented transfers
    /// ([`crate::protocol::can_transfer`]); a mode request and a transfer
    /// are answered with `NODE_ACK`.
    pub fn receive_can(
        &mut self,
        frame: &CanFrame,
        clock: &mut impl Clock,
        tx: &mut impl FnMut(&CanFrame),
    ) {
        let tx = &mut Can(tx);
        match self.can.push(frame) {
            CanInput::State(s, seq) => self.on_state(seq, &s, Link::Can, clock, tx),
            CanInput::Mode(m) => {
                let seq = self.can_requests;
                self.can_requests = self.can_requests.wrapping_add(1);
                self.handle(seq, &HostMessage::Mode(m), clock, tx);
            }
            CanInput::Heartbeat(h) => {
                let seq = self.can_requests;
                self.handle(seq, &HostMessage::Heartbeat(h), clock, tx);
            }
            CanInput::Transfer { message, transfer } => {
                let mut payload = [0u8; MAX_PAYLOAD];
                let n = copy_into(&mut payload, self.can.transfer_payload());
                let seq = u16::from(transfer);
                let payload = payload.get(..n).unwrap_or_default();
                self.dispatch(message, seq, payload, Link::Can, clock, tx);
            }
            CanInput::TransferFailed {
                message,
                transfer,
                code,
            } => {
                self.stats.bad_payloads = self.stats.bad_payloads.saturating_add(1);
                self.nack(message, u16::from(transfer), code, tx);
            }
            CanInput::Partial => {}
            CanInput::Unknown => {
                self.stats.unknown_ids = self.stats.unknown_ids.saturating_add(1);
            }
        }
    }

    /// [`Node::poll`], answering on the CAN link.
    pub fn poll_can(&mut self, clock: &mut impl Clock, tx: &mut impl FnMut(&CanFrame)) {
        self.poll_on(clock, &mut Can(tx));
    }

    fn poll_on(&mut self, clock: &mut impl Clock, tx: &mut impl Transmit) {
        let now = clock.now_us();
        let dt_us = self.sample_us();
        if self.mode == Mode::Start && !self.watchdog_tripped {
            if let Some((_, at)) = self.last_state {
                let limit = dt_us.saturating_mul(u64::from(self.settings.watchdog_samples));
                if now.saturating_sub(at) > limit {
                    self.watchdog_tripped = true;
                    // The host may come back restarted, numbering afresh.
                    self.newest_state = None;
                    self.stats.watchdog_trips = self.stats.watchdog_trips.saturating_add(1);
                    self.watchdog_stop(now, tx);
                }
            }
        } else if self.watchdog_tripped
            && self.mode == Mode::Start
            && now.saturating_sub(self.last_stop_us) >= dt_us
        {
            // Keep ramping down, one command per sample, until stopped.
            self.watchdog_stop(now, tx);
        }
        // A period of 0 (an unconfigured node's) sends none.
        let period = self.settings.heartbeat_period_us;
        let due = period > 0
            && self
                .last_heartbeat_us
                .is_none_or(|t| now.saturating_sub(t) >= period);
        if due {
            self.last_heartbeat_us = Some(now);
            let hb = NodeHeartbeat {
                uptime_ms: u32::try_from(now / 1000).unwrap_or(u32::MAX),
                health: self.health(now),
                mode: self.mode.code(),
                version: PROTOCOL_VERSION,
            };
            self.link_errors_seen = self.decoder.stats().rejected();
            self.send(&NodeMessage::Heartbeat(hb), tx);
        }
    }

    fn sample_us(&self) -> u64 {
        let dt = self.controller.config().smpc.dt.to_f64();
        // A validated dt is finite and positive; at least 1 µs.
        ((dt * 1e6) as u64).max(1)
    }

    fn health(&self, now: u64) -> u8 {
        let mut h = 0;
        if self.watchdog_tripped {
            h |= health::WATCHDOG;
        }
        let silent = 3 * self.settings.heartbeat_period_us;
        if self
            .last_host_heartbeat_us
            .is_none_or(|t| now.saturating_sub(t) > silent)
        {
            h |= health::HOST_SILENT;
        }
        if self.decoder.stats().rejected() != self.link_errors_seen {
            h |= health::LINK_ERRORS;
        }
        if self.solver_failed {
            h |= health::SOLVER_FAILED;
        }
        h
    }

    fn watchdog_stop(&mut self, now: u64, tx: &mut impl Transmit) {
        self.last_stop_us = now;
        let last = self.controller.stop_step(None);
        let answers = self.last_state.map_or(0, |(s, _)| s);
        let stopped = last.command.v == T::ZERO && last.command.omega == T::ZERO;
        self.send_command(&last, answers, tx);
        if stopped {
            // Stopped: no more commands until the next start.
            self.last_stop_us = u64::MAX;
        }
    }

    fn handle(
        &mut self,
        seq: u16,
        msg: &HostMessage<'_>,
        clock: &mut impl Clock,
        tx: &mut impl Transmit,
    ) {
        let id = msg.id();
        let result = match msg {
            HostMessage::State(s) => {
                // Estimates come through `dispatch` and the CAN receiver,
                // which know their link; this arm keeps the match whole.
                let link = self.state_link;
                self.on_state(seq, s, link, clock, tx);
                return;
            }
            HostMessage::Heartbeat(_) => {
                self.stats.host_heartbeats = self.stats.host_heartbeats.saturating_add(1);
                self.last_host_heartbeat_us = Some(clock.now_us());
                return;
            }
            HostMessage::Mode(m) => self.on_mode(*m, clock.now_us()),
            HostMessage::Config(c) => self.on_plain_config(c),
            HostMessage::UploadBegin(b) => self.upload.begin(b),
            HostMessage::UploadChunk(c) => self.upload.chunk(c),
            HostMessage::UploadCommit(c) => self.on_commit(c.kind, None),
            HostMessage::AuthenticatedCommit(AuthenticatedCommit { kind, counter, tag }) => {
                self.on_commit(*kind, Some((*counter, tag)))
            }
        };
        match result {
            Ok(()) => self.send(&NodeMessage::Ack(Ack { id, seq }), tx),
            Err(code) => self.nack(id, seq, code, tx),
        }
    }

    fn on_state(
        &mut self,
        seq: u16,
        s: &StateEstimate,
        link: Link,
        clock: &mut impl Clock,
        tx: &mut impl Transmit,
    ) {
        let t0 = clock.now_us();
        self.stats.states = self.stats.states.saturating_add(1);
        // Stopped or holding, silence for a watchdog's span (a host that
        // restarted meanwhile) forgets the numbering, as the watchdog's trip
        // does while driving. Not while driving: a stuck host replaying its
        // last frame must not feed the watchdog.
        let span = self
            .sample_us()
            .saturating_mul(u64::from(self.settings.watchdog_samples));
        if self.mode != Mode::Start
            && self
                .last_state
                .is_some_and(|(_, at)| t0.saturating_sub(at) > span)
        {
            self.newest_state = None;
        }
        // Not newer than the newest: acting on it would move the robot on
        // an old position (and learn a transition backwards in time), and
        // it must not feed the watchdog either.
        if self
            .newest_state
            .is_some_and(|n| seq.wrapping_sub(n) == 0 || seq.wrapping_sub(n) >= 0x8000)
        {
            self.stats.stale_states = self.stats.stale_states.saturating_add(1);
            return;
        }
        self.newest_state = Some(seq);
        self.last_state = Some((seq, t0));
        // Where the watchdog's and the heartbeat's messages go: the link
        // of the last estimate taken, not of a dropped one.
        self.state_link = link;
        let of = |v: f32| T::of(f64::from(v));
        let state = State {
            pose: Pose {
                x: of(s.pose[0]),
                y: of(s.pose[1]),
                theta: of(s.pose[2]),
            },
            twist: Twist {
                v: of(s.twist[0]),
                omega: of(s.twist[1]),
            },
        };
        let report = if self.mode == Mode::Start && !self.watchdog_tripped {
            self.stats.steps = self.stats.steps.saturating_add(1);
            self.controller.step(&state)
        } else {
            self.controller.stop_step(Some(&state))
        };
        let t1 = clock.now_us();
        self.solver_failed = report.smpc_error.is_some() && report.measurement.is_valid();
        self.send_command(&report, seq, tx);
        if self.settings.telemetry {
            let t = self.telemetry(&report, seq, t1.saturating_sub(t0));
            self.send(&NodeMessage::Telemetry(t), tx);
        }
    }

    fn on_mode(&mut self, m: Mode, now: u64) -> Result<(), NackCode> {
        if m == Mode::Start && !self.controller.is_configured() {
            return Err(NackCode::Unsupported);
        }
        if m == Mode::Start && self.mode != Mode::Start {
            if self.mode == Mode::Stop {
                self.controller.restart();
            }
            self.last_state = Some((self.last_state.map_or(0, |(s, _)| s), now));
        }
        if m == Mode::Start && (self.mode != Mode::Start || self.watchdog_tripped) {
            // A host that restarted numbers its frames afresh. (A start
            // while driving changes nothing: a repeated one must not
            // readmit an estimate that was overtaken.)
            self.newest_state = None;
        }
        if m == Mode::Start {
            self.watchdog_tripped = false;
        }
        self.mode = m;
        Ok(())
    }

    /// The configuration message: with an upload key, configuration comes
    /// only as an authenticated upload, so that it cannot go around the
    /// key.
    fn on_plain_config(&mut self, c: &NodeConfig) -> Result<(), NackCode> {
        if self.auth.is_keyed() {
            self.stats.auth_missing = self.stats.auth_missing.saturating_add(1);
            return Err(NackCode::Unauthenticated);
        }
        self.on_config(c)
    }

    fn on_config(&mut self, c: &NodeConfig) -> Result<(), NackCode> {
        let interval = |v: [f32; 2]| {
            Interval::new(T::of(f64::from(v[0])), T::of(f64::from(v[1]))).ok_or(NackCode::BadConfig)
        };
        let of = |v: f32| T::of(f64::from(v));
        if c.watchdog_samples == 0 {
            return Err(NackCode::BadConfig);
        }
        let mut config: ControllerConfig<T, M> = *self.controller.config();
        config.command_limits = [interval(c.speed_limits)?, interval(c.turn_rate_limits)?];
        // Beyond the trained commands the networks extrapolate.
        let within = |l: &Interval<T>, t: &Interval<T>| t.lo <= l.lo && l.hi <= t.hi;
        if !(within(&config.command_limits[0], &self.trained_limits[0])
            && within(&config.command_limits[1], &self.trained_limits[1]))
        {
            return Err(NackCode::BadConfig);
        }
        config.command_step = c.command_step.map(of);
        config.stop_rate = c.stop_rate.map(of);
        config.smpc.weights = CostWeights::from_array(c.weights.map(of));
        config.stale_after = c.stale_after;
        self.controller
            .set_config(config)
            .map_err(|_| NackCode::BadConfig)?;
        self.settings.watchdog_samples = c.watchdog_samples;
        match c.variant {
            Variant::AsBuilt => {}
            Variant::Fixed => self.controller.set_adaptation(false),
            Variant::Adaptive => self.controller.set_adaptation(true),
        }
        Ok(())
    }

    /// Ends the upload: checked whole (length, CRC), then authenticated
    /// (before anything of it is decoded), then applied. An authentic
    /// upload uses up its counter at once, applied or not: one refused for
    /// the moment (limits that do not hold the last command, say) must not
    /// stay valid for a recorder to replay later, when it would apply.
    fn on_commit(
        &mut self,
        kind: UploadKind,
        proof: Option<(u32, &[u8; TAG_LEN])>,
    ) -> Result<(), NackCode> {
        let data = self.upload.commit(kind)?;
        if let Err(e) = self.auth.check(kind, proof, data) {
            let count = match e {
                AuthError::Missing => &mut self.stats.auth_missing,
                AuthError::BadTag => &mut self.stats.auth_bad_tag,
                AuthError::Replayed => &mut self.stats.auth_replayed,
                AuthError::NoKey => return Err(e.nack_code()),
            };
            *count = count.saturating_add(1);
            return Err(e.nack_code());
        }
        if let Some((counter, _)) = proof {
            self.auth.accept(counter);
        }
        match kind {
            UploadKind::Path => {
                let n = decode_path(data, &mut self.waypoints).map_err(|_| NackCode::BadContent)?;
                self.controller
                    .set_path_through(&self.waypoints[..n])
                    .map_err(|_| NackCode::BadContent)?;
            }
            UploadKind::Model => {
                Self::load_model_upload(&mut self.controller, data)?;
                self.trained_limits = self.controller.config().command_limits;
            }
            UploadKind::Config => {
                let c = NodeConfig::decode(data).map_err(|_| NackCode::BadContent)?;
                self.on_config(&c)?;
            }
        }
        Ok(())
    }

    /// A model upload's commit: its own frame, not inlined, so that the
    /// decoded file (15 kB in `f32`) is on the stack only while a model
    /// upload commits, not at every path commit.
    #[inline(never)]
    fn load_model_upload(
        controller: &mut Controller<T, M, W, H, Z, C, P>,
        data: &[u8],
    ) -> Result<(), NackCode> {
        let mut file = ModelFile::<T>::empty();
        file.decode_into(data).map_err(|_| NackCode::BadContent)?;
        Self::put_models(controller, &file)
    }

    /// The body of [`Node::apply_models`].
    fn put_models(
        controller: &mut Controller<T, M, W, H, Z, C, P>,
        file: &ModelFile<T>,
    ) -> Result<(), NackCode> {
        if M != 1 && M != 2 {
            return Err(NackCode::Unsupported);
        }
        controller
            .load_models(file)
            .map_err(|_| NackCode::BadContent)
    }

    /// Puts a model file's models and command limits into the controller
    /// (see [`ModelFile::candidates`] for which candidates `M` gets), all
    /// or nothing. This is what a model upload does once the file is
    /// complete and checked.
    pub fn apply_models(&mut self, file: &ModelFile<T>) -> Result<(), NackCode> {
        Self::put_models(&mut self.controller, file)?;
        self.trained_limits = self.controller.config().command_limits;
        Ok(())
    }

    fn telemetry(&self, report: &StepReport<T>, answers: u16, step_us: u64) -> Telemetry {
        let active = report.active.min(M.saturating_sub(1));
        let posterior = self.controller.selector().posterior();
        let mut probabilities = [0.0f32; MAX_TELEMETRY_MODELS];
        for (p, q) in probabilities.iter_mut().zip(posterior.iter()) {
            *p = q.to_f64() as f32;
        }
        let cand = &self.controller.candidates()[active];
        let mut weights = [[0.0f32; 2]; 2];
        let mut noise_variance = [0.0f32; 2];
        for ch in Channel::ALL {
            let c = ch.index();
            let blr = &cand.online[c];
            weights[c] = [
                blr.weights()[0].to_f64() as f32,
                blr.weights()[1].to_f64() as f32,
            ];
            noise_variance[c] = blr.noise_variance().to_f64() as f32;
        }
        let (solver_status, qp_iterations) = match &report.smpc {
            Some(info) => (
                match info.qp_status {
                    QpStatus::Optimal => 0,
                    QpStatus::IterationLimit => 1,
                    QpStatus::Infeasible => 2,
                    QpStatus::NumericalFailure => 3,
                },
                u16::try_from(info.qp_iterations).unwrap_or(u16::MAX),
            ),
            None => (255, 0),
        };
        Telemetry {
            answers,
            active: u8::try_from(active).unwrap_or(u8::MAX),
            models: u8::try_from(M).unwrap_or(u8::MAX),
            probabilities,
            weights,
            noise_variance,
            solver_status,
            qp_iterations,
            step_us: u32::try_from(step_us).unwrap_or(u32::MAX),
            progress: report.progress.to_f64() as f32,
            lateral_error: report.lateral_error.to_f64() as f32,
        }
    }

    fn send_command(&mut self, report: &StepReport<T>, answers: u16, tx: &mut impl Transmit) {
        let step_mode = match report.mode {
            StepMode::Optimal => 0,
            StepMode::Fallback(_) => 1,
            StepMode::Stopping => 2,
            StepMode::Finished => 3,
        };
        let mut flags = step_mode | (self.mode.code() << command_flags::NODE_MODE_SHIFT);
        if report.measurement.is_valid() {
            flags |= command_flags::MEASUREMENT_USED;
        }
        if self.watchdog_tripped {
            flags |= command_flags::WATCHDOG;
        }
        let cmd = CommandMsg {
            v: report.command.v.to_f64() as f32,
            omega: report.command.omega.to_f64() as f32,
            answers,
            flags,
        };
        self.stats.commands = self.stats.commands.saturating_add(1);
        self.send(&NodeMessage::Command(cmd), tx);
    }

    fn nack(&mut self, id: u8, seq: u16, code: NackCode, tx: &mut impl Transmit) {
        self.stats.nacks = self.stats.nacks.saturating_add(1);
        self.send(&NodeMessage::Nack(Nack { id, seq, code }), tx);
    }

    fn send(&mut self, msg: &NodeMessage, tx: &mut impl Transmit) {
        tx.send(self.tx_seq, msg);
        self.tx_seq = self.tx_seq.wrapping_add(1);
    }
}

/// Copies as much of `from` as `to` holds; the count copied. (Written so
/// that no length can panic.)
fn copy_into(to: &mut [u8], from: &[u8]) -> usize {
    let mut n = 0;
    for (t, f) in to.iter_mut().zip(from) {
        *t = *f;
        n += 1;
    }
    n
}

/// The controller configuration the firmware example and the simulator
/// share, so that their runs can be compared: one place for the stop ramp,
/// the per-sample command step and the stale-measurement count.
pub mod preset {
    use crate::controller::{ControllerConfig, FeatureBounds, SwitchHandover};
    use crate::model_selection::SelectorConfig;
    use crate::smpc::SmpcConfig;
    use crate::{Interval, Scalar};

    /// Standard deviations of `[x, y, θ, v, ω]` of a stereo
    /// visual-odometry estimator (1 cm, 0.3°, 2 cm/s, 0.02 rad/s): the
    /// simulator's default measurement noise.
    pub const MEASUREMENT_STD: [f64; 5] = [0.01, 0.01, 0.005, 0.02, 0.02];

    /// Samples of command latency of the drive: one, the simulator's
    /// default skid-steer robot, which the firmware example is driven
    /// against. On a robot of yours, set its measured latency.
    pub const COMMAND_LATENCY: u8 = 1;

    /// Predictive standard deviations the online models' targets are
    /// clipped to ([`ControllerConfig::innovation_clip`]). Measured on the
    /// simulator's realistic plant with the tuned weights (5 seeds, BLR-DNN
    /// over DNN, lateral RMS / cumulative cost), unclipped against 3σ:
    /// training terrain 0.92/0.97 and 0.90/0.99, test terrain 0.93/0.83 and
    /// 0.93/0.83, sand → snow 0.98/1.13 and 0.77/0.89: the clip keeps the
    /// visual odometry's outliers from throwing the models off across the
    /// terrain change.
    pub const INNOVATION_CLIP: f64 = 3.0;

    /// Strength of the online models' stabilised forgetting
    /// ([`ControllerConfig::anchor_strength`]): off. Measured on the
    /// simulator's realistic plant with the tuned weights (5 seeds, BLR-DNN
    /// over DNN, lateral RMS / cumulative cost) for ρ = 0, 0.1, 0.3, 1:
    /// training terrain 0.90/0.99, 0.95/0.94, 0.96/1.02, 0.96/0.96; test
    /// terrain 0.93/0.83, 0.94/0.86, 0.99/0.86, 0.93/0.84; sand → snow
    /// 0.77/0.89, 0.72/0.68, 0.83/0.82, 0.82/0.79. ρ = 0.1 is better across
    /// the terrain change and worse on the test terrain; no strength wins
    /// everywhere, so none is imposed.
    pub const ANCHOR_STRENGTH: f64 = 0.0;

    /// The configuration for `M` candidates with these command limits and
    /// measurement noise: the default SMPC and selection, a stop at 1 m/s²
    /// and 2 rad/s², steps of at most 0.2 m/s and 0.4 rad/s per sample, a
    /// frozen sensor noticed after 3 repeats, [`COMMAND_LATENCY`],
    /// [`INNOVATION_CLIP`] and [`ANCHOR_STRENGTH`].
    pub fn config<T: Scalar, const M: usize>(
        command_limits: [Interval<T>; 2],
        measurement_std: [T; 5],
    ) -> ControllerConfig<T, M> {
        let f = T::of;
        ControllerConfig {
            smpc: SmpcConfig::default(),
            command_limits,
            selection: SelectorConfig::default(),
            measurement_std,
            stop_rate: [f(1.0), f(2.0)],
            command_step: [f(0.2), f(0.4)],
            stale_after: 3,
            innovation_clip: f(INNOVATION_CLIP),
            command_latency: COMMAND_LATENCY,
            anchor_strength: f(ANCHOR_STRENGTH),
            switch_handover: SwitchHandover::Carry,
            feature_bounds: FeatureBounds::CommandAware,
        }
    }

    /// [`config`] with a model file's command limits and [`MEASUREMENT_STD`]:
    /// what the firmware runs.
    pub fn config_for<T: Scalar, const M: usize>(
        file: &crate::model_file::ModelFile<T>,
    ) -> ControllerConfig<T, M> {
        config(file.command_limits(), MEASUREMENT_STD.map(T::of))
    }
}
