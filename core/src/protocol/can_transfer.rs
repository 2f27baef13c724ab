//! Segmented transfers: the host messages that do not fit one CAN frame
//! (uploads, configuration, describe) carried over CAN as their serial
//! payload, and the node's that do not (its description) the other way,
//! in frames of their own laid out alike ([`Direction`]).
//!
//! A transfer is one `TRANSFER_START` frame — a transfer id, the serial
//! message id, the payload's length and a CRC-32 (ISO-HDLC, as the serial
//! frames use) over those four header bytes and the payload, so that a
//! damaged message id or length is caught like a damaged payload — then
//! `TRANSFER_DATA` frames of six payload bytes each, numbered from 0, the
//! last one padded with zeros. The receiver hands the payload out only when
//! all of it is in and its CRC matches;
//! the node then treats it exactly like the serial frame of that message
//! and answers `NODE_ACK` with the message id and the transfer id.
//!
//! The host counts transfer ids up (wrapping); a `TRANSFER_START` drops any
//! transfer in progress, and a data frame of another transfer or out of
//! order ends the transfer in progress with an error, reported once for
//! that transfer: the rest of its frames are dropped quietly. CAN keeps the
//! order
//! of one sender's frames, so a gap means a lost frame: the host sends the
//! whole transfer again.
//!
//! ```
//! use infeat::protocol::can::CanFrame;
//! use infeat::protocol::can_transfer::{encode_transfer, TransferInput, TransferReceiver};
//! use infeat::protocol::message::{HostMessage, UploadCommit, UploadKind};
//!
//! let msg = HostMessage::UploadCommit(UploadCommit { kind: UploadKind::Path });
//! let mut frames: Vec<CanFrame> = Vec::new();
//! encode_transfer(&msg, 7, &mut |f: &CanFrame| frames.push(*f))?;
//!
//! let mut rx = TransferReceiver::new();
//! let inputs: Vec<TransferInput> = frames.iter().map(|f| rx.push(f)).collect();
//! let (last, before) = inputs.split_last().unwrap();
//! assert!(before.iter().all(|i| *i == TransferInput::Partial));
//! assert_eq!(*last, TransferInput::Complete { message: msg.id(), transfer: 7 });
//! assert_eq!(HostMessage::decode(msg.id(), rx.payload())?, Some(msg));
//! # Ok::<(), infeat::protocol::wire::WireError>(())
//! ```

use super::can_frame::{
    CanFrame, MessageSpec, NODE_TRANSFER_DATA, NODE_TRANSFER_START, TRANSFER_DATA, TRANSFER_START,
};
use super::message::{HostMessage, NackCode, NodeMessage};
use super::serial::CRC32;
use super::wire::WireError;
use super::MAX_PAYLOAD;

/// Payload bytes per `TRANSFER_DATA` frame.
pub const SEGMENT_BYTES: usize = 6;

/// `TRANSFER_DATA` frames of the largest payload.
pub const MAX_SEGMENTS: usize = MAX_PAYLOAD.div_ceil(SEGMENT_BYTES);

/// Which way a transfer goes: each way has its own two frames, laid out
/// alike.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Direction {
    /// `TRANSFER_START`, `TRANSFER_DATA`: host messages (uploads,
    /// configuration, describe).
    HostToNode,
    /// `NODE_TRANSFER_START`, `NODE_TRANSFER_DATA`: node messages that do
    /// not fit one frame (the description).
    NodeToHost,
}

impl Direction {
    /// Its start frame and its data frame.
    pub const fn frames(self) -> (&'static MessageSpec, &'static MessageSpec) {
        match self {
            Direction::HostToNode => (&TRANSFER_START, &TRANSFER_DATA),
            Direction::NodeToHost => (&NODE_TRANSFER_START, &NODE_TRANSFER_DATA),
        }
    }
}

/// The frames of `msg` as transfer `transfer`, through `out`.
pub fn encode_transfer(
    msg: &HostMessage<'_>,
    transfer: u8,
    out: &mut impl FnMut(&CanFrame),
) -> Result<(), WireError> {
    let mut payload = [0u8; MAX_PAYLOAD];
    let n = msg.encode(&mut payload)?;
    let payload = payload.get(..n).ok_or(WireError::BufferTooSmall)?;
    encode_payload(Direction::HostToNode, msg.id(), transfer, payload, out);
    Ok(())
}

