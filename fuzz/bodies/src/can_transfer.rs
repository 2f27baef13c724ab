//! The `can_transfer` target: the reassembly of segmented CAN transfers on
//! arbitrary frames with a valid transfer among them.

use arbitrary::{Arbitrary, Unstructured};
use infeat::protocol::can::{self, CanFrame, CanReceiver, TRANSFER_DATA, TRANSFER_START};
use infeat::protocol::can_transfer::{
    encode_transfer, transfer_crc, TransferInput, TransferReceiver,
};
use infeat::protocol::message::{id, HostMessage, UploadChunk};
use infeat::protocol::{MAX_CHUNK, MAX_PAYLOAD};

/// A CAN frame from 11 bytes: id (2), length (1), data (8), the length
/// taken as given (so that wrong lengths are tried too).
fn frame_from(u: &mut Unstructured<'_>) -> arbitrary::Result<CanFrame> {
    // Half of the frames are transfer frames, or nothing would reach the
    // reassembly.
    let id = match u8::arbitrary(u)? % 4 {
        0 => TRANSFER_START.id,
        1 => TRANSFER_DATA.id,
        _ => u16::arbitrary(u)? & 0x7FF,
    };
    let len = if bool::arbitrary(u)? {
        8
    } else {
        u8::arbitrary(u)? % 9
    };
    let mut data = [0u8; 8];
    u.fill_buffer(&mut data[..usize::from(len)])?;
    Ok(CanFrame { id, len, data })
}

fn is_transfer_frame(f: &CanFrame) -> bool {
    f.len == 8 && (f.id == TRANSFER_START.id || f.id == TRANSFER_DATA.id)
}

/// Checks one result of the receiver against the frames pushed so far.
fn check_transfer(rx: &TransferReceiver, input: TransferInput, last_start: Option<&CanFrame>) {
    if let TransferInput::Complete { message, transfer } = input {
        let start = last_start.expect("a complete transfer was announced");
        let field = |i: usize| TRANSFER_START.signals[i].unpack(&start.data);
        let p = rx.payload();
        assert!(p.len() <= MAX_PAYLOAD);
        assert_eq!(
            (i64::from(transfer), i64::from(message), p.len() as i64),
            (field(0), field(1), field(2)),
            "a complete transfer is the one announced, of the announced length"
        );
        assert_eq!(
            i64::from(transfer_crc(transfer, message, p.len() as u16, p)),
            field(3),
            "a complete transfer's CRC matches the announced one"
        );
    }
}

/// CAN segment reassembly: arbitrary frames, then a valid transfer (an
/// upload chunk carrying bytes of the input) interleaved with arbitrary
/// frames, then the same transfer again without interference.
///
/// Checks: whatever the receiver hands out has the length, ids and CRC its
/// `TRANSFER_START` announced; a valid transfer interleaved only with
/// frames that are not transfer frames arrives intact, and a valid transfer
/// after anything at all does too; the full [`CanReceiver`] never panics
/// on the same frames and counts what it does not know.
pub fn can_transfer(data: &[u8]) {
    let mut u = Unstructured::new(data);
    let mut rx = TransferReceiver::new();
    let mut full = CanReceiver::new();
    let mut last_start: Option<CanFrame> = None;
    let mut push = |rx: &mut TransferReceiver, full: &mut CanReceiver, f: &CanFrame| {
        if f.len == 8 && f.id == TRANSFER_START.id {
            last_start = Some(*f);
        }
        let input = rx.push(f);
        check_transfer(rx, input, last_start.as_ref());
        assert_eq!(
            input == TransferInput::NotTransfer,
            !is_transfer_frame(f),
            "transfer frames are exactly those of id 0x120/0x121 and length 8"
        );
        let before = full.unknown;
        let got = full.push(f);
        assert!(full.unknown >= before);
        if let can::CanInput::State(s, _) = got {
            assert!(s.std.is_none());
        }
        input
    };

    // Garbage first.
    let garbage = u.int_in_range(0..=40u8).unwrap_or(0);
    for _ in 0..garbage {
        if u.is_empty() {
            break;
        }
        let Ok(f) = frame_from(&mut u) else { break };
        push(&mut rx, &mut full, &f);
    }

    // The valid transfer.
    let transfer = u.arbitrary::<u8>().unwrap_or(0);
    let len = u.int_in_range(0..=MAX_CHUNK).unwrap_or(0);
    let bytes: Vec<u8> = (0..len).map(|_| u.arbitrary().unwrap_or(0)).collect();
    let msg = HostMessage::UploadChunk(UploadChunk {
        offset: u.arbitrary().unwrap_or(0),
        data: &bytes,
    });
    let mut payload = [0u8; MAX_PAYLOAD];
    let n = msg.encode(&mut payload).expect("an upload chunk encodes");
    let mut frames = Vec::new();
    encode_transfer(&msg, transfer, &mut |f: &CanFrame| frames.push(*f)).expect("encodes");

    let expect_done = |rx: &TransferReceiver, input: TransferInput| {
        assert_eq!(
            input,
            TransferInput::Complete {
                message: id::UPLOAD_CHUNK,
                transfer
            },
            "the valid transfer completes"
        );
        assert_eq!(rx.payload(), &payload[..n], "the transfer arrives intact");
    };

    // Interleaved with arbitrary frames.
    let mut interfered = false;
    let mut result = None;
    for f in &frames {
        // (`ratio` of an exhausted input is always true.)
        while !u.is_empty() && u.ratio(1, 3).unwrap_or(false) {
            let Ok(g) = frame_from(&mut u) else { break };
            interfered |= is_transfer_frame(&g);
            push(&mut rx, &mut full, &g);
        }
        result = Some(push(&mut rx, &mut full, f));
    }
    if !interfered {
        expect_done(&rx, result.expect("a transfer has frames"));
    }

    // Again, after whatever came before: a start drops any transfer.
    let mut result = None;
    for f in &frames {
        result = Some(push(&mut rx, &mut full, f));
    }
    expect_done(&rx, result.expect("a transfer has frames"));
}
