//! The messages and their payloads: a fixed little-endian layout per
//! message id, documented byte by byte in `docs/PROTOCOL.md`. Floats are
//! `f32` on the wire whatever the controller's scalar is.

use super::wire::{Reader, WireError, Writer};

pub use super::config::{NodeConfig, Variant};
pub use super::describe::{identity_flags, ConfigReport, ConfigWhich, Identity};
pub use super::nack::NackCode;

/// Message ids. Host → node ids are below `0x80`, node → host ids above.
pub mod id {
    /// [`super::StateEstimate`].
    pub const STATE: u8 = 0x01;
    /// [`super::UploadBegin`].
    pub const UPLOAD_BEGIN: u8 = 0x10;
    /// [`super::UploadChunk`].
    pub const UPLOAD_CHUNK: u8 = 0x11;
    /// [`super::UploadCommit`].
    pub const UPLOAD_COMMIT: u8 = 0x12;
    /// [`super::AuthenticatedCommit`].
    pub const UPLOAD_COMMIT_AUTH: u8 = 0x13;
    /// [`super::NodeConfig`].
    pub const CONFIG: u8 = 0x20;
    /// [`super::Mode`].
    pub const MODE: u8 = 0x30;
    /// [`super::HostHeartbeat`].
    pub const HOST_HEARTBEAT: u8 = 0x40;
    /// [`super::HostMessage::Describe`].
    pub const DESCRIBE: u8 = 0x50;
    /// [`super::CommandMsg`].
    pub const COMMAND: u8 = 0x81;
    /// [`super::Telemetry`].
    pub const TELEMETRY: u8 = 0x82;
    /// [`super::Ack`].
    pub const ACK: u8 = 0x83;
    /// [`super::Nack`].
    pub const NACK: u8 = 0x84;
    /// [`super::NodeHeartbeat`].
    pub const NODE_HEARTBEAT: u8 = 0x85;
    /// [`super::Identity`].
    pub const IDENTITY: u8 = 0x86;
    /// [`super::ConfigReport`].
    pub const CONFIG_REPORT: u8 = 0x87;
}

/// Largest number of candidate models telemetry reports.
pub const MAX_TELEMETRY_MODELS: usize = 4;

/// Bytes of the tag an [`AuthenticatedCommit`] carries: a whole
/// HMAC-SHA256, not truncated ([`super::auth`] computes and checks it).
pub const TAG_LEN: usize = 32;

/// A state estimate from the robot's localisation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StateEstimate {
    /// Time stamp of the estimate, µs (any epoch, increasing).
    pub stamp_us: u64,
    /// `[x, y, θ]`, m and rad.
    pub pose: [f32; 3],
    /// `[v, ω]`, m/s and rad/s.
    pub twist: [f32; 2],
    /// Standard deviations of `[x, y, θ, v, ω]`, if the estimator gives them.
    pub std: Option<[f32; 5]>,
}

/// What an upload carries.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum UploadKind {
    /// A path: `u16` waypoint count, then `x, y` as `f32` per waypoint.
    Path,
    /// A model file (see `infeat-sim`'s `model_file`).
    Model,
    /// A configuration: exactly the payload of the [`NodeConfig`] message
    /// ([`NodeConfig::LEN`] bytes), applied as that message is. Its own
    /// kind so that a configuration can be authenticated like the others
    /// ([`super::auth`]).
    Config,
}

impl UploadKind {
    /// The byte on the wire (and in the authentication tag's input).
    pub fn code(self) -> u8 {
        match self {
            UploadKind::Path => 1,
            UploadKind::Model => 2,
            UploadKind::Config => 3,
        }
    }

    /// The kind of a byte on the wire.
    pub fn from_code(c: u8) -> Result<Self, WireError> {
        match c {
            1 => Ok(UploadKind::Path),
            2 => Ok(UploadKind::Model),
            3 => Ok(UploadKind::Config),
            _ => Err(WireError::BadValue("kind")),
        }
    }
}