/// The frames of the node's `msg` as its transfer `transfer`, through
/// `out`.
pub fn encode_node_transfer(
    msg: &NodeMessage,
    transfer: u8,
    out: &mut impl FnMut(&CanFrame),
) -> Result<(), WireError> {
    let mut payload = [0u8; MAX_PAYLOAD];
    let n = msg.encode(&mut payload)?;
    let payload = payload.get(..n).ok_or(WireError::BufferTooSmall)?;
    encode_payload(Direction::NodeToHost, msg.id(), transfer, payload, out);
    Ok(())
}

fn encode_payload(
    direction: Direction,
    message: u8,
    transfer: u8,
    payload: &[u8],
    out: &mut impl FnMut(&CanFrame),
) {
    let (start, data) = direction.frames();
    out(&start_frame(start, transfer, message, payload));
    for (index, segment) in payload.chunks(SEGMENT_BYTES).enumerate() {
        out(&data_frame(data, transfer, index as u8, segment));
    }
}

fn start_frame(spec: &MessageSpec, transfer: u8, message: u8, payload: &[u8]) -> CanFrame {
    let length = payload.len() as u16;
    spec.encode(&[
        f64::from(transfer),
        f64::from(message),
        f64::from(length),
        f64::from(transfer_crc(transfer, message, length, payload)),
    ])
}

/// The CRC-32 of a transfer: its header bytes (transfer id, message id,
/// length little-endian) and then its payload.
pub fn transfer_crc(transfer: u8, message: u8, length: u16, payload: &[u8]) -> u32 {
    let [l0, l1] = length.to_le_bytes();
    let mut digest = CRC32.digest();
    digest.update(&[transfer, message, l0, l1]);
    digest.update(payload);
    digest.finalize()
}

fn data_frame(spec: &MessageSpec, transfer: u8, index: u8, segment: &[u8]) -> CanFrame {
    let mut bytes = [0u8; 8];
    if let Some(head) = bytes.get_mut(..segment.len()) {
        head.copy_from_slice(segment);
    }
    let mut frame = spec.encode(&[f64::from(transfer), f64::from(index), 0.0]);
    // The segment is raw bytes: packed as the 48-bit `data` signal's raw
    // value, not through a physical value.
    if let Some(data) = spec.signals.get(2) {
        data.pack(i64::from_le_bytes(bytes), &mut frame.data);
    }
    frame
}

/// What a frame did to the transfer in progress.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TransferInput {
    /// Not a transfer frame.
    NotTransfer,
    /// Part of a transfer (or the rest of a failed one); nothing to do yet.
    Partial,
    /// A whole transfer is in and its CRC matches: [`TransferReceiver::payload`]
    /// holds the payload of serial message `message`.
    Complete {
        /// The serial message id.
        message: u8,
        /// The transfer id.
        transfer: u8,
    },
    /// The transfer failed; nothing of it is kept.
    Failed {
        /// The serial message id (0 when no transfer was in progress).
        message: u8,
        /// The transfer that failed: the one in progress, or the frame's
        /// when none was.
        transfer: u8,
        /// Why: [`NackCode::TooLarge`] (announced length),
        /// [`NackCode::BadOffset`] (a frame out of order, of another
        /// transfer or with none in progress), [`NackCode::BadChecksum`].
        code: NackCode,
    },
}

/// The announced transfer being received.
#[derive(Debug, Clone, Copy)]
struct Announced {
    transfer: u8,
    message: u8,
    length: usize,
    crc: u32,
}

/// Reassembles transfers, one at a time.
#[derive(Debug, Clone)]
pub struct TransferReceiver {
    buf: [u8; MAX_PAYLOAD],
    received: usize,
    next: u8,
    announced: Option<Announced>,
    /// The transfer that failed last: its remaining frames are dropped
    /// without another answer.
    failed: Option<u8>,
    /// Transfers dropped by a new `TRANSFER_START` before they completed.
    pub abandoned: u32,
    /// Frames of a failed transfer that came after its failure.
    pub dropped: u32,
    direction: Direction,
}

