//! The node itself: its state, its construction (a `const`, all-zero
//! blank for a `static`, configured in place at boot) and what it tells
//! about itself.

use super::link::Link;
use super::stats::NodeStats;
use crate::controller::{CandidateModel, Controller, ControllerConfig, ControllerError};
use crate::model_file::{file_len, ModelFile, ScalarKind};
use crate::path::Path;
use crate::protocol::auth::Authenticator;
use crate::protocol::can::CanReceiver;
use crate::protocol::message::{Mode, NodeConfig};
use crate::protocol::serial::FrameDecoder;
use crate::protocol::upload::Upload;
use crate::{Interval, Scalar};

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
    /// The firmware's version (major, minor, patch) the description
    /// reports (default: this crate's).
    pub firmware_version: [u8; 3],
    /// An upload in progress is dropped when no begin or chunk of it came
    /// for this long, µs (default 5 s; 0: never), so that the rest of an
    /// upload cut off long ago cannot complete it.
    pub upload_timeout_us: u64,
}

impl NodeSettings {
    /// The defaults, in a `const` context.
    pub const DEFAULT: Self = NodeSettings {
        watchdog_samples: 3,
        heartbeat_period_us: 1_000_000,
        telemetry: true,
        firmware_version: CRATE_VERSION,
        upload_timeout_us: 5_000_000,
    };
}

/// This crate's version, major, minor and patch.
const CRATE_VERSION: [u8; 3] = [
    version_part(env!("CARGO_PKG_VERSION_MAJOR")),
    version_part(env!("CARGO_PKG_VERSION_MINOR")),
    version_part(env!("CARGO_PKG_VERSION_PATCH")),
];

/// A decimal version number (saturating at 255).
const fn version_part(digits: &str) -> u8 {
    let bytes = digits.as_bytes();
    let mut value: u32 = 0;
    let mut i = 0;
    while i < bytes.len() {
        value = value * 10 + (bytes[i] - b'0') as u32;
        if value > 255 {
            return 255;
        }
        i += 1;
    }
    value as u8
}

/// The id of a model file: the CRC-32 in its last four bytes (0 for a
/// slice too short to hold one). What [`Node::set_model_crc`] takes.
pub fn model_file_crc(bytes: &[u8]) -> u32 {
    bytes
        .last_chunk::<4>()
        .map_or(0, |b| u32::from_le_bytes(*b))
}

impl Default for NodeSettings {
    fn default() -> Self {
        Self::DEFAULT
    }
}

/// The node around a [`Controller`] (sizes as the controller's, `L` its
/// room for learned candidates' networks) with room for an upload of `U`
/// bytes (at least [`crate::protocol::path_upload_len`] of `P`).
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
    const L: usize = M,
> {
    pub(super) controller: Controller<T, M, W, H, Z, C, P, L>,
    pub(super) settings: NodeSettings,
    pub(super) decoder: FrameDecoder,
    pub(super) upload: Upload<U>,
    /// The upload key and replay counter (all zero bits without a key).
    pub(super) auth: Authenticator,
    pub(super) mode: Mode,
    pub(super) watchdog_tripped: bool,
    /// Sequence number and arrival time of the last state estimate (or of
    /// the start, before the first estimate after it).
    pub(super) last_state: Option<(u16, u64)>,
    /// When the watchdog's last stop command went out.
    pub(super) last_stop_us: u64,
    pub(super) last_heartbeat_us: Option<u64>,
    pub(super) last_host_heartbeat_us: Option<u64>,
    pub(super) link_errors_seen: u32,
    pub(super) solver_failed: bool,
    pub(super) tx_seq: u16,
    pub(super) can: CanReceiver,
    pub(super) state_link: Link,
    /// Requests received over CAN (they carry no sequence number).
    pub(super) can_requests: u16,
    /// The sequence number of the newest state estimate taken since the
    /// last start: an estimate not newer (a duplicate, or one overtaken on
    /// the way) is dropped.
    pub(super) newest_state: Option<u16>,
    /// The command limits of the models in use (the model file's, the
    /// commands their networks were trained on): a configuration may narrow
    /// them, never widen them.
    pub(super) trained_limits: [Interval<T>; 2],
    /// The configuration the node booted with (its command limits the
    /// model file's in use): the defaults its description reports.
    pub(super) boot_config: NodeConfig,
    /// The model file in use ([`model_file_crc`]; 0: not known).
    pub(super) model_crc: u32,
    /// Whether a path was uploaded: until then a start is refused (the
    /// path given at construction is only a placeholder).
    pub(super) path_uploaded: bool,
    /// When the upload in progress last got a begin or a chunk.
    pub(super) upload_touched_us: u64,
    pub(super) stats: NodeStats,
}

