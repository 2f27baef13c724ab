//! The `slcan` target: the SLCAN line decoder on arbitrary text, and the
//! well-formedness check of a CAN frame that the node bodies share.

use infeat::protocol::can::CanFrame;
use infeat::protocol::slcan::{self, SlcanDecoder, MAX_LINE};

/// A CAN frame is well formed: an 11-bit id, at most 8 bytes, zeros past
/// its length.
pub(crate) fn check_can_frame(f: &CanFrame) {
    assert!(f.id <= 0x7FF, "11-bit id {:#x}", f.id);
    assert!(f.len <= 8, "length {}", f.len);
    assert!(
        f.data[usize::from(f.len)..].iter().all(|&b| b == 0),
        "bytes past the length are zero: {f:?}"
    );
}

/// The SLCAN decoder on arbitrary text, then on a valid line after a `\r`.
///
/// Checks: a decoded frame has an 11-bit id, a length of at most 8 and zero
/// bytes past it; it is what its line says (the line, upper-cased, is its
/// encoding), and its encoding decodes to it again; the stats count every
/// line that ended; after a `\r` a valid line is decoded.
pub fn slcan(data: &[u8]) {
    let mut dec = SlcanDecoder::new();
    let mut frames = 0u32;
    let mut lines = 0u32; // Non-empty lines that ended.
    let mut start = 0;
    for (i, &c) in data.iter().enumerate() {
        let got = dec.push(c);
        let end = c == b'\r' || c == b'\n';
        if !end {
            assert!(got.is_none(), "a frame before the end of its line");
            continue;
        }
        if i > start {
            lines += 1;
        }
        if let Some(f) = got {
            frames += 1;
            check_can_frame(&f);
            let mut out = [0u8; MAX_LINE + 1];
            let n = slcan::encode(&f, &mut out);
            assert_eq!(data[start], b't');
            assert_eq!(
                &out[1..n - 1],
                data[start + 1..i].to_ascii_uppercase().as_slice(),
                "the line is the frame's encoding"
            );
            let mut again = SlcanDecoder::new();
            let back: Vec<CanFrame> = out[..n].iter().filter_map(|&c| again.push(c)).collect();
            assert_eq!(back, [f], "the encoding decodes to the frame");
        }
        start = i + 1;
    }
    let s = *dec.stats();
    assert_eq!(s.frames, frames, "frames counted");
    assert_eq!(
        s.frames + s.malformed + s.oversize + s.unsupported,
        lines,
        "every ended line counted once: {s:?}"
    );

    // Resynchronisation: a frame made of the input after a `\r`.
    let mut f = CanFrame {
        id: u16::from_le_bytes([data.first().copied().unwrap_or(0), data.len() as u8]) & 0x7FF,
        len: (data.len() % 9) as u8,
        data: [0; 8],
    };
    let n = usize::from(f.len);
    for (d, &b) in f.data[..n].iter_mut().zip(data.iter().rev()) {
        *d = b;
    }
    let mut out = [0u8; MAX_LINE + 1];
    let len = slcan::encode(&f, &mut out);
    // The `\r` ends the input's last line, which may hold a frame.
    if let Some(g) = dec.push(b'\r') {
        check_can_frame(&g);
    }
    let got: Vec<CanFrame> = out[..len].iter().filter_map(|&c| dec.push(c)).collect();
    assert_eq!(got, [f], "a valid line after a `\\r` is decoded");
}