/// Starts an upload of `length` bytes whose CRC-32 (ISO-HDLC) is `crc`;
/// any upload in progress is dropped.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct UploadBegin {
    /// What is uploaded.
    pub kind: UploadKind,
    /// Total bytes.
    pub length: u32,
    /// CRC-32/ISO-HDLC of all of them.
    pub crc: u32,
}

/// Bytes of an upload at `offset`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct UploadChunk<'a> {
    /// Offset of `data` in the upload.
    pub offset: u32,
    /// The bytes (at most [`super::MAX_CHUNK`]).
    pub data: &'a [u8],
}

/// Applies a complete upload (atomically: all of it or nothing).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct UploadCommit {
    /// What was uploaded (must match the begin).
    pub kind: UploadKind,
}

/// [`UploadCommit`] with the proof that the holder of the node's upload
/// key sent this upload ([`super::auth`]): the node applies it only if
/// `tag` is the HMAC-SHA256 of the upload under its key and `counter` is
/// above the last one it accepted.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct AuthenticatedCommit {
    /// What was uploaded (must match the begin).
    pub kind: UploadKind,
    /// The replay counter: greater than that of every upload the node
    /// accepted before.
    pub counter: u32,
    /// [`super::auth::tag`] of the kind, the counter and the content.
    pub tag: [u8; TAG_LEN],
}

/// The node's mode.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mode {
    /// Controlled stop; the next start begins the path again.
    Stop,
    /// Follow the path.
    Start,
    /// Controlled stop; the next start resumes where the robot is.
    Hold,
}

impl Mode {
    /// The byte on the wire.
    pub fn code(self) -> u8 {
        match self {
            Mode::Stop => 0,
            Mode::Start => 1,
            Mode::Hold => 2,
        }
    }

    fn from_code(c: u8) -> Result<Self, WireError> {
        match c {
            0 => Ok(Mode::Stop),
            1 => Ok(Mode::Start),
            2 => Ok(Mode::Hold),
            _ => Err(WireError::BadValue("mode")),
        }
    }
}

/// The host is alive.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct HostHeartbeat {
    /// The host's uptime, ms.
    pub uptime_ms: u32,
}

/// A message from the host to the node.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum HostMessage<'a> {
    /// A state estimate: the node answers with a command.
    State(StateEstimate),
    /// Starts an upload.
    UploadBegin(UploadBegin),
    /// Part of an upload.
    UploadChunk(UploadChunk<'a>),
    /// Ends an upload.
    UploadCommit(UploadCommit),
    /// Ends an upload, authenticated.
    AuthenticatedCommit(AuthenticatedCommit),
    /// New configuration.
    Config(NodeConfig),
    /// New mode.
    Mode(Mode),
    /// Liveness.
    Heartbeat(HostHeartbeat),
    /// Asks the node to describe itself: answered with its
    /// [`Identity`] and two [`ConfigReport`]s (in use, at boot).
    Describe,
}

/// Flag bits of [`CommandMsg::flags`].
pub mod command_flags {
    /// Bits 0–1: how the command was made (0 optimal, 1 fallback to an
    /// older plan, 2 stopping, 3 finished).
    pub const STEP_MODE_MASK: u8 = 0b0000_0011;
    /// The measurement was used (finite and fresh).
    pub const MEASUREMENT_USED: u8 = 0b0000_0100;
    /// The watchdog stopped the node (no state estimates).
    pub const WATCHDOG: u8 = 0b0000_1000;
    /// Bits 4–5: the node's mode (0 stop, 1 start, 2 hold).
    pub const NODE_MODE_SHIFT: u8 = 4;
    /// Mask of the node's mode after shifting.
    pub const NODE_MODE_MASK: u8 = 0b11;
}

/// The command for the robot.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CommandMsg {
    /// Speed command, m/s.
    pub v: f32,
    /// Turn-rate command, rad/s.
    pub omega: f32,
    /// Sequence number of the state estimate it answers (that of the last
    /// one when the watchdog commands the stop).
    pub answers: u16,
    /// [`command_flags`].
    pub flags: u8,
}