impl Default for TransferReceiver {
    fn default() -> Self {
        Self::new()
    }
}

fn field(spec: &MessageSpec, i: usize, frame: &CanFrame) -> i64 {
    spec.signals[i].unpack(&frame.data)
}

impl TransferReceiver {
    /// Nothing in progress; takes the host's transfers (what the node
    /// receives).
    pub const fn new() -> Self {
        Self::of(Direction::HostToNode)
    }

    /// Nothing in progress; takes the transfers of `direction` (a host
    /// takes [`Direction::NodeToHost`]).
    pub const fn of(direction: Direction) -> Self {
        TransferReceiver {
            buf: [0; MAX_PAYLOAD],
            received: 0,
            next: 0,
            announced: None,
            failed: None,
            abandoned: 0,
            dropped: 0,
            direction,
        }
    }

    /// The payload of the last [`TransferInput::Complete`] transfer.
    pub fn payload(&self) -> &[u8] {
        &self.buf[..self.received.min(MAX_PAYLOAD)]
    }

    /// Takes one frame.
    pub fn push(&mut self, frame: &CanFrame) -> TransferInput {
        let is = |spec: &MessageSpec| frame.id == spec.id && frame.len == spec.len;
        let (start, data) = self.direction.frames();
        if is(start) {
            self.start(frame)
        } else if is(data) {
            self.data(frame)
        } else {
            TransferInput::NotTransfer
        }
    }

    fn start(&mut self, frame: &CanFrame) -> TransferInput {
        if self.announced.take().is_some() {
            self.abandoned = self.abandoned.saturating_add(1);
        }
        self.received = 0;
        self.next = 0;
        self.failed = None;
        let a = Announced {
            transfer: field(&TRANSFER_START, 0, frame) as u8,
            message: field(&TRANSFER_START, 1, frame) as u8,
            length: field(&TRANSFER_START, 2, frame) as usize,
            crc: field(&TRANSFER_START, 3, frame) as u32,
        };
        if a.length > MAX_PAYLOAD {
            return self.fail(a.message, a.transfer, NackCode::TooLarge);
        }
        self.announced = Some(a);
        if a.length == 0 {
            return self.finish(a);
        }
        TransferInput::Partial
    }

    fn data(&mut self, frame: &CanFrame) -> TransferInput {
        let transfer = field(&TRANSFER_DATA, 0, frame) as u8;
        let index = field(&TRANSFER_DATA, 1, frame) as u8;
        let Some(a) = self.announced else {
            if self.failed == Some(transfer) {
                self.dropped = self.dropped.saturating_add(1);
                return TransferInput::Partial;
            }
            return self.fail(0, transfer, NackCode::BadOffset);
        };
        if transfer != a.transfer || index != self.next {
            // The transfer in progress is what failed (a frame of it was
            // lost, or another one cut in): its own id, so that its
            // remaining frames are dropped without another answer.
            return self.fail(a.message, a.transfer, NackCode::BadOffset);
        }
        let raw = field(&TRANSFER_DATA, 2, frame).to_le_bytes();
        let n = SEGMENT_BYTES.min(a.length.saturating_sub(self.received));
        // Within bounds: `received + n ≤ length ≤ MAX_PAYLOAD` and `n ≤ 6`.
        if let (Some(dst), Some(src)) = (
            self.buf.get_mut(self.received..self.received + n),
            raw.get(..n),
        ) {
            dst.copy_from_slice(src);
        }
        self.received += n;
        self.next = self.next.wrapping_add(1);
        if self.received == a.length {
            self.finish(a)
        } else {
            TransferInput::Partial
        }
    }

    fn finish(&mut self, a: Announced) -> TransferInput {
        self.announced = None;
        if transfer_crc(a.transfer, a.message, a.length as u16, self.payload()) != a.crc {
            return self.fail(a.message, a.transfer, NackCode::BadChecksum);
        }
        TransferInput::Complete {
            message: a.message,
            transfer: a.transfer,
        }
    }

    fn fail(&mut self, message: u8, transfer: u8, code: NackCode) -> TransferInput {
        self.announced = None;
        self.received = 0;
        self.failed = Some(transfer);
        TransferInput::Failed {
            message,
            transfer,
            code,
        }
    }
}
