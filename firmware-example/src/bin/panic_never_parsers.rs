//! Link-time check of the parsers behind the decoders (`cargo build
//! --release --features panic-never --bin panic-never-parsers`): the
//! host-message parser ([`HostMessage::decode`]) on any id and any payload,
//! and the CAN reassembly ([`CanReceiver`], segmented transfers included)
//! on any frame, in a `static` whose contents the optimiser cannot see.
//! The link succeeds only if no panic is reachable from them. The byte-level
//! framing in front of them ([`FrameDecoder`], [`SlcanDecoder`]) is
//! `panic-never-decoder`'s scope.
//!
//! It is built, never run.
//!
//! [`FrameDecoder`]: infeat::protocol::serial::FrameDecoder
//! [`SlcanDecoder`]: infeat::protocol::slcan::SlcanDecoder
#![no_std]
#![no_main]

#[path = "../panic_never.rs"]
mod panic_never;

// The device crate's interrupt vectors (cortex-m-rt's `device` feature).
use stm32f4xx_hal as _;

use core::hint::black_box;
use core::ptr::addr_of_mut;

use cortex_m_rt::entry;
use infeat::protocol::can::{CanFrame, CanReceiver};
use infeat::protocol::message::HostMessage;
use infeat::protocol::MAX_PAYLOAD;

static mut CAN: CanReceiver = CanReceiver::new();
static PAYLOAD: [u8; MAX_PAYLOAD] = [0; MAX_PAYLOAD];

#[entry]
fn main() -> ! {
    // SAFETY: the only reference to CAN; no interrupt handler touches it.
    let can: &mut CanReceiver = unsafe { &mut *black_box(addr_of_mut!(CAN)) };
    loop {
        // Any id, any payload of any length.
        let payload: &[u8] = black_box(&PAYLOAD[..]);
        let _ = black_box(HostMessage::decode(black_box(0u8), payload));
        let frame: CanFrame = black_box(CanFrame {
            id: 0,
            len: 0,
            data: [0; 8],
        });
        black_box(can.push(&frame));
        black_box(can.transfer_payload());
    }
}
