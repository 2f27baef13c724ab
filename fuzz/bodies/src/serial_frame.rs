//! The `serial_frame` target: the serial frame decoder on arbitrary bytes.

use infeat::protocol::serial::{encode_frame, FrameDecoder};
use infeat::protocol::{MAX_ENCODED, MAX_PAYLOAD};

/// The serial frame decoder on arbitrary bytes, then on a valid frame after
/// a delimiter.
///
/// Checks: every payload is at most `MAX_PAYLOAD` bytes and as long as its
/// header says; an accepted frame re-encodes (`encode_frame` of its id,
/// sequence number and payload) to exactly the bytes it came from; the
/// stats count every result; after the garbage, a delimiter and a valid
/// frame, that frame is the last result and is decoded exactly.
pub fn serial_frame(data: &[u8]) {
    let mut dec = FrameDecoder::new();
    let (mut ok, mut err) = (0u32, 0u32);
    let mut start = 0; // Where the bytes of the current frame began.
    let mut frame = [0u8; MAX_ENCODED];
    for (i, &b) in data.iter().enumerate() {
        let result = dec.push(b);
        if b == 0 {
            match result {
                Some(Ok(h)) => {
                    ok += 1;
                    let payload = dec.payload();
                    assert_eq!(payload.len(), h.len, "header length vs payload");
                    assert!(h.len <= MAX_PAYLOAD, "payload of {} bytes", h.len);
                    let n = encode_frame(h.id, h.seq, payload, &mut frame)
                        .expect("an accepted frame re-encodes");
                    assert_eq!(
                        &frame[..n],
                        &data[start..=i],
                        "an accepted frame re-encodes to its own bytes"
                    );
                }
                Some(Err(_)) => err += 1,
                None => assert_eq!(start, i, "only an empty frame is skipped"),
            }
            start = i + 1;
        } else {
            assert!(result.is_none(), "a result before a delimiter");
        }
    }
    let stats = *dec.stats();
    assert_eq!(stats.frames, ok, "accepted frames counted");
    assert_eq!(stats.rejected(), err, "rejected frames counted: {stats:?}");

    // Resynchronisation: a delimiter, then a valid frame made of the input.
    let id = data.first().copied().unwrap_or(0);
    let seq = data.len() as u16;
    let payload = &data[..data.len().min(MAX_PAYLOAD)];
    let n = encode_frame(id, seq, payload, &mut frame).expect("a valid frame encodes");
    let mut last = None;
    for &b in core::iter::once(&0u8).chain(&frame[..n]) {
        if let Some(r) = dec.push(b) {
            last = Some(r);
        }
    }
    let h = last
        .expect("the valid frame gives a result")
        .expect("a valid frame after a delimiter is accepted");
    assert_eq!((h.id, h.seq, dec.payload()), (id, seq, payload));
}
