//! The device-side application: protocol bytes in, one controller step per
//! state estimate, commands and telemetry out, with the watchdog and the
//! heartbeat.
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
//!   than `watchdog_samples` sample times since the last one or the start,
//!   the node ramps the command to zero at the configured deceleration,
//!   one command per sample time, and stays stopped until the next start.
//! * A state estimate whose sequence number is not newer than the newest
//!   taken since the last start (a duplicate, or one a later estimate
//!   overtook) is dropped unanswered and counted
//!   ([`NodeStats::stale_states`]); it does not feed the watchdog. Every
//!   start, a watchdog trip, and, stopped or holding, a watchdog's span
//!   without an estimate forget the newest, for a host that restarted.
//! * Learning does not go on while stopped: stopped or holding, estimates
//!   get the stop ([`Controller::stop_step`], which learns nothing), and a
//!   start from stop, hold or the watchdog calls [`Controller::resume`], so
//!   that nothing is learned across the pause; the online models are
//!   kept.
//! * A start is refused until a path was uploaded ([`Node::has_path`]).
//! * A configuration may narrow the command limits of the models in use
//!   (the model file's: the commands their networks were trained on),
//!   never widen them; the limits must hold zero and, while driving, the
//!   last command ([`ControllerConfig::command_limits`]).
//! * A start after [`Mode::Stop`] follows the path from its beginning; after
//!   [`Mode::Hold`] or the watchdog it resumes from where the robot is.
//! * Heartbeat: one [`NodeHeartbeat`] per `heartbeat_period_us`.
//! * A describe request is answered with the node's [`Node::identity`]
//!   and its configuration, in use and at boot (the defaults).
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
//!
//! [`Mode::Start`]: crate::protocol::message::Mode::Start
//! [`Mode::Stop`]: crate::protocol::message::Mode::Stop
//! [`Mode::Hold`]: crate::protocol::message::Mode::Hold
//! [`Controller::step`]: crate::controller::Controller::step
//! [`Controller::stop_step`]: crate::controller::Controller::stop_step
//! [`Controller::resume`]: crate::controller::Controller::resume
//! [`ControllerConfig::command_limits`]: crate::controller::ControllerConfig::command_limits
//! [`NodeHeartbeat`]: crate::protocol::message::NodeHeartbeat
//! [`AuthenticatedCommit`]: crate::protocol::message::AuthenticatedCommit
//! [`NackCode::Unauthenticated`]: crate::protocol::message::NackCode::Unauthenticated
//! [`NackCode::Replayed`]: crate::protocol::message::NackCode::Replayed

// The node and its construction are `setup`; messages come in through
// `dispatch`, a state estimate's step is `step`, uploads and configuration
// are `upload`, the description `describe`, the watchdog and the heartbeat
// `watchdog`, and everything the node sends leaves through `reply`. The links (`link`) and the counts
// (`stats`) are below them all.
mod describe;
mod dispatch;
mod link;
mod reply;
mod setup;
mod stats;
mod step;
mod upload;
mod watchdog;

pub use crate::preset;
pub use link::{Can, Clock, Link, Serial, Transmit};
pub use setup::{model_file_crc, Node, NodeSettings, PaperNode, PAPER_UPLOAD_BYTES};
pub use stats::NodeStats;