/// What the controller did in a step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Telemetry {
    /// Sequence number of the state estimate of the step.
    pub answers: u16,
    /// Index of the active candidate model.
    pub active: u8,
    /// Number of candidates (at most [`MAX_TELEMETRY_MODELS`] are listed).
    pub models: u8,
    /// Posterior probability of each candidate (the first `models`).
    pub probabilities: [f32; MAX_TELEMETRY_MODELS],
    /// The active candidate's online weights `[speed, turn rate] × [w_f, w_ξ]`.
    pub weights: [[f32; 2]; 2],
    /// The active candidate's noise variances `[speed, turn rate]`.
    pub noise_variance: [f32; 2],
    /// QP status of the last pass (0 optimal, 1 iteration limit,
    /// 2 infeasible, 3 numerical failure, 255 no solve).
    pub solver_status: u8,
    /// QP iterations in the step (saturating).
    pub qp_iterations: u16,
    /// Duration of the step, µs (saturating).
    pub step_us: u32,
    /// Progress along the path, m.
    pub progress: f32,
    /// Lateral error, m.
    pub lateral_error: f32,
}

/// A request was applied.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Ack {
    /// Its message id.
    pub id: u8,
    /// Its sequence number.
    pub seq: u16,
}

/// A request was rejected.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Nack {
    /// Its message id.
    pub id: u8,
    /// Its sequence number.
    pub seq: u16,
    /// Why.
    pub code: NackCode,
}

/// Health bits of [`NodeHeartbeat::health`].
pub mod health {
    /// The watchdog has stopped the node since the last start.
    pub const WATCHDOG: u8 = 0b0000_0001;
    /// No host heartbeat for more than three periods.
    pub const HOST_SILENT: u8 = 0b0000_0010;
    /// The serial decoder rejected a frame since the last heartbeat.
    pub const LINK_ERRORS: u8 = 0b0000_0100;
    /// The last SMPC solve failed.
    pub const SOLVER_FAILED: u8 = 0b0000_1000;
}

/// The node is alive.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct NodeHeartbeat {
    /// The node's uptime, ms.
    pub uptime_ms: u32,
    /// [`health`] bits.
    pub health: u8,
    /// The node's [`Mode`] code.
    pub mode: u8,
    /// [`super::PROTOCOL_VERSION`].
    pub version: u8,
}

/// A message from the node to the host.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum NodeMessage {
    /// A command.
    Command(CommandMsg),
    /// What the step did.
    Telemetry(Telemetry),
    /// A request was applied.
    Ack(Ack),
    /// A request was rejected.
    Nack(Nack),
    /// Liveness.
    Heartbeat(NodeHeartbeat),
    /// Who the node is (an answer to [`HostMessage::Describe`]).
    Identity(Identity),
    /// How it is set (an answer to [`HostMessage::Describe`]).
    Config(ConfigReport),
}

impl<'a> HostMessage<'a> {
    /// The message id.
    pub fn id(&self) -> u8 {
        match self {
            HostMessage::State(_) => id::STATE,
            HostMessage::UploadBegin(_) => id::UPLOAD_BEGIN,
            HostMessage::UploadChunk(_) => id::UPLOAD_CHUNK,
            HostMessage::UploadCommit(_) => id::UPLOAD_COMMIT,
            HostMessage::AuthenticatedCommit(_) => id::UPLOAD_COMMIT_AUTH,
            HostMessage::Config(_) => id::CONFIG,
            HostMessage::Mode(_) => id::MODE,
            HostMessage::Heartbeat(_) => id::HOST_HEARTBEAT,
            HostMessage::Describe => id::DESCRIBE,
        }
    }

