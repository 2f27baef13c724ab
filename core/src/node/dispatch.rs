//! Messages in: serial bytes through the frame decoder and CAN frames
//! through the CAN receiver, each whole message to its handler, and the
//! answer to a request (ack or nack).

use super::link::{Can, Clock, Link, Serial, Transmit};
use super::setup::Node;
use crate::protocol::can::{CanFrame, CanInput};
use crate::protocol::message::{
    Ack, AuthenticatedCommit, HostMessage, Mode, NackCode, NodeMessage,
};
use crate::protocol::serial::FrameError;
use crate::protocol::MAX_PAYLOAD;
use crate::Scalar;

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
    /// Takes received bytes; answers through `tx`, one whole frame per call.
    pub fn receive(&mut self, bytes: &[u8], clock: &mut impl Clock, tx: &mut impl FnMut(&[u8])) {
        let tx = &mut Serial(tx);
        for &b in bytes {
            let header = match self.decoder.push(b) {
                Some(Ok(header)) => header,
                // Its CRC matched, so its header is the sender's: refused
                // in its own framing, which an old host can read.
                Some(Err(FrameError::Version { version, id, seq })) => {
                    self.refuse_version(version, id, seq, &mut tx.0);
                    continue;
                }
                _ => continue,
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
            HostMessage::Describe => {
                self.describe(tx);
                return;
            }
            HostMessage::Mode(m) => self.on_mode(*m, clock.now_us()),
            HostMessage::Config(c) => self.on_plain_config(c),
            HostMessage::UploadBegin(b) => self.on_begin(b, clock.now_us()),
            HostMessage::UploadChunk(c) => self.on_chunk(c, clock.now_us()),
            HostMessage::UploadCommit(c) => {
                self.expire_upload(clock.now_us());
                self.on_commit(c.kind, None)
            }
            HostMessage::AuthenticatedCommit(AuthenticatedCommit { kind, counter, tag }) => {
                self.expire_upload(clock.now_us());
                self.on_commit(*kind, Some((*counter, tag)))
            }
        };
        match result {
            Ok(()) => self.send(&NodeMessage::Ack(Ack { id, seq }), tx),
            Err(code) => self.nack(id, seq, code, tx),
        }
    }

    fn on_mode(&mut self, m: Mode, now: u64) -> Result<(), NackCode> {
        if m == Mode::Start && !self.controller.is_configured() {
            return Err(NackCode::Unsupported);
        }
        if m == Mode::Start && !self.path_uploaded {
            return Err(NackCode::NoPath);
        }
        if m == Mode::Start {
            if self.mode != Mode::Start || self.watchdog_tripped {
                if self.mode == Mode::Stop {
                    self.controller.restart();
                }
                // Nothing is learned across the pause; the models learned
                // before it are kept.
                self.controller.resume();
                // The watchdog counts from the start: the host gets a
                // whole span for its first estimate, however long the
                // robot stood.
                self.last_state = Some((self.last_state.map_or(0, |(s, _)| s), now));
            }
            // A host that restarted numbers its frames afresh, and it
            // may have restarted while the node drove: every start forgets
            // the newest. (A repeated start may so readmit, once, an
            // estimate overtaken on the way: the price of hearing a
            // restarted host at its start.)
            self.newest_state = None;
            self.watchdog_tripped = false;
        }
        self.mode = m;
        Ok(())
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
