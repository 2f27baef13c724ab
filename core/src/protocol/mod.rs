//! The command protocol between a host (the robot's computer) and the node
//! (the controller on its microcontroller), specified byte by byte in
//! `docs/PROTOCOL.md`.
//!
//! * [`message`]: the messages and their fixed little-endian payloads
//!   (the configuration's and the node's description among them);
//! * [`serial`]: COBS framing with a CRC-32, and the resynchronising
//!   decoder;
//! * [`upload`]: chunked, checksummed uploads applied only when complete,
//!   and [`auth`]: their optional authentication (HMAC-SHA256 under a
//!   pre-shared key, with a counter against replay);
//! * [`can`]: the CAN frames of `docs/infeat.dbc` (scaled integer signals),
//!   [`can_transfer`]: the other host messages (uploads, configuration) as
//!   segmented transfers of their serial payload, and [`slcan`]: CAN frames
//!   as SLCAN text lines. The node runs on either link alone.
//!
//! # Panic contract
//!
//! Untrusted bytes enter only through [`serial::FrameDecoder::push`] and
//! the `decode` functions of [`message`]; both check every length before
//! reading, and nothing in this module panics or allocates on any input
//! ([`auth`]'s tag check included).
//!
//! # Example
//!
//! ```
//! use infeat::protocol::message::{HostMessage, Mode};
//! use infeat::protocol::serial::{encode_frame, FrameDecoder};
//! use infeat::protocol::{MAX_ENCODED, MAX_PAYLOAD};
//!
//! // The host encodes a start request as frame 7 …
//! let msg = HostMessage::Mode(Mode::Start);
//! let mut payload = [0u8; MAX_PAYLOAD];
//! let n = msg.encode(&mut payload)?;
//! let mut frame = [0u8; MAX_ENCODED];
//! let len = encode_frame(msg.id(), 7, &payload[..n], &mut frame).unwrap();
//!
//! // … and the node reads it back out of a stream with garbage before it.
//! let mut decoder = FrameDecoder::new();
//! let stream = [&[0x13, 0x37, 0x00][..], &frame[..len]].concat();
//! let mut found = 0;
//! for &b in &stream {
//!     if let Some(Ok(header)) = decoder.push(b) {
//!         let msg = HostMessage::decode(header.id, decoder.payload())?;
//!         assert_eq!((header.seq, msg), (7, Some(HostMessage::Mode(Mode::Start))));
//!         found += 1;
//!     }
//! }
//! assert_eq!(found, 1);
//! assert_eq!(decoder.stats().rejected(), 1); // the garbage
//! # Ok::<(), infeat::protocol::wire::WireError>(())
//! ```

pub mod auth;
pub mod can;
mod can_frame;
pub mod can_transfer;
mod config;
pub mod delimited;
mod describe;
pub mod message;
mod nack;
pub mod serial;
pub mod slcan;
pub mod upload;
pub mod wire;

use crate::Scalar;
use wire::{Reader, WireError, Writer};

/// The protocol version every frame carries.
pub const PROTOCOL_VERSION: u8 = 2;
/// Largest payload of a frame.
pub const MAX_PAYLOAD: usize = 240;
/// Largest data of an upload chunk (the payload less its offset).
pub const MAX_CHUNK: usize = MAX_PAYLOAD - 4;
/// Bytes before the payload: version, id, sequence number.
pub const HEADER_LEN: usize = 4;
/// Largest raw (unencoded) frame.
pub const MAX_FRAME: usize = HEADER_LEN + MAX_PAYLOAD + serial::CRC_LEN;
/// Largest frame on the wire: COBS adds one byte per 254 and one more,
/// and the delimiter follows.
pub const MAX_ENCODED: usize = MAX_FRAME + MAX_FRAME / 254 + 2;

/// Bytes of a path upload of `waypoints` waypoints.
pub const fn path_upload_len(waypoints: usize) -> usize {
    2 + 8 * waypoints
}

/// Writes `waypoints` as a path upload (`u16` count, then `x, y` as `f32`).
pub fn encode_path<T: Scalar>(waypoints: &[[T; 2]], out: &mut [u8]) -> Result<usize, WireError> {
    let count = u16::try_from(waypoints.len()).map_err(|_| WireError::BadValue("count"))?;
    let mut w = Writer::new(out);
    w.u16(count)?;
    for p in waypoints {
        w.f32(p[0].to_f64() as f32)?;
        w.f32(p[1].to_f64() as f32)?;
    }
    Ok(w.len())
}

/// A path upload's waypoints, read from `bytes` as they are needed (for
/// [`crate::path::Path::rebuild_from`]: no copy of them): the count and
/// the length are checked first, as [`decode_path`] checks them.
pub fn path_waypoints<T: Scalar>(
    bytes: &[u8],
) -> Result<impl ExactSizeIterator<Item = [T; 2]> + Clone + '_, WireError> {
    let mut r = Reader::new(bytes);
    let count = usize::from(r.u16()?);
    let body = r.bytes(8 * count)?;
    r.finish()?;
    // By index rather than `chunks_exact`, whose length divides by a
    // chunk size the optimiser does not see (a panic path on the chip).
    let f = move |at: usize| {
        let mut x = [0u8; 4];
        if let Some(src) = body.get(at..at + 4) {
            x.copy_from_slice(src);
        }
        T::of(f64::from(f32::from_le_bytes(x)))
    };
    Ok((0..count).map(move |i| [f(8 * i), f(8 * i + 4)]))
}

/// Reads a path upload into `out`; returns the number of waypoints.
pub fn decode_path<T: Scalar>(bytes: &[u8], out: &mut [[T; 2]]) -> Result<usize, WireError> {
    let mut r = Reader::new(bytes);
    let count = usize::from(r.u16()?);
    let dest = out.get_mut(..count).ok_or(WireError::BadValue("count"))?;
    for p in dest {
        *p = [T::of(f64::from(r.f32()?)), T::of(f64::from(r.f32()?))];
    }
    r.finish()?;
    Ok(count)
}