    /// Parses the payload of message `id`. `Ok(None)` for an id that is not
    /// a host message.
    pub fn decode(id: u8, payload: &'a [u8]) -> Result<Option<Self>, WireError> {
        let mut r = Reader::new(payload);
        let msg = match id {
            id::STATE => {
                let stamp_us = r.u64()?;
                let pose = r.f32s::<3>()?;
                let twist = r.f32s::<2>()?;
                let std = match r.u8()? {
                    0 => None,
                    1 => Some(r.f32s::<5>()?),
                    _ => return Err(WireError::BadValue("has_std")),
                };
                HostMessage::State(StateEstimate {
                    stamp_us,
                    pose,
                    twist,
                    std,
                })
            }
            id::UPLOAD_BEGIN => HostMessage::UploadBegin(UploadBegin {
                kind: UploadKind::from_code(r.u8()?)?,
                length: r.u32()?,
                crc: r.u32()?,
            }),
            id::UPLOAD_CHUNK => {
                let offset = r.u32()?;
                let data = r.rest();
                if data.len() > super::MAX_CHUNK {
                    return Err(WireError::BadValue("data"));
                }
                HostMessage::UploadChunk(UploadChunk { offset, data })
            }
            id::UPLOAD_COMMIT => HostMessage::UploadCommit(UploadCommit {
                kind: UploadKind::from_code(r.u8()?)?,
            }),
            id::UPLOAD_COMMIT_AUTH => {
                let kind = UploadKind::from_code(r.u8()?)?;
                let counter = r.u32()?;
                let tag = <[u8; TAG_LEN]>::try_from(r.bytes(TAG_LEN)?)
                    .map_err(|_| WireError::TooShort)?;
                HostMessage::AuthenticatedCommit(AuthenticatedCommit { kind, counter, tag })
            }
            id::CONFIG => HostMessage::Config(NodeConfig::read(&mut r)?),
            id::MODE => HostMessage::Mode(Mode::from_code(r.u8()?)?),
            id::HOST_HEARTBEAT => HostMessage::Heartbeat(HostHeartbeat {
                uptime_ms: r.u32()?,
            }),
            id::DESCRIBE => HostMessage::Describe,
            _ => return Ok(None),
        };
        r.finish()?;
        Ok(Some(msg))
    }

    /// Writes the payload into `out`; returns its length.
    pub fn encode(&self, out: &mut [u8]) -> Result<usize, WireError> {
        let mut w = Writer::new(out);
        match self {
            HostMessage::State(s) => {
                w.u64(s.stamp_us)?;
                w.f32s(&s.pose)?;
                w.f32s(&s.twist)?;
                match &s.std {
                    None => w.u8(0)?,
                    Some(std) => {
                        w.u8(1)?;
                        w.f32s(std)?;
                    }
                }
            }
            HostMessage::UploadBegin(b) => {
                w.u8(b.kind.code())?;
                w.u32(b.length)?;
                w.u32(b.crc)?;
            }
            HostMessage::UploadChunk(c) => {
                if c.data.len() > super::MAX_CHUNK {
                    return Err(WireError::BufferTooSmall);
                }
                w.u32(c.offset)?;
                w.bytes(c.data)?;
            }
            HostMessage::UploadCommit(c) => w.u8(c.kind.code())?,
            HostMessage::AuthenticatedCommit(c) => {
                w.u8(c.kind.code())?;
                w.u32(c.counter)?;
                w.bytes(&c.tag)?;
            }
            HostMessage::Config(c) => c.write(&mut w)?,
            HostMessage::Mode(m) => w.u8(m.code())?,
            HostMessage::Heartbeat(h) => w.u32(h.uptime_ms)?,
            HostMessage::Describe => {}
        }
        Ok(w.len())
    }
}

impl NodeMessage {
    /// The message id.
    pub fn id(&self) -> u8 {
        match self {
            NodeMessage::Command(_) => id::COMMAND,
            NodeMessage::Telemetry(_) => id::TELEMETRY,
            NodeMessage::Ack(_) => id::ACK,
            NodeMessage::Nack(_) => id::NACK,
            NodeMessage::Heartbeat(_) => id::NODE_HEARTBEAT,
            NodeMessage::Identity(_) => id::IDENTITY,
            NodeMessage::Config(_) => id::CONFIG_REPORT,
        }
    }