/// Upload room of a [`PaperNode`]: an `f32` model file (the larger of it
/// and a path of 256 waypoints).
pub const PAPER_UPLOAD_BYTES: usize = file_len(ScalarKind::F32);

/// The node of a [`crate::controller::PaperController`] (`f64` model files
/// are too large for its upload room; the firmware takes `f32` ones), with
/// room for `L` learned candidates' networks (all `M` unless given; the
/// firmware's MM: `PaperNode<f32, 2, 1>`).
pub type PaperNode<T, const M: usize, const L: usize = M> =
    Node<T, M, 20, 30, 60, 90, 256, PAPER_UPLOAD_BYTES, L>;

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
        const L: usize,
    > Node<T, M, W, H, Z, C, P, U, L>
{
    /// A node in [`Mode::Stop`] around `controller`.
    pub fn new(controller: Controller<T, M, W, H, Z, C, P, L>, settings: NodeSettings) -> Self {
        let mut node = Self::unconfigured();
        node.controller = controller;
        node.settings = settings;
        node.booted();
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
    /// static mut NODE: PaperNode<f32, 2, 1> = PaperNode::unconfigured();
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
                firmware_version: [0; 3],
                upload_timeout_us: 0,
            },
            decoder: FrameDecoder::new(),
            upload: Upload::new(),
            auth: Authenticator::new(),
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
            boot_config: NodeConfig::ZERO,
            model_crc: 0,
            path_uploaded: false,
            upload_touched_us: 0,
            stats: NodeStats::ZERO,
        }
    }

    /// After a configuration at boot: the model file's limits and the
    /// defaults are the controller's now.
    fn booted(&mut self) {
        self.trained_limits = self.controller.config().command_limits;
        self.boot_config = self.config_message();
    }

    /// Tells the node which model file it was configured from (its
    /// [`model_file_crc`]), for its description; a model upload sets it
    /// itself.
    pub fn set_model_crc(&mut self, crc: u32) {
        self.model_crc = crc;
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
        self.booted();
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
        self.booted();
        Ok(())
    }

    /// [`Node::configure_from_file`] from the file's bytes and the path's
    /// waypoints, streamed ([`Controller::configure_from_model_bytes`]):
    /// a microcontroller's boot, with neither a decoded file nor a path on
    /// its stack.
    pub fn configure_from_model_bytes(
        &mut self,
        settings: NodeSettings,
        config: impl FnOnce([Interval<T>; 2]) -> ControllerConfig<T, M>,
        bytes: &[u8],
        waypoints: &[[T; 2]],
    ) -> Result<(), ControllerError> {
        self.controller
            .configure_from_model_bytes(config, bytes, waypoints)?;
        self.settings = settings;
        self.trained_limits = self.controller.config().command_limits;
        Ok(())
    }

    /// The controller.
    pub fn controller(&self) -> &Controller<T, M, W, H, Z, C, P, L> {
        &self.controller
    }

    /// The link the last state estimate came on (where the watchdog's and
    /// the heartbeat's messages belong: poll that link).
    pub fn state_link(&self) -> Link {
        self.state_link
    }

    /// Whether a path was uploaded, so that a start is accepted.
    pub fn has_path(&self) -> bool {
        self.path_uploaded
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
}
