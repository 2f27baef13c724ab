//! SLCAN (Lawicel ASCII): CAN frames as text lines such as
//! `t1238DEADBEEF00112233\r` (`t`, three hex digits of 11-bit id, the
//! length digit, two hex digits per data byte, carriage return) — what
//! USB-CAN adapters and Linux `slcand` speak.
//!
//! [`SlcanDecoder`] takes characters as they arrive; a line that does not
//! parse is counted and dropped at its `\r`, so garbage costs at most the
//! line it is in. Other SLCAN commands (open, bitrate, extended frames) are
//! counted as unsupported. Nothing panics on any input.

use super::can::CanFrame;
use super::delimited::{Delimited, Pushed};

/// Longest line: `t`, 3 + 1 + 16 hex digits.
pub const MAX_LINE: usize = 21;

const HEX: &[u8; 16] = b"0123456789ABCDEF";

/// Writes `frame` as an SLCAN line into `out`; returns its length
/// (at most `MAX_LINE + 1` with the `\r`).
pub fn encode(frame: &CanFrame, out: &mut [u8; MAX_LINE + 1]) -> usize {
    let len = frame.len.min(8);
    let id = frame.id & 0x7FF;
    out[0] = b't';
    out[1] = HEX[usize::from(id >> 8)];
    out[2] = HEX[usize::from((id >> 4) & 0xF)];
    out[3] = HEX[usize::from(id & 0xF)];
    out[4] = HEX[usize::from(len)];
    let mut n = 5;
    // Pairs of the fixed-size line, so that no index can be out of range.
    for (&b, pair) in frame
        .data
        .iter()
        .take(usize::from(len))
        .zip(out[5..MAX_LINE].chunks_exact_mut(2))
    {
        pair[0] = HEX[usize::from(b >> 4)];
        pair[1] = HEX[usize::from(b & 0xF)];
        n += 2;
    }
    if let Some(end) = out.get_mut(n) {
        *end = b'\r';
    }
    n + 1
}

/// What the decoder rejected.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct SlcanStats {
    /// Frames accepted.
    pub frames: u32,
    /// Lines that do not parse as a standard data frame.
    pub malformed: u32,
    /// Lines longer than [`MAX_LINE`].
    pub oversize: u32,
    /// Valid SLCAN commands other than `t` (ignored).
    pub unsupported: u32,
}

/// Reassembles frames from SLCAN text.
#[derive(Debug, Clone, Default)]
pub struct SlcanDecoder {
    line: Delimited<MAX_LINE>,
    stats: SlcanStats,
}

fn hex(c: u8) -> Option<u8> {
    match c {
        b'0'..=b'9' => Some(c - b'0'),
        b'a'..=b'f' => Some(c - b'a' + 10),
        b'A'..=b'F' => Some(c - b'A' + 10),
        _ => None,
    }
}

impl SlcanDecoder {
    /// An empty decoder.
    pub fn new() -> Self {
        Self::default()
    }

    /// What it has seen.
    pub fn stats(&self) -> &SlcanStats {
        &self.stats
    }

    /// Takes one character; at a `\r` (or `\n`), returns the frame the
    /// line holds, if it holds one.
    pub fn push(&mut self, c: u8) -> Option<CanFrame> {
        let len = match self.line.push(c, c == b'\r' || c == b'\n') {
            Pushed::More | Pushed::Empty => return None,
            Pushed::Overflowed => {
                self.stats.oversize = self.stats.oversize.saturating_add(1);
                return None;
            }
            Pushed::Ended(len) => len,
        };
        match parse(self.line.bytes().get(..len).unwrap_or_default()) {
            Ok(f) => {
                self.stats.frames = self.stats.frames.saturating_add(1);
                Some(f)
            }
            Err(Rejected::Unsupported) => {
                self.stats.unsupported = self.stats.unsupported.saturating_add(1);
                None
            }
            Err(Rejected::Malformed) => {
                self.stats.malformed = self.stats.malformed.saturating_add(1);
                None
            }
        }
    }
}

enum Rejected {
    Malformed,
    Unsupported,
}

fn parse(line: &[u8]) -> Result<CanFrame, Rejected> {
    match line.first() {
        Some(b't') => {}
        Some(b'T' | b'r' | b'R' | b'O' | b'C' | b'S' | b's' | b'V' | b'v' | b'N' | b'F' | b'Z') => {
            return Err(Rejected::Unsupported)
        }
        _ => return Err(Rejected::Malformed),
    }
    let digit = |i: usize| {
        line.get(i)
            .copied()
            .and_then(hex)
            .ok_or(Rejected::Malformed)
    };
    let id = (u16::from(digit(1)?) << 8) | (u16::from(digit(2)?) << 4) | u16::from(digit(3)?);
    if id > 0x7FF {
        return Err(Rejected::Malformed);
    }
    let len = digit(4)?;
    if len > 8 || line.len() != 5 + 2 * usize::from(len) {
        return Err(Rejected::Malformed);
    }
    let mut data = [0u8; 8];
    for (k, d) in data.iter_mut().take(usize::from(len)).enumerate() {
        *d = (digit(5 + 2 * k)? << 4) | digit(6 + 2 * k)?;
    }
    Ok(CanFrame { id, len, data })
}