    /// Parses the payload of message `id`. `Ok(None)` for an id that is not
    /// a node message.
    pub fn decode(id: u8, payload: &[u8]) -> Result<Option<Self>, WireError> {
        let mut r = Reader::new(payload);
        let msg = match id {
            id::COMMAND => NodeMessage::Command(CommandMsg {
                v: r.f32()?,
                omega: r.f32()?,
                answers: r.u16()?,
                flags: r.u8()?,
            }),
            id::TELEMETRY => {
                let answers = r.u16()?;
                let active = r.u8()?;
                let models = r.u8()?;
                let listed = usize::from(models).min(MAX_TELEMETRY_MODELS);
                let mut probabilities = [0.0; MAX_TELEMETRY_MODELS];
                for p in probabilities.iter_mut().take(listed) {
                    *p = r.f32()?;
                }
                NodeMessage::Telemetry(Telemetry {
                    answers,
                    active,
                    models,
                    probabilities,
                    weights: [r.f32s()?, r.f32s()?],
                    noise_variance: r.f32s()?,
                    solver_status: r.u8()?,
                    qp_iterations: r.u16()?,
                    step_us: r.u32()?,
                    progress: r.f32()?,
                    lateral_error: r.f32()?,
                })
            }
            id::ACK => NodeMessage::Ack(Ack {
                id: r.u8()?,
                seq: r.u16()?,
            }),
            id::NACK => NodeMessage::Nack(Nack {
                id: r.u8()?,
                seq: r.u16()?,
                code: NackCode::from_code(r.u8()?)?,
            }),
            id::NODE_HEARTBEAT => NodeMessage::Heartbeat(NodeHeartbeat {
                uptime_ms: r.u32()?,
                health: r.u8()?,
                mode: r.u8()?,
                version: r.u8()?,
            }),
            id::IDENTITY => NodeMessage::Identity(Identity::read(&mut r)?),
            id::CONFIG_REPORT => NodeMessage::Config(ConfigReport::read(&mut r)?),
            _ => return Ok(None),
        };
        r.finish()?;
        Ok(Some(msg))
    }

    /// Writes the payload into `out`; returns its length.
    pub fn encode(&self, out: &mut [u8]) -> Result<usize, WireError> {
        let mut w = Writer::new(out);
        match self {
            NodeMessage::Command(c) => {
                w.f32(c.v)?;
                w.f32(c.omega)?;
                w.u16(c.answers)?;
                w.u8(c.flags)?;
            }
            NodeMessage::Telemetry(t) => {
                w.u16(t.answers)?;
                w.u8(t.active)?;
                w.u8(t.models)?;
                let listed = usize::from(t.models).min(MAX_TELEMETRY_MODELS);
                w.f32s(&t.probabilities[..listed])?;
                w.f32s(&t.weights[0])?;
                w.f32s(&t.weights[1])?;
                w.f32s(&t.noise_variance)?;
                w.u8(t.solver_status)?;
                w.u16(t.qp_iterations)?;
                w.u32(t.step_us)?;
                w.f32(t.progress)?;
                w.f32(t.lateral_error)?;
            }
            NodeMessage::Ack(a) => {
                w.u8(a.id)?;
                w.u16(a.seq)?;
            }
            NodeMessage::Nack(n) => {
                w.u8(n.id)?;
                w.u16(n.seq)?;
                w.u8(n.code.code())?;
            }
            NodeMessage::Heartbeat(h) => {
                w.u32(h.uptime_ms)?;
                w.u8(h.health)?;
                w.u8(h.mode)?;
                w.u8(h.version)?;
            }
            NodeMessage::Identity(i) => i.write(&mut w)?,
            NodeMessage::Config(c) => c.write(&mut w)?,
        }
        Ok(w.len())
    }
}
