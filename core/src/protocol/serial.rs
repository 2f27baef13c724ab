//! Serial framing: `COBS(version ‖ id ‖ seq ‖ payload ‖ CRC-32) ‖ 0x00`.
//!
//! The raw frame is the protocol version (`u8`), the message id (`u8`), the
//! sender's sequence number (`u16`, little-endian), the payload (at most
//! [`super::MAX_PAYLOAD`] bytes) and the CRC-32/ISO-HDLC (zlib's `crc32`)
//! of everything before it (`u32`, little-endian). It is COBS-encoded, so it
//! holds no zero byte, and a single `0x00` ends it.
//!
//! [`FrameDecoder`] takes bytes as they arrive. A zero byte always ends a
//! frame, so after garbage, a cut-off frame or a bad CRC the decoder is in
//! step again at the next delimiter; every rejected frame is counted in
//! [`DecoderStats`]. Nothing here panics or allocates, whatever the bytes.

use super::delimited::{Delimited, Pushed};
use super::{HEADER_LEN, MAX_ENCODED, MAX_FRAME, MAX_PAYLOAD, PROTOCOL_VERSION};

pub use crate::checksum::crc32;
pub(crate) use crate::checksum::CRC32;

/// Bytes of the trailing CRC.
pub const CRC_LEN: usize = 4;

/// Why a frame could not be written.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EncodeError {
    /// The payload is longer than [`super::MAX_PAYLOAD`].
    PayloadTooLong,
    /// The output buffer is shorter than [`super::MAX_ENCODED`] needs for
    /// this payload.
    BufferTooSmall,
}

/// Writes the frame of message `id` with sequence number `seq` and
/// `payload` into `out`, delimiter included; returns its length. An `out`
/// of [`super::MAX_ENCODED`] bytes always suffices.
pub fn encode_frame(
    id: u8,
    seq: u16,
    payload: &[u8],
    out: &mut [u8],
) -> Result<usize, EncodeError> {
    encode_frame_as(PROTOCOL_VERSION, id, seq, payload, out)
}

/// [`encode_frame`] with protocol version `version` in its first byte:
/// how the node answers a frame of another version in that frame's own
/// framing, so that an old host can read the refusal.
pub fn encode_frame_as(
    version: u8,
    id: u8,
    seq: u16,
    payload: &[u8],
    out: &mut [u8],
) -> Result<usize, EncodeError> {
    if payload.len() > MAX_PAYLOAD {
        return Err(EncodeError::PayloadTooLong);
    }
    let mut raw = [0u8; MAX_FRAME];
    let n = HEADER_LEN + payload.len();
    raw[0] = version;
    raw[1] = id;
    raw[2..4].copy_from_slice(&seq.to_le_bytes());
    raw[HEADER_LEN..n].copy_from_slice(payload);
    let crc = crc32(&raw[..n]);
    raw[n..n + CRC_LEN].copy_from_slice(&crc.to_le_bytes());
    let len =
        cobs::try_encode(&raw[..n + CRC_LEN], out).map_err(|_| EncodeError::BufferTooSmall)?;
    let delimiter = out.get_mut(len).ok_or(EncodeError::BufferTooSmall)?;
    *delimiter = 0;
    Ok(len + 1)
}

/// A received frame's header; its payload is [`FrameDecoder::payload`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FrameHeader {
    /// The message id.
    pub id: u8,
    /// The sender's sequence number.
    pub seq: u16,
    /// Payload bytes.
    pub len: usize,
}

/// Why a frame was rejected.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FrameError {
    /// Longer than [`super::MAX_ENCODED`] before its delimiter.
    Oversize,
    /// Not valid COBS.
    Cobs,
    /// Shorter than a header and CRC.
    TooShort,
    /// The CRC does not match.
    Crc,
    /// Another protocol version. The CRC matched, so the header can be
    /// trusted: the receiver may refuse the frame by its id and sequence
    /// number.
    Version {
        /// The version byte received.
        version: u8,
        /// The frame's message id.
        id: u8,
        /// The frame's sequence number.
        seq: u16,
    },
}

/// Counts of what the decoder saw.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct DecoderStats {
    /// Frames accepted.
    pub frames: u32,
    /// Frames longer than the maximum.
    pub oversize: u32,
    /// Frames that were not valid COBS.
    pub cobs: u32,
    /// Frames shorter than a header and CRC.
    pub too_short: u32,
    /// Frames with a bad CRC.
    pub crc: u32,
    /// Frames of another protocol version.
    pub version: u32,
}

impl DecoderStats {
    /// Frames rejected, for any reason.
    pub fn rejected(&self) -> u32 {
        self.oversize
            .saturating_add(self.cobs)
            .saturating_add(self.too_short)
            .saturating_add(self.crc)
            .saturating_add(self.version)
    }
}

