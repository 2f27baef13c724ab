//! What the node counts: estimates taken and dropped, steps, commands,
//! refusals, watchdog trips and authentication failures.

/// Counts of what the node did, besides the decoder's own
/// ([`Node::decoder_stats`](super::Node::decoder_stats)).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct NodeStats {
    /// State estimates received.
    pub states: u32,
    /// Of them dropped unanswered as not newer than the newest taken (a
    /// duplicate, or one overtaken on the way): sequence numbers compared
    /// modulo 2¹⁶, as RFC 1982 compares serial numbers.
    pub stale_states: u32,
    /// Controller steps that planned ([`Controller::step`]).
    ///
    /// [`Controller::step`]: crate::controller::Controller::step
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
    ///
    /// [`NackCode::Unauthenticated`]: crate::protocol::message::NackCode::Unauthenticated
    pub auth_missing: u32,
    /// With an upload key set: authenticated commits whose tag did not
    /// match ([`NackCode::Unauthenticated`]).
    ///
    /// [`NackCode::Unauthenticated`]: crate::protocol::message::NackCode::Unauthenticated
    pub auth_bad_tag: u32,
    /// With an upload key set: authenticated commits with a matching tag
    /// and a counter not above the last accepted ([`NackCode::Replayed`]).
    ///
    /// [`NackCode::Replayed`]: crate::protocol::message::NackCode::Replayed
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
