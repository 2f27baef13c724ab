//! Link-time check of the decoders (`cargo build --release --features
//! panic-never --bin panic-never-decoder`): the serial frame decoder
//! ([`FrameDecoder`]) and the host-message parser ([`HostMessage::decode`])
//! on UART0's bytes, the SLCAN line decoder ([`SlcanDecoder`]) and the CAN
//! reassembly ([`CanReceiver`], its segmented transfers included) on
//! UART1's, all in `static`s whose contents the optimiser cannot see, fed
//! bytes it cannot see. The link succeeds only if no panic is reachable
//! from them for any decoder state and any input.
//!
//! It is built, never run.
#![no_std]
#![no_main]

#[path = "../panic_never.rs"]
mod panic_never;

// The device crate's interrupt vectors (cortex-m-rt's `device` feature).
use stm32f4xx_hal as _;

use core::hint::black_box;
use core::ptr::addr_of_mut;

use cortex_m_rt::entry;
use infeat::protocol::can::CanReceiver;
use infeat::protocol::message::HostMessage;
use infeat::protocol::serial::FrameDecoder;
use infeat::protocol::slcan::SlcanDecoder;

static mut FRAMES: FrameDecoder = FrameDecoder::new();
static mut CAN: CanReceiver = CanReceiver::new();

#[entry]
fn main() -> ! {
    // SAFETY: the only references to the statics; no interrupt handler
    // touches them.
    let frames: &mut FrameDecoder = unsafe { &mut *black_box(addr_of_mut!(FRAMES)) };
    let can: &mut CanReceiver = unsafe { &mut *black_box(addr_of_mut!(CAN)) };
    let mut slcan = black_box(SlcanDecoder::new());
    loop {
        if let Some(Ok(header)) = frames.push(black_box(0u8)) {
            let _ = black_box(HostMessage::decode(header.id, frames.payload()));
        }
        if let Some(frame) = slcan.push(black_box(0u8)) {
            black_box(can.push(&frame));
            black_box(can.transfer_payload());
        }
    }
}