/// Reassembles frames from a byte stream.
#[derive(Debug, Clone)]
pub struct FrameDecoder {
    input: Delimited<MAX_ENCODED>,
    /// Start of the decoded frame's payload in `buf`, and its length.
    payload: (usize, usize),
    stats: DecoderStats,
}

impl Default for FrameDecoder {
    fn default() -> Self {
        Self::new()
    }
}

impl FrameDecoder {
    /// An empty decoder.
    pub const fn new() -> Self {
        FrameDecoder {
            input: Delimited::new(),
            payload: (0, 0),
            stats: DecoderStats {
                frames: 0,
                oversize: 0,
                cobs: 0,
                too_short: 0,
                crc: 0,
                version: 0,
            },
        }
    }

    /// What the decoder has seen.
    pub fn stats(&self) -> &DecoderStats {
        &self.stats
    }

    /// Takes one byte. At a delimiter, returns the frame it ended (or why
    /// it was rejected); empty frames (two delimiters in a row) are skipped
    /// silently, so a sender may start with a delimiter to flush a peer.
    pub fn push(&mut self, byte: u8) -> Option<Result<FrameHeader, FrameError>> {
        let len = match self.input.push(byte, byte == 0) {
            Pushed::More | Pushed::Empty => return None,
            Pushed::Overflowed => {
                self.stats.oversize = self.stats.oversize.saturating_add(1);
                return Some(Err(FrameError::Oversize));
            }
            Pushed::Ended(len) => len,
        };
        let result = self.decode(len);
        match result {
            Ok(_) => self.stats.frames = self.stats.frames.saturating_add(1),
            Err(e) => {
                let counter = match e {
                    FrameError::Oversize => &mut self.stats.oversize,
                    FrameError::Cobs => &mut self.stats.cobs,
                    FrameError::TooShort => &mut self.stats.too_short,
                    FrameError::Crc => &mut self.stats.crc,
                    FrameError::Version { .. } => &mut self.stats.version,
                };
                *counter = counter.saturating_add(1);
            }
        }
        Some(result)
    }

    /// The payload of the frame [`Self::push`] returned last (valid until
    /// the next byte is pushed).
    pub fn payload(&self) -> &[u8] {
        let (start, len) = self.payload;
        self.input.bytes().get(start..start + len).unwrap_or(&[])
    }

    fn decode(&mut self, len: usize) -> Result<FrameHeader, FrameError> {
        let raw = self
            .input
            .bytes_mut()
            .get_mut(..len)
            .ok_or(FrameError::Oversize)?;
        let n = cobs_decode_in_place(raw)?;
        if n > MAX_FRAME {
            return Err(FrameError::Oversize);
        }
        let frame = raw.get(..n).ok_or(FrameError::Cobs)?;
        let (body, crc) = frame
            .split_last_chunk::<CRC_LEN>()
            .ok_or(FrameError::TooShort)?;
        let Some((&[version, id, s0, s1], _)) = body.split_first_chunk::<HEADER_LEN>() else {
            return Err(FrameError::TooShort);
        };
        if crc32(body) != u32::from_le_bytes(*crc) {
            return Err(FrameError::Crc);
        }
        let seq = u16::from_le_bytes([s0, s1]);
        if version != PROTOCOL_VERSION {
            return Err(FrameError::Version { version, id, seq });
        }
        let payload_len = body.len() - HEADER_LEN;
        self.payload = (HEADER_LEN, payload_len);
        Ok(FrameHeader {
            id,
            seq,
            len: payload_len,
        })
    }
}

/// COBS-decodes `buf` (a frame without its delimiter) in place; the
/// decoded length. Written here rather than taken from the `cobs` crate,
/// whose decoder keeps a bounds check the optimiser cannot remove: the
/// decoder must link with no panic path (`panic-never-decoder`). Every
/// read is at or after the write it feeds, so decoding in place is sound.
fn cobs_decode_in_place(buf: &mut [u8]) -> Result<usize, FrameError> {
    let (mut read, mut write) = (0, 0);
    while let Some(&code) = buf.get(read) {
        if code == 0 {
            return Err(FrameError::Cobs);
        }
        read += 1;
        for _ in 1..code {
            let b = *buf.get(read).ok_or(FrameError::Cobs)?;
            if b == 0 {
                return Err(FrameError::Cobs);
            }
            *buf.get_mut(write).ok_or(FrameError::Cobs)? = b;
            read += 1;
            write += 1;
        }
        // A code below 0xFF stands for a zero after its run, unless the
        // run ends the frame.
        if code != 0xFF && read < buf.len() {
            *buf.get_mut(write).ok_or(FrameError::Cobs)? = 0;
            write += 1;
        }
    }
    Ok(write)
}
